//! Reading XML files (OpenDRIVE here, OpenSCENARIO in the scenarios crate) with errors that name
//! the file, line, column and element.

use std::path::Path;

pub use roxmltree::{Document, Node};

use crate::error::SimError;
use crate::limits::coord_ok;

/// Parses `text` as XML; a syntax error names `path` and the place.
pub fn parse<'t>(text: &'t str, path: &Path) -> Result<Document<'t>, SimError> {
    let opts = roxmltree::ParsingOptions {
        allow_dtd: false,
        ..Default::default()
    };
    Document::parse_with_options(text, opts).map_err(|e| {
        let pos = e.pos();
        SimError::Xml {
            path: path.to_path_buf(),
            line: pos.row,
            col: pos.col,
            message: e.to_string(),
        }
    })
}

/// Errors and attribute reading for one parsed file.
#[derive(Clone, Copy)]
pub struct XmlFile<'a, 'i> {
    /// The file (named in errors).
    pub path: &'a Path,
    /// The parsed document.
    pub doc: &'a Document<'i>,
}

impl<'a, 'i> XmlFile<'a, 'i> {
    /// An error at `node`.
    pub fn err(&self, node: Node, message: impl Into<String>) -> SimError {
        let pos = self.doc.text_pos_at(node.range().start);
        SimError::Xml {
            path: self.path.to_path_buf(),
            line: pos.row,
            col: pos.col,
            message: format!("<{}>: {}", node.tag_name().name(), message.into()),
        }
    }

    /// Attribute `name` of `node`, required.
    pub fn attr(&self, node: Node<'a, 'i>, name: &str) -> Result<&'a str, SimError> {
        node.attribute(name)
            .ok_or_else(|| self.err(node, format!("missing attribute `{name}`")))
    }

    /// Attribute `name` as a finite number within the coordinate limit, required.
    pub fn f64(&self, node: Node<'a, 'i>, name: &str) -> Result<f64, SimError> {
        self.number(node, name, self.attr(node, name)?)
    }

    /// Attribute `name` as a finite number, `default` when absent.
    pub fn f64_or(&self, node: Node<'a, 'i>, name: &str, default: f64) -> Result<f64, SimError> {
        match node.attribute(name) {
            Some(v) => self.number(node, name, v),
            None => Ok(default),
        }
    }

    /// Attribute `name` as an integer, required.
    pub fn i32(&self, node: Node<'a, 'i>, name: &str) -> Result<i32, SimError> {
        let v = self.attr(node, name)?;
        v.trim()
            .parse()
            .map_err(|_| self.err(node, format!("`{name}` = \"{v}\" is not an integer")))
    }

    /// `text` (the value of attribute `name`) as a finite number within the coordinate limit.
    pub fn number(&self, node: Node, name: &str, text: &str) -> Result<f64, SimError> {
        match text.trim().parse::<f64>() {
            Ok(x) if coord_ok(x) => Ok(x),
            Ok(x) => Err(self.err(
                node,
                format!("`{name}` = {x} is not finite or beyond the coordinate limit"),
            )),
            Err(_) => Err(self.err(node, format!("`{name}` = \"{text}\" is not a number"))),
        }
    }
}

/// The element children of `node` named `name`, in file order.
pub fn children<'a, 'i>(node: Node<'a, 'i>, name: &str) -> impl Iterator<Item = Node<'a, 'i>> {
    node.children()
        .filter(move |c| c.is_element() && c.tag_name().name() == name)
}

/// The first element child of `node` named `name`.
pub fn child<'a, 'i>(node: Node<'a, 'i>, name: &str) -> Option<Node<'a, 'i>> {
    children(node, name).next()
}

/// The element children of `node`, in file order.
pub fn elements<'a, 'i>(node: Node<'a, 'i>) -> impl Iterator<Item = Node<'a, 'i>> {
    node.children().filter(|c| c.is_element())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_name_line_column_and_element() {
        let text = "<a>\n  <b x=\"1e400\" y=\"q\"/>\n</a>";
        let path = Path::new("f.xml");
        let doc = parse(text, path).expect("xml");
        let f = XmlFile { path, doc: &doc };
        let b = child(doc.root_element(), "b").expect("b");
        let e = f.f64(b, "x").expect_err("overflow").to_string();
        assert!(e.starts_with("f.xml:2:3: <b>:"), "{e}");
        assert!(
            f.f64(b, "y")
                .expect_err("text")
                .to_string()
                .contains("not a number")
        );
        assert!(
            f.f64(b, "z")
                .expect_err("absent")
                .to_string()
                .contains("missing attribute `z`")
        );
        assert_eq!(f.f64_or(b, "z", 2.5).expect("default"), 2.5);
        let bad = parse("<a><b></a>", path).expect_err("syntax").to_string();
        assert!(bad.starts_with("f.xml:1:"), "{bad}");
    }
}

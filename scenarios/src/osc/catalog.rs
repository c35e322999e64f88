//! Catalogs (`CatalogLocations` directories of `.xosc` files) and parameter declarations.

use std::path::PathBuf;

use crossloop_sim::xml::{self, Document, Node, XmlFile, child, children, elements};

use super::expr::Scope;
use super::{beside, file_err, read};
use crate::format::ScenarioError;

/// The text of every catalog file a scenario names, read once.
pub(super) struct CatalogTexts(pub Vec<(PathBuf, String)>);

impl CatalogTexts {
    /// Reads every `.xosc` file of every `<Directory>` under `CatalogLocations` (sorted by name).
    pub fn read(f: XmlFile, root: Node, scope: &Scope) -> Result<Self, ScenarioError> {
        let mut out = Vec::new();
        let Some(locations) = child(root, "CatalogLocations") else {
            return Ok(Self(out));
        };
        for kind in elements(locations) {
            for dir in children(kind, "Directory") {
                let rel = resolve(f, dir, "path", scope)?;
                let path = beside(f.path, &rel);
                let entries = std::fs::read_dir(&path).map_err(|e| {
                    file_err(f.err(dir, format!("catalog directory {}: {e}", path.display())))
                })?;
                let mut files: Vec<PathBuf> = entries
                    .filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|p| super::is_openscenario(p))
                    .collect();
                files.sort();
                for p in files {
                    let text = read(&p)?;
                    out.push((p, text));
                }
            }
        }
        Ok(Self(out))
    }

    /// The parsed catalog files.
    pub fn parse(&self) -> Result<Vec<(PathBuf, Document<'_>)>, ScenarioError> {
        self.0
            .iter()
            .map(|(p, t)| Ok((p.clone(), xml::parse(t, p).map_err(file_err)?)))
            .collect()
    }
}

/// The entry `entry` of catalog `catalog` among `docs`.
pub(super) fn find<'a, 'i>(
    docs: &'a [(PathBuf, Document<'i>)],
    catalog: &str,
    entry: &str,
) -> Option<(XmlFile<'a, 'i>, Node<'a, 'i>)> {
    docs.iter().find_map(|(path, doc)| {
        let cat = child(doc.root_element(), "Catalog")?;
        if cat.attribute("name") != Some(catalog) {
            return None;
        }
        let node = elements(cat).find(|n| n.attribute("name") == Some(entry))?;
        Some((XmlFile { path, doc }, node))
    })
}

/// Attribute `name` of `node`, resolved in `scope` (`$name`, `${…}`).
pub(super) fn resolve(
    f: XmlFile,
    node: Node,
    name: &str,
    scope: &Scope,
) -> Result<String, ScenarioError> {
    let raw = f.attr(node, name).map_err(file_err)?;
    scope
        .resolve(raw)
        .map_err(|m| file_err(f.err(node, format!("`{name}`: {m}"))))
}

/// Declares the `ParameterDeclarations` under `node` into `scope` in order; a name in
/// `overrides` (already resolved) takes that value instead of its declared one.
pub(super) fn declare(
    f: XmlFile,
    node: Node,
    scope: &mut Scope,
    overrides: &[(String, String)],
) -> Result<(), ScenarioError> {
    let Some(decls) = child(node, "ParameterDeclarations") else {
        return Ok(());
    };
    for d in children(decls, "ParameterDeclaration") {
        let name = f.attr(d, "name").map_err(file_err)?;
        let value = match overrides.iter().rev().find(|(n, _)| n == name) {
            Some((_, v)) => v.clone(),
            None => resolve(f, d, "value", scope)?,
        };
        scope.set(name, value);
    }
    Ok(())
}

/// A `CatalogReference`'s entry and the scope its content is read in: the entry's declarations,
/// with the reference's `ParameterAssignments` (resolved in `outer`) in their place.
pub(super) fn entry<'a, 'i>(
    f: XmlFile,
    reference: Node,
    docs: &'a [(PathBuf, Document<'i>)],
    outer: &Scope,
) -> Result<(XmlFile<'a, 'i>, Node<'a, 'i>, Scope), ScenarioError> {
    let catalog = resolve(f, reference, "catalogName", outer)?;
    let name = resolve(f, reference, "entryName", outer)?;
    let (cf, node) = find(docs, &catalog, &name).ok_or_else(|| {
        file_err(f.err(
            reference,
            format!(
                "no entry `{name}` in catalog `{catalog}` (catalog files read: {})",
                if docs.is_empty() {
                    "none".to_string()
                } else {
                    docs.iter()
                        .map(|(p, _)| p.display().to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                }
            ),
        ))
    })?;
    let mut assigned = Vec::new();
    if let Some(list) = child(reference, "ParameterAssignments") {
        for a in children(list, "ParameterAssignment") {
            let target = f.attr(a, "parameterRef").map_err(file_err)?.to_string();
            assigned.push((target, resolve(f, a, "value", outer)?));
        }
    }
    let mut scope = Scope::default();
    declare(cf, node, &mut scope, &assigned)?;
    for (name, _) in &assigned {
        if !scope.has(name) {
            return Err(file_err(f.err(
                reference,
                format!(
                    "assigns `{name}`, which catalog entry `{catalog}/{}` does not declare",
                    node.attribute("name").unwrap_or("?")
                ),
            )));
        }
    }
    Ok((cf, node, scope))
}

//! Where in a scenario's text a problem lies: line and column of a TOML error or of a dotted
//! field path, and a "did you mean" for an unknown key or value.

use std::path::Path;

use toml::de::{DeTable, DeValue};

use super::ScenarioError;

/// A TOML error in `text` (read from `path`) as a parse error naming file, line and column,
/// with the offending line and a "did you mean" where one fits.
pub fn parse_error(e: &toml::de::Error, text: &str, path: &Path) -> ScenarioError {
    let line_col = e.span().map(|r| line_col(text, r.start));
    ScenarioError::Parse {
        path: path.to_path_buf(),
        line_col,
        message: with_line(&with_suggestion(e.message().trim()), text, line_col),
    }
}

/// 1-based line and column of byte `offset` in `text`.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

/// Line and column of the value at the dotted `field` (`pedestrian.0.speed_kmh`), or of the
/// deepest part of it that exists; `None` if not even its first key is in the text.
pub fn locate(text: &str, field: &str) -> Option<(usize, usize)> {
    locate_parts(text, &field.split('.').collect::<Vec<_>>())
}

/// Like [`locate`], with the path given as its parts (for keys that contain dots).
pub fn locate_parts(text: &str, parts: &[&str]) -> Option<(usize, usize)> {
    let root = DeTable::parse(text).ok()?;
    let mut found = None;
    let mut table = Some(root.get_ref());
    let mut value: Option<&DeValue> = None;
    for part in parts.iter().copied() {
        let next = match (table, value) {
            (Some(t), _) => t
                .iter()
                .find(|(k, _)| k.get_ref().as_ref() == part)
                .map(|(_, v)| v),
            (None, Some(DeValue::Array(items))) => {
                part.parse::<usize>().ok().and_then(|i| items.get(i))
            }
            _ => None,
        };
        let Some(next) = next else {
            break;
        };
        found = Some(next.span().start);
        table = match next.get_ref() {
            DeValue::Table(t) => Some(t),
            _ => None,
        };
        value = Some(next.get_ref());
    }
    found.map(|o| line_col(text, o))
}

/// `message` followed by the text of the line it is about (shortened), when that is known.
pub fn with_line(message: &str, text: &str, line_col: Option<(usize, usize)>) -> String {
    let Some(line) = line_col.and_then(|(l, _)| text.lines().nth(l - 1)) else {
        return message.to_string();
    };
    let line = line.trim();
    if line.is_empty() {
        return message.to_string();
    }
    let short: String = line.chars().take(80).collect();
    let more = if short.len() < line.len() { "…" } else { "" };
    format!("{message} (in `{short}{more}`)")
}

/// `message` with a "did you mean" added when it names an unknown field or variant close to an
/// expected one (serde's `unknown field `x`, expected one of `a`, `b``).
pub fn with_suggestion(message: &str) -> String {
    let ticked = |s: &str| -> Vec<String> {
        s.split('`')
            .skip(1)
            .step_by(2)
            .map(str::to_string)
            .collect()
    };
    let Some(rest) = message
        .strip_prefix("unknown field ")
        .or_else(|| message.strip_prefix("unknown variant "))
    else {
        return message.to_string();
    };
    let names = ticked(rest);
    let Some((given, expected)) = names.split_first() else {
        return message.to_string();
    };
    let best = expected
        .iter()
        .map(|e| (strsim::levenshtein(given, e), e))
        .min_by_key(|(d, _)| *d);
    match best {
        Some((d, e)) if d <= (given.chars().count() / 2).max(2) => {
            format!("{message} (did you mean `{e}`?)")
        }
        _ => message.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_are_found_by_dotted_path() {
        let text = "name = \"t\"\n[ego]\nspeed_kmh = 4\n[[pedestrian]]\nspeed_kmh = 1\n[[pedestrian]]\n  speed_kmh = 2\n";
        assert_eq!(locate(text, "ego.speed_kmh"), Some((3, 13)));
        assert_eq!(locate(text, "pedestrian.1.speed_kmh"), Some((7, 15)));
        assert_eq!(locate(text, "name"), Some((1, 8)));
        assert_eq!(locate(text, "vehicle.0"), None);
    }

    #[test]
    fn near_misses_get_a_suggestion() {
        let m = with_suggestion("unknown field `sped_kmh`, expected one of `speed_kmh`, `walker`");
        assert!(m.ends_with("(did you mean `speed_kmh`?)"), "{m}");
        let m = with_suggestion("unknown field `colour`, expected `name` or `map`");
        assert!(!m.contains("did you mean"), "{m}");
    }
}

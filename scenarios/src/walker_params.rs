//! Parameter files of the headed walker (`crossloop fit --out walker.toml`; `--params FILE`):
//! TOML with every key of `WalkerParams`, unknown keys and non-physical values refused at their
//! line and column.

use std::path::Path;

use crossloop_sim::agents::walker::WalkerParams;
use crossloop_sim::limits;

use crate::format::{ScenarioError, locate};

/// Largest parameter file read (bytes).
const MAX_PARAMS_FILE_BYTES: u64 = 1 << 20;

/// Parses parameter-file text; `path` names the source in errors.
pub fn parse(text: &str, path: &Path) -> Result<WalkerParams, ScenarioError> {
    let p: WalkerParams = toml::from_str(text).map_err(|e| locate::parse_error(&e, text, path))?;
    p.check()
        .map_err(|(field, message)| ScenarioError::Invalid {
            path: path.to_path_buf(),
            line_col: locate::locate(text, field),
            field: field.to_string(),
            message,
        })?;
    Ok(p)
}

/// Reads and checks a parameter file.
pub fn load(path: &Path) -> Result<WalkerParams, ScenarioError> {
    let text = limits::read_text(path, MAX_PARAMS_FILE_BYTES).map_err(ScenarioError::File)?;
    parse(&text, path)
}

/// The parameters as a file's text, with `comment` lines first.
pub fn to_text(p: &WalkerParams, comment: &str) -> Result<String, toml::ser::Error> {
    let mut text: String = comment.lines().map(|l| format!("# {l}\n")).collect();
    text.push_str(&toml::to_string(p)?);
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn files_round_trip_and_bad_keys_or_values_are_located() {
        let p = WalkerParams::default();
        let text = to_text(&p, "fitted here").expect("text");
        assert!(text.starts_with("# fitted here\n"));
        assert_eq!(parse(&text, Path::new("w.toml")).expect("parses"), p);
        let typo = text.replace("turn_tau_s", "turn_tau");
        let e = parse(&typo, Path::new("w.toml"))
            .expect_err("unknown key")
            .to_string();
        assert!(e.starts_with("w.toml:") && e.contains("turn_tau"), "{e}");
        let negative = text.replace(
            &format!("turn_tau_s = {}", p.turn_tau_s),
            &format!("turn_tau_s = -{}", p.turn_tau_s),
        );
        assert_ne!(negative, text);
        let e = parse(&negative, Path::new("w.toml"))
            .expect_err("negative")
            .to_string();
        let line = negative
            .lines()
            .position(|l| l.starts_with("turn_tau_s"))
            .expect("key")
            + 1;
        assert!(
            e.starts_with(&format!("w.toml:{line}:14: turn_tau_s:")),
            "{e}"
        );
        let fast = text.replace(
            &format!("speed_mean_mps = {}", p.speed_mean_mps),
            "speed_mean_mps = 20.0",
        );
        assert_ne!(fast, text);
        let e = parse(&fast, Path::new("w.toml"))
            .expect_err("too fast")
            .to_string();
        assert!(e.contains("speed_mean_mps") && e.contains("45 km/h"), "{e}");
    }
}

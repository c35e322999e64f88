//! Built-in scenarios (`builtin:NAME`), written in the scenario format itself.

use std::path::Path;

use crate::format::{Scenario, ScenarioError};

/// The built-in crossing demo: ego at 40 km/h on the straight road, an adult crossing at 5 km/h
/// on the mid-block crosswalk, entering the ego's lane as the ego approaches.
pub const CROSSING_DEMO: &str = r#"
name = "crossing_demo"
map = "builtin:straight_crosswalk"
duration_s = 30.0
seed = 1

[ego]
start = [20.0, -1.75]
goal = [190.0, -1.75]
speed_kmh = 40.0

[[pedestrian]]
waypoints = [[100.0, -8.0], [100.0, 8.0]]
speed_kmh = 5.0
spawn_s = 2.0
speed_jitter_kmh = 1.0
spawn_jitter_s = 1.0
"#;

/// Names of the built-in scenarios.
pub const NAMES: &[&str] = &["crossing_demo"];

/// Loads a built-in scenario by name (with or without the `builtin:` prefix).
pub fn load(name: &str) -> Result<Scenario, ScenarioError> {
    let short = name.strip_prefix("builtin:").unwrap_or(name);
    let text = match short {
        "crossing_demo" => CROSSING_DEMO,
        _ => {
            return Err(ScenarioError::Invalid {
                path: name.into(),
                line_col: None,
                field: "name".into(),
                message: format!("unknown built-in scenario (known: {})", NAMES.join(", ")),
            });
        }
    };
    Scenario::parse(text, Path::new(&format!("builtin:{short}")))
}

/// Loads `arg` as a built-in scenario if it starts with `builtin:`, else as a file.
pub fn resolve(arg: &str) -> Result<Scenario, ScenarioError> {
    if arg.starts_with("builtin:") {
        load(arg)
    } else {
        Scenario::load(Path::new(arg))
    }
}

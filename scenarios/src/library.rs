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

/// The prediction library (`scenarios/library/prediction/`), built in as
/// `builtin:prediction/NAME`; `builtin:prediction` names them all.
pub const PREDICTION: &[(&str, &str)] = &[
    (
        "accelerator",
        include_str!("../library/prediction/accelerator.toml"),
    ),
    (
        "crosswalk_turner",
        include_str!("../library/prediction/crosswalk_turner.toml"),
    ),
    (
        "gap_taker",
        include_str!("../library/prediction/gap_taker.toml"),
    ),
    (
        "group_lagger",
        include_str!("../library/prediction/group_lagger.toml"),
    ),
    (
        "hesitator",
        include_str!("../library/prediction/hesitator.toml"),
    ),
    (
        "kerb_stopper",
        include_str!("../library/prediction/kerb_stopper.toml"),
    ),
    (
        "parked_jaywalker",
        include_str!("../library/prediction/parked_jaywalker.toml"),
    ),
    ("turner", include_str!("../library/prediction/turner.toml")),
];

/// Names of the built-in scenarios: the crossing demo, `prediction` (all of the prediction
/// library) and `prediction/NAME` for each of its files.
pub fn names() -> Vec<String> {
    ["crossing_demo", "prediction"]
        .into_iter()
        .map(String::from)
        .chain(PREDICTION.iter().map(|(n, _)| format!("prediction/{n}")))
        .collect()
}

/// `builtin:prediction` as its files' names; any other name as it is.
pub fn expand(name: &str) -> Vec<String> {
    if name == "builtin:prediction" {
        PREDICTION
            .iter()
            .map(|(n, _)| format!("builtin:prediction/{n}"))
            .collect()
    } else {
        vec![name.to_string()]
    }
}

/// Loads a built-in scenario by name (with or without the `builtin:` prefix).
pub fn load(name: &str) -> Result<Scenario, ScenarioError> {
    let short = name.strip_prefix("builtin:").unwrap_or(name);
    let prediction = short
        .strip_prefix("prediction/")
        .and_then(|n| PREDICTION.iter().find(|(k, _)| *k == n));
    let text = match (short, prediction) {
        ("crossing_demo", _) => CROSSING_DEMO,
        (_, Some((_, text))) => text,
        ("prediction", _) => {
            return Err(ScenarioError::Invalid {
                path: name.into(),
                line_col: None,
                field: "name".into(),
                message: format!(
                    "the whole prediction library (for `batch` and `study`); one of its files: {}",
                    names()[2..].join(", ")
                ),
            });
        }
        _ => {
            return Err(ScenarioError::Invalid {
                path: name.into(),
                line_col: None,
                field: "name".into(),
                message: format!("unknown built-in scenario (known: {})", names().join(", ")),
            });
        }
    };
    Scenario::parse(text, Path::new(&format!("builtin:{short}")))
}

/// Loads `arg` as a built-in scenario if it starts with `builtin:`, an AV2 scenario parquet
/// (`*.parquet`, with the map beside it) as a replayed log, an OpenSCENARIO `.xosc` converted,
/// else as a scenario file.
pub fn resolve(arg: &str) -> Result<Scenario, ScenarioError> {
    if arg.starts_with("builtin:") {
        load(arg)
    } else if arg.ends_with(".parquet") {
        crate::replay::scenario_for(Path::new(arg), None)
    } else if crate::osc::is_openscenario(Path::new(arg)) {
        crate::osc::scenario_for(Path::new(arg))
    } else {
        Scenario::load(Path::new(arg))
    }
}

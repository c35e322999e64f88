//! One module per subcommand.

pub mod bench;
pub mod compare;
pub mod eval;
pub mod map;
pub mod model;
pub mod render;
pub mod run;
pub mod soak;

use std::path::PathBuf;

use crossloop_scenarios::Scenario;

/// The files a scenario reads: the scenario file itself and its map file (not built-ins).
pub fn inputs_of(scenario: &Scenario) -> Vec<PathBuf> {
    let mut files = Vec::new();
    if !scenario.source.to_string_lossy().starts_with("builtin:") {
        files.push(scenario.source.clone());
    }
    if !scenario.map.starts_with("builtin:") {
        files.push(crossloop_scenarios::runner::map_path(scenario));
    }
    files
}

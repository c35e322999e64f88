//! One module per subcommand.

pub mod batch;
pub mod bench;
pub mod compare;
pub mod eval;
pub mod map;
pub mod model;
pub mod render;
pub mod run;
pub mod schema;
pub mod soak;
pub mod study;

use std::path::{Path, PathBuf};

use crossloop_scenarios::Scenario;

/// The files a run of `scenario` reads: the scenario file, its map file (not built-ins) and the
/// weights, if given.
pub fn inputs_of(scenario: &Scenario, weights: Option<&Path>) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = weights.map(Path::to_path_buf).into_iter().collect();
    if !scenario.source.to_string_lossy().starts_with("builtin:") {
        files.push(scenario.source.clone());
    }
    if !scenario.map.starts_with("builtin:") {
        files.push(crossloop_scenarios::runner::map_path(scenario));
    }
    files
}

/// Sets the `--perception` overrides of `scenario` (applied to every variant); checks them on the
/// scenario as written.
pub fn with_perception(mut scenario: Scenario, spec: Option<&str>) -> anyhow::Result<Scenario> {
    let Some(spec) = spec else {
        return Ok(scenario);
    };
    scenario.overrides = crossloop_scenarios::format::perception_overrides(spec)
        .map_err(|m| anyhow::anyhow!("--perception {spec}: {m}"))?;
    scenario.overridden()?;
    Ok(scenario)
}

//! One module per subcommand.

pub mod batch;
pub mod bench;
pub mod chart;
pub mod compare;
pub mod convert;
pub mod dataset;
pub mod eval;
pub mod fit;
pub mod foxglove;
pub mod map;
pub mod model;
pub mod plot;
pub mod realism;
pub mod render;
pub mod run;
pub mod schema;
pub mod soak;
pub mod study;
pub mod train;
pub mod viewer;

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Duration;

use crossloop_scenarios::{PlannerChoice, Registry, Scenario};

/// The planners and predictors known by name in this process.
static REGISTRY: OnceLock<Registry> = OnceLock::new();

/// Sets the registry the commands use (the first call wins).
pub fn set_registry(registry: Registry) {
    let _ = REGISTRY.set(registry);
}

/// The registry the commands use.
pub fn registry() -> &'static Registry {
    REGISTRY.get_or_init(Registry::new)
}

/// The `--planner` choice, if given: built-in, `exec:…` (answering within `peer_timeout_s`) or
/// registered.
pub fn planner_choice(
    name: Option<&str>,
    peer_timeout_s: f64,
) -> anyhow::Result<Option<PlannerChoice>> {
    let Some(name) = name else { return Ok(None) };
    compare::check_peer_timeout(peer_timeout_s)?;
    Ok(Some(registry().planner_choice(
        name,
        Duration::from_secs_f64(peer_timeout_s),
    )?))
}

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
    if let Some(r) = &scenario.replay {
        files.push(crossloop_scenarios::replay::log_path(scenario, r));
    }
    files
}

/// What a run keeps beyond its report's metrics and trajectories.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Record {
    /// Every prediction and planned speed profile, and the ego's per-tick series: the data of
    /// `crossloop replay` and `crossloop plot`.
    Predictions,
}

/// Options of the agents' models and of a replayed AV2 log (a `scenario_*.parquet`, or a file
/// with `[replay]`).
#[derive(clap::Args, Clone, Debug, Default)]
pub struct ReplayArgs {
    /// The model of the pedestrians that walk waypoints, instead of the scenario's
    /// `pedestrian_model`: legs (straight legs at constant speed) or headed (the walker fitted
    /// to AV2 pedestrians, docs/realism.md); scripted pedestrians keep their profiles.
    #[arg(long, value_parser = ["legs", "headed"])]
    pub pedestrian_model: Option<String>,
    /// Replayed logs: the ego driven by the planner from the AV's first state, or the AV replayed
    /// as logged (a fidelity check).
    #[arg(long, value_name = "planner|log")]
    pub ego: Option<String>,
    /// Replayed logs: other agents as logged, logged vehicles as IDM drivers once they move
    /// (reactive-vehicles), or pedestrians handed to the pedestrian model too (reactive).
    #[arg(long, value_name = "log|reactive-vehicles|reactive")]
    pub agents: Option<String>,
    /// Replayed logs: time from which agents are handed to the models (s).
    #[arg(long, value_name = "SECONDS")]
    pub reactive_from: Option<f64>,
    /// Replayed logs: skip (and report) logs with fewer pedestrians within 20 m of the AV's path.
    #[arg(long, value_name = "N")]
    pub min_pedestrians: Option<usize>,
}

impl ReplayArgs {
    /// The `[replay]` overrides these options set.
    fn overrides(&self) -> Vec<(String, toml::Value)> {
        let mut out: Vec<(String, toml::Value)> = Vec::new();
        if let Some(e) = &self.ego {
            out.push(("replay.ego".into(), e.clone().into()));
        }
        if let Some(a) = &self.agents {
            out.push(("replay.agents".into(), a.clone().into()));
        }
        if let Some(t) = self.reactive_from {
            out.push(("replay.reactive_from_s".into(), t.into()));
        }
        if let Some(n) = self.min_pedestrians {
            out.push(("replay.min_pedestrians".into(), (n as i64).into()));
        }
        out
    }
}

/// Loads `arg` (a scenario file, `builtin:NAME`, or an AV2 `scenario_*.parquet` on `map`, default
/// the map beside it) with the `--perception` and replay overrides (applied to every variant;
/// checked on the scenario as written). Replay options on a scenario without a log are an error
/// when `strict`, else ignored (a batch of mixed files).
pub fn load_scenario(
    arg: &str,
    map: Option<&Path>,
    perception: Option<&str>,
    replay: &ReplayArgs,
    strict: bool,
) -> anyhow::Result<Scenario> {
    let mut scenario = match map {
        Some(m) => {
            anyhow::ensure!(
                arg.ends_with(".parquet"),
                "--map is for an AV2 scenario parquet, and {arg} is not one"
            );
            crossloop_scenarios::replay::scenario_for(Path::new(arg), Some(m))?
        }
        None => crossloop_scenarios::library::resolve(arg)?,
    };
    if let Some(spec) = perception {
        scenario.overrides = crossloop_scenarios::format::perception_overrides(spec)
            .map_err(|m| anyhow::anyhow!("--perception {spec}: {m}"))?;
    }
    if let Some(m) = &replay.pedestrian_model {
        scenario
            .overrides
            .push(("pedestrian_model".into(), m.clone().into()));
    }
    let replay = replay.overrides();
    if scenario.replay.is_some() {
        scenario.overrides.extend(replay);
    } else if strict && !replay.is_empty() {
        anyhow::bail!(
            "--ego, --agents, --reactive-from and --min-pedestrians are for replayed logs, and {arg} is not one"
        );
    }
    scenario.overridden()?;
    Ok(scenario)
}

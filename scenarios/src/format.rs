//! The scenario file (TOML). Speeds are km/h in the file and m/s everywhere else: converted once,
//! here. Unknown keys are errors.
//!
//! ```toml
//! name = "crossing_demo"
//! map = "builtin:straight_crosswalk"   # or a path to an AV2 map JSON, relative to this file
//! duration_s = 15.0
//! seed = 1
//!
//! [ego]
//! start = [20.0, -1.75]
//! goal = [190.0, -1.75]
//! speed_kmh = 40.0
//!
//! [[pedestrian]]
//! waypoints = [[100.0, -8.0], [100.0, 8.0]]
//! speed_kmh = 5.0
//! spawn_s = 2.0
//! kerb_wait = { at_waypoint = 0, min_gap_s = 3.0 }   # optional; startup_s drawn if absent
//! # or: walker = "adult" (child, elderly, runner) instead of speed_kmh, speed drawn per seed
//! # hesitate = { at_waypoint = 1, wait_s = 2.0, then = "return" }   # optional
//!
//! [[vehicle]]
//! start = [190.0, 1.75]
//! goal = [10.0, 1.75]
//! speed_kmh = 30.0
//! attentive = true
//! reaction_time_s = 1.0   # optional
//! ```

use std::path::{Path, PathBuf};

pub use crossloop_sim::agents::pedestrian::Walker;
use crossloop_sim::limits::{self, MAX_COORD_M, coord_ok};
use serde::Deserialize;

/// Converts km/h (file edge) to m/s.
pub fn kmh_to_mps(kmh: f64) -> f64 {
    kmh / 3.6
}

/// Errors of reading or validating a scenario.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read, or is not a regular file of at most 16 MiB (names the file).
    #[error(transparent)]
    File(crossloop_sim::SimError),
    /// TOML syntax, an unknown key or a wrong type (the message gives line and column).
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What the parser said.
        message: String,
    },
    /// A value out of range.
    #[error("{path}: {field}: {message}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// Dotted field path, e.g. `pedestrian.0.speed_kmh`.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// The map or a spawn could not be set up.
    #[error("{path}: {source}")]
    Sim {
        /// The scenario file.
        path: PathBuf,
        /// The underlying error.
        source: crossloop_sim::SimError,
    },
}

/// The ego's start, goal and speed.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EgoEntry {
    /// Start position (world frame, m); snapped to the nearest lane.
    pub start: [f64; 2],
    /// Goal position (m).
    pub goal: [f64; 2],
    /// Initial and cruise speed (km/h).
    pub speed_kmh: f64,
}

/// Gap acceptance at a kerb.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct KerbWaitEntry {
    /// Index of the kerb waypoint.
    pub at_waypoint: usize,
    /// Smallest accepted gap (s).
    pub min_gap_s: f64,
    /// Start-up and safety time added to the time to clear a vehicle's path (s); drawn per
    /// pedestrian (normal, 2.0 ± 0.5 s) when absent.
    pub startup_s: Option<f64>,
}

/// A pedestrian.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PedestrianEntry {
    /// Waypoints (m); the first is the start.
    pub waypoints: Vec<[f64; 2]>,
    /// Walking speed (km/h); or give `walker` to draw one.
    pub speed_kmh: Option<f64>,
    /// Kind of walker whose speed is drawn per seed (`adult`, `child`, `elderly`, `runner`).
    pub walker: Option<Walker>,
    /// Spawn time (s).
    #[serde(default)]
    pub spawn_s: f64,
    /// Per-seed uniform jitter of the speed, ± this much (km/h).
    #[serde(default)]
    pub speed_jitter_kmh: f64,
    /// Per-seed uniform jitter of the spawn time, ± this much (s).
    #[serde(default)]
    pub spawn_jitter_s: f64,
    /// Optional gap acceptance.
    pub kerb_wait: Option<KerbWaitEntry>,
    /// Optional stop on the way.
    pub hesitate: Option<HesitateEntry>,
}

/// A stop on the way: stand at a waypoint, then go on or turn back.
#[derive(Clone, Copy, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct HesitateEntry {
    /// Index of the waypoint where the pedestrian stops (before the last).
    pub at_waypoint: usize,
    /// How long it stands (s); drawn per seed (uniform 1…3 s) when absent.
    pub wait_s: Option<f64>,
    /// What it does then.
    #[serde(default)]
    pub then: AfterHesitation,
}

/// What a hesitating pedestrian does after standing.
#[derive(Clone, Copy, Debug, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum AfterHesitation {
    /// Walk on.
    #[default]
    Continue,
    /// Turn back to where it started.
    Return,
}

/// Another vehicle.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct VehicleEntry {
    /// Start (m).
    pub start: [f64; 2],
    /// Goal (m).
    pub goal: [f64; 2],
    /// Speed (km/h).
    pub speed_kmh: f64,
    /// Spawn time (s).
    #[serde(default)]
    pub spawn_s: f64,
    /// Whether the driver brakes for pedestrians and waits for right of way.
    #[serde(default = "yes")]
    pub attentive: bool,
    /// Driver reaction time (s).
    #[serde(default = "default_reaction_s")]
    pub reaction_time_s: f64,
}

fn default_reaction_s() -> f64 {
    crossloop_sim::agents::vehicle::IdmDriver::default().reaction_time_s
}

fn yes() -> bool {
    true
}

fn default_dt() -> f64 {
    0.1
}

/// A scenario as written in its file.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name, used in reports.
    pub name: String,
    /// `builtin:NAME` or a path to an AV2 map JSON.
    pub map: String,
    /// Simulated duration (s).
    pub duration_s: f64,
    /// Seed of every random draw.
    #[serde(default)]
    pub seed: u64,
    /// Tick length (s).
    #[serde(default = "default_dt")]
    pub dt_s: f64,
    /// The ego.
    pub ego: Option<EgoEntry>,
    /// Pedestrians.
    #[serde(default)]
    pub pedestrian: Vec<PedestrianEntry>,
    /// Other vehicles.
    #[serde(default)]
    pub vehicle: Vec<VehicleEntry>,
    /// Directory that relative map paths are resolved against.
    #[serde(skip)]
    pub base_dir: PathBuf,
    /// Where the scenario came from (a path or `builtin:NAME`).
    #[serde(skip)]
    pub source: PathBuf,
}

impl Scenario {
    /// Reads and validates a scenario file.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let text = limits::read_text(path, limits::MAX_SCENARIO_FILE_BYTES)
            .map_err(ScenarioError::File)?;
        let mut s = Self::parse(&text, path)?;
        s.base_dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        Ok(s)
    }

    /// Parses and validates scenario TOML; `path` names the source in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ScenarioError> {
        let mut s: Scenario = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        s.source = path.to_path_buf();
        s.validate()?;
        Ok(s)
    }

    /// Checks a simulated duration against the tick length and the limits (docs/limits.md).
    pub fn check_duration(&self, duration_s: f64) -> Result<(), ScenarioError> {
        let bad = |message: String| ScenarioError::Invalid {
            path: self.source.clone(),
            field: "duration_s".into(),
            message,
        };
        if !(duration_s.is_finite() && duration_s > 0.0) {
            return Err(bad("must be a positive number of seconds".into()));
        }
        if duration_s > limits::MAX_DURATION_S {
            return Err(bad(format!(
                "{duration_s} s is over the limit of {} s",
                limits::MAX_DURATION_S
            )));
        }
        let ticks = (duration_s / self.dt_s).round();
        if ticks > limits::MAX_TICKS as f64 {
            return Err(bad(format!(
                "{ticks} ticks at dt_s = {} is over the limit of {} ticks",
                self.dt_s,
                limits::MAX_TICKS
            )));
        }
        let agents =
            (usize::from(self.ego.is_some()) + self.pedestrian.len() + self.vehicle.len()) as f64;
        if ticks * agents > limits::MAX_RECORDED_STATES as f64 {
            return Err(bad(format!(
                "{ticks} ticks × {agents} agents is over the limit of {} recorded states",
                limits::MAX_RECORDED_STATES
            )));
        }
        Ok(())
    }

    fn validate(&self) -> Result<(), ScenarioError> {
        let bad = |field: String, message: &str| ScenarioError::Invalid {
            path: self.source.clone(),
            field,
            message: message.into(),
        };
        let pt_ok = |p: &[f64; 2]| p.iter().all(|v| coord_ok(*v));
        let far = format!("must be finite and within ±{MAX_COORD_M} m");
        let speed_ok =
            |kmh: f64, max_mps: f64| kmh.is_finite() && kmh >= 0.0 && kmh_to_mps(kmh) <= max_mps;
        let vmax = limits::MAX_VEHICLE_SPEED_MPS;
        let pmax = limits::MAX_PEDESTRIAN_SPEED_MPS;
        let time_ok = |t: f64| t.is_finite() && (0.0..=limits::MAX_DURATION_S).contains(&t);
        if !(self.dt_s.is_finite() && self.dt_s >= limits::MIN_DT_S && self.dt_s <= 1.0) {
            return Err(bad(
                "dt_s".into(),
                &format!("must be in [{}, 1] s", limits::MIN_DT_S),
            ));
        }
        let agents = usize::from(self.ego.is_some()) + self.pedestrian.len() + self.vehicle.len();
        if agents > limits::MAX_AGENTS {
            return Err(bad(
                "pedestrian".into(),
                &format!(
                    "{agents} agents is over the limit of {}",
                    limits::MAX_AGENTS
                ),
            ));
        }
        self.check_duration(self.duration_s)?;
        if let Some(e) = &self.ego {
            if !pt_ok(&e.start) || !pt_ok(&e.goal) {
                return Err(bad("ego".into(), &format!("start and goal {far}")));
            }
            if !speed_ok(e.speed_kmh, vmax) {
                return Err(bad(
                    "ego.speed_kmh".into(),
                    &format!("must be a speed in [0, {:.0}] km/h", vmax * 3.6),
                ));
            }
        }
        for (i, p) in self.pedestrian.iter().enumerate() {
            if p.waypoints.is_empty() || p.waypoints.len() > limits::MAX_POLYLINE_POINTS {
                return Err(bad(
                    format!("pedestrian.{i}.waypoints"),
                    &format!("needs 1 to {} waypoints", limits::MAX_POLYLINE_POINTS),
                ));
            }
            if !p.waypoints.iter().all(pt_ok) {
                return Err(bad(
                    format!("pedestrian.{i}.waypoints"),
                    &format!("every waypoint {far}"),
                ));
            }
            match (p.speed_kmh, p.walker) {
                (Some(v), None) if speed_ok(v, pmax) => {}
                (None, Some(_)) => {}
                (Some(_), Some(_)) | (None, None) => {
                    return Err(bad(
                        format!("pedestrian.{i}"),
                        "give speed_kmh or walker (adult, child, elderly, runner), one of them",
                    ));
                }
                (Some(_), None) => {
                    return Err(bad(
                        format!("pedestrian.{i}.speed_kmh"),
                        &format!("must be a speed in [0, {:.0}] km/h", pmax * 3.6),
                    ));
                }
            }
            let bad_stop = p.hesitate.is_some_and(|h| {
                h.at_waypoint + 1 >= p.waypoints.len()
                    || h.wait_s
                        .is_some_and(|t| !(t.is_finite() && (0.0..=60.0).contains(&t)))
            });
            if bad_stop {
                return Err(bad(
                    format!("pedestrian.{i}.hesitate"),
                    "at_waypoint must name a waypoint before the last; wait_s in [0, 60] s",
                ));
            }
            if !time_ok(p.spawn_s) {
                return Err(bad(
                    format!("pedestrian.{i}.spawn_s"),
                    &format!("must be in [0, {}] s", limits::MAX_DURATION_S),
                ));
            }
            if !(speed_ok(p.speed_jitter_kmh, pmax) && time_ok(p.spawn_jitter_s)) {
                return Err(bad(
                    format!("pedestrian.{i}"),
                    "speed_jitter_kmh and spawn_jitter_s must be finite, ≥ 0 and within the speed and duration limits",
                ));
            }
            let bad_wait = p.kerb_wait.is_some_and(|k| {
                k.at_waypoint + 1 >= p.waypoints.len()
                    || !(k.min_gap_s.is_finite() && (0.0..=60.0).contains(&k.min_gap_s))
                    || k.startup_s
                        .is_some_and(|t| !(t.is_finite() && (0.0..=30.0).contains(&t)))
            });
            if bad_wait {
                return Err(bad(
                    format!("pedestrian.{i}.kerb_wait"),
                    "at_waypoint must name a waypoint before the last; min_gap_s in [0, 60] s; startup_s in [0, 30] s",
                ));
            }
        }
        for (i, v) in self.vehicle.iter().enumerate() {
            if !pt_ok(&v.start) || !pt_ok(&v.goal) {
                return Err(bad(
                    format!("vehicle.{i}"),
                    &format!("start and goal {far}"),
                ));
            }
            if !speed_ok(v.speed_kmh, vmax) {
                return Err(bad(
                    format!("vehicle.{i}.speed_kmh"),
                    &format!("must be a speed in [0, {:.0}] km/h", vmax * 3.6),
                ));
            }
            if !time_ok(v.spawn_s) {
                return Err(bad(
                    format!("vehicle.{i}.spawn_s"),
                    &format!("must be in [0, {}] s", limits::MAX_DURATION_S),
                ));
            }
            if !(v.reaction_time_s.is_finite() && (0.0..=3.0).contains(&v.reaction_time_s)) {
                return Err(bad(
                    format!("vehicle.{i}.reaction_time_s"),
                    "must be in [0, 3] s",
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_err(text: &str, expect: &str) {
        let msg = match Scenario::parse(text, Path::new("s.toml")) {
            Ok(_) => panic!("expected an error with `{expect}`"),
            Err(e) => e.to_string(),
        };
        assert!(msg.contains("s.toml") && msg.contains(expect), "{msg}");
    }

    const HEAD: &str = "name = \"t\"\nmap = \"builtin:straight_crosswalk\"\nduration_s = 5.0\n";

    #[test]
    fn bad_scenarios_are_clear_errors() {
        check_err("name = ", "line 1");
        check_err(&format!("{HEAD}colour = 3\n"), "unknown field `colour`");
        check_err(
            &format!("{HEAD}[ego]\nstart=[0.0,0.0]\ngoal=[1.0,0.0]\nspeed_kmh=-4.0\n"),
            "ego.speed_kmh",
        );
        check_err(
            &format!("{HEAD}[[pedestrian]]\nwaypoints=[]\nspeed_kmh=5.0\n"),
            "pedestrian.0.waypoints",
        );
        check_err(
            &format!("{HEAD}[[pedestrian]]\nwaypoints=[[0.0,nan]]\nspeed_kmh=5.0\n"),
            "pedestrian.0.waypoints",
        );
        check_err(&HEAD.replace("5.0", "0.0"), "duration_s");
    }

    #[test]
    fn speeds_are_converted_once() {
        assert!((kmh_to_mps(36.0) - 10.0).abs() < 1e-12);
    }
}

//! The scenario file (TOML). Speeds are km/h in the file and m/s everywhere else: converted once,
//! here. Unknown keys are errors (with a "did you mean"); every error names file:line:col.
//! The reference of every key: `docs/scenarios.md`.
//!
//! ```toml
//! name = "crossing_demo"
//! map = "builtin:straight_crosswalk"   # or a path to an AV2 map JSON, relative to this file
//! duration_s = 15.0
//! seed = 1
//!
//! [ego]
//! start = [20.0, -1.75]                # or { lane = 1000, s = 20.0 }
//! goal = [190.0, -1.75]                # or route = [1000, 1001, 1002]
//! speed_kmh = 40.0
//!
//! [[pedestrian]]
//! waypoints = [[100.0, -8.0], [100.0, 8.0]]   # or { crosswalk = 1, side = "near", offset = -1 }
//! speed_kmh = 5.0
//! spawn_s = 2.0
//! kerb_wait = { at_waypoint = 0, min_gap_s = 3.0 }   # optional; startup_s drawn if absent
//! # or: walker = "adult" (child, elderly, runner) instead of speed_kmh, speed drawn per seed
//! # hesitate = { at_waypoint = 1, wait_s = 2.0, then = "return" }   # optional
//! # speed_change = { at_waypoint = 1, speed_kmh = 11.0 }   # optional: runs from waypoint 1 on
//! # walk_on = { distance_m = 30.0, turn = "left" }   # optional: along the sidewalk, then leaves
//! # start = { when = "sync", impact_pct = 50 }   # with motion = "scripted"
//!
//! [[vehicle]]
//! start = [190.0, 1.75]
//! goal = [10.0, 1.75]
//! speed_kmh = 30.0
//! attentive = true
//! reaction_time_s = 1.0   # optional
//!
//! [sweep]
//! "ego.speed_kmh" = "10..60 step 10"
//!
//! [expect]
//! no_collision = true
//! ```

pub mod crowd;
pub mod locate;
pub mod position;
pub mod sweep;

use std::path::{Path, PathBuf};

pub use crossloop_sim::agents::pedestrian::Walker;
use crossloop_sim::limits::{self, MAX_COORD_M};
pub use crossloop_sim::perception::SensorModel;
pub use position::{Position, Side};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::ncap::Band;

/// Most variants one scenario file may sweep to.
pub const MAX_VARIANTS: usize = 10_000;
/// Most points an `[ncap]` family may carry (a whole Euro NCAP protocol is worth under 100).
pub const MAX_NCAP_POINTS: f64 = 1_000.0;

/// Converts km/h (file edge) to m/s.
pub fn kmh_to_mps(kmh: f64) -> f64 {
    kmh / 3.6
}

/// `":line:col"`, or nothing.
fn at(line_col: &Option<(usize, usize)>) -> String {
    line_col.map_or_else(String::new, |(l, c)| format!(":{l}:{c}"))
}

/// The variant-name part of command-line overrides (`perception=realistic,noise_m=0.2`).
fn override_label(overrides: &[(String, toml::Value)]) -> String {
    let parts: Vec<(String, toml::Value)> = overrides
        .iter()
        .map(|(k, v)| match v.as_table().and_then(|t| t.get("preset")) {
            Some(p) if v.as_table().is_some_and(|t| t.len() == 1) => (k.clone(), p.clone()),
            _ => (k.clone(), v.clone()),
        })
        .collect();
    sweep::label(&parts)
}

/// Command-line overrides of the `[perception]` section: `perfect` or `realistic` (the whole
/// section becomes that preset), or `KEY=VALUE,…` (keys of the section, values in TOML).
pub fn perception_overrides(spec: &str) -> Result<Vec<(String, toml::Value)>, String> {
    let spec = spec.trim();
    if matches!(spec, "perfect" | "realistic") {
        let mut t = toml::Table::new();
        t.insert("preset".into(), toml::Value::String(spec.into()));
        return Ok(vec![("perception".into(), toml::Value::Table(t))]);
    }
    spec.split(',')
        .map(|kv| {
            let (k, v) = kv.split_once('=').ok_or_else(|| {
                format!("`{kv}`: give perfect, realistic or KEY=VALUE,… (e.g. noise_m=0.2)")
            })?;
            let value =
                sweep::parse_value(v).unwrap_or_else(|| toml::Value::String(v.trim().to_string()));
            Ok((format!("perception.{}", k.trim()), value))
        })
        .collect()
}

/// Errors of reading or validating a scenario.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read, or is not a regular file of at most 4 MiB (names the file).
    #[error(transparent)]
    File(crossloop_sim::SimError),
    /// TOML syntax, an unknown key or a wrong type.
    #[error("{}{}: {message}", path.display(), at(line_col))]
    Parse {
        /// The file.
        path: PathBuf,
        /// Line and column (1-based).
        line_col: Option<(usize, usize)>,
        /// What the parser said.
        message: String,
    },
    /// A value out of range, an unknown map id, or an impossible trigger.
    #[error("{}{}: {field}: {message}", path.display(), at(line_col))]
    Invalid {
        /// The file.
        path: PathBuf,
        /// Line and column of the field (1-based), when it is in the file.
        line_col: Option<(usize, usize)>,
        /// Dotted field path, e.g. `pedestrian.0.speed_kmh`.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// A replayed log left out by a filter (not a failure).
    #[error("{}: skipped: {reason}", path.display())]
    Skipped {
        /// The log.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// The map or a spawn could not be set up.
    #[error("{}: {source}", path.display())]
    Sim {
        /// The scenario file.
        path: PathBuf,
        /// The underlying error.
        source: crossloop_sim::SimError,
    },
}

/// The ego planner.
#[derive(Clone, Copy, Debug, Deserialize, JsonSchema, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum PlannerName {
    /// Pure pursuit + IDM on current observations.
    Baseline,
    /// Speed profiles checked against the predictor's futures.
    Predictive,
    /// Holds its speed along the route and reacts to nothing (the no-AEB reference).
    Cruise,
}

/// A predictor for the loop.
#[derive(
    Clone, Copy, Debug, Deserialize, JsonSchema, Serialize, PartialEq, Eq, PartialOrd, Ord,
)]
#[serde(rename_all = "snake_case")]
pub enum PredictorName {
    /// No prediction.
    None,
    /// Constant velocity.
    Cvm,
    /// Snapshot.
    Snapshot,
    /// The realised future (a first pass without prediction).
    Oracle,
}

impl PlannerName {
    /// Every name.
    pub const ALL: [PlannerName; 3] = [
        PlannerName::Baseline,
        PlannerName::Predictive,
        PlannerName::Cruise,
    ];

    /// The name as written.
    pub fn as_str(self) -> &'static str {
        match self {
            PlannerName::Baseline => "baseline",
            PlannerName::Predictive => "predictive",
            PlannerName::Cruise => "cruise",
        }
    }
}

impl PredictorName {
    /// Every name, in report order.
    pub const ALL: [PredictorName; 4] = [
        PredictorName::None,
        PredictorName::Cvm,
        PredictorName::Snapshot,
        PredictorName::Oracle,
    ];

    /// The name as written.
    pub fn as_str(self) -> &'static str {
        match self {
            PredictorName::None => "none",
            PredictorName::Cvm => "cvm",
            PredictorName::Snapshot => "snapshot",
            PredictorName::Oracle => "oracle",
        }
    }
}

/// Planner settings a scenario may change (the rest keep their defaults).
#[derive(Clone, Copy, Debug, Default, Deserialize, JsonSchema, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PlannerParams {
    /// Prediction-aware planner: clearance to a predicted pedestrian (m).
    pub margin_m: Option<f64>,
    /// Prediction-aware planner: largest deceleration (m/s²).
    pub max_decel_mps2: Option<f64>,
    /// Comfortable deceleration (m/s²), both planners.
    pub comfort_decel_mps2: Option<f64>,
    /// Prediction-aware planner: delay before a command takes effect (s).
    pub reaction_latency_s: Option<f64>,
    /// Prediction-aware planner: age of the predictions it plans on — a predictor slower than
    /// the tick (s; rounded to ticks).
    pub prediction_latency_s: Option<f64>,
    /// Prediction-aware planner: largest rate of change of its command (m/s³; default: none).
    pub max_jerk_mps3: Option<f64>,
    /// Baseline planner: IDM time headway (s).
    pub time_headway_s: Option<f64>,
}

/// The ego's start, route and speed, and what drives it.
#[derive(Clone, Debug, Deserialize, JsonSchema, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EgoEntry {
    /// Start position; snapped to the route.
    pub start: Position,
    /// Goal position (the lane route is searched); or give `route`.
    pub goal: Option<Position>,
    /// Lane ids to follow, in order (each a successor of the one before).
    pub route: Option<Vec<i64>>,
    /// Initial and cruise speed (km/h).
    pub speed_kmh: f64,
    /// Start where the ego's front is this many seconds at `speed_kmh` from the first
    /// pedestrian path its route crosses (moved forward along the route from `start`), as the
    /// Euro NCAP files place it.
    pub start_ttc_s: Option<f64>,
    /// Start where the ego's front is this far (m) from the first pedestrian path its route
    /// crosses (the distance form of `start_ttc_s`; give one of the two).
    pub start_distance_m: Option<f64>,
    /// Length of the ego's box (m; default 4.6).
    pub length_m: Option<f64>,
    /// Width of the ego's box (m; default 1.9).
    pub width_m: Option<f64>,
    /// The planner (default: baseline without a predictor, predictive with one).
    pub planner: Option<PlannerName>,
    /// The predictor in the loop (default: none; `--predictor(s)` overrides).
    pub predictor: Option<PredictorName>,
    /// Planner settings.
    #[serde(default)]
    pub planner_params: PlannerParams,
}

/// Gap acceptance at a kerb.
#[derive(Clone, Copy, Debug, Deserialize, JsonSchema, Serialize, PartialEq)]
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

/// A pedestrian's size.
#[derive(Clone, Copy, Debug, Deserialize, JsonSchema, Serialize, PartialEq)]
#[serde(untagged)]
pub enum SizeEntry {
    /// A Euro NCAP target class.
    Class(SizeClass),
    /// Explicit extents (m): along and across the walking direction.
    Explicit {
        /// Along the walking direction (m).
        length_m: f64,
        /// Across it (m).
        width_m: f64,
    },
}

/// Euro NCAP pedestrian target classes (Crash Avoidance protocol: adult 0.6 × 0.5 m, child
/// 0.711 × 0.298 m, length along the walking direction × width).
#[derive(Clone, Copy, Debug, Deserialize, JsonSchema, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum SizeClass {
    /// Adult target (EPTa).
    Adult,
    /// Child target (EPTc).
    Child,
}

/// How a pedestrian moves once it has started.
#[derive(Clone, Copy, Debug, Default, Deserialize, JsonSchema, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Motion {
    /// Walks toward its waypoints, avoids others, waits at kerbs (the traffic model).
    #[default]
    Reactive,
    /// Follows its waypoints on a fixed speed profile and reacts to nothing (a test target).
    Scripted,
}

/// When a pedestrian starts walking; it stands where it spawned until then.
#[derive(Clone, Copy, Debug, Deserialize, JsonSchema, Serialize, PartialEq)]
#[serde(tag = "when", rename_all = "snake_case", deny_unknown_fields)]
pub enum TriggerEntry {
    /// At a simulation time.
    Time {
        /// Time (s).
        at_s: f64,
    },
    /// When the ego's centre is within a distance of the pedestrian.
    EgoDistance {
        /// Distance (m).
        distance_m: f64,
    },
    /// When the ego's front would reach the pedestrian's path (where it crosses the ego's
    /// route) within a time at its current speed.
    EgoTimeToArrival {
        /// Time to arrival (s).
        tta_s: f64,
    },
    /// Synchronised: the pedestrian reaches the point of its path on the ego's front when the
    /// ego's front would get there at current speeds (a scripted pedestrian only).
    Sync {
        /// Impact position along the ego's front: 0 = right edge, 100 = left edge (%).
        #[serde(default = "half")]
        impact_pct: f64,
        /// How far the ego's front is short of the pedestrian's path at the synchronised moment
        /// (m; an OpenSCENARIO SynchronizeAction's master position, e.g. half the target's width).
        #[serde(default)]
        front_gap_m: f64,
    },
}

impl TriggerEntry {
    /// Synchronised to meet the ego's front at `impact_pct` % of its width (0 = right edge).
    pub fn sync(impact_pct: f64) -> Self {
        Self::Sync {
            impact_pct,
            front_gap_m: 0.0,
        }
    }
}

fn walker_schema(_: &mut schemars::SchemaGenerator) -> schemars::Schema {
    schemars::json_schema!({
        "description": "Kind of walker whose speed is drawn per seed",
        "enum": ["adult", "child", "elderly", "runner"]
    })
}

/// The JSON Schema of the scenario file (TOML read as its JSON data model).
pub fn json_schema() -> schemars::Schema {
    schemars::schema_for!(Scenario)
}

fn half() -> f64 {
    50.0
}

/// A pedestrian.
#[derive(Clone, Debug, Deserialize, JsonSchema, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PedestrianEntry {
    /// Waypoints; the first is the start.
    pub waypoints: Vec<Position>,
    /// Walking speed (km/h); or give `walker` to draw one.
    pub speed_kmh: Option<f64>,
    /// Kind of walker whose speed is drawn per seed (`adult`, `child`, `elderly`, `runner`).
    #[serde(default)]
    #[schemars(schema_with = "walker_schema")]
    pub walker: Option<Walker>,
    /// Size class or explicit size (default 0.5 × 0.6 m).
    pub size: Option<SizeEntry>,
    /// Reactive (default) or scripted.
    #[serde(default)]
    pub motion: Motion,
    /// Scripted: distance over which it accelerates from standing to its speed (m).
    pub accel_distance_m: Option<f64>,
    /// Start trigger (default: walks from its spawn).
    pub start: Option<TriggerEntry>,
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
    /// Optional change of pace on the way (reactive walkers).
    pub speed_change: Option<SpeedChangeEntry>,
    /// Optional walk on along the sidewalk from the last waypoint, instead of leaving there
    /// (reactive walkers whose path ends off the road).
    pub walk_on: Option<WalkOnEntry>,
}

/// A walk on along the sidewalk after the last waypoint, as a pedestrian that has crossed goes
/// on its way; it leaves once it has walked it.
#[derive(Clone, Copy, Debug, Deserialize, JsonSchema, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct WalkOnEntry {
    /// How far it walks on (m).
    pub distance_m: f64,
    /// Which way it turns onto the sidewalk, seen along its last leg; drawn per seed (even
    /// odds) when absent. A last leg along the kerb walks on the way it went.
    pub turn: Option<Turn>,
}

/// A turn to one side.
#[derive(Clone, Copy, Debug, Deserialize, JsonSchema, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Turn {
    /// To the left.
    Left,
    /// To the right.
    Right,
}

/// A change of pace: from a waypoint on, walk or run at another speed.
#[derive(Clone, Copy, Debug, Deserialize, JsonSchema, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SpeedChangeEntry {
    /// Index of the waypoint where the new pace starts (before the last).
    pub at_waypoint: usize,
    /// The new speed (km/h).
    pub speed_kmh: f64,
}

/// A stop on the way: stand at a waypoint, then go on or turn back.
#[derive(Clone, Copy, Debug, Deserialize, JsonSchema, Serialize, PartialEq)]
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
#[derive(Clone, Copy, Debug, Default, Deserialize, JsonSchema, Serialize, PartialEq)]
#[serde(rename_all = "snake_case")]
pub enum AfterHesitation {
    /// Walk on.
    #[default]
    Continue,
    /// Turn back to where it started.
    Return,
}

/// Another vehicle.
#[derive(Clone, Debug, Deserialize, JsonSchema, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct VehicleEntry {
    /// Start.
    pub start: Position,
    /// Goal.
    pub goal: Position,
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
    /// Reactive (default: the IDM driver) or scripted (holds its speed, reacts to nothing).
    #[serde(default)]
    pub motion: Motion,
}

/// Kinds of parked vehicle and obstacle, with their default sizes.
#[derive(Clone, Copy, Debug, Default, Deserialize, JsonSchema, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum ObstacleKind {
    /// A small family car, 4.25 × 1.8 m (Euro NCAP CPNCO: 4.1–4.4 × 1.7–1.9 m).
    #[default]
    FamilyCar,
    /// A small SUV, 4.5 × 1.83 m (Euro NCAP CPNCO: 4.3–4.7 × 1.75–1.9 m).
    SmallSuv,
    /// A box of the given `length_m` × `width_m`.
    Box,
}

/// A parked vehicle or static obstacle: it blocks, is seen, and never moves.
#[derive(Clone, Copy, Debug, Deserialize, JsonSchema, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ObstacleEntry {
    /// Centre.
    pub position: Position,
    /// Kind (default `family_car`).
    #[serde(default)]
    pub kind: ObstacleKind,
    /// Length (m; default from the kind).
    pub length_m: Option<f64>,
    /// Width (m; default from the kind).
    pub width_m: Option<f64>,
    /// Heading (degrees from +x; default along the nearest lane).
    pub heading_deg: Option<f64>,
}

impl ObstacleEntry {
    /// Length and width (m).
    pub fn size_m(&self) -> (f64, f64) {
        let (l, w) = match self.kind {
            ObstacleKind::FamilyCar => (4.25, 1.8),
            ObstacleKind::SmallSuv => (4.5, 1.83),
            ObstacleKind::Box => (1.0, 1.0),
        };
        (self.length_m.unwrap_or(l), self.width_m.unwrap_or(w))
    }
}

/// A starting point for the `[perception]` section.
#[derive(Clone, Copy, Debug, Default, Deserialize, JsonSchema, Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum PerceptionPreset {
    /// Sees every agent exactly, from its first tick, through anything.
    #[default]
    Perfect,
    /// A car's sensor suite: 80 m all around, occlusion, σ = 0.1 m, heading σ ≈ 2.9°, 2 %
    /// drop-outs, 0.2 s to start a track, tracks kept 0.5 s.
    Realistic,
}

/// What the ego's sensors and tracker see (`docs/perception.md`); unset keys come from `preset`.
#[derive(Clone, Copy, Debug, Default, Deserialize, JsonSchema, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PerceptionEntry {
    /// Base settings (default `perfect`).
    #[serde(default)]
    pub preset: PerceptionPreset,
    /// Detection range, sensor to an agent's centre (m; absent with `perfect`: unlimited).
    pub range_m: Option<f64>,
    /// Field of view centred on the ego's heading (degrees, ≤ 360).
    pub fov_deg: Option<f64>,
    /// Sensor position ahead of the ego's centre (m; default 1).
    pub mount_forward_m: Option<f64>,
    /// Whether vehicles, obstacles and `[[occluder]]` polygons block the line of sight.
    pub occlusion: Option<bool>,
    /// Outline points (of 8: corners and edge midpoints) in sight to see an agent (default 2).
    pub min_visible_points: Option<usize>,
    /// Gaussian position noise per axis, one standard deviation (m).
    pub noise_m: Option<f64>,
    /// Gaussian heading noise, one standard deviation (degrees).
    pub heading_noise_deg: Option<f64>,
    /// Position bias along the agent's heading (m).
    pub bias_m: Option<f64>,
    /// Probability of missing a visible agent in a tick.
    pub dropout: Option<f64>,
    /// Probability per tick that a burst of misses starts.
    pub burst: Option<f64>,
    /// Mean burst length (s; default 0.5).
    pub burst_mean_s: Option<f64>,
    /// Consecutive detections before a track exists (s, rounded to ticks).
    pub start_latency_s: Option<f64>,
    /// How long a track coasts after its last detection (s).
    pub keep_s: Option<f64>,
    /// α–β tracker position gain (1: publish detections as they are; default 0.5).
    pub tracker_alpha: Option<f64>,
    /// α–β tracker velocity gain (default 0.1).
    pub tracker_beta: Option<f64>,
}

impl PerceptionEntry {
    /// The sensor model (SI units) with `occluders` (world polygons).
    pub fn sensor_model(&self, occluders: Vec<Vec<glam::DVec2>>) -> SensorModel {
        let base = match self.preset {
            PerceptionPreset::Perfect => SensorModel::perfect(),
            PerceptionPreset::Realistic => SensorModel::realistic(),
        };
        let deg = std::f64::consts::PI / 180.0;
        SensorModel {
            range_m: self.range_m.or(base.range_m),
            fov_rad: self.fov_deg.map_or(base.fov_rad, |d| d * deg),
            mount_forward_m: self.mount_forward_m.unwrap_or(base.mount_forward_m),
            occlusion: self.occlusion.unwrap_or(base.occlusion),
            min_visible_points: self.min_visible_points.unwrap_or(base.min_visible_points),
            noise_sigma_m: self.noise_m.unwrap_or(base.noise_sigma_m),
            heading_sigma_rad: self
                .heading_noise_deg
                .map_or(base.heading_sigma_rad, |d| d * deg),
            bias_along_heading_m: self.bias_m.unwrap_or(base.bias_along_heading_m),
            dropout_p: self.dropout.unwrap_or(base.dropout_p),
            burst_p: self.burst.unwrap_or(base.burst_p),
            burst_mean_s: self.burst_mean_s.unwrap_or(base.burst_mean_s),
            start_latency_s: self.start_latency_s.unwrap_or(base.start_latency_s),
            keep_s: self.keep_s.unwrap_or(base.keep_s),
            tracker_alpha: self.tracker_alpha.unwrap_or(base.tracker_alpha),
            tracker_beta: self.tracker_beta.unwrap_or(base.tracker_beta),
            occluders,
        }
    }
}

/// A static occluder (a building, wall or hedge): blocks the ego's line of sight only.
#[derive(Clone, Debug, Deserialize, JsonSchema, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct OccluderEntry {
    /// Outline, world `[x, y]` (m), at least 3 points, closed implicitly.
    pub polygon: Vec<[f64; 2]>,
}

/// Assertions that decide pass or fail; absent ones are not checked.
#[derive(Clone, Copy, Debug, Default, Deserialize, JsonSchema, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ExpectEntry {
    /// No collision involving a vehicle at all.
    pub no_collision: Option<bool>,
    /// No ego collision in which the ego was at fault.
    pub no_ego_at_fault_collision: Option<bool>,
    /// Largest ego impact speed (km/h, relative).
    pub max_impact_speed_kmh: Option<f64>,
    /// Smallest ego–pedestrian distance (m).
    pub min_distance_m: Option<f64>,
    /// Smallest ego TTC (s).
    pub min_ttc_s: Option<f64>,
    /// Smallest PET on a crossing (s).
    pub min_pet_s: Option<f64>,
    /// The ego reaches the end of its route within this time (s).
    pub reach_goal_within_s: Option<f64>,
    /// The ego never enters a crossing occupied by a pedestrian.
    pub no_yield_violation: Option<bool>,
    /// Closed-loop ADE at most this (m).
    pub max_ade_m: Option<f64>,
    /// Euro NCAP colour band at least this (needs `[ncap]`).
    pub min_ncap_band: Option<Band>,
}

/// How a scenario is scored as a Euro NCAP test.
#[derive(Clone, Debug, Deserialize, JsonSchema, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct NcapEntry {
    /// Test family in the grid (e.g. `CPNA`).
    pub protocol: String,
    /// Turning test (CPTA): green only without contact.
    #[serde(default)]
    pub turning: bool,
    /// Points available to the family (the score is cell points × this ÷ cells).
    #[serde(default = "one")]
    pub points: f64,
}

fn one() -> f64 {
    1.0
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

/// Where a replayed log's ego comes from.
#[derive(Clone, Copy, Debug, Default, Deserialize, JsonSchema, Serialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum ReplayEgo {
    /// The planner drives the ego from the AV's first state along the AV's matched lanes.
    #[default]
    Planner,
    /// The AV is replayed too (a fidelity check).
    Log,
}

/// What moves the other agents of a replayed log.
#[derive(Clone, Copy, Debug, Default, Deserialize, JsonSchema, Serialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum ReplayAgents {
    /// Every agent as logged (non-reactive).
    #[default]
    Log,
    /// Logged vehicles become IDM drivers on their matched lanes once they move; pedestrians
    /// stay as logged.
    ReactiveVehicles,
    /// Vehicles as with `reactive-vehicles`, and pedestrians hand over to the pedestrian model:
    /// along the sidewalk when they walk off the road, else to their last logged position.
    Reactive,
}

/// A real log replayed around the ego: an AV2 motion-forecasting scenario.
#[derive(Clone, Debug, Deserialize, JsonSchema, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ReplayEntry {
    /// The AV2 scenario parquet (relative to this file).
    pub log: String,
    /// Where the ego comes from.
    #[serde(default)]
    pub ego: ReplayEgo,
    /// What moves the other agents.
    #[serde(default)]
    pub agents: ReplayAgents,
    /// Time from which agents are handed to the models (s).
    #[serde(default)]
    pub reactive_from_s: f64,
    /// Planner cruise speed (km/h; default: the AV's highest logged speed).
    pub target_speed_kmh: Option<f64>,
    /// Logs with fewer pedestrians within 20 m of the AV's path are skipped (reported as such).
    #[serde(default)]
    pub min_pedestrians: usize,
}

/// The pedestrian model of a scenario (`pedestrian_model`, `--pedestrian-model`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum PedestrianModelName {
    /// Straight legs at constant speed (the model every scenario walked with before the
    /// headed walker; kept for comparison).
    Legs,
    /// The headed walker fitted to AV2 pedestrians (docs/realism.md; the default).
    #[default]
    Headed,
}

impl PedestrianModelName {
    /// The simulator's model of that name, with the built-in (fitted) parameters.
    pub fn model(self) -> crossloop_sim::agents::walker::PedestrianModel {
        use crossloop_sim::agents::walker::{PedestrianModel, WalkerParams};
        match self {
            Self::Legs => PedestrianModel::Legs,
            Self::Headed => PedestrianModel::Headed(WalkerParams::default()),
        }
    }
}

/// A scenario as written in its file (one variant of it, after a sweep).
#[derive(Clone, Debug, Deserialize, JsonSchema, Serialize, PartialEq)]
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
    /// Seeds each variant runs with (instead of `seed`).
    pub seeds: Option<Vec<u64>>,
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
    /// Parked vehicles and static obstacles.
    #[serde(default)]
    pub obstacle: Vec<ObstacleEntry>,
    /// Pedestrians that choose their own way along the sidewalks of an area.
    #[serde(default)]
    pub crowd: Vec<crowd::CrowdEntry>,
    /// The model that moves the pedestrians walking waypoints (default `headed`; scripted ones
    /// keep their exact profiles under either).
    #[serde(default)]
    pub pedestrian_model: PedestrianModelName,
    /// What the ego's sensors see (default: perfect).
    pub perception: Option<PerceptionEntry>,
    /// Static occluders (seen only by perception).
    #[serde(default)]
    pub occluder: Vec<OccluderEntry>,
    /// Swept fields (dotted path → values).
    #[schemars(with = "Option<std::collections::BTreeMap<String, serde_json::Value>>")]
    pub sweep: Option<toml::Table>,
    /// Pass/fail assertions.
    pub expect: Option<ExpectEntry>,
    /// Euro NCAP scoring.
    pub ncap: Option<NcapEntry>,
    /// A real log replayed around the ego (its AV track is the ego).
    pub replay: Option<ReplayEntry>,
    /// Directory that relative map paths are resolved against.
    #[serde(skip)]
    pub base_dir: PathBuf,
    /// Where the scenario came from (a path or `builtin:NAME`).
    #[serde(skip)]
    pub source: PathBuf,
    /// The file's text (for locating errors), shared by its variants.
    #[serde(skip)]
    pub text: std::sync::Arc<str>,
    /// The swept values of this variant (`speed_kmh=40,impact_pct=25`; empty without a sweep).
    #[serde(skip)]
    pub variant: String,
    /// Command-line overrides (dotted path → value), applied before the sweep.
    #[serde(skip)]
    pub overrides: Vec<(String, toml::Value)>,
    /// Variants given whole instead of by a sweep (an OpenSCENARIO parameter distribution's
    /// concrete scenarios); empty for a scenario file.
    #[serde(skip)]
    pub expanded: Vec<Scenario>,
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
        let mut s: Scenario =
            toml::from_str(text).map_err(|e| locate::parse_error(&e, text, path))?;
        s.source = path.to_path_buf();
        s.text = text.into();
        s.validate()?;
        if let Some(sweep) = &s.sweep {
            sweep::axes(sweep).map_err(|(key, m)| s.sweep_error(&key, m))?;
        }
        Ok(s)
    }

    /// A validation error at `field`, located in the file's text.
    pub fn invalid(&self, field: &str, message: impl Into<String>) -> ScenarioError {
        ScenarioError::Invalid {
            path: self.source.clone(),
            line_col: locate::locate(&self.text, field),
            field: field.to_string(),
            message: message.into(),
        }
    }

    /// An error about sweep key `key`, located at that key.
    fn sweep_error(&self, key: &str, message: String) -> ScenarioError {
        ScenarioError::Invalid {
            path: self.source.clone(),
            line_col: locate::locate_parts(&self.text, &["sweep", key])
                .or_else(|| locate::locate(&self.text, "sweep")),
            field: format!("sweep.\"{key}\""),
            message,
        }
    }

    /// The report name of this variant: the scenario name, then the swept values in brackets.
    pub fn variant_name(&self) -> String {
        if self.variant.is_empty() {
            self.name.clone()
        } else {
            format!("{}[{}]", self.name, self.variant)
        }
    }

    /// Every variant of the sweep (Cartesian product, first key slowest) with the overrides
    /// applied, each validated; the scenario itself when it has neither.
    pub fn variants(&self) -> Result<Vec<Scenario>, ScenarioError> {
        if !self.expanded.is_empty() {
            return self
                .expanded
                .iter()
                .map(|v| {
                    let mut v = v.clone();
                    v.overrides = self.overrides.clone();
                    v.overridden()
                })
                .collect();
        }
        let Some(table) = &self.sweep else {
            return self.overridden().map(|v| vec![v]);
        };
        let axes = sweep::axes(table).map_err(|(key, m)| self.sweep_error(&key, m))?;
        let combos = sweep::combinations(&axes).map_err(|m| self.invalid("sweep", m))?;
        let base = self.base_table()?;
        combos
            .into_iter()
            .map(|combo| self.variant_of(&base, &combo))
            .collect()
    }

    /// The scenario as written (a sweep's written values) with the overrides applied.
    pub fn overridden(&self) -> Result<Scenario, ScenarioError> {
        if self.overrides.is_empty() {
            return Ok(self.clone());
        }
        let base = self.base_table()?;
        self.variant_of(&base, &[])
    }

    /// The file's table without its sweep, with the overrides applied.
    fn base_table(&self) -> Result<toml::Table, ScenarioError> {
        let mut base: toml::Table =
            toml::from_str(&self.text).map_err(|e| ScenarioError::Parse {
                path: self.source.clone(),
                line_col: None,
                message: e.to_string(),
            })?;
        base.remove("sweep");
        for (key, value) in &self.overrides {
            sweep::set(&mut base, key, value.clone())
                .map_err(|m| self.invalid(key, format!("override: {m}")))?;
        }
        Ok(base)
    }

    fn variant_of(
        &self,
        base: &toml::Table,
        combo: &[(String, toml::Value)],
    ) -> Result<Scenario, ScenarioError> {
        let mut t = base.clone();
        for (key, value) in combo {
            sweep::set(&mut t, key, value.clone()).map_err(|m| self.sweep_error(key, m))?;
        }
        let label = [sweep::label(combo), override_label(&self.overrides)]
            .into_iter()
            .filter(|l| !l.is_empty())
            .collect::<Vec<_>>()
            .join(",");
        let mut v: Scenario = toml::Value::Table(t)
            .try_into()
            .map_err(|e: toml::de::Error| {
                let message = locate::with_suggestion(e.message().trim());
                let key = combo
                    .iter()
                    .chain(&self.overrides)
                    .map(|(k, _)| k.as_str())
                    .find(|k| {
                        message.contains(&format!("`{}`", k.rsplit('.').next().unwrap_or(k)))
                    });
                match key {
                    Some(k) if combo.iter().any(|(c, _)| c == k) => {
                        self.sweep_error(k, format!("variant {label}: {message}"))
                    }
                    Some(k) => self.command_line_error(k, message),
                    None => self.invalid("sweep", format!("variant {label}: {message}")),
                }
            })?;
        v.source = self.source.clone();
        v.base_dir = self.base_dir.clone();
        v.text = self.text.clone();
        v.variant = label;
        v.overrides = self.overrides.clone();
        v.validate().map_err(|e| match e {
            ScenarioError::Invalid { field, message, .. }
                if self
                    .overrides
                    .iter()
                    .any(|(k, _)| field == *k || field.starts_with(&format!("{k}."))) =>
            {
                self.command_line_error(&field, message)
            }
            e => e,
        })?;
        Ok(v)
    }

    /// An error in a value set on the command line: named by its key, not a place in the file.
    fn command_line_error(&self, field: &str, message: String) -> ScenarioError {
        ScenarioError::Invalid {
            path: self.source.clone(),
            line_col: None,
            field: field.to_string(),
            message: format!("{message} (set on the command line)"),
        }
    }

    /// The seeds each variant runs with.
    pub fn seed_list(&self) -> Vec<u64> {
        self.seeds.clone().unwrap_or_else(|| vec![self.seed])
    }

    /// Number of agents (the ego, pedestrians, crowd members, vehicles and obstacles).
    pub fn agent_count(&self) -> usize {
        let crowds = self
            .crowd
            .iter()
            .fold(0usize, |n, c| n.saturating_add(c.count));
        (usize::from(self.ego.is_some())
            + self.pedestrian.len()
            + self.vehicle.len()
            + self.obstacle.len())
        .saturating_add(crowds)
    }

    /// Checks a simulated duration against the tick length and the limits (docs/limits.md).
    pub fn check_duration(&self, duration_s: f64) -> Result<(), ScenarioError> {
        let bad = |message: String| self.invalid("duration_s", message);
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
        if ticks < 1.0 {
            return Err(bad(format!(
                "{duration_s:?} s is less than one tick of dt_s = {} s",
                self.dt_s
            )));
        }
        if ticks > limits::MAX_TICKS as f64 {
            return Err(bad(format!(
                "{ticks} ticks at dt_s = {} is over the limit of {} ticks",
                self.dt_s,
                limits::MAX_TICKS
            )));
        }
        let agents = self.agent_count() as f64;
        if ticks * agents > limits::MAX_RECORDED_STATES as f64 {
            return Err(bad(format!(
                "{ticks} ticks × {agents} agents is over the limit of {} recorded states",
                limits::MAX_RECORDED_STATES
            )));
        }
        Ok(())
    }

    fn validate(&self) -> Result<(), ScenarioError> {
        let bad = |field: String, message: &str| self.invalid(&field, message);
        let pos_ok = |p: &Position| p.is_finite_within(MAX_COORD_M);
        let far = format!("must be finite and within ±{MAX_COORD_M} m");
        let speed_ok =
            |kmh: f64, max_mps: f64| kmh.is_finite() && kmh >= 0.0 && kmh_to_mps(kmh) <= max_mps;
        let vmax = limits::MAX_VEHICLE_SPEED_MPS;
        let pmax = limits::MAX_PEDESTRIAN_SPEED_MPS;
        let time_ok = |t: f64| t.is_finite() && (0.0..=limits::MAX_DURATION_S).contains(&t);
        let in_range = |v: f64, lo: f64, hi: f64| v.is_finite() && (lo..=hi).contains(&v);
        if !(self.dt_s.is_finite() && self.dt_s >= limits::MIN_DT_S && self.dt_s <= 1.0) {
            return Err(bad(
                "dt_s".into(),
                &format!("must be in [{}, 1] s", limits::MIN_DT_S),
            ));
        }
        let agents = self.agent_count();
        if agents > limits::MAX_AGENTS {
            return Err(bad(
                "pedestrian".into(),
                &format!(
                    "{agents} agents is over the limit of {}",
                    limits::MAX_AGENTS
                ),
            ));
        }
        if let Some(seeds) = &self.seeds
            && (seeds.is_empty() || seeds.len() as u64 > limits::MAX_SEEDS)
        {
            return Err(bad(
                "seeds".into(),
                &format!("give 1 to {} seeds", limits::MAX_SEEDS),
            ));
        }
        self.check_duration(self.duration_s)?;
        if let Some(r) = &self.replay {
            if self.ego.is_some() {
                return Err(bad(
                    "ego".into(),
                    "a replayed log's ego is its AV track: remove [ego] (choose the planner and predictor on the command line)",
                ));
            }
            if !time_ok(r.reactive_from_s) {
                return Err(bad(
                    "replay.reactive_from_s".into(),
                    &format!("must be in [0, {}] s", limits::MAX_DURATION_S),
                ));
            }
            if r.target_speed_kmh.is_some_and(|v| !speed_ok(v, vmax)) {
                return Err(bad(
                    "replay.target_speed_kmh".into(),
                    &format!("must be a speed in [0, {:.0}] km/h", vmax * 3.6),
                ));
            }
        }
        if let Some(e) = &self.ego {
            if !pos_ok(&e.start) || !e.goal.as_ref().is_none_or(pos_ok) {
                return Err(bad("ego.start".into(), &format!("start and goal {far}")));
            }
            match (&e.goal, &e.route) {
                (Some(_), None) => {}
                (None, Some(r)) if !r.is_empty() => {}
                _ => {
                    return Err(bad(
                        "ego".into(),
                        "give goal (a position) or route (a non-empty list of lane ids), one of them",
                    ));
                }
            }
            if !speed_ok(e.speed_kmh, vmax) {
                return Err(bad(
                    "ego.speed_kmh".into(),
                    &format!("must be a speed in [0, {:.0}] km/h", vmax * 3.6),
                ));
            }
            for (name, v, lo, hi) in [
                ("length_m", e.length_m, 1.0, 30.0),
                ("width_m", e.width_m, 0.5, 5.0),
            ] {
                if v.is_some_and(|v| !in_range(v, lo, hi)) {
                    return Err(bad(
                        format!("ego.{name}"),
                        &format!("must be in [{lo}, {hi}] m"),
                    ));
                }
            }
            let p = &e.planner_params;
            let checks = [
                ("margin_m", p.margin_m, 0.0, 10.0),
                ("max_decel_mps2", p.max_decel_mps2, 0.1, 15.0),
                ("comfort_decel_mps2", p.comfort_decel_mps2, 0.1, 15.0),
                ("reaction_latency_s", p.reaction_latency_s, 0.0, 3.0),
                ("prediction_latency_s", p.prediction_latency_s, 0.0, 3.0),
                ("max_jerk_mps3", p.max_jerk_mps3, 0.5, 1000.0),
                ("time_headway_s", p.time_headway_s, 0.0, 10.0),
            ];
            for (name, v, lo, hi) in checks {
                if v.is_some_and(|v| !in_range(v, lo, hi)) {
                    return Err(bad(
                        format!("ego.planner_params.{name}"),
                        &format!("must be in [{lo}, {hi}]"),
                    ));
                }
            }
        }
        for (i, c) in self.crowd.iter().enumerate() {
            if !pos_ok(&c.center) {
                return Err(bad(format!("crowd.{i}.center"), &far));
            }
            if let Some((key, message)) = c.problem(pmax) {
                return Err(bad(format!("crowd.{i}.{key}"), &message));
            }
        }
        for (i, p) in self.pedestrian.iter().enumerate() {
            if p.waypoints.is_empty() || p.waypoints.len() > limits::MAX_POLYLINE_POINTS {
                return Err(bad(
                    format!("pedestrian.{i}.waypoints"),
                    &format!("needs 1 to {} waypoints", limits::MAX_POLYLINE_POINTS),
                ));
            }
            if let Some(k) = p.waypoints.iter().position(|w| !pos_ok(w)) {
                return Err(bad(
                    format!("pedestrian.{i}.waypoints.{k}"),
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
            if let Some(SizeEntry::Explicit { length_m, width_m }) = p.size
                && !(in_range(length_m, 0.05, 3.0) && in_range(width_m, 0.05, 3.0))
            {
                return Err(bad(
                    format!("pedestrian.{i}.size"),
                    "length_m and width_m must be in [0.05, 3] m",
                ));
            }
            let scripted = p.motion == Motion::Scripted;
            if let Some(d) = p.accel_distance_m
                && (!scripted || !in_range(d, 0.0, 50.0))
            {
                return Err(bad(
                    format!("pedestrian.{i}.accel_distance_m"),
                    "needs motion = \"scripted\" and must be in [0, 50] m",
                ));
            }
            if scripted && (p.kerb_wait.is_some() || p.hesitate.is_some()) {
                return Err(bad(
                    format!("pedestrian.{i}.motion"),
                    "a scripted pedestrian reacts to nothing: kerb_wait and hesitate need motion = \"reactive\"",
                ));
            }
            if scripted && p.speed_kmh.is_some_and(|v| v <= 0.0) {
                return Err(bad(
                    format!("pedestrian.{i}.speed_kmh"),
                    "a scripted pedestrian needs a speed > 0",
                ));
            }
            if let Some(t) = p.start {
                let field = format!("pedestrian.{i}.start");
                let ok = match t {
                    TriggerEntry::Time { at_s } => time_ok(at_s),
                    TriggerEntry::EgoDistance { distance_m } => in_range(distance_m, 0.0, 1.0e4),
                    TriggerEntry::EgoTimeToArrival { tta_s } => in_range(tta_s, 0.0, 600.0),
                    TriggerEntry::Sync {
                        impact_pct,
                        front_gap_m,
                    } => in_range(impact_pct, 0.0, 100.0) && in_range(front_gap_m, -10.0, 10.0),
                };
                if !ok {
                    return Err(bad(
                        field,
                        "at_s within the duration limit, distance_m in [0, 10000] m, tta_s in [0, 600] s, impact_pct in [0, 100] %, front_gap_m in [-10, 10] m",
                    ));
                }
                if matches!(t, TriggerEntry::Sync { .. }) && !scripted {
                    return Err(bad(
                        field,
                        "a synchronised start needs motion = \"scripted\" (its arrival must be exact)",
                    ));
                }
                if !matches!(t, TriggerEntry::Time { .. })
                    && self.ego.is_none()
                    && self.replay.is_none()
                {
                    return Err(bad(
                        field,
                        "this trigger watches the ego, and there is none",
                    ));
                }
                if p.waypoints.len() < 2 {
                    return Err(bad(
                        field,
                        "a triggered pedestrian needs a path of 2+ waypoints",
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
            let bad_pace = p.speed_change.is_some_and(|c| {
                c.at_waypoint + 1 >= p.waypoints.len()
                    || !(c.speed_kmh > 0.0 && speed_ok(c.speed_kmh, pmax))
                    || p.motion == Motion::Scripted
            });
            if bad_pace {
                return Err(bad(
                    format!("pedestrian.{i}.speed_change"),
                    &format!(
                        "a reactive walker only; at_waypoint must name a waypoint before the last; speed_kmh in (0, {}] km/h",
                        pmax * 3.6
                    ),
                ));
            }
            if let Some(w) = p.walk_on
                && (scripted || !in_range(w.distance_m, 0.1, 10_000.0))
            {
                return Err(bad(
                    format!("pedestrian.{i}.walk_on"),
                    "a reactive walker only; distance_m in [0.1, 10000] m",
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
            if !pos_ok(&v.start) || !pos_ok(&v.goal) {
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
        for (i, o) in self.obstacle.iter().enumerate() {
            let (l, w) = o.size_m();
            if !(pos_ok(&o.position) && in_range(l, 0.1, 30.0) && in_range(w, 0.1, 10.0))
                || o.heading_deg.is_some_and(|h| !in_range(h, -360.0, 360.0))
            {
                return Err(bad(
                    format!("obstacle.{i}"),
                    &format!(
                        "position {far}; length_m in [0.1, 30] m, width_m in [0.1, 10] m, heading_deg in [-360, 360]"
                    ),
                ));
            }
        }
        if let Some(p) = &self.perception {
            let checks: [(&str, Option<f64>, f64, f64); 13] = [
                ("range_m", p.range_m, 0.1, 1000.0),
                ("fov_deg", p.fov_deg, 0.1, 360.0),
                ("mount_forward_m", p.mount_forward_m, -10.0, 10.0),
                ("noise_m", p.noise_m, 0.0, 10.0),
                ("heading_noise_deg", p.heading_noise_deg, 0.0, 180.0),
                ("bias_m", p.bias_m, -5.0, 5.0),
                ("dropout", p.dropout, 0.0, 1.0),
                ("burst", p.burst, 0.0, 1.0),
                ("burst_mean_s", p.burst_mean_s, 0.01, 60.0),
                ("start_latency_s", p.start_latency_s, 0.0, 10.0),
                ("keep_s", p.keep_s, 0.0, 10.0),
                ("tracker_alpha", p.tracker_alpha, 0.01, 1.0),
                ("tracker_beta", p.tracker_beta, 0.0, 1.0),
            ];
            for (name, v, lo, hi) in checks {
                if v.is_some_and(|v| !in_range(v, lo, hi)) {
                    return Err(bad(
                        format!("perception.{name}"),
                        &format!("must be in [{lo}, {hi}]"),
                    ));
                }
            }
            if p.min_visible_points.is_some_and(|k| !(1..=8).contains(&k)) {
                return Err(bad(
                    "perception.min_visible_points".into(),
                    "must be 1 to 8 (of the 8 outline points)",
                ));
            }
        }
        for (i, o) in self.occluder.iter().enumerate() {
            if o.polygon.len() < 3
                || o.polygon.len() > 1000
                || o.polygon
                    .iter()
                    .any(|p| !(limits::coord_ok(p[0]) && limits::coord_ok(p[1])))
            {
                return Err(bad(
                    format!("occluder.{i}.polygon"),
                    &format!("give 3 to 1000 points [x, y], each {far}"),
                ));
            }
        }
        if let Some(x) = &self.expect {
            let limits = [
                ("max_impact_speed_kmh", x.max_impact_speed_kmh),
                ("min_distance_m", x.min_distance_m),
                ("min_ttc_s", x.min_ttc_s),
                ("min_pet_s", x.min_pet_s),
                ("reach_goal_within_s", x.reach_goal_within_s),
                ("max_ade_m", x.max_ade_m),
            ];
            for (name, v) in limits {
                if v.is_some_and(|v| !(v.is_finite() && v >= 0.0)) {
                    return Err(bad(format!("expect.{name}"), "must be a finite number ≥ 0"));
                }
            }
            if x.min_ncap_band.is_some() && self.ncap.is_none() {
                return Err(bad(
                    "expect.min_ncap_band".into(),
                    "needs an [ncap] table (protocol, turning, points)",
                ));
            }
        }
        if let Some(n) = &self.ncap {
            if !in_range(n.points, 0.0, MAX_NCAP_POINTS) {
                return Err(bad(
                    "ncap.points".into(),
                    &format!("must be a number in 0…{MAX_NCAP_POINTS}"),
                ));
            }
            if self.ego.is_none() {
                return Err(bad("ncap".into(), "an NCAP test needs an ego"));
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
        check_err("name = ", "s.toml:1:8");
        check_err(
            &format!("{HEAD}colour = 3\n"),
            "s.toml:4:1: unknown field `colour`",
        );
        check_err(
            &format!("{HEAD}[ego]\nstart=[0.0,0.0]\ngoal=[1.0,0.0]\nspeed_kmh=-4.0\n"),
            "s.toml:7:11: ego.speed_kmh",
        );
        check_err(
            &format!("{HEAD}[ego]\nstart=[0.0,0.0]\ngoal=[1.0,0.0]\nsped_kmh=4.0\n"),
            "(did you mean `speed_kmh`?)",
        );
        check_err(
            &format!(
                "{HEAD}[[pedestrian]]\nwaypoints=[[0,0],[0,1]]\nspeed_kmh=5.0\nstart={{when=\"sync\"}}\n"
            ),
            "s.toml:7:7: pedestrian.0.start: a synchronised start needs motion",
        );
        check_err(
            &format!(
                "{HEAD}[[pedestrian]]\nwaypoints=[[0,0],[0,1]]\nspeed_kmh=5.0\nstart={{when=\"sink\"}}\n"
            ),
            "(did you mean `sync`?)",
        );
        check_err(
            &format!("{HEAD}[sweep]\n\"ego.speed_kmh\" = \"60..10\"\n"),
            "s.toml:5:19: sweep.\"ego.speed_kmh\"",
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
        check_err(
            &format!(
                "{HEAD}[[pedestrian]]\nwaypoints=[[0,0],[0,1]]\nspeed_kmh=5.0\nspeed_change={{at_waypoint=1,speed_kmh=11.0}}\n"
            ),
            "s.toml:7:14: pedestrian.0.speed_change: a reactive walker only; at_waypoint must name a waypoint before the last",
        );
        check_err(
            &format!(
                "{HEAD}[[pedestrian]]\nwaypoints=[[0,0],[0,1],[0,2]]\nspeed_kmh=5.0\nspeed_change={{at_waypoint=1,speed_kmh=0.0}}\n"
            ),
            "pedestrian.0.speed_change",
        );
        check_err(
            &format!(
                "{HEAD}[[pedestrian]]\nwaypoints=[[0,-8],[0,8]]\nspeed_kmh=5.0\nmotion=\"scripted\"\nwalk_on={{distance_m=30.0}}\n"
            ),
            "s.toml:8:9: pedestrian.0.walk_on: a reactive walker only",
        );
        check_err(
            &format!(
                "{HEAD}[[pedestrian]]\nwaypoints=[[0,-8],[0,8]]\nspeed_kmh=5.0\nwalk_on={{distance_m=-1.0}}\n"
            ),
            "pedestrian.0.walk_on: a reactive walker only; distance_m in [0.1, 10000] m",
        );
        check_err(
            &format!(
                "{HEAD}[[pedestrian]]\nwaypoints=[[0,-8],[0,8]]\nspeed_kmh=5.0\nwalk_on={{distance_m=30.0,turn=\"up\"}}\n"
            ),
            "unknown variant `up`",
        );
        check_err(
            &format!(
                "{HEAD}[ego]\nstart=[0.0,0.0]\ngoal=[1.0,0.0]\nspeed_kmh=4.0\nplanner_params={{prediction_latency_s=9.0}}\n"
            ),
            "ego.planner_params.prediction_latency_s: must be in [0, 3]",
        );
    }

    #[test]
    fn sweeps_expand_to_named_validated_variants() {
        let text = format!(
            "{HEAD}[ego]\nstart=[20,-1.75]\ngoal=[190,-1.75]\nspeed_kmh=10\n[sweep]\n\"ego.speed_kmh\" = [20, 30]\nseed = [1, 2]\n"
        );
        let s = Scenario::parse(&text, Path::new("s.toml")).expect("valid");
        let v = s.variants().expect("variants");
        let names: Vec<String> = v.iter().map(Scenario::variant_name).collect();
        assert_eq!(
            names,
            [
                "t[speed_kmh=20,seed=1]",
                "t[speed_kmh=20,seed=2]",
                "t[speed_kmh=30,seed=1]",
                "t[speed_kmh=30,seed=2]"
            ]
        );
        assert_eq!(v[3].ego.as_ref().map(|e| e.speed_kmh), Some(30.0));
        assert_eq!(v[3].seed, 2);
        let too_fast = text.replace("[20, 30]", "[20, 3000]");
        let err = Scenario::parse(&too_fast, Path::new("s.toml"))
            .expect("parses")
            .variants()
            .expect_err("3000 km/h");
        assert!(err.to_string().contains("ego.speed_kmh"), "{err}");
    }

    #[test]
    fn speeds_are_converted_once() {
        assert!((kmh_to_mps(36.0) - 10.0).abs() < 1e-12);
    }
}

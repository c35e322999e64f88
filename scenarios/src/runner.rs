//! The runner: builds a world from a scenario, runs it headless, and reports metrics.

use std::path::PathBuf;

use crate::planning_aware::PlanningAware;
use crate::replay::ReplayReport;
use bevy_app::App;
use crossloop_planner::probe::PlanningProbe;
use crossloop_planner::{
    BaselinePlanner, Following, PlannerKind, PlannerPlugin, PredictivePlanner,
};
use crossloop_sim::agents::pedestrian::{Hesitation, KerbWait, SpeedChange, draw_hesitation_s};
use crossloop_sim::agents::trigger::{SpeedProfile, StartTrigger};
use crossloop_sim::components::{AgentId, AgentKind, Footprint};
use crossloop_sim::geometry::{Path, heading_of};
use crossloop_sim::map::road_edge::RoadEdges;
use crossloop_sim::map::{RoadMap, builtin};
use crossloop_sim::metrics::SafetyMetrics;
use crossloop_sim::metrics::accuracy::{self, AccuracyMetrics};
use crossloop_sim::metrics::detection::{self, AgentSightings, DetectionEvents};
use crossloop_sim::perception::SensorModel;
use crossloop_sim::record::{CollisionRecord, RunLog};
use crossloop_sim::world::spawn::{
    EgoSpec, ParkedSpec, PedestrianSpec, SpawnQueue, SpawnSpec, VehicleSpec,
};
use crossloop_sim::{SimConfig, Simulation};
use glam::DVec2;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::format::{
    AfterHesitation, EgoEntry, Motion, PlannerName, Position, ReplayAgents, Scenario,
    ScenarioError, Side, SizeClass, SizeEntry, TriggerEntry, kmh_to_mps,
};

/// Command-line overrides of a scenario, and the planner.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Seed instead of the scenario's.
    pub seed: Option<u64>,
    /// Duration instead of the scenario's (s).
    pub duration_s: Option<f64>,
    /// The ego planner.
    pub planner: PlannerKind,
}

/// One agent's trajectory in the report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentTrack {
    /// Id.
    pub id: AgentId,
    /// Kind.
    pub kind: AgentKind,
    /// Footprint.
    pub footprint: Footprint,
    /// Tick of the first position.
    pub spawn_tick: u64,
    /// Positions `[x, y]` (m), one per tick from `spawn_tick`.
    pub positions: Vec<[f64; 2]>,
    /// Headings (rad), one per position.
    pub headings_rad: Vec<f64>,
}

/// The JSON report of one run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunReport {
    /// Scenario name.
    pub scenario: String,
    /// Map source (`builtin:NAME` or a path).
    pub map: String,
    /// The ego's planner.
    #[serde(default)]
    pub planner: String,
    /// Seed used.
    pub seed: u64,
    /// The Snapshot weights in the loop (name + SHA-256), when Snapshot predicted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weights: Option<crossloop_predictor::default_weights::WeightsId>,
    /// Tick length (s).
    pub dt_s: f64,
    /// Ticks run.
    pub ticks: u64,
    /// Safety, comfort and efficiency metrics.
    pub safety: SafetyMetrics,
    /// Closed-loop prediction accuracy.
    pub accuracy: AccuracyMetrics,
    /// Collisions.
    pub collisions: Vec<CollisionRecord>,
    /// Every agent's trajectory.
    pub agents: Vec<AgentTrack>,
    /// What the ego's perception saw.
    #[serde(default)]
    pub perception: PerceptionReport,
    /// With the oracle in the loop: whether the future it was given is the one its run realised.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub oracle: Option<OracleCheck>,
    /// With a planning probe: the planner's choices on predictions vs on the true futures.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub planning_aware: Option<PlanningAware>,
    /// A replayed log: which tracks were replayed or handed over, the ego's matched lanes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub replay: Option<ReplayReport>,
    /// Every prediction and planned profile, and the ego's series (`--record predictions`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recording: Option<Box<crate::recording::Recording>>,
}

/// What [`queue_agents`] replayed, kept in the world until the report is written.
#[derive(bevy_ecs::resource::Resource)]
struct Replayed(ReplayReport);

/// How far the oracle's future is from the run it was used in: pedestrians that react to the ego
/// walk differently once the ego drives differently, so the oracle re-runs with the future of its
/// own last run until the two agree (or the passes run out).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct OracleCheck {
    /// Runs with the oracle in the loop (after the first pass without prediction).
    pub passes: usize,
    /// Largest distance between a pedestrian's position in the future given and in the run (m;
    /// `None`: a pedestrian was in one of them only).
    pub max_deviation_m: Option<f64>,
    /// Whether they agree (within 1 mm): the oracle is the true future.
    pub consistent: bool,
}

/// What the ego's perception saw: the sensor model, each pedestrian's milestones, and every
/// agent's visible and tracked intervals.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PerceptionReport {
    /// The sensor model.
    pub sensor: SensorModel,
    /// Per pedestrian: first visible, first tracked, first predicted, with the ego's distance
    /// and time to its conflict point.
    pub pedestrians: Vec<DetectionEvents>,
    /// Per non-ego agent: visible and tracked tick intervals.
    pub sightings: Vec<AgentSightings>,
}

/// A finished run: the report and the full log.
pub struct RunOutput {
    /// The report.
    pub report: RunReport,
    /// The per-tick log.
    pub log: RunLog,
}

/// Loads the scenario's map (built-in or AV2 JSON relative to the scenario file).
pub fn load_map(scenario: &Scenario) -> Result<RoadMap, ScenarioError> {
    load_map_at(&scenario.map, &scenario.base_dir, &scenario.source)
}

/// Loads map `map` (`builtin:NAME`, or a path resolved against `base_dir`); errors name `source`.
pub fn load_map_at(
    map: &str,
    base_dir: &std::path::Path,
    source: &std::path::Path,
) -> Result<RoadMap, ScenarioError> {
    let sim_err = |e| ScenarioError::Sim {
        path: source.to_path_buf(),
        source: e,
    };
    if map.starts_with("builtin:") {
        builtin::load(map).map_err(sim_err)
    } else {
        crossloop_sim::map::load(&resolve_map_path(map, base_dir)).map_err(sim_err)
    }
}

/// The scenario's map as a peer process is told it: `builtin:NAME` or the map file's path.
pub fn map_name(scenario: &Scenario) -> String {
    if scenario.map.starts_with("builtin:") {
        scenario.map.clone()
    } else {
        map_path(scenario).display().to_string()
    }
}

/// The scenario's map file, resolved against the scenario's folder (for a non-built-in map).
pub fn map_path(scenario: &Scenario) -> PathBuf {
    resolve_map_path(&scenario.map, &scenario.base_dir)
}

fn resolve_map_path(map: &str, base_dir: &std::path::Path) -> PathBuf {
    let p = PathBuf::from(map);
    if p.is_absolute() { p } else { base_dir.join(p) }
}

/// Turns file positions into world points on the scenario's map.
struct Resolver<'a> {
    scenario: &'a Scenario,
    map: &'a RoadMap,
    ego_path: Option<&'a Path>,
}

impl Resolver<'_> {
    /// The world point of `p`, written at `field`.
    fn point(&self, p: &Position, field: &str) -> Result<DVec2, ScenarioError> {
        match *p {
            Position::Point([x, y]) => Ok(DVec2::new(x, y)),
            Position::Lane {
                lane,
                s_m,
                offset_m,
            } => {
                let l = self.map.lane(lane).ok_or_else(|| {
                    self.scenario
                        .invalid(field, format!("no lane {lane} on {}", self.map.source))
                })?;
                let path = l.path();
                if !(0.0..=path.length() + 1e-6).contains(&s_m) {
                    return Err(self.scenario.invalid(
                        field,
                        format!(
                            "s = {s_m} m is off lane {lane} (its length is {:.2} m)",
                            path.length()
                        ),
                    ));
                }
                let (q, t) = path.sample(s_m);
                Ok(q + t.perp() * offset_m)
            }
            Position::Crosswalk {
                crosswalk,
                side,
                offset_m,
            } => {
                let c = self
                    .map
                    .crosswalks
                    .iter()
                    .find(|c| c.id == crosswalk)
                    .ok_or_else(|| {
                        self.scenario.invalid(
                            field,
                            format!("no crosswalk {crosswalk} on {}", self.map.source),
                        )
                    })?;
                let [a, b] = c.centerline();
                // The nearside end is the one further to the ego's right.
                let a_is_near = self
                    .ego_path
                    .is_none_or(|path| path.project(a).1 <= path.project(b).1);
                let (from, to) = match (side, a_is_near) {
                    (Side::Near, true) | (Side::Far, false) => (a, b),
                    _ => (b, a),
                };
                Ok(from + (to - from).normalize_or_zero() * offset_m)
            }
        }
    }
}

/// The ego spec of the scenario's ego entry, of its size (a car by default).
fn ego_spec(r: &Resolver, e: &EgoEntry) -> Result<EgoSpec, ScenarioError> {
    let mut spec = ego_route(r, e)?;
    spec.footprint = Footprint {
        length_m: e.length_m.unwrap_or(Footprint::CAR.length_m),
        width_m: e.width_m.unwrap_or(Footprint::CAR.width_m),
    };
    let placed = match (e.start_ttc_s, e.start_distance_m) {
        (Some(ttc), _) => Some((
            "ego.start_ttc_s",
            ttc * spec.speed_mps,
            format!("{ttc} s at {} km/h", e.speed_kmh),
        )),
        (None, Some(d)) => Some(("ego.start_distance_m", d, format!("{d} m"))),
        (None, None) => None,
    };
    if let Some((field, gap, what)) = placed {
        let scenario = r.scenario;
        let mut conflict = None;
        for (i, p) in scenario.pedestrian.iter().enumerate() {
            let pts = p
                .waypoints
                .iter()
                .enumerate()
                .map(|(k, w)| r.point(w, &format!("pedestrian.{i}.waypoints.{k}")))
                .collect::<Result<Vec<_>, _>>()?;
            if let Some((s, _)) = spec.path.crossing(&pts, 0.0) {
                conflict = Some(s);
                break;
            }
        }
        let conflict = conflict.ok_or_else(|| {
            scenario.invalid(field, "no pedestrian's path crosses the ego's route")
        })?;
        let need = gap + 0.5 * spec.footprint.length_m;
        if need > conflict {
            return Err(scenario.invalid(
                field,
                format!(
                    "{what} puts the ego {need:.1} m before the conflict point, and its route from ego.start begins {conflict:.1} m before it (move ego.start back)"
                ),
            ));
        }
        spec.path = spec.path.after(conflict - need);
    }
    Ok(spec)
}

/// The ego on its route (goal or lane list) at its speed.
fn ego_route(r: &Resolver, e: &EgoEntry) -> Result<EgoSpec, ScenarioError> {
    let scenario = r.scenario;
    let start = r.point(&e.start, "ego.start")?;
    let speed = kmh_to_mps(e.speed_kmh);
    if let Some(goal) = &e.goal {
        let goal = r.point(goal, "ego.goal")?;
        return EgoSpec::on_route(r.map, start, goal, speed)
            .map_err(|m| scenario.invalid("ego", m.to_string()));
    }
    let ids = e.route.as_deref().unwrap_or_default();
    let mut points: Vec<DVec2> = Vec::new();
    for (k, id) in ids.iter().enumerate() {
        let field = format!("ego.route.{k}");
        let lane = r
            .map
            .lane(*id)
            .ok_or_else(|| scenario.invalid(&field, format!("no lane {id} on {}", r.map.source)))?;
        if k > 0 && !lane.predecessors.contains(&ids[k - 1]) {
            return Err(scenario.invalid(
                &field,
                format!("lane {id} does not continue lane {}", ids[k - 1]),
            ));
        }
        points.extend(&lane.centerline);
    }
    let path = Path::new(points);
    let (s0, _) = path.project(start);
    Ok(EgoSpec {
        path: path.after(s0),
        speed_mps: speed,
        target_speed_mps: speed,
        footprint: Footprint::CAR,
        replay: None,
    })
}

/// The pedestrian's footprint.
fn pedestrian_footprint(size: Option<SizeEntry>) -> Footprint {
    match size {
        None => Footprint::PEDESTRIAN,
        Some(SizeEntry::Class(SizeClass::Adult)) => Footprint {
            length_m: 0.6,
            width_m: 0.5,
        },
        Some(SizeEntry::Class(SizeClass::Child)) => Footprint {
            length_m: 0.711,
            width_m: 0.298,
        },
        Some(SizeEntry::Explicit { length_m, width_m }) => Footprint { length_m, width_m },
    }
}

/// The start trigger of pedestrian `i`, resolved against the ego's route; an impossible
/// synchronisation is an error before the run.
fn trigger(
    scenario: &Scenario,
    i: usize,
    t: TriggerEntry,
    ego: Option<&EgoSpec>,
    waypoints: &[DVec2],
    profile: SpeedProfile,
    spawn_s: f64,
) -> Result<StartTrigger, ScenarioError> {
    let field = format!("pedestrian.{i}.start");
    let meet = |offset: f64| -> Result<(&EgoSpec, f64, f64), ScenarioError> {
        let e = ego.ok_or_else(|| {
            scenario.invalid(&field, "this trigger watches the ego, and there is none")
        })?;
        let (ego_s, ped_s) = e.path.crossing(waypoints, offset).ok_or_else(|| {
            scenario.invalid(
                &field,
                "the pedestrian's path never crosses the ego's route there",
            )
        })?;
        Ok((e, ego_s, ped_s))
    };
    Ok(match t {
        TriggerEntry::Time { at_s } => StartTrigger::AtTime { at_s },
        TriggerEntry::EgoDistance { distance_m } => StartTrigger::EgoWithin { distance_m },
        TriggerEntry::EgoTimeToArrival { tta_s } => {
            let (_, ego_s, _) = meet(0.0)?;
            StartTrigger::EgoTimeToArrival {
                ego_s_m: ego_s,
                tta_s,
            }
        }
        TriggerEntry::Sync {
            impact_pct,
            front_gap_m,
        } => {
            let w = ego.map_or(0.0, |e| e.footprint.width_m);
            let (e, ego_s, ped_s) = meet((impact_pct / 100.0 - 0.5) * w)?;
            let ego_s = ego_s - front_gap_m;
            let walk_s = profile.time_to_cover(ped_s);
            let front0 = 0.5 * e.footprint.length_m + e.speed_mps * spawn_s;
            let ego_s_left = if e.speed_mps > 0.0 {
                (ego_s - front0) / e.speed_mps
            } else {
                f64::INFINITY
            };
            if !ego_s_left.is_finite() || ego_s_left + scenario.dt_s < walk_s {
                return Err(scenario.invalid(
                    &field,
                    format!(
                        "impossible: the pedestrian needs {walk_s:.2} s to reach the conflict point, and the ego's front gets there {ego_s_left:.2} s after the pedestrian appears (move the ego back or the pedestrian closer)"
                    ),
                ));
            }
            StartTrigger::Sync {
                ego_s_m: ego_s,
                walk_s,
            }
        }
    })
}

/// Mixed into the run's seed for the crowds' draws.
const CROWD_STREAM: u64 = 0xC0_0D5E_ED00_C0D5;
/// Mixed into the run's seed for the draws of the pedestrians' walks on (`walk_on`).
const WALK_ON_STREAM: u64 = 0x3A1C_0A57_EE75_0A11;

/// Queues every agent of the scenario through the spawn builder API (a replayed log's first);
/// per-seed jitter is drawn from a generator seeded with `seed`. Returns what was replayed.
pub fn queue_agents(
    scenario: &Scenario,
    map: &RoadMap,
    seed: u64,
    queue: &mut SpawnQueue,
) -> Result<Option<ReplayReport>, ScenarioError> {
    queue_agents_on(
        scenario,
        map,
        road_edges(scenario, map).as_ref(),
        seed,
        queue,
    )
}

/// The road's edge a run of `scenario` needs (for its crowds, its pedestrians' walks on and the
/// pedestrians a replayed log hands over), once per run; a host app that queues the agents
/// itself ([`queue_agents`]) inserts it as a resource.
pub fn road_edges(scenario: &Scenario, map: &RoadMap) -> Option<RoadEdges> {
    let reactive_pedestrians = scenario
        .replay
        .as_ref()
        .is_some_and(|r| r.agents == ReplayAgents::Reactive);
    let walks_on = scenario.pedestrian.iter().any(|p| p.walk_on.is_some());
    (!scenario.crowd.is_empty() || reactive_pedestrians || walks_on).then(|| RoadEdges::of(map))
}

/// [`queue_agents`] with the map's road edges already built (`None`: the scenario needs none).
fn queue_agents_on(
    scenario: &Scenario,
    map: &RoadMap,
    edges: Option<&RoadEdges>,
    seed: u64,
    queue: &mut SpawnQueue,
) -> Result<Option<ReplayReport>, ScenarioError> {
    let replayed = scenario
        .replay
        .as_ref()
        .map(|r| crate::replay::queue(scenario, r, map, &map_path(scenario), queue))
        .transpose()?;
    let sim_err = |source| ScenarioError::Sim {
        path: scenario.source.clone(),
        source,
    };
    let tick_of = |s: f64| (s.max(0.0) / scenario.dt_s).round() as u64;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let jitter = |rng: &mut rand_chacha::ChaCha8Rng, j: f64| {
        if j > 0.0 {
            rng.random_range(-j..=j)
        } else {
            0.0
        }
    };
    let mut r = Resolver {
        scenario,
        map,
        ego_path: None,
    };
    let ego = match &replayed {
        Some((_, logged)) => Some(logged.clone()),
        None => scenario.ego.as_ref().map(|e| ego_spec(&r, e)).transpose()?,
    };
    r.ego_path = ego.as_ref().map(|e| &e.path);
    if let (Some(spec), None) = (&ego, &replayed) {
        queue
            .push(0, SpawnSpec::Ego(spec.clone()))
            .map_err(sim_err)?;
    }
    for (i, o) in scenario.obstacle.iter().enumerate() {
        let field = format!("obstacle.{i}.position");
        let position = r.point(&o.position, &field)?;
        let heading_rad = match o.heading_deg {
            Some(h) => h.to_radians(),
            None => map.nearest_lane(position, None).map_or(0.0, |(lane, _)| {
                let path = lane.path();
                let (s, _) = path.project(position);
                heading_of(path.sample(s).1)
            }),
        };
        let (length_m, width_m) = o.size_m();
        queue
            .push(
                0,
                SpawnSpec::Parked(ParkedSpec {
                    position,
                    heading_rad,
                    footprint: Footprint { length_m, width_m },
                }),
            )
            .map_err(sim_err)?;
    }
    // Their own stream: a walk on changes no other agent's draws.
    let mut walk_on_rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ WALK_ON_STREAM);
    for (i, p) in scenario.pedestrian.iter().enumerate() {
        let speed_mps = match (p.speed_kmh, p.walker) {
            (Some(kmh), _) => kmh_to_mps((kmh + jitter(&mut rng, p.speed_jitter_kmh)).max(0.0)),
            (None, Some(w)) => w.draw_speed_mps(&mut rng),
            (None, None) => 0.0,
        };
        let spawn = (p.spawn_s + jitter(&mut rng, p.spawn_jitter_s)).max(0.0);
        let hesitation = p.hesitate.map(|h| Hesitation {
            at_waypoint: h.at_waypoint,
            wait_s: h.wait_s.unwrap_or_else(|| draw_hesitation_s(&mut rng)),
            turn_back: h.then == AfterHesitation::Return,
        });
        let waypoints = p
            .waypoints
            .iter()
            .enumerate()
            .map(|(k, w)| r.point(w, &format!("pedestrian.{i}.waypoints.{k}")))
            .collect::<Result<Vec<DVec2>, _>>()?;
        let sidewalk = p
            .walk_on
            .map(|w| {
                let field = format!("pedestrian.{i}.walk_on");
                // The way it walks to its end: back to its start when it turns back.
                let walked: Vec<DVec2> = match hesitation {
                    Some(h) if h.turn_back => waypoints
                        .iter()
                        .take(h.at_waypoint + 1)
                        .rev()
                        .copied()
                        .collect(),
                    _ => waypoints.clone(),
                };
                if walked.last().is_some_and(|e| map.on_road(*e)) {
                    return Err(scenario.invalid(
                        &field,
                        "a walk on starts off the road: the path's end lies on it",
                    ));
                }
                let edges = edges.ok_or_else(|| {
                    scenario.invalid(&field, "the map has no road edge to walk along")
                })?;
                crate::walk_on::walk_on(&w, &walked, edges, &mut walk_on_rng)
                    .map_err(|m| scenario.invalid(&field, m))
            })
            .transpose()?;
        let profile = SpeedProfile {
            speed_mps,
            accel_distance_m: p.accel_distance_m.unwrap_or(0.0),
        };
        let spawn_tick = tick_of(spawn);
        let trigger = p
            .start
            .map(|t| {
                trigger(
                    scenario,
                    i,
                    t,
                    ego.as_ref(),
                    &waypoints,
                    profile,
                    spawn_tick as f64 * scenario.dt_s,
                )
            })
            .transpose()?;
        let spec = PedestrianSpec {
            waypoints,
            speed_mps,
            kerb_wait: p.kerb_wait.map(|k| KerbWait {
                at_waypoint: k.at_waypoint,
                min_gap_s: k.min_gap_s,
                startup_s: k.startup_s,
            }),
            hesitation,
            speed_change: p.speed_change.map(|c| SpeedChange {
                at_waypoint: c.at_waypoint,
                speed_mps: kmh_to_mps(c.speed_kmh),
            }),
            footprint: pedestrian_footprint(p.size),
            trigger,
            script: (p.motion == Motion::Scripted).then_some(profile),
            sidewalk,
        };
        queue
            .push(spawn_tick, SpawnSpec::Pedestrian(spec))
            .map_err(sim_err)?;
    }
    for (i, v) in scenario.vehicle.iter().enumerate() {
        let start = r.point(&v.start, &format!("vehicle.{i}.start"))?;
        let goal = r.point(&v.goal, &format!("vehicle.{i}.goal"))?;
        let mut spec = VehicleSpec::on_route(map, start, goal, kmh_to_mps(v.speed_kmh))
            .map_err(|m| scenario.invalid(&format!("vehicle.{i}"), m.to_string()))?;
        spec.attentive = v.attentive;
        spec.reaction_time_s = v.reaction_time_s;
        spec.scripted = v.motion == Motion::Scripted;
        queue
            .push(tick_of(v.spawn_s), SpawnSpec::Vehicle(spec))
            .map_err(sim_err)?;
    }
    if let (false, Some(edges)) = (scenario.crowd.is_empty(), edges) {
        // Their own stream: a crowd changes no other agent's draws.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ CROWD_STREAM);
        for (i, c) in scenario.crowd.iter().enumerate() {
            let field = format!("crowd.{i}");
            let center = r.point(&c.center, &format!("{field}.center"))?;
            let members = crate::crowd::members(c, center, edges, &mut rng)
                .map_err(|m| scenario.invalid(&field, m))?;
            for (spawn_s, spec) in members {
                queue
                    .push(tick_of(spawn_s), SpawnSpec::Pedestrian(spec))
                    .map_err(sim_err)?;
            }
        }
    }
    Ok(replayed.map(|(report, _)| report))
}

/// Checks before any run that every agent of the scenario can be placed on `map` with `seed`
/// (map ids exist, routes exist, triggers are possible).
pub fn preflight(scenario: &Scenario, map: &RoadMap, seed: u64) -> Result<(), ScenarioError> {
    queue_agents(scenario, map, seed, &mut SpawnQueue::default()).map(|_| ())
}

/// The planner a scenario asks for (`default` when it names none), with its settings.
pub fn planner_for(scenario: &Scenario, default: PlannerName) -> PlannerKind {
    let named = scenario.ego.as_ref().and_then(|e| e.planner);
    builtin_planner(scenario, named.unwrap_or(default))
}

/// Built-in planner `name` with the scenario's `planner_params`.
pub fn builtin_planner(scenario: &Scenario, name: PlannerName) -> PlannerKind {
    let p = scenario
        .ego
        .as_ref()
        .map(|e| e.planner_params)
        .unwrap_or_default();
    match name {
        PlannerName::Baseline => {
            let d = Following::default();
            PlannerKind::Baseline(BaselinePlanner {
                following: Following {
                    comfort_decel_mps2: p.comfort_decel_mps2.unwrap_or(d.comfort_decel_mps2),
                    time_headway_s: p.time_headway_s.unwrap_or(d.time_headway_s),
                    ..d
                },
            })
        }
        PlannerName::Predictive => {
            let d = PredictivePlanner::default();
            PlannerKind::Predictive(PredictivePlanner {
                margin_m: p.margin_m.unwrap_or(d.margin_m),
                max_decel_mps2: p.max_decel_mps2.unwrap_or(d.max_decel_mps2),
                comfort_decel_mps2: p.comfort_decel_mps2.unwrap_or(d.comfort_decel_mps2),
                reaction_latency_s: p.reaction_latency_s.unwrap_or(d.reaction_latency_s),
                prediction_latency_s: p.prediction_latency_s.unwrap_or(d.prediction_latency_s),
                max_jerk_mps3: p.max_jerk_mps3.or(d.max_jerk_mps3),
                ..d
            })
        }
        PlannerName::Cruise => PlannerKind::Cruise,
    }
}

/// A planner chosen for the runs of one or many scenarios (`--planner`).
#[derive(Clone, Debug, PartialEq)]
pub enum PlannerChoice {
    /// A built-in planner, with each scenario's `planner_params`.
    Builtin(PlannerName),
    /// This planner as it is (an external or registered one).
    Given(PlannerKind),
}

impl PlannerChoice {
    /// The planner for a run of `scenario`.
    pub fn for_scenario(&self, scenario: &Scenario) -> PlannerKind {
        match self {
            PlannerChoice::Builtin(name) => builtin_planner(scenario, *name),
            PlannerChoice::Given(kind) => kind.clone(),
        }
    }

    /// Report name.
    pub fn name(&self) -> String {
        match self {
            PlannerChoice::Builtin(name) => name.as_str().into(),
            PlannerChoice::Given(kind) => kind.name(),
        }
    }
}

/// The ego's sensor model of `scenario` (perfect without a `[perception]` section).
pub fn sensor_model(scenario: &Scenario) -> SensorModel {
    let occluders = scenario
        .occluder
        .iter()
        .map(|o| o.polygon.iter().map(|p| DVec2::new(p[0], p[1])).collect())
        .collect();
    scenario
        .perception
        .unwrap_or_default()
        .sensor_model(occluders)
}

/// Builds the simulation for `scenario`; `extend` adds further plugins (predictors, …).
pub fn build(
    scenario: &Scenario,
    opts: &RunOptions,
    extend: impl FnOnce(&mut App),
) -> Result<Simulation, ScenarioError> {
    let map = load_map(scenario)?;
    let mut queue = SpawnQueue::default();
    let seed = opts.seed.unwrap_or(scenario.seed);
    let edges = road_edges(scenario, &map);
    let replayed = queue_agents_on(scenario, &map, edges.as_ref(), seed, &mut queue)?;
    let config = SimConfig {
        seed,
        dt_s: scenario.dt_s,
        record: true,
    };
    let mut sim = Simulation::new(map, config);
    sim.app.insert_resource(queue);
    if let Some(edges) = edges {
        sim.app.insert_resource(edges);
    }
    if let Some(r) = replayed {
        sim.app.insert_resource(Replayed(r));
    }
    sim.app.insert_resource(sensor_model(scenario));
    sim.app.insert_resource(scenario.pedestrian_model.model());
    let planner = opts
        .planner
        .instantiate(&map_name(scenario))
        .map_err(|e| scenario.invalid("planner", e.to_string()))?;
    sim.app.add_plugins(PlannerPlugin::new(planner));
    extend(&mut sim.app);
    Ok(sim)
}

/// Runs a scenario to its end with the baseline planner.
pub fn run(scenario: &Scenario, opts: &RunOptions) -> Result<RunOutput, ScenarioError> {
    run_with(scenario, opts, |_| {})
}

/// Runs a scenario to its end; `extend` adds further plugins before the first tick.
pub fn run_with(
    scenario: &Scenario,
    opts: &RunOptions,
    extend: impl FnOnce(&mut App),
) -> Result<RunOutput, ScenarioError> {
    let duration = opts.duration_s.unwrap_or(scenario.duration_s);
    scenario.check_duration(duration)?;
    let mut sim = build(scenario, opts, extend)?;
    if let Some(r) = sim.world().get_resource::<Replayed>()
        && duration > r.0.span_s + 1e-9
    {
        return Err(scenario.invalid(
            "duration_s",
            format!(
                "{duration} s runs past the end of the replayed log ({} s)",
                r.0.span_s
            ),
        ));
    }
    let ticks = (duration / scenario.dt_s).round() as u64;
    for _ in 0..ticks {
        sim.step().map_err(|source| ScenarioError::Sim {
            path: scenario.source.clone(),
            source,
        })?;
    }
    let seed = opts.seed.unwrap_or(scenario.seed);
    let map = sim.world().resource::<RoadMap>();
    let source = map.source.clone();
    let crossings: Vec<[DVec2; 4]> = map.crosswalks.iter().map(|c| c.polygon()).collect();
    let mut log = sim
        .world_mut()
        .remove_resource::<RunLog>()
        .unwrap_or_default();
    if log.predictor.is_empty() {
        log.predictor = "none".into();
    }
    let sensor = sim.world().resource::<SensorModel>().clone();
    let mut report = report(scenario, &source, &crossings, seed, ticks, &log);
    // A planner without a probe (`Planner::probe`) records no choices: nothing measured.
    report.planning_aware = sim
        .world_mut()
        .remove_resource::<PlanningProbe>()
        .filter(|p| !p.choices.is_empty())
        .map(|p| crate::planning_aware::summarise(&p.choices, &log));
    report.replay = sim.world_mut().remove_resource::<Replayed>().map(|r| {
        let mut r = r.0;
        r.count_collisions(&log.collisions);
        r
    });
    let sightings = detection::sightings(&log);
    report.perception = PerceptionReport {
        sensor,
        pedestrians: detection::pedestrian_detections(&log, &sightings),
        sightings,
    };
    Ok(RunOutput { report, log })
}

fn report(
    scenario: &Scenario,
    map: &str,
    crossings: &[[DVec2; 4]],
    seed: u64,
    ticks: u64,
    log: &RunLog,
) -> RunReport {
    let agents = log
        .agents
        .iter()
        .map(|a| {
            let states = log.ticks.iter().filter_map(|t| t.state(a.id));
            let (positions, headings_rad) = states
                .map(|s| ([s.position.x, s.position.y], s.heading_rad))
                .unzip();
            AgentTrack {
                id: a.id,
                kind: a.kind,
                footprint: a.footprint,
                spawn_tick: a.spawn_tick,
                positions,
                headings_rad,
            }
        })
        .collect();
    RunReport {
        scenario: scenario.name.clone(),
        map: map.to_string(),
        planner: log.planner.clone(),
        seed,
        weights: None,
        dt_s: log.dt_s,
        ticks,
        safety: SafetyMetrics::compute(log, crossings),
        accuracy: accuracy::compute(log),
        collisions: log.collisions.clone(),
        agents,
        perception: PerceptionReport::default(),
        oracle: None,
        planning_aware: None,
        replay: None,
        recording: None,
    }
}

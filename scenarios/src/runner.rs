//! The runner: builds a world from a scenario, runs it headless, and reports metrics.

use std::path::PathBuf;

use bevy_app::App;
use crossloop_planner::{PlannerKind, PlannerPlugin};
use crossloop_sim::agents::pedestrian::{Hesitation, KerbWait, draw_hesitation_s};
use crossloop_sim::components::{AgentId, AgentKind, Footprint};
use crossloop_sim::map::{RoadMap, av2, builtin};
use crossloop_sim::metrics::SafetyMetrics;
use crossloop_sim::metrics::accuracy::{self, AccuracyMetrics};
use crossloop_sim::record::{CollisionRecord, RunLog};
use crossloop_sim::world::spawn::{EgoSpec, PedestrianSpec, SpawnQueue, SpawnSpec, VehicleSpec};
use crossloop_sim::{SimConfig, Simulation};
use glam::DVec2;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::format::{AfterHesitation, Scenario, ScenarioError, kmh_to_mps};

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
    /// Seed used.
    pub seed: u64,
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
    let sim_err = |source| ScenarioError::Sim {
        path: scenario.source.clone(),
        source,
    };
    if scenario.map.starts_with("builtin:") {
        builtin::load(&scenario.map).map_err(sim_err)
    } else {
        av2::load(&map_path(scenario)).map_err(sim_err)
    }
}

/// The scenario's map file, resolved against the scenario's folder (for a non-built-in map).
pub fn map_path(scenario: &Scenario) -> PathBuf {
    let p = PathBuf::from(&scenario.map);
    if p.is_absolute() {
        p
    } else {
        scenario.base_dir.join(p)
    }
}

fn pt(p: [f64; 2]) -> DVec2 {
    DVec2::new(p[0], p[1])
}

/// Queues every agent of the scenario through the spawn builder API; per-seed jitter is drawn
/// from a generator seeded with `seed`.
pub fn queue_agents(
    scenario: &Scenario,
    map: &RoadMap,
    seed: u64,
    queue: &mut SpawnQueue,
) -> Result<(), ScenarioError> {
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
    if let Some(e) = &scenario.ego {
        let spec = EgoSpec::on_route(map, pt(e.start), pt(e.goal), kmh_to_mps(e.speed_kmh))
            .map_err(sim_err)?;
        queue.push(0, SpawnSpec::Ego(spec)).map_err(sim_err)?;
    }
    for p in &scenario.pedestrian {
        let speed_mps = match (p.speed_kmh, p.walker) {
            (Some(kmh), _) => kmh_to_mps((kmh + jitter(&mut rng, p.speed_jitter_kmh)).max(0.0)),
            (None, Some(w)) => w.draw_speed_mps(&mut rng),
            (None, None) => 0.0,
        };
        let spawn = p.spawn_s + jitter(&mut rng, p.spawn_jitter_s);
        let hesitation = p.hesitate.map(|h| Hesitation {
            at_waypoint: h.at_waypoint,
            wait_s: h.wait_s.unwrap_or_else(|| draw_hesitation_s(&mut rng)),
            turn_back: h.then == AfterHesitation::Return,
        });
        let spec = PedestrianSpec {
            waypoints: p.waypoints.iter().copied().map(pt).collect(),
            speed_mps,
            kerb_wait: p.kerb_wait.map(|k| KerbWait {
                at_waypoint: k.at_waypoint,
                min_gap_s: k.min_gap_s,
                startup_s: k.startup_s,
            }),
            hesitation,
        };
        queue
            .push(tick_of(spawn), SpawnSpec::Pedestrian(spec))
            .map_err(sim_err)?;
    }
    for v in &scenario.vehicle {
        let mut spec = VehicleSpec::on_route(map, pt(v.start), pt(v.goal), kmh_to_mps(v.speed_kmh))
            .map_err(sim_err)?;
        spec.attentive = v.attentive;
        spec.reaction_time_s = v.reaction_time_s;
        queue
            .push(tick_of(v.spawn_s), SpawnSpec::Vehicle(spec))
            .map_err(sim_err)?;
    }
    Ok(())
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
    queue_agents(scenario, &map, seed, &mut queue)?;
    let config = SimConfig {
        seed,
        dt_s: scenario.dt_s,
        record: true,
    };
    let mut sim = Simulation::new(map, config);
    sim.app.insert_resource(queue);
    sim.app.add_plugins(PlannerPlugin {
        planner: opts.planner.clone(),
    });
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
    let report = report(scenario, &source, &crossings, seed, ticks, &log);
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
        seed,
        dt_s: log.dt_s,
        ticks,
        safety: SafetyMetrics::compute(log, crossings),
        accuracy: accuracy::compute(log),
        collisions: log.collisions.clone(),
        agents,
    }
}

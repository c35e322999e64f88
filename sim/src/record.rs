//! The run log: every agent's true state each tick, and collision records. Metrics are pure
//! functions of this log.

use std::collections::BTreeMap;

use bevy_ecs::prelude::*;
use glam::DVec2;
use serde::{Deserialize, Serialize};

use crate::components::{AgentId, AgentKind, Footprint, Pose, RoutePath, Velocity, in_id_order};
use crate::physics::Contacts;
use crate::world::{Clock, SimConfig};

/// Static facts about one agent.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentInfo {
    /// Id.
    pub id: AgentId,
    /// Kind.
    pub kind: AgentKind,
    /// Footprint.
    pub footprint: Footprint,
    /// Tick of the first recorded state.
    pub spawn_tick: u64,
    /// Route length for agents that follow a route (m).
    pub route_length_m: Option<f64>,
    /// Tick of the last recorded state of an agent that left the world.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub left_tick: Option<u64>,
}

/// True state of one agent at one tick.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentState {
    /// Id.
    pub id: AgentId,
    /// Position (world frame, m).
    pub position: DVec2,
    /// Heading (rad).
    pub heading_rad: f64,
    /// Velocity (m/s).
    pub velocity_mps: DVec2,
    /// Longitudinal acceleration during the last tick (m/s²).
    pub accel_mps2: f64,
    /// Progress along the route (m), for agents with one.
    pub progress_m: Option<f64>,
}

/// All agents' states at one tick, ordered by id.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TickRecord {
    /// Tick.
    pub tick: u64,
    /// States, ordered by agent id.
    pub states: Vec<AgentState>,
}

impl TickRecord {
    /// The state of agent `id`, if it was alive at this tick.
    pub fn state(&self, id: AgentId) -> Option<&AgentState> {
        self.states
            .binary_search_by_key(&id, |s| s.id)
            .ok()
            .map(|i| &self.states[i])
    }
}

/// One collision: two footprints that started touching.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CollisionRecord {
    /// Tick of first contact.
    pub tick: u64,
    /// Smaller agent id.
    pub a: AgentId,
    /// Larger agent id.
    pub b: AgentId,
    /// Kind of `a`.
    pub a_kind: AgentKind,
    /// Kind of `b`.
    pub b_kind: AgentKind,
    /// |v_a − v_b| at first contact (m/s).
    pub relative_speed_mps: f64,
    /// Whether the ego is one of the two.
    pub ego_involved: bool,
    /// Whether a pedestrian is one of the two.
    pub pedestrian_involved: bool,
}

/// One prediction as it was made.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PredictionRecord {
    /// Tick at which it was made.
    pub tick: u64,
    /// Agent predicted.
    pub id: AgentId,
    /// Future positions (world, m); entry k − 1 is the prediction for the state recorded at tick
    /// `tick − 1 + k` (the observation made at `tick` is the state recorded at `tick − 1`).
    pub positions: Vec<DVec2>,
}

/// What the ego's perception made of one agent at one tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Sighting {
    /// Agent.
    pub id: AgentId,
    /// In range, in the field of view and in sight.
    pub visible: bool,
    /// Visible and not dropped.
    pub detected: bool,
    /// A track exists (published to predictor and planner).
    pub tracked: bool,
}

/// Every non-ego agent's sighting at one tick, in id order.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PerceptionTick {
    /// Tick of the observation (it sees the state recorded at `tick − 1`).
    pub tick: u64,
    /// The perfect sensor: every agent alive at this tick was visible, detected and tracked
    /// (`sightings` is empty).
    pub all_seen: bool,
    /// Sightings in id order.
    pub sightings: Vec<Sighting>,
}

/// The recorded run.
#[derive(Resource, Clone, Debug, Default, Serialize, Deserialize)]
pub struct RunLog {
    /// Tick length (s).
    pub dt_s: f64,
    /// Agents in id order.
    pub agents: Vec<AgentInfo>,
    /// One record per tick (empty when recording is off).
    pub ticks: Vec<TickRecord>,
    /// Collisions in tick order.
    pub collisions: Vec<CollisionRecord>,
    /// Every pedestrian prediction, in tick then id order.
    pub predictions: Vec<PredictionRecord>,
    /// Name of the predictor in the loop (`none` when there was none).
    pub predictor: String,
    /// What perception saw, one record per tick.
    pub perception: Vec<PerceptionTick>,
    /// The ego's route (world, m), when there is an ego.
    pub ego_route: Vec<DVec2>,
    /// When each triggered pedestrian started, in the order they started.
    #[serde(default)]
    pub starts: Vec<TriggerStart>,
    /// Name of the ego's planner (empty without one).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub planner: String,
    /// The speed profiles the planner reported, in tick order (planners that report none leave
    /// this empty).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub plans: Vec<PlanRecord>,
}

/// The speed profile a planner chose at one tick.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanRecord {
    /// Tick at which it was planned.
    pub tick: u64,
    /// Planned speed at (k+1)·0.1 s from the tick, k = 0…59 (m/s).
    pub speeds_mps: Vec<f64>,
}

/// A pedestrian's start trigger firing.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TriggerStart {
    /// The pedestrian.
    pub id: AgentId,
    /// Tick at which it fired.
    pub tick: u64,
    /// Head start of a scripted walk (s).
    pub head_s: f64,
}

/// Every agent's recorded positions by tick.
pub type Positions = std::collections::BTreeMap<AgentId, std::collections::BTreeMap<u64, DVec2>>;

impl RunLog {
    /// Every agent's recorded positions by tick.
    pub fn positions(&self) -> Positions {
        let mut out = Positions::new();
        for t in &self.ticks {
            for s in &t.states {
                out.entry(s.id).or_default().insert(t.tick, s.position);
            }
        }
        out
    }
}

/// The realised future, steps 1…`steps`, of an agent observed at `tick` with recorded positions
/// `track`: observed at `tick` = recorded at `tick − 1`, so step k is recorded at `tick − 1 + k`;
/// a step with no record holds the last known point (first `from`).
pub fn realised_future(
    track: &std::collections::BTreeMap<u64, DVec2>,
    tick: u64,
    steps: usize,
    from: DVec2,
) -> Vec<DVec2> {
    let mut last = from;
    (1..=steps as u64)
        .map(|k| {
            if let Some(p) = track.get(&(tick + k - 1)) {
                last = *p;
            }
            last
        })
        .collect()
}

/// Start triggers replayed from an earlier run: each listed pedestrian starts at the tick (and
/// with the head start) it started then, whatever the ego does now.
#[derive(Resource, Clone, Debug, Default)]
pub struct ReplayStarts(pub std::collections::BTreeMap<AgentId, TriggerStart>);

impl ReplayStarts {
    /// The starts of `log`.
    pub fn of(log: &RunLog) -> Self {
        Self(log.starts.iter().map(|s| (s.id, *s)).collect())
    }
}

impl RunLog {
    /// Static facts about agent `id`.
    pub fn agent(&self, id: AgentId) -> Option<&AgentInfo> {
        self.agents
            .binary_search_by_key(&id, |a| a.id)
            .ok()
            .map(|i| &self.agents[i])
    }

    /// The state of `id` at `tick`, if it was alive then.
    pub fn state(&self, tick: u64, id: AgentId) -> Option<&AgentState> {
        self.ticks
            .get(usize::try_from(tick.checked_sub(self.ticks.first()?.tick)?).ok()?)?
            .state(id)
    }

    /// The ego's id, if there is one.
    pub fn ego(&self) -> Option<AgentId> {
        self.agents
            .iter()
            .find(|a| a.kind == AgentKind::Ego)
            .map(|a| a.id)
    }
}

/// Turns this tick's contacts into collision records.
pub fn collect_collisions(
    clock: Res<Clock>,
    contacts: Res<Contacts>,
    mut log: ResMut<RunLog>,
    agents: Query<(&AgentId, &AgentKind, &Velocity)>,
) {
    if contacts.started.is_empty() {
        return;
    }
    let mut involved: Vec<AgentId> = contacts.started.iter().flat_map(|&(a, b)| [a, b]).collect();
    involved.sort();
    let by_id: BTreeMap<AgentId, (AgentKind, DVec2)> = agents
        .iter()
        .filter(|(id, _, _)| involved.binary_search(id).is_ok())
        .map(|(id, k, v)| (*id, (*k, v.linear_mps)))
        .collect();
    for &(a, b) in &contacts.started {
        let (Some(&(ka, va)), Some(&(kb, vb))) = (by_id.get(&a), by_id.get(&b)) else {
            continue;
        };
        log.collisions.push(CollisionRecord {
            tick: clock.tick,
            a,
            b,
            a_kind: ka,
            b_kind: kb,
            relative_speed_mps: (va - vb).length(),
            ego_involved: ka == AgentKind::Ego || kb == AgentKind::Ego,
            pedestrian_involved: ka == AgentKind::Pedestrian || kb == AgentKind::Pedestrian,
        });
    }
}

/// Appends the tick's true states (and new agents' static facts) to the run log.
pub fn record_tick(
    clock: Res<Clock>,
    config: Res<SimConfig>,
    mut log: ResMut<RunLog>,
    fresh: Query<(&AgentId, &AgentKind, &Footprint, Option<&RoutePath>), Added<AgentId>>,
    agents: Query<(&AgentId, &Pose, &Velocity, Option<&RoutePath>)>,
) {
    log.dt_s = clock.dt_s;
    let known = log.agents.len();
    for (id, kind, fp, route) in &fresh {
        if let (AgentKind::Ego, Some(r)) = (kind, route) {
            log.ego_route.clone_from(&r.path.points);
        }
        log.agents.push(AgentInfo {
            id: *id,
            kind: *kind,
            footprint: *fp,
            spawn_tick: clock.tick,
            route_length_m: route.map(|r| r.path.length()),
            left_tick: None,
        });
    }
    if log.agents.len() > known {
        log.agents.sort_by_key(|a| a.id);
    }
    if !config.record {
        return;
    }
    let states = in_id_order(
        agents
            .iter()
            .map(|(id, pose, vel, route)| AgentState {
                id: *id,
                position: pose.position,
                heading_rad: pose.heading_rad,
                velocity_mps: vel.linear_mps,
                accel_mps2: vel.accel_mps2,
                progress_m: route.map(|r| r.progress_m),
            })
            .collect(),
        |s| s.id,
    );
    log.ticks.push(TickRecord {
        tick: clock.tick,
        states,
    });
}

/// Name a predictor gives the stationary guess for a pedestrian seen only once; not scored.
pub const FALLBACK: &str = "stationary-fallback";

/// Appends the pedestrian predictions made this tick (not the single-observation fallbacks).
pub fn record_predictions(
    clock: Res<Clock>,
    mut log: ResMut<RunLog>,
    preds: Query<(&AgentId, &AgentKind, &crate::components::Prediction)>,
) {
    let mut new: Vec<PredictionRecord> = Vec::new();
    let mut name: Option<&std::sync::Arc<str>> = None;
    for (id, k, p) in &preds {
        if *k != AgentKind::Pedestrian || p.predictor.is_empty() || &*p.predictor == FALLBACK {
            continue;
        }
        name.get_or_insert(&p.predictor);
        if p.made_at_tick == clock.tick && !p.positions.is_empty() {
            new.push(PredictionRecord {
                tick: clock.tick,
                id: *id,
                positions: p.positions.clone(),
            });
        }
    }
    if let Some(name) = name
        && log.predictor != **name
    {
        log.predictor = name.to_string();
    }
    new.sort_unstable_by_key(|r| r.id);
    log.predictions.extend(new);
}

/// Advances the clock by one tick.
pub fn advance_clock(mut clock: ResMut<Clock>) {
    clock.tick += 1;
}

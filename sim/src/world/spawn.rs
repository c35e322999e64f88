//! The spawn builder API: scenarios queue agents (with a spawn tick); the Spawn phase spawns
//! those that are due. Routes are resolved when queued, so a bad spawn is an error up front.

use bevy_ecs::prelude::*;
use glam::DVec2;

use crate::agents::junction::JunctionState;
use crate::agents::lane_change::LaneChange;
use crate::agents::pedestrian::{
    Hesitation, KerbWait, PedestrianBehaviour, SpeedChange, draw_startup_s,
};
use crate::agents::replay::Replay;
use crate::agents::sidewalk::SidewalkWalk;
use crate::agents::trigger::{ScriptedWalk, SpeedProfile, StartTrigger};
use crate::agents::vehicle::{Controls, DriverMemory, IdmDriver};
use crate::agents::walker::{HeadedWalker, PedestrianModel};
use crate::agents::{AgentGrid, GridEntry};
use crate::components::*;
use crate::error::SimError;
use crate::fault::{Fault, RunFault};
use crate::geometry::{Path, boxes_overlap, heading_of};
use crate::map::RoadMap;
use crate::perception::tracker::Track;
use crate::world::{Clock, SimConfig, SimRng};

/// The ego vehicle: a route to follow and a cruise speed.
#[derive(Clone, Debug)]
pub struct EgoSpec {
    /// Route centre line (world frame).
    pub path: Path,
    /// Initial speed (m/s).
    pub speed_mps: f64,
    /// Planner cruise speed (m/s).
    pub target_speed_mps: f64,
    /// Footprint.
    pub footprint: Footprint,
    /// Replayed from a log (the planner's command is then not applied).
    pub replay: Option<Replay>,
}

/// The lane-route centre line from `start` to `goal`, or an error naming `who`.
fn route_path(map: &RoadMap, start: DVec2, goal: DVec2, who: &str) -> Result<Path, SimError> {
    map.route_between(start, goal)
        .map(|r| r.path)
        .ok_or_else(|| {
            SimError::Spawn(format!(
                "no lane route for {who} from {start} to {goal} on {}",
                map.source
            ))
        })
}

impl EgoSpec {
    /// Ego on the map's lane route from `start` to `goal`.
    pub fn on_route(
        map: &RoadMap,
        start: DVec2,
        goal: DVec2,
        speed_mps: f64,
    ) -> Result<Self, SimError> {
        Ok(Self {
            path: route_path(map, start, goal, "the ego")?,
            speed_mps,
            target_speed_mps: speed_mps,
            footprint: Footprint::CAR,
            replay: None,
        })
    }
}

/// Another vehicle with an IDM driver.
#[derive(Clone, Debug)]
pub struct VehicleSpec {
    /// Route centre line (world frame).
    pub path: Path,
    /// Initial and desired speed (m/s).
    pub speed_mps: f64,
    /// Whether the driver brakes for pedestrians (false: a distracted driver).
    pub attentive: bool,
    /// Driver reaction time (s).
    pub reaction_time_s: f64,
    /// Scripted: holds its speed along its route and reacts to nothing.
    pub scripted: bool,
    /// Footprint.
    pub footprint: Footprint,
}

impl VehicleSpec {
    /// A vehicle on the map's lane route from `start` to `goal`.
    pub fn on_route(
        map: &RoadMap,
        start: DVec2,
        goal: DVec2,
        speed_mps: f64,
    ) -> Result<Self, SimError> {
        let path = route_path(map, start, goal, "a vehicle")?;
        Ok(Self {
            path,
            speed_mps,
            attentive: true,
            reaction_time_s: IdmDriver::default().reaction_time_s,
            scripted: false,
            footprint: Footprint::CAR,
        })
    }
}

/// A pedestrian walking a waypoint path.
#[derive(Clone, Debug)]
pub struct PedestrianSpec {
    /// Waypoints (world frame, m); the first is the start.
    pub waypoints: Vec<DVec2>,
    /// Desired walking speed (m/s).
    pub speed_mps: f64,
    /// Optional wait-at-kerb gap acceptance before leaving waypoint `at_waypoint`.
    pub kerb_wait: Option<KerbWait>,
    /// Optional stop on the way (then on, or back).
    pub hesitation: Option<Hesitation>,
    /// Optional change of pace on the way.
    pub speed_change: Option<SpeedChange>,
    /// Footprint (Euro NCAP adult or child target, or explicit).
    pub footprint: Footprint,
    /// Optional start trigger: it stands where it spawned until the trigger fires.
    pub trigger: Option<StartTrigger>,
    /// Optional scripted walk along the waypoints (no reactions to anything).
    pub script: Option<SpeedProfile>,
    /// Optional walk along the sidewalk from the first waypoint (the way ahead chosen as it
    /// goes; needs the map's [`RoadEdges`](crate::map::road_edge::RoadEdges) resource).
    pub sidewalk: Option<SidewalkWalk>,
}

impl PedestrianSpec {
    /// A reactive adult walking `waypoints` at `speed_mps`.
    pub fn walking(waypoints: Vec<DVec2>, speed_mps: f64) -> Self {
        Self {
            waypoints,
            speed_mps,
            kerb_wait: None,
            hesitation: None,
            speed_change: None,
            footprint: Footprint::PEDESTRIAN,
            trigger: None,
            script: None,
            sidewalk: None,
        }
    }
}

/// A parked vehicle or other static obstacle: a box that blocks (and is seen) but never moves.
#[derive(Clone, Debug)]
pub struct ParkedSpec {
    /// Centre (world frame, m).
    pub position: DVec2,
    /// Heading (rad).
    pub heading_rad: f64,
    /// Footprint.
    pub footprint: Footprint,
}

/// An agent replayed from a log.
#[derive(Clone, Debug)]
pub struct ReplaySpec {
    /// Kind (a pedestrian, or a vehicle for every other road user and object).
    pub kind: AgentKind,
    /// Footprint.
    pub footprint: Footprint,
    /// The logged trajectory and its hand-over.
    pub replay: Replay,
}

/// What to spawn.
#[derive(Clone, Debug)]
pub enum SpawnSpec {
    /// The ego.
    Ego(EgoSpec),
    /// Another vehicle.
    Vehicle(VehicleSpec),
    /// A pedestrian.
    Pedestrian(PedestrianSpec),
    /// A parked vehicle or static obstacle.
    Parked(ParkedSpec),
    /// An agent replayed from a log.
    Replayed(ReplaySpec),
}

/// Agents waiting for their spawn tick, in queue order (which is also id order).
#[derive(Resource, Default, Debug)]
pub struct SpawnQueue {
    pending: Vec<(u64, AgentId, SpawnSpec)>,
    next_id: u32,
}

impl SpawnQueue {
    /// Queues an agent to appear at `tick`; returns its id.
    pub fn push(&mut self, tick: u64, spec: SpawnSpec) -> Result<AgentId, SimError> {
        match &spec {
            SpawnSpec::Ego(e) if e.path.points.len() < 2 => {
                return Err(SimError::Spawn(
                    "the ego route needs at least two points".into(),
                ));
            }
            SpawnSpec::Vehicle(v) if v.path.points.len() < 2 => {
                return Err(SimError::Spawn(
                    "a vehicle route needs at least two points".into(),
                ));
            }
            SpawnSpec::Pedestrian(p) if p.waypoints.is_empty() => {
                return Err(SimError::Spawn(
                    "a pedestrian needs at least one waypoint".into(),
                ));
            }
            _ => {}
        }
        if self
            .pending
            .iter()
            .any(|(_, _, s)| matches!(s, SpawnSpec::Ego(_)))
            && matches!(spec, SpawnSpec::Ego(_))
        {
            return Err(SimError::Spawn("a scenario has at most one ego".into()));
        }
        let id = AgentId(self.next_id);
        self.next_id += 1;
        self.pending.push((tick, id, spec));
        Ok(id)
    }

    /// Number of agents still waiting.
    pub fn len(&self) -> usize {
        self.pending.len()
    }

    /// Whether nothing is waiting.
    pub fn is_empty(&self) -> bool {
        self.pending.is_empty()
    }
}

/// Comfortable deceleration of the ego's curve-speed envelope (m/s²).
pub const EGO_COMFORT_DECEL_MPS2: f64 = 3.0;

/// Largest footprint diagonal the spawn-overlap search allows for (m; a bus is ≈ 12.2 m).
const MAX_FOOTPRINT_DIAGONAL_M: f64 = 20.0;

/// The first agent in `grid` that `keep` accepts and whose footprint a footprint `fp` at
/// `(p, h)` would overlap.
fn overlapping<'g>(
    grid: &'g AgentGrid,
    p: DVec2,
    h: f64,
    fp: &Footprint,
    keep: impl Fn(&GridEntry) -> bool,
) -> Option<&'g GridEntry> {
    let half = |f: &Footprint| DVec2::new(0.5 * f.length_m, 0.5 * f.width_m);
    let reach = fp.half_diagonal_m() + 0.5 * MAX_FOOTPRINT_DIAGONAL_M;
    grid.near(p, reach).find(|e| {
        keep(e)
            && boxes_overlap(
                (p, h, half(fp)),
                (e.position, e.heading_rad, half(&e.footprint)),
            )
    })
}

/// The fault of an agent spawned overlapping `other`.
fn overlap_fault(tick: u64, id: AgentId, kind: AgentKind, p: DVec2, other: &GridEntry) -> Fault {
    Fault {
        tick,
        agent: Some(id),
        what: format!(
            "{kind:?} spawned at {p} overlapping {:?} {} (move the spawn or delay it)",
            other.kind, other.id.0
        )
        .to_lowercase(),
    }
}

/// The position, unit direction, footprint and kind an agent spawns with at time `t_s`.
fn spawn_pose(spec: &SpawnSpec, t_s: f64) -> (DVec2, DVec2, Footprint, AgentKind) {
    let logged = |r: &Replay| {
        r.path
            .at(t_s)
            .map(|s| (s.position, DVec2::from_angle(s.heading_rad)))
    };
    match spec {
        SpawnSpec::Ego(e) => {
            let (p, t) = e
                .replay
                .as_ref()
                .and_then(logged)
                .unwrap_or_else(|| e.path.sample(0.0));
            (p, t, e.footprint, AgentKind::Ego)
        }
        SpawnSpec::Replayed(r) => {
            let (p, t) = logged(&r.replay).unwrap_or((DVec2::ZERO, DVec2::X));
            (p, t, r.footprint, r.kind)
        }
        SpawnSpec::Vehicle(v) => {
            let (p, t) = v.path.sample(0.0);
            (p, t, v.footprint, AgentKind::Vehicle)
        }
        SpawnSpec::Pedestrian(s) => {
            let start = s.waypoints[0];
            let dir = s
                .waypoints
                .get(1)
                .map_or(DVec2::X, |w| (*w - start).normalize_or(DVec2::X));
            (start, dir, s.footprint, AgentKind::Pedestrian)
        }
        SpawnSpec::Parked(o) => (
            o.position,
            DVec2::from_angle(o.heading_rad),
            o.footprint,
            AgentKind::Vehicle,
        ),
    }
}

/// Spawns every queued agent whose tick has come. A vehicle whose spawn area is occupied waits
/// there until it is free, unless its own footprint overlaps an ego or pedestrian spawned in the
/// same tick; an ego or pedestrian whose footprint would overlap an agent already there (or
/// spawned in the same tick) is a fault of the run, not a silent collision or delay.
#[allow(clippy::too_many_arguments)]
pub fn spawn_due(
    mut commands: Commands,
    mut queue: ResMut<SpawnQueue>,
    clock: Res<Clock>,
    map: Res<RoadMap>,
    mut rng: ResMut<SimRng>,
    mut fault: ResMut<RunFault>,
    present: Query<(&AgentId, &AgentKind, &Pose, &Footprint)>,
    config: Res<SimConfig>,
    model: Res<PedestrianModel>,
) {
    let headed = match *model {
        PedestrianModel::Headed(params) => Some(params),
        PedestrianModel::Legs => None,
    };
    if queue.pending.iter().all(|(t, _, _)| *t > clock.tick) {
        return;
    }
    let entry = |id, kind, position, heading_rad, footprint| GridEntry {
        id,
        kind,
        position,
        heading_rad,
        velocity_mps: DVec2::ZERO,
        footprint,
    };
    let mut occupied = AgentGrid::default();
    for (id, kind, pose, fp) in &present {
        occupied.insert(entry(*id, *kind, pose.position, pose.heading_rad, *fp));
    }
    let pending = std::mem::take(&mut queue.pending);
    let mut spawned_now: Vec<AgentId> = Vec::new();
    for (tick, id, spec) in pending {
        if tick > clock.tick {
            queue.pending.push((tick, id, spec));
            continue;
        }
        let (p, dir, fp, kind) = spawn_pose(&spec, clock.time_s());
        let h = heading_of(dir);
        if let SpawnSpec::Replayed(r) = spec {
            // The log is what it is: logged boxes may overlap, and that is the data's collision.
            occupied.insert(entry(id, kind, p, h, fp));
            let start = r.replay.path.at(clock.time_s());
            commands.spawn((
                (id, r.kind, r.footprint),
                Pose {
                    position: p,
                    heading_rad: h,
                },
                Velocity {
                    linear_mps: start.map_or(DVec2::ZERO, |s| s.velocity_mps),
                    accel_mps2: 0.0,
                },
                r.replay,
                (ObservedHistory::default(), Track::default()),
                Prediction::default(),
            ));
            continue;
        }
        if let SpawnSpec::Vehicle(v) = &spec {
            let fresh_person =
                |e: &GridEntry| e.kind != AgentKind::Vehicle && spawned_now.contains(&e.id);
            if let Some(other) = overlapping(&occupied, p, h, &fp, fresh_person) {
                fault.raise(overlap_fault(clock.tick, id, kind, p, other));
                continue;
            }
            // A vehicle waits until its footprint and its desired gap ahead (IDM s₀ + v·T) are free.
            let idm = IdmDriver::default();
            let ahead = idm.min_gap_m + v.speed_mps * idm.time_headway_s;
            let area = Footprint {
                length_m: fp.length_m + ahead,
                ..fp
            };
            if overlapping(&occupied, p + dir * 0.5 * ahead, h, &area, |_| true).is_some() {
                queue.pending.push((tick, id, spec));
                continue;
            }
        } else if let Some(other) = overlapping(&occupied, p, h, &fp, |_| true) {
            fault.raise(overlap_fault(clock.tick, id, kind, p, other));
            continue;
        }
        occupied.insert(entry(id, kind, p, h, fp));
        spawned_now.push(id);
        match spec {
            SpawnSpec::Ego(e) => {
                let mut ego = commands.spawn((
                    (
                        id,
                        AgentKind::Ego,
                        e.footprint,
                        Ego,
                        EgoGoal {
                            target_speed_mps: e.target_speed_mps,
                        },
                    ),
                    Pose {
                        position: p,
                        heading_rad: h,
                    },
                    Velocity {
                        linear_mps: dir * e.speed_mps,
                        accel_mps2: 0.0,
                    },
                    Bicycle::car(e.speed_mps),
                    RoutePlan::new(
                        &map,
                        &e.path,
                        IdmDriver::default().lateral_accel_mps2,
                        EGO_COMFORT_DECEL_MPS2,
                    ),
                    JunctionState::default(),
                    RoutePath {
                        path: e.path,
                        progress_m: 0.0,
                    },
                    EgoCommand::default(),
                    (ObservedHistory::default(), Track::default()),
                    Prediction::default(),
                ));
                if let Some(r) = e.replay {
                    if let Some(s) = r.path.at(clock.time_s()) {
                        ego.insert(Velocity {
                            linear_mps: s.velocity_mps,
                            accel_mps2: 0.0,
                        });
                    }
                    ego.insert(r);
                }
            }
            SpawnSpec::Vehicle(v) => {
                let driver = IdmDriver {
                    desired_speed_mps: v.speed_mps,
                    attentive: v.attentive,
                    reaction_time_s: v.reaction_time_s,
                    scripted: v.scripted,
                    ..IdmDriver::default()
                };
                commands.spawn((
                    (id, AgentKind::Vehicle, v.footprint),
                    Pose {
                        position: p,
                        heading_rad: h,
                    },
                    Velocity {
                        linear_mps: dir * v.speed_mps,
                        accel_mps2: 0.0,
                    },
                    driving(&map, v.path, v.speed_mps, driver, clock.tick),
                    (ObservedHistory::default(), Track::default()),
                    Prediction::default(),
                ));
            }
            SpawnSpec::Parked(o) => {
                commands.spawn((
                    (id, AgentKind::Vehicle, o.footprint),
                    Pose {
                        position: p,
                        heading_rad: h,
                    },
                    Velocity::default(),
                    (ObservedHistory::default(), Track::default()),
                    Prediction::default(),
                ));
            }
            SpawnSpec::Replayed(_) => {}
            SpawnSpec::Pedestrian(s) => {
                let standing = s.trigger.is_some() || s.script.is_some();
                let script = s.script.map(|profile| ScriptedWalk {
                    path: crate::geometry::Path::new(s.waypoints.clone()),
                    profile,
                    elapsed_s: 0.0,
                    sync: match s.trigger {
                        Some(StartTrigger::Sync { ego_s_m, walk_s }) => Some((ego_s_m, walk_s)),
                        _ => None,
                    },
                    last_rate: 1.0,
                    released: false,
                });
                let velocity = if standing {
                    DVec2::ZERO
                } else {
                    dir * s.speed_mps
                };
                let walker = headed.filter(|_| script.is_none()).map(|params| {
                    HeadedWalker::new(
                        p,
                        h,
                        velocity.length(),
                        s.speed_mps,
                        config.seed,
                        u64::from(id.0),
                    )
                    .settled(&params)
                });
                let mut ped = commands.spawn((
                    (id, AgentKind::Pedestrian, s.footprint),
                    Pose {
                        position: p,
                        heading_rad: h,
                    },
                    Velocity {
                        linear_mps: velocity,
                        accel_mps2: 0.0,
                    },
                    PedestrianBehaviour {
                        leaves_at_end: s.waypoints.last().is_some_and(|w| !map.on_road(*w)),
                        hesitation: s.hesitation,
                        speed_change: s.speed_change,
                        trigger: s.trigger,
                        script,
                        sidewalk: s.sidewalk,
                        ..PedestrianBehaviour::new(
                            s.waypoints,
                            s.speed_mps,
                            s.kerb_wait.map(|k| KerbWait {
                                startup_s: Some(
                                    k.startup_s.unwrap_or_else(|| draw_startup_s(&mut rng.0)),
                                ),
                                ..k
                            }),
                        )
                    },
                    (ObservedHistory::default(), Track::default()),
                    Prediction::default(),
                ));
                if let Some(w) = walker {
                    ped.insert(w);
                }
            }
        }
    }
}

/// The components of an IDM driver's vehicle on `path` at `speed_mps`: bicycle, route, plan,
/// junction, memory, lane change and controls.
fn driving(map: &RoadMap, path: Path, speed_mps: f64, driver: IdmDriver, tick: u64) -> impl Bundle {
    let plan = RoutePlan::new(
        map,
        &path,
        driver.lateral_accel_mps2,
        driver.comfort_decel_mps2,
    );
    (
        Bicycle::car(speed_mps),
        RoutePath {
            path,
            progress_m: 0.0,
        },
        driver,
        plan,
        JunctionState::default(),
        DriverMemory::alert_until(tick),
        LaneChange::default(),
        Controls::default(),
    )
}

/// The components that make a vehicle at `speed_mps` an attentive IDM driver on `path` with
/// desired speed `desired_speed_mps` (a replayed vehicle at its hand-over).
pub fn driven(
    map: &RoadMap,
    path: Path,
    speed_mps: f64,
    desired_speed_mps: f64,
    tick: u64,
) -> impl Bundle {
    let driver = IdmDriver {
        desired_speed_mps,
        ..IdmDriver::default()
    };
    driving(map, path, speed_mps, driver, tick)
}

//! Log replay: agents that move exactly as a recorded track log says (AV2 scenarios), and the
//! hand-over of a replayed agent to the simulator's own driver or walker model.
//!
//! Timing follows the run log's convention: the Kinematics phase of tick k puts a replayed agent
//! at its logged state at time (k + 1)·dt, which is the state recorded at tick k; it spawns at
//! the first tick k with logged states at k·dt and (k + 1)·dt, and leaves after the last tick
//! with a logged state to move to. Between logged steps (a tick finer than the log) positions,
//! velocities and headings are interpolated linearly; at a logged step they are the log's own
//! values, bit for bit.

use bevy_ecs::prelude::*;
use glam::DVec2;

use super::pedestrian::PedestrianBehaviour;
use super::sidewalk::{FROM_EDGE_RANGE_M, SidewalkWalk};
use super::walker::{HeadedWalker, PedestrianModel};
use crate::components::{AgentId, Pose, RoutePath, Velocity};
use crate::geometry::{Path, wrap_angle};
use crate::map::RoadMap;
use crate::map::road_edge::RoadEdges;
use crate::world::{Clock, SimConfig};

/// Fraction of a step within which a time counts as the logged step itself.
const ON_STEP: f64 = 1e-9;

/// One logged state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoggedState {
    /// Position (world frame, m).
    pub position: DVec2,
    /// Heading (rad).
    pub heading_rad: f64,
    /// Velocity (m/s).
    pub velocity_mps: DVec2,
}

/// A logged trajectory at a fixed step: states from step `first_step`, one per step.
#[derive(Clone, Debug, PartialEq)]
pub struct LoggedPath {
    /// Time between logged steps (s; 0.1 for AV2).
    pub step_s: f64,
    /// Step index of the first state.
    pub first_step: i64,
    /// States, one per step (gaps in the log filled by linear interpolation).
    pub states: Vec<LoggedState>,
}

fn lerp_state(a: &LoggedState, b: &LoggedState, f: f64) -> LoggedState {
    LoggedState {
        position: a.position.lerp(b.position, f),
        heading_rad: wrap_angle(a.heading_rad + wrap_angle(b.heading_rad - a.heading_rad) * f),
        velocity_mps: a.velocity_mps.lerp(b.velocity_mps, f),
    }
}

impl LoggedPath {
    /// A path from `(step, state)` pairs in step order; missing steps are interpolated. `None`
    /// when empty or out of order.
    pub fn from_steps(step_s: f64, steps: &[(i64, LoggedState)]) -> Option<Self> {
        let (first_step, first) = *steps.first()?;
        let mut states = vec![first];
        for w in steps.windows(2) {
            let ((s0, a), (s1, b)) = (w[0], w[1]);
            if s1 <= s0 {
                return None;
            }
            for k in 1..(s1 - s0) {
                states.push(lerp_state(&a, &b, k as f64 / (s1 - s0) as f64));
            }
            states.push(b);
        }
        Some(Self {
            step_s,
            first_step,
            states,
        })
    }

    /// Time of the first state (s).
    pub fn start_s(&self) -> f64 {
        self.first_step as f64 * self.step_s
    }

    /// Time of the last state (s).
    pub fn end_s(&self) -> f64 {
        (self.first_step + self.states.len() as i64 - 1) as f64 * self.step_s
    }

    /// The state at time `t_s`: a logged state at a logged step, interpolated between two;
    /// `None` outside the logged span.
    pub fn at(&self, t_s: f64) -> Option<LoggedState> {
        let x = t_s / self.step_s - self.first_step as f64;
        let last = self.states.len() as f64 - 1.0;
        if !(-ON_STEP..=last + ON_STEP).contains(&x) {
            return None;
        }
        let nearest = x.round();
        if (x - nearest).abs() <= ON_STEP {
            return self.states.get(nearest as usize).copied();
        }
        let i = x.floor() as usize;
        Some(lerp_state(
            &self.states[i],
            &self.states[i + 1],
            x - i as f64,
        ))
    }

    /// The first tick (of length `dt_s`) with states at its start and at its end.
    pub fn spawn_tick(&self, dt_s: f64) -> Option<u64> {
        let k = (self.start_s() / dt_s - ON_STEP).ceil().max(0.0) as u64;
        (self.at((k + 1) as f64 * dt_s).is_some()).then_some(k)
    }
}

/// What a replayed agent becomes at its hand-over.
#[derive(Clone, Debug)]
pub enum HandoverTo {
    /// The simulator's pedestrian model at `speed_mps`: one walking off the road goes on along
    /// the sidewalk (at its distance from the road's edge, the way it walks) for as far as the
    /// log has it walk; any other walks to `destination`.
    Walker {
        /// Where it walks when it does not walk the sidewalk (its last logged position).
        destination: DVec2,
        /// Desired walking speed (m/s).
        speed_mps: f64,
        /// The length of its logged path from the hand-over on (m).
        walk_m: f64,
    },
    /// An IDM driver on `path` (the lanes matched from its logged path).
    Driver {
        /// Route centre line from its position at the hand-over on.
        path: Path,
        /// Desired speed (m/s).
        desired_speed_mps: f64,
    },
}

/// A hand-over from the log to a model at a tick.
#[derive(Clone, Debug)]
pub struct Handover {
    /// Tick from which the model moves the agent.
    pub tick: u64,
    /// The model.
    pub to: HandoverTo,
}

/// Marks an agent replayed from a log; it moves as logged, reacts to nothing, until its
/// hand-over (if any).
#[derive(Component, Clone, Debug)]
pub struct Replay {
    /// The logged trajectory.
    pub path: LoggedPath,
    /// When and to what it is handed over.
    pub handover: Option<Handover>,
}

/// Puts every replayed agent at its logged state at the end of this tick (with its route
/// progress, for a replayed ego).
pub fn move_replayed(
    clock: Res<Clock>,
    mut q: Query<(&mut Pose, &mut Velocity, &Replay, Option<&mut RoutePath>)>,
) {
    let t = (clock.tick + 1) as f64 * clock.dt_s;
    for (mut pose, mut vel, replay, route) in &mut q {
        let Some(s) = replay.path.at(t) else { continue };
        let forward = DVec2::from_angle(s.heading_rad);
        vel.accel_mps2 = (s.velocity_mps.dot(forward) - vel.linear_mps.dot(forward)) / clock.dt_s;
        vel.linear_mps = s.velocity_mps;
        *pose = Pose {
            position: s.position,
            heading_rad: s.heading_rad,
        };
        if let Some(mut route) = route {
            let window = 10.0 + s.velocity_mps.length() * clock.dt_s;
            let (along, _) = route
                .path
                .project_near(s.position, route.progress_m, window);
            route.progress_m = along.max(route.progress_m);
        }
    }
}

/// Slowest walk handed over to the sidewalk (m/s): slower ones stand or shuffle, and their way
/// says nothing.
const SIDEWALK_HANDOVER_MPS: f64 = 0.3;

/// The sidewalk walk of a pedestrian at `p` moving at `v` off the road, for `walk_m`; `None`
/// on the road, standing, or without a road edge.
fn sidewalk_handover(p: DVec2, v: DVec2, walk_m: f64, edges: &RoadEdges) -> Option<SidewalkWalk> {
    let off = -edges.signed_distance(p)?;
    if v.length() < SIDEWALK_HANDOVER_MPS || off < FROM_EDGE_RANGE_M.0 || walk_m <= 0.0 {
        return None;
    }
    let (_, n) = edges.nearest(p)?;
    let side = if v.dot(n.perp()) >= 0.0 { 1.0 } else { -1.0 };
    Some(SidewalkWalk::new(
        off.min(FROM_EDGE_RANGE_M.1),
        side,
        walk_m,
    ))
}

/// Hands replayed agents whose hand-over tick has come to the walker or driver model (a
/// pedestrian under the headed walker gets its own walker, from its logged state).
pub fn hand_over(
    mut commands: Commands,
    (clock, config): (Res<Clock>, Res<SimConfig>),
    (map, edges, model): (Res<RoadMap>, Option<Res<RoadEdges>>, Res<PedestrianModel>),
    q: Query<(Entity, &AgentId, &Replay, &Pose, &Velocity)>,
) {
    let headed = matches!(*model, PedestrianModel::Headed(_));
    for (entity, id, replay, pose, vel) in &q {
        let Some(h) = replay.handover.as_ref().filter(|h| h.tick <= clock.tick) else {
            continue;
        };
        let mut e = commands.entity(entity);
        e.remove::<Replay>();
        match &h.to {
            HandoverTo::Walker {
                destination,
                speed_mps,
                walk_m,
            } => {
                let p = pose.position;
                let sidewalk = edges
                    .as_deref()
                    .and_then(|edges| sidewalk_handover(p, vel.linear_mps, *walk_m, edges));
                e.insert(match sidewalk {
                    Some(walk) => PedestrianBehaviour {
                        sidewalk: Some(walk),
                        ..PedestrianBehaviour::new(vec![p, p + vel.linear_mps], *speed_mps, None)
                    },
                    None => PedestrianBehaviour {
                        leaves_at_end: !map.on_road(*destination),
                        ..PedestrianBehaviour::new(vec![p, *destination], *speed_mps, None)
                    },
                });
                if headed {
                    let v = vel.linear_mps;
                    let heading = if v.length() > 1e-6 {
                        crate::geometry::heading_of(v)
                    } else {
                        pose.heading_rad
                    };
                    e.insert(HeadedWalker::new(
                        p,
                        heading,
                        v.length(),
                        *speed_mps,
                        config.seed,
                        u64::from(id.0),
                    ));
                }
            }
            HandoverTo::Driver {
                path,
                desired_speed_mps,
            } => {
                let speed = vel.linear_mps.dot(DVec2::from_angle(pose.heading_rad));
                e.insert(crate::world::spawn::driven(
                    &map,
                    path.clone(),
                    speed.max(0.0),
                    *desired_speed_mps,
                    clock.tick,
                ));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(x: f64, h: f64) -> LoggedState {
        LoggedState {
            position: DVec2::new(x, 0.0),
            heading_rad: h,
            velocity_mps: DVec2::new(x, 0.0),
        }
    }

    #[test]
    fn a_pedestrian_walking_off_the_road_is_handed_to_the_sidewalk_the_way_it_walks() {
        use crate::map::DrivableArea;
        // A road along x, y in 0…10.
        let boundary = [(-50.0, 0.0), (50.0, 0.0), (50.0, 10.0), (-50.0, 10.0)]
            .map(|(x, y)| DVec2::new(x, y))
            .to_vec();
        let edges = RoadEdges::of(&RoadMap::new(
            "road".into(),
            Vec::new(),
            Vec::new(),
            vec![DrivableArea { id: 1, boundary }],
        ));
        let below = DVec2::new(0.0, -3.0);
        let east = sidewalk_handover(below, DVec2::new(1.2, 0.1), 40.0, &edges).expect("walks");
        assert_eq!((east.offset_m, east.remaining_m), (3.0, 40.0));
        assert!(east.tangent(-DVec2::Y).distance(DVec2::X) < 1e-12);
        let west = sidewalk_handover(below, DVec2::new(-1.2, 0.0), 40.0, &edges).expect("walks");
        assert!(west.tangent(-DVec2::Y).distance(DVec2::NEG_X) < 1e-12);
        // Standing, on the road, or with nothing left to walk: no sidewalk walk.
        assert!(sidewalk_handover(below, DVec2::new(0.1, 0.0), 40.0, &edges).is_none());
        assert!(sidewalk_handover(DVec2::new(0.0, 5.0), DVec2::X, 40.0, &edges).is_none());
        assert!(sidewalk_handover(below, DVec2::X, 0.0, &edges).is_none());
    }

    #[test]
    fn logged_steps_are_exact_and_between_them_interpolated() {
        let p = LoggedPath::from_steps(
            0.1,
            &[
                (3, state(1.0, 3.1)),
                (4, state(2.0, -3.1)),
                (6, state(4.0, -3.1)),
            ],
        )
        .expect("path");
        assert_eq!(p.states.len(), 4, "the gap at step 5 is filled");
        assert_eq!(p.at(0.4).map(|s| s.position.x), Some(2.0));
        assert_eq!(p.at(0.6).map(|s| s.position.x), Some(4.0));
        assert!((p.at(0.5).expect("filled").position.x - 3.0).abs() < 1e-12);
        let mid = p.at(0.35).expect("between");
        assert!((mid.position.x - 1.5).abs() < 1e-9);
        // Heading interpolated the short way round ±π.
        assert!(mid.heading_rad.abs() > 3.1, "{}", mid.heading_rad);
        assert_eq!(p.at(0.29), None);
        assert_eq!(p.at(0.61), None);
        assert_eq!(p.spawn_tick(0.1), Some(3));
        assert_eq!(p.spawn_tick(0.05), Some(6));
        let single = LoggedPath::from_steps(0.1, &[(3, state(1.0, 0.0))]).expect("path");
        assert_eq!(
            single.spawn_tick(0.1),
            None,
            "one state: nothing to move to"
        );
        assert!(
            LoggedPath::from_steps(0.1, &[(3, state(1.0, 0.0)), (3, state(1.0, 0.0))]).is_none()
        );
    }
}

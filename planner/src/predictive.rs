//! Prediction-aware planner. Along its route the ego evaluates candidate speed profiles over the
//! 6 s horizon — keep (IDM toward cruise speed), brake at −1.5 / −3 / −6 / −8 m/s², stop before the
//! next crossing, creep at 1.5 m/s — and checks its swept footprint against every pedestrian's
//! predicted position at the same time, with a safety margin. It takes the most progressive
//! profile with no predicted conflict (never beyond −8 m/s²), and yields to a pedestrian on, or
//! predicted within 2 s to enter, a crossing on its route. Without predictions (`none`) it
//! treats each pedestrian as standing where it is seen now. Other vehicles and the route end are
//! followed with the baseline's [`Following`]. Commands take effect after `reaction_latency_s`.

use std::collections::{BTreeMap, VecDeque};

use bevy_ecs::prelude::*;
use crossloop_sim::agents::crossing;
use crossloop_sim::agents::route::envelope_over;
use crossloop_sim::agents::vehicle::{IdmDriver, Obstacle, idm_accel, pure_pursuit};
use crossloop_sim::components::*;
use crossloop_sim::map::RoadMap;
use crossloop_sim::world::Clock;

use crate::baseline::EgoQuery;
use crate::following::Following;
use glam::DVec2;

/// Settings of the prediction-aware planner.
#[derive(Resource, Clone, Debug, PartialEq)]
pub struct PredictivePlanner {
    /// Clearance kept between the ego's footprint and a predicted pedestrian centre (m).
    pub margin_m: f64,
    /// Largest deceleration (m/s², positive).
    pub max_decel_mps2: f64,
    /// Comfortable deceleration (m/s²).
    pub comfort_decel_mps2: f64,
    /// Creep speed (m/s).
    pub creep_mps: f64,
    /// Delay before a command takes effect (s).
    pub reaction_latency_s: f64,
    /// How far ahead a pedestrian's predicted entry onto a crossing makes the ego yield (s).
    pub yield_lookahead_s: f64,
    /// Following other vehicles and stopping at the route end (the baseline's).
    pub following: Following,
}

impl Default for PredictivePlanner {
    fn default() -> Self {
        Self {
            margin_m: 0.8,
            max_decel_mps2: 8.0,
            comfort_decel_mps2: 3.0,
            creep_mps: 1.5,
            reaction_latency_s: 0.0,
            yield_lookahead_s: 2.0,
            following: Following::default(),
        }
    }
}

const DT: f64 = PREDICTION_DT_S;
const PED_RADIUS_M: f64 = 0.3;

/// A candidate speed profile.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Profile {
    Keep,
    Brake(f64),
    StopAt(f64),
    Creep,
}

/// Speed and arc length at each 0.1 s step of a profile (60 steps).
fn rollout(
    profile: Profile,
    v0: f64,
    s0: f64,
    target: f64,
    cfg: &PredictivePlanner,
) -> Vec<(f64, f64)> {
    let idm = IdmDriver {
        desired_speed_mps: target,
        ..IdmDriver::default()
    };
    let (mut v, mut s) = (v0, s0);
    let mut out = Vec::with_capacity(PREDICTION_STEPS);
    for _ in 0..PREDICTION_STEPS {
        let a = match profile {
            Profile::Keep => idm_accel(&idm, v, None),
            Profile::Brake(b) => -b,
            Profile::StopAt(stop) => {
                let d = stop - s;
                if d <= 0.05 {
                    -cfg.max_decel_mps2
                } else {
                    -(v * v / (2.0 * d)).min(cfg.max_decel_mps2)
                }
            }
            Profile::Creep => {
                if v > cfg.creep_mps {
                    -cfg.comfort_decel_mps2
                } else {
                    (cfg.creep_mps - v) / DT
                }
            }
        };
        let v1 = (v + a.clamp(-cfg.max_decel_mps2, 3.0) * DT).max(0.0);
        s += 0.5 * (v + v1) * DT;
        v = v1;
        out.push((v, s));
    }
    out
}

/// Whether the ego's footprint along `roll` comes within the margin of a predicted pedestrian.
fn conflicts(
    route: &RoutePath,
    fp: &Footprint,
    roll: &[(f64, f64)],
    peds: &[(DVec2, Vec<DVec2>)],
    cfg: &PredictivePlanner,
) -> bool {
    let (hl, hw) = (
        0.5 * fp.length_m + cfg.margin_m + PED_RADIUS_M,
        0.5 * fp.width_m + cfg.margin_m + PED_RADIUS_M,
    );
    roll.iter().enumerate().any(|(k, &(_, s))| {
        let (p, t) = route.path.sample(s);
        peds.iter().any(|(_, traj)| {
            traj.get(k).or(traj.last()).is_some_and(|q| {
                let q = *q - p;
                q.dot(t).abs() <= hl && q.perp_dot(t).abs() <= hw
            })
        })
    })
}

/// The ego's command queue (reaction latency).
#[derive(Default)]
pub struct PlannerMemory {
    pending: BTreeMap<Entity, VecDeque<f64>>,
}

/// Each pedestrian's observed position now and its future at steps 1…60, as the planner sees
/// them.
fn pedestrian_futures<'a>(
    tick: u64,
    others: impl Iterator<Item = (&'a ObservedHistory, &'a AgentKind, &'a Prediction)>,
) -> Vec<(DVec2, Vec<DVec2>)> {
    others
        .filter(|(_, k, _)| **k == AgentKind::Pedestrian)
        .filter_map(|(h, _, p)| {
            let now = h.latest()?.position;
            let fresh = !p.positions.is_empty() && p.made_at_tick == tick;
            Some(if fresh {
                (now, p.positions.clone())
            } else {
                (now, vec![now; PREDICTION_STEPS])
            })
        })
        .collect()
}

/// Picks the profile and writes the ego command.
#[allow(clippy::too_many_arguments)]
pub fn plan(
    cfg: Res<PredictivePlanner>,
    clock: Res<Clock>,
    map: Res<RoadMap>,
    mut memory: Local<PlannerMemory>,
    mut ego: Query<(Entity, EgoQuery), With<Ego>>,
    others: Query<(&ObservedHistory, &AgentKind, &Prediction, &Footprint), Without<Ego>>,
) {
    let PlannerMemory { pending } = &mut *memory;
    for (entity, (pose, bike, route, plan, fp, goal, mut cmd)) in &mut ego {
        let crossings = &plan.crossings;
        let peds = pedestrian_futures(clock.tick, others.iter().map(|(h, k, p, _)| (h, k, p)));
        let (v, s0) = (bike.speed_mps, route.progress_m);
        let front = s0 + 0.5 * fp.length_m;
        let target = goal.target_speed_mps.min(envelope_over(
            &plan.speed_envelope,
            2.0 * route.progress_m - front,
            front,
        ));
        // Yield: the one rule every driver shares, on this planner's predictions.
        let yield_stop = crossing::yield_line(crossings, front, v, cfg.max_decel_mps2, |ci| {
            let poly = map.crosswalks[ci].polygon();
            peds.iter().any(|(now, traj)| {
                crossing::claims(
                    &poly,
                    cfg.yield_lookahead_s,
                    std::iter::once(*now).chain(traj.iter().copied()),
                )
            })
        });
        let next_crossing = crossings
            .iter()
            .find(|(_, entry, _)| *entry > front)
            .map(|(_, e, _)| *e - 0.5 * fp.length_m - crossing::STOP_LINE_M);
        let mut candidates = vec![
            Profile::Keep,
            Profile::Creep,
            Profile::Brake(1.5),
            Profile::Brake(cfg.comfort_decel_mps2),
            Profile::Brake(6.0),
            Profile::Brake(cfg.max_decel_mps2),
        ];
        if let Some(stop) = next_crossing {
            candidates.push(Profile::StopAt(stop));
        }
        // The planner's stop line is its centre's: the shared line is for the front.
        let feasible_yield = yield_stop.map(|line| line - 0.5 * fp.length_m);
        if let Some(stop) = feasible_yield {
            candidates.retain(|p| matches!(p, Profile::StopAt(_) | Profile::Brake(_)));
            candidates.push(Profile::StopAt(stop));
        }
        let mut best: Option<(f64, f64)> = None;
        for p in candidates {
            let roll = rollout(p, v, s0, target, &cfg);
            if conflicts(route, fp, &roll, &peds, &cfg) {
                continue;
            }
            let progress = roll.last().map_or(s0, |r| r.1);
            // Yielding: no profile may carry the ego past the stop line before the crossing.
            if feasible_yield.is_some_and(|stop| progress > stop + 0.05) {
                continue;
            }
            let a0 = (roll[0].0 - v) / DT;
            if best.is_none_or(|(bp, _)| progress > bp + 1e-9) {
                best = Some((progress, a0));
            }
        }
        let mut accel = best.map_or(-cfg.max_decel_mps2, |(_, a)| a);
        // Other vehicles and the route end: the baseline's following.
        let vehicles = others
            .iter()
            .filter(|(_, k, _, _)| k.is_vehicle())
            .filter_map(|(h, k, _, f)| h.latest().map(|s| Obstacle::observed(s, *f, *k)));
        let (follow, bound) = cfg.following.obstacle_accel(route, fp, v, target, vehicles);
        if bound {
            accel = accel.min(follow);
        }
        let accel = accel.clamp(
            -cfg.max_decel_mps2.min(bike.max_decel_mps2),
            bike.max_accel_mps2,
        );
        let delay = (cfg.reaction_latency_s / clock.dt_s).round() as usize;
        let queue = pending.entry(entity).or_default();
        queue.push_back(accel);
        let applied = if queue.len() > delay {
            queue.pop_front().unwrap_or(accel)
        } else {
            cmd.accel_mps2
        };
        cmd.accel_mps2 = applied;
        cmd.steer_rad = pure_pursuit(pose, bike, route);
    }
}

//! Prediction-aware planner. Along its route the ego evaluates candidate speed profiles over the
//! 6 s horizon — keep (IDM toward cruise speed), brake at −1.5 / −3 / −6 / −8 m/s², stop before the
//! next crossing, creep at 1.5 m/s — and checks its swept footprint against every pedestrian's
//! predicted position and every crossing vehicle's predicted footprint at the same time, with a
//! safety margin (the risk rule: no predicted overlap within the horizon). It takes the most
//! progressive profile with no predicted conflict (never beyond −8 m/s²), and yields to a
//! pedestrian on, or predicted within 2 s to enter, a crossing on its route. Without predictions (`none`) it
//! treats each pedestrian as standing where it is seen now. Other vehicles and the route end are
//! followed with the baseline's [`Following`]. Commands take effect after `reaction_latency_s`.

use std::collections::{BTreeMap, VecDeque};

use crossloop_sim::agents::crossing;
use crossloop_sim::agents::route::envelope_over;
use crossloop_sim::agents::vehicle::{IdmDriver, Obstacle, idm_accel};
use crossloop_sim::components::*;
use crossloop_sim::geometry::boxes_overlap;
use crossloop_sim::map::RoadMap;

use crate::following::Following;
use crate::interface::{Plan, Planner, PlannerError, PlanningScene, SeenAgent};
use crate::probe::{PlanningProbe, ProbeChoice};
use glam::DVec2;

/// Settings of the prediction-aware planner.
#[derive(Clone, Debug, PartialEq)]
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
    /// Age of the predictions planned on (s, rounded to ticks): a predictor slower than the tick
    /// delivers at tick t what it computed from the data of tick t − k; the planner uses that
    /// prediction's steps k + 1… as the future from now.
    pub prediction_latency_s: f64,
    /// Largest change of the command per second (m/s³); `None`: unlimited. The profiles start
    /// from the current command at this rate, so the check sees what the car will do.
    pub max_jerk_mps3: Option<f64>,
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
            prediction_latency_s: 0.0,
            max_jerk_mps3: None,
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

/// Speed and arc length at each 0.1 s step of a profile.
type Rollout = Vec<(f64, f64)>;

/// Speed and arc length at each 0.1 s step of a profile (60 steps).
fn rollout(
    profile: Profile,
    (v0, s0, a0): (f64, f64, f64),
    target: f64,
    cfg: &PredictivePlanner,
) -> Rollout {
    let idm = IdmDriver {
        desired_speed_mps: target,
        ..IdmDriver::default()
    };
    let (mut v, mut s, mut a_prev) = (v0, s0, a0);
    let mut out = Vec::with_capacity(PREDICTION_STEPS);
    for _ in 0..PREDICTION_STEPS {
        let wanted = match profile {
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
        let a = jerk_limited(wanted.clamp(-cfg.max_decel_mps2, 3.0), a_prev, cfg);
        a_prev = a;
        let v1 = (v + a * DT).max(0.0);
        s += 0.5 * (v + v1) * DT;
        v = v1;
        out.push((v, s));
    }
    out
}

/// A crossing vehicle's predicted footprint: centre and heading at steps 1…60, half extents.
struct VehicleFuture {
    poses: Vec<(DVec2, f64)>,
    half: DVec2,
}

/// `wanted`, moved from `previous` by at most the jerk limit over one step.
fn jerk_limited(wanted: f64, previous: f64, cfg: &PredictivePlanner) -> f64 {
    cfg.max_jerk_mps3.map_or(wanted, |j| {
        wanted.clamp(previous - j * DT, previous + j * DT)
    })
}

/// Whether the ego's footprint along `roll` comes within the margin of a predicted pedestrian
/// (centre) or a predicted crossing vehicle's footprint at the same step.
fn conflicts(
    route: &RoutePath,
    fp: &Footprint,
    roll: &[(f64, f64)],
    peds: &[(DVec2, Vec<DVec2>)],
    vehicles: &[VehicleFuture],
    cfg: &PredictivePlanner,
) -> bool {
    let (hl, hw) = (
        0.5 * fp.length_m + cfg.margin_m + PED_RADIUS_M,
        0.5 * fp.width_m + cfg.margin_m + PED_RADIUS_M,
    );
    let ego_half = DVec2::new(
        0.5 * fp.length_m + cfg.margin_m,
        0.5 * fp.width_m + cfg.margin_m,
    );
    roll.iter().enumerate().any(|(k, &(_, s))| {
        let (p, t) = route.path.sample(s);
        let hit_ped = peds.iter().any(|(_, traj)| {
            traj.get(k).or(traj.last()).is_some_and(|q| {
                let q = *q - p;
                q.dot(t).abs() <= hl && q.perp_dot(t).abs() <= hw
            })
        });
        // A box lies inside the circle through its corners: only footprints whose circles
        // meet can overlap.
        let heading = t.to_angle();
        hit_ped
            || vehicles.iter().any(|v| {
                let reach = ego_half.length() + v.half.length();
                v.poses.get(k).or(v.poses.last()).is_some_and(|&(c, h)| {
                    c.distance_squared(p) <= reach * reach
                        && boxes_overlap((p, heading, ego_half), (c, h, v.half))
                })
            })
    })
}

/// Every other vehicle that is not in-lane traffic, with its predicted footprint: in-lane
/// traffic (inside the ego's corridor, heading within 45° of the route) is followed, not
/// planned around. Without a fresh prediction a vehicle stands where it is seen now.
fn crossing_vehicles(
    route: &RoutePath,
    fp: &Footprint,
    others: &[SeenAgent<'_>],
    future: impl Fn(&SeenAgent) -> Option<Vec<DVec2>>,
) -> Vec<VehicleFuture> {
    others
        .iter()
        .filter(|o| o.kind.is_vehicle())
        .filter_map(|o| {
            let (now, f) = (o.latest, o.footprint);
            let (s, lateral) = route.path.project(now.position);
            let (_, tangent) = route.path.sample(s);
            let in_lane = lateral.abs() <= 0.5 * (fp.width_m + f.width_m)
                && DVec2::from_angle(now.heading_rad).dot(tangent)
                    > std::f64::consts::FRAC_1_SQRT_2;
            if in_lane {
                return None;
            }
            let poses = match future(o) {
                Some(positions) => {
                    let mut last = (now.position, now.heading_rad);
                    positions
                        .iter()
                        .map(|&q| {
                            let d = q - last.0;
                            let heading = if d.length() > 0.05 {
                                d.to_angle()
                            } else {
                                last.1
                            };
                            last = (q, heading);
                            last
                        })
                        .collect()
                }
                None => vec![(now.position, now.heading_rad); PREDICTION_STEPS],
            };
            Some(VehicleFuture {
                poses,
                half: DVec2::new(0.5 * f.length_m, 0.5 * f.width_m),
            })
        })
        .collect()
}

/// The ego's command queue (reaction latency) and recent predictions (prediction latency).
#[derive(Default)]
pub struct PlannerMemory {
    pending: VecDeque<f64>,
    recent: BTreeMap<AgentId, VecDeque<(u64, Vec<DVec2>)>>,
}

impl PlannerMemory {
    /// Keeps this tick's fresh predictions and forgets those older than `k` ticks.
    fn record<'a>(
        &mut self,
        tick: u64,
        k: u64,
        agents: impl Iterator<Item = (AgentId, &'a Prediction)>,
    ) {
        for (e, p) in agents {
            if p.made_at_tick == tick && !p.positions.is_empty() {
                self.recent
                    .entry(e)
                    .or_default()
                    .push_back((tick, p.positions.clone()));
            }
        }
        self.recent.retain(|_, q| {
            while q.front().is_some_and(|(t, _)| *t + k < tick) {
                q.pop_front();
            }
            !q.is_empty()
        });
    }

    /// The future of `e` from now at steps 1…60 under a prediction latency of `k` ticks: the
    /// prediction made k ticks ago from its step k + 1 on, held at its last point; `None` when
    /// there is none.
    fn future(&self, e: AgentId, p: &Prediction, tick: u64, k: u64) -> Option<Vec<DVec2>> {
        if k == 0 {
            return (p.made_at_tick == tick && !p.positions.is_empty())
                .then(|| p.positions.clone());
        }
        let (_, old) = self.recent.get(&e)?.iter().find(|(t, _)| t + k == tick)?;
        let last = *old.last()?;
        Some(
            (0..PREDICTION_STEPS)
                .map(|j| old.get(j + k as usize).copied().unwrap_or(last))
                .collect(),
        )
    }
}

/// Each pedestrian's observed position now and its future at steps 1…60, as the planner sees
/// them (standing where seen now without a prediction).
fn pedestrian_futures(
    others: &[SeenAgent<'_>],
    future: impl Fn(&SeenAgent) -> Option<Vec<DVec2>>,
) -> Vec<(DVec2, Vec<DVec2>)> {
    others
        .iter()
        .filter(|o| o.kind == AgentKind::Pedestrian)
        .map(|o| {
            let now = o.latest.position;
            (
                now,
                future(o).unwrap_or_else(|| vec![now; PREDICTION_STEPS]),
            )
        })
        .collect()
}

/// What a profile choice is made from, besides the futures.
struct Situation<'a> {
    cfg: &'a PredictivePlanner,
    map: &'a RoadMap,
    route: &'a RoutePath,
    plan: &'a RoutePlan,
    fp: &'a Footprint,
    /// Speed (m/s), progress (m) and current command (m/s²).
    state: (f64, f64, f64),
    target: f64,
}

/// The first-step acceleration of the most progressive profile with no predicted conflict
/// (never beyond the largest deceleration), under the yield rule, and that profile's speeds
/// (`None` when every profile conflicts).
fn choose(
    sit: &Situation,
    peds: &[(DVec2, Vec<DVec2>)],
    vehicles: &[VehicleFuture],
) -> (f64, Option<Vec<f64>>) {
    let Situation {
        cfg,
        map,
        route,
        plan,
        fp,
        state: (v, s0, a0),
        target,
    } = *sit;
    let crossings = &plan.crossings;
    let front = s0 + 0.5 * fp.length_m;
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
    // (progress at the horizon, first acceleration, the rollout)
    let mut best: Option<(f64, f64, Rollout)> = None;
    for p in candidates {
        let roll = rollout(p, (v, s0, a0), target, cfg);
        if conflicts(route, fp, &roll, peds, vehicles, cfg) {
            continue;
        }
        let progress = roll.last().map_or(s0, |r| r.1);
        // Yielding: no profile may carry the ego past the stop line before the crossing.
        if feasible_yield.is_some_and(|stop| progress > stop + 0.05) {
            continue;
        }
        let first = (roll[0].0 - v) / DT;
        if best.as_ref().is_none_or(|(bp, _, _)| progress > bp + 1e-9) {
            best = Some((progress, first, roll));
        }
    }
    best.map_or((-cfg.max_decel_mps2, None), |(_, a, roll)| {
        (a, Some(roll.into_iter().map(|r| r.0).collect()))
    })
}

/// The prediction-aware planner at work: its settings and what it remembers between ticks.
pub struct Predictive {
    cfg: PredictivePlanner,
    memory: PlannerMemory,
    /// The tick of the last plan and the first acceleration it chose on the predictions.
    chosen: Option<(u64, f64)>,
}

impl Predictive {
    /// A planner with settings `cfg`.
    pub fn new(cfg: PredictivePlanner) -> Self {
        Self {
            cfg,
            memory: PlannerMemory::default(),
            chosen: None,
        }
    }

    /// Ticks of prediction latency.
    fn latency_ticks(&self, dt_s: f64) -> u64 {
        (self.cfg.prediction_latency_s / dt_s).round() as u64
    }

    /// What a choice is made from at this tick.
    fn situation<'a>(&'a self, scene: &'a PlanningScene<'_>) -> Situation<'a> {
        let ego = &scene.ego;
        let (route, plan, fp) = (ego.route, ego.plan, ego.footprint);
        let (v, s0) = (ego.bicycle.speed_mps, route.progress_m);
        let front = s0 + 0.5 * fp.length_m;
        Situation {
            cfg: &self.cfg,
            map: scene.map,
            route,
            plan,
            fp,
            state: (v, s0, ego.command.accel_mps2),
            target: ego.target_speed_mps.min(envelope_over(
                &plan.speed_envelope,
                2.0 * route.progress_m - front,
                front,
            )),
        }
    }

    /// The profile chosen on the predictions as the planner sees them (latency applied).
    fn choose_predicted(
        &self,
        scene: &PlanningScene<'_>,
        sit: &Situation,
    ) -> (f64, Option<Vec<f64>>) {
        let k = self.latency_ticks(scene.dt_s);
        let future = |o: &SeenAgent| {
            o.prediction
                .and_then(|p| self.memory.future(o.id, p, scene.tick, k))
        };
        let (route, fp) = (scene.ego.route, scene.ego.footprint);
        choose(
            sit,
            &pedestrian_futures(scene.agents, future),
            &crossing_vehicles(route, fp, scene.agents, future),
        )
    }
}

impl Planner for Predictive {
    fn name(&self) -> &str {
        "predictive"
    }

    fn plan(&mut self, scene: &PlanningScene<'_>) -> Result<Plan, PlannerError> {
        let k = self.latency_ticks(scene.dt_s);
        if k > 0 {
            self.memory.record(
                scene.tick,
                k,
                scene
                    .agents
                    .iter()
                    .filter_map(|o| o.prediction.map(|p| (o.id, p))),
            );
        }
        let sit = self.situation(scene);
        let target = sit.target;
        let (mut accel, speeds) = self.choose_predicted(scene, &sit);
        self.chosen = Some((scene.tick, accel));
        let cfg = &self.cfg;
        let ego = &scene.ego;
        let (route, fp, bike) = (ego.route, ego.footprint, ego.bicycle);
        // Other vehicles and the route end: the baseline's following.
        let vehicles = scene
            .agents
            .iter()
            .filter(|o| o.kind.is_vehicle())
            .map(|o| Obstacle::observed(o.latest, *o.footprint, o.kind));
        let (follow, bound) =
            cfg.following
                .obstacle_accel(route, fp, bike.speed_mps, target, vehicles);
        if bound {
            accel = accel.min(follow);
        }
        let accel = accel.clamp(
            -cfg.max_decel_mps2.min(bike.max_decel_mps2),
            bike.max_accel_mps2,
        );
        let delay = (cfg.reaction_latency_s / scene.dt_s).round() as usize;
        let queue = &mut self.memory.pending;
        let accel = jerk_limited(
            accel,
            queue.back().copied().unwrap_or(ego.command.accel_mps2),
            cfg,
        );
        queue.push_back(accel);
        let applied = if queue.len() > delay {
            queue.pop_front().unwrap_or(accel)
        } else {
            ego.command.accel_mps2
        };
        Ok(Plan {
            command: EgoCommand {
                accel_mps2: applied,
                steer_rad: ego.follow_route(),
            },
            speeds_mps: speeds,
        })
    }

    fn probe(&self, scene: &PlanningScene<'_>, truth: &PlanningProbe) -> Option<ProbeChoice> {
        let (tick, predicted_mps2) = self.chosen?;
        if tick != scene.tick {
            return None;
        }
        let future = |o: &SeenAgent| truth.future(o.id, scene.tick);
        let (route, fp) = (scene.ego.route, scene.ego.footprint);
        let (true_mps2, _) = choose(
            &self.situation(scene),
            &pedestrian_futures(scene.agents, future),
            &crossing_vehicles(route, fp, scene.agents, future),
        );
        Some(ProbeChoice {
            tick: scene.tick,
            predicted_mps2,
            true_mps2,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn prediction(tick: u64, x0: f64) -> Prediction {
        Prediction {
            made_at_tick: tick,
            predictor: "test".into(),
            positions: (1..=PREDICTION_STEPS)
                .map(|k| DVec2::new(x0 + k as f64, 0.0))
                .collect(),
        }
    }

    #[test]
    fn a_late_predictor_is_planned_on_from_the_step_that_is_now() {
        let e = AgentId(7);
        let mut memory = PlannerMemory::default();
        // Predictions made at ticks 10, 11, 12: x = x0 + k at step k.
        for t in 10..=12 {
            let p = prediction(t, 100.0 * t as f64);
            memory.record(t, 2, std::iter::once((e, &p)));
        }
        let now = prediction(12, 1200.0);
        // No latency: this tick's prediction as it is.
        assert_eq!(memory.future(e, &now, 12, 0), Some(now.positions.clone()));
        // Two ticks late: the prediction of tick 10, from its step 3 (= 1 step after now) on,
        // held at its last point for the two steps it does not reach.
        let late = memory
            .future(e, &now, 12, 2)
            .unwrap_or_else(|| panic!("none"));
        assert_eq!(late.len(), PREDICTION_STEPS);
        assert_eq!(late[0], DVec2::new(1003.0, 0.0));
        assert_eq!(late[57], DVec2::new(1060.0, 0.0));
        assert_eq!(late[59], DVec2::new(1060.0, 0.0));
        // Older ones are forgotten; an agent never predicted has none.
        assert!(memory.recent.get(&e).is_some_and(|q| q.len() == 3));
        memory.record(13, 2, std::iter::empty());
        assert!(memory.recent.get(&e).is_some_and(|q| q.len() == 2));
        assert_eq!(memory.future(AgentId(8), &now, 12, 2), None);
    }

    #[test]
    fn the_jerk_limit_bounds_each_step_of_a_profile_and_none_leaves_it_alone() {
        let free = PredictivePlanner::default();
        let limited = PredictivePlanner {
            max_jerk_mps3: Some(10.0),
            ..PredictivePlanner::default()
        };
        assert_eq!(jerk_limited(-8.0, 0.0, &free), -8.0);
        assert!((jerk_limited(-8.0, 0.0, &limited) + 1.0).abs() < 1e-12);
        // Braking at −8 from cruising: −1, −2, … −8 m/s² over the first 8 steps.
        let roll = rollout(Profile::Brake(8.0), (10.0, 0.0, 0.0), 10.0, &limited);
        let accel: Vec<f64> = std::iter::once(10.0)
            .chain(roll.iter().map(|r| r.0))
            .collect::<Vec<_>>()
            .windows(2)
            .map(|w| (w[1] - w[0]) / DT)
            .take(9)
            .collect();
        for (k, a) in accel.iter().enumerate() {
            let want = -((k + 1) as f64).min(8.0);
            assert!((a - want).abs() < 1e-9, "step {k}: {a} vs {want}");
        }
    }
}

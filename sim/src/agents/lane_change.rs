//! Lane changes by MOBIL (Kesting, Treiber & Helbing 2007, "General lane-changing model MOBIL
//! for car-following models"): twice a second a driver on a lane with a same-direction
//! neighbour compares its IDM acceleration there with its acceleration here, plus `politeness`
//! times what the change costs or gains the old and new followers. It changes when the gain
//! beats a threshold and the new follower need not brake harder than the safe deceleration. The
//! change is a new route whose first `v · 4 s` (15…60 m) blends smoothly from the current lane
//! into the target lane, then follows the target lane on to where the goal lies beside it, so
//! the lateral motion is continuous (3–5 s at urban speeds), never a jump of the path.

use bevy_ecs::prelude::*;
use glam::DVec2;

use super::junction::JunctionState;
use super::vehicle::{DriverMemory, IdmDriver, idm_accel, leader_ahead};
use super::{AgentGrid, GridEntry};
use crate::components::{AgentId, Bicycle, Footprint, Pose, RoutePath, RoutePlan};
use crate::geometry::{Path, polyline_length};
use crate::map::{Lane, LaneType, RoadMap};
use crate::world::Clock;

/// Politeness factor p (MOBIL; 0 selfish, 1 altruistic).
pub const POLITENESS: f64 = 0.2;
/// Changing-threshold Δa_th (m/s²).
pub const THRESHOLD_MPS2: f64 = 0.2;
/// Safe deceleration b_safe the new follower may be asked for (m/s², positive).
pub const SAFE_DECEL_MPS2: f64 = 4.0;
/// Duration of the lateral move (s), and its length bounds (m).
const CHANGE_S: f64 = 4.0;
const MIN_BLEND_M: f64 = 15.0;
const MAX_BLEND_M: f64 = 60.0;
/// Ticks between two decisions, and after a change before the next.
const DECIDE_EVERY_TICKS: u64 = 5;
const AFTER_CHANGE_TICKS: u64 = 50;
/// How far the goal may lie beside the target lane (m).
const GOAL_BESIDE_M: f64 = 5.0;
/// Most lanes a target-lane chain is made of (degenerate maps: zero-length lanes in a cycle).
const MAX_CHAIN_LANES: usize = 256;
/// How far behind a driver looks for followers (m).
const FOLLOWER_RANGE_M: f64 = 60.0;

/// A driver within this of a lane's centre line is on it (m).
const ON_LANE_M: f64 = 1.0;

/// Whether `pose` heads along `lane` (within 30°).
fn heading_along(lane: &Lane, pose: &Pose) -> bool {
    let path = lane.path();
    let (s, _) = path.project(pose.position);
    path.sample(s).1.dot(DVec2::from_angle(pose.heading_rad)) > 0.87
}

/// A driver's lane-changing state.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct LaneChange {
    /// Route progress at which the current change is complete (m).
    pub until_m: f64,
    /// Tick of the next decision.
    pub next_tick: u64,
}

/// The target lane's centre line: back over single predecessors for [`FOLLOWER_RANGE_M`] (where
/// its followers are), then from `lane` on, successor by successor while there is exactly one, up
/// to 2 km.
fn lane_chain(map: &RoadMap, lane: i64) -> Option<Path> {
    let mut back: Vec<&Lane> = Vec::new();
    let mut behind = 0.0;
    let mut id = lane;
    for _ in 0..MAX_CHAIN_LANES {
        if behind >= FOLLOWER_RANGE_M {
            break;
        }
        let Some(prev) = map.lane(id).and_then(|l| match l.predecessors.as_slice() {
            [p] if *p != lane => map.lane(*p),
            _ => None,
        }) else {
            break;
        };
        behind += polyline_length(&prev.centerline);
        back.push(prev);
        id = prev.id;
    }
    let mut pts: Vec<DVec2> = back
        .iter()
        .rev()
        .flat_map(|l| l.centerline.iter().copied())
        .collect();
    let mut id = lane;
    let mut ahead = 0.0;
    for _ in 0..MAX_CHAIN_LANES {
        let Some(l) = map.lane(id) else { break };
        pts.extend(&l.centerline);
        ahead += polyline_length(&l.centerline);
        if ahead > 2000.0 {
            break;
        }
        match l.successors.as_slice() {
            [next] if *next != lane => id = *next,
            _ => break,
        }
    }
    (pts.len() >= 2).then(|| Path::new(pts))
}

/// The route of a change from `route` into `lane` over `blend_m`, and the target lane's path
/// with the driver's position on it; `None` when the goal does not lie beside the target lane.
fn change_route(
    map: &RoadMap,
    route: &RoutePath,
    lane: i64,
    blend_m: f64,
) -> Option<(Path, RoutePath)> {
    let target = lane_chain(map, lane)?;
    let s0 = route.progress_m;
    let (here, _) = route.path.sample(s0);
    let goal = *route.path.points.last()?;
    let (t0, _) = target.project(here);
    let (tg, lat) = target.project(goal);
    if lat.abs() > GOAL_BESIDE_M || tg < t0 + blend_m + 5.0 {
        return None;
    }
    let steps = (blend_m / 2.0).ceil() as usize;
    let mut pts: Vec<DVec2> = (0..=steps)
        .map(|k| {
            let d = blend_m * k as f64 / steps as f64;
            let x = d / blend_m;
            let w = x * x * (3.0 - 2.0 * x);
            route.path.sample(s0 + d).0.lerp(target.sample(t0 + d).0, w)
        })
        .collect();
    pts.extend(
        target
            .points
            .iter()
            .zip(&target.s)
            .filter(|(_, s)| **s > t0 + blend_m && **s < tg)
            .map(|(p, _)| *p),
    );
    pts.push(target.sample(tg).0);
    Some((
        Path::new(pts),
        RoutePath {
            path: target,
            progress_m: t0,
        },
    ))
}

/// The nearest vehicle behind `s` on `lane` (within half a lane width of it): its gap to a
/// footprint of length `length_m` centred at `s`, and its speed along the lane.
fn follower(
    lane: &RoutePath,
    s: f64,
    length_m: f64,
    me: AgentId,
    near: &[&GridEntry],
) -> Option<(f64, f64)> {
    near.iter()
        .filter(|e| e.id != me && e.kind.is_vehicle())
        .filter_map(|e| {
            let (es, lat) =
                lane.path
                    .project_near(e.position, s - FOLLOWER_RANGE_M, FOLLOWER_RANGE_M + 2.0);
            let (_, t) = lane.path.sample(es);
            let speed = e.velocity_mps.dot(t);
            let gap = s - 0.5 * length_m - es - 0.5 * e.footprint.length_m;
            (es < s && lat.abs() < 1.75 && DVec2::from_angle(e.heading_rad).dot(t) > 0.5)
                .then_some((gap, speed))
        })
        .min_by(|a, b| a.0.total_cmp(&b.0))
}

/// IDM acceleration of a follower at speed `v` behind a vehicle `gap` ahead moving at `lead`
/// (default driver: its own parameters are not known).
fn follower_accel(v: f64, lead: Option<(f64, f64)>) -> f64 {
    let d = IdmDriver::default();
    let d = IdmDriver {
        desired_speed_mps: d.desired_speed_mps.max(v),
        ..d
    };
    idm_accel(&d, v, lead.map(|(gap, speed)| (gap, v - speed)))
}

/// What the lane-changing system reads and writes.
type ChangeQuery<'a> = (
    &'a AgentId,
    &'a Pose,
    &'a Bicycle,
    &'a Footprint,
    &'a IdmDriver,
    &'a mut RoutePath,
    &'a mut RoutePlan,
    &'a mut JunctionState,
    &'a mut LaneChange,
    &'a mut DriverMemory,
);

/// Decides and starts lane changes.
pub fn change_lanes(
    clock: Res<Clock>,
    map: Res<RoadMap>,
    grid: Res<AgentGrid>,
    mut vehicles: Query<ChangeQuery>,
) {
    let mut near: Vec<&GridEntry> = Vec::new();
    for (id, pose, bike, fp, idm, mut route, mut plan, mut junction, mut lc, mut memory) in
        &mut vehicles
    {
        let s0 = route.progress_m;
        if clock.tick < lc.next_tick || s0 < lc.until_m {
            continue;
        }
        lc.next_tick = clock.tick + DECIDE_EVERY_TICKS;
        // Only drivers whose route runs on the lane graph (scripted ones keep their lane).
        if plan.lanes.is_empty() || idm.scripted {
            continue;
        }
        let Some(lane) = map
            .nearest_lane(pose.position, Some(LaneType::Vehicle))
            .filter(|(l, d)| *d < ON_LANE_M && !l.is_intersection && heading_along(l, pose))
            .map(|(l, _)| l)
        else {
            continue;
        };
        let neighbours = [lane.left_neighbor, lane.right_neighbor];
        if neighbours.iter().all(Option::is_none) {
            continue;
        }
        let v = bike.speed_mps;
        let blend = (v * CHANGE_S).clamp(MIN_BLEND_M, MAX_BLEND_M);
        let lead_here = leader_ahead(&grid, &route, *id, idm, fp, &mut near);
        let accel = |lead: Option<(f64, f64)>| idm_accel(idm, v, lead.map(|(g, s)| (g, v - s)));
        let a_here = accel(lead_here);
        let behind: Vec<&GridEntry> = grid
            .near_vehicles(pose.position, FOLLOWER_RANGE_M)
            .collect();
        // The old follower: behind on the current route, following this driver now and the
        // current leader after the change.
        let old = follower(&route, s0, fp.length_m, *id, &behind);
        let old_gain = old.map_or(0.0, |(gap, speed)| {
            let after = lead_here.map(|(g, s)| (gap + fp.length_m + g, s));
            follower_accel(speed, after) - follower_accel(speed, Some((gap, v)))
        });
        let mut best: Option<(f64, Path)> = None;
        for target in neighbours.into_iter().flatten() {
            let Some((path, lane_route)) = change_route(&map, &route, target, blend) else {
                continue;
            };
            let st = lane_route.progress_m;
            let lead_there = leader_ahead(&grid, &lane_route, *id, idm, fp, &mut near);
            if lead_there.is_some_and(|(gap, _)| gap <= 0.0) {
                continue;
            }
            let new = follower(&lane_route, st, fp.length_m, *id, &behind);
            let new_gain = match new {
                Some((gap, speed)) => {
                    let after = follower_accel(speed, Some((gap, v)));
                    // Safe also for a follower that reacts only after its reaction time.
                    let reacting =
                        gap - (speed - v).max(0.0) * IdmDriver::default().reaction_time_s;
                    let late = follower_accel(speed, Some((reacting, v)));
                    if reacting <= 0.0 || after.min(late) < -SAFE_DECEL_MPS2 {
                        continue;
                    }
                    let before = lead_there.map(|(g, s)| (gap + fp.length_m + g, s));
                    after - follower_accel(speed, before)
                }
                None => 0.0,
            };
            let incentive = accel(lead_there) - a_here + POLITENESS * (new_gain + old_gain);
            if incentive > THRESHOLD_MPS2 && best.as_ref().is_none_or(|(b, _)| incentive > *b) {
                best = Some((incentive, path));
            }
        }
        if let Some((_, path)) = best {
            *plan = RoutePlan::new(&map, &path, idm.lateral_accel_mps2, idm.comfort_decel_mps2);
            *route = RoutePath {
                path,
                progress_m: 0.0,
            };
            *junction = JunctionState::default();
            *lc = LaneChange {
                until_m: blend,
                next_tick: clock.tick + AFTER_CHANGE_TICKS,
            };
            // A driver changing lanes is watching the target lane: no reaction delay for it.
            let change_ticks = (blend / v.max(1.0) / clock.dt_s).ceil() as u64;
            *memory = DriverMemory::alert_until(clock.tick + change_ticks);
        }
    }
}

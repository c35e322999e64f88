//! Vehicles: pure-pursuit steering along the route, IDM car-following behind the leader in the
//! corridor, stops for crossings and intersections, curve speeds and reaction time. The ego uses
//! the same laws through the planner.

use bevy_ecs::prelude::*;
use glam::DVec2;

use super::crossing::{self, CrossingClaims};
use super::junction::JunctionState;
use super::{AgentGrid, GridEntry, route};
use crate::components::{
    AgentId, AgentKind, Bicycle, Footprint, ObservedState, Pose, RoutePath, RoutePlan,
};
use crate::world::Clock;

/// Intelligent Driver Model parameters (Treiber, Hennecke & Helbing 2000).
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct IdmDriver {
    /// Desired speed v₀ (m/s).
    pub desired_speed_mps: f64,
    /// Desired time headway T (s).
    pub time_headway_s: f64,
    /// Standstill gap s₀ (m).
    pub min_gap_m: f64,
    /// Maximum acceleration a (m/s²).
    pub accel_mps2: f64,
    /// Comfortable deceleration b (m/s², positive).
    pub comfort_decel_mps2: f64,
    /// Whether the driver reacts to pedestrians and waits for right of way (false: distracted).
    pub attentive: bool,
    /// Reaction time: delay between what the driver sees and the pedal (s).
    pub reaction_time_s: f64,
    /// Lateral acceleration the driver accepts in curves (m/s²).
    pub lateral_accel_mps2: f64,
    /// Scripted: holds its speed along its route (curves aside) and reacts to nothing.
    pub scripted: bool,
}

impl Default for IdmDriver {
    fn default() -> Self {
        Self {
            desired_speed_mps: 13.9,
            time_headway_s: 1.5,
            min_gap_m: 2.0,
            accel_mps2: 1.5,
            comfort_decel_mps2: 2.0,
            attentive: true,
            reaction_time_s: 1.0,
            lateral_accel_mps2: 2.0,
            scripted: false,
        }
    }
}

/// Acceleration and steering chosen by a non-ego vehicle's driver this tick.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct Controls {
    /// Longitudinal acceleration (m/s²).
    pub accel_mps2: f64,
    /// Front-wheel angle (rad).
    pub steer_rad: f64,
}

/// IDM acceleration at speed `v` behind an obstacle `gap_m` ahead closing at `dv` (m/s, own minus
/// its speed); `None` means free road.
pub fn idm_accel(p: &IdmDriver, v: f64, obstacle: Option<(f64, f64)>) -> f64 {
    // A driver who wants to stand (a parked car) brakes to rest.
    let free = if p.desired_speed_mps <= 0.0 {
        -(v.min(1.0))
    } else {
        1.0 - (v / p.desired_speed_mps).powi(4)
    };
    match obstacle {
        None => p.accel_mps2 * free,
        Some((gap, dv)) => {
            let s_star = p.min_gap_m
                + (v * p.time_headway_s
                    + v * dv / (2.0 * (p.accel_mps2 * p.comfort_decel_mps2).sqrt()))
                .max(0.0);
            p.accel_mps2 * (free - (s_star / gap.max(0.1)).powi(2))
        }
    }
}

/// Pure-pursuit front-wheel angle toward the point `lookahead` ahead along `path`.
pub fn pure_pursuit(pose: &Pose, bicycle: &Bicycle, route: &RoutePath) -> f64 {
    let lookahead = (bicycle.speed_mps * 0.8).max(4.0);
    let (target, _) = route.path.sample(route.progress_m + lookahead);
    let to = target - pose.position;
    let alpha = to.y.atan2(to.x) - pose.heading_rad;
    let ld = to.length().max(1e-3);
    (2.0 * bicycle.wheelbase_m * alpha.sin() / ld)
        .atan()
        .clamp(-bicycle.max_steer_rad, bicycle.max_steer_rad)
}

/// Something seen by a driver: position, heading, velocity, footprint and kind.
#[derive(Clone, Copy, Debug)]
pub struct Obstacle {
    /// Position (m).
    pub position: DVec2,
    /// Heading (rad).
    pub heading_rad: f64,
    /// Velocity (m/s).
    pub velocity_mps: DVec2,
    /// Footprint.
    pub footprint: Footprint,
    /// Kind.
    pub kind: AgentKind,
}

impl From<&GridEntry> for Obstacle {
    fn from(e: &GridEntry) -> Self {
        Self {
            position: e.position,
            heading_rad: e.heading_rad,
            velocity_mps: e.velocity_mps,
            footprint: e.footprint,
            kind: e.kind,
        }
    }
}

impl Obstacle {
    /// An agent as last observed by perception.
    pub fn observed(s: &ObservedState, footprint: Footprint, kind: AgentKind) -> Self {
        Self {
            position: s.position,
            heading_rad: s.heading_rad,
            velocity_mps: s.velocity_mps,
            footprint,
            kind,
        }
    }
}

/// A vehicle heading within 120° of the opposite of the path is oncoming: never a leader.
const ONCOMING_COS: f64 = -0.5;

/// The nearest obstacle whose footprint overlaps the corridor ahead along `route` (the vehicle's
/// width plus `margin_m` each side, up to `range_m` ahead of its centre): its bumper-to-footprint
/// gap (m) and its speed along the path (m/s). Oncoming vehicles (heading against the path) are
/// never leaders: in their own lane their footprint stays out of the corridor, and in the
/// vehicle's own lane car-following cannot resolve them.
pub fn nearest_in_corridor(
    route: &RoutePath,
    own_length_m: f64,
    own_width_m: f64,
    margin_m: f64,
    range_m: f64,
    obstacles: impl Iterator<Item = Obstacle>,
) -> Option<(f64, f64)> {
    let s0 = route.progress_m;
    let (here, heading) = route.path.sample(s0);
    let half_w = 0.5 * own_width_m + margin_m;
    let window = range_m + own_length_m;
    let mut best: Option<(f64, f64)> = None;
    for o in obstacles {
        let half_diag = o.footprint.half_diagonal_m();
        // Anything wholly behind the vehicle cannot be ahead along the path.
        if (o.position - here).dot(heading) < -own_length_m - half_diag {
            continue;
        }
        let (s, lat) = route.path.project_near(o.position, s0, window);
        if s <= s0 || s - s0 > range_m + half_diag || lat.abs() > half_w + half_diag {
            continue;
        }
        let (_, tangent) = route.path.sample(s);
        let h = DVec2::from_angle(o.heading_rad);
        if o.kind.is_vehicle() && h.dot(tangent) <= ONCOMING_COS {
            continue;
        }
        let (ux, uy) = (
            h * 0.5 * o.footprint.length_m,
            h.perp() * 0.5 * o.footprint.width_m,
        );
        let (mut near_s, mut lo, mut hi) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        for c in [ux + uy, ux - uy, -ux + uy, -ux - uy] {
            let (cs, cl) = route.path.project_near(o.position + c, s0, window);
            near_s = near_s.min(cs);
            lo = lo.min(cl);
            hi = hi.max(cl);
        }
        if hi < -half_w || lo > half_w || near_s - s0 > range_m {
            continue;
        }
        let gap = near_s - s0 - 0.5 * own_length_m;
        let speed = o.velocity_mps.dot(tangent);
        if best.is_none_or(|(g, _)| gap < g) {
            best = Some((gap, speed));
        }
    }
    best
}

/// Agents near the path ahead, by id, into `found` (emptied first): disks of 7.5 m every 10 m
/// along `range_m` of the route, so the cost follows the corridor's area, not the range's square.
pub fn near_path_ahead<'g>(
    grid: &'g AgentGrid,
    route: &RoutePath,
    range_m: f64,
    found: &mut Vec<&'g GridEntry>,
) {
    found.clear();
    let steps = (range_m / 10.0).ceil() as usize;
    for k in 0..=steps {
        let (p, _) = route.path.sample(route.progress_m + 10.0 * k as f64);
        found.extend(grid.near(p, 7.5));
    }
    found.sort_unstable_by_key(|e| e.id);
    found.dedup_by_key(|e| e.id);
}

/// The leader a driver sees in its corridor ahead along `route` (gap m, speed m/s): every agent
/// near the path but itself, pedestrians only if it is attentive; `near` is scratch.
pub fn leader_ahead<'g>(
    grid: &'g AgentGrid,
    route: &RoutePath,
    own: AgentId,
    idm: &IdmDriver,
    fp: &Footprint,
    near: &mut Vec<&'g GridEntry>,
) -> Option<(f64, f64)> {
    near_path_ahead(grid, route, LOOK_AHEAD_M, near);
    let seen = near
        .iter()
        .filter(|e| e.id != own && (idm.attentive || e.kind != AgentKind::Pedestrian))
        .map(|e| Obstacle::from(*e));
    nearest_in_corridor(route, fp.length_m, fp.width_m, 0.3, LOOK_AHEAD_M, seen)
}

/// One kind of hazard as a driver has seen it: since when it acts on it, and when it last saw
/// one.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Hazard {
    from: Option<u64>,
    last_seen: Option<u64>,
}

impl Hazard {
    /// Whether the driver acts on a hazard present now (`present`) at `tick`: `delay` ticks
    /// after it appeared, or at once if the driver saw one within the last `delay` ticks (it was
    /// already alert: a leader replaced by another, a cut-out).
    fn acts(&mut self, present: bool, tick: u64, delay: u64) -> bool {
        if !present {
            self.from = None;
            return false;
        }
        let alert = self.last_seen.is_some_and(|t| tick <= t + delay);
        self.last_seen = Some(self.last_seen.map_or(tick, |t| t.max(tick)));
        tick >= *self
            .from
            .get_or_insert(if alert { tick } else { tick + delay })
    }
}

/// What the driver has seen of leaders and stop lines (reaction time).
#[derive(Component, Clone, Debug, Default, PartialEq)]
pub struct DriverMemory {
    leader: Hazard,
    line: Hazard,
}

impl DriverMemory {
    /// A driver alert up to `tick`: it acts at once on hazards that appear until then (it
    /// enters the world seeing what is there; it looks ahead while changing lanes).
    pub fn alert_until(tick: u64) -> Self {
        let seen = Hazard {
            from: None,
            last_seen: Some(tick),
        };
        Self {
            leader: seen,
            line: seen,
        }
    }
}

/// How far ahead drivers look for leaders, crossings and stop lines (m).
const LOOK_AHEAD_M: f64 = 60.0;

/// What a driver reads and writes.
type DriverQuery<'a> = (
    &'a AgentId,
    &'a Pose,
    &'a Bicycle,
    &'a RoutePath,
    &'a RoutePlan,
    &'a Footprint,
    &'a IdmDriver,
    &'a JunctionState,
    &'a mut Controls,
    &'a mut DriverMemory,
);

/// Sets each non-ego vehicle's acceleration and steering: IDM behind the leader in its corridor
/// and at the stop line of a crossing it must yield at or of an intersection it has no grant for,
/// each acted on once it has been there for the driver's reaction time; the speed envelope of its
/// curves; pure-pursuit steering.
pub fn drive(
    clock: Res<Clock>,
    grid: Res<AgentGrid>,
    claims: Res<CrossingClaims>,
    mut vehicles: Query<DriverQuery>,
) {
    let mut near: Vec<&GridEntry> = Vec::new();
    for (id, pose, bike, route, plan, fp, idm, junction, mut controls, mut memory) in &mut vehicles
    {
        let v = bike.speed_mps;
        let front = route.progress_m + 0.5 * fp.length_m;
        let delay = (idm.reaction_time_s / clock.dt_s).round() as u64;
        let mut a_idm = idm_accel(idm, v, None);
        let lead = leader_ahead(&grid, route, *id, idm, fp, &mut near).filter(|_| !idm.scripted);
        if memory.leader.acts(lead.is_some(), clock.tick, delay)
            && let Some((gap, speed)) = lead
        {
            a_idm = a_idm.min(idm_accel(idm, v, Some((gap, v - speed))));
        }
        let crossing_stop = if idm.attentive && !idm.scripted {
            crossing::yield_line(&plan.crossings, front, v, bike.max_decel_mps2, |ci| {
                claims.claimed(ci)
            })
        } else {
            None
        };
        let line = crossing_stop
            .into_iter()
            .chain(junction.wait_at_m.filter(|_| !idm.scripted))
            .filter(|l| l - front < LOOK_AHEAD_M)
            .reduce(f64::min);
        if memory.line.acts(line.is_some(), clock.tick, delay)
            && let Some(line) = line
        {
            // The standstill gap is added back so the front comes to rest on the line.
            a_idm = a_idm.min(idm_accel(idm, v, Some((line - front + idm.min_gap_m, v))));
        }
        // Curves: track the speed envelope (it already slopes at the comfortable deceleration).
        let dt = clock.dt_s;
        let rear = route.progress_m - 0.5 * fp.length_m;
        let a_curve = (route::envelope_over(&plan.speed_envelope, rear, front + v * dt) - v) / dt;
        controls.accel_mps2 = a_idm
            .min(a_curve)
            .clamp(-bike.max_decel_mps2, bike.max_accel_mps2);
        controls.steer_rad = pure_pursuit(pose, bike, route);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn idm_brakes_hard_for_a_close_stopped_obstacle_and_cruises_on_free_road() {
        let p = IdmDriver::default();
        assert!(idm_accel(&p, p.desired_speed_mps, None).abs() < 1e-9);
        assert!(idm_accel(&p, 10.0, Some((5.0, 10.0))) < -8.0);
        assert!(idm_accel(&p, 0.0, None) > 1.0);
    }
}

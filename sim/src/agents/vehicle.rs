//! Vehicles: pure-pursuit steering along the route and IDM car-following that also stops for a
//! pedestrian inside the path. The ego uses the same laws through the planner.

use bevy_ecs::prelude::*;
use glam::DVec2;

use super::{AgentGrid, GridEntry};
use crate::components::{AgentId, AgentKind, Bicycle, Footprint, Pose, RoutePath};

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
    /// Whether the driver reacts to pedestrians (false: a distracted driver).
    pub attentive: bool,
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
    let free = 1.0 - (v / p.desired_speed_mps.max(0.1)).powi(4);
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

/// Something seen by a driver: position, velocity, footprint and kind.
#[derive(Clone, Copy, Debug)]
pub struct Obstacle {
    /// Position (m).
    pub position: DVec2,
    /// Velocity (m/s).
    pub velocity_mps: DVec2,
    /// Footprint.
    pub footprint: Footprint,
    /// Kind.
    pub kind: AgentKind,
}

/// The nearest obstacle inside the corridor ahead along `route` (width of the vehicle plus
/// `margin_m` each side, up to `range_m` ahead): its bumper-to-body gap (m) and its speed along the
/// path (m/s).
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
    let mut best: Option<(f64, f64)> = None;
    for o in obstacles {
        // Anything behind the vehicle cannot be ahead along the path.
        if (o.position - here).dot(heading) < -own_length_m {
            continue;
        }
        let (s, lat) = route
            .path
            .project_near(o.position, s0, range_m + own_length_m);
        let ahead = s - s0;
        let half_other = 0.5 * o.footprint.width_m.max(o.footprint.length_m);
        if ahead <= 0.0 || ahead > range_m || lat.abs() > 0.5 * own_width_m + margin_m + half_other
        {
            continue;
        }
        let gap = ahead - 0.5 * own_length_m - half_other;
        let (_, tangent) = route.path.sample(s);
        let speed = o.velocity_mps.dot(tangent);
        if best.is_none_or(|(g, _)| gap < g) {
            best = Some((gap, speed));
        }
    }
    best
}

/// Agents near the path ahead: disks of 7.5 m every 10 m along `range_m` of the route, so the
/// cost follows the corridor's area, not the range's square.
pub fn near_path_ahead<'g>(
    grid: &'g AgentGrid,
    route: &RoutePath,
    range_m: f64,
) -> Vec<&'g GridEntry> {
    let mut found: Vec<&GridEntry> = Vec::new();
    let steps = (range_m / 10.0).ceil() as usize;
    for k in 0..=steps {
        let (p, _) = route.path.sample(route.progress_m + 10.0 * k as f64);
        found.extend(grid.near(p, 7.5));
    }
    found.sort_by_key(|e| e.id);
    found.dedup_by_key(|e| e.id);
    found
}

/// Sets each non-ego vehicle's acceleration (IDM) and steering (pure pursuit).
pub fn drive(
    grid: Res<AgentGrid>,
    mut vehicles: Query<(
        &AgentId,
        &Pose,
        &Bicycle,
        &RoutePath,
        &Footprint,
        &IdmDriver,
        &mut Controls,
    )>,
) {
    for (id, pose, bike, route, fp, idm, mut controls) in &mut vehicles {
        let range = 60.0;
        let seen = near_path_ahead(&grid, route, range)
            .into_iter()
            .filter(|e| e.id != *id && (idm.attentive || e.kind != AgentKind::Pedestrian))
            .map(|e| Obstacle {
                position: e.position,
                velocity_mps: e.velocity_mps,
                footprint: e.footprint,
                kind: e.kind,
            });
        let lead = nearest_in_corridor(route, fp.length_m, fp.width_m, 0.3, range, seen);
        let v = bike.speed_mps;
        let mut a = idm_accel(idm, v, lead.map(|(gap, speed)| (gap, v - speed)));
        if route.progress_m >= route.path.length() - 0.5 {
            a = -bike.max_decel_mps2;
        }
        controls.accel_mps2 = a.clamp(-bike.max_decel_mps2, bike.max_accel_mps2);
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

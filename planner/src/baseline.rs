//! Baseline planner: pure-pursuit steering along the route and IDM speed control toward the cruise
//! speed, treating agents observed *now* inside its corridor as obstacles (no prediction).

use bevy_ecs::prelude::*;
use crossloop_sim::agents::route::envelope_over;
use crossloop_sim::agents::vehicle::{
    IdmDriver, Obstacle, idm_accel, nearest_in_corridor, pure_pursuit,
};
use crossloop_sim::components::*;

/// Settings of the baseline planner.
#[derive(Resource, Clone, Debug, PartialEq)]
pub struct BaselinePlanner {
    /// Extra lateral margin of the corridor each side (m).
    pub corridor_margin_m: f64,
    /// How far ahead obstacles are considered (m).
    pub range_m: f64,
    /// IDM time headway (s).
    pub time_headway_s: f64,
    /// IDM standstill gap (m).
    pub min_gap_m: f64,
    /// IDM acceleration (m/s²).
    pub accel_mps2: f64,
    /// IDM comfortable deceleration (m/s²).
    pub comfort_decel_mps2: f64,
}

impl Default for BaselinePlanner {
    fn default() -> Self {
        Self {
            corridor_margin_m: 0.5,
            range_m: 80.0,
            time_headway_s: 1.5,
            min_gap_m: 2.5,
            accel_mps2: 1.5,
            comfort_decel_mps2: 3.0,
        }
    }
}

/// The ego's state and command, as the planner sees them.
pub type EgoQuery<'a> = (
    &'a Pose,
    &'a Bicycle,
    &'a RoutePath,
    &'a RoutePlan,
    &'a Footprint,
    &'a EgoGoal,
    &'a mut EgoCommand,
);

/// The cruise speed, held to the curve envelope over the ego's whole length (m/s).
pub fn cruise_speed(route: &RoutePath, plan: &RoutePlan, fp: &Footprint, goal: &EgoGoal) -> f64 {
    let front = route.progress_m + 0.5 * fp.length_m;
    goal.target_speed_mps.min(envelope_over(
        &plan.speed_envelope,
        2.0 * route.progress_m - front,
        front,
    ))
}

/// Writes the ego command from the ego's state and the latest observations of other agents.
pub fn plan(
    cfg: Res<BaselinePlanner>,
    mut ego: Query<EgoQuery, With<Ego>>,
    others: Query<(&ObservedHistory, &Footprint, &AgentKind), Without<Ego>>,
) {
    for (pose, bike, route, plan, fp, goal, mut cmd) in &mut ego {
        let reach = cfg.range_m + fp.length_m;
        let seen = others.iter().filter_map(|(h, f, k)| {
            h.latest()
                .filter(|s| s.position.distance_squared(pose.position) <= reach * reach)
                .map(|s| Obstacle::observed(s, *f, *k))
        });
        let lead = nearest_in_corridor(
            route,
            fp.length_m,
            fp.width_m,
            cfg.corridor_margin_m,
            cfg.range_m,
            seen,
        );
        let idm = IdmDriver {
            desired_speed_mps: cruise_speed(route, plan, fp, goal),
            time_headway_s: cfg.time_headway_s,
            min_gap_m: cfg.min_gap_m,
            accel_mps2: cfg.accel_mps2,
            comfort_decel_mps2: cfg.comfort_decel_mps2,
            ..IdmDriver::default()
        };
        let v = bike.speed_mps;
        let remaining = route.path.length() - route.progress_m;
        // The route end is a standing obstacle at which the ego's centre comes to rest.
        let end = (remaining + cfg.min_gap_m, v);
        let obstacle = match lead {
            Some((gap, speed)) if gap < end.0 => Some((gap, v - speed)),
            _ if remaining < cfg.range_m => Some(end),
            _ => None,
        };
        cmd.accel_mps2 =
            idm_accel(&idm, v, obstacle).clamp(-bike.max_decel_mps2, bike.max_accel_mps2);
        cmd.steer_rad = pure_pursuit(pose, bike, route);
    }
}

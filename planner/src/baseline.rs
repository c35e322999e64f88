//! Baseline planner: pure-pursuit steering along the route and IDM speed control toward the cruise
//! speed, treating agents observed *now* inside its corridor as obstacles (no prediction).

use bevy_ecs::prelude::*;
use crossloop_sim::agents::route::envelope_over;
use crossloop_sim::agents::vehicle::{Obstacle, pure_pursuit};
use crossloop_sim::components::*;

use crate::following::Following;

/// Settings of the baseline planner.
#[derive(Resource, Clone, Debug, Default, PartialEq)]
pub struct BaselinePlanner {
    /// Following the nearest obstacle and stopping at the route end.
    pub following: Following,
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
        let f = &cfg.following;
        let reach = f.range_m + fp.length_m;
        let seen = others.iter().filter_map(|(h, fp, k)| {
            h.latest()
                .filter(|s| s.position.distance_squared(pose.position) <= reach * reach)
                .map(|s| Obstacle::observed(s, *fp, *k))
        });
        let (accel, _) = f.obstacle_accel(
            route,
            fp,
            bike.speed_mps,
            cruise_speed(route, plan, fp, goal),
            seen,
        );
        cmd.accel_mps2 = accel.clamp(-bike.max_decel_mps2, bike.max_accel_mps2);
        cmd.steer_rad = pure_pursuit(pose, bike, route);
    }
}

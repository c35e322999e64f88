//! Baseline planner: pure-pursuit steering along the route and IDM speed control toward the cruise
//! speed, treating agents observed *now* inside its corridor as obstacles (no prediction).

use crossloop_sim::agents::route::envelope_over;
use crossloop_sim::agents::vehicle::Obstacle;

use crate::following::Following;
use crate::interface::{EgoView, Plan, Planner, PlannerError, PlanningScene};

/// Settings of the baseline planner.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BaselinePlanner {
    /// Following the nearest obstacle and stopping at the route end.
    pub following: Following,
}

/// The cruise speed, held to the curve envelope over the ego's whole length (m/s).
pub fn cruise_speed(ego: &EgoView<'_>) -> f64 {
    let (route, fp) = (ego.route, ego.footprint);
    let front = route.progress_m + 0.5 * fp.length_m;
    ego.target_speed_mps.min(envelope_over(
        &ego.plan.speed_envelope,
        2.0 * route.progress_m - front,
        front,
    ))
}

impl Planner for BaselinePlanner {
    fn name(&self) -> &str {
        "baseline"
    }

    fn plan(&mut self, scene: &PlanningScene<'_>) -> Result<Plan, PlannerError> {
        let ego = &scene.ego;
        let (fp, bike) = (ego.footprint, ego.bicycle);
        let f = &self.following;
        let reach = f.range_m + fp.length_m;
        let seen = scene
            .agents
            .iter()
            .filter(|o| o.latest.position.distance_squared(ego.pose.position) <= reach * reach)
            .map(|o| Obstacle::observed(o.latest, *o.footprint, o.kind));
        let (accel, _) = f.obstacle_accel(ego.route, fp, bike.speed_mps, cruise_speed(ego), seen);
        Ok(Plan::new(
            accel.clamp(-bike.max_decel_mps2, bike.max_accel_mps2),
            ego.follow_route(),
        ))
    }
}

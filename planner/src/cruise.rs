//! Cruise planner: holds the cruise speed along the route (within the curve envelope) and reacts
//! to nothing on the road — the reference run without braking (a car with no AEB).

use crossloop_sim::agents::vehicle::{IdmDriver, idm_accel};

use crate::baseline::cruise_speed;
use crate::interface::{Plan, Planner, PlannerError, PlanningScene};

/// IDM toward the cruise speed with the route end as the only obstacle.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CruisePlanner;

impl Planner for CruisePlanner {
    fn name(&self) -> &str {
        "cruise"
    }

    fn plan(&mut self, scene: &PlanningScene<'_>) -> Result<Plan, PlannerError> {
        let ego = &scene.ego;
        let (route, bike) = (ego.route, ego.bicycle);
        let idm = IdmDriver {
            desired_speed_mps: cruise_speed(ego),
            ..IdmDriver::default()
        };
        let v = bike.speed_mps;
        let remaining = route.path.length() - route.progress_m;
        let end = (remaining < 80.0).then_some((remaining + idm.min_gap_m, v));
        Ok(Plan::new(
            idm_accel(&idm, v, end).clamp(-bike.max_decel_mps2, bike.max_accel_mps2),
            ego.follow_route(),
        ))
    }
}

//! Cruise planner: holds the cruise speed along the route (within the curve envelope) and reacts
//! to nothing on the road — the reference run without braking (a car with no AEB).

use bevy_ecs::prelude::*;
use crossloop_sim::agents::vehicle::{IdmDriver, idm_accel, pure_pursuit};
use crossloop_sim::components::*;

use crate::baseline::{EgoQuery, cruise_speed};

/// Writes the ego command: IDM toward the cruise speed with the route end as the only obstacle.
pub fn plan(mut ego: Query<EgoQuery, With<Ego>>) {
    for (pose, bike, route, plan, fp, goal, mut cmd) in &mut ego {
        let idm = IdmDriver {
            desired_speed_mps: cruise_speed(route, plan, fp, goal),
            ..IdmDriver::default()
        };
        let v = bike.speed_mps;
        let remaining = route.path.length() - route.progress_m;
        let end = (remaining < 80.0).then_some((remaining + idm.min_gap_m, v));
        cmd.accel_mps2 = idm_accel(&idm, v, end).clamp(-bike.max_decel_mps2, bike.max_accel_mps2);
        cmd.steer_rad = pure_pursuit(pose, bike, route);
    }
}

//! Following: how either ego planner follows the nearest obstacle in its corridor and comes to
//! rest at its route end — the traffic's IDM (`sim::agents::vehicle::idm_accel`) with the
//! ego's own parameters, written once.

use crossloop_sim::agents::vehicle::{IdmDriver, Obstacle, idm_accel, nearest_in_corridor};
use crossloop_sim::components::{Footprint, RoutePath};

/// The ego's following parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Following {
    /// Extra lateral margin of the corridor each side (m).
    pub corridor_margin_m: f64,
    /// How far ahead obstacles and the route end are considered (m).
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

impl Default for Following {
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

impl Following {
    /// IDM acceleration toward `desired_mps` at speed `v` behind the nearest of `obstacles` in
    /// the corridor, or the route end (a standing obstacle at which the ego's centre comes to
    /// rest), whichever is nearer; `None` when neither is within range (free road).
    pub fn obstacle_accel(
        &self,
        route: &RoutePath,
        fp: &Footprint,
        v: f64,
        desired_mps: f64,
        obstacles: impl Iterator<Item = Obstacle>,
    ) -> (f64, bool) {
        let lead = nearest_in_corridor(
            route,
            fp.length_m,
            fp.width_m,
            self.corridor_margin_m,
            self.range_m,
            obstacles,
        );
        let idm = IdmDriver {
            desired_speed_mps: desired_mps,
            time_headway_s: self.time_headway_s,
            min_gap_m: self.min_gap_m,
            accel_mps2: self.accel_mps2,
            comfort_decel_mps2: self.comfort_decel_mps2,
            ..IdmDriver::default()
        };
        let remaining = route.path.length() - route.progress_m;
        let end = (remaining + self.min_gap_m, v);
        let obstacle = match lead {
            Some((gap, speed)) if gap < end.0 => Some((gap, v - speed)),
            _ if remaining < self.range_m => Some(end),
            _ => None,
        };
        (idm_accel(&idm, v, obstacle), obstacle.is_some())
    }
}

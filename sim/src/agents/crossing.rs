//! Yielding at crossings, one definition for every driver (the ego planner included): a
//! pedestrian on a crossing, or expected on it within [`YIELD_LOOKAHEAD_S`], must be yielded to
//! by a driver whose front has not reached the crossing, if the driver can still stop before it.

use bevy_ecs::prelude::*;
use glam::DVec2;

use super::AgentGrid;
use crate::components::{AgentKind, PREDICTION_DT_S};
use crate::map::{RoadMap, polygon_contains};

/// How far ahead an expected entry onto a crossing makes a driver yield (s).
pub const YIELD_LOOKAHEAD_S: f64 = 2.0;

/// Distance between the stop line and the crossing's edge (m).
pub const STOP_LINE_M: f64 = 1.0;

/// How far past its stop line a yielding driver may have rolled and still hold there (m).
const HOLD_OVER_M: f64 = 0.5;

/// Whether a pedestrian whose expected positions are `future` (0.1 s apart, now first) claims
/// the crossing `polygon`: it is on it now or expected on it within `lookahead_s` (other drivers
/// use [`YIELD_LOOKAHEAD_S`]).
pub fn claims(
    polygon: &[DVec2],
    lookahead_s: f64,
    future: impl IntoIterator<Item = DVec2>,
) -> bool {
    let steps = (lookahead_s / PREDICTION_DT_S).round() as usize;
    future
        .into_iter()
        .take(steps + 1)
        .any(|p| polygon_contains(polygon, p))
}

/// A constant-velocity future of a pedestrian seen at `p` moving at `v` (what other drivers
/// expect), 0.1 s apart, now first.
pub fn constant_velocity(p: DVec2, v: DVec2) -> impl Iterator<Item = DVec2> {
    (0..).map(move |k| p + v * (k as f64 * PREDICTION_DT_S))
}

/// The arc length of the stop line where a driver must hold: before the first crossing still
/// ahead of its front (`crossings` as `(index, enter, leave)` along its route) that `claimed`
/// says a pedestrian claims, if the driver at speed `v` can stop there braking at most
/// `max_decel_mps2` (or is already holding on the line). `None`: no need, or too late to stop.
pub fn yield_line(
    crossings: &[(usize, f64, f64)],
    front_m: f64,
    v: f64,
    max_decel_mps2: f64,
    mut claimed: impl FnMut(usize) -> bool,
) -> Option<f64> {
    let &(_, enter, _) = crossings
        .iter()
        .find(|(ci, enter, _)| *enter > front_m - 0.1 && claimed(*ci))?;
    let stop = enter - STOP_LINE_M;
    let d = stop - front_m;
    let reachable = d <= 0.0 || v * v / (2.0 * d) <= max_decel_mps2;
    (d > -HOLD_OVER_M && reachable).then_some(stop)
}

/// Which crossings a pedestrian claims this tick, as other drivers see it (constant velocity):
/// found once per tick for every driver.
#[derive(Resource, Clone, Debug, Default)]
pub struct CrossingClaims {
    claimed: Vec<bool>,
}

impl CrossingClaims {
    /// Whether crossing `index` of the map is claimed.
    pub fn claimed(&self, index: usize) -> bool {
        self.claimed.get(index).copied().unwrap_or(false)
    }
}

/// Finds the crossings claimed this tick from the agent grid.
pub fn find_claims(map: Res<RoadMap>, grid: Res<AgentGrid>, mut found: ResMut<CrossingClaims>) {
    found.claimed.clear();
    found.claimed.extend(map.crosswalks.iter().map(|c| {
        let poly = c.polygon();
        let centre = poly.iter().copied().sum::<DVec2>() * 0.25;
        let reach = poly.iter().map(|p| p.distance(centre)).fold(0.0, f64::max) + 6.0;
        grid.near(centre, reach)
            .filter(|e| e.kind == AgentKind::Pedestrian)
            .any(|e| {
                claims(
                    &poly,
                    YIELD_LOOKAHEAD_S,
                    constant_velocity(e.position, e.velocity_mps),
                )
            })
    }));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yield_only_when_claimed_and_stoppable() {
        let crossing = [(0usize, 50.0, 54.0)];
        // Claimed, 40 m ahead at 10 m/s: stop 1 m before the crossing.
        assert_eq!(yield_line(&crossing, 10.0, 10.0, 8.0, |_| true), Some(49.0));
        // Not claimed.
        assert_eq!(yield_line(&crossing, 10.0, 10.0, 8.0, |_| false), None);
        // 3 m before the line at 14 m/s needs 32 m/s²: too late, drive on.
        assert_eq!(yield_line(&crossing, 46.0, 14.0, 8.0, |_| true), None);
        // Standing on the line (0.3 m over it): keep holding.
        assert_eq!(yield_line(&crossing, 49.3, 0.0, 8.0, |_| true), Some(49.0));
        // Front already on the crossing: nothing to yield to.
        assert_eq!(yield_line(&crossing, 51.0, 2.0, 8.0, |_| true), None);
        let square = [
            DVec2::new(0.0, 0.0),
            DVec2::new(4.0, 0.0),
            DVec2::new(4.0, 4.0),
            DVec2::new(0.0, 4.0),
        ];
        // 1.5 m from the crossing walking at 1 m/s toward it: claims (in 1.5 s < 2 s).
        assert!(claims(
            &square,
            YIELD_LOOKAHEAD_S,
            constant_velocity(DVec2::new(2.0, -1.5), DVec2::Y)
        ));
        // 3 m away: not within the look-ahead.
        assert!(!claims(
            &square,
            YIELD_LOOKAHEAD_S,
            constant_velocity(DVec2::new(2.0, -3.0), DVec2::Y)
        ));
    }
}

//! The per-step features on which rollouts and the log are compared (those of the Waymo Open
//! Sim Agents Challenge, binned for walkers): speed, longitudinal acceleration, yaw rate and yaw
//! acceleration by central differences, distance to the nearest other agent's box, signed
//! distance to the road's edge, and contact.

use glam::DVec2;
use serde::Serialize;

use super::histogram::Bins;
use crate::agents::GridEntry;
use crate::components::AgentId;
use crate::geometry::{point_box_distance, wrap_angle};
use crate::map::road_edge::RoadEdges;

/// Step of AV2 logs and of the rollouts (s).
pub const DT_S: f64 = 0.1;
/// Below this speed a pedestrian's course is held, not measured (m/s): a few centimetres of
/// tracking jitter turn the direction of a slower step by tens of degrees.
pub const COURSE_MPS: f64 = 0.5;
/// A pedestrian's radius against other agents' boxes (m).
pub const BODY_RADIUS_M: f64 = 0.3;

/// One feature of the realism score.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Feature {
    /// Speed (m/s).
    Speed,
    /// Rate of change of the speed (m/s²).
    Acceleration,
    /// Rate of change of the heading (rad/s).
    YawRate,
    /// Rate of change of the yaw rate (rad/s²).
    YawAcceleration,
    /// Distance from the body to the nearest other agent's box (m).
    NearestAgent,
    /// Signed distance to the road's edge, positive on the carriageway (m).
    RoadEdge,
    /// 1 while the body overlaps another agent's box, else 0.
    Collision,
}

impl Feature {
    /// Every feature, in report order.
    pub const ALL: [Feature; 7] = [
        Self::Speed,
        Self::Acceleration,
        Self::YawRate,
        Self::YawAcceleration,
        Self::NearestAgent,
        Self::RoadEdge,
        Self::Collision,
    ];

    /// Name in reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Speed => "speed_mps",
            Self::Acceleration => "accel_mps2",
            Self::YawRate => "yaw_rate_radps",
            Self::YawAcceleration => "yaw_accel_radps2",
            Self::NearestAgent => "nearest_agent_m",
            Self::RoadEdge => "road_edge_m",
            Self::Collision => "collision",
        }
    }

    /// The histogram bins (docs/realism.md: walker-sized, where WOSAC's are vehicle-sized; the
    /// rates of change have zero at a bin's centre, not on an edge, since walkers mostly hold
    /// their speed and heading).
    pub fn bins(self) -> Bins {
        let b = |lo, hi, count| Bins { lo, hi, count };
        match self {
            Self::Speed => b(0.0, 3.0, 15),
            Self::Acceleration => b(-4.25, 4.25, 17),
            Self::YawRate => b(-1.5, 1.5, 15),
            Self::YawAcceleration => b(-6.5, 6.5, 13),
            Self::NearestAgent => b(0.0, 10.0, 20),
            Self::RoadEdge => b(-10.0, 10.0, 20),
            Self::Collision => b(-0.5, 1.5, 2),
        }
    }

    /// Weight in the meta score (the weights sum to 1).
    pub fn weight(self) -> f64 {
        match self {
            Self::Speed => 0.2,
            Self::Acceleration | Self::YawRate | Self::NearestAgent | Self::RoadEdge => 0.15,
            Self::YawAcceleration | Self::Collision => 0.1,
        }
    }

    /// Whether the feature is one of the four kinematic ones.
    pub fn kinematic(self) -> bool {
        matches!(
            self,
            Self::Speed | Self::Acceleration | Self::YawRate | Self::YawAcceleration
        )
    }
}

/// Central difference of `x` at every index (`NaN` at the ends and next to a `NaN`).
fn central(x: &[f64], diff: impl Fn(f64, f64) -> f64) -> Vec<f64> {
    (0..x.len())
        .map(|i| {
            if i == 0 || i + 1 >= x.len() {
                f64::NAN
            } else {
                diff(x[i + 1], x[i - 1]) / (2.0 * DT_S)
            }
        })
        .collect()
}

/// `states` with each heading replaced by the direction of motion (central difference over
/// `span` steps each way) where the
/// body moves at [`COURSE_MPS`] or faster, else by the last such direction (the given heading
/// before the first): AV2 trackers hold a pedestrian's box heading still while it walks round
/// a corner, so the yaw of walkers is measured on their course, logged and simulated alike.
pub fn on_course(states: &[(DVec2, f64)], span: usize) -> Vec<(DVec2, f64)> {
    let mut last = states.first().map_or(0.0, |s| s.1);
    (0..states.len())
        .map(|i| {
            if i >= span && i + span < states.len() {
                let d = states[i + span].0 - states[i - span].0;
                if d.length() >= COURSE_MPS * 2.0 * span as f64 * DT_S {
                    last = d.y.atan2(d.x);
                }
            }
            (states[i].0, last)
        })
        .collect()
}

/// The four kinematic features at every state of `states` (position, heading).
pub fn kinematics(states: &[(DVec2, f64)]) -> [Vec<f64>; 4] {
    let speed: Vec<f64> = (0..states.len())
        .map(|i| {
            if i == 0 || i + 1 >= states.len() {
                f64::NAN
            } else {
                states[i + 1].0.distance(states[i - 1].0) / (2.0 * DT_S)
            }
        })
        .collect();
    let headings: Vec<f64> = states.iter().map(|s| s.1).collect();
    let accel = central(&speed, |a, b| a - b);
    let yaw_rate = central(&headings, |a, b| wrap_angle(a - b));
    let yaw_accel = central(&yaw_rate, |a, b| a - b);
    [speed, accel, yaw_rate, yaw_accel]
}

/// Distance from a body at `p` to the nearest box of `others` but `own`, and whether it touches
/// one; `None` when there is no other agent.
fn nearest(p: DVec2, own: AgentId, others: &[GridEntry]) -> Option<f64> {
    others
        .iter()
        .filter(|e| e.id != own)
        .map(|e| {
            let half = DVec2::new(0.5 * e.footprint.length_m, 0.5 * e.footprint.width_m);
            point_box_distance(p, e.position, e.heading_rad, half) - BODY_RADIUS_M
        })
        .min_by(f64::total_cmp)
}

/// Every feature at each of the last `frames.len()` states of `states` (the future), given the
/// other agents at those steps, yaw on the course ([`on_course`]); `NaN` where a feature is
/// undefined.
pub fn series(
    states: &[(DVec2, f64)],
    own: AgentId,
    frames: &[&[GridEntry]],
    edges: &RoadEdges,
) -> [Vec<f64>; 7] {
    let first = states.len() - frames.len();
    let [speed, accel, yaw_rate, yaw_accel] =
        kinematics(&on_course(states, 1)).map(|v| v[first..].to_vec());
    let mut near = Vec::with_capacity(frames.len());
    let mut edge = Vec::with_capacity(frames.len());
    let mut contact = Vec::with_capacity(frames.len());
    for (s, others) in states[first..].iter().zip(frames) {
        let d = nearest(s.0, own, others);
        near.push(d.unwrap_or(f64::NAN));
        contact.push(if d.is_some_and(|d| d < 0.0) { 1.0 } else { 0.0 });
        edge.push(edges.signed_distance(s.0).unwrap_or(f64::NAN));
    }
    [speed, accel, yaw_rate, yaw_accel, near, edge, contact]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn central_differences_of_a_turning_accelerating_walk() {
        // x = t² (speed 2t along x), heading 0.5 t² (yaw rate t, yaw acceleration 1).
        let states: Vec<(DVec2, f64)> = (0..8)
            .map(|i| {
                let t = i as f64 * DT_S;
                (DVec2::new(t * t, 0.0), 0.5 * t * t)
            })
            .collect();
        let [speed, accel, yaw_rate, yaw_accel] = kinematics(&states);
        assert!(speed[0].is_nan() && speed[7].is_nan());
        for i in 1..7 {
            let t = i as f64 * DT_S;
            assert!((speed[i] - 2.0 * t).abs() < 1e-9, "{i}: {}", speed[i]);
            assert!((yaw_rate[i] - t).abs() < 1e-9);
        }
        for i in 2..6 {
            assert!((accel[i] - 2.0).abs() < 1e-9 && (yaw_accel[i] - 1.0).abs() < 1e-9);
        }
        assert!(accel[1].is_nan() && yaw_accel[6].is_nan());
    }

    #[test]
    fn the_course_is_the_direction_of_motion_and_held_while_standing() {
        // Walks along +y at 1 m/s with its box facing +x, then stands still for three steps.
        let states: Vec<(DVec2, f64)> = (0..8)
            .map(|i| (DVec2::new(0.0, 0.1 * f64::from(i.min(4))), 0.0))
            .collect();
        let c = on_course(&states, 1);
        assert_eq!(c[0].1, 0.0, "before any motion: the given heading");
        for (i, s) in c.iter().enumerate().skip(1) {
            assert!(
                (s.1 - std::f64::consts::FRAC_PI_2).abs() < 1e-12,
                "{i}: {}",
                s.1
            );
            assert_eq!(s.0, states[i].0);
        }
        let [_, _, yaw_rate, _] = kinematics(&c);
        assert!(yaw_rate[2..7].iter().all(|w| w.abs() < 1e-12));
    }

    #[test]
    fn a_heading_through_pi_has_a_small_yaw_rate() {
        let states = [(DVec2::ZERO, 3.1), (DVec2::ZERO, 3.13), (DVec2::ZERO, -3.1)];
        let [_, _, yaw_rate, _] = kinematics(&states);
        let want = wrap_angle(-3.1 - 3.1) / (2.0 * DT_S);
        assert!((yaw_rate[1] - want).abs() < 1e-12 && yaw_rate[1].abs() < 1.0);
    }

    #[test]
    fn the_weights_sum_to_one() {
        let w: f64 = Feature::ALL.iter().map(|f| f.weight()).sum();
        assert!((w - 1.0).abs() < 1e-12);
    }
}

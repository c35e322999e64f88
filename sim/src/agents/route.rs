//! What lies along a vehicle's route: the crossings and intersection passes on it, and the speed
//! envelope its curves allow (lateral acceleration limit, comfortable braking before a curve).

use crate::components::RoutePlan;
use crate::geometry::{Path, wrap_angle};
use crate::map::{RoadMap, path_inside_intervals};

/// Spacing of the speed envelope (m).
pub const ENVELOPE_STEP_M: f64 = 2.0;

/// Highest speed the envelope allows on a straight (m/s).
const STRAIGHT_MPS: f64 = 1e3;

/// Arc lengths where `path` enters and leaves each crossing of `map`, in route order.
pub fn route_crossings(path: &Path, map: &RoadMap) -> Vec<(usize, f64, f64)> {
    let mut out: Vec<(usize, f64, f64)> = map
        .crosswalks
        .iter()
        .enumerate()
        .flat_map(|(ci, c)| {
            path_inside_intervals(path, &c.polygon())
                .into_iter()
                .map(move |(a, b)| (ci, a, b))
        })
        .collect();
    out.sort_by(|a, b| a.1.total_cmp(&b.1));
    out
}

/// Speed envelope of `path`: curvature over ±2 m at every step gives `√(a_lat / κ)`; a backward
/// pass lowers each step to what comfortable braking at `decel_mps2` can reach.
pub fn speed_envelope(path: &Path, lateral_accel_mps2: f64, decel_mps2: f64) -> Vec<f64> {
    let n = (path.length() / ENVELOPE_STEP_M).ceil() as usize + 1;
    let mut v: Vec<f64> = (0..n)
        .map(|k| {
            let s = k as f64 * ENVELOPE_STEP_M;
            let (_, t0) = path.sample(s - ENVELOPE_STEP_M);
            let (_, t1) = path.sample(s + ENVELOPE_STEP_M);
            let kappa = wrap_angle(t1.to_angle() - t0.to_angle()).abs() / (2.0 * ENVELOPE_STEP_M);
            if kappa < 1e-6 {
                STRAIGHT_MPS
            } else {
                (lateral_accel_mps2 / kappa).sqrt().min(STRAIGHT_MPS)
            }
        })
        .collect();
    for k in (0..n.saturating_sub(1)).rev() {
        let reach = (v[k + 1] * v[k + 1] + 2.0 * decel_mps2 * ENVELOPE_STEP_M).sqrt();
        v[k] = v[k].min(reach);
    }
    v
}

/// The envelope speed at arc length `s` (m/s).
pub fn envelope_at(envelope: &[f64], s: f64) -> f64 {
    if envelope.is_empty() {
        return STRAIGHT_MPS;
    }
    let x = (s / ENVELOPE_STEP_M).max(0.0);
    let k = (x.floor() as usize).min(envelope.len() - 1);
    let next = envelope[(k + 1).min(envelope.len() - 1)];
    let t = (x - k as f64).clamp(0.0, 1.0);
    envelope[k] * (1.0 - t) + next * t
}

/// The lowest envelope speed over the arc lengths `from..=to` (a vehicle's whole length: the
/// curve limit holds until its rear has left the curve) (m/s).
pub fn envelope_over(envelope: &[f64], from: f64, to: f64) -> f64 {
    let k0 = (from / ENVELOPE_STEP_M).max(0.0).ceil() as usize;
    let k1 = ((to / ENVELOPE_STEP_M).max(0.0).floor() as usize).min(envelope.len());
    let inner = envelope.get(k0..k1.max(k0)).map_or(STRAIGHT_MPS, |v| {
        v.iter().copied().fold(STRAIGHT_MPS, f64::min)
    });
    inner
        .min(envelope_at(envelope, from))
        .min(envelope_at(envelope, to))
}

impl RoutePlan {
    /// The plan of `path` on `map` for a driver with the given curve limits.
    pub fn new(map: &RoadMap, path: &Path, lateral_accel_mps2: f64, decel_mps2: f64) -> Self {
        let lanes = map.lane_spans(path);
        Self {
            crossings: route_crossings(path, map),
            passes: map.passes_of(&lanes),
            lanes,
            speed_envelope: speed_envelope(path, lateral_accel_mps2, decel_mps2),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec2;

    #[test]
    fn envelope_limits_a_curve_and_brakes_before_it() {
        // Straight 50 m, then a quarter circle of radius 10 m, then straight.
        let mut pts: Vec<DVec2> = (0..=50).map(|x| DVec2::new(x as f64, 0.0)).collect();
        for k in 1..=30 {
            let a = k as f64 / 30.0 * std::f64::consts::FRAC_PI_2;
            pts.push(DVec2::new(50.0 + 10.0 * a.sin(), 10.0 - 10.0 * a.cos()));
        }
        pts.extend((1..=50).map(|y| DVec2::new(60.0, 10.0 + y as f64)));
        let path = Path::new(pts);
        let env = speed_envelope(&path, 2.0, 2.0);
        let in_curve = envelope_at(&env, 50.0 + 0.5 * 10.0 * std::f64::consts::FRAC_PI_2);
        assert!(
            (in_curve - (2.0f64 * 10.0).sqrt()).abs() < 0.3,
            "{in_curve}"
        );
        // 20 m before the curve: √(v_c² + 2·b·d) (one step of slack for the ±2 m window).
        let before = envelope_at(&env, 30.0);
        let expect = (20.0f64 + 2.0 * 2.0 * 20.0).sqrt();
        assert!((before - expect).abs() < 1.0, "{before} vs {expect}");
        assert!(envelope_at(&env, 5.0) > 10.0);
    }
}

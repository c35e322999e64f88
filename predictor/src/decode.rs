//! Decoding Snapshot's raw output into positions: heading = c₀·π, speed = c₁; each 0.2 s output
//! step is two 0.1 s steps of displacement speed·(cos, sin)·0.1; positions are the cumulative sum
//! (agent frame, origin at the last observation).

use glam::DVec2;

use crate::model::OUT_STEPS;

/// 60 agent-frame positions from one sample's 30 (heading/π, speed) pairs.
pub fn positions(raw: &[f32]) -> Vec<DVec2> {
    let mut p = DVec2::ZERO;
    let mut out = Vec::with_capacity(2 * OUT_STEPS);
    for step in raw.chunks_exact(2).take(OUT_STEPS) {
        let heading = f64::from(step[0]) * std::f64::consts::PI;
        let d = DVec2::from_angle(heading) * f64::from(step[1]) * 0.1;
        for _ in 0..2 {
            p += d;
            out.push(p);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_ahead_at_one_metre_per_second() {
        let raw: Vec<f32> = (0..30).flat_map(|_| [0.5f32, 1.0]).collect();
        let p = positions(&raw);
        assert_eq!(p.len(), 60);
        assert!(p[59].distance(DVec2::new(0.0, 6.0)) < 1e-5, "{}", p[59]);
    }
}

//! Time to collision (TTC).
//!
//! Definition: at each tick, for the ego and every other agent within 60 m whose footprints do
//! not already touch, the time until the two footprints would first touch if both kept their
//! current velocity and heading (constant-velocity projection of the boxes, solved exactly as a
//! shape cast), up to [`HORIZON_S`]. The metric is the minimum over ticks and agents; `None` when
//! no projection meets within the horizon.

use parry2d::query::{self, ShapeCastOptions};

use super::distance::{cuboid_of, pose_of};
use crate::record::RunLog;

/// Projection horizon (s).
pub const HORIZON_S: f64 = 10.0;
/// TET/TIT threshold τ (s) (Minderhoud & Bovy 2001).
pub const TAU_S: f64 = 1.5;

/// Smallest constant-velocity TTC between the ego and any other agent (s).
pub fn min_ego_ttc(log: &RunLog, horizon_s: f64) -> Option<f64> {
    ttc_series(log, horizon_s, |_| true)
        .into_iter()
        .flatten()
        .reduce(f64::min)
}

/// Time exposed (TET, s) and time integrated (TIT, s²) below `tau` of the per-tick minimum
/// ego–pedestrian TTC: TET = Σ Δt·[TTC < τ], TIT = Σ Δt·(τ − TTC)·[TTC < τ].
pub fn ego_pedestrian_tet_tit(log: &RunLog, tau: f64) -> (f64, f64) {
    let series = ttc_series(log, tau, |k| k == crate::components::AgentKind::Pedestrian);
    series
        .iter()
        .flatten()
        .filter(|t| **t < tau)
        .fold((0.0, 0.0), |(tet, tit), t| {
            (tet + log.dt_s, tit + log.dt_s * (tau - t))
        })
}

/// Per tick of the log, the smallest TTC between the ego and agents whose kind passes `keep`
/// (`None` at ticks without the ego or a meeting within `horizon_s`).
pub fn ttc_series(
    log: &RunLog,
    horizon_s: f64,
    keep: impl Fn(crate::components::AgentKind) -> bool,
) -> Vec<Option<f64>> {
    let Some(ego) = log.ego().and_then(|id| log.agent(id)).cloned() else {
        return vec![None; log.ticks.len()];
    };
    let ego_box = cuboid_of(&ego.footprint);
    let mut series = Vec::with_capacity(log.ticks.len());
    for tick in &log.ticks {
        let mut best: Option<f64> = None;
        let Some(e) = tick.state(ego.id) else {
            series.push(None);
            continue;
        };
        let ev = parry2d::math::Vector::new(e.velocity_mps.x as f32, e.velocity_mps.y as f32);
        for s in tick.states.iter().filter(|s| s.id != ego.id) {
            let Some(info) = log.agent(s.id) else {
                continue;
            };
            if !keep(info.kind) || e.position.distance(s.position) > 60.0 {
                continue;
            }
            let other = cuboid_of(&info.footprint);
            let (ep, op) = (pose_of(e), pose_of(s));
            if query::distance(&ep, &ego_box, &op, &other).is_ok_and(|d| d.distance <= 0.0) {
                continue;
            }
            let ov = parry2d::math::Vector::new(s.velocity_mps.x as f32, s.velocity_mps.y as f32);
            let opts = ShapeCastOptions::with_max_time_of_impact(horizon_s as f32);
            if let Ok(Some(hit)) = query::cast_shapes(&ep, ev, &ego_box, &op, ov, &other, opts) {
                let t = f64::from(hit.time_of_impact);
                best = Some(best.map_or(t, |b| b.min(t)));
            }
        }
        series.push(best);
    }
    series
}

#[cfg(test)]
mod tests {
    use glam::DVec2;

    use super::*;
    use crate::metrics::test_logs::{cruise, ego_and_pedestrian, scripted};

    #[test]
    fn ttc_of_approach_to_standing_pedestrian() {
        // Gap 7.45 m at 10 m/s at tick 0: TTC 0.745 s; later ticks are smaller until contact.
        let log = ego_and_pedestrian(10.0, DVec2::new(10.0, 0.0), 1);
        let t = min_ego_ttc(&log, HORIZON_S).expect("meets");
        assert!((t - 0.745).abs() < 1e-3, "{t}");
        let passing = ego_and_pedestrian(10.0, DVec2::new(10.0, 5.0), 20);
        assert_eq!(min_ego_ttc(&passing, HORIZON_S), None);
    }

    #[test]
    fn tet_and_tit_integrate_the_ttc_below_tau() {
        // Ego at 10 m/s toward a pedestrian standing at x = 10: gap 7.45 − t m at tick t, so
        // TTC = (7.45 − t)/10 s for t = 0…7 (all below τ = 1.5 s), touching from tick 8 on.
        // TET = 8 · 0.1 = 0.8 s; TIT = 0.1 · Σ (1.5 − (7.45 − t)/10) = 0.884 s².
        let log = scripted(&cruise(10.0, 8), &[vec![Some(DVec2::new(10.0, 0.0)); 8]]);
        let (tet, tit) = ego_pedestrian_tet_tit(&log, TAU_S);
        assert!((tet - 0.8).abs() < 1e-9, "{tet}");
        assert!((tit - 0.884).abs() < 1e-4, "{tit}");
        // Slower: 2 m/s, TTC = (7.45 − 0.2 t)/2 is below 1.5 s once t > 22.25, for t = 23…37.
        let slow = scripted(&cruise(2.0, 38), &[vec![Some(DVec2::new(10.0, 0.0)); 38]]);
        let (tet, tit) = ego_pedestrian_tet_tit(&slow, TAU_S);
        assert!((tet - 1.5).abs() < 1e-9, "{tet}");
        let want: f64 = (23..38)
            .map(|t| 0.1 * (1.5 - (7.45 - 0.2 * t as f64) / 2.0))
            .sum();
        assert!((tit - want).abs() < 1e-4, "{tit} vs {want}");
    }
}

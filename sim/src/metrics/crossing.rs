//! Crossing metrics: post-encroachment time (PET) and yield violations.
//!
//! The ego occupies a crossing when its centre or a footprint corner lies inside the polygon; a
//! pedestrian when its centre does.

use glam::DVec2;

use crate::components::AgentKind;
use crate::map::polygon_contains;
use crate::record::{AgentState, RunLog};

fn ego_inside(s: &AgentState, length: f64, width: f64, poly: &[DVec2; 4]) -> bool {
    let f = DVec2::from_angle(s.heading_rad) * 0.5 * length;
    let r = f.perp().normalize_or_zero() * 0.5 * width;
    [
        s.position,
        s.position + f + r,
        s.position + f - r,
        s.position - f - r,
        s.position - f + r,
    ]
    .iter()
    .any(|p| polygon_contains(poly, *p))
}

/// Ticks `[enter, exit)` during which an agent occupies a crossing.
fn intervals(inside: impl Iterator<Item = (u64, bool)>) -> Vec<(u64, u64)> {
    let mut out = Vec::new();
    let mut start = None;
    let mut last = 0;
    for (t, i) in inside {
        match (i, start) {
            (true, None) => start = Some(t),
            (false, Some(s)) => {
                out.push((s, t));
                start = None;
            }
            _ => {}
        }
        last = t;
    }
    if let Some(s) = start {
        out.push((s, last + 1));
    }
    out
}

/// Tick intervals `[enter, exit)`.
type Intervals = Vec<(u64, u64)>;

/// Occupancy intervals of the ego and of each pedestrian, per crossing.
fn occupancy(log: &RunLog, crossings: &[[DVec2; 4]]) -> Vec<(Intervals, Vec<Intervals>)> {
    let Some(ego) = log.ego().and_then(|id| log.agent(id)) else {
        return Vec::new();
    };
    let peds: Vec<_> = log
        .agents
        .iter()
        .filter(|a| a.kind == AgentKind::Pedestrian)
        .collect();
    crossings
        .iter()
        .map(|poly| {
            let e = intervals(log.ticks.iter().filter_map(|t| {
                log.state(t.tick, ego.id).map(|s| {
                    (
                        t.tick,
                        ego_inside(s, ego.footprint.length_m, ego.footprint.width_m, poly),
                    )
                })
            }));
            let p = peds
                .iter()
                .map(|a| {
                    intervals(log.ticks.iter().filter_map(|t| {
                        log.state(t.tick, a.id)
                            .map(|s| (t.tick, polygon_contains(poly, s.position)))
                    }))
                })
                .collect();
            (e, p)
        })
        .collect()
}

/// Smallest PET (s) over crossings, pedestrians and occupancy intervals: the time between one of
/// ego and pedestrian leaving the crossing and the other entering it (0 when they overlap).
/// `None` when no crossing was used by both.
pub fn min_pet(log: &RunLog, crossings: &[[DVec2; 4]]) -> Option<f64> {
    let mut best: Option<f64> = None;
    for (ego, peds) in occupancy(log, crossings) {
        for &(es, ee) in &ego {
            for &(ps, pe) in peds.iter().flatten() {
                // Zero when the intervals overlap.
                let gap_ticks = ps.saturating_sub(ee).max(es.saturating_sub(pe));
                let pet = gap_ticks as f64 * log.dt_s;
                best = Some(best.map_or(pet, |b| b.min(pet)));
            }
        }
    }
    best
}

/// Times the ego entered a crossing while a pedestrian was on it.
pub fn yield_violations(log: &RunLog, crossings: &[[DVec2; 4]]) -> usize {
    occupancy(log, crossings)
        .iter()
        .map(|(ego, peds)| {
            ego.iter()
                .filter(|(es, _)| peds.iter().flatten().any(|&(ps, pe)| ps <= *es && *es < pe))
                .count()
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::test_logs::ego_and_pedestrian;

    #[test]
    fn pet_is_time_between_ego_leaving_and_pedestrian_entering() {
        // Ego drives through a crossing at x ∈ [20, 24] at 10 m/s; a pedestrian stands at x = 22 far
        // to the side (never inside): no PET.
        let square = [
            DVec2::new(20.0, -3.0),
            DVec2::new(24.0, -3.0),
            DVec2::new(24.0, 3.0),
            DVec2::new(20.0, 3.0),
        ];
        let log = ego_and_pedestrian(10.0, DVec2::new(22.0, 10.0), 60);
        assert_eq!(min_pet(&log, &[square]), None);
        // A pedestrian standing on it: zero PET and one yield violation.
        let log = ego_and_pedestrian(10.0, DVec2::new(22.0, 2.5), 60);
        assert_eq!(min_pet(&log, &[square]), Some(0.0));
        assert_eq!(yield_violations(&log, &[square]), 1);
    }
}

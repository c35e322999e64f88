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
    use crate::metrics::test_logs::{cruise, ego_and_pedestrian, scripted};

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

    /// The crossing x ∈ [20, 24], |y| ≤ 3. The ego (4.6 m long) at 10 m/s from x = 0 moves 1 m a
    /// tick: its front enters at x = 18 (tick 18), its rear leaves after x = 26 (exit tick 27).
    const SQUARE: [DVec2; 4] = [
        DVec2::new(20.0, -3.0),
        DVec2::new(24.0, -3.0),
        DVec2::new(24.0, 3.0),
        DVec2::new(20.0, 3.0),
    ];

    /// A pedestrian on the crossing during ticks `[from, to)`, beside it otherwise.
    fn on_crossing(from: usize, to: usize, n: usize) -> Vec<Option<DVec2>> {
        (0..n)
            .map(|t| {
                Some(if (from..to).contains(&t) {
                    DVec2::new(22.0, 2.0)
                } else {
                    DVec2::new(22.0, 5.0)
                })
            })
            .collect()
    }

    #[test]
    fn pet_counts_the_ticks_between_one_leaving_and_the_other_entering() {
        // Ego leaves at tick 27, the pedestrian enters at tick 40: PET 1.3 s, no violation.
        let log = scripted(&cruise(10.0, 60), &[on_crossing(40, 50, 60)]);
        let pet = min_pet(&log, &[SQUARE]).expect("both used it");
        assert!((pet - 1.3).abs() < 1e-9, "{pet}");
        assert_eq!(yield_violations(&log, &[SQUARE]), 0);
        // The pedestrian leaves at tick 15, the ego enters at 18: PET 0.3 s, no violation.
        let log = scripted(&cruise(10.0, 60), &[on_crossing(5, 15, 60)]);
        let pet = min_pet(&log, &[SQUARE]).expect("both used it");
        assert!((pet - 0.3).abs() < 1e-9, "{pet}");
        assert_eq!(yield_violations(&log, &[SQUARE]), 0);
    }

    #[test]
    fn entering_while_a_pedestrian_is_on_the_crossing_is_one_yield_violation() {
        // On the crossing during ticks 10…19: the ego enters at 18 while the pedestrian is on it.
        let log = scripted(&cruise(10.0, 60), &[on_crossing(10, 20, 60)]);
        assert_eq!(yield_violations(&log, &[SQUARE]), 1);
        assert_eq!(min_pet(&log, &[SQUARE]), Some(0.0));
        // Two pedestrians on it at the same entry: still one entry, one violation.
        let two = scripted(
            &cruise(10.0, 60),
            &[on_crossing(10, 20, 60), on_crossing(12, 30, 60)],
        );
        assert_eq!(yield_violations(&two, &[SQUARE]), 1);
    }
}

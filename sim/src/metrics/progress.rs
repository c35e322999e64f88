//! Ego progress and time to goal.

use crate::record::RunLog;

/// Distance from the route end at which the goal counts as reached (m).
pub const GOAL_TOLERANCE_M: f64 = 1.0;

/// (time at which the ego first came within [`GOAL_TOLERANCE_M`] of its route end, if ever (s);
/// final progress along its route (m)).
pub fn ego_progress(log: &RunLog) -> (Option<f64>, f64) {
    let Some(info) = log.ego().and_then(|id| log.agent(id)) else {
        return (None, 0.0);
    };
    let length = info.route_length_m.unwrap_or(f64::INFINITY);
    let mut reached = None;
    let mut progress = 0.0;
    for t in &log.ticks {
        if let Some(p) = t.state(info.id).and_then(|s| s.progress_m) {
            progress = p;
            if reached.is_none() && p >= length - GOAL_TOLERANCE_M {
                reached = Some(t.tick as f64 * log.dt_s);
            }
        }
    }
    (reached, progress)
}

/// Speed below which the ego counts as stopped (m/s).
pub const STOPPED_MPS: f64 = 0.1;

/// Time the ego spent below [`STOPPED_MPS`] (s).
pub fn time_stopped(log: &RunLog) -> f64 {
    let Some(ego) = log.ego() else { return 0.0 };
    log.ticks
        .iter()
        .filter_map(|t| log.state(t.tick, ego))
        .filter(|s| s.velocity_mps.length() < STOPPED_MPS)
        .count() as f64
        * log.dt_s
}

/// Stops (the ego's speed falling below [`STOPPED_MPS`]) with no pedestrian within `radius_m`
/// of the ego when the stop began, before the route end.
pub fn stops_without_conflict(log: &RunLog, radius_m: f64) -> usize {
    let Some(info) = log.ego().and_then(|id| log.agent(id)) else {
        return 0;
    };
    let peds: Vec<_> = log
        .agents
        .iter()
        .filter(|a| a.kind == crate::components::AgentKind::Pedestrian)
        .map(|a| a.id)
        .collect();
    let length = info.route_length_m.unwrap_or(f64::INFINITY);
    let mut stopped = false;
    let mut count = 0;
    for t in &log.ticks {
        let Some(s) = log.state(t.tick, info.id) else {
            continue;
        };
        let now = s.velocity_mps.length() < STOPPED_MPS;
        let at_goal = s.progress_m.is_some_and(|p| p >= length - 5.0);
        if now && !stopped && !at_goal {
            let near = peds
                .iter()
                .filter_map(|p| log.state(t.tick, *p))
                .any(|p| p.position.distance(s.position) <= radius_m);
            count += usize::from(!near);
        }
        stopped = now;
    }
    count
}

#[cfg(test)]
mod tests {
    use glam::DVec2;

    use super::*;
    use crate::metrics::test_logs::scripted;

    /// Speeds per tick; x advances by speed · 0.1.
    fn ego(speeds: &[f64]) -> Vec<(f64, f64, f64)> {
        let mut x = 0.0;
        speeds
            .iter()
            .map(|&v| {
                let s = (x, v, 0.0);
                x += v * 0.1;
                s
            })
            .collect()
    }

    #[test]
    fn stopped_time_and_stops_without_a_pedestrian_near() {
        // Stopped (< 0.1 m/s) at ticks 2–4 and 7: 0.4 s; two stops.
        let speeds = [5.0, 1.0, 0.0, 0.05, 0.0, 2.0, 3.0, 0.0, 4.0];
        let lonely = scripted(&ego(&speeds), &[]);
        assert!((time_stopped(&lonely) - 0.4).abs() < 1e-9);
        assert_eq!(stops_without_conflict(&lonely, 15.0), 2);
        // A pedestrian 10 m ahead when the first stop begins, 40 m away at the second.
        let ped: Vec<Option<DVec2>> = (0..speeds.len())
            .map(|t| Some(DVec2::new(if t < 5 { 10.0 } else { 40.0 }, 0.0)))
            .collect();
        let near = scripted(&ego(&speeds), &[ped]);
        assert_eq!(stops_without_conflict(&near, 15.0), 1);
    }

    #[test]
    fn time_to_goal_is_the_first_tick_within_a_metre_of_the_route_end() {
        // 10 m/s on a 100 m route: x = t; 99 m is reached at tick 99 → 9.9 s.
        let speeds = vec![10.0; 120];
        let log = scripted(&ego(&speeds), &[]);
        let (t, progress) = ego_progress(&log);
        assert!((t.expect("reached") - 9.9).abs() < 1e-9);
        assert!((progress - 119.0).abs() < 1e-9);
        let short = scripted(&ego(&speeds[..50]), &[]);
        assert_eq!(ego_progress(&short).0, None);
    }
}

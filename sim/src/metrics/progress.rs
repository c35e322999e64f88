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

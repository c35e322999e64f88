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
        if let Some(p) = t
            .states
            .iter()
            .find(|s| s.id == info.id)
            .and_then(|s| s.progress_m)
        {
            progress = p;
            if reached.is_none() && p >= length - GOAL_TOLERANCE_M {
                reached = Some(t.tick as f64 * log.dt_s);
            }
        }
    }
    (reached, progress)
}

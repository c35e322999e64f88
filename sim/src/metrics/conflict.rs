//! Braking against the truth: false-alarm braking (the ego braked with nothing in its way),
//! missed conflicts (something was in its way and it did not brake in time) and the braking onset
//! relative to a pedestrian's first step into the ego's path.
//!
//! A *truth conflict* at tick t: had the ego held its speed, its footprint would have met another
//! agent's true position within [`HORIZON_S`] — the agent inside the ego's path corridor (half the
//! ego's width + [`MARGIN_M`] + [`BODY_RADIUS_M`] either side of its route) at an arc length the
//! ego's footprint (± half its length + the margin) covers at that time. The futures are read
//! from the log, so this is what happened, not what any predictor thought.

use std::collections::BTreeMap;

use glam::DVec2;

use crate::components::{AgentId, AgentKind};
use crate::geometry::Path;
use crate::record::RunLog;

/// How far ahead a truth conflict looks (s): the prediction horizon.
pub const HORIZON_S: f64 = 6.0;
/// Clearance added around the ego's footprint (m).
pub const MARGIN_M: f64 = 0.5;
/// Radius given to the other agent's position (m).
pub const BODY_RADIUS_M: f64 = 0.3;
/// Deceleration that counts as braking (m/s², positive).
pub const BRAKE_MPS2: f64 = 1.0;
/// A conflict this close in time must already have made the ego brake (s).
pub const LATE_S: f64 = 1.0;
/// How long before a pedestrian's first step into the path a braking onset is attributed to it (s).
pub const ANTICIPATION_S: f64 = 6.0;
/// Braking with less route left than the stopping distance at [`BRAKE_MPS2`] plus this is for
/// the route end (m).
const ROUTE_END_SLACK_M: f64 = 5.0;

/// False alarms, missed conflicts and braking onset of one run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BrakingVsTruth {
    /// Braking episodes that began with no truth conflict at their onset (not for the route end).
    pub false_alarms: usize,
    /// Truth conflicts that came within [`LATE_S`] with no braking since the conflict began.
    pub missed_conflicts: usize,
    /// Braking onset minus the first step into the ego's path (s; negative: it braked before),
    /// of the first pedestrian that stepped into the path ahead of the ego; `None` when none did
    /// or the ego did not brake before passing it.
    pub brake_onset_s: Option<f64>,
}

/// The ego's state needed here, per logged tick.
struct EgoTick {
    tick: u64,
    s: f64,
    speed: f64,
    accel: f64,
}

/// Computes the three measures from the log.
pub fn braking_vs_truth(log: &RunLog) -> BrakingVsTruth {
    let Some(ego) = log.ego() else {
        return BrakingVsTruth::default();
    };
    let Some(info) = log.agent(ego) else {
        return BrakingVsTruth::default();
    };
    let route = ego_route(log, ego);
    let fp = info.footprint;
    let half_len = 0.5 * fp.length_m + MARGIN_M + BODY_RADIUS_M;
    let half_width = 0.5 * fp.width_m + MARGIN_M + BODY_RADIUS_M;
    let ticks: Vec<EgoTick> = log
        .ticks
        .iter()
        .filter_map(|t| {
            let st = t.state(ego)?;
            Some(EgoTick {
                tick: t.tick,
                s: st
                    .progress_m
                    .unwrap_or_else(|| route.project(st.position).0),
                speed: st.velocity_mps.length(),
                accel: st.accel_mps2,
            })
        })
        .collect();
    let others: Vec<(AgentId, AgentKind)> = log
        .agents
        .iter()
        .filter(|a| a.id != ego)
        .map(|a| (a.id, a.kind))
        .collect();
    // Arc length of every other agent while it is inside the corridor, per (tick, agent).
    let inside: BTreeMap<(u64, AgentId), f64> = log
        .ticks
        .iter()
        .flat_map(|t| t.states.iter().map(move |st| (t.tick, st)))
        .filter(|(_, st)| st.id != ego)
        .filter_map(|(tick, st)| {
            let (s, lateral) = route.project(st.position);
            (lateral.abs() <= half_width && s > 0.0 && s < route.length())
                .then_some(((tick, st.id), s))
        })
        .collect();
    let in_path = |id: AgentId, tick: u64| inside.get(&(tick, id)).copied();
    let steps = (HORIZON_S / log.dt_s).round() as u64;
    // Time (s) until a constant-speed ego meets agent `id` seen from ego tick `e`.
    let meets = |e: &EgoTick, id: AgentId| -> Option<f64> {
        (0..=steps).find_map(|k| {
            let s_other = in_path(id, e.tick + k)?;
            let s_ego = e.s + e.speed * log.dt_s * k as f64;
            ((s_ego - s_other).abs() <= half_len).then_some(k as f64 * log.dt_s)
        })
    };
    let first_meeting = |e: &EgoTick| -> Option<f64> {
        others
            .iter()
            .filter_map(|(id, _)| meets(e, *id))
            .reduce(f64::min)
    };
    let braking = |e: &EgoTick| e.accel <= -BRAKE_MPS2;
    let route_end = |e: &EgoTick| {
        route.length() - e.s < e.speed * e.speed / (2.0 * BRAKE_MPS2) + ROUTE_END_SLACK_M
    };

    let mut out = BrakingVsTruth::default();
    let mut was_braking = false;
    let mut conflict_since_brake: Option<bool> = None;
    for e in &ticks {
        let now_braking = braking(e);
        let meeting = first_meeting(e);
        if now_braking && !was_braking && meeting.is_none() && !route_end(e) {
            out.false_alarms += 1;
        }
        was_braking = now_braking;
        // A conflict episode: Some(braked since it began) while conflicts last.
        conflict_since_brake = match (meeting, conflict_since_brake) {
            (None, _) => None,
            (Some(_), None) => Some(now_braking),
            (Some(_), Some(b)) => Some(b || now_braking),
        };
        if let (Some(t), Some(false)) = (meeting, conflict_since_brake)
            && t <= LATE_S
            && e.speed > 0.5
        {
            out.missed_conflicts += 1;
            // Counted once per episode.
            conflict_since_brake = Some(true);
        }
    }
    out.brake_onset_s = first_step_onset(log, &ticks, &others, &in_path, half_len);
    out
}

/// Braking onset relative to the first pedestrian step into the ego's path ahead of its front.
fn first_step_onset(
    log: &RunLog,
    ticks: &[EgoTick],
    others: &[(AgentId, AgentKind)],
    in_path: &dyn Fn(AgentId, u64) -> Option<f64>,
    half_len: f64,
) -> Option<f64> {
    let step = others
        .iter()
        .filter(|(_, k)| *k == AgentKind::Pedestrian)
        .filter_map(|(id, _)| {
            ticks.iter().find_map(|e| {
                let s = in_path(*id, e.tick)?;
                (s > e.s + half_len).then_some((e.tick, s))
            })
        })
        .min_by_key(|(tick, _)| *tick)?;
    let (step_tick, step_s) = step;
    let earliest = step_tick.saturating_sub((ANTICIPATION_S / log.dt_s).round() as u64);
    ticks
        .iter()
        .filter(|e| e.tick >= earliest && e.s < step_s)
        .find(|e| e.accel <= -BRAKE_MPS2)
        .map(|e| (e.tick as f64 - step_tick as f64) * log.dt_s)
}

/// The ego's route: the logged one, or the line through its positions when none was logged.
fn ego_route(log: &RunLog, ego: AgentId) -> Path {
    if log.ego_route.len() >= 2 {
        return Path::new(log.ego_route.clone());
    }
    let mut points: Vec<DVec2> = Vec::new();
    for t in &log.ticks {
        if let Some(s) = t.state(ego)
            && points.last().is_none_or(|p| p.distance(s.position) > 1e-6)
        {
            points.push(s.position);
        }
    }
    Path::new(points)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::test_logs::{cruise, scripted};

    /// An ego on y = 0 with route 0…200 m.
    fn with_route(mut log: RunLog) -> RunLog {
        log.ego_route = vec![DVec2::ZERO, DVec2::new(200.0, 0.0)];
        log
    }

    #[test]
    fn braking_for_a_pedestrian_that_stays_on_the_kerb_is_a_false_alarm() {
        // Ego at 10 m/s brakes at −3 m/s² from tick 10 to 14 (x as if cruising: only accel and
        // speed matter here); a pedestrian stands 4 m beside the route at x = 40 (outside the
        // corridor: 0.95 + 0.5 + 0.3 = 1.75 m), so nothing is in the way.
        let mut ego = cruise(10.0, 40);
        for e in &mut ego[10..15] {
            e.2 = -3.0;
        }
        let log = with_route(scripted(&ego, &[vec![Some(DVec2::new(40.0, -4.0)); 40]]));
        let r = braking_vs_truth(&log);
        assert_eq!(r.false_alarms, 1);
        assert_eq!(r.missed_conflicts, 0);
        assert_eq!(r.brake_onset_s, None);
    }

    #[test]
    fn a_pedestrian_in_the_path_never_braked_for_is_a_missed_conflict_not_a_false_alarm() {
        // Ego at 10 m/s from x = 0; a pedestrian standing on the route at x = 30. The car is
        // 4.6 m long (Footprint::CAR): the front zone reaches 2.3 + 0.5 + 0.3 = 3.1 m, so at
        // tick t the meeting is (30 − 3.1 − t) / 10 s away: within 6 s from the start, within
        // 1 s at tick 17 (x = 17 → 0.99 s). The ego never brakes: one missed conflict; braking
        // from tick 5 instead: none missed, no false alarm, and the onset is 5 ticks after the
        // pedestrian was first in the path (tick 0) → +0.5 s.
        let ped = vec![Some(DVec2::new(30.0, 0.0)); 40];
        let log = with_route(scripted(&cruise(10.0, 40), std::slice::from_ref(&ped)));
        let r = braking_vs_truth(&log);
        assert_eq!((r.false_alarms, r.missed_conflicts), (0, 1));
        assert_eq!(r.brake_onset_s, None);

        let mut ego = cruise(10.0, 40);
        for e in &mut ego[5..] {
            e.2 = -4.0;
        }
        let log = with_route(scripted(&ego, &[ped]));
        let r = braking_vs_truth(&log);
        assert_eq!((r.false_alarms, r.missed_conflicts), (0, 0));
        assert_eq!(r.brake_onset_s, Some(0.5));
    }

    #[test]
    fn braking_before_a_pedestrian_steps_in_gives_a_negative_onset() {
        // The pedestrian walks in at x = 50 from y = −5 at 1 m/s from tick 0: it is inside the
        // corridor (|y| ≤ 0.95 + 0.5 + 0.3 = 1.75) from tick 33. The ego (x = t m) brakes from
        // tick 20: onset −1.3 s. No false alarm: from tick 20 the constant-speed ego's front zone
        // (3.1 m) reaches x = 50 after 27 steps, when the pedestrian is in the path (≥ 13 steps).
        let ped: Vec<Option<DVec2>> = (0..80)
            .map(|t| Some(DVec2::new(50.0, -5.0 + 0.1 * t as f64)))
            .collect();
        let mut ego = cruise(10.0, 80);
        for e in &mut ego[20..25] {
            e.2 = -2.0;
        }
        let log = with_route(scripted(&ego, &[ped]));
        let r = braking_vs_truth(&log);
        assert_eq!(
            r.brake_onset_s.map(|s| (s * 10.0).round() / 10.0),
            Some(-1.3)
        );
        assert_eq!((r.false_alarms, r.missed_conflicts), (0, 0));
    }
}

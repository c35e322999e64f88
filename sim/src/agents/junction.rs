//! Right of way at intersections. Each vehicle's next intersection pass (the intersection lanes
//! its route follows, [`crate::map::JunctionPass`]) is a claim on that pass's conflict zones: a
//! driver enters only with a grant, and a grant is given only when no vehicle holds a pass that
//! conflicts with it. Grants go out one at a time in priority order each tick:
//!
//! - [`JunctionRule::Priority`]: straight before right before left turns; equal movements first
//!   come (first within the approach distance), first served, then by id. A turning driver also
//!   needs a gap: every higher-ranked vehicle approaching a conflicting pass must reach it at
//!   least [`RightOfWay::critical_gap_s`] after the turning driver itself does.
//! - [`JunctionRule::AllWayStop`]: every driver stops at the line; grants go in order of
//!   stopping, ties by id.
//!
//! The ego (driven by the planner under test) and distracted drivers do not wait for a grant:
//! they take one when they can no longer stop comfortably, and the others treat them as holders;
//! one standing within [`TAKER_NEAR_M`] of its pass (held up by a pedestrian, say) may move off
//! at any moment, so a turning driver does not take the gap in front of it either.
//!
//! No deadlock: a holder never waits for a grant, and a waiting driver waits only for holders
//! and for drivers ahead of it in the priority order, which is a strict order (ties by id), so
//! the waits form no cycle; a holder only waits for its own leader or a pedestrian.

use bevy_ecs::prelude::*;

use super::crossing::STOP_LINE_M;
use super::vehicle::IdmDriver;
use crate::components::{AgentId, AgentKind, Bicycle, Footprint, RoutePath, RoutePlan};
use crate::map::{JunctionPass, Movement, RoadMap};
use crate::world::Clock;

/// A driver that does not wait for grants blocks turning drivers while this near its pass (m).
pub const TAKER_NEAR_M: f64 = 15.0;

/// Speed assumed for a standing driver's time to reach its pass, when it starts (m/s).
const START_SPEED_MPS: f64 = 2.0;

/// How drivers take turns at intersections.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum JunctionRule {
    /// Straight before turning, first come first served among equals, gap acceptance for turns.
    #[default]
    Priority,
    /// All-way stop: stop at the line, then in order of arrival.
    AllWayStop,
}

/// Right-of-way settings of the run.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub struct RightOfWay {
    /// The rule.
    pub rule: JunctionRule,
    /// Smallest time (s) a higher-ranked approaching vehicle must be from a conflicting pass for
    /// a turning driver to go (HCM 2010 Exhibit 19-10: 4.1 s for a left turn from the major road).
    pub critical_gap_s: f64,
}

impl Default for RightOfWay {
    fn default() -> Self {
        Self {
            rule: JunctionRule::Priority,
            critical_gap_s: 4.1,
        }
    }
}

/// Drivers closer than this to their next pass (or their comfortable stopping distance plus
/// 10 m, if longer) ask for a grant (m); as far as other drivers look ahead.
pub const APPROACH_M: f64 = 60.0;

/// Comfortable deceleration used for approach and take-over distances (m/s²).
const COMFORT_DECEL_MPS2: f64 = 3.0;

/// An all-way-stop driver counts as stopped at the line below this speed (m/s) and distance to
/// its stop line (m).
const STOPPED_MPS: f64 = 0.3;
const AT_LINE_M: f64 = 4.0;

/// A vehicle's standing at the next intersection pass on its route.
#[derive(Component, Clone, Debug, Default, PartialEq)]
pub struct JunctionState {
    /// Index into [`RoutePlan::passes`] of the next pass not yet left.
    pub next: usize,
    /// Tick at which the driver arrived (joined the queue) for that pass.
    pub arrived_tick: Option<u64>,
    /// Whether the driver may enter that pass.
    pub granted: bool,
    /// Arc length of the stop line where the driver must wait this tick (no grant yet).
    pub wait_at_m: Option<f64>,
}

impl JunctionState {
    /// The stop line of the next pass, if the front has not entered the pass: before the pass,
    /// or before a crossing that reaches the pass's stop line (drivers do not wait on one).
    pub fn stop_line(&self, plan: &RoutePlan, front_m: f64) -> Option<f64> {
        let pass = plan.passes.get(self.next)?;
        if front_m >= pass.enter_m {
            return None;
        }
        let mut line = pass.enter_m - STOP_LINE_M;
        for &(_, enter, leave) in plan.crossings.iter().rev() {
            if enter <= line && leave >= line - STOP_LINE_M {
                line = enter - STOP_LINE_M;
            }
        }
        // Already past that line (on the crossing): wait at the pass itself.
        Some(if front_m > line + 0.5 {
            pass.enter_m - STOP_LINE_M
        } else {
            line
        })
    }
}

fn rank(m: Movement) -> u8 {
    match m {
        Movement::Straight => 0,
        Movement::Right => 1,
        Movement::Left => 2,
    }
}

struct Row<'a> {
    id: AgentId,
    pass: &'a JunctionPass,
    distance_m: f64,
    line_m: Option<f64>,
    front_m: f64,
    speed_mps: f64,
    takes: bool,
    state: Mut<'a, JunctionState>,
}

/// What the right-of-way system reads and writes per vehicle.
type JunctionQuery<'a> = (
    &'a AgentId,
    &'a AgentKind,
    &'a RoutePath,
    &'a RoutePlan,
    &'a Bicycle,
    &'a Footprint,
    Option<&'a IdmDriver>,
    &'a mut JunctionState,
);

/// Advances each vehicle's next pass and hands out this tick's grants.
pub fn assign_right_of_way(
    clock: Res<Clock>,
    map: Res<RoadMap>,
    rules: Res<RightOfWay>,
    mut vehicles: Query<JunctionQuery>,
) {
    let mut rows: Vec<Row> = Vec::new();
    for (id, kind, route, plan, bike, fp, idm, mut state) in &mut vehicles {
        let rear = route.progress_m - 0.5 * fp.length_m;
        let front = route.progress_m + 0.5 * fp.length_m;
        while plan
            .passes
            .get(state.next)
            .is_some_and(|p| rear > p.leave_m)
        {
            state.next += 1;
            state.granted = false;
            state.arrived_tick = None;
        }
        let Some(pass) = plan.passes.get(state.next) else {
            state.wait_at_m = None;
            continue;
        };
        let takes = *kind == AgentKind::Ego || idm.is_some_and(|d| !d.attentive || d.scripted);
        let v = bike.speed_mps;
        let distance_m = pass.enter_m - front;
        if distance_m <= 0.0 || (takes && distance_m <= v * v / (2.0 * COMFORT_DECEL_MPS2) + 1.0) {
            state.granted = true;
        }
        let line_m = state.stop_line(plan, front);
        rows.push(Row {
            id: *id,
            pass,
            distance_m,
            line_m,
            front_m: front,
            speed_mps: v,
            takes,
            state,
        });
    }
    rows.sort_by_key(|r| r.id);
    let mut holders: Vec<usize> = (0..rows.len()).filter(|&i| rows[i].state.granted).collect();
    let mut waiting: Vec<usize> = Vec::new();
    for (i, r) in rows.iter_mut().enumerate() {
        if r.state.granted || r.takes {
            continue;
        }
        let v = r.speed_mps;
        let approach = APPROACH_M.max(v * v / (2.0 * COMFORT_DECEL_MPS2) + 10.0);
        let arrived = match rules.rule {
            JunctionRule::Priority => r.distance_m <= approach,
            JunctionRule::AllWayStop => {
                v < STOPPED_MPS && r.line_m.is_none_or(|l| l - r.front_m < AT_LINE_M)
            }
        };
        if !arrived {
            r.state.arrived_tick = None;
            continue;
        }
        r.state.arrived_tick.get_or_insert(clock.tick);
        waiting.push(i);
    }
    let key = |r: &Row| {
        let rank = match rules.rule {
            JunctionRule::Priority => rank(r.pass.movement),
            JunctionRule::AllWayStop => 0,
        };
        (rank, r.state.arrived_tick, r.id)
    };
    waiting.sort_by_key(|&i| key(&rows[i]));
    let mut denied: Vec<usize> = Vec::new();
    for &i in &waiting {
        let r = &rows[i];
        let conflicts = |j: &usize| map.passes_conflict(r.pass, rows[*j].pass);
        let mut blocked = holders.iter().any(conflicts) || denied.iter().any(conflicts);
        if !blocked && rules.rule == JunctionRule::Priority {
            let own = key(r).0;
            // The gap counts from when this driver itself reaches the pass.
            let own_arrival_s = r.distance_m.max(0.0) / r.speed_mps.max(START_SPEED_MPS);
            blocked = rows.iter().enumerate().any(|(j, o)| {
                j != i
                    && !o.state.granted
                    && (o.takes || rank(o.pass.movement) < own)
                    && ((o.takes && o.distance_m < TAKER_NEAR_M)
                        || (o.speed_mps > 0.5
                            && o.distance_m / o.speed_mps < own_arrival_s + rules.critical_gap_s))
                    && conflicts(&j)
            });
        }
        if blocked {
            denied.push(i);
        } else {
            holders.push(i);
        }
    }
    for &i in &holders {
        rows[i].state.granted = true;
    }
    for r in &mut rows {
        r.state.wait_at_m = if r.state.granted { None } else { r.line_m };
    }
}

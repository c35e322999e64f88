//! Pass or fail: a run checked against the scenario's `[expect]` assertions, and its Euro NCAP
//! grid cell when the scenario is scored as one.

use crossloop_sim::components::AgentKind;
use crossloop_sim::record::RunLog;
use serde::{Deserialize, Serialize};

use crate::format::{ExpectEntry, Scenario, TriggerEntry};
use crate::ncap::{self, Band};
use crate::runner::RunReport;

/// One assertion and how the run did on it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Check {
    /// The assertion's key in `[expect]`.
    pub name: String,
    /// What it asks for.
    pub limit: String,
    /// What the run gave.
    pub actual: String,
    /// Whether it holds.
    pub passed: bool,
}

/// A run's Euro NCAP grid cell.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NcapCell {
    /// Test family.
    pub protocol: String,
    /// Ego test speed (km/h).
    pub test_speed_kmh: f64,
    /// Impact position of the synchronised pedestrian (%), if any.
    pub impact_pct: Option<f64>,
    /// Relative impact speed along the ego's heading (km/h; 0 without contact).
    pub impact_speed_kmh: f64,
    /// Colour band.
    pub band: Band,
    /// Points of the family.
    pub available_points: f64,
}

/// Largest closing speed along the ego's heading over ego–pedestrian collisions (m/s; 0 if none).
pub fn pedestrian_impact_speed_mps(log: &RunLog) -> f64 {
    let mut worst: f64 = 0.0;
    for c in log.collisions.iter().filter(|c| {
        let kinds = [c.a_kind, c.b_kind];
        kinds.contains(&AgentKind::Ego) && kinds.contains(&AgentKind::Pedestrian)
    }) {
        let Some(tick) = log.ticks.iter().find(|t| t.tick == c.tick) else {
            continue;
        };
        let (ego_id, ped_id) = if c.a_kind == AgentKind::Ego {
            (c.a, c.b)
        } else {
            (c.b, c.a)
        };
        if let (Some(e), Some(p)) = (tick.state(ego_id), tick.state(ped_id)) {
            let h = glam::DVec2::from_angle(e.heading_rad);
            worst = worst.max((e.velocity_mps - p.velocity_mps).dot(h));
        }
    }
    worst
}

/// The run's NCAP cell, when the scenario has `[ncap]` and an ego.
pub fn ncap_cell(scenario: &Scenario, log: &RunLog) -> Option<NcapCell> {
    let n = scenario.ncap.as_ref()?;
    let test_speed_kmh = scenario.ego.as_ref()?.speed_kmh;
    let impact_pct = scenario.pedestrian.iter().find_map(|p| match p.start {
        Some(TriggerEntry::Sync { impact_pct, .. }) => Some(impact_pct),
        _ => None,
    });
    let impact_speed_kmh = pedestrian_impact_speed_mps(log) * 3.6;
    Some(NcapCell {
        protocol: n.protocol.clone(),
        test_speed_kmh,
        impact_pct,
        impact_speed_kmh,
        band: ncap::band(test_speed_kmh, impact_speed_kmh, n.turning),
        available_points: n.points,
    })
}

fn fmt(v: Option<f64>, unit: &str) -> String {
    v.map_or_else(|| "none".into(), |v| format!("{v:.3} {unit}"))
}

/// Every assertion of `expect`, checked against the run.
pub fn check(expect: &ExpectEntry, report: &RunReport, cell: Option<&NcapCell>) -> Vec<Check> {
    let s = &report.safety;
    let mut out = Vec::new();
    let mut push = |name: &str, limit: String, actual: String, passed: bool| {
        out.push(Check {
            name: name.into(),
            limit,
            actual,
            passed,
        });
    };
    if expect.no_collision == Some(true) {
        push(
            "no_collision",
            "0".into(),
            s.collisions.to_string(),
            s.collisions == 0,
        );
    }
    if expect.no_ego_at_fault_collision == Some(true) {
        push(
            "no_ego_at_fault_collision",
            "0".into(),
            s.at_fault_collisions.to_string(),
            s.at_fault_collisions == 0,
        );
    }
    if let Some(v) = expect.max_impact_speed_kmh {
        let actual = s.impact_speed_mps.map(|x| x * 3.6);
        push(
            "max_impact_speed_kmh",
            format!("≤ {v} km/h"),
            fmt(actual, "km/h"),
            actual.is_none_or(|a| a <= v),
        );
    }
    if let Some(v) = expect.min_distance_m {
        push(
            "min_distance_m",
            format!("≥ {v} m"),
            fmt(s.min_distance_m, "m"),
            s.min_distance_m.is_none_or(|a| a >= v),
        );
    }
    if let Some(v) = expect.min_ttc_s {
        push(
            "min_ttc_s",
            format!("≥ {v} s"),
            fmt(s.min_ttc_s, "s"),
            s.min_ttc_s.is_none_or(|a| a >= v),
        );
    }
    if let Some(v) = expect.min_pet_s {
        push(
            "min_pet_s",
            format!("≥ {v} s"),
            fmt(s.pet_s, "s"),
            s.pet_s.is_none_or(|a| a >= v),
        );
    }
    if let Some(v) = expect.reach_goal_within_s {
        push(
            "reach_goal_within_s",
            format!("≤ {v} s"),
            fmt(s.time_to_goal_s, "s"),
            s.time_to_goal_s.is_some_and(|a| a <= v),
        );
    }
    if expect.no_yield_violation == Some(true) {
        push(
            "no_yield_violation",
            "0".into(),
            s.yield_violations.to_string(),
            s.yield_violations == 0,
        );
    }
    if let Some(v) = expect.max_ade_m {
        let a = report.accuracy.ade;
        push(
            "max_ade_m",
            format!("≤ {v} m"),
            fmt(a, "m"),
            a.is_some_and(|a| a <= v),
        );
    }
    if let Some(b) = expect.min_ncap_band {
        let got = cell.map(|c| c.band);
        push(
            "min_ncap_band",
            format!("≥ {b:?}").to_lowercase(),
            got.map_or_else(|| "none".into(), |g| format!("{g:?}").to_lowercase()),
            got.is_some_and(|g| g >= b),
        );
    }
    out
}

//! The 8 × 21 social matrix.
//!
//! Row 0 is the focal pedestrian: type −1.0, then its 10 observed positions newest first in the
//! agent frame (so it starts with 0, 0). Rows 1–7 are other road users (pedestrian −0.6,
//! cyclist −0.2, motorcyclist 0.2, vehicle 0.6, bus 1.0) whose reference position lies within
//! 20 m of p_T, with up to 10 observed positions newest first, zero-padded; ordered by the
//! distance of their newest position (`distance`), or by descending collision risk (`risk`):
//! exp(−½(Δα²/2² + ttca²/18² + dca²/10²)) from constant-velocity ttca/dca and bearing change Δα;
//! with relative speed < 0.5 m/s, ttca = 0 and dca = distance. Zero rows pad.

use glam::DVec2;

use super::frame::AgentFrame;
use crate::model::{SOCIAL_COLS, SOCIAL_ROWS};

/// Radius within which neighbours are kept (m).
pub const NEIGHBOUR_RADIUS_M: f64 = 20.0;
/// Type code of the focal pedestrian.
pub const FOCAL: f32 = -1.0;

/// How neighbours are ordered.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Selection {
    /// Nearest first (`snapshot_main` and most weights).
    Distance,
    /// Highest collision risk first (`snapshot_risk`).
    Risk,
}

/// Social type code of a road user class, `None` for classes the model does not see.
pub fn type_code(t: crossloop_sim::tracks::av2::ObjectType) -> Option<f32> {
    use crossloop_sim::tracks::av2::ObjectType as O;
    match t {
        O::Pedestrian => Some(-0.6),
        O::Cyclist => Some(-0.2),
        O::Motorcyclist => Some(0.2),
        O::Vehicle => Some(0.6),
        O::Bus => Some(1.0),
        _ => None,
    }
}

/// The focal pedestrian.
#[derive(Clone, Debug, PartialEq)]
pub struct FocalTrack {
    /// 10 observed positions, oldest first (world, m).
    pub observed: Vec<DVec2>,
    /// Position used for risk (world, m): p_T in causal mode.
    pub risk_position: DVec2,
    /// Velocity used for risk (m/s).
    pub risk_velocity: DVec2,
}

/// One candidate neighbour.
#[derive(Clone, Debug, PartialEq)]
pub struct Neighbour {
    /// Social type code.
    pub type_code: f32,
    /// Up to 10 observed positions, newest first (world, m).
    pub positions_newest_first: Vec<DVec2>,
    /// Position for the 20 m test and the risk (world, m).
    pub reference_position: DVec2,
    /// Velocity for the risk (m/s).
    pub risk_velocity: DVec2,
}

/// Collision risk of a neighbour for the focal pedestrian (official formula).
pub fn collision_risk(focal_p: DVec2, focal_v: DVec2, other_p: DVec2, other_v: DVec2) -> f64 {
    let pr = other_p - focal_p;
    let vr = other_v - focal_v;
    let q = pr + vr;
    let delta_alpha = pr.perp_dot(q).atan2(pr.dot(q));
    let s_rel = vr.length();
    let mut ttca = if s_rel == 0.0 {
        0.0
    } else {
        -pr.dot(vr) / (s_rel * s_rel)
    };
    let mut dca = if ttca < 0.0 {
        ttca = 0.0;
        pr.length()
    } else {
        (pr + vr * ttca).length()
    };
    if s_rel < 0.5 {
        ttca = 0.0;
        dca = pr.length();
    }
    (-0.5 * (delta_alpha * delta_alpha / 4.0 + ttca * ttca / 324.0 + dca * dca / 100.0)).exp()
}

/// Builds the social matrix in `frame` (the focal's frame).
pub fn social_matrix(
    frame: &AgentFrame,
    focal: &FocalTrack,
    neighbours: &[Neighbour],
    selection: Selection,
) -> [[f32; SOCIAL_COLS]; SOCIAL_ROWS] {
    let mut m = [[0.0f32; SOCIAL_COLS]; SOCIAL_ROWS];
    m[0][0] = FOCAL;
    for (k, p) in focal.observed.iter().rev().take(10).enumerate() {
        let q = frame.to_agent(*p);
        m[0][1 + 2 * k] = q.x as f32;
        m[0][2 + 2 * k] = q.y as f32;
    }
    let mut rows: Vec<(f64, [f32; SOCIAL_COLS])> = neighbours
        .iter()
        .filter(|n| n.reference_position.distance(frame.origin) <= NEIGHBOUR_RADIUS_M)
        .map(|n| {
            let mut row = [0.0f32; SOCIAL_COLS];
            row[0] = n.type_code;
            for (k, p) in n.positions_newest_first.iter().take(10).enumerate() {
                let q = frame.to_agent(*p);
                row[1 + 2 * k] = q.x as f32;
                row[2 + 2 * k] = q.y as f32;
            }
            let key = match selection {
                Selection::Distance => n
                    .positions_newest_first
                    .first()
                    .map_or(0.0, |p| frame.to_agent(*p).length()),
                Selection::Risk => -collision_risk(
                    focal.risk_position,
                    focal.risk_velocity,
                    n.reference_position,
                    n.risk_velocity,
                ),
            };
            (key, row)
        })
        .collect();
    rows.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (dst, (_, row)) in m.iter_mut().skip(1).zip(rows) {
        *dst = row;
    }
    m
}

/// Zeroes social columns from 1 + 2k on in every row: only the newest `k` observations remain
/// (the official training-time masking, for the observation-length robustness curve).
pub fn keep_newest(m: &mut [[f32; SOCIAL_COLS]; SOCIAL_ROWS], k: usize) {
    for row in m.iter_mut() {
        for v in row.iter_mut().skip(1 + 2 * k) {
            *v = 0.0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_head_on_approach_is_riskier_than_a_receding_one() {
        let f = DVec2::ZERO;
        let towards = collision_risk(f, DVec2::ZERO, DVec2::new(10.0, 0.0), DVec2::new(-5.0, 0.0));
        let away = collision_risk(f, DVec2::ZERO, DVec2::new(10.0, 0.0), DVec2::new(5.0, 0.0));
        assert!(towards > away, "{towards} vs {away}");
    }
}

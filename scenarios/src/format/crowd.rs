//! `[[crowd]]`: pedestrians that choose their own way — walkers placed on the sidewalks of an
//! area of the map, each walking along the road's edge at its own distance from it.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use super::Position;

/// Pedestrians that choose their own way: `count` walkers placed on the sidewalks near
/// `center`, each walking either way along the road's edge (around corners) at its own distance
/// from it for a drawn distance, then standing; seeded by the run's seed.
#[derive(Clone, Copy, Debug, Deserialize, JsonSchema, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CrowdEntry {
    /// Pedestrians in the crowd.
    pub count: usize,
    /// Centre of the area they start in.
    pub center: Position,
    /// Radius of that area (m).
    pub radius_m: f64,
    /// Walking speed of every member (km/h); default each member's own, drawn from the headed
    /// walker's fitted preferred speeds.
    pub speed_kmh: Option<f64>,
    /// Shortest and longest distance a member walks before it stands (m; default 30…300).
    #[serde(default = "default_walk_m")]
    pub walk_m: [f64; 2],
    /// Share of the members that stand where they start before they walk, each for a standing
    /// time drawn from the walker's fitted one (exponential, mean `stand_mean_s`; default 0).
    #[serde(default)]
    pub standing_share: f64,
    /// When the crowd appears (s).
    #[serde(default)]
    pub spawn_s: f64,
    /// Chance that a member crosses the road at a crosswalk it comes to (waiting at the kerb for
    /// a gap of at least its own critical gap), then walks on along the far sidewalk (default 0).
    #[serde(default)]
    pub cross_share: f64,
}

fn default_walk_m() -> [f64; 2] {
    [30.0, 300.0]
}

/// Longest walk of a crowd member (m).
pub const MAX_WALK_M: f64 = 10_000.0;
/// Largest radius of a crowd's area (m).
pub const MAX_RADIUS_M: f64 = 1_000.0;

impl CrowdEntry {
    /// What is wrong with the entry, as (key, message), if anything.
    pub fn problem(&self, max_speed_mps: f64) -> Option<(&'static str, String)> {
        if self.count == 0 {
            return Some(("count", "must be at least 1".into()));
        }
        if !(self.radius_m.is_finite() && self.radius_m > 0.0 && self.radius_m <= MAX_RADIUS_M) {
            return Some(("radius_m", format!("must be in (0, {MAX_RADIUS_M}] m")));
        }
        let [a, b] = self.walk_m;
        if !(a.is_finite() && b.is_finite() && a > 0.0 && a <= b && b <= MAX_WALK_M) {
            return Some((
                "walk_m",
                format!("give [shortest, longest] with 0 < shortest ≤ longest ≤ {MAX_WALK_M} m"),
            ));
        }
        if !(self.standing_share.is_finite() && (0.0..=1.0).contains(&self.standing_share)) {
            return Some(("standing_share", "must be in [0, 1]".into()));
        }
        if !(self.cross_share.is_finite() && (0.0..=1.0).contains(&self.cross_share)) {
            return Some(("cross_share", "must be in [0, 1]".into()));
        }
        if let Some(v) = self.speed_kmh
            && !(v.is_finite() && v > 0.0 && v / 3.6 <= max_speed_mps)
        {
            return Some((
                "speed_kmh",
                format!("must be a speed in (0, {:.0}] km/h", max_speed_mps * 3.6),
            ));
        }
        if !(self.spawn_s.is_finite() && self.spawn_s >= 0.0) {
            return Some(("spawn_s", "must be ≥ 0 s".into()));
        }
        None
    }
}

//! Collision counts and impact speed.

use crate::record::RunLog;

/// Collision counts of a run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CollisionSummary {
    /// All collisions.
    pub total: usize,
    /// Collisions involving the ego.
    pub ego: usize,
    /// Ego–pedestrian collisions.
    pub ego_pedestrian: usize,
    /// max |v_ego − v_other| at first contact over ego collisions (m/s).
    pub max_ego_impact_speed_mps: Option<f64>,
}

/// Counts collisions by who was involved and takes the largest ego impact speed.
pub fn summarise(log: &RunLog) -> CollisionSummary {
    let mut s = CollisionSummary {
        total: log.collisions.len(),
        ..Default::default()
    };
    for c in log.collisions.iter().filter(|c| c.ego_involved) {
        s.ego += 1;
        s.ego_pedestrian += usize::from(c.pedestrian_involved);
        s.max_ego_impact_speed_mps = Some(
            s.max_ego_impact_speed_mps
                .map_or(c.relative_speed_mps, |m: f64| m.max(c.relative_speed_mps)),
        );
    }
    s
}

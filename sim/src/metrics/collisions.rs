//! Collision counts, impact speed and fault.

use glam::DVec2;

use crate::components::AgentKind;
use crate::map::polygon_contains;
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
    /// Ego collisions with the ego at fault.
    pub at_fault: usize,
    /// max |v_ego − v_other| at first contact over ego collisions (m/s).
    pub max_ego_impact_speed_mps: Option<f64>,
}

/// Counts collisions by who was involved, takes the largest ego impact speed, and flags fault:
/// the ego is at fault when it was moving (> 0.5 m/s) and the other agent was in front of its
/// centre (positive along its heading) or stood on a crossing.
pub fn summarise(log: &RunLog, crossings: &[[DVec2; 4]]) -> CollisionSummary {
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
        let (ego, other) = if c.a_kind == AgentKind::Ego {
            (c.a, c.b)
        } else {
            (c.b, c.a)
        };
        if let (Some(e), Some(o)) = (log.state(c.tick, ego), log.state(c.tick, other)) {
            let moving = e.velocity_mps.length() > 0.5;
            let ahead = (o.position - e.position).dot(DVec2::from_angle(e.heading_rad)) > 0.0;
            let on_crossing = crossings.iter().any(|p| polygon_contains(p, o.position));
            s.at_fault += usize::from(moving && (ahead || on_crossing));
        }
    }
    s
}

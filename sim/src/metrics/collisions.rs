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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::components::AgentId;
    use crate::metrics::test_logs::{cruise, scripted};
    use crate::record::CollisionRecord;

    fn hit(log: &mut crate::record::RunLog, tick: u64, speed: f64) {
        log.collisions.push(CollisionRecord {
            tick,
            a: AgentId(0),
            b: AgentId(1),
            a_kind: AgentKind::Ego,
            b_kind: AgentKind::Pedestrian,
            relative_speed_mps: speed,
            ego_involved: true,
            pedestrian_involved: true,
        });
    }

    #[test]
    fn fault_is_a_moving_ego_hitting_what_is_ahead_or_on_a_crossing() {
        // Moving ego, pedestrian 2 m ahead of its centre: at fault.
        let mut ahead = scripted(&cruise(5.0, 5), &[vec![Some(DVec2::new(2.2, 0.5)); 5]]);
        hit(&mut ahead, 2, 5.0);
        let s = summarise(&ahead, &[]);
        assert_eq!((s.total, s.ego, s.ego_pedestrian, s.at_fault), (1, 1, 1, 1));
        assert_eq!(s.max_ego_impact_speed_mps, Some(5.0));
        // Moving ego struck from behind its centre: not at fault, unless that spot is a crossing.
        let mut behind = scripted(&cruise(5.0, 5), &[vec![Some(DVec2::new(-1.0, 0.5)); 5]]);
        hit(&mut behind, 2, 3.0);
        assert_eq!(summarise(&behind, &[]).at_fault, 0);
        let crossing = [
            DVec2::new(-2.0, -3.0),
            DVec2::new(0.0, -3.0),
            DVec2::new(0.0, 3.0),
            DVec2::new(-2.0, 3.0),
        ];
        assert_eq!(summarise(&behind, &[crossing]).at_fault, 1);
        // A stopped ego (0.2 m/s) is never at fault.
        let mut stopped = scripted(&cruise(0.2, 5), &[vec![Some(DVec2::new(2.2, 0.5)); 5]]);
        hit(&mut stopped, 2, 1.0);
        assert_eq!(summarise(&stopped, &[crossing]).at_fault, 0);
    }
}

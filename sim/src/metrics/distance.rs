//! Minimum ego–pedestrian footprint distance.

use parry2d::query;
use parry2d::shape::Cuboid;

use crate::components::{AgentKind, Footprint};
use crate::record::{AgentState, RunLog};

/// parry pose of a recorded state.
pub(crate) fn pose_of(s: &AgentState) -> parry2d::math::Pose {
    parry2d::math::Pose::new(
        parry2d::math::Vector::new(s.position.x as f32, s.position.y as f32),
        s.heading_rad as f32,
    )
}

/// parry box of a footprint.
pub(crate) fn cuboid_of(f: &Footprint) -> Cuboid {
    Cuboid::new(parry2d::math::Vector::new(
        0.5 * f.length_m as f32,
        0.5 * f.width_m as f32,
    ))
}

/// Smallest distance between the ego's and any pedestrian's footprint over the run (m; 0 when
/// they touch). `None` without an ego or pedestrians.
pub fn min_ego_pedestrian_distance(log: &RunLog) -> Option<f64> {
    ego_pedestrian_distance_series(log)
        .into_iter()
        .flatten()
        .reduce(f64::min)
}

/// Per tick of the log, the gap between the ego's footprint and the nearest pedestrian's within
/// 60 m (m; 0 when they touch); `None` at ticks without the ego or such a pedestrian.
pub fn ego_pedestrian_distance_series(log: &RunLog) -> Vec<Option<f64>> {
    let Some(ego) = log.ego().and_then(|id| log.agent(id)).cloned() else {
        return vec![None; log.ticks.len()];
    };
    let ego_box = cuboid_of(&ego.footprint);
    log.ticks
        .iter()
        .map(|tick| {
            let e = tick.state(ego.id)?;
            let ep = pose_of(e);
            tick.states
                .iter()
                .filter_map(|s| {
                    let info = log.agent(s.id)?;
                    if info.kind != AgentKind::Pedestrian || e.position.distance(s.position) > 60.0
                    {
                        return None;
                    }
                    Some(
                        query::distance(&ep, &ego_box, &pose_of(s), &cuboid_of(&info.footprint))
                            .map_or(f64::INFINITY, |d| f64::from(d.distance)),
                    )
                })
                .reduce(f64::min)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use glam::DVec2;

    use super::*;
    use crate::metrics::test_logs::ego_and_pedestrian;

    #[test]
    fn distance_is_gap_between_boxes() {
        // Ego box half-length 2.3; pedestrian half-depth 0.25 at x = 10: gap 7.45 at tick 0.
        let log = ego_and_pedestrian(0.0, DVec2::new(10.0, 0.0), 3);
        let d = min_ego_pedestrian_distance(&log).expect("defined");
        assert!((d - 7.45).abs() < 1e-4, "{d}");
        let touching = ego_and_pedestrian(0.0, DVec2::new(2.0, 0.0), 1);
        assert_eq!(min_ego_pedestrian_distance(&touching), Some(0.0));
    }
}

//! When the ego's perception first saw, tracked and predicted each pedestrian, and how far the
//! ego then was from the pedestrian's conflict point (where its true path meets the ego's
//! route; the closest approach when it never does).

use serde::{Deserialize, Serialize};

use crate::components::{AgentId, AgentKind};
use crate::geometry::Path;
use crate::record::{RunLog, Sighting};

/// Where the ego was, against a pedestrian's conflict point, at one observation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EgoToConflict {
    /// Tick of the observation.
    pub tick: u64,
    /// Arc length from the ego's front to the conflict point along its route (m; negative:
    /// already past), when there is an ego with a route.
    pub distance_m: Option<f64>,
    /// That distance over the ego's speed (s), when it was moving towards the point.
    pub time_s: Option<f64>,
}

/// Perception milestones of one pedestrian.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DetectionEvents {
    /// Pedestrian.
    pub id: AgentId,
    /// First tick it was visible to the ego's sensor.
    pub first_visible: Option<EgoToConflict>,
    /// First tick a track of it existed.
    pub first_tracked: Option<EgoToConflict>,
    /// First tick the predictor in the loop predicted it (not the single-observation fallback).
    pub first_predicted: Option<EgoToConflict>,
}

/// Tick intervals `[from, to]` (inclusive) during which an agent was visible and tracked.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AgentSightings {
    /// Agent.
    pub id: AgentId,
    /// Visible intervals.
    pub visible: Vec<[u64; 2]>,
    /// Tracked intervals.
    pub tracked: Vec<[u64; 2]>,
}

fn push_tick(intervals: &mut Vec<[u64; 2]>, tick: u64) {
    match intervals.last_mut() {
        Some(last) if last[1] + 1 == tick => last[1] = tick,
        _ => intervals.push([tick, tick]),
    }
}

/// Every non-ego agent's visible and tracked intervals, in id order.
pub fn sightings(log: &RunLog) -> Vec<AgentSightings> {
    let mut by_id: std::collections::BTreeMap<AgentId, AgentSightings> = Default::default();
    let ego = log.ego();
    for t in &log.perception {
        // The perfect sensor saw every agent alive then (recorded at this tick).
        let all: Vec<Sighting> = match (t.all_seen, log.ticks.first()) {
            (true, Some(first)) => t
                .tick
                .checked_sub(first.tick)
                .and_then(|i| log.ticks.get(i as usize))
                .map(|r| {
                    r.states
                        .iter()
                        .filter(|s| Some(s.id) != ego)
                        .map(|s| Sighting {
                            id: s.id,
                            visible: true,
                            detected: true,
                            tracked: true,
                        })
                        .collect()
                })
                .unwrap_or_default(),
            _ => Vec::new(),
        };
        for s in t.sightings.iter().chain(&all) {
            let e = by_id.entry(s.id).or_insert_with(|| AgentSightings {
                id: s.id,
                visible: Vec::new(),
                tracked: Vec::new(),
            });
            if s.visible {
                push_tick(&mut e.visible, t.tick);
            }
            if s.tracked {
                push_tick(&mut e.tracked, t.tick);
            }
        }
    }
    by_id.into_values().collect()
}

/// Arc length along the ego's route of pedestrian `id`'s conflict point.
fn conflict_s(log: &RunLog, route: &Path, id: AgentId) -> Option<f64> {
    let walked: Vec<_> = log
        .ticks
        .iter()
        .filter_map(|t| t.state(id).map(|s| s.position))
        .collect();
    if walked.is_empty() || route.points.len() < 2 {
        return None;
    }
    if let Some((s, _)) = route.crossing(&walked, 0.0) {
        return Some(s);
    }
    walked
        .iter()
        .map(|p| route.project(*p))
        .min_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
        .map(|(s, _)| s)
}

/// The ego against the conflict point at `s_conflict` for an observation at `tick` (which sees
/// the state recorded at `tick − 1`).
fn ego_at(log: &RunLog, tick: u64, s_conflict: Option<f64>) -> EgoToConflict {
    let ego = log.ego().and_then(|id| {
        let half = 0.5 * log.agent(id)?.footprint.length_m;
        let s = log
            .state(tick.saturating_sub(1), id)
            .or_else(|| log.state(tick, id))?;
        Some((s.progress_m? + half, s.velocity_mps.length()))
    });
    let distance_m = match (ego, s_conflict) {
        (Some((front, _)), Some(c)) => Some(c - front),
        _ => None,
    };
    let time_s = match (distance_m, ego) {
        (Some(d), Some((_, v))) if d > 0.0 && v > 0.1 => Some(d / v),
        _ => None,
    };
    EgoToConflict {
        tick,
        distance_m,
        time_s,
    }
}

/// Perception milestones of every pedestrian, in id order, from the log and its
/// [`sightings`].
pub fn pedestrian_detections(log: &RunLog, sightings: &[AgentSightings]) -> Vec<DetectionEvents> {
    let route = Path::new(log.ego_route.clone());
    log.agents
        .iter()
        .filter(|a| a.kind == AgentKind::Pedestrian)
        .map(|a| {
            let c = conflict_s(log, &route, a.id);
            let seen = sightings.iter().find(|s| s.id == a.id);
            let first = |iv: Option<&Vec<[u64; 2]>>| iv.and_then(|v| v.first()).map(|i| i[0]);
            let predicted = log
                .predictions
                .iter()
                .find(|p| p.id == a.id)
                .map(|p| p.tick);
            DetectionEvents {
                id: a.id,
                first_visible: first(seen.map(|s| &s.visible)).map(|t| ego_at(log, t, c)),
                first_tracked: first(seen.map(|s| &s.tracked)).map(|t| ego_at(log, t, c)),
                first_predicted: predicted.map(|t| ego_at(log, t, c)),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use glam::DVec2;

    use super::*;
    use crate::metrics::test_logs;
    use crate::record::{PerceptionTick, PredictionRecord};

    #[test]
    fn milestones_and_the_ego_distance_to_the_crossing_point() {
        // Ego at 10 m/s from x = 0; a pedestrian crossing x = 50 (y from −5 up).
        let peds: Vec<Option<DVec2>> = (0..40)
            .map(|t| Some(DVec2::new(50.0, -5.0 + 0.14 * t as f64)))
            .collect();
        let mut log = test_logs::scripted(&test_logs::cruise(10.0, 40), &[peds]);
        log.ego_route = vec![DVec2::ZERO, DVec2::new(100.0, 0.0)];
        log.perception = (0..40)
            .map(|t| PerceptionTick {
                tick: t,
                all_seen: false,
                sightings: vec![Sighting {
                    id: AgentId(1),
                    visible: (10..20).contains(&t) || t >= 25,
                    detected: t >= 10,
                    tracked: t >= 12,
                }],
            })
            .collect();
        log.predictions.push(PredictionRecord {
            tick: 13,
            id: AgentId(1),
            positions: Vec::new(),
        });
        let d = pedestrian_detections(&log, &sightings(&log));
        assert_eq!(d.len(), 1);
        let v = d[0].first_visible.expect("seen");
        // Tick 10 sees the state of tick 9: ego centre at 9 m, front at 11.3 m.
        assert_eq!(v.tick, 10);
        assert!((v.distance_m.expect("route") - (50.0 - 11.3)).abs() < 1e-9);
        assert!((v.time_s.expect("moving") - 3.87).abs() < 1e-9);
        assert_eq!(d[0].first_tracked.expect("tracked").tick, 12);
        assert_eq!(d[0].first_predicted.expect("predicted").tick, 13);
        let s = sightings(&log);
        assert_eq!(s[0].visible, vec![[10, 19], [25, 39]]);
        assert_eq!(s[0].tracked, vec![[12, 39]]);
    }
}

//! Population realism (as the 2025 WOSAC `aggregate_objects` configuration): the features of
//! every pedestrian step of many logs pooled into one histogram per feature, so that the
//! pedestrians of any scenario (spawned, not seeded from a log) can be compared with the pooled
//! AV2 pedestrians.

use glam::DVec2;

use super::WindowScore;
use super::features::{Feature, series};
use super::windows::{Frames, agent_id};
use crate::map::road_edge::RoadEdges;
use crate::tracks::av2::{ObjectType, TrackLog};

/// Every feature's values at every pedestrian step of a population, pooled (`NaN` where a
/// feature is undefined at a step, as in [`series`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Pool {
    /// Per feature (in [`Feature::ALL`] order), the pooled values.
    pub values: [Vec<f64>; 7],
    /// Pedestrian tracks pooled.
    pub pedestrians: usize,
}

impl Pool {
    /// Adds every pedestrian of `log` (each stretch of consecutive steps of a track on its own,
    /// the log's other agents around it) on a map with road edges `edges`.
    pub fn add(&mut self, log: &TrackLog, edges: &RoadEdges) {
        let frames = Frames::of(log);
        for (i, t) in log.tracks.iter().enumerate() {
            if t.object_type != ObjectType::Pedestrian || t.states.is_empty() {
                continue;
            }
            self.pedestrians += 1;
            for stretch in t
                .states
                .chunk_by(|a, b| b.timestep == a.timestep + 1)
                .filter(|s| s.len() >= 3)
            {
                let states: Vec<(DVec2, f64)> = stretch
                    .iter()
                    .map(|s| (s.position, s.heading_rad))
                    .collect();
                let steps: Vec<_> = stretch.iter().map(|s| frames.at(s.timestep)).collect();
                let features = series(&states, agent_id(i), &steps, edges);
                for (pool, v) in self.values.iter_mut().zip(features) {
                    pool.extend(v);
                }
            }
        }
    }

    /// Appends `other`'s values and pedestrians.
    pub fn merge(&mut self, other: Pool) {
        for (pool, v) in self.values.iter_mut().zip(other.values) {
            pool.extend(v);
        }
        self.pedestrians += other.pedestrians;
    }

    /// Finite values of feature `f` pooled.
    pub fn count(&self, f: usize) -> usize {
        self.values[f].iter().filter(|v| v.is_finite()).count()
    }

    /// Per feature, the bin probabilities of the pooled values (pseudocount included).
    pub fn histograms(&self) -> [Vec<f64>; 7] {
        std::array::from_fn(|f| {
            Feature::ALL[f]
                .bins()
                .probabilities(self.values[f].iter().copied())
        })
    }

    /// Per feature, the likelihood of this pool's values under the uniform histogram (every bin
    /// equally likely: what a histogram of no samples gives, the floor).
    pub fn uniform(&self) -> WindowScore {
        std::array::from_fn(|f| {
            Feature::ALL[f]
                .bins()
                .mean_log_probability([], self.values[f].iter().copied())
                .map(|(ll, _)| ll.exp())
        })
    }

    /// Per feature, the likelihood of `logged`'s pooled values under this pool's histogram
    /// (`exp` of the mean log-probability); `None` where either pool has no finite value.
    pub fn score(&self, logged: &Pool) -> WindowScore {
        std::array::from_fn(|f| {
            if self.count(f) == 0 {
                return None;
            }
            Feature::ALL[f]
                .bins()
                .mean_log_probability(
                    self.values[f].iter().copied(),
                    logged.values[f].iter().copied(),
                )
                .map(|(ll, _)| ll.exp())
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::RoadMap;
    use crate::tracks::av2::{Track, TrackState};

    fn walk(id: &str, steps: impl Iterator<Item = i64>, speed: f64) -> Track {
        Track {
            id: id.into(),
            object_type: ObjectType::Pedestrian,
            category: 2,
            states: steps
                .map(|k| TrackState {
                    timestep: k,
                    position: DVec2::new(k as f64 * 0.1 * speed, 0.0),
                    heading_rad: 0.0,
                    velocity_mps: DVec2::new(speed, 0.0),
                    observed: true,
                })
                .collect(),
        }
    }

    fn log(tracks: Vec<Track>) -> TrackLog {
        TrackLog {
            scenario_id: "s".into(),
            city: None,
            tracks,
        }
    }

    #[test]
    fn a_gap_in_a_track_splits_it_and_each_stretch_loses_its_end_steps() {
        let edges = RoadEdges::of(&RoadMap::new(
            "empty".into(),
            Vec::new(),
            Vec::new(),
            Vec::new(),
        ));
        let mut pool = Pool::default();
        // Steps 0…9 and 20…29 of one walker at 1 m/s, and a 2-step stretch too short to count.
        let steps = (0..10).chain(20..30).chain(40..42);
        pool.add(&log(vec![walk("p", steps, 1.0)]), &edges);
        assert_eq!(pool.pedestrians, 1);
        // Speed by central differences: 8 finite values per 10-step stretch.
        assert_eq!(pool.count(0), 16);
        assert!(
            pool.values[0]
                .iter()
                .filter(|v| v.is_finite())
                .all(|v| (v - 1.0).abs() < 1e-9)
        );
        // Alone in the log: no nearest agent; no road: no edge distance.
        assert_eq!(pool.count(4), 0);
        assert_eq!(pool.count(5), 0);
    }

    #[test]
    fn a_pool_scores_another_by_its_hand_computed_histogram() {
        let edges = RoadEdges::of(&RoadMap::new(
            "empty".into(),
            Vec::new(),
            Vec::new(),
            Vec::new(),
        ));
        let (mut a, mut b) = (Pool::default(), Pool::default());
        // 1 m/s walkers fall in speed bin 5 (0.2 m wide), 2.1 m/s ones in bin 10.
        a.add(&log(vec![walk("p", 0..12, 1.1)]), &edges);
        b.add(&log(vec![walk("q", 0..7, 2.1)]), &edges);
        let speed = Feature::Speed.bins();
        assert_eq!(speed.index(1.1), 5);
        // 10 values in bin 5 of 15 bins with the pseudocount: total 10 + 1.5.
        let s = a.score(&b);
        let want = (0.1f64 / 11.5).ln().exp();
        assert!((s[0].expect("speed") - want).abs() < 1e-12, "{s:?}");
        let own = a.score(&a)[0].expect("speed");
        assert!((own - 10.1 / 11.5).abs() < 1e-12);
        assert!((a.histograms()[0][5] - 10.1 / 11.5).abs() < 1e-12);
        assert_eq!(s[4], None);
        assert!((b.uniform()[0].expect("speed") - 1.0 / 15.0).abs() < 1e-12);
    }
}

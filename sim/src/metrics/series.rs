//! Per-tick series of the ego (speed, acceleration, nearest pedestrian, TTC) for plots and the
//! replay viewer.

use serde::{Deserialize, Serialize};

use super::distance::ego_pedestrian_distance_series;
use super::ttc::{HORIZON_S, ttc_series};
use crate::components::AgentId;
use crate::record::{AgentState, RunLog, TickRecord};

/// The ego's per-tick series, one entry per recorded tick from `first_tick`; `None` where the
/// ego is absent (or, for the distance and TTC, where nothing is near or on a collision course).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EgoSeries {
    /// Tick of the first entry.
    pub first_tick: u64,
    /// Speed (m/s).
    pub speed_mps: Vec<Option<f64>>,
    /// Longitudinal acceleration (m/s²).
    pub accel_mps2: Vec<Option<f64>>,
    /// Gap to the nearest pedestrian's footprint within 60 m (m).
    pub nearest_pedestrian_m: Vec<Option<f64>>,
    /// Smallest constant-velocity TTC to any agent, within [`HORIZON_S`] (s).
    pub ttc_s: Vec<Option<f64>>,
}

impl EgoSeries {
    /// The series of `log`.
    pub fn of(log: &RunLog) -> Self {
        let ego = log.ego();
        fn state(t: &TickRecord, ego: Option<AgentId>) -> Option<&AgentState> {
            t.state(ego?)
        }
        Self {
            first_tick: log.ticks.first().map_or(0, |t| t.tick),
            speed_mps: log
                .ticks
                .iter()
                .map(|t| state(t, ego).map(|s| s.velocity_mps.length()))
                .collect(),
            accel_mps2: log
                .ticks
                .iter()
                .map(|t| state(t, ego).map(|s| s.accel_mps2))
                .collect(),
            nearest_pedestrian_m: ego_pedestrian_distance_series(log),
            ttc_s: ttc_series(log, HORIZON_S, |_| true),
        }
    }
}

#[cfg(test)]
mod tests {
    use glam::DVec2;

    use super::*;
    use crate::metrics::distance::min_ego_pedestrian_distance;
    use crate::metrics::test_logs::ego_and_pedestrian;
    use crate::metrics::ttc::min_ego_ttc;

    #[test]
    fn one_entry_per_tick_and_the_minima_are_the_run_metrics() {
        let log = ego_and_pedestrian(10.0, DVec2::new(10.0, 0.0), 12);
        let s = EgoSeries::of(&log);
        let n = log.ticks.len();
        assert_eq!(
            [
                s.speed_mps.len(),
                s.accel_mps2.len(),
                s.nearest_pedestrian_m.len(),
                s.ttc_s.len()
            ],
            [n; 4]
        );
        assert!(
            s.speed_mps
                .iter()
                .all(|v| v.is_some_and(|v| (v - 10.0).abs() < 1e-9))
        );
        let min = |v: &[Option<f64>]| v.iter().flatten().copied().reduce(f64::min);
        assert_eq!(
            min(&s.nearest_pedestrian_m),
            min_ego_pedestrian_distance(&log)
        );
        assert_eq!(min(&s.ttc_s), min_ego_ttc(&log, HORIZON_S));
        // The gap shrinks by 1 m per tick until the boxes touch.
        let gaps: Vec<f64> = s.nearest_pedestrian_m.iter().flatten().copied().collect();
        assert!((gaps[0] - gaps[1] - 1.0).abs() < 1e-4, "{gaps:?}");
    }
}

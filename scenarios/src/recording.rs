//! What `--record predictions` adds to a run report: every prediction and planned speed
//! profile, the ego's per-tick series and error by horizon — the data of the replay viewer and
//! the report plots, kept out of the default report so that it stays small.

use crossloop_sim::metrics::accuracy::error_by_step;
use crossloop_sim::metrics::series::EgoSeries;
use crossloop_sim::record::{PlanRecord, PredictionRecord, RunLog};
use glam::DVec2;
use serde::{Deserialize, Serialize};

/// The recorded detail of one run (positions rounded to 1 mm, speeds to 1 mm/s).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Recording {
    /// The ego's speed, acceleration, nearest-pedestrian gap and TTC per tick.
    pub series: EgoSeries,
    /// Mean displacement error at each prediction step over complete predictions (m).
    pub error_by_step_m: Vec<f64>,
    /// The ego's route polyline.
    pub ego_route: Vec<DVec2>,
    /// Every prediction made in the loop: tick, agent, 60 positions.
    pub predictions: Vec<PredictionRecord>,
    /// The planner's chosen speed profile per tick, when it offers one.
    pub plans: Vec<PlanRecord>,
}

/// `v` rounded to 1e-3.
fn milli(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

impl Recording {
    /// The recording of `log`.
    pub fn of(log: &RunLog) -> Self {
        let point = |p: &DVec2| DVec2::new(milli(p.x), milli(p.y));
        Self {
            series: EgoSeries::of(log),
            error_by_step_m: error_by_step(log),
            ego_route: log.ego_route.iter().map(point).collect(),
            predictions: log
                .predictions
                .iter()
                .map(|p| PredictionRecord {
                    tick: p.tick,
                    id: p.id,
                    positions: p.positions.iter().map(point).collect(),
                })
                .collect(),
            plans: log
                .plans
                .iter()
                .map(|p| PlanRecord {
                    tick: p.tick,
                    speeds_mps: p.speeds_mps.iter().copied().map(milli).collect(),
                })
                .collect(),
        }
    }
}

//! Closed-loop prediction accuracy: every prediction made during the run, scored against what the
//! agent then did.
//!
//! A prediction made at tick t starts from the observation of the state recorded at tick t − 1,
//! so its step k (k = 1…60, 0.1 s apart) is scored against the state recorded at tick t − 1 + k.
//! It is *complete* when all 60 of those exist; those give ADE (mean over the 60 steps of ‖p̂ − p‖), FDE (at step 60), the
//! minimum-horizon variants ADE/FDE@1 s, @3 s (first 10, 30 steps) and the miss rate
//! (FDE > 2 m). Predictions cut short by the scenario end or the agent leaving are *partial*:
//! their ADE over the steps that exist is reported separately and never mixed in. The
//! `near_ego` subset holds complete predictions of agents within 20 m of the ego when made.

use serde::{Deserialize, Serialize};

use crate::components::PREDICTION_STEPS;
use crate::record::RunLog;

/// FDE above which a prediction counts as a miss (m).
pub const MISS_THRESHOLD_M: f64 = 2.0;
/// Radius of the near-ego subset (m).
pub const NEAR_EGO_M: f64 = 20.0;

/// Mean errors over a set of predictions.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ErrorStats {
    /// Number of predictions.
    pub predictions: usize,
    /// Mean ADE (m).
    pub ade: Option<f64>,
    /// Mean FDE (m).
    pub fde: Option<f64>,
}

/// Closed-loop accuracy of one run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AccuracyMetrics {
    /// Predictor in the loop.
    pub predictor: String,
    /// Complete predictions.
    pub predictions: usize,
    /// Mean ADE over complete predictions (m; lower is better).
    pub ade: Option<f64>,
    /// Mean FDE over complete predictions (m).
    pub fde: Option<f64>,
    /// ADE / FDE over the first 1 s.
    pub ade_1s: Option<f64>,
    /// FDE at 1 s.
    pub fde_1s: Option<f64>,
    /// ADE over the first 3 s.
    pub ade_3s: Option<f64>,
    /// FDE at 3 s.
    pub fde_3s: Option<f64>,
    /// Share of complete predictions with FDE > 2 m.
    pub miss_rate: Option<f64>,
    /// Complete predictions of agents within 20 m of the ego.
    pub near_ego: ErrorStats,
    /// Predictions cut short (ADE over the available steps).
    pub partial: ErrorStats,
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// Displacement error of each step of `p` against the log, while the agent is in it.
fn errors_of(log: &RunLog, p: &crate::record::PredictionRecord) -> Vec<f64> {
    p.positions
        .iter()
        .enumerate()
        .map_while(|(k, q)| {
            log.state(p.tick + k as u64, p.id)
                .map(|s| s.position.distance(*q))
        })
        .collect()
}

/// Mean displacement error at each of the 60 prediction steps over the complete predictions
/// (m); empty when there are none.
pub fn error_by_step(log: &RunLog) -> Vec<f64> {
    let mut sum = vec![0.0; PREDICTION_STEPS];
    let mut n = 0usize;
    for e in log.predictions.iter().map(|p| errors_of(log, p)) {
        if e.len() == PREDICTION_STEPS {
            sum.iter_mut().zip(&e).for_each(|(s, e)| *s += e);
            n += 1;
        }
    }
    if n == 0 {
        return Vec::new();
    }
    sum.into_iter().map(|s| s / n as f64).collect()
}

/// Scores every recorded prediction.
pub fn compute(log: &RunLog) -> AccuracyMetrics {
    let ego = log.ego();
    let (mut ade, mut fde, mut a1, mut f1, mut a3, mut f3) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    let (mut near_a, mut near_f, mut part_a, mut part_f) = (vec![], vec![], vec![], vec![]);
    for p in &log.predictions {
        let errors = errors_of(log, p);
        if errors.is_empty() {
            continue;
        }
        let m = |n: usize| errors[..n].iter().sum::<f64>() / n as f64;
        if errors.len() < PREDICTION_STEPS {
            part_a.push(m(errors.len()));
            part_f.push(errors[errors.len() - 1]);
            continue;
        }
        ade.push(m(60));
        fde.push(errors[59]);
        a1.push(m(10));
        f1.push(errors[9]);
        a3.push(m(30));
        f3.push(errors[29]);
        let near = ego
            .and_then(|e| log.state(p.tick, e))
            .zip(log.state(p.tick, p.id))
            .is_some_and(|(e, s)| e.position.distance(s.position) <= NEAR_EGO_M);
        if near {
            near_a.push(m(60));
            near_f.push(errors[59]);
        }
    }
    AccuracyMetrics {
        predictor: log.predictor.clone(),
        predictions: ade.len(),
        miss_rate: (!fde.is_empty()).then(|| {
            fde.iter().filter(|f| **f > MISS_THRESHOLD_M).count() as f64 / fde.len() as f64
        }),
        ade: mean(&ade),
        fde: mean(&fde),
        ade_1s: mean(&a1),
        fde_1s: mean(&f1),
        ade_3s: mean(&a3),
        fde_3s: mean(&f3),
        near_ego: ErrorStats {
            predictions: near_a.len(),
            ade: mean(&near_a),
            fde: mean(&near_f),
        },
        partial: ErrorStats {
            predictions: part_a.len(),
            ade: mean(&part_a),
            fde: mean(&part_f),
        },
    }
}

#[cfg(test)]
mod tests {
    use glam::DVec2;

    use super::*;
    use crate::components::AgentId;
    use crate::metrics::test_logs::ego_and_pedestrian;
    use crate::record::PredictionRecord;

    #[test]
    fn perfect_complete_and_cut_short_predictions_are_kept_apart() {
        let mut log = ego_and_pedestrian(0.0, DVec2::new(5.0, 0.0), 100);
        // Standing pedestrian: predicting "stays put" is exact; made at tick 10, complete.
        log.predictions.push(PredictionRecord {
            tick: 10,
            id: AgentId(1),
            positions: vec![DVec2::new(5.0, 0.0); 60],
        });
        // Made at tick 80: only 19 future ticks exist; 1 m off everywhere.
        log.predictions.push(PredictionRecord {
            tick: 80,
            id: AgentId(1),
            positions: vec![DVec2::new(5.0, 1.0); 60],
        });
        let a = compute(&log);
        assert_eq!(a.predictions, 1);
        assert_eq!(a.ade, Some(0.0));
        assert_eq!(a.miss_rate, Some(0.0));
        assert_eq!(a.near_ego.predictions, 1);
        assert_eq!(a.partial.predictions, 1);
        assert!((a.partial.ade.expect("partial") - 1.0).abs() < 1e-12);
    }

    #[test]
    fn error_by_step_averages_complete_predictions_step_by_step() {
        let mut log = ego_and_pedestrian(0.0, DVec2::new(5.0, 0.0), 100);
        // Two complete predictions drifting 0.1 m and 0.3 m per step along y; one cut short.
        for (tick, rate) in [(5, 0.1), (10, 0.3), (80, 5.0)] {
            log.predictions.push(PredictionRecord {
                tick,
                id: AgentId(1),
                positions: (0..60).map(|k| DVec2::new(5.0, rate * k as f64)).collect(),
            });
        }
        let e = error_by_step(&log);
        assert_eq!(e.len(), 60);
        for (k, e) in e.iter().enumerate() {
            assert!((e - 0.2 * k as f64).abs() < 1e-9, "step {k}: {e}");
        }
        let ade = compute(&log).ade.expect("ade");
        assert!((ade - e.iter().sum::<f64>() / 60.0).abs() < 1e-9);
        log.predictions.clear();
        assert!(error_by_step(&log).is_empty());
    }
}

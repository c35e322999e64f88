//! Paired predictor comparison: the same scenario and seeds with each predictor in the loop and
//! the prediction-aware planner, accuracy and safety side by side, and deltas against `none`.

use std::sync::Arc;

use crossloop_predictor::fast::FastSnapshot;
use crossloop_predictor::features::Selection;
use crossloop_predictor::plugin::{
    CvmPredictor, OraclePredictor, PredictorPlugin, SnapshotPredictor, TrajectoryPredictor,
};
use crossloop_sim::metrics::SafetyMetrics;
use crossloop_sim::metrics::accuracy::AccuracyMetrics;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::format::{PlannerName, Scenario, ScenarioError};
use crate::runner::{RunOptions, RunOutput, planner_for, run_with};

/// A predictor to put in the loop.
#[derive(Clone)]
pub enum PredictorChoice {
    /// No prediction: the planner sees current positions only.
    None,
    /// Constant velocity.
    Cvm,
    /// Snapshot with these weights (distance selection), prepared once for every run.
    Snapshot(Arc<FastSnapshot>),
    /// The realised future of a first pass with the same seed and no prediction.
    Oracle,
}

impl PredictorChoice {
    /// Report name.
    pub fn name(&self) -> &'static str {
        match self {
            PredictorChoice::None => "none",
            PredictorChoice::Cvm => "cvm",
            PredictorChoice::Snapshot(_) => "snapshot",
            PredictorChoice::Oracle => "oracle",
        }
    }
}

/// One paired run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CompareRun {
    /// Predictor name.
    pub predictor: String,
    /// Seed.
    pub seed: u64,
    /// Closed-loop accuracy.
    pub accuracy: AccuracyMetrics,
    /// Safety, comfort and efficiency.
    pub safety: SafetyMetrics,
}

/// The comparison.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// Scenario name.
    pub scenario: String,
    /// Runs in (predictor, seed) order.
    pub runs: Vec<CompareRun>,
}

/// Runs one scenario with `choice` in the loop and the prediction-aware planner.
pub fn run_with_predictor(
    scenario: &Scenario,
    seed: u64,
    choice: &PredictorChoice,
) -> Result<RunOutput, ScenarioError> {
    run_predicting(scenario, seed, None, choice)
}

/// Like [`run_with_predictor`], with an optional duration override (s).
pub fn run_predicting(
    scenario: &Scenario,
    seed: u64,
    duration_s: Option<f64>,
    choice: &PredictorChoice,
) -> Result<RunOutput, ScenarioError> {
    let opts = RunOptions {
        seed: Some(seed),
        duration_s,
        planner: planner_for(scenario, PlannerName::Predictive),
    };
    if !matches!(choice, PredictorChoice::None) && (scenario.dt_s - 0.1).abs() > 1e-9 {
        return Err(ScenarioError::Invalid {
            path: scenario.source.clone(),
            line_col: None,
            field: "dt_s".into(),
            message: "predictors work at 10 Hz: dt_s must be 0.1".into(),
        });
    }
    let predictor: Option<Box<dyn TrajectoryPredictor>> = match choice {
        PredictorChoice::None => None,
        PredictorChoice::Cvm => Some(Box::new(CvmPredictor)),
        PredictorChoice::Snapshot(m) => Some(Box::new(SnapshotPredictor::with_engine(
            m.clone(),
            Selection::Distance,
        ))),
        PredictorChoice::Oracle => {
            let first = run_predicting(scenario, seed, duration_s, &PredictorChoice::None)?;
            Some(Box::new(OraclePredictor::from_log(&first.log)))
        }
    };
    run_with(scenario, &opts, |app| {
        if let Some(p) = predictor {
            app.add_plugins(PredictorPlugin::new(p));
        }
    })
}

/// Runs every (predictor, seed) pair on `jobs` threads; the result does not depend on `jobs`.
pub fn compare(
    scenario: &Scenario,
    choices: &[PredictorChoice],
    seeds: &[u64],
    jobs: usize,
) -> Result<Comparison, ScenarioError> {
    let pairs: Vec<(&PredictorChoice, u64)> = choices
        .iter()
        .flat_map(|c| seeds.iter().map(move |s| (c, *s)))
        .collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.max(1))
        .build()
        .map_err(|e| ScenarioError::Invalid {
            path: scenario.source.clone(),
            line_col: None,
            field: "jobs".into(),
            message: e.to_string(),
        })?;
    let runs: Result<Vec<CompareRun>, ScenarioError> = pool.install(|| {
        pairs
            .par_iter()
            .map(|(c, seed)| {
                let out = run_with_predictor(scenario, *seed, c)?;
                Ok(CompareRun {
                    predictor: c.name().into(),
                    seed: *seed,
                    accuracy: out.report.accuracy,
                    safety: out.report.safety,
                })
            })
            .collect()
    });
    Ok(Comparison {
        scenario: scenario.name.clone(),
        runs: runs?,
    })
}

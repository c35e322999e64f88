//! Open-loop evaluation on AV2 benchmark windows: ADE/FDE per sample and in summary, for
//! Snapshot or the constant-velocity model.

use burn::tensor::Device;
use glam::DVec2;
use serde::{Deserialize, Serialize};

use crate::error::PredictorError;
use crate::features::social::{keep_newest, social_matrix};
use crate::features::windows::WindowSample;
use crate::features::{MapVectors, Selection};
use crate::model::{Snapshot, SnapshotInput};
use crate::{cvm, decode};

/// Average and final displacement error (m) of `pred` against `truth` (same length).
pub fn ade_fde(pred: &[DVec2], truth: &[DVec2]) -> (f64, f64) {
    let n = pred.len().min(truth.len());
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let ade = pred
        .iter()
        .zip(truth)
        .map(|(p, t)| p.distance(*t))
        .sum::<f64>()
        / n as f64;
    (ade, pred[n - 1].distance(truth[n - 1]))
}

/// Which predictor to evaluate.
pub enum Predictor<'a> {
    /// Snapshot with loaded weights.
    Snapshot(&'a Snapshot, &'a Device),
    /// Constant velocity from the last two observations.
    Cvm,
}

/// Per-sample result.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SampleResult {
    /// Scenario id.
    pub scenario_id: String,
    /// Track id as in the parquet.
    pub track_id: String,
    /// First time step of the window.
    pub start_timestep: i64,
    /// Average displacement error (m).
    pub ade: f64,
    /// Final displacement error (m).
    pub fde: f64,
}

/// Means over samples.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Number of samples.
    pub samples: usize,
    /// Mean ADE (m).
    pub ade: f64,
    /// Mean FDE (m).
    pub fde: f64,
}

/// An evaluation run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    /// Means.
    pub summary: Summary,
    /// Per sample, in benchmark order.
    pub samples: Vec<SampleResult>,
}

/// Feature matrices of every sample (with only the newest `obs_steps` observations kept).
pub fn build_inputs(
    samples: &[WindowSample],
    map: &MapVectors,
    selection: Selection,
    obs_steps: usize,
) -> SnapshotInput {
    let mut input = SnapshotInput::default();
    for s in samples {
        let mut social = social_matrix(&s.frame, &s.focal, &s.neighbours, selection);
        keep_newest(&mut social, obs_steps);
        input.push(&social, &map.matrix(&s.frame));
    }
    input
}

/// Agent-frame predictions of every sample.
pub fn predict(
    predictor: &Predictor<'_>,
    samples: &[WindowSample],
    map: &MapVectors,
    selection: Selection,
    obs_steps: usize,
) -> Result<Vec<Vec<DVec2>>, PredictorError> {
    match predictor {
        Predictor::Cvm => Ok(samples
            .iter()
            .map(|s| {
                let o = &s.focal.observed;
                cvm::predict(
                    s.frame.to_agent(o[o.len() - 2]),
                    s.frame.to_agent(o[o.len() - 1]),
                )
            })
            .collect()),
        Predictor::Snapshot(model, device) => {
            let mut out = Vec::with_capacity(samples.len());
            for chunk in samples.chunks(128) {
                let raw = model.forward(&build_inputs(chunk, map, selection, obs_steps), device)?;
                out.extend((0..chunk.len()).map(|i| decode::positions(raw.sample(i))));
            }
            Ok(out)
        }
    }
}

/// Evaluates `predictor` on `samples`.
pub fn evaluate(
    scenario_id: &str,
    predictor: &Predictor<'_>,
    samples: &[WindowSample],
    map: &MapVectors,
    selection: Selection,
    obs_steps: usize,
) -> Result<EvalReport, PredictorError> {
    if !(2..=10).contains(&obs_steps) {
        return Err(PredictorError::Input(format!(
            "obs-steps must be 2…10, got {obs_steps}"
        )));
    }
    let preds = predict(predictor, samples, map, selection, obs_steps)?;
    let results: Vec<SampleResult> = samples
        .iter()
        .zip(&preds)
        .map(|(s, p)| {
            let truth: Vec<DVec2> = s
                .ground_truth
                .iter()
                .map(|g| s.frame.to_agent(*g))
                .collect();
            let (ade, fde) = ade_fde(p, &truth);
            SampleResult {
                scenario_id: scenario_id.to_string(),
                track_id: s.track_id.clone(),
                start_timestep: s.start_timestep,
                ade,
                fde,
            }
        })
        .collect();
    let n = results.len();
    let mean = |f: fn(&SampleResult) -> f64| {
        if n == 0 {
            f64::NAN
        } else {
            results.iter().map(f).sum::<f64>() / n as f64
        }
    };
    Ok(EvalReport {
        summary: Summary {
            samples: n,
            ade: mean(|r| r.ade),
            fde: mean(|r| r.fde),
        },
        samples: results,
    })
}

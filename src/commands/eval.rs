//! `crossloop eval av2`: open-loop ADE/FDE of Snapshot or CVM on AV2 benchmark windows.

use std::path::PathBuf;

use anyhow::Context;
use burn::tensor::Device;
use clap::{Args, Subcommand, ValueEnum};
use crossloop_predictor::eval::{Predictor, evaluate};
use crossloop_predictor::features::windows::{Mode, benchmark_samples};
use crossloop_predictor::features::{MapVectors, Selection};
use crossloop_predictor::train::dataset::{Dataset, MotionClass};
use crossloop_predictor::train::{Observed, validate_with};
use crossloop_sim::map::av2;
use crossloop_sim::tracks;

use crate::output::{Outputs, print, write_output};

/// Eval subcommands.
#[derive(Subcommand, Debug)]
pub enum EvalCommand {
    /// Evaluate on an AV2 scenario parquet and its map.
    Av2(Av2Args),
    /// Snapshot and constant velocity on the windows of a dataset file (`crossloop dataset`).
    Windows(WindowsArgs),
}

/// Arguments of `eval windows`.
#[derive(Args, Debug)]
pub struct WindowsArgs {
    /// Dataset file.
    #[arg(long)]
    pub data: PathBuf,
    /// Weights (`.pth` or burnpack); default: `CROSSLOOP_WEIGHTS`, else the embedded weights.
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Output JSON.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Every window's errors as JSON lines (index in the file, motion class, ADE and FDE of
    /// Snapshot and of constant velocity).
    #[arg(long)]
    pub per_window: Option<PathBuf>,
    /// Observed steps Snapshot sees (2…10; older ones zeroed, as in stage-2 training); constant
    /// velocity uses the newest two at any length.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u8).range(2..=10))]
    pub observed: u8,
}

fn windows(a: WindowsArgs) -> anyhow::Result<()> {
    let mut outputs = Outputs::reading([a.data.as_path()].into_iter().chain(a.weights.as_deref()));
    for out in a.out.iter().chain(&a.per_window) {
        outputs.claim(out)?;
    }
    let mut data = Dataset::open(&a.data)?;
    let (model, id) = super::model::load_weights(a.weights.as_deref())?;
    let mut lines = Vec::new();
    let observed = Observed::Newest(usize::from(a.observed));
    let v = validate_with(&model, &mut data, observed, |e| {
        if a.per_window.is_some() {
            lines.push(e);
        }
    })?;
    if let Some(path) = &a.per_window {
        let mut text = String::new();
        for e in &lines {
            text += &serde_json::to_string(e).context("serialising")?;
            text.push('\n');
        }
        write_output(path, text.as_bytes())?;
    }
    let mut text = format!(
        "{} windows of {}, {} observed steps\n  snapshot  ADE {:.4} m  FDE {:.4} m   weights: {id}\n  cvm       ADE {:.4} m  FDE {:.4} m\n",
        v.windows,
        a.data.display(),
        a.observed,
        v.ade,
        v.fde,
        v.cvm_ade,
        v.cvm_fde
    );
    let mut by_motion = serde_json::Map::new();
    for (class, s) in MotionClass::ALL.iter().zip(v.by_motion) {
        text += &format!(
            "  {:<9} {:>6} windows: snapshot ADE {:.4} m, cvm ADE {:.4} m\n",
            class.name(),
            s.windows,
            s.ade,
            s.cvm_ade
        );
        by_motion.insert(
            class.name().into(),
            serde_json::json!({"windows": s.windows, "snapshot_ade": s.ade, "cvm_ade": s.cvm_ade}),
        );
    }
    if let Some(out) = &a.out {
        let json = serde_json::json!({
            "data": a.data.display().to_string(),
            "windows": v.windows,
            "observed_steps": a.observed,
            "weights": id,
            "snapshot": {"ade": v.ade, "fde": v.fde},
            "cvm": {"ade": v.cvm_ade, "fde": v.cvm_fde},
            "by_motion": by_motion,
        });
        write_output(
            out,
            &serde_json::to_vec_pretty(&json).context("serialising")?,
        )?;
    }
    print(&text)
}

/// Predictor to evaluate.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum PredictorName {
    /// Snapshot.
    Snapshot,
    /// Constant velocity.
    Cvm,
}

/// Neighbour ordering.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum SelectionArg {
    /// Nearest first.
    Distance,
    /// Highest collision risk first.
    Risk,
}

/// Feature mode.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum ModeArg {
    /// The official preprocessing (uses some future positions; for parity).
    Official,
    /// Observed data only.
    Causal,
}

impl From<ModeArg> for Mode {
    fn from(m: ModeArg) -> Self {
        match m {
            ModeArg::Official => Mode::Official,
            ModeArg::Causal => Mode::Causal,
        }
    }
}

impl From<SelectionArg> for Selection {
    fn from(s: SelectionArg) -> Self {
        match s {
            SelectionArg::Distance => Selection::Distance,
            SelectionArg::Risk => Selection::Risk,
        }
    }
}

/// Arguments of `eval av2`.
#[derive(Args, Debug)]
pub struct Av2Args {
    /// `scenario_*.parquet`.
    #[arg(long)]
    pub scenario: PathBuf,
    /// `log_map_archive_*.json`.
    #[arg(long)]
    pub map: PathBuf,
    /// Weights (`.pth` or burnpack); default: `CROSSLOOP_WEIGHTS`, else the embedded weights.
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Predictor.
    #[arg(long, value_enum, default_value = "snapshot")]
    pub predictor: PredictorName,
    /// Neighbour ordering.
    #[arg(long, value_enum, default_value = "distance")]
    pub selection: SelectionArg,
    /// Feature mode.
    #[arg(long, value_enum, default_value = "official")]
    pub mode: ModeArg,
    /// Keep only the newest K observations (2…10).
    #[arg(long, default_value_t = 10)]
    pub obs_steps: usize,
    /// Also evaluate K = 2…10 (the observation-length robustness curve).
    #[arg(long)]
    pub robustness: bool,
    /// Output JSON.
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs the command.
pub fn run(cmd: EvalCommand) -> anyhow::Result<()> {
    let a = match cmd {
        EvalCommand::Av2(a) => a,
        EvalCommand::Windows(w) => return windows(w),
    };
    anyhow::ensure!((2..=10).contains(&a.obs_steps), "--obs-steps must be 2…10");
    Outputs::reading(
        [a.scenario.as_path(), a.map.as_path()]
            .into_iter()
            .chain(a.weights.as_deref()),
    )
    .claim(&a.out)?;
    let log = tracks::av2::load(&a.scenario)?;
    anyhow::ensure!(
        log.steps().is_some(),
        "{}: holds no tracks (no rows): nothing to score",
        a.scenario.display()
    );
    let road = av2::load(&a.map)?;
    tracks::av2::check_map(&a.scenario, &log, &a.map, &road)?;
    let map = MapVectors::from_map(&road);
    let mode = Mode::from(a.mode);
    let selection = Selection::from(a.selection);
    let samples = benchmark_samples(&log, mode);
    anyhow::ensure!(
        !samples.is_empty(),
        "{}: no pedestrian track covers a whole 70-step (7 s) window: nothing to score",
        a.scenario.display()
    );
    let device = Device::flex();
    let model;
    let mut weights_id = None;
    let predictor = match a.predictor {
        PredictorName::Cvm => Predictor::Cvm,
        PredictorName::Snapshot => {
            let (m, id) = super::model::load_weights(a.weights.as_deref())?;
            if selection == Selection::Risk && a.weights.is_none() {
                crate::output::note(
                    "the weights were trained with distance ordering; --selection risk wants weights trained for it (the official snapshot_risk.pth)",
                );
            }
            model = m;
            weights_id = Some(id);
            Predictor::Snapshot(&model, &device)
        }
    };
    let report = evaluate(
        &log.scenario_id,
        &predictor,
        &samples,
        &map,
        selection,
        a.obs_steps,
    )?;
    let mut text = format!(
        "{} samples  ADE {:.4} m  FDE {:.4} m  ({:?}, {:?}, {:?}, k = {})\n",
        report.summary.samples,
        report.summary.ade,
        report.summary.fde,
        a.predictor,
        selection,
        mode,
        a.obs_steps
    );
    if let Some(id) = &weights_id {
        text += &format!("weights: {id}\n");
    }
    let mut json = serde_json::to_value(&report)?;
    if let Some(id) = &weights_id {
        json["weights"] = serde_json::to_value(id)?;
    }
    if a.robustness {
        let mut curve = Vec::new();
        for k in 2..=10 {
            let r = evaluate(&log.scenario_id, &predictor, &samples, &map, selection, k)?;
            text += &format!(
                "  k = {k:>2}  ADE {:.4} m  FDE {:.4} m\n",
                r.summary.ade, r.summary.fde
            );
            curve.push(
                serde_json::json!({"obs_steps": k, "ade": r.summary.ade, "fde": r.summary.fde}),
            );
        }
        json["robustness"] = serde_json::Value::Array(curve);
    }
    write_output(
        &a.out,
        &serde_json::to_vec_pretty(&json).context("serialising")?,
    )?;
    print(&text)
}

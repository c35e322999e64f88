//! `crossloop train`: trains Snapshot on dataset files with the paper's schedule, with
//! checkpoints, `--resume`, a progress bar, an epoch CSV and a loss plot.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use crossloop_predictor::train::dataset::Dataset;
use crossloop_predictor::train::{BEST_FILE, CSV_FILE, EpochRecord, TrainConfig, Trainer};
use plotters::style::RGBColor;

use crate::output::{Outputs, print, write_output};

/// The loss plot, in the checkpoint directory.
const PLOT_FILE: &str = "loss.svg";

/// Arguments of `train`.
#[derive(Args, Debug)]
pub struct TrainArgs {
    /// Training windows (`crossloop dataset …`).
    #[arg(long)]
    pub data: PathBuf,
    /// Validation windows (held out: another seed or range of variants, or other logs).
    #[arg(long)]
    pub val: PathBuf,
    /// Checkpoint directory: weights, optimizer, state, `best.bpk`, `epochs.csv`, `loss.svg`.
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// Continue the run saved in `--checkpoint` (its schedule and learning rate, unless the
    /// epochs or `--lr` are given).
    #[arg(long)]
    pub resume: bool,
    /// Start a fresh run from these weights (`.pth` or burnpack) instead of the seed's: fine-tuning.
    #[arg(long, conflicts_with = "resume")]
    pub init: Option<PathBuf>,
    /// Also write the best weights (burnpack) here at the end.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Stage-1 epochs (all observations).
    #[arg(long)]
    pub stage1_epochs: Option<usize>,
    /// Stage-2 epochs (each batch split across observation lengths 2…10).
    #[arg(long)]
    pub stage2_epochs: Option<usize>,
    /// Windows per batch.
    #[arg(long, default_value_t = 64)]
    pub batch_size: usize,
    /// Initial learning rate (Adam; default 1e-4); with `--resume`, the rate to go on at.
    #[arg(long)]
    pub lr: Option<f64>,
    /// L2 weight decay.
    #[arg(long, default_value_t = 5e-4)]
    pub weight_decay: f64,
    /// Epochs without a better validation ADE before the learning rate × 0.2.
    #[arg(long, default_value_t = 3)]
    pub patience: usize,
    /// Gaussian noise on observed positions (standard deviation, m).
    #[arg(long, default_value_t = 0.0)]
    pub noise: f64,
    /// Draw each window's noise σ uniformly from [0, --noise] (perception from perfect to that).
    #[arg(long)]
    pub noise_uniform: bool,
    /// Seed of the initial weights, batch order and noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// At most this many batches per epoch (a short run).
    #[arg(long)]
    pub max_batches: Option<usize>,
    /// Threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// Runs the command.
pub fn run(a: TrainArgs) -> anyhow::Result<()> {
    if let Some(t) = a.threads {
        super::compare::check_workers("--threads", t)?;
    }
    let mut outputs = Outputs::reading(
        [a.data.as_path(), a.val.as_path()]
            .into_iter()
            .chain(a.init.as_deref()),
    );
    if let Some(out) = &a.out {
        outputs.claim(out)?;
    }
    let mut train = Dataset::open(&a.data)?;
    let mut val = Dataset::open(&a.val)?;
    anyhow::ensure!(!train.is_empty(), "{}: holds no windows", a.data.display());
    anyhow::ensure!(!val.is_empty(), "{}: holds no windows", a.val.display());
    anyhow::ensure!(
        train.header().mode == val.header().mode
            && train.header().selection == val.header().selection,
        "{} and {} were made with different feature modes or neighbour orderings",
        a.data.display(),
        a.val.display()
    );
    let mut trainer = if a.resume {
        let mut t = Trainer::resume(&a.checkpoint)?;
        let c = t.state().config.clone();
        t.set_epochs(
            a.stage1_epochs.unwrap_or(c.stage1_epochs),
            a.stage2_epochs.unwrap_or(c.stage2_epochs),
        )?;
        if let Some(lr) = a.lr {
            t.set_learning_rate(lr)?;
        }
        t
    } else {
        anyhow::ensure!(
            !a.checkpoint.join("state.json").exists(),
            "{}: holds a training run already; add --resume to continue it, or choose another --checkpoint",
            a.checkpoint.display()
        );
        let d = TrainConfig::default();
        let config = TrainConfig {
            stage1_epochs: a.stage1_epochs.unwrap_or(d.stage1_epochs),
            stage2_epochs: a.stage2_epochs.unwrap_or(d.stage2_epochs),
            batch_size: a.batch_size,
            learning_rate: a.lr.unwrap_or(d.learning_rate),
            weight_decay: a.weight_decay,
            patience: a.patience,
            lr_factor: d.lr_factor,
            noise_std_m: a.noise,
            noise_uniform: a.noise_uniform,
            seed: a.seed,
            max_batches: a.max_batches,
        };
        match &a.init {
            Some(init) => Trainer::new_from(config, init)?,
            None => Trainer::new(config)?,
        }
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.threads.unwrap_or(0))
        .build()
        .context("thread pool")?;
    print(&format!(
        "training on {} windows of {}, validating on {} of {}; checkpoints in {}\n",
        train.len(),
        a.data.display(),
        val.len(),
        a.val.display(),
        a.checkpoint.display()
    ))?;
    let total = trainer.state().config.epochs();
    while !trainer.finished() {
        let epoch = trainer.state().epochs_done + 1;
        let bar = indicatif::ProgressBar::new(0).with_style(
            indicatif::ProgressStyle::with_template(
                "epoch {prefix} {bar:30} {pos}/{len} batches, loss {msg} m, {per_sec}, ETA {eta}",
            )
            .context("progress style")?,
        );
        bar.set_prefix(format!("{epoch}/{total}"));
        let record = pool.install(|| {
            trainer.epoch(&mut train, &mut val, &mut |p| {
                bar.set_length(p.batches as u64);
                bar.set_position(p.batch as u64);
                bar.set_message(format!("{:.4}", p.loss));
            })
        })?;
        bar.finish_and_clear();
        let best = trainer.state().best_epoch == Some(record.epoch);
        trainer.save_checkpoint(&a.checkpoint, best)?;
        plot(&a.checkpoint.join(PLOT_FILE), &trainer.state().history)?;
        print(&epoch_line(&record, total, best))?;
    }
    let best = a.checkpoint.join(BEST_FILE);
    if let Some(out) = &a.out {
        let bytes =
            std::fs::read(&best).with_context(|| format!("{}: cannot read", best.display()))?;
        write_output(out, &bytes)?;
    }
    let s = trainer.state();
    print(&format!(
        "best {} {:.4} m at epoch {} → {}{}; table {}, plot {}\n",
        if s.config.stage2_epochs > 0 && s.epochs_done > s.config.stage1_epochs {
            "short-history validation ADE (stage 2)"
        } else {
            "validation ADE"
        },
        s.best_val_ade.unwrap_or(f64::NAN),
        s.best_epoch.unwrap_or(0),
        best.display(),
        a.out
            .as_ref()
            .map(|o| format!(" (copied to {})", o.display()))
            .unwrap_or_default(),
        a.checkpoint.join(CSV_FILE).display(),
        a.checkpoint.join(PLOT_FILE).display()
    ))
}

fn epoch_line(r: &EpochRecord, total: usize, best: bool) -> String {
    format!(
        "epoch {}/{} stage {}  lr {:.1e}  loss {:.4}  val ADE {:.4} FDE {:.4}{}  (CVM {:.4} / {:.4})  {:.0} windows/s{}\n",
        r.epoch,
        total,
        r.stage,
        r.learning_rate,
        r.train_loss,
        r.val_ade,
        r.val_fde,
        r.val_ade_short
            .map(|v| format!("  short histories ADE {v:.4}"))
            .unwrap_or_default(),
        r.cvm_ade,
        r.cvm_fde,
        r.windows as f64 / r.train_s.max(1e-9),
        if best { "  best" } else { "" }
    )
}

/// A plotted line: its label, colour and value per epoch.
type Series = (&'static str, RGBColor, fn(&EpochRecord) -> f64);

/// Training loss, validation ADE and the CVM's validation ADE per epoch, as SVG.
fn plot(path: &Path, history: &[EpochRecord]) -> anyhow::Result<()> {
    use super::chart::{Line, lines};
    let series: [Series; 3] = [
        ("training loss (ADE)", RGBColor(0, 0, 255), |r| r.train_loss),
        ("validation ADE", RGBColor(255, 0, 0), |r| r.val_ade),
        ("CVM validation ADE", RGBColor(120, 120, 120), |r| r.cvm_ade),
    ];
    let svg = lines(
        "Snapshot training",
        "epoch",
        "m",
        &series.map(|(label, colour, f)| Line {
            label: label.into(),
            colour,
            points: history
                .iter()
                .map(|r| (r.epoch as f64, Some(f(r)).filter(|v| v.is_finite())))
                .collect(),
        }),
    )?;
    write_output(path, svg.as_bytes())
}

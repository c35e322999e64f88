//! `crossloop dataset sim|av2`: training windows (10 observed + 60 future steps, the official
//! feature layout) from simulated traffic or AV2 logs, in one dataset file.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Args, Subcommand};
use crossloop_predictor::features::MapVectors;
use crossloop_predictor::features::windows::benchmark_samples;
use crossloop_predictor::train::dataset::{
    Dataset, DatasetHeader, DatasetWriter, Window, WindowStats,
};
use crossloop_scenarios::dataset;
use crossloop_sim::limits::MAX_DURATION_S;
use crossloop_sim::map::av2;
use crossloop_sim::tracks;
use rayon::prelude::*;

use super::eval::{ModeArg, SelectionArg};
use crate::output::{Outputs, note, print};

/// Dataset subcommands.
#[derive(Subcommand, Debug)]
pub enum DatasetCommand {
    /// Windows from seeded, procedurally drawn scenario variants on the built-in maps.
    Sim(SimArgs),
    /// Windows from AV2 scenario parquet files and their maps.
    Av2(Av2Args),
    /// Windows from runs of scenario files (each variant with each of its seeds).
    Runs(RunsArgs),
    /// One dataset of the windows of several (same feature mode and neighbour ordering), in order.
    Merge(MergeArgs),
}

/// Arguments of `dataset merge`.
#[derive(Args, Debug)]
pub struct MergeArgs {
    /// Dataset files, in the order their windows are written.
    #[arg(required = true, num_args = 2..)]
    pub paths: Vec<PathBuf>,
    /// Output dataset file.
    #[arg(long)]
    pub out: PathBuf,
}

/// Arguments of `dataset runs`.
#[derive(Args, Debug)]
pub struct RunsArgs {
    /// Scenario files, folders or `builtin:NAME`.
    #[arg(required = true)]
    pub paths: Vec<PathBuf>,
    /// Seeds (`A..B` or a comma list) instead of each file's.
    #[arg(long)]
    pub seeds: Option<String>,
    /// The model of the pedestrians walking waypoints (default: each file's `pedestrian_model`).
    #[arg(long, value_parser = ["legs", "headed"])]
    pub pedestrian_model: Option<String>,
    /// Parallel runs.
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Features and output.
    #[command(flatten)]
    pub features: FeatureArgs,
}

/// Feature options shared by both sources.
#[derive(Args, Debug)]
pub struct FeatureArgs {
    /// Feature mode.
    #[arg(long, value_enum, default_value = "causal")]
    pub mode: ModeArg,
    /// Neighbour ordering.
    #[arg(long, value_enum, default_value = "distance")]
    pub selection: SelectionArg,
    /// Output dataset file (`.windows` by convention).
    #[arg(long)]
    pub out: PathBuf,
}

/// Arguments of `dataset sim`.
#[derive(Args, Debug)]
pub struct SimArgs {
    /// Scenario variants to draw and run.
    #[arg(long, default_value_t = 200)]
    pub scenarios: u64,
    /// Index of the first variant (a held-out set: another range of the same generator).
    #[arg(long, default_value_t = 0)]
    pub first: u64,
    /// Generator seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Length of each run (s).
    #[arg(long, default_value_t = 40.0)]
    pub duration: f64,
    /// Parallel runs (default: all cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// The model of the simulated pedestrians (docs/realism.md).
    #[arg(long, value_enum, default_value = "headed")]
    pub pedestrian_model: PedestrianModelArg,
    /// Features and output.
    #[command(flatten)]
    pub features: FeatureArgs,
}

/// Arguments of `dataset av2`.
#[derive(Args, Debug)]
pub struct Av2Args {
    /// `scenario_*.parquet` files, or folders searched for them (each with its map beside it).
    #[arg(long = "scenario", required = true, num_args = 1..)]
    pub scenarios: Vec<PathBuf>,
    /// The map of a single `--scenario` file (default: the `log_map_archive_*.json` beside it).
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// Features and output.
    #[command(flatten)]
    pub features: FeatureArgs,
}

/// Runs the command.
pub fn run(cmd: DatasetCommand) -> anyhow::Result<()> {
    match cmd {
        DatasetCommand::Sim(a) => sim(a),
        DatasetCommand::Av2(a) => from_av2(a),
        DatasetCommand::Runs(a) => from_runs(a),
        DatasetCommand::Merge(a) => merge(a),
    }
}

fn merge(a: MergeArgs) -> anyhow::Result<()> {
    Outputs::reading(a.paths.iter().map(PathBuf::as_path)).claim(&a.out)?;
    let mut inputs = a
        .paths
        .iter()
        .map(|p| Dataset::open(p))
        .collect::<Result<Vec<_>, _>>()?;
    let first = inputs[0].header().clone();
    if let Some(other) = inputs
        .iter()
        .find(|d| (d.header().mode, d.header().selection) != (first.mode, first.selection))
    {
        anyhow::bail!(
            "{} and {} were made with different feature modes or neighbour orderings",
            inputs[0].path().display(),
            other.path().display()
        );
    }
    let source = format!(
        "crossloop dataset merge of: {}",
        inputs
            .iter()
            .map(|d| format!("{} [{}]", d.path().display(), d.header().source))
            .collect::<Vec<_>>()
            .join("; ")
    );
    let mut writer = DatasetWriter::create(
        &a.out,
        &DatasetHeader {
            source,
            ..first.clone()
        },
    )?;
    let mut all = Vec::new();
    for d in &mut inputs {
        for i in 0..d.len() {
            let w = d.get(i)?;
            writer.push(&w)?;
            all.push(w.future);
        }
    }
    finish(writer, &a.out, &WindowStats::of_futures(&all))
}

/// The pedestrian model of `dataset sim`.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum PedestrianModelArg {
    /// Straight legs at constant speed.
    Legs,
    /// The headed walker fitted to AV2 pedestrians.
    Headed,
}

impl From<PedestrianModelArg> for crossloop_scenarios::format::PedestrianModelName {
    fn from(m: PedestrianModelArg) -> Self {
        match m {
            PedestrianModelArg::Legs => Self::Legs,
            PedestrianModelArg::Headed => Self::Headed,
        }
    }
}

fn header(f: &FeatureArgs, source: String) -> DatasetHeader {
    DatasetHeader {
        mode: f.mode.into(),
        selection: f.selection.into(),
        source,
    }
}

fn finish(writer: DatasetWriter, out: &Path, stats: &WindowStats) -> anyhow::Result<()> {
    let n = writer.finish()?;
    print(&format!(
        "wrote {n} windows to {}\n{stats}\n",
        out.display()
    ))
}

fn sim(a: SimArgs) -> anyhow::Result<()> {
    anyhow::ensure!(a.scenarios > 0, "--scenarios must be at least 1");
    anyhow::ensure!(
        a.duration.is_finite() && (7.0..=MAX_DURATION_S).contains(&a.duration),
        "--duration {:?}: must be 7…{MAX_DURATION_S} s (at least one 70-step window)",
        a.duration
    );
    if let Some(j) = a.jobs {
        super::compare::check_jobs(j)?;
    }
    Outputs::reading([]).claim(&a.features.out)?;
    let f = &a.features;
    let source = format!(
        "crossloop dataset sim --seed {} --first {} --scenarios {} --duration {}{}",
        a.seed,
        a.first,
        a.scenarios,
        a.duration,
        match a.pedestrian_model {
            PedestrianModelArg::Legs => "",
            PedestrianModelArg::Headed => " --pedestrian-model headed",
        }
    );
    let mut writer = DatasetWriter::create(&f.out, &header(f, source))?;
    let bar = indicatif::ProgressBar::new(a.scenarios).with_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} variants, {elapsed} elapsed, ETA {eta}",
        )
        .context("progress style")?,
    );
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.jobs.unwrap_or(0))
        .build()
        .context("thread pool")?;
    let (mode, selection) = (f.mode.into(), f.selection.into());
    let mut all = Vec::new();
    let mut failed = Vec::new();
    // Chunks keep memory bounded and the file in variant order whatever the thread count.
    let indices: Vec<u64> = (a.first..a.first + a.scenarios).collect();
    for chunk in indices.chunks(64) {
        let runs: Vec<(u64, Result<Vec<Window>, String>)> = pool.install(|| {
            chunk
                .par_iter()
                .map(|&i| {
                    let r = dataset::variant_windows_drawn(
                        a.seed,
                        i,
                        a.duration,
                        mode,
                        selection,
                        a.pedestrian_model.into(),
                    )
                    .map_err(|e| e.to_string());
                    bar.inc(1);
                    (i, r)
                })
                .collect()
        });
        for (i, r) in runs {
            match r {
                Ok(ws) => {
                    for w in &ws {
                        writer.push(w)?;
                    }
                    all.extend(ws.into_iter().map(|w| w.future));
                }
                Err(e) => failed.push((i, e)),
            }
        }
    }
    bar.finish_and_clear();
    if let Some((i, e)) = failed.first() {
        note(&format!(
            "{} of {} variants did not run and gave no windows (variant {i}: {e})",
            failed.len(),
            a.scenarios
        ));
    }
    let stats = WindowStats::of_futures(&all);
    finish(writer, &f.out, &stats)
}

fn from_runs(a: RunsArgs) -> anyhow::Result<()> {
    let plan = super::batch::prepare_plain_runs(
        &a.paths,
        a.seeds.clone(),
        a.jobs,
        a.features.out.clone(),
        a.pedestrian_model.clone(),
    )?;
    let f = &a.features;
    let source = format!(
        "crossloop dataset runs {} ({} runs)",
        a.paths
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(" "),
        plan.jobs.len()
    );
    let mut writer = DatasetWriter::create(&f.out, &header(f, source))?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.jobs)
        .build()
        .context("thread pool")?;
    let (mode, selection) = (f.mode.into(), f.selection.into());
    let runs: Vec<anyhow::Result<Vec<Window>>> = pool.install(|| {
        plan.jobs
            .par_iter()
            .map(|job| {
                dataset::variant_windows(&job.scenario, job.seed, mode, selection)
                    .with_context(|| format!("{} (seed {})", job.id(), job.seed))
            })
            .collect()
    });
    let mut all = Vec::new();
    for r in runs {
        for w in r? {
            writer.push(&w)?;
            all.push(w.future);
        }
    }
    finish(writer, &f.out, &WindowStats::of_futures(&all))
}

/// AV2 scenario files: each path that is a file, and every `scenario_*.parquet` below each
/// folder (sorted); an error when there is none.
pub fn scenario_files(paths: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for p in paths {
        if p.is_dir() {
            collect_parquet(p, &mut files)?;
        } else {
            files.push(p.clone());
        }
    }
    anyhow::ensure!(
        !files.is_empty(),
        "no scenario_*.parquet found in the given folders"
    );
    Ok(files)
}

fn from_av2(a: Av2Args) -> anyhow::Result<()> {
    let files = scenario_files(&a.scenarios)?;
    anyhow::ensure!(
        a.map.is_none() || files.len() == 1,
        "--map names the map of one --scenario file; with several, each map is found beside its parquet"
    );
    Outputs::reading(files.iter().map(PathBuf::as_path).chain(a.map.as_deref()))
        .claim(&a.features.out)?;
    let f = &a.features;
    let source = format!(
        "crossloop dataset av2 over {} ({} file{})",
        files
            .first()
            .map(|p| p.display().to_string())
            .unwrap_or_default(),
        files.len(),
        if files.len() == 1 { "" } else { "s" }
    );
    let mut writer = DatasetWriter::create(&f.out, &header(f, source))?;
    let mut all = Vec::new();
    for parquet in &files {
        let map_path = match &a.map {
            Some(m) => m.clone(),
            None => crossloop_scenarios::replay::map_beside(parquet)?,
        };
        let log = tracks::av2::load(parquet)?;
        let road = av2::load(&map_path)?;
        tracks::av2::check_map(parquet, &log, &map_path, &road)?;
        let vectors = MapVectors::from_map(&road);
        for s in benchmark_samples(&log, f.mode.into()) {
            let w = Window::from_sample(&s, &vectors, f.selection.into());
            writer.push(&w)?;
            all.push(w.future);
        }
    }
    let stats = WindowStats::of_futures(&all);
    finish(writer, &f.out, &stats)
}

fn collect_parquet(dir: &Path, out: &mut Vec<PathBuf>) -> anyhow::Result<()> {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("{}: cannot read the folder", dir.display()))?
        .map(|e| e.map(|e| e.path()))
        .collect::<Result<_, _>>()
        .with_context(|| format!("{}: cannot read the folder", dir.display()))?;
    entries.sort();
    for p in entries {
        if p.is_dir() {
            collect_parquet(&p, out)?;
        } else if crossloop_scenarios::replay::is_av2_scenario(&p) {
            out.push(p);
        }
    }
    Ok(())
}

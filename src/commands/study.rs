//! `crossloop study`: a value-of-prediction study — every variant of scenario files run with each
//! predictor on the same seeds, with paired differences, bootstrap intervals and the share of
//! the none → oracle gap each predictor closes. Without a subcommand, crossloop runs a reduced
//! study over the built-in prediction library.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use crossloop_scenarios::batch::{self, BatchRecord};
use crossloop_scenarios::study::{self, StudyRun, markdown, plot};
use rayon::prelude::*;

use super::batch::BatchArgs;
use crate::output::{print, write_output};

/// Arguments of `crossloop study`.
#[derive(Args, Debug)]
pub struct StudyArgs {
    /// Scenario files, folders or `builtin:NAME` (default: `builtin:prediction`, the prediction
    /// library).
    pub paths: Vec<PathBuf>,
    /// Predictors, comma-separated (none, cvm, snapshot, oracle); `none` is the baseline.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "none,cvm,snapshot,oracle"
    )]
    pub predictors: Vec<String>,
    /// Seeds (`A..B` or a comma list), the same for every predictor.
    #[arg(long, default_value = "1..30")]
    pub seeds: String,
    /// Parallel runs.
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// JSON with the statistics and every run.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Markdown report.
    #[arg(long)]
    pub md: Option<PathBuf>,
    /// Sweep `KEY=VALUES` in every file (as `batch --sweep`).
    #[arg(long = "sweep")]
    pub sweeps: Vec<String>,
    /// Ego perception in every file (as `batch --perception`).
    #[arg(long)]
    pub perception: Option<String>,
    /// Replayed-log options (as `batch`).
    #[command(flatten)]
    pub replay: super::ReplayArgs,
    /// Snapshot weights (default: `CROSSLOOP_WEIGHTS`, else the embedded weights).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Also measure the planning-aware prediction error (each run is made twice).
    #[arg(long)]
    pub planning_aware: bool,
    /// The planner of every run (baseline, predictive, cruise, a registered name,
    /// `exec:PROGRAM ARGS…`); default each file's, else predictive.
    #[arg(long)]
    pub planner: Option<String>,
    /// Seconds an external predictor or planner (`exec:…`) may take for one answer.
    #[arg(long, default_value_t = crossloop_sim::peer::DEFAULT_TIMEOUT_S)]
    pub peer_timeout: f64,
}

/// The study's records in job order; ego speeds from the variants.
fn run_jobs(a: &StudyArgs) -> anyhow::Result<study::Study> {
    let paths = if a.paths.is_empty() {
        vec![PathBuf::from("builtin:prediction")]
    } else {
        a.paths.clone()
    };
    anyhow::ensure!(
        a.predictors.iter().any(|p| p == "none"),
        "--predictors must include none, the baseline every difference is taken against"
    );
    let plan = super::batch::prepare(&BatchArgs {
        paths,
        predictors: Some(a.predictors.clone()),
        seeds: Some(a.seeds.clone()),
        jobs: a.jobs,
        shard: None,
        out: a.out.clone().unwrap_or_default(),
        // Claimed like a JUnit file: never one of the inputs.
        junit: a.md.clone(),
        sweeps: a.sweeps.clone(),
        perception: a.perception.clone(),
        replay: a.replay.clone(),
        resume: false,
        weights: a.weights.clone(),
        planner: a.planner.clone(),
        peer_timeout: a.peer_timeout,
    })?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.jobs)
        .build()
        .context("thread pool")?;
    let bar = indicatif::ProgressBar::new(plan.jobs.len() as u64).with_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} runs, {elapsed} elapsed, ETA {eta}",
        )
        .context("progress style")?,
    );
    let runs: anyhow::Result<Vec<StudyRun>> = pool.install(|| {
        plan.jobs
            .par_iter()
            .map(|job| {
                let choice = plan
                    .choices
                    .get(&job.predictor)
                    .context("predictor prepared")?;
                let record: BatchRecord = batch::run_job_with(
                    job,
                    plan.total,
                    choice,
                    a.planning_aware,
                    plan.planner.as_ref(),
                );
                bar.inc(1);
                Ok(StudyRun {
                    ego_speed_kmh: job.scenario.ego.as_ref().map(|e| e.speed_kmh),
                    record,
                })
            })
            .collect()
    });
    bar.finish_and_clear();
    let runs = runs?;
    if a.planning_aware
        && runs.iter().all(|r| r.record.planning_aware.is_none())
        && runs.iter().any(|r| r.record.error.is_none())
    {
        crate::output::note(
            "the planner offers no planning probe (Planner::probe): the planning-aware error is not measured",
        );
    }
    let seeds = super::compare::parse_seeds(&a.seeds)?;
    Ok(study::analyse(runs, &a.predictors, &seeds))
}

/// The command line that reproduces a study.
fn command_line(a: &StudyArgs) -> String {
    let mut c = String::from("crossloop study");
    for p in &a.paths {
        c += &format!(" {}", p.display());
    }
    c += &format!(
        " --predictors {} --seeds {}",
        a.predictors.join(","),
        a.seeds
    );
    for s in &a.sweeps {
        c += &format!(" --sweep \"{s}\"");
    }
    if let Some(p) = &a.perception {
        c += &format!(" --perception {p}");
    }
    if a.planning_aware {
        c += " --planning-aware";
    }
    if let Some(p) = &a.planner {
        c += &format!(" --planner \"{p}\"");
    }
    c
}

/// Writes the plots beside the Markdown report (`STEM_FAMILY.svg`, `STEM_ade.svg`); their titles
/// and file names relative to the report.
fn write_plots(s: &study::Study, md: &Path) -> anyhow::Result<Vec<(String, String)>> {
    let stem = md
        .file_stem()
        .map_or_else(|| "study".into(), |x| x.to_string_lossy().into_owned());
    let dir = md.parent().unwrap_or(Path::new(""));
    let mut plots = Vec::new();
    let mut put = |title: String, name: String, svg: Option<String>| -> anyhow::Result<()> {
        if let Some(svg) = svg {
            write_output(&dir.join(&name), svg.as_bytes())?;
            plots.push((title, name));
        }
        Ok(())
    };
    for f in &s.families {
        let metric = markdown::plot_metric(f);
        if let Some(m) = study::METRICS.iter().find(|m| m.name == metric) {
            put(
                format!("{}: {metric} by ego speed", f.family),
                format!("{stem}_{}.svg", f.family),
                plot::metric_vs_speed(s, &f.family, m),
            )?;
        }
    }
    put(
        "closed-loop ADE vs largest deceleration".into(),
        format!("{stem}_ade.svg"),
        plot::ade_vs_safety(s, "max decel m/s²"),
    )?;
    Ok(plots)
}

/// Runs `crossloop study`.
pub fn run(a: StudyArgs) -> anyhow::Result<()> {
    let s = run_jobs(&a)?;
    if let Some(out) = &a.out {
        write_output(out, &serde_json::to_vec_pretty(&s)?)?;
    }
    if let Some(md) = &a.md {
        let plots = write_plots(&s, md)?;
        write_output(
            md,
            markdown::report(&s, &command_line(&a), &plots).as_bytes(),
        )?;
    }
    print(&markdown::value_table(&s))
}

/// The main job on built-in defaults: a reduced study over the prediction library (seeds 1…4),
/// cvm, snapshot (`CROSSLOOP_WEIGHTS`, else the embedded weights) and oracle against none, with
/// the command of the full study underneath.
pub fn default_suite() -> anyhow::Result<()> {
    let a = StudyArgs {
        paths: Vec::new(),
        predictors: ["none", "cvm", "snapshot", "oracle"]
            .into_iter()
            .map(String::from)
            .collect(),
        seeds: "1..4".into(),
        jobs: std::thread::available_parallelism()
            .map_or(1, |n| n.get().min(crossloop_sim::limits::MAX_JOBS)),
        out: None,
        md: None,
        sweeps: Vec::new(),
        perception: None,
        replay: super::ReplayArgs::default(),
        weights: None,
        planning_aware: false,
        planner: None,
        peer_timeout: crossloop_sim::peer::DEFAULT_TIMEOUT_S,
    };
    run(a)?;
    print(
        "\nThe full study (30 seeds, JSON and a Markdown report):\n  crossloop study --seeds 1..30 --jobs 2 --planning-aware --out study.json --md study.md\n",
    )
}

//! `crossloop batch` and `crossloop merge`: every variant of every scenario file with pass/fail,
//! streamed to JSON lines as runs finish, JUnit, shards, and the merge of shard outputs.
//! Exit status: 0 every run passed, 1 an assertion failed or a run could not finish, 2 bad input
//! (nothing run).

use std::collections::{BTreeMap, BTreeSet};
use std::fs::OpenOptions;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Mutex;

use anyhow::Context;
use clap::Args;
use crossloop_scenarios::batch::{self, BatchRecord, Job};
use crossloop_scenarios::compare::PredictorChoice;
use crossloop_scenarios::{PlannerChoice, Scenario};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;

use crate::output::{Outputs, print, write_output};

/// Arguments of `crossloop batch`.
#[derive(Args, Debug)]
pub struct BatchArgs {
    /// Scenario files, folders (every `*.toml` below, sorted) or `builtin:NAME`.
    #[arg(required = true)]
    pub paths: Vec<PathBuf>,
    /// Predictors, comma-separated (none, cvm, snapshot, oracle, a registered name,
    /// `exec:PROGRAM ARGS…`); default each file's `ego.predictor` (none when absent).
    #[arg(long, value_delimiter = ',')]
    pub predictors: Option<Vec<String>>,
    /// The planner of every run (baseline, predictive, cruise, a registered name,
    /// `exec:PROGRAM ARGS…`); default each file's, else predictive.
    #[arg(long)]
    pub planner: Option<String>,
    /// Seconds an external predictor or planner (`exec:…`) may take for one answer.
    #[arg(long, default_value_t = crossloop_sim::peer::DEFAULT_TIMEOUT_S)]
    pub peer_timeout: f64,
    /// Seeds (`A..B` or a comma list) instead of each file's `seed` / `seeds`.
    #[arg(long)]
    pub seeds: Option<String>,
    /// Parallel runs.
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Run only shard I of N (0-based, `I/N`): the jobs whose index is I modulo N.
    #[arg(long)]
    pub shard: Option<String>,
    /// JSON lines, one record per run, written as runs finish.
    #[arg(long)]
    pub out: PathBuf,
    /// JUnit XML.
    #[arg(long)]
    pub junit: Option<PathBuf>,
    /// Sweep `KEY=VALUES` in every file, replacing that axis of the file's own sweep
    /// (e.g. `"ego.speed_kmh=10..60 step 5"` or `"pedestrian.0.start.impact_pct=[25, 75]"`).
    #[arg(long = "sweep")]
    pub sweeps: Vec<String>,
    /// Ego perception in every file: perfect, realistic, or KEY=VALUE,… over the file's
    /// [perception] (e.g. noise_m=0.2); sweep its keys with `--sweep perception.noise_m=…`.
    #[arg(long)]
    pub perception: Option<String>,
    /// Replayed-log options (for the AV2 logs and `[replay]` files among the paths).
    #[command(flatten)]
    pub replay: super::ReplayArgs,
    /// Keep the runs already in `--out` and run only the rest.
    #[arg(long)]
    pub resume: bool,
    /// Snapshot weights (default: `CROSSLOOP_WEIGHTS`, else the embedded weights).
    #[arg(long)]
    pub weights: Option<PathBuf>,
}

/// Arguments of `crossloop merge`.
#[derive(Args, Debug)]
pub struct MergeArgs {
    /// Shard outputs (JSON lines of `crossloop batch --shard`).
    #[arg(required = true)]
    pub shards: Vec<PathBuf>,
    /// The merged JSON lines: what one unsharded run writes.
    #[arg(long)]
    pub out: PathBuf,
    /// JUnit XML of the merged batch.
    #[arg(long)]
    pub junit: Option<PathBuf>,
}

/// Parses `I/N` with I < N.
fn parse_shard(s: &str) -> anyhow::Result<(usize, usize)> {
    let bad = || anyhow::anyhow!("--shard {s}: give I/N with 0 ≤ I < N (0-based), e.g. 0/3");
    let (i, n) = s.split_once('/').ok_or_else(bad)?;
    let (i, n): (usize, usize) = (
        i.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    anyhow::ensure!(n > 0 && i < n, bad());
    Ok((i, n))
}

/// `KEY=VALUES`: a TOML list, or a range text such as `10..60 step 5`.
fn sweep_override(s: &str) -> anyhow::Result<(String, toml::Value)> {
    let (key, values) = s.split_once('=').with_context(|| {
        format!("--sweep {s}: give KEY=VALUES, e.g. \"ego.speed_kmh=10..60 step 5\"")
    })?;
    let value = crossloop_scenarios::format::sweep::parse_value(values)
        .filter(toml::Value::is_array)
        .unwrap_or_else(|| toml::Value::String(values.trim().to_string()));
    Ok((key.trim().to_string(), value))
}

/// Everything checked before the first run.
pub struct Prepared {
    /// The jobs to run.
    pub jobs: Vec<Job>,
    /// Jobs in the whole batch.
    pub total: usize,
    /// The predictors, prepared once.
    pub choices: BTreeMap<String, PredictorChoice>,
    /// The planner replacing the files' own (`--planner`).
    pub planner: Option<PlannerChoice>,
    kept: Vec<BatchRecord>,
}

/// Every job of `paths` run plainly: no predictor, the files' own planners, `seeds` (default
/// each file's) and `pedestrian_model` (default each file's); `out` claimed as the output (an
/// empty path: none).
pub fn prepare_plain_runs(
    paths: &[PathBuf],
    seeds: Option<String>,
    jobs: usize,
    out: PathBuf,
    pedestrian_model: Option<String>,
) -> anyhow::Result<Prepared> {
    prepare(&BatchArgs {
        paths: paths.to_vec(),
        predictors: Some(vec!["none".into()]),
        planner: None,
        peer_timeout: crossloop_sim::peer::DEFAULT_TIMEOUT_S,
        seeds,
        jobs,
        shard: None,
        out,
        junit: None,
        sweeps: Vec::new(),
        perception: None,
        replay: super::ReplayArgs {
            pedestrian_model,
            ..Default::default()
        },
        resume: false,
        weights: None,
    })
}

/// Loads, expands and checks every job; claims the outputs (an empty `out` path: none).
pub fn prepare(a: &BatchArgs) -> anyhow::Result<Prepared> {
    super::compare::check_jobs(a.jobs)?;
    let shard = a.shard.as_deref().map(parse_shard).transpose()?;
    let seeds = a
        .seeds
        .as_deref()
        .map(super::compare::parse_seeds)
        .transpose()?;
    let predictors = a.predictors.clone();
    let planner = super::planner_choice(a.planner.as_deref(), a.peer_timeout)?;
    let files = batch::collect_files(&a.paths)?;
    anyhow::ensure!(
        !files.is_empty(),
        "no scenario files (*.toml) under the given paths"
    );
    let overrides = a
        .sweeps
        .iter()
        .map(|s| sweep_override(s))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let mut loaded: Vec<(String, Scenario)> = Vec::with_capacity(files.len());
    for f in files {
        let mut s = super::load_scenario(&f, None, a.perception.as_deref(), &a.replay, false)?;
        for (key, value) in &overrides {
            s.sweep
                .get_or_insert_with(toml::Table::new)
                .insert(key.clone(), value.clone());
        }
        loaded.push((f, s));
    }
    let mut outputs = Outputs::reading(
        loaded
            .iter()
            .flat_map(|(_, s)| super::inputs_of(s, a.weights.as_deref()))
            .collect::<Vec<_>>()
            .iter()
            .map(PathBuf::as_path),
    );
    if !a.out.as_os_str().is_empty() {
        outputs.claim(&a.out)?;
    }
    if let Some(j) = &a.junit {
        outputs.claim(j)?;
    }
    let all = batch::plan(&loaded, predictors.as_deref(), seeds.as_deref())?;
    let total = all.len();
    let mut maps: BTreeMap<PathBuf, crossloop_sim::map::RoadMap> = BTreeMap::new();
    for job in &all {
        let s = &job.scenario;
        let key = crossloop_scenarios::runner::map_path(s);
        if !maps.contains_key(&key) {
            maps.insert(key.clone(), crossloop_scenarios::runner::load_map(s)?);
        }
        if let Some(map) = maps.get(&key) {
            match crossloop_scenarios::runner::preflight(s, map, job.seed) {
                // A log left out by --min-pedestrians: its record says so.
                Ok(()) | Err(crossloop_scenarios::ScenarioError::Skipped { .. }) => {}
                Err(e) => return Err(e.into()),
            }
        }
    }
    let names: BTreeSet<String> = all.iter().map(|j| j.predictor.clone()).collect();
    let name_list: Vec<String> = names.iter().cloned().collect();
    let choices: BTreeMap<String, PredictorChoice> = names
        .into_iter()
        .zip(super::compare::choices_with(
            &name_list,
            a.weights.clone(),
            a.peer_timeout,
        )?)
        .collect();
    let mut jobs: Vec<Job> = all
        .into_iter()
        .filter(|j| shard.is_none_or(|(i, n)| j.index % n == i))
        .collect();
    let mut kept = Vec::new();
    if a.resume && a.out.exists() {
        let text =
            crossloop_sim::limits::read_text(&a.out, crossloop_sim::limits::MAX_MAP_FILE_BYTES)?;
        let old = batch::from_jsonl(&text, &a.out).map_err(anyhow::Error::msg)?;
        let wanted: BTreeMap<usize, String> = jobs.iter().map(|j| (j.index, j.id())).collect();
        let mut done = BTreeSet::new();
        for (n, r) in old.into_iter().enumerate() {
            anyhow::ensure!(
                r.total == total && wanted.get(&r.index) == Some(&r.id),
                "{}: record {} (job {} of {}, `{}`) is not a job of this batch{}; --resume \
                 continues only the batch that wrote the file (choose another --out, or drop \
                 --resume to replace it)",
                a.out.display(),
                n + 1,
                r.index,
                r.total,
                r.id,
                shard.map_or(String::new(), |(i, k)| format!(" (shard {i}/{k})"))
            );
            if done.insert(r.index) {
                kept.push(r);
            }
        }
        jobs.retain(|j| !done.contains(&j.index));
    }
    Ok(Prepared {
        jobs,
        total,
        choices,
        planner,
        kept,
    })
}

/// Writes the final outputs and the summary; the exit status from the records.
fn finish(records: &[BatchRecord], out: &Path, junit: Option<&Path>) -> anyhow::Result<ExitCode> {
    write_output(out, batch::to_jsonl(records)?.as_bytes())?;
    if let Some(j) = junit {
        write_output(j, batch::junit(records).as_bytes())?;
    }
    print(&batch::summary(records))?;
    let failed = records.iter().filter(|r| !r.passed).count();
    if failed > 0 {
        crate::output::note(&format!("{failed} of {} runs failed", records.len()));
        return Ok(ExitCode::from(1));
    }
    Ok(ExitCode::SUCCESS)
}

fn run_all(a: &BatchArgs, p: Prepared) -> anyhow::Result<ExitCode> {
    let stream = Mutex::new(
        OpenOptions::new()
            .create(true)
            .write(true)
            .truncate(true)
            .open(&a.out)
            .with_context(|| format!("{}: cannot write", a.out.display()))?,
    );
    {
        let mut f = stream.lock().map_err(|_| anyhow::anyhow!("output lock"))?;
        f.write_all(batch::to_jsonl(&p.kept)?.as_bytes())?;
        f.flush()?;
    }
    let bar = ProgressBar::new(p.jobs.len() as u64).with_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} runs, {elapsed} elapsed, ETA {eta}")
            .context("progress style")?,
    );
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.jobs)
        .build()
        .context("thread pool")?;
    let fresh: anyhow::Result<Vec<BatchRecord>> = pool.install(|| {
        p.jobs
            .par_iter()
            .map(|job| {
                let choice = p
                    .choices
                    .get(&job.predictor)
                    .context("predictor prepared")?;
                let record = batch::run_job_with(job, p.total, choice, false, p.planner.as_ref());
                let line = serde_json::to_string(&record)? + "\n";
                let mut f = stream.lock().map_err(|_| anyhow::anyhow!("output lock"))?;
                f.write_all(line.as_bytes())
                    .and_then(|()| f.flush())
                    .with_context(|| format!("{}: write failed", a.out.display()))?;
                bar.inc(1);
                Ok(record)
            })
            .collect()
    });
    bar.finish_and_clear();
    let mut records = p.kept;
    records.extend(fresh?);
    records.sort_by_key(|r| r.index);
    finish(&records, &a.out, a.junit.as_deref())
}

/// Runs `crossloop batch`.
pub fn run(a: BatchArgs) -> ExitCode {
    let prepared = match prepare(&a) {
        Ok(p) => p,
        Err(e) => return crate::fail(&e, 2),
    };
    run_all(&a, prepared).unwrap_or_else(|e| crate::fail(&e, 1))
}

/// Runs `crossloop merge`.
pub fn merge(a: MergeArgs) -> ExitCode {
    let read = || -> anyhow::Result<Vec<BatchRecord>> {
        let mut outputs = Outputs::reading(a.shards.iter().map(PathBuf::as_path));
        outputs.claim(&a.out)?;
        if let Some(j) = &a.junit {
            outputs.claim(j)?;
        }
        let mut all = Vec::new();
        for s in &a.shards {
            let text =
                crossloop_sim::limits::read_text(s, crossloop_sim::limits::MAX_MAP_FILE_BYTES)?;
            all.extend(batch::from_jsonl(&text, s).map_err(anyhow::Error::msg)?);
        }
        anyhow::ensure!(
            !all.is_empty(),
            "{}: no records in the shard outputs; nothing to merge",
            a.shards
                .iter()
                .map(|s| s.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
        batch::merge(all).map_err(anyhow::Error::msg)
    };
    match read() {
        Ok(records) => {
            finish(&records, &a.out, a.junit.as_deref()).unwrap_or_else(|e| crate::fail(&e, 1))
        }
        Err(e) => crate::fail(&e, 2),
    }
}

//! `crossloop compare`: paired runs with several predictors over several seeds, side by side.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use clap::Args;
use crossloop_predictor::external::DEFAULT_TIMEOUT_S;
use crossloop_predictor::fast::FastSnapshot;
use crossloop_scenarios::compare::{PredictorChoice, compare_recorded, table};
use crossloop_sim::limits::{MAX_JOBS, MAX_SEEDS};
use crossloop_sim::peer::PeerSpec;

use crate::output::{Outputs, print, write_output};

/// Arguments of `crossloop compare`.
#[derive(Args, Debug)]
pub struct CompareArgs {
    /// Scenario file or `builtin:NAME`; default the built-in crossing demo.
    pub scenario: Option<String>,
    /// Predictors, comma-separated: none, cvm, snapshot, oracle, a registered name,
    /// `exec:PROGRAM ARGS…` (a predictor in another process: docs/protocol.md).
    #[arg(long, value_delimiter = ',', default_value = "none,cvm,snapshot")]
    pub predictors: Vec<String>,
    /// Seeds: `A..B` (inclusive) or a comma list.
    #[arg(long, default_value = "1..5")]
    pub seeds: String,
    /// Parallel runs.
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Snapshot weights (default: `CROSSLOOP_WEIGHTS`, else the embedded weights).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Output JSON.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write every run as MCAP for Foxglove / Lichtblick here, each under `/PREDICTOR/seedN`.
    #[arg(long)]
    pub mcap: Option<PathBuf>,
    /// Also keep every run's report with its predictions and planned profiles in the output
    /// (for `crossloop replay` and `crossloop plot`).
    #[arg(long, value_enum)]
    pub record: Option<super::Record>,
    /// Ego perception: perfect, realistic, or KEY=VALUE,… over the scenario's [perception]
    /// (e.g. noise_m=0.2,start_latency_s=0.3).
    #[arg(long)]
    pub perception: Option<String>,
    /// The planner of every run: baseline, predictive, cruise, a registered name, or
    /// `exec:PROGRAM ARGS…` (a planner in another process: docs/protocol.md); default the
    /// scenario's, else predictive.
    #[arg(long)]
    pub planner: Option<String>,
    /// Seconds an external predictor or planner (`exec:…`) may take for one answer.
    #[arg(long, default_value_t = DEFAULT_TIMEOUT_S)]
    pub peer_timeout: f64,
    /// The AV2 map of a scenario parquet (default: the `log_map_archive_*.json` beside it).
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// Replayed-log options.
    #[command(flatten)]
    pub replay: super::ReplayArgs,
}

/// Parses `A..B` (inclusive) or `a,b,c`; at most [`MAX_SEEDS`] seeds.
pub fn parse_seeds(s: &str) -> anyhow::Result<Vec<u64>> {
    let seed = |x: &str| {
        x.trim()
            .parse::<u64>()
            .with_context(|| format!("--seeds: `{}` is not a seed (0…{})", x.trim(), u64::MAX))
    };
    let seeds: Vec<u64> = if let Some((a, b)) = s.split_once("..") {
        let (a, b) = (seed(a)?, seed(b)?);
        anyhow::ensure!(a <= b, "--seeds {s}: empty range");
        anyhow::ensure!(
            b - a < MAX_SEEDS,
            "--seeds {s}: {} seeds is over the limit of {MAX_SEEDS}",
            u128::from(b - a) + 1
        );
        (a..=b).collect()
    } else {
        let list: Vec<&str> = s.split(',').collect();
        anyhow::ensure!(
            list.len() as u64 <= MAX_SEEDS,
            "--seeds: {} seeds is over the limit of {MAX_SEEDS}",
            list.len()
        );
        list.into_iter().map(seed).collect::<anyhow::Result<_>>()?
    };
    Ok(seeds)
}

/// Checks `--jobs`: 1…[`MAX_JOBS`].
pub fn check_jobs(jobs: usize) -> anyhow::Result<()> {
    check_workers("--jobs", jobs)
}

/// Checks a count of worker threads given with `flag`: 1…[`MAX_JOBS`].
pub fn check_workers(flag: &str, n: usize) -> anyhow::Result<()> {
    anyhow::ensure!(
        (1..=MAX_JOBS).contains(&n),
        "{flag} {n}: must be 1…{MAX_JOBS}"
    );
    Ok(())
}

/// Checks `--peer-timeout`: 0.01…3600 s.
pub fn check_peer_timeout(peer_timeout_s: f64) -> anyhow::Result<()> {
    anyhow::ensure!(
        peer_timeout_s.is_finite() && (0.01..=3600.0).contains(&peer_timeout_s),
        "--peer-timeout must be in [0.01, 3600] s"
    );
    Ok(())
}

/// Resolves predictor names, loading Snapshot weights once.
pub fn choices(names: &[String], weights: Option<PathBuf>) -> anyhow::Result<Vec<PredictorChoice>> {
    choices_with(names, weights, DEFAULT_TIMEOUT_S)
}

/// Like [`choices`]; an external predictor (`exec:…`) may take `peer_timeout_s` per answer.
pub fn choices_with(
    names: &[String],
    weights: Option<PathBuf>,
    peer_timeout_s: f64,
) -> anyhow::Result<Vec<PredictorChoice>> {
    check_peer_timeout(peer_timeout_s)?;
    let mut engine: Option<Arc<FastSnapshot>> = None;
    names
        .iter()
        .map(|n| {
            Ok(match n.as_str() {
                "none" => PredictorChoice::None,
                "cvm" => PredictorChoice::Cvm,
                "oracle" => PredictorChoice::Oracle,
                "snapshot" => {
                    if engine.is_none() {
                        let (model, id) = super::model::load_weights(weights.as_deref())?;
                        crate::output::note(&format!("snapshot weights: {id}"));
                        engine = Some(Arc::new(FastSnapshot::from_model(&model).with_id(id)));
                    }
                    PredictorChoice::Snapshot(engine.clone().context("Snapshot engine")?)
                }
                other if other.starts_with("exec:") => PredictorChoice::External(Arc::new(
                    PeerSpec::parse(other, Duration::from_secs_f64(peer_timeout_s))
                        .map_err(anyhow::Error::msg)?,
                )),
                other => match super::registry().find_predictor(other) {
                    Some(choice) => choice,
                    None => {
                        let known: Vec<&str> = ["none", "cvm", "snapshot", "oracle"]
                            .into_iter()
                            .chain(super::registry().predictor_names())
                            .collect();
                        anyhow::bail!(
                            "unknown predictor `{other}` (known: {}, exec:PROGRAM ARGS…)",
                            known.join(", ")
                        )
                    }
                },
            })
        })
        .collect()
}

/// Runs the command.
pub fn run(a: CompareArgs) -> anyhow::Result<()> {
    let scenario = super::load_scenario(
        a.scenario.as_deref().unwrap_or("builtin:crossing_demo"),
        a.map.as_deref(),
        a.perception.as_deref(),
        &a.replay,
        true,
    )?
    .overridden()?;
    let seeds = parse_seeds(&a.seeds)?;
    check_jobs(a.jobs)?;
    let mut outputs = Outputs::reading(
        super::inputs_of(&scenario, a.weights.as_deref())
            .iter()
            .map(PathBuf::as_path),
    );
    for out in a.out.iter().chain(&a.mcap) {
        outputs.claim(out)?;
    }
    let record = a.record == Some(super::Record::Predictions);
    let planner = super::planner_choice(a.planner.as_deref(), a.peer_timeout)?;
    let mut cmp = compare_recorded(
        &scenario,
        &choices_with(&a.predictors, a.weights, a.peer_timeout)?,
        &seeds,
        a.jobs,
        planner.as_ref(),
        record || a.mcap.is_some(),
    )?;
    if let Some(path) = &a.mcap {
        let map = crossloop_scenarios::runner::load_map(&scenario)?;
        let runs: Vec<super::foxglove::McapRun> = cmp
            .runs
            .iter()
            .filter_map(|r| {
                Some(super::foxglove::McapRun {
                    prefix: super::foxglove::run_prefix(&r.predictor, r.seed),
                    report: r.report.as_deref()?,
                })
            })
            .collect();
        super::foxglove::write(path, &map, &runs)?;
        if !record {
            for r in &mut cmp.runs {
                r.report = None;
            }
        }
    }
    if let Some(out) = a.out {
        write_output(&out, &serde_json::to_vec_pretty(&cmp)?)?;
    }
    print(&table(&cmp))
}

//! `crossloop compare`: paired runs with several predictors over several seeds, side by side.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Context;
use burn::tensor::Device;
use clap::Args;
use crossloop_predictor::Snapshot;
use crossloop_predictor::fast::FastSnapshot;
use crossloop_scenarios::compare::{Comparison, PredictorChoice, compare};
use crossloop_scenarios::library;
use crossloop_sim::limits::{MAX_JOBS, MAX_SEEDS};

use crate::output::{Outputs, print, write_output};

/// Arguments of `crossloop compare`.
#[derive(Args, Debug)]
pub struct CompareArgs {
    /// Scenario file or `builtin:NAME`; default the built-in crossing demo.
    pub scenario: Option<String>,
    /// Predictors, comma-separated: none, cvm, snapshot, oracle.
    #[arg(long, value_delimiter = ',', default_value = "none,cvm,snapshot")]
    pub predictors: Vec<String>,
    /// Seeds: `A..B` (inclusive) or a comma list.
    #[arg(long, default_value = "1..5")]
    pub seeds: String,
    /// Parallel runs.
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Snapshot weights (default: the official main weights next to the checkout).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Output JSON.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Ego perception: perfect, realistic, or KEY=VALUE,… over the scenario's [perception]
    /// (e.g. noise_m=0.2,start_latency_s=0.3).
    #[arg(long)]
    pub perception: Option<String>,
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
    anyhow::ensure!(
        (1..=MAX_JOBS).contains(&jobs),
        "--jobs {jobs}: must be 1…{MAX_JOBS}"
    );
    Ok(())
}

/// Resolves predictor names, loading Snapshot weights once.
pub fn choices(names: &[String], weights: Option<PathBuf>) -> anyhow::Result<Vec<PredictorChoice>> {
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
                        let w = super::model::resolve_weights(weights.clone(), false)?;
                        let model = Snapshot::load(&w, &Device::flex())?;
                        engine = Some(Arc::new(FastSnapshot::from_model(&model)));
                    }
                    PredictorChoice::Snapshot(engine.clone().context("Snapshot engine")?)
                }
                other => anyhow::bail!(
                    "unknown predictor `{other}` (known: none, cvm, snapshot, oracle)"
                ),
            })
        })
        .collect()
}

/// Runs the command.
pub fn run(a: CompareArgs) -> anyhow::Result<()> {
    let scenario = super::with_perception(
        library::resolve(a.scenario.as_deref().unwrap_or("builtin:crossing_demo"))?,
        a.perception.as_deref(),
    )?
    .overridden()?;
    let seeds = parse_seeds(&a.seeds)?;
    check_jobs(a.jobs)?;
    let mut outputs = Outputs::reading(
        super::inputs_of(&scenario, a.weights.as_deref())
            .iter()
            .map(PathBuf::as_path),
    );
    if let Some(out) = &a.out {
        outputs.claim(out)?;
    }
    let cmp = compare(
        &scenario,
        &choices(&a.predictors, a.weights)?,
        &seeds,
        a.jobs,
    )?;
    if let Some(out) = a.out {
        write_output(&out, &serde_json::to_vec_pretty(&cmp)?)?;
    }
    print(&table(&cmp))
}

fn mean(v: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let xs: Vec<f64> = v.flatten().collect();
    (!xs.is_empty()).then(|| xs.iter().sum::<f64>() / xs.len() as f64)
}

fn cell(v: Option<f64>) -> String {
    v.map_or_else(|| "—".into(), |v| format!("{v:.3}"))
}

/// Side-by-side means per predictor, with paired deltas against `none`.
pub fn table(cmp: &Comparison) -> String {
    let mut names: Vec<&str> = Vec::new();
    for r in &cmp.runs {
        if !names.contains(&r.predictor.as_str()) {
            names.push(&r.predictor);
        }
    }
    type Col = (
        &'static str,
        fn(&crossloop_scenarios::compare::CompareRun) -> Option<f64>,
    );
    let cols: [Col; 12] = [
        ("ADE m", |r| r.accuracy.ade),
        ("FDE m", |r| r.accuracy.fde),
        ("miss", |r| r.accuracy.miss_rate),
        ("coll", |r| Some(r.safety.ego_collisions as f64)),
        ("impact m/s", |r| {
            Some(r.safety.impact_speed_mps.unwrap_or(0.0))
        }),
        ("min dist m", |r| r.safety.min_distance_m),
        ("min TTC s", |r| r.safety.min_ttc_s),
        ("TET s", |r| Some(r.safety.tet_s)),
        ("PET s", |r| r.safety.pet_s),
        ("yield viol", |r| Some(r.safety.yield_violations as f64)),
        ("max decel", |r| Some(r.safety.max_decel_mps2)),
        ("goal s", |r| r.safety.time_to_goal_s),
    ];
    let mut t = String::new();
    let _ = write!(t, "{:<10}", "predictor");
    for (h, _) in &cols {
        let _ = write!(t, " {h:>10}");
    }
    t.push('\n');
    let base: Vec<_> = cmp.runs.iter().filter(|r| r.predictor == "none").collect();
    for n in &names {
        let runs: Vec<_> = cmp.runs.iter().filter(|r| r.predictor == *n).collect();
        let _ = write!(t, "{n:<10}");
        for (_, f) in &cols {
            let _ = write!(t, " {:>10}", cell(mean(runs.iter().map(|r| f(r)))));
        }
        t.push('\n');
        if *n != "none" && !base.is_empty() {
            let _ = write!(t, "{:<10}", "  Δ none");
            for (_, f) in &cols {
                let d = mean(runs.iter().map(|r| {
                    let b = base.iter().find(|b| b.seed == r.seed)?;
                    Some(f(r)? - f(b)?)
                }));
                let _ = write!(
                    t,
                    " {:>10}",
                    d.map_or_else(|| "—".into(), |v| format!("{v:+.3}"))
                );
            }
            t.push('\n');
        }
    }
    t
}

//! `crossloop realism`: how like logged pedestrians a behaviour model moves, scored on rollouts
//! seeded from AV2 logs beside constant velocity (the floor) and the logged oracle (the
//! ceiling). docs/realism.md gives the features, bins and weights.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::Args;
use crossloop_sim::agents::walker::WalkerParams;
use crossloop_sim::map::av2;
use crossloop_sim::map::road_edge::RoadEdges;
use crossloop_sim::realism::features::Feature;
use crossloop_sim::realism::rollout::Model;
use crossloop_sim::realism::windows::{self, Frames, Window};
use crossloop_sim::realism::{self, Summary, WindowScore};
use crossloop_sim::tracks;
use crossloop_sim::tracks::av2::TrackLog;
use rayon::prelude::*;
use serde_json::json;

use crate::output::{Outputs, print, write_output};

mod population;

/// Arguments of `crossloop realism`.
#[derive(Args, Debug)]
pub struct RealismArgs {
    /// AV2 `scenario_*.parquet` files or folders of them, each with its `log_map_archive_*.json`
    /// beside it.
    #[arg(required = true)]
    pub logs: Vec<PathBuf>,
    /// The behaviour model scored beside constant velocity and the oracle: headed, legs, cvm,
    /// oracle.
    #[arg(long, default_value = "headed")]
    pub model: String,
    /// The headed walker's parameter file (`crossloop fit --out FILE`; default the fitted
    /// parameters built in).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Seed of the rollouts.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Rollouts per window.
    #[arg(long, default_value_t = 32)]
    pub rollouts: usize,
    /// Parallel windows.
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// The JSON report (`crossloop plot` draws its histograms).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Population realism instead of log-seeded rollouts: scenario files, folders or
    /// `builtin:NAME` (comma-separated or repeated) run under the headed and the legs model, every
    /// step of their pedestrians pooled and scored against the logs' pooled pedestrians.
    #[arg(long, value_delimiter = ',')]
    pub scenarios: Vec<PathBuf>,
    /// Population realism: seeds of the runs (`A..B` or a comma list; default each file's).
    #[arg(long)]
    pub seeds: Option<String>,
}

/// Most rollouts per window.
const MAX_ROLLOUTS: usize = 1024;

/// One log's windows with what scoring them needs.
struct Log {
    path: PathBuf,
    frames: Frames,
    edges: RoadEdges,
    windows: Vec<Window>,
}

fn load(paths: &[PathBuf], a: &RealismArgs) -> anyhow::Result<(Model, Vec<Log>)> {
    let params = match &a.params {
        Some(p) => crossloop_scenarios::walker_params::load(p)?,
        None => WalkerParams::default(),
    };
    let model = Model::parse(&a.model, params).with_context(|| {
        format!(
            "--model {}: give one of {}",
            a.model,
            Model::NAMES.join(", ")
        )
    })?;
    anyhow::ensure!(
        (1..=MAX_ROLLOUTS).contains(&a.rollouts),
        "--rollouts {}: must be 1…{MAX_ROLLOUTS}",
        a.rollouts
    );
    super::compare::check_jobs(a.jobs)?;
    let files = super::dataset::scenario_files(paths)?;
    let mut outputs = Outputs::reading(
        files
            .iter()
            .map(PathBuf::as_path)
            .chain(a.params.as_deref()),
    );
    if let Some(out) = &a.out {
        outputs.claim(out)?;
    }
    let logs: Vec<Log> = read_logs(&files)?
        .into_iter()
        .map(|(path, log, edges)| Log {
            windows: windows::windows(&log),
            frames: Frames::of(&log),
            edges,
            path,
        })
        .collect();
    let total: usize = logs.iter().map(|l| l.windows.len()).sum();
    anyhow::ensure!(
        total > 0,
        "{}: no pedestrian has {} logged steps of history and {} of future at a start step (every {} steps): nothing to score",
        logs.iter()
            .map(|l| l.path.display().to_string())
            .collect::<Vec<_>>()
            .join(", "),
        windows::HISTORY_STEPS,
        windows::FUTURE_STEPS,
        windows::START_EVERY_STEPS
    );
    Ok((model, logs))
}

/// Every AV2 scenario parquet of `files` with its map's road edges (the map beside it, checked
/// to belong to the log).
fn read_logs(files: &[PathBuf]) -> anyhow::Result<Vec<(PathBuf, TrackLog, RoadEdges)>> {
    files
        .iter()
        .map(|f| {
            let log = tracks::av2::load(f)?;
            let map_path = crossloop_scenarios::replay::map_beside(f)?;
            let map = av2::load(&map_path)?;
            tracks::av2::check_map(f, &log, &map_path, &map)?;
            Ok((f.clone(), log, RoadEdges::of(&map)))
        })
        .collect()
}

/// The seed of window `k` of log `i`: `seed` mixed with both (SplitMix64), so every window draws
/// its own rollouts whatever the thread count.
fn window_seed(seed: u64, i: usize, k: usize) -> u64 {
    let mut z = seed ^ ((i as u64) << 32 | k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Every window of every log scored under `model`.
fn score(model: Model, logs: &[Log], rollouts: usize, seed: u64) -> Vec<WindowScore> {
    logs.iter()
        .enumerate()
        .flat_map(|(i, l)| l.windows.iter().enumerate().map(move |(k, w)| (i, k, l, w)))
        .collect::<Vec<_>>()
        .par_iter()
        .map(|&(i, k, l, w)| {
            let seed = window_seed(seed, i, k);
            realism::score_model(model, w, rollouts, seed, &l.frames, &l.edges)
        })
        .collect()
}

fn fmt(v: Option<f64>) -> String {
    v.map_or("—".into(), |v| format!("{v:.4}"))
}

fn report(a: &RealismArgs, logs: &[Log], models: &[(Model, Summary)]) -> anyhow::Result<()> {
    let windows: usize = logs.iter().map(|l| l.windows.len()).sum();
    let pedestrians: usize = logs
        .iter()
        .map(|l| {
            let mut t: Vec<usize> = l.windows.iter().map(|w| w.track).collect();
            t.dedup();
            t.len()
        })
        .sum();
    let (scored, scored_summary) = (&models[0].0, &models[0].1);
    let oracle = models
        .iter()
        .find(|(m, _)| *m == Model::Oracle)
        .map(|(_, s)| s);
    let ratio = |v: Option<f64>, o: Option<f64>| match (v, o) {
        (Some(v), Some(o)) if o > 0.0 => Some(v / o),
        _ => None,
    };
    let mut text = format!(
        "realism of pedestrians: {} log{}, {windows} windows of {pedestrians} pedestrians, {} rollouts each\n{:<18}",
        logs.len(),
        if logs.len() == 1 { "" } else { "s" },
        a.rollouts,
        "feature"
    );
    for (m, _) in models {
        text += &format!("{:>9}", m.name());
    }
    text += &format!("   {:>12}\n", format!("{}÷oracle", scored.name()));
    let rows = Feature::ALL
        .iter()
        .enumerate()
        .map(|(i, f)| (f.name(), i))
        .map(|(name, i)| (name, Some(i)))
        .chain(std::iter::once(("meta", None)));
    for (name, i) in rows {
        let pick = |s: &Summary| i.map_or(s.meta, |i| s.features[i].1);
        text += &format!("{name:<18}");
        for (_, s) in models {
            text += &format!("{:>9}", fmt(pick(s)));
        }
        text += &format!(
            "   {:>12}\n",
            fmt(ratio(pick(scored_summary), oracle.and_then(pick)))
        );
    }
    print(&text)?;
    if let Some(out) = &a.out {
        let summary = |s: &Summary| {
            let features: serde_json::Map<String, serde_json::Value> = s
                .features
                .iter()
                .map(|(f, v)| (f.name().to_string(), json!(v)))
                .collect();
            json!({"features": features, "meta": s.meta})
        };
        let value = json!({
            "logs": logs.iter().map(|l| l.path.display().to_string()).collect::<Vec<_>>(),
            "windows": windows,
            "pedestrians": pedestrians,
            "rollouts": a.rollouts,
            "seed": a.seed,
            "params": match models[0].0 {
                Model::Headed(p) => json!(p),
                _ => serde_json::Value::Null,
            },
            "bins": Feature::ALL.iter().map(|f| (f.name().to_string(), json!(f.bins()))).collect::<serde_json::Map<_, _>>(),
            "weights": Feature::ALL.iter().map(|f| (f.name().to_string(), json!(f.weight()))).collect::<serde_json::Map<_, _>>(),
            "models": models.iter().map(|(m, s)| {
                let mut v = summary(s);
                v["model"] = json!(m.name());
                v
            }).collect::<Vec<_>>(),
            "model_over_oracle": oracle.map(|o| {
                let mut v = json!({"meta": ratio(scored_summary.meta, o.meta)});
                for (i, f) in Feature::ALL.iter().enumerate() {
                    v[f.name()] = json!(ratio(scored_summary.features[i].1, o.features[i].1));
                }
                v
            }),
        });
        write_output(
            out,
            &serde_json::to_vec_pretty(&value).context("serialising")?,
        )?;
    }
    Ok(())
}

/// Runs `crossloop realism`. Exit status 2: bad input (nothing scored).
pub fn run(a: RealismArgs) -> ExitCode {
    if !a.scenarios.is_empty() {
        return population::run(&a);
    }
    if a.seeds.is_some() {
        return crate::fail(
            &anyhow::anyhow!("--seeds: seeds of scenario runs, for --scenarios"),
            2,
        );
    }
    let (model, logs) = match load(&a.logs, &a) {
        Ok(l) => l,
        Err(e) => return crate::fail(&e, 2),
    };
    let scored = || -> anyhow::Result<()> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(a.jobs)
            .build()
            .context("thread pool")?;
        let mut models = vec![model];
        models.extend(
            [Model::ConstantVelocity, Model::Oracle]
                .into_iter()
                .filter(|m| *m != model),
        );
        let summaries: Vec<(Model, Summary)> = pool.install(|| {
            models
                .iter()
                .map(|&m| (m, realism::summarise(&score(m, &logs, a.rollouts, a.seed))))
                .collect()
        });
        report(&a, &logs, &summaries)
    };
    scored().map_or_else(|e| crate::fail(&e, 1), |()| ExitCode::SUCCESS)
}

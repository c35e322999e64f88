//! `crossloop realism LOGS… --scenarios …`: population realism — the pedestrians of scenario
//! runs, every step pooled per pedestrian model, against the pooled pedestrians of AV2 logs;
//! beside them the uniform histogram (the floor) and the logs' own (the ceiling).

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use crossloop_scenarios::compare::run_in_loop;
use crossloop_scenarios::runner;
use crossloop_sim::map::road_edge::RoadEdges;
use crossloop_sim::realism::features::{DT_S, Feature};
use crossloop_sim::realism::population::Pool;
use crossloop_sim::realism::{self, Summary};
use crossloop_sim::tracks::run::track_log;
use rayon::prelude::*;
use serde_json::json;

use super::{RealismArgs, fmt, read_logs};
use crate::commands::batch::prepare_plain_runs;
use crate::output::{Outputs, print, write_output};

/// The pedestrian models whose populations are compared, the one `--model` names first.
fn models(first: &str) -> anyhow::Result<[&'static str; 2]> {
    match first {
        "headed" => Ok(["headed", "legs"]),
        "legs" => Ok(["legs", "headed"]),
        other => anyhow::bail!(
            "--model {other}: with --scenarios, a pedestrian model of the runs: headed or legs"
        ),
    }
}

/// One model's population: its pool, the runs and the scenario variants it came from.
struct Population {
    model: &'static str,
    pool: Pool,
    runs: usize,
}

/// Runs every job of the scenarios under pedestrian model `model` (no predictor, the files'
/// planners) and pools their pedestrians.
fn simulate(a: &RealismArgs, model: &'static str) -> anyhow::Result<Population> {
    let plan = prepare_plain_runs(
        &a.scenarios,
        a.seeds.clone(),
        a.jobs,
        PathBuf::new(),
        Some(model.into()),
    )?;
    let mut edges: BTreeMap<PathBuf, RoadEdges> = BTreeMap::new();
    for job in &plan.jobs {
        let s = &job.scenario;
        anyhow::ensure!(
            (s.dt_s - DT_S).abs() < 1e-9,
            "{}: dt_s = {} s; the features are taken at the logs' {DT_S} s step",
            s.source.display(),
            s.dt_s
        );
        if let std::collections::btree_map::Entry::Vacant(e) = edges.entry(runner::map_path(s)) {
            e.insert(RoadEdges::of(&runner::load_map(s)?));
        }
    }
    let choice = plan.choices.get("none").context("predictor prepared")?;
    let pools: anyhow::Result<Vec<Pool>> = plan
        .jobs
        .par_iter()
        .map(|job| {
            let out = run_in_loop(&job.scenario, job.seed, None, choice, None)
                .with_context(|| format!("{} (seed {})", job.id(), job.seed))?;
            let log = track_log(&out.log, &job.scenario.name);
            let mut pool = Pool::default();
            pool.add(&log, &edges[&runner::map_path(&job.scenario)]);
            Ok(pool)
        })
        .collect();
    let mut pool = Pool::default();
    for p in pools? {
        pool.merge(p);
    }
    Ok(Population {
        model,
        pool,
        runs: plan.jobs.len(),
    })
}

/// Per feature, the likelihood of the logs' pooled values under the histogram of `pool`.
fn summary(pool: &Pool, logged: &Pool) -> Summary {
    realism::summarise(&[pool.score(logged)])
}

/// Runs population realism. Exit status 2: bad input (nothing run).
pub(super) fn run(a: &RealismArgs) -> ExitCode {
    let prepared = || -> anyhow::Result<_> {
        let models = models(&a.model)?;
        anyhow::ensure!(
            a.params.is_none(),
            "--params: the runs of --scenarios use the built-in walker parameters"
        );
        super::super::compare::check_jobs(a.jobs)?;
        let files = super::super::dataset::scenario_files(&a.logs)?;
        let mut outputs = Outputs::reading(files.iter().map(PathBuf::as_path));
        if let Some(out) = &a.out {
            outputs.claim(out)?;
        }
        let mut logged = Pool::default();
        for (_, log, edges) in read_logs(&files)? {
            logged.add(&log, &edges);
        }
        anyhow::ensure!(
            logged.pedestrians > 0,
            "{}: no pedestrian in the logs: nothing to compare with",
            files
                .iter()
                .map(|f| f.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
        Ok((models, files, logged))
    };
    let (models, files, logged) = match prepared() {
        Ok(p) => p,
        Err(e) => return crate::fail(&e, 2),
    };
    let scored = || -> anyhow::Result<()> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(a.jobs)
            .build()
            .context("thread pool")?;
        let populations = pool.install(|| {
            models
                .iter()
                .map(|m| simulate(a, m))
                .collect::<anyhow::Result<Vec<_>>>()
        })?;
        report(a, &files, &logged, &populations)
    };
    scored().map_or_else(|e| crate::fail(&e, 2), |()| ExitCode::SUCCESS)
}

fn report(
    a: &RealismArgs,
    files: &[PathBuf],
    logged: &Pool,
    populations: &[Population],
) -> anyhow::Result<()> {
    let floor = realism::summarise(&[logged.uniform()]);
    let ceiling = summary(logged, logged);
    let mut columns: Vec<(&str, Summary)> = populations
        .iter()
        .map(|p| (p.model, summary(&p.pool, logged)))
        .collect();
    columns.push(("uniform", floor));
    columns.push(("logs", ceiling.clone()));
    let scored = populations[0].model;
    let ratio = |v: Option<f64>, o: Option<f64>| match (v, o) {
        (Some(v), Some(o)) if o > 0.0 => Some(v / o),
        _ => None,
    };
    let mut text = format!(
        "population realism of pedestrians: {} scenario run{} per model ({}) against {} pedestrians of {} log{} ({} steps)\n{:<18}",
        populations[0].runs,
        if populations[0].runs == 1 { "" } else { "s" },
        populations
            .iter()
            .map(|p| format!("{}: {} pedestrians", p.model, p.pool.pedestrians))
            .collect::<Vec<_>>()
            .join(", "),
        logged.pedestrians,
        files.len(),
        if files.len() == 1 { "" } else { "s" },
        logged.count(0),
        "feature"
    );
    for (name, _) in &columns {
        text += &format!("{name:>9}");
    }
    text += &format!("   {:>12}\n", format!("{scored}÷logs"));
    let rows = (0..Feature::ALL.len())
        .map(|i| (Feature::ALL[i].name(), Some(i)))
        .chain(std::iter::once(("meta", None)));
    for (name, i) in rows {
        let pick = |s: &Summary| i.map_or(s.meta, |i| s.features[i].1);
        text += &format!("{name:<18}");
        for (_, s) in &columns {
            text += &format!("{:>9}", fmt(pick(s)));
        }
        text += &format!(
            "   {:>12}\n",
            fmt(ratio(pick(&columns[0].1), pick(&ceiling)))
        );
    }
    print(&text)?;
    let Some(out) = &a.out else { return Ok(()) };
    let summary_json = |s: &Summary| {
        let features: serde_json::Map<String, serde_json::Value> = s
            .features
            .iter()
            .map(|(f, v)| (f.name().to_string(), json!(v)))
            .collect();
        json!({"features": features, "meta": s.meta})
    };
    let logged_histograms = logged.histograms();
    let model_histograms: Vec<[Vec<f64>; 7]> =
        populations.iter().map(|p| p.pool.histograms()).collect();
    let histograms: serde_json::Map<String, serde_json::Value> = Feature::ALL
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let mut h = json!({"bins": f.bins(), "logs": logged_histograms[i]});
            for (p, m) in populations.iter().zip(&model_histograms) {
                h[p.model] = json!(m[i]);
            }
            (f.name().to_string(), h)
        })
        .collect();
    let value = json!({
        "population": true,
        "logs": files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>(),
        "logged_pedestrians": logged.pedestrians,
        "logged_steps": logged.count(0),
        "scenarios": a.scenarios.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
        "seeds": a.seeds,
        "runs_per_model": populations[0].runs,
        "bins": Feature::ALL.iter().map(|f| (f.name().to_string(), json!(f.bins()))).collect::<serde_json::Map<_, _>>(),
        "weights": Feature::ALL.iter().map(|f| (f.name().to_string(), json!(f.weight()))).collect::<serde_json::Map<_, _>>(),
        "models": columns.iter().map(|(name, s)| {
            let mut v = summary_json(s);
            v["model"] = json!(name);
            if let Some(p) = populations.iter().find(|p| p.model == *name) {
                v["pedestrians"] = json!(p.pool.pedestrians);
                v["steps"] = json!(p.pool.count(0));
            }
            v
        }).collect::<Vec<_>>(),
        "model_over_logs": {
            "model": scored,
            "meta": ratio(columns[0].1.meta, ceiling.meta),
        },
        "histograms": histograms,
    });
    write_output(
        out,
        &serde_json::to_vec_pretty(&value).context("serialising")?,
    )
}

//! `crossloop run`: one scenario, headless; summary table on stdout, JSON report and per-tick log
//! on request.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use crossloop_scenarios::compare::run_in_loop;
use crossloop_scenarios::format::PlannerName;
use crossloop_scenarios::runner::{RunOptions, RunReport, planner_for, run_with};
use crossloop_sim::record::RunLog;

use crate::output::{Outputs, print, write_output};

/// Arguments of `crossloop run`.
#[derive(Args, Debug, Default)]
pub struct RunArgs {
    /// Scenario file (TOML), `builtin:NAME`, or an AV2 `scenario_*.parquet` (replayed around the
    /// ego); default `builtin:crossing_demo`.
    pub scenario: Option<String>,
    /// The AV2 map of a scenario parquet (default: the `log_map_archive_*.json` beside it).
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// Replayed-log options.
    #[command(flatten)]
    pub replay: super::ReplayArgs,
    /// The planner: baseline, predictive, cruise, a registered name, or `exec:PROGRAM ARGS…` (a
    /// planner in another process: docs/protocol.md); default the scenario's, else baseline
    /// without a predictor and predictive with one.
    #[arg(long)]
    pub planner: Option<String>,
    /// Seconds an external predictor or planner (`exec:…`) may take for one answer.
    #[arg(long, default_value_t = crossloop_predictor::external::DEFAULT_TIMEOUT_S)]
    pub peer_timeout: f64,
    /// Seed (overrides the scenario's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Simulated duration in seconds (overrides the scenario's).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Write the JSON report here.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also record every prediction and planned profile in the report (for `crossloop replay`
    /// and `crossloop plot`).
    #[arg(long, value_enum)]
    pub record: Option<super::Record>,
    /// Write the per-tick log here (`.csv`, else JSON lines).
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// Write the run as MCAP for Foxglove / Lichtblick here (map, footprints, predictions,
    /// route, ego metrics).
    #[arg(long)]
    pub mcap: Option<PathBuf>,
    /// Predictor in the loop (none, cvm, snapshot, oracle, or `exec:PROGRAM ARGS…`, a predictor
    /// in another process: docs/protocol.md) with the prediction-aware planner; without it the
    /// baseline planner drives.
    #[arg(long)]
    pub predictor: Option<String>,
    /// Snapshot weights (default: `CROSSLOOP_WEIGHTS`, else the embedded weights).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Ego perception: perfect, realistic, or KEY=VALUE,… over the scenario's [perception]
    /// (e.g. noise_m=0.2,start_latency_s=0.3).
    #[arg(long)]
    pub perception: Option<String>,
}

/// Runs the command.
pub fn run(args: RunArgs) -> anyhow::Result<()> {
    let name = args
        .scenario
        .unwrap_or_else(|| "builtin:crossing_demo".into());
    let scenario = super::load_scenario(
        &name,
        args.map.as_deref(),
        args.perception.as_deref(),
        &args.replay,
        true,
    )?;
    let written = scenario.clone();
    let scenario = scenario.overridden()?;
    if written.sweep.is_some() {
        let n = written.variants()?.len();
        crate::output::note(&format!(
            "{name} sweeps {n} variants; `run` runs the values written in the file (`crossloop batch` runs every variant)"
        ));
    }
    if let Some(d) = args.duration {
        scenario.check_duration(d).context("--duration")?;
    }
    let mut outputs = Outputs::reading(
        super::inputs_of(&scenario, args.weights.as_deref())
            .iter()
            .map(PathBuf::as_path),
    );
    for p in args.out.iter().chain(&args.log).chain(&args.mcap) {
        outputs.claim(p)?;
    }
    let planner = super::planner_choice(args.planner.as_deref(), args.peer_timeout)?;
    let opts = RunOptions {
        seed: args.seed,
        duration_s: args.duration,
        planner: planner.as_ref().map_or_else(
            || planner_for(&scenario, PlannerName::Baseline),
            |p| p.for_scenario(&scenario),
        ),
    };
    let predictor = args.predictor.clone().or_else(|| {
        let e = scenario.ego.as_ref()?;
        e.predictor.map(|p| p.as_str().to_string())
    });
    let mut out = match &predictor {
        None => run_with(&scenario, &opts, |_| {})?,
        Some(name) => {
            let choice = super::compare::choices_with(
                std::slice::from_ref(name),
                args.weights.clone(),
                args.peer_timeout,
            )?
            .remove(0);
            run_in_loop(
                &scenario,
                args.seed.unwrap_or(scenario.seed),
                args.duration,
                &choice,
                planner.as_ref(),
            )?
        }
    };
    if args.record == Some(super::Record::Predictions) {
        out.report.recording = Some(Box::new(crossloop_scenarios::recording::Recording::of(
            &out.log,
        )));
    }
    if let Some(path) = &args.out {
        let json = serde_json::to_vec_pretty(&out.report).context("serialising the report")?;
        write_output(path, &json)?;
    }
    if let Some(path) = &args.log {
        write_output(
            path,
            tick_log(&out.log, path.extension().is_some_and(|e| e == "csv"))?.as_bytes(),
        )?;
    }
    if let Some(path) = &args.mcap {
        let mut report = out.report.clone();
        report.recording = Some(Box::new(crossloop_scenarios::recording::Recording::of(
            &out.log,
        )));
        let map = crossloop_scenarios::runner::load_map(&scenario)?;
        let run = super::foxglove::McapRun {
            prefix: String::new(),
            report: &report,
        };
        super::foxglove::write(path, &map, &[run])?;
    }
    print(&summary(&out.report))
}

fn opt(v: Option<f64>, unit: &str) -> String {
    v.map_or_else(|| "—".to_string(), |v| format!("{v:.2} {unit}"))
}

/// The name serde writes for a unit enum variant.
fn serde_name(v: impl serde::Serialize) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|v| v.as_str().map(String::from))
        .unwrap_or_default()
}

/// The readable summary table.
pub fn summary(r: &RunReport) -> String {
    let mut t = String::new();
    let _ = writeln!(
        t,
        "scenario {}  map {}  seed {}  {:.1} s  planner {}  predictor {}",
        r.scenario,
        r.map,
        r.seed,
        r.ticks as f64 * r.dt_s,
        r.planner,
        r.accuracy.predictor
    );
    for (k, v) in metric_rows(r) {
        let _ = writeln!(t, "  {k:<34} {v}");
    }
    let _ = writeln!(t, "  {:<34} {}", "perception", r.perception.sensor.label());
    // The pedestrian seen latest before its conflict point: the one perception left least room.
    let latest = r
        .perception
        .pedestrians
        .iter()
        .filter_map(|p| Some((p.id, p.first_visible?, p.first_tracked)))
        .filter(|(_, v, _)| v.distance_m.is_some_and(|d| d > 0.0))
        .min_by(|a, b| {
            let d = |e: &crossloop_sim::metrics::detection::EgoToConflict| {
                e.distance_m.unwrap_or(f64::INFINITY)
            };
            d(&a.1).total_cmp(&d(&b.1))
        });
    if let Some((id, v, tracked)) = latest {
        let at = |e: &crossloop_sim::metrics::detection::EgoToConflict| {
            format!(
                "tick {} ({}, {})",
                e.tick,
                opt(e.distance_m, "m"),
                opt(e.time_s, "s")
            )
        };
        let _ = writeln!(
            t,
            "  {:<34} pedestrian {}: seen {}, tracked {}",
            "least warning (to conflict point)",
            id.0,
            at(&v),
            tracked.as_ref().map_or("never".into(), at)
        );
    }
    if let Some(rp) = &r.replay {
        let replayed = rp.tracks.iter().filter(|k| k.id.is_some()).count();
        let handed = rp
            .tracks
            .iter()
            .filter(|k| k.handover_tick.is_some())
            .count();
        let _ = writeln!(
            t,
            "  {:<34} log {} ({}), ego {}, agents {}: {replayed} of {} tracks, {handed} handed to a model",
            "replay",
            rp.scenario_id,
            rp.city.as_deref().unwrap_or("city ?"),
            serde_name(rp.ego),
            serde_name(rp.agents),
            rp.tracks.len(),
        );
        let _ = writeln!(
            t,
            "  {:<34} {} with replayed agents (they cannot yield); {} overlaps in the logged boxes themselves",
            "ego collisions",
            rp.ego_collisions_with_replayed,
            rp.logged_overlaps.len(),
        );
    }
    t
}

/// The report's metrics as (label, value with unit) rows: the summary table and the viewer's.
pub fn metric_rows(r: &RunReport) -> Vec<(&'static str, String)> {
    let s = &r.safety;
    vec![
        (
            "collisions (all / ego / ego–ped)",
            format!(
                "{} / {} / {}",
                s.collisions, s.ego_collisions, s.ego_pedestrian_collisions
            ),
        ),
        ("max impact speed", opt(s.impact_speed_mps, "m/s")),
        ("min ego–pedestrian distance", opt(s.min_distance_m, "m")),
        ("min TTC", opt(s.min_ttc_s, "s")),
        ("max deceleration", format!("{:.2} m/s²", s.max_decel_mps2)),
        ("max jerk", format!("{:.2} m/s³", s.max_jerk_mps3)),
        ("time to goal", opt(s.time_to_goal_s, "s")),
        ("progress", format!("{:.1} m", s.progress_m)),
        (
            "TET / TIT (τ 1.5 s)",
            format!("{:.2} s / {:.2} s²", s.tet_s, s.tit_s2),
        ),
        ("PET on crossings", opt(s.pet_s, "s")),
        ("yield violations", s.yield_violations.to_string()),
        ("hard brakes (< −4 m/s²)", s.hard_brakes.to_string()),
        (
            "false alarms / missed conflicts",
            format!("{} / {}", s.false_alarm_brakes, s.missed_conflicts),
        ),
        ("brake onset vs first step in", opt(s.brake_onset_s, "s")),
        ("predictor", r.accuracy.predictor.clone()),
        (
            "predictions scored (partial)",
            format!(
                "{} ({})",
                r.accuracy.predictions, r.accuracy.partial.predictions
            ),
        ),
        (
            "closed-loop ADE / FDE",
            format!(
                "{} / {}",
                opt(r.accuracy.ade, "m"),
                opt(r.accuracy.fde, "m")
            ),
        ),
    ]
}

fn tick_log(log: &RunLog, csv: bool) -> anyhow::Result<String> {
    let mut out = String::new();
    if csv {
        out.push_str("tick,time_s,id,kind,x_m,y_m,heading_rad,vx_mps,vy_mps,accel_mps2\n");
    }
    for t in &log.ticks {
        for s in &t.states {
            let kind = log
                .agent(s.id)
                .map(|a| a.kind)
                .context("log names an unknown agent")?;
            let time = t.tick as f64 * log.dt_s;
            if csv {
                let kind = serde_json::to_value(kind)?;
                let _ = writeln!(
                    out,
                    "{},{:.3},{},{},{},{},{},{},{},{}",
                    t.tick,
                    time,
                    s.id.0,
                    kind.as_str().unwrap_or("?"),
                    s.position.x,
                    s.position.y,
                    s.heading_rad,
                    s.velocity_mps.x,
                    s.velocity_mps.y,
                    s.accel_mps2
                );
            } else {
                let line = serde_json::json!({
                    "tick": t.tick, "time_s": time, "id": s.id.0, "kind": kind,
                    "x_m": s.position.x, "y_m": s.position.y, "heading_rad": s.heading_rad,
                    "vx_mps": s.velocity_mps.x, "vy_mps": s.velocity_mps.y, "accel_mps2": s.accel_mps2,
                });
                let _ = writeln!(out, "{line}");
            }
        }
    }
    Ok(out)
}

//! `crossloop replay`: one self-contained HTML file that plays a run or a comparison on a
//! canvas — map, agents, each pedestrian's history, predictions per predictor and realised
//! future, the ego's route and planned speed profile, perception, collisions, metrics and time
//! series. The data is packed by [`pack`] and embedded deflated and base64-encoded; the page
//! needs no network.

pub mod pack;

use std::io::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use crossloop_scenarios::RunReport;
use crossloop_scenarios::compare::Comparison;
use crossloop_sim::limits::read_text;

use crate::output::{Outputs, print, write_output};

/// Arguments of `crossloop replay`.
#[derive(Args, Debug)]
pub struct ViewerArgs {
    /// A run report (`run --record predictions --out`) or a comparison (`compare --record
    /// predictions --out`).
    pub report: PathBuf,
    /// Output HTML file.
    #[arg(long)]
    pub html: PathBuf,
    /// The comparison's seed to show (default: its first).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Map file, if the report's map path is not reachable from here.
    #[arg(long)]
    pub map: Option<String>,
}

/// Largest report read (bytes).
const MAX_REPORT_FILE_BYTES: u64 = 1 << 31;

/// The page, with `/*CROSSLOOP_TITLE*/` and `/*CROSSLOOP_DATA*/` to fill in.
const TEMPLATE: &str = include_str!("viewer.html");

/// The runs of a report file: one run, or a comparison's runs of one seed.
pub fn runs_of(
    path: &std::path::Path,
    text: &str,
    seed: Option<u64>,
) -> anyhow::Result<Vec<RunReport>> {
    let value: serde_json::Value =
        serde_json::from_str(text).with_context(|| format!("{}: not JSON", path.display()))?;
    if value.get("runs").is_none() {
        let r: RunReport = serde_json::from_value(value).with_context(|| {
            format!(
                "{}: neither a crossloop run report nor a comparison",
                path.display()
            )
        })?;
        return Ok(vec![r]);
    }
    let cmp: Comparison = serde_json::from_value(value)
        .with_context(|| format!("{}: not a crossloop comparison", path.display()))?;
    let seed = match seed {
        Some(s) => s,
        None => cmp
            .runs
            .first()
            .map(|r| r.seed)
            .with_context(|| format!("{}: the comparison has no runs", path.display()))?,
    };
    let runs: Vec<RunReport> = cmp
        .runs
        .into_iter()
        .filter(|r| r.seed == seed)
        .map(|r| {
            r.report.map(|b| *b).with_context(|| {
                format!(
                    "{}: run {} seed {} carries no report: write the comparison with `compare --record predictions`",
                    path.display(),
                    r.predictor,
                    r.seed
                )
            })
        })
        .collect::<anyhow::Result<_>>()?;
    anyhow::ensure!(
        !runs.is_empty(),
        "{}: no run with seed {seed}",
        path.display()
    );
    Ok(runs)
}

/// The HTML page of `runs` over `map`.
pub fn page(runs: &[RunReport], map: &crossloop_sim::map::RoadMap) -> anyhow::Result<String> {
    let blob = pack::pack(runs, map)?;
    let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::best());
    z.write_all(&blob).context("compressing the viewer data")?;
    let deflated = z.finish().context("compressing the viewer data")?;
    use base64::Engine as _;
    let encoded = base64::engine::general_purpose::STANDARD.encode(deflated);
    let title = html_escape(&format!(
        "{} · seed {} · {}",
        runs[0].scenario,
        runs[0].seed,
        runs.iter()
            .map(|r| r.accuracy.predictor.as_str())
            .collect::<Vec<_>>()
            .join(" / ")
    ));
    Ok(TEMPLATE
        .replacen("/*CROSSLOOP_TITLE*/", &title, 1)
        .replacen("/*CROSSLOOP_DATA*/", &encoded, 1))
}

/// `s` with HTML's special characters escaped.
fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Runs the command.
pub fn run(args: ViewerArgs) -> anyhow::Result<()> {
    let text = read_text(&args.report, MAX_REPORT_FILE_BYTES)?;
    let runs = runs_of(&args.report, &text, args.seed)?;
    for r in &runs {
        super::render::check_positions(&args.report, r)?;
    }
    let map_arg = args.map.as_deref().unwrap_or(&runs[0].map);
    let mut outputs = Outputs::reading(
        std::iter::once(args.report.as_path())
            .chain((!map_arg.starts_with("builtin:")).then(|| std::path::Path::new(map_arg))),
    );
    outputs.claim(&args.html)?;
    let map = super::map::load(map_arg)?;
    let html = page(&runs, &map)?;
    write_output(&args.html, html.as_bytes())?;
    let unrecorded = runs.iter().filter(|r| r.recording.is_none()).count();
    let size = if html.len() >= 1_000_000 {
        format!("{:.1} MB", html.len() as f64 / 1e6)
    } else {
        format!("{} kB", html.len().div_ceil(1000))
    };
    let mut msg = format!(
        "{}: {} run{} of {} ticks, {size}",
        args.html.display(),
        runs.len(),
        if runs.len() == 1 { "" } else { "s" },
        runs[0].ticks,
    );
    if unrecorded > 0 {
        msg.push_str(&format!(
            "\nnote: {unrecorded} run(s) carry no predictions or plans (record them with `--record predictions`)"
        ));
    }
    msg.push('\n');
    print(&msg)
}

//! `crossloop render`: draws a run report over its map as SVG or PNG (lanes, crossings, drivable areas,
//! trajectories, final footprints, collisions).

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use crossloop_scenarios::RunReport;
use crossloop_sim::components::AgentKind;
use crossloop_sim::limits::{MAX_COORD_M, coord_ok, read_text};
use glam::DVec2;

use crate::output::{Outputs, write_output};

/// Arguments of `crossloop render`.
#[derive(Args, Debug)]
pub struct RenderArgs {
    /// Run report written by `crossloop run --out`.
    pub report: PathBuf,
    /// Output SVG file.
    #[arg(long, required_unless_present = "png")]
    pub svg: Option<PathBuf>,
    /// Output PNG file (the SVG rasterised).
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// Map file, if the report's map path is not reachable from here.
    #[arg(long)]
    pub map: Option<String>,
    /// Draw the agents as the ego's perception saw them at this tick (the states recorded at
    /// tick − 1): in sight filled with a sight line from the sensor, hidden hollow with a dashed
    /// one, still tracked (coasting) with an orange outline.
    #[arg(long)]
    pub tick: Option<u64>,
}

/// Runs the command.
pub fn run(args: RenderArgs) -> anyhow::Result<()> {
    let text = read_text(&args.report, MAX_REPORT_FILE_BYTES)?;
    let report: RunReport = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a crossloop run report", args.report.display()))?;
    check_positions(&args.report, &report)?;
    let map_arg = args.map.as_deref().unwrap_or(&report.map);
    let mut outputs = Outputs::reading(
        std::iter::once(args.report.as_path())
            .chain((!map_arg.starts_with("builtin:")).then(|| std::path::Path::new(map_arg))),
    );
    for p in args.svg.iter().chain(&args.png) {
        outputs.claim(p)?;
    }
    let map = super::map::load(map_arg)?;
    if let Some(t) = args.tick {
        anyhow::ensure!(
            t >= 1 && t < report.ticks,
            "--tick {t}: the run has ticks 1…{}",
            report.ticks.saturating_sub(1)
        );
    }
    let doc = svg(&report, &map, args.tick);
    if let Some(p) = &args.png {
        write_output(p, &super::chart::png(&doc)?)?;
    }
    if let Some(p) = &args.svg {
        write_output(p, doc.as_bytes())?;
    }
    Ok(())
}

/// An error naming the first recorded position of `report` (read from `path`) that is not
/// finite or beyond the coordinate limit.
pub fn check_positions(path: &std::path::Path, report: &RunReport) -> anyhow::Result<()> {
    for a in &report.agents {
        if let Some((k, p)) = a
            .positions
            .iter()
            .enumerate()
            .find(|(_, p)| !(coord_ok(p[0]) && coord_ok(p[1])))
        {
            anyhow::bail!(
                "{}: agents.{}.positions.{k}: [{}, {}] is not finite or beyond ±{MAX_COORD_M} m",
                path.display(),
                a.id.0,
                p[0],
                p[1]
            );
        }
    }
    Ok(())
}

/// Largest run report read (bytes).
const MAX_REPORT_FILE_BYTES: u64 = 1 << 30;

/// Whether `tick` lies in one of the inclusive `intervals`.
fn during(intervals: &[[u64; 2]], tick: u64) -> bool {
    intervals.iter().any(|i| (i[0]..=i[1]).contains(&tick))
}

/// The SVG document; with `tick`, the agents as perception saw them then.
pub fn svg(report: &RunReport, map: &crossloop_sim::map::RoadMap, tick: Option<u64>) -> String {
    // View: the trajectories' bounding box plus 15 m.
    let mut lo = DVec2::splat(f64::INFINITY);
    let mut hi = DVec2::splat(f64::NEG_INFINITY);
    for a in &report.agents {
        for p in &a.positions {
            lo = lo.min(DVec2::new(p[0], p[1]));
            hi = hi.max(DVec2::new(p[0], p[1]));
        }
    }
    if lo.x > hi.x {
        (lo, hi) = map.extent();
    }
    lo -= DVec2::splat(15.0);
    hi += DVec2::splat(15.0);
    // At a tick: 70 m around the ego, so the sight lines can be read.
    let ego_then = tick.and_then(|t| {
        let e = report.agents.iter().find(|a| a.kind == AgentKind::Ego)?;
        let p = e.positions.get(t.checked_sub(1 + e.spawn_tick)? as usize)?;
        Some(DVec2::new(p[0], p[1]))
    });
    if let Some(c) = ego_then {
        (lo, hi) = (c - DVec2::new(35.0, 20.0), c + DVec2::new(35.0, 20.0));
    }
    let scale = 1200.0 / (hi.x - lo.x).max(hi.y - lo.y).max(1.0);
    let tx = |p: DVec2| ((p.x - lo.x) * scale, (hi.y - p.y) * scale);
    let poly = |pts: &[DVec2]| {
        pts.iter()
            .map(|p| {
                let (x, y) = tx(*p);
                format!("{x:.1},{y:.1}")
            })
            .collect::<Vec<_>>()
            .join(" ")
    };
    let (w, h) = ((hi.x - lo.x) * scale, (hi.y - lo.y) * scale);
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w:.0}\" height=\"{:.0}\" viewBox=\"0 0 {w:.0} {:.0}\">\n<rect width=\"100%\" height=\"100%\" fill=\"#f4f1ea\"/>\n",
        h + 60.0,
        h + 60.0
    );
    for d in &map.drivable_areas {
        let _ = writeln!(
            s,
            "<polygon points=\"{}\" fill=\"#c9c9c9\"/>",
            poly(&d.boundary)
        );
    }
    for l in &map.lanes {
        for b in [&l.left_boundary, &l.right_boundary] {
            let _ = writeln!(
                s,
                "<polyline points=\"{}\" fill=\"none\" stroke=\"#ffffff\" stroke-width=\"1\"/>",
                poly(b)
            );
        }
    }
    for c in &map.crosswalks {
        let _ = writeln!(
            s,
            "<polygon points=\"{}\" fill=\"#ffffff\" fill-opacity=\"0.7\" stroke=\"#888\"/>",
            poly(&c.polygon())
        );
    }
    for a in &report.agents {
        let colour = match a.kind {
            AgentKind::Ego => "#d62728",
            AgentKind::Vehicle => "#1f77b4",
            AgentKind::Pedestrian => "#2ca02c",
        };
        let pts: Vec<DVec2> = a.positions.iter().map(|p| DVec2::new(p[0], p[1])).collect();
        let _ = writeln!(
            s,
            "<polyline points=\"{}\" fill=\"none\" stroke=\"{colour}\" stroke-width=\"2\"/>",
            poly(&pts)
        );
        if tick.is_none()
            && let (Some(p), Some(hd)) = (pts.last(), a.headings_rad.last())
        {
            let f = DVec2::from_angle(*hd) * a.footprint.length_m * 0.5;
            let r = DVec2::from_angle(*hd).perp() * a.footprint.width_m * 0.5;
            let corners = [*p + f + r, *p + f - r, *p - f - r, *p - f + r];
            let _ = writeln!(
                s,
                "<polygon points=\"{}\" fill=\"{colour}\" fill-opacity=\"0.6\"/>",
                poly(&corners)
            );
        }
    }
    if let Some(t) = tick {
        s.push_str(&sight_layer(report, t, &tx, &poly));
    }
    for c in &report.collisions {
        let at = report.agents.iter().find(|a| a.id == c.a).and_then(|a| {
            c.tick
                .checked_sub(a.spawn_tick)
                .and_then(|i| a.positions.get(i as usize))
        });
        if let Some(p) = at {
            let (x, y) = tx(DVec2::new(p[0], p[1]));
            let _ = writeln!(
                s,
                "<circle cx=\"{x:.1}\" cy=\"{y:.1}\" r=\"10\" fill=\"none\" stroke=\"#000\" stroke-width=\"3\"/>"
            );
        }
    }
    let at = tick.map_or(String::new(), |t| {
        format!(
            "</text>\n<text x=\"10\" y=\"{:.0}\" font-family=\"sans-serif\" font-size=\"16\">tick {t} ({:.1} s): filled in sight (green line), hollow hidden (red dashed), orange outline still tracked",
            h + 50.0,
            t as f64 * report.dt_s
        )
    });
    let _ = writeln!(
        s,
        "<text x=\"10\" y=\"{:.0}\" font-family=\"sans-serif\" font-size=\"16\">{} · seed {} · collisions {} · min distance {} · red ego, blue vehicles, green pedestrians{at}</text>\n</svg>",
        h + 28.0,
        report.scenario,
        report.seed,
        report.safety.collisions,
        report
            .safety
            .min_distance_m
            .map_or("—".into(), |d| format!("{d:.2} m")),
    );
    s
}

/// The perception layer at `tick`: static occluders, the sensor, each agent's footprint and the
/// sight line to it.
fn sight_layer(
    report: &RunReport,
    tick: u64,
    tx: &impl Fn(DVec2) -> (f64, f64),
    poly: &impl Fn(&[DVec2]) -> String,
) -> String {
    let mut s = String::new();
    let sensor = &report.perception.sensor;
    for o in &sensor.occluders {
        let _ = writeln!(
            s,
            "<polygon points=\"{}\" fill=\"#6b5b4b\" fill-opacity=\"0.8\"/>",
            poly(o)
        );
    }
    let state = |a: &crossloop_scenarios::runner::AgentTrack| {
        let i = (tick - 1).checked_sub(a.spawn_tick)? as usize;
        let p = a.positions.get(i)?;
        Some((DVec2::new(p[0], p[1]), *a.headings_rad.get(i)?))
    };
    let origin = report
        .agents
        .iter()
        .find(|a| a.kind == AgentKind::Ego)
        .and_then(|e| state(e).map(|(p, h)| p + DVec2::from_angle(h) * sensor.mount_forward_m));
    for a in &report.agents {
        let Some((p, hd)) = state(a) else { continue };
        let colour = match a.kind {
            AgentKind::Ego => "#d62728",
            AgentKind::Vehicle => "#1f77b4",
            AgentKind::Pedestrian => "#2ca02c",
        };
        let seen = report.perception.sightings.iter().find(|x| x.id == a.id);
        let visible = a.kind == AgentKind::Ego || seen.is_some_and(|x| during(&x.visible, tick));
        let tracked = seen.is_some_and(|x| during(&x.tracked, tick));
        let f = DVec2::from_angle(hd) * a.footprint.length_m * 0.5;
        let r = DVec2::from_angle(hd).perp() * a.footprint.width_m * 0.5;
        let corners = [p + f + r, p + f - r, p - f - r, p - f + r];
        let (fill, stroke) = match (visible, tracked) {
            (true, _) => (colour, colour),
            (false, true) => ("none", "#ff7f0e"),
            (false, false) => ("none", colour),
        };
        let _ = writeln!(
            s,
            "<polygon points=\"{}\" fill=\"{fill}\" fill-opacity=\"0.7\" stroke=\"{stroke}\" stroke-width=\"2\"/>",
            poly(&corners)
        );
        if let (Some(o), false) = (origin, a.kind == AgentKind::Ego) {
            let in_range = sensor.range_m.is_none_or(|r| o.distance(p) <= r);
            if !in_range {
                continue;
            }
            let ((x1, y1), (x2, y2)) = (tx(o), tx(p));
            let style = if visible {
                "stroke=\"#2ca02c\" stroke-width=\"1\""
            } else {
                "stroke=\"#d62728\" stroke-width=\"1\" stroke-dasharray=\"4 3\""
            };
            let _ = writeln!(
                s,
                "<line x1=\"{x1:.1}\" y1=\"{y1:.1}\" x2=\"{x2:.1}\" y2=\"{y2:.1}\" {style} stroke-opacity=\"0.8\"/>"
            );
        }
    }
    if let Some(o) = origin {
        let (x, y) = tx(o);
        let _ = writeln!(
            s,
            "<circle cx=\"{x:.1}\" cy=\"{y:.1}\" r=\"4\" fill=\"#000\"/>"
        );
    }
    s
}

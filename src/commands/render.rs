//! `crossloop render`: draws a run report over its map as SVG (lanes, crossings, drivable areas,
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
    #[arg(long)]
    pub svg: PathBuf,
    /// Map file, if the report's map path is not reachable from here.
    #[arg(long)]
    pub map: Option<String>,
}

/// Runs the command.
pub fn run(args: RenderArgs) -> anyhow::Result<()> {
    let text = read_text(&args.report, MAX_REPORT_FILE_BYTES)?;
    let report: RunReport = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a crossloop run report", args.report.display()))?;
    for a in &report.agents {
        if let Some((k, p)) = a
            .positions
            .iter()
            .enumerate()
            .find(|(_, p)| !(coord_ok(p[0]) && coord_ok(p[1])))
        {
            anyhow::bail!(
                "{}: agents.{}.positions.{k}: [{}, {}] is not finite or beyond ±{MAX_COORD_M} m",
                args.report.display(),
                a.id.0,
                p[0],
                p[1]
            );
        }
    }
    let map_arg = args.map.as_deref().unwrap_or(&report.map);
    let mut outputs = Outputs::reading(
        std::iter::once(args.report.as_path())
            .chain((!map_arg.starts_with("builtin:")).then(|| std::path::Path::new(map_arg))),
    );
    outputs.claim(&args.svg)?;
    let map = super::map::load(map_arg)?;
    write_output(&args.svg, svg(&report, &map).as_bytes())
}

/// Largest run report read (bytes).
const MAX_REPORT_FILE_BYTES: u64 = 1 << 30;

/// The SVG document.
pub fn svg(report: &RunReport, map: &crossloop_sim::map::RoadMap) -> String {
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
        h + 40.0,
        h + 40.0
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
        if let (Some(p), Some(hd)) = (pts.last(), a.headings_rad.last()) {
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
    let _ = writeln!(
        s,
        "<text x=\"10\" y=\"{:.0}\" font-family=\"sans-serif\" font-size=\"16\">{} · seed {} · collisions {} · min distance {} · red ego, blue vehicles, green pedestrians</text>\n</svg>",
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

//! `crossloop map export|inspect`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use clap::Subcommand;
use crossloop_sim::map::{self, RoadMap, av2, builtin};

use crate::output::{print, write_output};

/// Map subcommands.
#[derive(Subcommand, Debug)]
pub enum MapCommand {
    /// Write a map (`builtin:NAME`, OpenDRIVE `.xodr`, AV2 JSON) as AV2 static-map JSON.
    Export {
        /// `builtin:NAME`, an OpenDRIVE `.xodr` file or an AV2 map JSON.
        name: String,
        /// Output file (default: stdout).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Print counts, extent, crossings and lane types of a map file or `builtin:NAME`.
    Inspect {
        /// AV2 map JSON, OpenDRIVE `.xodr` or `builtin:NAME`.
        map: String,
    },
}

/// Loads `arg` as a built-in map (`builtin:NAME`, or a bare built-in name that is not a file),
/// an OpenDRIVE `.xodr` or an AV2 JSON file.
pub fn load(arg: &str) -> anyhow::Result<RoadMap> {
    let bare_builtin = builtin::NAMES.contains(&arg) && !Path::new(arg).exists();
    Ok(if arg.starts_with("builtin:") || bare_builtin {
        builtin::load(arg)?
    } else {
        map::load(Path::new(arg))?
    })
}

/// Runs the command.
pub fn run(cmd: MapCommand) -> anyhow::Result<()> {
    match cmd {
        MapCommand::Export { name, out } => {
            let map = load(&name)?;
            let text = serde_json::to_string_pretty(&av2::to_json(&map))?;
            match out {
                Some(p) => write_output(&p, text.as_bytes()),
                None => print(&(text + "\n")),
            }
        }
        MapCommand::Inspect { map } => print(&inspect(&load(&map)?)),
    }
}

/// The inspection text.
pub fn inspect(map: &RoadMap) -> String {
    let (lo, hi) = map.extent();
    let mut types: BTreeMap<&str, usize> = BTreeMap::new();
    for l in &map.lanes {
        *types.entry(l.lane_type.as_str()).or_default() += 1;
    }
    let mut s = format!(
        "map {}\n  lanes {} ({} in intersections)\n  pedestrian crossings {}\n  drivable areas {}\n  indexed segments {}\n  extent x {:.1}…{:.1} m, y {:.1}…{:.1} m ({:.0} × {:.0} m)\n  lane types:",
        map.source,
        map.lanes.len(),
        map.lanes.iter().filter(|l| l.is_intersection).count(),
        map.crosswalks.len(),
        map.drivable_areas.len(),
        map.segments().len(),
        lo.x,
        hi.x,
        lo.y,
        hi.y,
        hi.x - lo.x,
        hi.y - lo.y,
    );
    for (t, n) in types {
        s.push_str(&format!(" {t} {n}"));
    }
    s.push('\n');
    for c in &map.crosswalks {
        let [a, b] = c.centerline();
        s.push_str(&format!(
            "  crossing {}: centre ({:.1}, {:.1}), length {:.1} m\n",
            c.id,
            (a.x + b.x) / 2.0,
            (a.y + b.y) / 2.0,
            a.distance(b)
        ));
    }
    s
}

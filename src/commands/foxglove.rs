//! Runs as MCAP with Foxglove's schemas (`run|compare … --mcap run.mcap`), so a run opens in
//! Foxglove or Lichtblick with no conversion: the map as a static scene, every agent's footprint
//! per tick, the predictions and the ego's route as lines, and the ego's metrics as plot topics.
//!
//! Messages are JSON (`message_encoding` `json`) under JSON Schemas named as Foxglove's
//! (`foxglove.SceneUpdate`); chunks are zstd-compressed single-threaded, so the same runs give
//! the same bytes.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;

use anyhow::Context;
use crossloop_scenarios::runner::RunReport;
use crossloop_sim::components::AgentKind;
use crossloop_sim::map::RoadMap;
use glam::DVec2;
use serde_json::{Value, json};

use crate::output::write_output;

/// One run to write, its topics under `prefix` (`""` for a single run).
pub struct McapRun<'a> {
    /// Topic prefix, e.g. `/snapshot/seed1`.
    pub prefix: String,
    /// The run's report with its recording (`Recording`: route, predictions, ego series).
    pub report: &'a RunReport,
}

/// The topic prefix of one run of a comparison: `/PREDICTOR/seedN` (characters a topic should
/// not hold become `_`).
pub fn run_prefix(predictor: &str, seed: u64) -> String {
    let name: String = predictor
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("/{name}/seed{seed}")
}

/// Topics a run writes (after its prefix), and the map's.
pub const TOPICS: [&str; 4] = ["/scene", "/predictions", "/route", "/metrics"];
/// The static map's topic.
pub const MAP_TOPIC: &str = "/map";

/// Writes `runs` on `map` to `path`.
pub fn write(path: &Path, map: &RoadMap, runs: &[McapRun]) -> anyhow::Result<()> {
    let bytes = encode(map, runs).context("writing MCAP")?;
    write_output(path, &bytes)
}

/// The MCAP file's bytes.
pub fn encode(map: &RoadMap, runs: &[McapRun]) -> Result<Vec<u8>, mcap::McapError> {
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .profile("")
        .create(Cursor::new(Vec::new()))?;
    let scene = w.add_schema(
        "foxglove.SceneUpdate",
        "jsonschema",
        SCENE_UPDATE_SCHEMA.as_bytes(),
    )?;
    let metrics = w.add_schema(
        "crossloop.EgoMetrics",
        "jsonschema",
        METRICS_SCHEMA.as_bytes(),
    )?;
    let none = BTreeMap::new();
    let map_channel = w.add_channel(scene, MAP_TOPIC, "json", &none)?;
    write_json(&mut w, map_channel, 0, 0, &map_scene(map))?;
    for run in runs {
        let r = run.report;
        let ch = |w: &mut mcap::Writer<_>, topic: &str, schema| {
            w.add_channel(schema, &format!("{}{topic}", run.prefix), "json", &none)
        };
        let (scene_ch, pred_ch, route_ch, metric_ch) = (
            ch(&mut w, TOPICS[0], scene)?,
            ch(&mut w, TOPICS[1], scene)?,
            ch(&mut w, TOPICS[2], scene)?,
            ch(&mut w, TOPICS[3], metrics)?,
        );
        let rec = r.recording.as_deref();
        if let Some(rec) = rec {
            let line = line_strip(&rec.ego_route, [0.9, 0.2, 0.2, 0.8], 0.15);
            write_json(
                &mut w,
                route_ch,
                0,
                0,
                &update(0, vec![entity(0, "route", vec![], vec![line])]),
            )?;
        }
        let mut predictions: BTreeMap<u64, Vec<Value>> = BTreeMap::new();
        for p in rec.map(|r| r.predictions.as_slice()).unwrap_or_default() {
            predictions.entry(p.tick).or_default().push(line_strip(
                &p.positions,
                [0.1, 0.4, 0.9, 0.9],
                0.08,
            ));
        }
        for tick in 0..r.ticks {
            let t = nanos(tick, r.dt_s);
            let seq = tick as u32;
            let mut entities = Vec::new();
            for a in &r.agents {
                let Some(k) = tick.checked_sub(a.spawn_tick).map(|k| k as usize) else {
                    continue;
                };
                let (Some(p), Some(h)) = (a.positions.get(k), a.headings_rad.get(k)) else {
                    continue;
                };
                let (height, color) = match a.kind {
                    AgentKind::Ego => (1.5, [0.85, 0.15, 0.15, 0.9]),
                    AgentKind::Vehicle => (1.5, [0.2, 0.35, 0.85, 0.9]),
                    AgentKind::Pedestrian => (1.7, [0.15, 0.65, 0.2, 0.9]),
                };
                let cube = json!({
                    "pose": pose(DVec2::new(p[0], p[1]), *h, height / 2.0),
                    "size": {"x": a.footprint.length_m, "y": a.footprint.width_m, "z": height},
                    "color": rgba(color),
                });
                entities.push(entity(t, &format!("agent/{}", a.id.0), vec![cube], vec![]));
            }
            write_json(&mut w, scene_ch, seq, t, &update(t, entities))?;
            let lines = predictions.remove(&tick).unwrap_or_default();
            let ents = if lines.is_empty() {
                vec![]
            } else {
                vec![entity(t, "predictions", vec![], lines)]
            };
            write_json(&mut w, pred_ch, seq, t, &update(t, ents))?;
            let at = |v: Option<&Vec<Option<f64>>>| {
                let s = rec?.series.first_tick;
                v?.get(usize::try_from(tick.checked_sub(s)?).ok()?)
                    .copied()
                    .flatten()
            };
            let series = rec.map(|r| &r.series);
            let collisions = r.collisions.iter().filter(|c| c.tick <= tick).count();
            let m = json!({
                "timestamp": stamp(t),
                "speed_mps": at(series.map(|s| &s.speed_mps)),
                "accel_mps2": at(series.map(|s| &s.accel_mps2)),
                "nearest_pedestrian_m": at(series.map(|s| &s.nearest_pedestrian_m)),
                "ttc_s": at(series.map(|s| &s.ttc_s)),
                "collisions": collisions,
            });
            write_json(&mut w, metric_ch, seq, t, &m)?;
        }
    }
    w.finish()?;
    Ok(w.into_inner().into_inner())
}

fn write_json<W: std::io::Write + std::io::Seek>(
    w: &mut mcap::Writer<W>,
    channel: u16,
    sequence: u32,
    time: u64,
    v: &Value,
) -> Result<(), mcap::McapError> {
    let header = mcap::records::MessageHeader {
        channel_id: channel,
        sequence,
        log_time: time,
        publish_time: time,
    };
    w.write_to_known_channel(&header, v.to_string().as_bytes())
}

fn nanos(tick: u64, dt_s: f64) -> u64 {
    (tick as f64 * dt_s * 1e9).round() as u64
}

fn stamp(ns: u64) -> Value {
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

fn rgba(c: [f64; 4]) -> Value {
    json!({"r": c[0], "g": c[1], "b": c[2], "a": c[3]})
}

fn pose(p: DVec2, heading: f64, z: f64) -> Value {
    let half = heading / 2.0;
    json!({
        "position": {"x": p.x, "y": p.y, "z": z},
        "orientation": {"x": 0.0, "y": 0.0, "z": half.sin(), "w": half.cos()},
    })
}

fn line_strip(points: &[DVec2], color: [f64; 4], thickness: f64) -> Value {
    line(0, points, color, thickness)
}

/// A line primitive: `kind` 0 strip, 1 loop, 2 list.
fn line(kind: u8, points: &[DVec2], color: [f64; 4], thickness: f64) -> Value {
    json!({
        "type": kind,
        "pose": pose(DVec2::ZERO, 0.0, 0.0),
        "thickness": thickness,
        "scale_invariant": false,
        "points": points.iter().map(|p| json!({"x": p.x, "y": p.y, "z": 0.02})).collect::<Vec<_>>(),
        "color": rgba(color),
        "colors": [],
        "indices": [],
    })
}

fn entity(t: u64, id: &str, cubes: Vec<Value>, lines: Vec<Value>) -> Value {
    json!({
        "timestamp": stamp(t),
        "frame_id": "map",
        "id": id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": false,
        "metadata": [],
        "arrows": [],
        "cubes": cubes,
        "spheres": [],
        "cylinders": [],
        "lines": lines,
        "triangles": [],
        "texts": [],
        "models": [],
    })
}

/// A scene update that first deletes everything the channel showed before.
fn update(t: u64, entities: Vec<Value>) -> Value {
    json!({
        "deletions": [{"timestamp": stamp(t), "type": 1, "id": ""}],
        "entities": entities,
    })
}

/// The map as one entity: drivable areas and crossings as loops, lane boundaries as strips.
fn map_scene(map: &RoadMap) -> Value {
    let mut lines = Vec::new();
    for a in &map.drivable_areas {
        lines.push(line(1, &a.boundary, [0.55, 0.55, 0.55, 1.0], 0.12));
    }
    for l in &map.lanes {
        for b in [&l.left_boundary, &l.right_boundary] {
            lines.push(line(0, b, [0.8, 0.8, 0.8, 0.6], 0.05));
        }
    }
    for c in &map.crosswalks {
        lines.push(line(1, &c.polygon(), [1.0, 1.0, 1.0, 1.0], 0.1));
    }
    json!({"deletions": [], "entities": [entity(0, "map", vec![], lines)]})
}

/// JSON Schema of `foxglove.SceneUpdate` (the fields written here; Foxglove's own schema names
/// them the same way).
pub const SCENE_UPDATE_SCHEMA: &str = r##"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "foxglove.SceneUpdate",
  "type": "object",
  "$defs": {
    "Time": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
    "Vector3": {"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}},
    "Quaternion": {"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}, "w": {"type": "number"}}},
    "Pose": {"type": "object", "properties": {"position": {"$ref": "#/$defs/Vector3"}, "orientation": {"$ref": "#/$defs/Quaternion"}}},
    "Color": {"type": "object", "properties": {"r": {"type": "number"}, "g": {"type": "number"}, "b": {"type": "number"}, "a": {"type": "number"}}},
    "CubePrimitive": {"type": "object", "properties": {"pose": {"$ref": "#/$defs/Pose"}, "size": {"$ref": "#/$defs/Vector3"}, "color": {"$ref": "#/$defs/Color"}}},
    "LinePrimitive": {"type": "object", "properties": {
      "type": {"type": "integer", "description": "0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST"},
      "pose": {"$ref": "#/$defs/Pose"}, "thickness": {"type": "number"}, "scale_invariant": {"type": "boolean"},
      "points": {"type": "array", "items": {"$ref": "#/$defs/Vector3"}}, "color": {"$ref": "#/$defs/Color"},
      "colors": {"type": "array", "items": {"$ref": "#/$defs/Color"}}, "indices": {"type": "array", "items": {"type": "integer"}}}},
    "SceneEntity": {"type": "object", "properties": {
      "timestamp": {"$ref": "#/$defs/Time"}, "frame_id": {"type": "string"}, "id": {"type": "string"},
      "lifetime": {"$ref": "#/$defs/Time"}, "frame_locked": {"type": "boolean"},
      "metadata": {"type": "array", "items": {"type": "object", "properties": {"key": {"type": "string"}, "value": {"type": "string"}}}},
      "arrows": {"type": "array"}, "cubes": {"type": "array", "items": {"$ref": "#/$defs/CubePrimitive"}},
      "spheres": {"type": "array"}, "cylinders": {"type": "array"},
      "lines": {"type": "array", "items": {"$ref": "#/$defs/LinePrimitive"}},
      "triangles": {"type": "array"}, "texts": {"type": "array"}, "models": {"type": "array"}}},
    "SceneEntityDeletion": {"type": "object", "properties": {
      "timestamp": {"$ref": "#/$defs/Time"}, "type": {"type": "integer", "description": "0 MATCHING_ID, 1 ALL"}, "id": {"type": "string"}}}
  },
  "properties": {
    "deletions": {"type": "array", "items": {"$ref": "#/$defs/SceneEntityDeletion"}},
    "entities": {"type": "array", "items": {"$ref": "#/$defs/SceneEntity"}}
  }
}"##;

/// JSON Schema of the per-tick ego metrics (plot topics).
pub const METRICS_SCHEMA: &str = r##"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "crossloop.EgoMetrics",
  "type": "object",
  "properties": {
    "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
    "speed_mps": {"type": ["number", "null"]},
    "accel_mps2": {"type": ["number", "null"]},
    "nearest_pedestrian_m": {"type": ["number", "null"], "description": "gap to the nearest pedestrian's footprint within 60 m"},
    "ttc_s": {"type": ["number", "null"], "description": "smallest constant-velocity time to collision"},
    "collisions": {"type": "integer", "description": "collisions so far"}
  }
}"##;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_schemas_are_json() {
        for s in [SCENE_UPDATE_SCHEMA, METRICS_SCHEMA] {
            let v: Value = serde_json::from_str(s).expect("schema parses");
            assert!(v["title"].is_string());
        }
    }

    #[test]
    fn a_heading_becomes_a_rotation_about_z() {
        let p = pose(DVec2::new(1.0, 2.0), std::f64::consts::PI, 0.5);
        assert!((p["orientation"]["z"].as_f64().expect("z") - 1.0).abs() < 1e-12);
        assert!(p["orientation"]["w"].as_f64().expect("w").abs() < 1e-12);
        assert_eq!(nanos(3, 0.1), 300_000_000);
    }
}

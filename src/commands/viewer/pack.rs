//! The viewer's data: one JSON header and one array of 16-bit integers, positions in
//! centimetres relative to an origin near the run (so that they stay small), trajectories and
//! predictions as differences between consecutive points (which deflate compresses well).
//!
//! Layout: `u32` (little endian) length of the JSON header, the header, a zero byte when needed
//! to reach an even offset, then `i16` little-endian values. Prediction record `i` of a run is the
//! 120 values from `pred.start + 120·i`: its first point minus the agent's position at the
//! prediction's tick, then each point minus the one before, (x, y) pairs. Steps beyond
//! ±327.67 m are clipped.

use anyhow::Context;
use crossloop_scenarios::RunReport;
use crossloop_sim::components::{AgentKind, PREDICTION_STEPS};
use crossloop_sim::map::RoadMap;
use glam::DVec2;
use serde_json::{Value, json};

/// Metres around the trajectories that the map keeps and the first view shows.
const MARGIN_M: f64 = 15.0;
/// Map elements farther than this from the trajectories' box are left out (m).
const MAP_KEEP_M: f64 = 80.0;

/// `v` rounded to 1e-3 (the series' precision).
fn milli(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

/// A point in centimetres from `origin`.
fn cm(p: DVec2, origin: DVec2) -> [i64; 2] {
    let q = (p - origin) * 100.0;
    [q.x.round() as i64, q.y.round() as i64]
}

/// `pts` as flat centimetre coordinates from `origin`.
fn flat(pts: &[DVec2], origin: DVec2) -> Vec<i64> {
    pts.iter().flat_map(|p| cm(*p, origin)).collect()
}

/// Flat coordinates as differences: the first pair as it is, each later one minus the one
/// before.
fn deltas(flat: &[i64]) -> Vec<i64> {
    (0..flat.len())
        .map(|i| {
            if i < 2 {
                flat[i]
            } else {
                flat[i] - flat[i - 2]
            }
        })
        .collect()
}

/// The kind's name in the page.
fn kind_name(k: AgentKind) -> &'static str {
    match k {
        AgentKind::Ego => "ego",
        AgentKind::Vehicle => "vehicle",
        AgentKind::Pedestrian => "pedestrian",
    }
}

/// The trajectories' bounding box over every run.
fn extent(runs: &[RunReport]) -> Option<(DVec2, DVec2)> {
    let mut lo = DVec2::splat(f64::INFINITY);
    let mut hi = DVec2::splat(f64::NEG_INFINITY);
    for p in runs
        .iter()
        .flat_map(|r| &r.agents)
        .flat_map(|a| &a.positions)
    {
        lo = lo.min(DVec2::new(p[0], p[1]));
        hi = hi.max(DVec2::new(p[0], p[1]));
    }
    (lo.x <= hi.x).then_some((lo, hi))
}

/// Packs `runs` (one scenario and seed) over `map` into the viewer's blob.
pub fn pack(runs: &[RunReport], map: &RoadMap) -> anyhow::Result<Vec<u8>> {
    let (lo, hi) = extent(runs).unwrap_or_else(|| map.extent());
    let origin = ((lo + hi) * 0.5).round();
    let near = |pts: &[DVec2]| {
        pts.iter().any(|p| {
            p.x >= lo.x - MAP_KEEP_M
                && p.x <= hi.x + MAP_KEEP_M
                && p.y >= lo.y - MAP_KEEP_M
                && p.y <= hi.y + MAP_KEEP_M
        })
    };
    let polys = |it: &mut dyn Iterator<Item = Vec<DVec2>>| -> Vec<Vec<i64>> {
        it.filter(|p| near(p)).map(|p| flat(&p, origin)).collect()
    };
    let occluders: Vec<Vec<i64>> = runs[0]
        .perception
        .sensor
        .occluders
        .iter()
        .map(|o| flat(o, origin))
        .collect();
    let map_json = json!({
        "areas": polys(&mut map.drivable_areas.iter().map(|d| d.boundary.clone())),
        "lanes": polys(&mut map.lanes.iter().flat_map(|l| [l.left_boundary.clone(), l.right_boundary.clone()])),
        "centres": polys(&mut map.lanes.iter().map(|l| l.centerline.clone())),
        "crosswalks": polys(&mut map.crosswalks.iter().map(|c| c.polygon().to_vec())),
        "occluders": occluders,
    });
    let mut binary: Vec<i16> = Vec::new();
    let runs_json: Vec<Value> = runs
        .iter()
        .map(|r| run_json(r, origin, &mut binary))
        .collect::<anyhow::Result<_>>()?;
    let (vlo, vhi) = (lo - MARGIN_M - origin, hi + MARGIN_M - origin);
    let header = json!({
        "version": 1,
        "dt": runs[0].dt_s,
        "ticks": runs.iter().map(|r| r.ticks).max().unwrap_or(0),
        "origin": [origin.x, origin.y],
        "view": [vlo.x, vlo.y, vhi.x, vhi.y],
        "tau": crossloop_sim::metrics::ttc::TAU_S,
        "steps": PREDICTION_STEPS,
        "map": map_json,
        "runs": runs_json,
    });
    let text = serde_json::to_vec(&header).context("serialising the viewer data")?;
    let len = u32::try_from(text.len()).context("the viewer data is over 4 GB")?;
    let mut blob = Vec::with_capacity(text.len() + 5 + 2 * binary.len());
    blob.extend_from_slice(&len.to_le_bytes());
    blob.extend_from_slice(&text);
    if blob.len() % 2 == 1 {
        blob.push(0);
    }
    for v in binary {
        blob.extend_from_slice(&v.to_le_bytes());
    }
    Ok(blob)
}

/// One run's header entry; its predictions are appended to `binary`.
fn run_json(r: &RunReport, origin: DVec2, binary: &mut Vec<i16>) -> anyhow::Result<Value> {
    let agents: Vec<Value> = r
        .agents
        .iter()
        .map(|a| {
            let pts: Vec<DVec2> = a.positions.iter().map(|p| DVec2::new(p[0], p[1])).collect();
            json!({
                "id": a.id.0,
                "kind": kind_name(a.kind),
                "len": a.footprint.length_m,
                "wid": a.footprint.width_m,
                "spawn": a.spawn_tick,
                "xy": deltas(&flat(&pts, origin)),
                "h": a.headings_rad.iter().map(|h| (h * 1000.0).round() as i64).collect::<Vec<_>>(),
            })
        })
        .collect();
    let position_at = |id: crossloop_sim::components::AgentId, tick: u64| {
        let a = r.agents.iter().find(|a| a.id == id)?;
        let p = a
            .positions
            .get(usize::try_from(tick.checked_sub(a.spawn_tick)?).ok()?)?;
        Some(DVec2::new(p[0], p[1]))
    };
    let collisions: Vec<Value> = r
        .collisions
        .iter()
        .map(|c| {
            let at = position_at(c.a, c.tick)
                .or_else(|| position_at(c.b, c.tick))
                .map(|p| cm(p, origin));
            json!({"tick": c.tick, "a": c.a.0, "b": c.b.0, "speed": milli(c.relative_speed_mps),
                   "ego": c.ego_involved, "at": at})
        })
        .collect();
    let sight: serde_json::Map<String, Value> = r
        .perception
        .sightings
        .iter()
        .map(|s| (s.id.0.to_string(), json!({"v": s.visible, "t": s.tracked})))
        .collect();
    let series =
        |v: &[Option<f64>]| -> Vec<Option<f64>> { v.iter().map(|x| x.map(milli)).collect() };
    let mut run = json!({
        "predictor": r.accuracy.predictor,
        "planner": r.planner,
        "scenario": r.scenario,
        "seed": r.seed,
        "weights": r.weights.as_ref().map(ToString::to_string),
        "perception": r.perception.sensor.label(),
        "metrics": super::super::run::metric_rows(r),
        "agents": agents,
        "collisions": collisions,
        "sight": sight,
        "recorded": r.recording.is_some(),
    });
    if let Some(rec) = &r.recording {
        let s = &rec.series;
        run["series"] = json!({
            "first": s.first_tick,
            "speed": series(&s.speed_mps),
            "accel": series(&s.accel_mps2),
            "gap": series(&s.nearest_pedestrian_m),
            "ttc": series(&s.ttc_s),
        });
        run["route"] = json!(flat(&rec.ego_route, origin));
        run["error_by_step"] = json!(
            rec.error_by_step_m
                .iter()
                .copied()
                .map(milli)
                .collect::<Vec<_>>()
        );
        run["plans"] = json!({
            "ticks": rec.plans.iter().map(|p| p.tick).collect::<Vec<_>>(),
            "v": rec.plans.iter().map(|p| p.speeds_mps.iter().map(|v| (v * 100.0).round() as i64).collect::<Vec<_>>()).collect::<Vec<_>>(),
        });
        let start = binary.len();
        let (mut ticks, mut ids) = (Vec::new(), Vec::new());
        for p in &rec.predictions {
            let Some(base) = position_at(p.id, p.tick) else {
                continue;
            };
            anyhow::ensure!(
                p.positions.len() == PREDICTION_STEPS,
                "prediction of agent {} at tick {} holds {} points (needs {PREDICTION_STEPS})",
                p.id.0,
                p.tick,
                p.positions.len()
            );
            let mut prev = cm(base, origin);
            for q in &p.positions {
                let c = cm(*q, origin);
                for k in 0..2 {
                    binary.push((c[k] - prev[k]).clamp(-32767, 32767) as i16);
                    prev[k] += i64::from(*binary.last().unwrap_or(&0));
                }
            }
            ticks.push(p.tick);
            ids.push(p.id.0);
        }
        run["pred"] = json!({"start": start, "ticks": ticks, "ids": ids});
    }
    Ok(run)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deltas_of_flat_pairs_sum_back_to_the_points() {
        let f = [100, -50, 103, -48, 90, -48];
        let d = deltas(&f);
        assert_eq!(d, vec![100, -50, 3, 2, -13, 0]);
        let mut back = vec![d[0], d[1]];
        for i in 2..d.len() {
            back.push(back[i - 2] + d[i]);
        }
        assert_eq!(back, f);
    }
}

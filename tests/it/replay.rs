//! Real AV2 logs in the closed loop (../shared): replay fidelity, the data's own overlaps, the
//! planner ego with none / cvm / snapshot, hand-overs, determinism, folder batches and errors.

use super::helpers::require_shared;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;

use crossloop_scenarios::Scenario;
use crossloop_scenarios::compare::{PredictorChoice, run_predicting};
use crossloop_scenarios::replay::{self, ReplayReport};
use crossloop_scenarios::runner::{RunOptions, RunOutput, run};
use crossloop_sim::components::AgentId;
use crossloop_sim::geometry::boxes_overlap;
use crossloop_sim::tracks::av2::{self, ObjectType, Track, TrackLog};
use glam::DVec2;

use super::helpers::{austin_map, pit_map, scenario_files, shared, snapshot_choice};

fn crossloop(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_crossloop"))
        .args(args)
        .output()
        .expect("runs")
}

/// The closed-loop scenario of `parquet` with `[replay]` keys set.
fn replayed(parquet: &Path, keys: &[(&str, toml::Value)]) -> Scenario {
    let mut s = replay::scenario_for(parquet, None).expect("scenario of the log");
    s.overrides = keys
        .iter()
        .map(|(k, v)| (format!("replay.{k}"), v.clone()))
        .collect();
    s.overridden().expect("overrides")
}

/// Each agent of the run and its logged track (the ego is the AV).
fn tracks_of<'a>(log: &'a TrackLog, r: &ReplayReport) -> BTreeMap<AgentId, &'a Track> {
    let by_name: BTreeMap<&str, &Track> = log.tracks.iter().map(|t| (t.id.as_str(), t)).collect();
    let mut out: BTreeMap<AgentId, &Track> = r
        .tracks
        .iter()
        .filter_map(|t| Some((t.id?, by_name[t.track.as_str()])))
        .collect();
    out.insert(AgentId(0), by_name["AV"]);
    out
}

/// Onsets of overlap of the logged boxes, computed here from the parquet: at every logged step
/// a track is recorded at (all but its first), pairs but pedestrian–pedestrian.
fn data_overlaps(
    log: &TrackLog,
    tracks: &BTreeMap<AgentId, &Track>,
) -> Vec<(u64, AgentId, AgentId)> {
    let (first, last) = log.steps().expect("steps");
    let half = |t: ObjectType| {
        let f = t.footprint();
        DVec2::new(0.5 * f.length_m, 0.5 * f.width_m)
    };
    let mut before = BTreeSet::new();
    let mut out = Vec::new();
    for step in first + 1..=last {
        let here: Vec<_> = tracks
            .iter()
            .filter(|(_, t)| t.states[0].timestep < step)
            .filter_map(|(id, t)| Some((*id, t.object_type, t.at(step)?)))
            .collect();
        let mut now = BTreeSet::new();
        for (i, (a, ta, sa)) in here.iter().enumerate() {
            for (b, tb, sb) in &here[i + 1..] {
                let both_walk = *ta == ObjectType::Pedestrian && *tb == ObjectType::Pedestrian;
                if !both_walk
                    && boxes_overlap(
                        (sa.position, sa.heading_rad, half(*ta)),
                        (sb.position, sb.heading_rad, half(*tb)),
                    )
                {
                    let pair = (*a.min(b), *a.max(b));
                    if !before.contains(&pair) {
                        out.push(((step - first - 1) as u64, pair.0, pair.1));
                    }
                    now.insert(pair);
                }
            }
        }
        before = now;
    }
    out.sort();
    out
}

#[test]
fn a_replayed_log_puts_every_agent_at_its_logged_state_and_collides_where_the_data_overlaps() {
    require_shared!();
    for parquet in scenario_files() {
        let s = replayed(&parquet, &[("ego", "log".into())]);
        let out = run(&s, &RunOptions::default()).expect("runs");
        let r = out.report.replay.as_ref().expect("replay report");
        let log = av2::load(&parquet).expect("log");
        let (first, last) = log.steps().expect("steps");
        assert_eq!(out.report.ticks as i64, last - first, "the whole log runs");
        let tracks = tracks_of(&log, r);
        let replayable = log.tracks.iter().filter(|t| t.states.len() >= 2).count();
        assert_eq!(out.report.agents.len(), replayable, "{}", parquet.display());
        let mut worst: f64 = 0.0;
        let mut states = 0usize;
        for a in &out.report.agents {
            let t = tracks[&a.id];
            assert_eq!(
                a.spawn_tick as i64,
                t.states[0].timestep - first,
                "{}",
                t.id
            );
            assert_eq!(
                a.positions.len(),
                t.states.len() - 1,
                "{}: every logged step",
                t.id
            );
            for (j, (p, h)) in a.positions.iter().zip(&a.headings_rad).enumerate() {
                let step = first + a.spawn_tick as i64 + j as i64 + 1;
                let logged = t.at(step).expect("logged step");
                worst = worst.max(DVec2::from_array(*p).distance(logged.position));
                assert!(
                    (h - logged.heading_rad).abs() < 1e-9,
                    "{} step {step}",
                    t.id
                );
                states += 1;
            }
        }
        assert!(
            worst <= 1e-6,
            "{}: {worst} m off the log",
            parquet.display()
        );
        let data = data_overlaps(&log, &tracks);
        let reported: Vec<(u64, AgentId, AgentId)> = r
            .logged_overlaps
            .iter()
            .map(|o| (o.tick, o.a, o.b))
            .collect();
        assert_eq!(reported, data, "the report lists the data's own overlaps");
        let hits: Vec<(u64, AgentId, AgentId)> = out
            .report
            .collisions
            .iter()
            .map(|c| (c.tick, c.a, c.b))
            .collect();
        let pairs = |v: &[(u64, AgentId, AgentId)]| -> BTreeSet<(AgentId, AgentId)> {
            v.iter().map(|(_, a, b)| (*a, *b)).collect()
        };
        assert_eq!(pairs(&hits), pairs(&data), "{}", parquet.display());
        for (tick, a, b) in &hits {
            assert!(
                data.iter()
                    .any(|(t, x, y)| (x, y) == (a, b) && t.abs_diff(*tick) <= 1),
                "collision {a:?}–{b:?} at tick {tick} is not an overlap of the data"
            );
        }
        assert!(hits.len() <= data.len());
        eprintln!(
            "{}: {} agents, {states} recorded states, max error {worst:e} m; {} collisions, {} logged overlap onsets",
            log.scenario_id,
            out.report.agents.len(),
            hits.len(),
            data.len()
        );
        if log.scenario_id.starts_with("0a1e6f0a") {
            assert_eq!(
                hits, data,
                "the motion-forecasting log: exactly the data's overlaps"
            );
        }
    }
}

#[test]
fn the_planner_ego_drives_both_logs_to_the_end_with_none_cvm_and_snapshot_choice() {
    require_shared!();
    let snapshot = snapshot_choice();
    for parquet in scenario_files() {
        let s = replayed(&parquet, &[]);
        let log = av2::load(&parquet).expect("log");
        let (first, last) = log.steps().expect("steps");
        let av = log.av().expect("AV");
        let mut ade = BTreeMap::new();
        for (name, choice) in [
            ("none", &PredictorChoice::None),
            ("cvm", &PredictorChoice::Cvm),
            ("snapshot", &snapshot),
        ] {
            let out: RunOutput = run_predicting(&s, 0, None, choice).expect("runs");
            assert_eq!(out.report.ticks as i64, last - first);
            let ego = out.log.ego().expect("ego");
            let start = out.log.state(0, ego).expect("ego at tick 0").position;
            let av1 = av.at(first + 1).expect("AV step 1").position;
            assert!(
                start.distance(av1) < 1.5,
                "{name}: the ego starts where the AV does"
            );
            let r = out.report.replay.as_ref().expect("replay");
            assert!(!r.ego_route_lanes.is_empty());
            assert!(
                out.report.safety.progress_m > 10.0,
                "{name}: the ego drives"
            );
            if name != "none" {
                assert!(
                    out.report.accuracy.predictions > 0,
                    "{name}: predictions scored"
                );
                ade.insert(name, out.report.accuracy.ade.expect("ADE"));
            }
            eprintln!(
                "{} {name}: ADE {:?} FDE {:?} over {} predictions; collisions {} (ego {}, with replayed {}), min TTC {:?}",
                log.scenario_id,
                out.report.accuracy.ade,
                out.report.accuracy.fde,
                out.report.accuracy.predictions,
                out.report.safety.collisions,
                out.report.safety.ego_collisions,
                r.ego_collisions_with_replayed,
                out.report.safety.min_ttc_s
            );
        }
        if log.scenario_id.starts_with("7fab2350") {
            assert!(
                ade["snapshot"] < ade["cvm"],
                "on real pedestrians Snapshot beats constant velocity in the loop: {ade:?}"
            );
        }
    }
}

#[test]
fn logged_vehicles_and_pedestrians_hand_over_to_the_models_after_their_logged_part() {
    require_shared!();
    let parquet = scenario_files()[0].clone();
    let log = av2::load(&parquet).expect("log");
    let (first, _) = log.steps().expect("steps");
    // The straight legs first (the headed walker, the default, below).
    let mut s = replayed(
        &parquet,
        &[
            ("agents", "reactive".into()),
            ("reactive_from_s", 2.0.into()),
        ],
    );
    s.pedestrian_model = crossloop_scenarios::format::PedestrianModelName::Legs;
    let out = run(&s, &RunOptions::default()).expect("runs");
    let r = out.report.replay.as_ref().expect("replay");
    let tracks = tracks_of(&log, r);
    let handed: Vec<_> = r
        .tracks
        .iter()
        .filter_map(|t| Some((t.id?, t.handover_tick?, t.object_type.as_str())))
        .collect();
    assert!(
        handed.iter().any(|(_, _, t)| *t == "vehicle"),
        "vehicles hand over"
    );
    assert!(
        handed.iter().any(|(_, _, t)| *t == "pedestrian"),
        "pedestrians hand over"
    );
    let mut moved_off = 0;
    for (id, tick, _) in &handed {
        assert!(*tick >= 20, "not before reactive_from_s");
        let a = out
            .report
            .agents
            .iter()
            .find(|a| a.id == *id)
            .expect("in the run");
        let t = tracks[id];
        for (j, p) in a.positions.iter().enumerate() {
            let k = a.spawn_tick + j as u64;
            let logged = t.at(first + k as i64 + 1);
            let off = logged.map_or(0.0, |l| DVec2::from_array(*p).distance(l.position));
            if k < *tick {
                assert!(off < 1e-9, "{}: replayed before its hand-over", t.id);
            } else if off > 0.5 {
                moved_off += 1;
                break;
            }
        }
    }
    assert!(
        moved_off > 0,
        "the models move agents their own way after the hand-over"
    );
    // Under the headed walker the handed-over pedestrians get walkers of their own: the same
    // log before the hand-over, other ways after it.
    let mut headed = s.clone();
    headed.pedestrian_model = crossloop_scenarios::format::PedestrianModelName::Headed;
    let h = run(&headed, &RunOptions::default()).expect("runs");
    let mut differ = 0;
    for (id, tick, kind) in &handed {
        let [a, b] = [&out, &h].map(|o| {
            o.report
                .agents
                .iter()
                .find(|a| a.id == *id)
                .expect("in both runs")
        });
        let before = (*tick - a.spawn_tick) as usize;
        assert_eq!(a.positions[..before], b.positions[..before], "{id:?}");
        if *kind == "pedestrian" && a.positions[before..] != b.positions[before..] {
            differ += 1;
        }
    }
    assert!(
        differ > 0,
        "no handed-over pedestrian walks with its own walker"
    );
}

#[test]
fn replayed_runs_are_deterministic_and_a_folder_batch_is_the_same_for_any_jobs_and_shards() {
    require_shared!();
    let parquet = scenario_files()[1].clone();
    let s = replayed(&parquet, &[("agents", "reactive-vehicles".into())]);
    let a = run_predicting(&s, 3, None, &PredictorChoice::Cvm).expect("runs");
    let b = run_predicting(&s, 3, None, &PredictorChoice::Cvm).expect("runs");
    assert_eq!(
        serde_json::to_vec(&a.report).expect("json"),
        serde_json::to_vec(&b.report).expect("json")
    );
    let dir = tempfile::tempdir().expect("tmp");
    let folder = shared("av2");
    let folder = folder.to_str().expect("utf8");
    let batch = |name: &str, extra: &[&str]| -> Vec<u8> {
        let out = dir.path().join(name);
        let o = crossloop(
            &[
                &[
                    "batch",
                    folder,
                    "--predictors",
                    "none,cvm",
                    "--seeds",
                    "1,2",
                ],
                extra,
                &["--out", out.to_str().expect("utf8")],
            ]
            .concat(),
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        std::fs::read(out).expect("written")
    };
    let one = batch("one.jsonl", &["--jobs", "1"]);
    assert_eq!(
        one.split(|b| *b == b'\n').filter(|l| !l.is_empty()).count(),
        8
    );
    assert_eq!(one, batch("two.jsonl", &["--jobs", "2"]));
    let s0 = dir.path().join("s0.jsonl");
    let s1 = dir.path().join("s1.jsonl");
    batch("s0.jsonl", &["--shard", "0/2"]);
    batch("s1.jsonl", &["--shard", "1/2"]);
    let merged = dir.path().join("merged.jsonl");
    let o = crossloop(&[
        "merge",
        s0.to_str().expect("utf8"),
        s1.to_str().expect("utf8"),
        "--out",
        merged.to_str().expect("utf8"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read(merged).expect("merged"), one);
    let text = String::from_utf8(one).expect("utf8");
    assert!(
        text.contains("\"scenario_id\":\"0a1e6f0a"),
        "per-log replay summary"
    );
}

#[test]
fn logs_with_too_few_pedestrians_near_the_av_are_skipped_and_reported() {
    require_shared!();
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("skip.jsonl");
    let junit = dir.path().join("skip.xml");
    let o = crossloop(&[
        "batch",
        shared("av2").to_str().expect("utf8"),
        "--min-pedestrians",
        "8",
        "--predictors",
        "none",
        "--out",
        out.to_str().expect("utf8"),
        "--junit",
        junit.to_str().expect("utf8"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&out).expect("written");
    let records: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).expect("json"))
        .collect();
    let skipped: Vec<&serde_json::Value> = records
        .iter()
        .filter(|r| r["skipped"].is_string())
        .collect();
    // Both logs have 7 pedestrian tracks within 20 m of the AV's path.
    assert_eq!((records.len(), skipped.len()), (2, 2), "{text}");
    assert!(skipped.iter().all(|r| {
        r["skipped"]
            .as_str()
            .is_some_and(|s| s.contains("7 pedestrians"))
    }));
    let xml = std::fs::read_to_string(&junit).expect("junit");
    assert!(
        xml.contains("skipped=\"2\"") && xml.contains("<skipped message="),
        "{xml}"
    );
    let kept = dir.path().join("kept.jsonl");
    let o = crossloop(&[
        "batch",
        shared("av2").to_str().expect("utf8"),
        "--min-pedestrians",
        "7",
        "--predictors",
        "none",
        "--out",
        kept.to_str().expect("utf8"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&kept).expect("written");
    assert!(!text.contains("\"skipped\""), "{text}");
}

#[test]
fn a_malformed_log_or_the_map_of_another_log_is_a_clear_error_naming_the_file() {
    require_shared!();
    let dir = tempfile::tempdir().expect("tmp");
    let bad: PathBuf = dir.path().join("scenario_bad.parquet");
    std::fs::write(&bad, b"PAR1 this is not parquet").expect("write");
    let o = crossloop(&[
        "run",
        bad.to_str().expect("utf8"),
        "--map",
        austin_map().to_str().expect("utf8"),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("scenario_bad.parquet") && err.contains("not a parquet file"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    let [pit_log, austin_log] = scenario_files();
    let o = crossloop(&[
        "run",
        austin_log.to_str().expect("utf8"),
        "--map",
        pit_map().to_str().expect("utf8"),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("PIT_city_47896.json") && err.contains("map of log `7fab2350"),
        "{err}"
    );
    // A map named for the right log but another city.
    let renamed = dir
        .path()
        .join("log_map_archive_7fab2350-7eaf-3b7e-a39d-6937a4c1bede____ATX_city_1.json");
    std::fs::copy(pit_map(), &renamed).expect("copy");
    let o = crossloop(&[
        "run",
        pit_log.to_str().expect("utf8"),
        "--map",
        renamed.to_str().expect("utf8"),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("ATX_city_1.json") && err.contains("a map of city ATX"),
        "{err}"
    );
    // Replay options on a scenario that replays nothing.
    let o = crossloop(&["run", "builtin:crossing_demo", "--ego", "log"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("for replayed logs"),
        "{err}"
    );
}

#[test]
fn a_child_running_out_in_real_traffic_is_hit_without_prediction_and_not_with_it() {
    require_shared!();
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("child.jsonl");
    let file = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/replay/pit_child.toml"
    );
    let o = crossloop(&[
        "batch",
        file,
        "--predictors",
        "none,cvm",
        "--seeds",
        "1",
        "--out",
        out.to_str().expect("utf8"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut hits: BTreeMap<String, u64> = BTreeMap::new();
    for line in std::fs::read_to_string(&out).expect("written").lines() {
        let r: serde_json::Value = serde_json::from_str(line).expect("json");
        assert!(
            r["replay"]["tracks"].as_u64().is_some_and(|n| n > 100),
            "{r}"
        );
        *hits
            .entry(r["predictor"].as_str().expect("name").into())
            .or_default() += r["safety"]["ego_pedestrian_collisions"]
            .as_u64()
            .expect("count");
    }
    assert!(hits["none"] > hits["cvm"], "{hits:?}");
}

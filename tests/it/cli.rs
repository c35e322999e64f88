//! The `crossloop` command line: output contracts and error messages.

use super::helpers::require_shared;
use std::process::Command;

use serde_json::Value;

use super::helpers::{pit_map, scenario_files};

fn crossloop(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_crossloop"))
        .args(args)
        .output()
        .expect("runs")
}

fn json(path: &std::path::Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("written")).expect("json")
}

#[test]
fn eval_av2_writes_summary_and_samples() {
    require_shared!();
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("eval.json");
    let [scenario, _] = scenario_files();
    let o = crossloop(&[
        "eval",
        "av2",
        "--predictor",
        "cvm",
        "--scenario",
        scenario.to_str().expect("utf8"),
        "--map",
        pit_map().to_str().expect("utf8"),
        "--out",
        out.to_str().expect("utf8"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v = json(&out);
    assert_eq!(v["summary"]["samples"], 195);
    let golden: Value = serde_json::from_str(
        &std::fs::read_to_string(super::helpers::shared(
            "snapshot/golden/7fab2350-7eaf-3b7e-a39d-6937a4c1bede.json",
        ))
        .expect("golden file"),
    )
    .expect("golden json");
    for k in ["ade", "fde"] {
        let want = golden["summary"]["distance"]["cvm"][k]
            .as_f64()
            .expect("golden CVM");
        let got = v["summary"][k].as_f64().expect("ours");
        assert!((got - want).abs() < 1e-6, "CVM {k} {got} vs golden {want}");
    }
    let s = &v["samples"][0];
    for key in ["scenario_id", "track_id", "start_timestep", "ade", "fde"] {
        assert!(!s[key].is_null(), "missing {key}");
    }
    assert_eq!(s["track_id"], "100023");
}

#[test]
fn compare_json_has_one_entry_per_run_with_the_documented_keys() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("cmp.json");
    let o = crossloop(&[
        "compare",
        "--predictors",
        "none,cvm",
        "--seeds",
        "1..2",
        "--out",
        out.to_str().expect("utf8"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v = json(&out);
    let runs = v["runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 4);
    for r in runs {
        for key in ["predictor", "seed"] {
            assert!(!r[key].is_null());
        }
        for key in ["ade", "fde", "predictions"] {
            assert!(r["accuracy"].get(key).is_some(), "accuracy.{key}");
        }
        for key in [
            "collisions",
            "impact_speed_mps",
            "min_distance_m",
            "min_ttc_s",
            "pet_s",
            "yield_violations",
            "time_to_goal_s",
        ] {
            assert!(r["safety"].get(key).is_some(), "safety.{key}");
        }
    }
    assert!(String::from_utf8_lossy(&o.stdout).contains("Δ none"));
}

#[test]
fn map_export_round_trips_every_element_and_the_inspection() {
    let dir = tempfile::tempdir().expect("tmp");
    for name in ["four_way", "straight_crosswalk"] {
        let out = dir.path().join(format!("{name}.json"));
        let o = crossloop(&["map", "export", name, "--out", out.to_str().expect("utf8")]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let built = crossloop_sim::map::builtin::load(name).expect("builtin");
        let read = crossloop_sim::map::av2::load(&out).expect("exported map loads");
        // Every lane, crossing and area, field by field (coordinates round-trip exactly).
        fn same<T: std::fmt::Debug>(name: &str, a: &[T], b: &[T]) {
            assert_eq!(a.len(), b.len(), "{name}: count");
            for (i, (x, y)) in a.iter().zip(b).enumerate() {
                assert_eq!(format!("{x:?}"), format!("{y:?}"), "{name} {i}");
            }
        }
        same("lane", &read.lanes, &built.lanes);
        same("crossing", &read.crosswalks, &built.crosswalks);
        same("area", &read.drivable_areas, &built.drivable_areas);
        // `inspect` says the same of both, apart from the source line.
        let of = |arg: &str| {
            let o = crossloop(&["map", "inspect", arg]);
            assert!(o.status.success());
            String::from_utf8_lossy(&o.stdout)
                .lines()
                .skip(1)
                .map(String::from)
                .collect::<Vec<_>>()
        };
        assert_eq!(
            of(out.to_str().expect("utf8")),
            of(&format!("builtin:{name}"))
        );
    }
}

#[test]
fn a_bad_scenario_fails_with_its_file_and_field_and_writes_nothing() {
    let dir = tempfile::tempdir().expect("tmp");
    let scenario = dir.path().join("bad.toml");
    std::fs::write(&scenario, "name = \"x\"\nmap = \"builtin:straight_crosswalk\"\nduration_s = 5.0\n[ego]\nstart = [0.0, 0.0]\ngoal = [1.0, 0.0]\nspeed_kmh = \"fast\"\n").expect("write");
    let out = dir.path().join("run.json");
    let o = crossloop(&[
        "run",
        scenario.to_str().expect("utf8"),
        "--out",
        out.to_str().expect("utf8"),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("bad.toml") && err.contains("speed_kmh"),
        "{err}"
    );
    assert!(!out.exists());
}

/// `bench predict --json --stages` prints one JSON object: the weights, the rate and the eleven
/// stages (encoders, eight decoder layers with their FLOP, output) whose times add up to about
/// a sample's time.
#[test]
fn bench_predict_json_with_stages_is_one_object() {
    let o = crossloop(&[
        "bench",
        "predict",
        "--batch",
        "3",
        "--seconds",
        "0.2",
        "--json",
        "--stages",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: Value = serde_json::from_slice(&o.stdout).expect("stdout is one JSON object");
    assert!(v["weights"].as_str().is_some_and(|w| w.contains("sha256")));
    assert!(v["samples_per_s"].as_f64().is_some_and(|r| r > 0.0));
    let stages = v["stages"].as_array().expect("stages");
    assert_eq!(stages.len(), 11);
    assert_eq!(
        stages
            .iter()
            .filter(|s| s["flop_per_sample"].as_f64().is_some_and(|f| f > 0.0))
            .count(),
        8
    );
    let us: Vec<f64> = stages
        .iter()
        .map(|s| s["us_per_sample"].as_f64().expect("time"))
        .collect();
    assert!(us.iter().all(|t| t.is_finite() && *t >= 0.0), "{us:?}");
    assert!(us.iter().sum::<f64>() > 0.0, "{us:?}");
}

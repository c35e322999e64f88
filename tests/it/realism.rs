//! `crossloop realism` on a real AV2 log: the oracle is the ceiling, constant velocity, the
//! straight-leg and the headed walker score below it, every feature is reported, the report is
//! the same for any `--jobs`, and a log without a pedestrian window, an unknown model or a bad
//! parameter file is refused; population realism of scenario pedestrians against the
//! pooled log. Needs ../shared/av2.

use std::fs;

use serde_json::Value;

use super::helpers::{crossloop, require_shared, s, scenario_files, shared};

fn models(v: &Value) -> Vec<(String, Value)> {
    v["models"]
        .as_array()
        .expect("models")
        .iter()
        .map(|m| (m["model"].as_str().expect("name").to_string(), m.clone()))
        .collect()
}

#[test]
fn on_a_real_log_the_oracle_is_the_ceiling_and_every_feature_is_scored() {
    require_shared!();
    let dir = tempfile::tempdir().expect("tmp");
    let log = shared("av2/7fab2350-7eaf-3b7e-a39d-6937a4c1bede");
    let run = |extra: &[&str], name: &str| {
        let out = dir.path().join(name);
        let o = crossloop(
            &[
                &["realism", s(&log), "--rollouts", "4", "--out", s(&out)],
                extra,
            ]
            .concat(),
        );
        let text = String::from_utf8_lossy(&o.stdout).into_owned();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        (fs::read(&out).expect("report"), text)
    };
    let (one, text) = run(&["--jobs", "1"], "one.json");
    let (two, _) = run(&["--jobs", "2"], "two.json");
    assert!(one == two, "the report depends on --jobs");
    assert!(
        text.contains("meta") && text.contains("headed÷oracle"),
        "{text}"
    );
    let (legs, _) = run(&["--model", "legs"], "legs.json");
    for (bytes, model) in [(one, "headed"), (legs, "legs")] {
        let v: Value = serde_json::from_slice(&bytes).expect("json");
        assert!(v["windows"].as_u64().is_some_and(|n| n > 10), "{v}");
        let m = models(&v);
        assert_eq!(
            m.iter().map(|(n, _)| n.as_str()).collect::<Vec<_>>(),
            [model, "cvm", "oracle"]
        );
        let meta = |name: &str| {
            m.iter()
                .find(|(n, _)| n == name)
                .and_then(|(_, v)| v["meta"].as_f64())
                .expect("meta")
        };
        for (name, model) in &m {
            let features = model["features"].as_object().expect("features");
            assert_eq!(features.len(), 7, "{name}");
            for (f, l) in features {
                let l = l.as_f64().unwrap_or_else(|| panic!("{name} {f}: {l}"));
                assert!(l > 0.0 && l <= 1.0, "{name} {f}: {l}");
            }
        }
        assert!(
            meta("oracle") > meta("cvm") && meta("oracle") > meta(model),
            "{v}"
        );
        let ratio = v["model_over_oracle"]["meta"].as_f64().expect("ratio");
        assert!((ratio - meta(model) / meta("oracle")).abs() < 1e-12);
    }
}

/// The headed walker with its built-in parameters (fitted to the two shared logs, so this is
/// in-sample: it guards the model and its take-over, not how it generalises) moves more like the
/// logged pedestrians than the straight-leg walker on every kinematic feature, and reaches 0.85
/// of the oracle's meta score.
#[test]
fn the_fitted_headed_walker_beats_the_straight_legs_and_nears_the_oracle() {
    require_shared!();
    let dir = tempfile::tempdir().expect("tmp");
    let log = shared("av2/7fab2350-7eaf-3b7e-a39d-6937a4c1bede");
    let run = |model: &str| {
        let out = dir.path().join(format!("{model}.json"));
        let o = crossloop(&["realism", s(&log), "--model", model, "--out", s(&out)]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v: Value = serde_json::from_slice(&fs::read(&out).expect("report")).expect("json");
        models(&v)
    };
    let (headed, legs) = (run("headed"), run("legs"));
    let feature = |m: &[(String, Value)], model: &str, f: &str| {
        m.iter()
            .find(|(n, _)| n == model)
            .and_then(|(_, v)| v["features"][f].as_f64())
            .unwrap_or_else(|| panic!("{model} {f}"))
    };
    for f in [
        "speed_mps",
        "accel_mps2",
        "yaw_rate_radps",
        "yaw_accel_radps2",
    ] {
        let (h, l) = (feature(&headed, "headed", f), feature(&legs, "legs", f));
        assert!(h > l, "{f}: headed {h} ≤ legs {l}");
    }
    let meta = |model: &str| {
        headed
            .iter()
            .find(|(n, _)| n == model)
            .and_then(|(_, v)| v["meta"].as_f64())
            .expect("meta")
    };
    assert!(
        meta("headed") >= 0.85 * meta("oracle"),
        "headed {} < 0.85 × oracle {}",
        meta("headed"),
        meta("oracle")
    );
}

#[test]
fn a_log_without_a_pedestrian_window_and_an_unknown_model_are_refused() {
    require_shared!();
    let [log, _] = scenario_files();
    let dir = tempfile::tempdir().expect("tmp");
    // The real log's columns with no row, its map beside it.
    let empty = super::helpers::empty_log(&log, dir.path());
    let map = super::helpers::pit_map();
    fs::copy(&map, dir.path().join(map.file_name().expect("name"))).expect("map beside");
    let o = crossloop(&["realism", s(&empty)]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("scenario_empty.parquet: no pedestrian has"),
        "{err}"
    );
    let o = crossloop(&["realism", s(&log), "--model", "straight"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--model straight: give one of headed, legs, cvm, oracle"),
        "{err}"
    );
    let params = dir.path().join("walker.toml");
    fs::write(&params, "speed_mean_mps = 1.3\nturn_tau = 0.4\n").expect("write");
    let o = crossloop(&["realism", s(&log), "--params", s(&params)]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("walker.toml:2:1") && err.contains("turn_tau"),
        "{err}"
    );
}

#[test]
fn fit_writes_a_parameter_file_that_the_realism_score_reads() {
    require_shared!();
    let dir = tempfile::tempdir().expect("tmp");
    let params = dir.path().join("walker.toml");
    let o = crossloop(&["fit", s(&shared("av2")), "--out", s(&params)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = fs::read_to_string(&params).expect("written");
    assert!(text.starts_with("# The headed walker fitted") && text.contains("speed_mean_mps"));
    let out = dir.path().join("r.json");
    let log = shared("av2/7fab2350-7eaf-3b7e-a39d-6937a4c1bede");
    let o = crossloop(&[
        "realism",
        s(&log),
        "--params",
        s(&params),
        "--rollouts",
        "2",
        "--out",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: Value = serde_json::from_slice(&fs::read(&out).expect("report")).expect("json");
    let fitted: toml::Table = toml::from_str(&text).expect("toml");
    let mean = fitted["speed_mean_mps"].as_float().expect("mean");
    assert_eq!(v["params"]["speed_mean_mps"].as_f64(), Some(mean));
}

#[test]
fn population_realism_pools_scenario_pedestrians_against_the_logs_and_plots_the_histograms() {
    require_shared!();
    let dir = tempfile::tempdir().expect("tmp");
    let log = shared("av2/7fab2350-7eaf-3b7e-a39d-6937a4c1bede");
    let run = |jobs: &str, name: &str| {
        let out = dir.path().join(name);
        let o = crossloop(&[
            "realism",
            s(&log),
            "--scenarios",
            "builtin:prediction/turner,builtin:prediction/hesitator",
            "--seeds",
            "1..2",
            "--jobs",
            jobs,
            "--out",
            s(&out),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let text = String::from_utf8_lossy(&o.stdout).into_owned();
        (fs::read(&out).expect("report"), text)
    };
    let (one, text) = run("1", "one.json");
    let (two, _) = run("2", "two.json");
    assert!(one == two, "the report depends on --jobs");
    assert!(
        text.contains("headed÷logs") && text.contains("meta"),
        "{text}"
    );
    let v: Value = serde_json::from_slice(&one).expect("json");
    let m = models(&v);
    assert_eq!(
        m.iter().map(|(n, _)| n.as_str()).collect::<Vec<_>>(),
        ["headed", "legs", "uniform", "logs"]
    );
    let meta = |name: &str| {
        m.iter()
            .find(|(n, _)| n == name)
            .and_then(|(_, v)| v["meta"].as_f64())
            .expect("meta")
    };
    // The logs' own histogram is the ceiling, the uniform one the floor.
    for model in ["headed", "legs"] {
        assert!(
            meta("logs") > meta(model) && meta(model) > meta("uniform"),
            "{model}: {v}"
        );
    }
    assert!(v["runs_per_model"].as_u64().is_some_and(|n| n >= 4), "{v}");
    let speed = &v["histograms"]["speed_mps"];
    for source in ["logs", "headed", "legs"] {
        let p: Vec<f64> = speed[source]
            .as_array()
            .expect("bins")
            .iter()
            .map(|x| x.as_f64().expect("p"))
            .collect();
        assert_eq!(p.len(), 15);
        assert!(
            (p.iter().sum::<f64>() - 1.0).abs() < 1e-9,
            "{source}: {p:?}"
        );
    }
    let plots = dir.path().join("plots");
    let report = dir.path().join("one.json");
    let o = crossloop(&["plot", s(&report), "--out-dir", s(&plots)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let svg = fs::read_to_string(plots.join("realism_speed_mps.svg")).expect("speed plot");
    assert!(svg.contains("headed") && svg.contains("logs"));
    assert_eq!(fs::read_dir(&plots).expect("plots").count(), 7);
}

#[test]
fn population_realism_refuses_a_model_that_is_no_pedestrian_model_and_stray_seeds() {
    require_shared!();
    let log = shared("av2/7fab2350-7eaf-3b7e-a39d-6937a4c1bede");
    let o = crossloop(&[
        "realism",
        s(&log),
        "--scenarios",
        "builtin:prediction/turner",
        "--model",
        "cvm",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("--model cvm: with --scenarios"), "{err}");
    let o = crossloop(&["realism", s(&log), "--seeds", "1..2"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("--seeds: seeds of scenario runs"), "{err}");
    let o = crossloop(&[
        "realism",
        s(&log),
        "--scenarios",
        "builtin:prediction/nobody",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("nobody"), "{err}");
}

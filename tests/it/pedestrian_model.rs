//! `--pedestrian-model` (and the scenario's `pedestrian_model`): the headed walker moves the
//! pedestrians that walk waypoints, deterministically, within its turning and acceleration
//! bounds where the straight legs turn on the spot; a bad name is refused.

use std::fs;

use serde_json::Value;

use super::helpers::{crossloop, ok, s};

/// The largest yaw rate (rad/s) and acceleration (m/s²) of the report's pedestrians while they
/// walk faster than 0.5 m/s.
fn pedestrian_rates(report: &Value, dt: f64) -> (f64, f64) {
    let (mut yaw, mut accel) = (0.0f64, 0.0f64);
    for a in report["agents"].as_array().expect("agents") {
        if a["kind"] != "pedestrian" {
            continue;
        }
        let p: Vec<[f64; 2]> = serde_json::from_value(a["positions"].clone()).expect("positions");
        let v: Vec<[f64; 2]> = p
            .windows(2)
            .map(|w| [(w[1][0] - w[0][0]) / dt, (w[1][1] - w[0][1]) / dt])
            .collect();
        for w in v.windows(2) {
            let (s0, s1) = (w[0][0].hypot(w[0][1]), w[1][0].hypot(w[1][1]));
            if s0 < 0.5 || s1 < 0.5 {
                continue;
            }
            let turn = (w[1][1].atan2(w[1][0]) - w[0][1].atan2(w[0][0]) + std::f64::consts::PI)
                .rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            yaw = yaw.max(turn.abs() / dt);
            accel = accel.max((s1 - s0).abs() / dt);
        }
    }
    (yaw, accel)
}

/// The bytes `crossloop ARGS --out OUT` wrote (a panic with its standard error if it failed).
fn written(out: &std::path::Path, args: &[&str]) -> Vec<u8> {
    let mut all = args.to_vec();
    all.extend(["--out", s(out)]);
    ok(&crossloop(&all));
    fs::read(out).expect("output")
}

#[test]
fn the_headed_walker_turns_within_its_bounds_where_the_legs_snap() {
    let dir = tempfile::tempdir().expect("tmp");
    let run = |model: &str, name: &str| {
        written(
            &dir.path().join(name),
            &[
                "run",
                "builtin:prediction/turner",
                "--pedestrian-model",
                model,
            ],
        )
    };
    let (one, two, legs) = (
        run("headed", "one.json"),
        run("headed", "two.json"),
        run("legs", "legs.json"),
    );
    assert!(one == two, "the same seed gives another report");
    assert!(one != legs, "the model changed nothing");
    let headed: Value = serde_json::from_slice(&one).expect("json");
    let legs: Value = serde_json::from_slice(&legs).expect("json");
    let dt = headed["dt_s"].as_f64().expect("dt");
    let (yaw_h, accel_h) = pedestrian_rates(&headed, dt);
    let (yaw_l, _) = pedestrian_rates(&legs, dt);
    // The built-in bounds: 1.99 rad/s, and 2.31 / 2.74 m/s² up and down.
    assert!(yaw_h <= 1.99 + 1e-6, "headed yaw rate {yaw_h}");
    assert!(accel_h <= 2.74 + 1e-6, "headed acceleration {accel_h}");
    assert!(yaw_l > 2.0, "the legs turn on the spot: {yaw_l}");
}

#[test]
fn an_unknown_pedestrian_model_is_refused_naming_the_key() {
    let o = crossloop(&[
        "run",
        "builtin:prediction/turner",
        "--pedestrian-model",
        "zombie",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--pedestrian-model") && err.contains("zombie"),
        "{err}"
    );
}

#[test]
fn dataset_sim_draws_its_windows_with_the_chosen_model_reproducibly() {
    let dir = tempfile::tempdir().expect("tmp");
    let make = |model: &str, name: &str| {
        written(
            &dir.path().join(name),
            &[
                "dataset",
                "sim",
                "--scenarios",
                "3",
                "--pedestrian-model",
                model,
            ],
        )
    };
    let (one, two, legs) = (
        make("headed", "one.windows"),
        make("headed", "two.windows"),
        make("legs", "legs.windows"),
    );
    assert!(one == two, "the same seed gives other windows");
    assert!(one != legs, "the model changed no window");
    let text = String::from_utf8_lossy(&one);
    assert!(
        text.contains("--pedestrian-model headed"),
        "the header names the model"
    );
}

/// A headed pedestrian that stands until its start faces its way: it walks off along its path
/// (here due north), not in whatever direction a heading of zero points, and while it waits it
/// sways on its spot by centimetres.
#[test]
fn a_headed_pedestrian_waiting_for_its_start_sways_on_its_spot_then_walks_its_way() {
    let dir = tempfile::tempdir().expect("tmp");
    let file = dir.path().join("wait.toml");
    fs::write(
        &file,
        r#"name = "wait_then_cross"
map = "builtin:straight_crosswalk"
duration_s = 12.0
seed = 3
pedestrian_model = "headed"

[ego]
start = [20.0, -1.75]
goal = [60.0, -1.75]
speed_kmh = 20.0

[[pedestrian]]
waypoints = [[100.0, -8.0], [100.0, 8.0]]
speed_kmh = 5.0
start = { when = "time", at_s = 4.0 }
"#,
    )
    .expect("scenario");
    let report: Value =
        serde_json::from_slice(&written(&dir.path().join("r.json"), &["run", s(&file)]))
            .expect("json");
    let ped = report["agents"]
        .as_array()
        .expect("agents")
        .iter()
        .find(|a| a["kind"] == "pedestrian")
        .expect("pedestrian");
    let p: Vec<[f64; 2]> = serde_json::from_value(ped["positions"].clone()).expect("positions");
    let dt = report["dt_s"].as_f64().expect("dt");
    let waiting = (3.5 / dt) as usize;
    let spot = p[..waiting]
        .iter()
        .map(|q| (q[0] - 100.0).hypot(q[1] + 8.0))
        .fold(0.0f64, f64::max);
    assert!(spot > 0.0 && spot < 0.3, "sways {spot} m while it waits");
    // It wanders about its way as the logs' walkers do (course s.d. ≈ 12°), never far off it.
    let off_path = p[waiting..]
        .iter()
        .map(|q| (q[0] - 100.0).abs())
        .fold(0.0f64, f64::max);
    assert!(
        off_path < 1.2,
        "strays {off_path} m from its northward path"
    );
    assert!(
        p.last().expect("end")[1] > -2.0,
        "it crossed: {:?}",
        p.last()
    );
}

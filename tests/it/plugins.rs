//! Bring your own planner and predictor: the examples (built by `cargo test`, run here), the
//! Python planner against its Rust twin, faulty planner peers, the registry's names, and a host
//! Bevy app embedding the plugins. Needs `python3` on the PATH.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use crossloop_scenarios::compare::{PredictorChoice, run_in_loop};
use crossloop_scenarios::library;

/// An example binary, built by `cargo test` beside this test binary's folder.
fn example(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test binary");
    let profile = exe
        .parent()
        .and_then(Path::parent)
        .expect("target/<profile>");
    let path = profile.join("examples").join(name);
    assert!(
        path.exists(),
        "{} is not built (cargo test builds the examples)",
        path.display()
    );
    path
}

fn run(program: &Path, args: &[&str]) -> Output {
    Command::new(program)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .output()
        .expect("runs")
}

fn ok(o: &Output) -> String {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

const PY_CAUTIOUS: &str = "exec:python3 clients/python/cautious.py";

/// Every number of `a` within 1e-9 of `b`'s, everything else equal.
fn close(a: &serde_json::Value, b: &serde_json::Value, at: &str) {
    use serde_json::Value::*;
    match (a, b) {
        (Number(x), Number(y)) => {
            let (x, y) = (x.as_f64().expect("f64"), y.as_f64().expect("f64"));
            assert!((x - y).abs() <= 1e-9, "{at}: {x} vs {y}");
        }
        (Array(x), Array(y)) => {
            assert_eq!(x.len(), y.len(), "{at}");
            for (i, (x, y)) in x.iter().zip(y).enumerate() {
                close(x, y, &format!("{at}[{i}]"));
            }
        }
        (Object(x), Object(y)) => {
            assert_eq!(
                x.keys().collect::<Vec<_>>(),
                y.keys().collect::<Vec<_>>(),
                "{at}"
            );
            for (k, v) in x {
                close(v, &y[k], &format!("{at}.{k}"));
            }
        }
        _ => assert_eq!(a, b, "{at}"),
    }
}

#[test]
fn the_python_planner_gives_the_runs_of_its_rust_twin() {
    let dir = tempfile::tempdir().expect("tmp");
    let bin = example("custom_planner");
    let compare = |planner: &str, name: &str| -> serde_json::Value {
        let out = dir.path().join(name);
        ok(&run(
            &bin,
            &[
                "compare",
                "builtin:prediction/accelerator",
                "--planner",
                planner,
                "--predictors",
                "none,cvm",
                "--seeds",
                "1..3",
                "--jobs",
                "2",
                "--out",
                out.to_str().expect("utf8"),
            ],
        ));
        serde_json::from_slice(&std::fs::read(&out).expect("written")).expect("json")
    };
    let rust = compare("cautious", "rust.json");
    assert_eq!(rust["planner"], "cautious");
    let runs = rust["runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 6);
    // Binary histories and predictions (the client's default), and JSON numbers.
    for peer in [PY_CAUTIOUS.to_string(), format!("{PY_CAUTIOUS} --json")] {
        let python = compare(&peer, "python.json");
        assert_eq!(python["planner"], peer.as_str());
        close(&rust["runs"], &python["runs"], &peer);
    }
    // The twin is a planner of its own: it does not drive like the built-in one.
    let builtin = {
        let out = dir.path().join("builtin.json");
        ok(&run(
            &bin,
            &[
                "compare",
                "builtin:prediction/accelerator",
                "--predictors",
                "none,cvm",
                "--seeds",
                "1..3",
                "--out",
                out.to_str().expect("utf8"),
            ],
        ));
        serde_json::from_slice::<serde_json::Value>(&std::fs::read(&out).expect("written"))
            .expect("json")
    };
    assert_eq!(builtin["planner"], "predictive");
    assert_ne!(builtin["runs"], rust["runs"]);
}

fn faulty(mode: &str, extra: &[&str]) -> String {
    super::helpers::faulty_run("--planner", "faulty_planner.py", mode, extra)
}

#[test]
fn a_planner_peer_that_crashes_hangs_or_answers_garbage_stops_the_run_naming_the_tick() {
    let named = "tick 12, agent 0: planner `exec:python3 tests/peers/faulty_planner.py";
    let err = faulty("crash", &[]);
    assert!(
        err.contains(named) && err.contains("exited") && err.contains("crashing on purpose"),
        "{err}"
    );
    let err = faulty("hang", &["--peer-timeout", "2"]);
    assert!(
        err.contains(named) && err.contains("no answer within 2.0 s"),
        "{err}"
    );
    let err = faulty("garbage", &[]);
    assert!(
        err.contains(named) && err.contains("malformed answer `{\"type\": \"command\", \"tick\":"),
        "{err}"
    );
    // NaN is not JSON: Python writes it anyway, and the answer is refused as malformed.
    let err = faulty("nan", &[]);
    assert!(
        err.contains(named) && err.contains("malformed answer"),
        "{err}"
    );
    let o = run(
        Path::new(env!("CARGO_BIN_EXE_crossloop")),
        &[
            "run",
            "builtin:crossing_demo",
            "--planner",
            "exec:/no/such/planner",
        ],
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("/no/such/planner"),
        "{err}"
    );
    let o = run(
        Path::new(env!("CARGO_BIN_EXE_crossloop")),
        &["run", "builtin:crossing_demo", "--planner", "cautious"],
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success()
            && err
                .contains("unknown planner `cautious` (known: baseline, predictive, cruise, exec:"),
        "{err}"
    );
}

#[test]
fn a_registered_predictor_runs_in_compare_and_batch_beside_exec_peers() {
    let dir = tempfile::tempdir().expect("tmp");
    let bin = example("custom_predictor");
    let out = dir.path().join("cmp.json");
    let table = ok(&run(
        &bin,
        &[
            "compare",
            "builtin:prediction/kerb_stopper",
            "--predictors",
            "cvm,damped",
            "--seeds",
            "1..2",
            "--out",
            out.to_str().expect("utf8"),
        ],
    ));
    assert!(table.contains("damped"), "{table}");
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&out).expect("written")).expect("json");
    let ade = |name: &str| {
        v["runs"]
            .as_array()
            .expect("runs")
            .iter()
            .find(|r| r["predictor"] == name && r["seed"] == 1)
            .map(|r| r["accuracy"]["ade"].as_f64().expect("ade"))
            .expect("run")
    };
    assert!(ade("damped") > 0.0 && (ade("damped") - ade("cvm")).abs() > 1e-3);
    // Batch: a registered predictor and an exec: one, with the Python planner driving.
    let jsonl = dir.path().join("b.jsonl");
    ok(&run(
        &bin,
        &[
            "batch",
            "builtin:crossing_demo",
            "--predictors",
            "damped,exec:python3 clients/python/cvm.py",
            "--planner",
            PY_CAUTIOUS,
            "--seeds",
            "1,2",
            "--out",
            jsonl.to_str().expect("utf8"),
        ],
    ));
    let text = std::fs::read_to_string(&jsonl).expect("jsonl");
    let records: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).expect("record"))
        .collect();
    assert_eq!(records.len(), 4);
    for r in &records {
        assert_eq!(r["planner"], PY_CAUTIOUS, "{r}");
        assert!(r["error"].is_null(), "{r}");
    }
    // A name the binary does not know lists the registered ones.
    let o = run(
        &bin,
        &["run", "builtin:crossing_demo", "--predictor", "dampd"],
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("known: none, cvm, snapshot, oracle, damped"),
        "{err}"
    );
}

#[test]
fn the_paired_comparison_example_runs_both_planners_on_the_same_seeds() {
    let text = ok(&run(
        &example("paired_comparison"),
        &["builtin:prediction/kerb_stopper", "1..3"],
    ));
    assert!(
        text.contains("predictive") && text.contains("cautious"),
        "{text}"
    );
    assert_eq!(
        text.lines()
            .filter(|l| l.trim_start().starts_with(['1', '2', '3']))
            .count(),
        3,
        "{text}"
    );
}

#[test]
fn a_host_app_running_the_tick_from_its_own_schedule_gives_the_run_log_of_simulation_step() {
    let dir = tempfile::tempdir().expect("tmp");
    for name in ["builtin:crossing_demo", "builtin:prediction/gap_taker"] {
        let log = dir.path().join("host.json");
        let said = ok(&run(
            &example("host_app"),
            &[name, "--log", log.to_str().expect("utf8")],
        ));
        assert!(said.contains("host frames"), "{said}");
        let scenario = library::resolve(name).expect("scenario");
        let reference =
            run_in_loop(&scenario, scenario.seed, None, &PredictorChoice::Cvm, None).expect("runs");
        assert!(!reference.log.ticks.is_empty() && !reference.log.predictions.is_empty());
        // The prediction-aware planner records the profile it chose, every tick.
        assert_eq!(reference.log.planner, "predictive");
        assert_eq!(reference.log.plans.len(), reference.log.ticks.len());
        assert!(reference.log.plans.iter().all(|p| p.speeds_mps.len() == 60));
        let want = serde_json::to_vec(&reference.log).expect("json");
        let got = std::fs::read(&log).expect("written");
        let at = got.iter().zip(&want).take_while(|(a, b)| a == b).count();
        let around = |v: &[u8]| {
            String::from_utf8_lossy(&v[at.saturating_sub(80)..(at + 80).min(v.len())]).into_owned()
        };
        assert!(
            got == want,
            "{name}: the host's run log differs from Simulation::step's at byte {at}: host …{}… step …{}…",
            around(&got),
            around(&want)
        );
    }
}

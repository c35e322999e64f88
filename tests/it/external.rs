//! External predictors over the protocol (docs/protocol.md): the Python reference client gives
//! the built-in results exactly, and a peer that crashes, hangs or answers garbage stops the run
//! with a clear error and no half-written output. Needs `python3` on the PATH.

use std::process::Command;

const CVM_PEER: &str = "exec:python3 clients/python/cvm.py";

fn crossloop(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_crossloop"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(args)
        .output()
        .expect("runs")
}

#[test]
fn the_python_constant_velocity_peer_gives_the_built_in_runs_exactly() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("cmp.json");
    for binary in [true, false] {
        let peer = if binary {
            CVM_PEER.to_string()
        } else {
            format!("{CVM_PEER} --json")
        };
        let o = crossloop(&[
            "compare",
            "builtin:prediction/accelerator",
            "--predictors",
            &format!("cvm,{peer}"),
            "--seeds",
            "1..3",
            "--jobs",
            "2",
            "--out",
            out.to_str().expect("utf8"),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&out).expect("written")).expect("json");
        let runs = v["runs"].as_array().expect("runs");
        assert_eq!(runs.len(), 6);
        for seed in 1..=3 {
            let of = |name: &str| {
                runs.iter()
                    .find(|r| r["seed"] == seed && r["predictor"] == name)
                    .unwrap_or_else(|| panic!("{name} seed {seed}"))
                    .clone()
            };
            let (own, theirs) = (of("cvm"), of(&peer));
            assert_eq!(own["safety"], theirs["safety"], "seed {seed}");
            let (mut a, mut b) = (own["accuracy"].clone(), theirs["accuracy"].clone());
            a["predictor"] = serde_json::Value::Null;
            b["predictor"] = serde_json::Value::Null;
            assert_eq!(a, b, "seed {seed}: accuracy");
            assert!(
                own["accuracy"]["predictions"]
                    .as_u64()
                    .is_some_and(|n| n > 0)
            );
        }
    }
}

fn faulty(mode: &str, extra: &[&str]) -> String {
    super::helpers::faulty_run("--predictor", "faulty.py", mode, extra)
}

#[test]
fn a_peer_that_crashes_hangs_or_answers_garbage_stops_the_run_naming_tick_and_message() {
    // The peers go wrong at the first question from tick 12 on: in the demo the pedestrian is
    // first predicted again at tick 13.
    let err = faulty("crash", &[]);
    assert!(
        err.contains("tick 13: predictor `exec:python3 tests/peers/faulty.py")
            && err.contains("exited")
            && err.contains("crashing on purpose"),
        "{err}"
    );
    let err = faulty("hang", &["--peer-timeout", "2"]);
    assert!(
        err.contains("tick 13: predictor `exec:python3 tests/peers/faulty.py")
            && err.contains("no answer within 2.0 s"),
        "{err}"
    );
    let err = faulty("garbage", &[]);
    assert!(
        err.contains("tick 13: predictor `exec:python3 tests/peers/faulty.py")
            && err.contains("malformed answer `this is not json`"),
        "{err}"
    );
    // A short trajectory: the fault names the pedestrian too.
    let err = faulty("short", &[]);
    assert!(
        err.contains("tick 13, agent 1: predictor `exec:python3 tests/peers/faulty.py")
            && err.contains("returned 5 points"),
        "{err}"
    );
    // Finite but absurd points are a fault like non-finite ones.
    let err = faulty("far", &[]);
    assert!(
        err.contains("tick 13, agent 1: predictor `exec:python3 tests/peers/faulty.py")
            && err.contains("point 1 is beyond the coordinate limit"),
        "{err}"
    );
    let o = crossloop(&[
        "run",
        "builtin:crossing_demo",
        "--predictor",
        "exec:/no/such/peer",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("/no/such/peer"),
        "{err}"
    );
}

#[test]
fn a_peer_that_never_ends_its_line_stops_the_run_at_the_line_limit() {
    // After a valid hello: the answer to tick 13 is an endless line.
    let err = faulty("endless", &[]);
    assert!(
        err.contains("tick 13: predictor `exec:python3 tests/peers/faulty.py")
            && err.contains("a line longer than the limit of 64 MiB"),
        "{err}"
    );
    // Before any hello: a program that writes without end and never a newline.
    let o = crossloop(&[
        "run",
        "builtin:crossing_demo",
        "--predictor",
        r#"exec:sh -c "tr '\000' x < /dev/zero""#,
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.code() == Some(1)
            && err.contains(
                "hello: cannot read its answer: it wrote a line longer than the limit of 64 MiB"
            ),
        "{err}"
    );
}

//! Shared helpers: paths into ../shared and small world builders.

use std::path::PathBuf;

/// Path of a file under `../shared` (tests run from the package root).
pub fn shared(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("shared")
        .join(rel)
}

/// The Pittsburgh map of the 7fab2350 log.
pub fn pit_map() -> PathBuf {
    shared(
        "av2/7fab2350-7eaf-3b7e-a39d-6937a4c1bede/log_map_archive_7fab2350-7eaf-3b7e-a39d-6937a4c1bede____PIT_city_47896.json",
    )
}

/// The original AV2 motion-forecasting map of 0a1e6f0a.
pub fn austin_map() -> PathBuf {
    shared(
        "av2/0a1e6f0a-1817-4a98-b02e-db8c9327d151/log_map_archive_0a1e6f0a-1817-4a98-b02e-db8c9327d151.json",
    )
}

/// Both scenario parquet files.
pub fn scenario_files() -> [PathBuf; 2] {
    [
        shared(
            "av2/7fab2350-7eaf-3b7e-a39d-6937a4c1bede/scenario_7fab2350-7eaf-3b7e-a39d-6937a4c1bede.parquet",
        ),
        shared(
            "av2/0a1e6f0a-1817-4a98-b02e-db8c9327d151/scenario_0a1e6f0a-1817-4a98-b02e-db8c9327d151.parquet",
        ),
    ]
}

/// Snapshot in the loop with the official main weights (fast engine).
pub fn snapshot_choice() -> crossloop_scenarios::compare::PredictorChoice {
    let m = crossloop_predictor::Snapshot::from_pth(
        &shared("snapshot/weights/snapshot_main.pth"),
        &burn::tensor::Device::flex(),
    )
    .expect("weights");
    crossloop_scenarios::compare::PredictorChoice::Snapshot(std::sync::Arc::new(
        crossloop_predictor::fast::FastSnapshot::from_model(&m),
    ))
}

/// Runs the crossing demo with a faulty peer (`flag` `--predictor` or `--planner`, the peer
/// `exec:python3 tests/peers/SCRIPT MODE 12`); returns stderr, checking that the run failed
/// without a panic and wrote no report.
pub fn faulty_run(flag: &str, script: &str, mode: &str, extra: &[&str]) -> String {
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("run.json");
    let peer = format!("exec:python3 tests/peers/{script} {mode} 12");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_crossloop"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["run", "builtin:crossing_demo", flag, &peer, "--out"])
        .arg(&out)
        .args(extra)
        .output()
        .expect("runs");
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!o.status.success(), "{mode}: {err}");
    assert!(!err.contains("panicked"), "{mode}: {err}");
    assert!(!out.exists(), "{mode}: no half-written report");
    err
}

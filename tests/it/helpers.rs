//! Shared helpers: paths into ../shared and small world builders.

use std::path::PathBuf;

/// A one-second run of the ego alone on the built-in crosswalk (`duration_s` on line 3).
pub const SHORT_SCENARIO: &str = r#"name = "short"
map = "builtin:straight_crosswalk"
duration_s = 1.0

[ego]
start = [20.0, -1.75]
goal = [190.0, -1.75]
speed_kmh = 40.0
"#;

/// Runs the `crossloop` binary in the package root, with `CROSSLOOP_WEIGHTS` unset.
pub fn crossloop(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_crossloop"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env_remove("CROSSLOOP_WEIGHTS")
        .output()
        .expect("runs")
}

/// The standard output of a run that succeeded (a panic with its standard error otherwise).
pub fn ok(o: &std::process::Output) -> String {
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "failed: {err}");
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// A UTF-8 path as text.
pub fn s(p: &std::path::Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// Path of a file under `../shared` (tests run from the package root).
pub fn shared(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("shared")
        .join(rel)
}

/// Environment variable under which a missing `../shared` fails the tests that need it (CI sets
/// it in `.ci/run`); without it they are skipped with a notice.
pub const REQUIRE_SHARED: &str = "CROSSLOOP_REQUIRE_SHARED";

/// Whether `../shared` (official weights, golden outputs, AV2 data) is here. When it is not, the
/// test `test` is skipped with a notice written to the terminal (past the test harness's output
/// capture), or fails when `CROSSLOOP_REQUIRE_SHARED=1`.
pub fn shared_present(test: &str) -> bool {
    use std::io::Write;
    let root = shared("");
    if root.join("snapshot/weights").is_dir() && root.join("av2").is_dir() {
        return true;
    }
    assert!(
        std::env::var_os(REQUIRE_SHARED).is_none_or(|v| v != "1"),
        "{test}: {} is missing and {REQUIRE_SHARED}=1: this run must not skip the tests that need it",
        root.display()
    );
    let _ = writeln!(
        std::io::stderr(),
        "SKIPPED {test}: needs ../shared (official weights, golden outputs, AV2 data), absent at {}",
        root.display()
    );
    false
}

/// Returns from the calling test, skipping it visibly, when `../shared` is absent (see
/// [`shared_present`]).
macro_rules! require_shared {
    () => {
        if !$crate::it::helpers::shared_present(concat!(module_path!(), " line ", line!())) {
            return;
        }
    };
}
pub(crate) use require_shared;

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
/// Writes `scenario_empty.parquet` in `dir`: the columns of the real log `log`, no row.
pub fn empty_log(log: &std::path::Path, dir: &std::path::Path) -> PathBuf {
    use parquet::file::properties::WriterProperties;
    use parquet::file::reader::{FileReader, SerializedFileReader};
    use parquet::file::writer::SerializedFileWriter;
    let reader =
        SerializedFileReader::new(std::fs::File::open(log).expect("open")).expect("parquet");
    let schema = reader.metadata().file_metadata().schema().clone();
    let empty = dir.join("scenario_empty.parquet");
    SerializedFileWriter::new(
        std::fs::File::create(&empty).expect("create"),
        std::sync::Arc::new(schema),
        std::sync::Arc::new(WriterProperties::builder().build()),
    )
    .and_then(|w| w.close())
    .expect("written");
    empty
}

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

//! The command line as a careless user meets it: outputs never destroy inputs, absurd arguments
//! are refused at once, closed pipes and full disks are errors and never panics.

use super::helpers::require_shared;
use std::fs;
use std::path::Path;
use std::process::{Command, Stdio};

use super::helpers::{SHORT_SCENARIO as SCENARIO, austin_map, pit_map, scenario_files, shared};

fn crossloop(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_crossloop"))
        .args(args)
        .output()
        .expect("runs")
}

/// Runs and expects a clean failure whose message contains `expect`.
fn fails_with(args: &[&str], expect: &str) {
    let o = crossloop(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{args:?} succeeded");
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    assert!(err.contains(expect), "{args:?}: `{err}` lacks `{expect}`");
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf8 path")
}

#[test]
fn an_output_that_names_an_input_or_another_output_is_refused_and_nothing_is_lost() {
    require_shared!();
    let dir = tempfile::tempdir().expect("tmp");
    let scen = dir.path().join("s.toml");
    fs::write(&scen, SCENARIO).expect("write");
    fails_with(
        &["run", s(&scen), "--out", s(&scen)],
        "would overwrite the input",
    );
    assert_eq!(fs::read_to_string(&scen).expect("kept"), SCENARIO);
    let out = dir.path().join("o.json");
    fails_with(
        &["run", s(&scen), "--out", s(&out), "--log", s(&out)],
        "two outputs",
    );
    assert!(!out.exists());
    let link = dir.path().join("link.toml");
    std::os::unix::fs::symlink(&scen, &link).expect("symlink");
    fails_with(
        &["run", s(&scen), "--out", s(&link)],
        "would overwrite the input",
    );
    assert_eq!(fs::read_to_string(&scen).expect("kept"), SCENARIO);

    let [parquet, _] = scenario_files();
    let copy = dir.path().join("scenario.parquet");
    fs::copy(&parquet, &copy).expect("copy");
    let before = fs::read(&copy).expect("read");
    eval_fails_with(&copy, &pit_map(), &copy, "would overwrite the input");
    assert_eq!(fs::read(&copy).expect("kept"), before);

    let weights = dir.path().join("w.pth");
    fs::copy(shared("snapshot/weights/snapshot_main.pth"), &weights).expect("copy");
    let before = fs::read(&weights).expect("read");
    fails_with(
        &[
            "model",
            "convert",
            "--weights",
            s(&weights),
            "--out",
            s(&weights),
        ],
        "would overwrite the input",
    );
    assert_eq!(fs::read(&weights).expect("kept"), before);
}

#[test]
fn outputs_go_through_devices_links_and_keep_modes() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().expect("tmp");
    let scen = dir.path().join("s.toml");
    fs::write(&scen, SCENARIO).expect("write");
    // A device is written through, not replaced by a regular file.
    let o = crossloop(&["run", s(&scen), "--out", "/dev/null"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!fs::metadata("/dev/null").expect("meta").is_file());
    if Path::new("/dev/full").exists() {
        fails_with(&["run", s(&scen), "--out", "/dev/full"], "/dev/full");
        assert!(!fs::metadata("/dev/full").expect("meta").is_file());
    }
    // A symlinked output: the target is replaced, the link stays; its mode is kept.
    let real = dir.path().join("real.json");
    fs::write(&real, "{}").expect("write");
    fs::set_permissions(&real, fs::Permissions::from_mode(0o604)).expect("chmod");
    let link = dir.path().join("out.json");
    std::os::unix::fs::symlink(&real, &link).expect("symlink");
    let o = crossloop(&["run", s(&scen), "--out", s(&link)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(fs::symlink_metadata(&link).expect("meta").is_symlink());
    assert!(
        fs::read_to_string(&real)
            .expect("read")
            .contains("\"scenario\"")
    );
    assert_eq!(
        fs::metadata(&real).expect("meta").permissions().mode() & 0o777,
        0o604
    );
    // A read-only output is refused, not replaced.
    fs::set_permissions(&real, fs::Permissions::from_mode(0o444)).expect("chmod");
    let before = fs::read(&real).expect("read");
    fails_with(&["run", s(&scen), "--out", s(&real)], "read-only");
    assert_eq!(fs::read(&real).expect("kept"), before);
}

#[test]
fn model_convert_writes_exactly_the_path_it_names() {
    require_shared!();
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("weights");
    let o = crossloop(&[
        "model",
        "convert",
        "--weights",
        s(&shared("snapshot/weights/snapshot_main.pth")),
        "--out",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.is_file(), "wrote {}", out.display());
    assert!(!dir.path().join("weights.bpk").exists());
    assert_eq!(
        String::from_utf8_lossy(&o.stdout).trim(),
        format!("wrote {}", out.display())
    );
    let info = crossloop(&["model", "info", "--weights", s(&out)]);
    assert!(
        info.status.success(),
        "{}",
        String::from_utf8_lossy(&info.stderr)
    );
}

#[test]
fn absurd_arguments_are_refused_at_once() {
    fails_with(
        &[
            "compare",
            "--predictors",
            "none",
            "--seeds",
            "0..18446744073709551615",
        ],
        "over the limit of 100000",
    );
    fails_with(
        &[
            "compare",
            "--predictors",
            "none",
            "--seeds",
            "1..2",
            "--jobs",
            "100000",
        ],
        "--jobs 100000",
    );
    fails_with(&["run", "--duration", "1e7"], "over the limit of 3600 s");
    fails_with(&["map", "inspect", "/dev/zero"], "not a regular file");
    fails_with(&["bench", "tick", "--agents", "10000000"], "at most 10000");
    fails_with(&["bench", "predict", "--group", "9"], "--group must be 1…8");
    fails_with(
        &["bench", "predict", "--engine", "burn", "--stages"],
        "--stages times the fast engine's stages",
    );
    let dir = tempfile::tempdir().expect("tmp");
    let scen = dir.path().join("s.toml");
    fs::write(
        &scen,
        SCENARIO.replace("builtin:straight_crosswalk", "/dev/zero"),
    )
    .expect("write");
    fails_with(&["run", s(&scen)], "not a regular file");
}

#[test]
fn a_map_with_a_huge_coordinate_is_an_error_not_a_panic() {
    let dir = tempfile::tempdir().expect("tmp");
    let map = dir.path().join("m.json");
    let o = crossloop(&["map", "export", "straight_crosswalk", "--out", s(&map)]);
    assert!(o.status.success());
    let text = fs::read_to_string(&map).expect("read");
    let i = text.find("\"x\": ").expect("a coordinate") + 5;
    let j = i + text[i..].find(',').expect("end of number");
    fs::write(&map, format!("{}1e300{}", &text[..i], &text[j..])).expect("write");
    fails_with(&["map", "inspect", s(&map)], "beyond ±10000000 m");
}

/// `eval av2` with CVM on `scenario` and `map`, writing `out`: fails with `expect`.
fn eval_fails_with(scenario: &Path, map: &Path, out: &Path, expect: &str) {
    fails_with(
        &[
            "eval",
            "av2",
            "--predictor",
            "cvm",
            "--scenario",
            s(scenario),
            "--map",
            s(map),
            "--out",
            s(out),
        ],
        expect,
    );
}

#[test]
fn eval_refuses_the_map_of_another_log() {
    require_shared!();
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("e.json");
    let [pit, _] = scenario_files();
    eval_fails_with(&pit, &austin_map(), &out, "pass the map of the same log");
    assert!(!out.exists());
    // The same map under a name that does not say its log: refused by where the tracks are.
    let renamed = dir.path().join("map.json");
    fs::copy(austin_map(), &renamed).expect("copy");
    eval_fails_with(&pit, &renamed, &out, "lie on this map");
    assert!(!out.exists());
}

#[test]
fn render_refuses_a_report_with_absurd_positions() {
    let dir = tempfile::tempdir().expect("tmp");
    let scen = dir.path().join("s.toml");
    fs::write(&scen, SCENARIO).expect("write");
    let report = dir.path().join("r.json");
    let o = crossloop(&["run", s(&scen), "--out", s(&report)]);
    assert!(o.status.success());
    let mut v: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(&report).expect("read")).expect("json");
    v["agents"][0]["positions"][0][0] = serde_json::json!(1e300);
    fs::write(&report, serde_json::to_vec(&v).expect("json")).expect("write");
    let svg = dir.path().join("r.svg");
    fails_with(
        &["render", s(&report), "--svg", s(&svg)],
        "agents.0.positions.0",
    );
    assert!(!svg.exists());
}

#[test]
fn closed_and_full_standard_output_are_errors_not_panics() {
    // The read end is closed before the child starts, so its first write fails (no race with a
    // pipe buffer that could take the whole output).
    let (reader, writer) = std::io::pipe().expect("pipe");
    drop(reader);
    let o = Command::new(env!("CARGO_BIN_EXE_crossloop"))
        .args(["map", "export", "four_way"])
        .stdout(writer)
        .stderr(Stdio::piped())
        .output()
        .expect("runs");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        !err.contains("panicked") && err.contains("standard output"),
        "{err}"
    );
    if Path::new("/dev/full").exists() {
        let o = Command::new(env!("CARGO_BIN_EXE_crossloop"))
            .args(["map", "inspect", "builtin:four_way"])
            .stdout(fs::File::create("/dev/full").expect("open /dev/full"))
            .output()
            .expect("runs");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && !err.contains("panicked"), "{err}");
    }
}

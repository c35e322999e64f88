//! The second reliability pass (issue 35): the bad inputs that still lost data, exhausted memory,
//! pointed at the wrong place or passed as valid, each as its command with exit code and message.

use std::fs;
use std::os::unix::fs::PermissionsExt;
use std::path::Path;
use std::process::Output;

use super::helpers::{
    SHORT_SCENARIO as SHORT, crossloop, pit_map, require_shared, s, scenario_files,
};

/// Runs and expects exit `code` with `expect` in the error; no panic.
fn refused(args: &[&str], code: i32, expect: &str) {
    let o = crossloop(args);
    check(args, &o, code, expect);
}

fn check(args: &[&str], o: &Output, code: i32, expect: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    assert_eq!(o.status.code(), Some(code), "{args:?}: {err}");
    assert!(err.contains(expect), "{args:?}: `{err}` lacks `{expect}`");
}

/// Bytes and permission bits of a file.
fn state(p: &Path) -> (Vec<u8>, u32) {
    let mode = fs::metadata(p).expect("meta").permissions().mode();
    (fs::read(p).expect("read"), mode)
}

#[test]
fn batch_outputs_that_are_read_only_or_hold_another_batch_are_refused_untouched() {
    let dir = tempfile::tempdir().expect("tmp");
    let p = |n: &str| dir.path().join(n);
    fs::write(p("a.toml"), SHORT).expect("write");
    fs::write(p("b.toml"), SHORT.replace("\"short\"", "\"other\"")).expect("write");
    // 1. A read-only --out is refused before anything runs; its bytes and mode stay.
    fs::write(p("ro.jsonl"), "precious\n").expect("write");
    fs::set_permissions(p("ro.jsonl"), fs::Permissions::from_mode(0o444)).expect("chmod");
    let before = state(&p("ro.jsonl"));
    refused(
        &["batch", s(&p("a.toml")), "--out", s(&p("ro.jsonl"))],
        2,
        "ro.jsonl: is read-only; not replaced",
    );
    assert_eq!(state(&p("ro.jsonl")), before);
    // 2. --resume of a file written by another batch names its first foreign record.
    let o = crossloop(&["batch", s(&p("a.toml")), "--out", s(&p("other.jsonl"))]);
    check(&["batch"], &o, 0, "");
    let before = state(&p("other.jsonl"));
    refused(
        &[
            "batch",
            s(&p("b.toml")),
            "--out",
            s(&p("other.jsonl")),
            "--resume",
        ],
        2,
        "other.jsonl: record 1 (job 0 of 1, `",
    );
    assert_eq!(state(&p("other.jsonl")), before);
    // 12. Merging empty shard outputs gives no empty "complete" results file.
    fs::write(p("empty.jsonl"), "").expect("write");
    refused(
        &[
            "merge",
            s(&p("empty.jsonl")),
            "--out",
            s(&p("merged.jsonl")),
        ],
        2,
        "empty.jsonl: no records in the shard outputs",
    );
    assert!(!p("merged.jsonl").exists());
}

#[test]
fn counts_and_durations_on_the_command_line_are_bounded_and_named() {
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("d.windows");
    let out = s(&out);
    // 4. and 6.
    refused(
        &["bench", "loop", "--pedestrians", "1000000000"],
        1,
        "--pedestrians 1000000000: must be at most 10000",
    );
    refused(
        &["bench", "loop", "--seconds", "nan"],
        1,
        "--seconds NaN: must be in (0, 3600] s",
    );
    refused(
        &["bench", "protocol", "--seconds", "inf"],
        1,
        "--seconds inf: must be in (0, 3600] s",
    );
    // 5.
    refused(
        &[
            "train",
            "--data",
            "t.windows",
            "--val",
            "v.windows",
            "--checkpoint",
            "ck",
            "--threads",
            "100000",
        ],
        1,
        "--threads 100000: must be 1…256",
    );
    refused(
        &["dataset", "sim", "--jobs", "100000", "--out", out],
        1,
        "--jobs 100000: must be 1…256",
    );
    // 11.
    refused(
        &["dataset", "sim", "--duration", "1e300", "--out", out],
        1,
        "--duration 1e300: must be 7…3600 s",
    );
    assert!(!Path::new(out).exists());
}

#[test]
fn scenario_and_map_values_that_mean_nothing_are_refused_at_their_place() {
    let dir = tempfile::tempdir().expect("tmp");
    let file = |name: &str, text: &str| {
        let p = dir.path().join(name);
        fs::write(&p, text).expect("write");
        p
    };
    // 7. A duration shorter than one tick.
    let f = file("tiny.toml", &SHORT.replace("1.0", "1e-9"));
    refused(
        &["run", s(&f)],
        1,
        "tiny.toml:3:14: duration_s: 1e-9 s is less than one tick of dt_s = 0.1 s",
    );
    // 8. NCAP points without bound.
    let ncap = format!("{SHORT}\n[ncap]\nprotocol = \"CPNA\"\nturning = false\npoints = 1e300\n");
    let f = file("ncap.toml", &ncap);
    refused(
        &["run", s(&f)],
        1,
        "ncap.points: must be a number in 0…1000",
    );
    // 9. A lane whose id is not its key.
    let map = r#"{"lane_segments":{"7":{"id":8,"left_lane_boundary":[{"x":0,"y":1},{"x":10,"y":1}],
        "right_lane_boundary":[{"x":0,"y":-1},{"x":10,"y":-1}],"lane_type":"VEHICLE"}},
        "pedestrian_crossings":{},"drivable_areas":{}}"#;
    let f = file("m.json", map);
    refused(
        &["map", "inspect", s(&f)],
        1,
        "lane_segments.7.id: id 8 differs from its key \"7\"",
    );
    // 14. A file over the limit is refused from its size, before it is read (a sparse file).
    let big = dir.path().join("big.json");
    fs::File::create(&big)
        .and_then(|f| f.set_len(300 << 20))
        .expect("sparse file");
    refused(
        &["map", "inspect", s(&big)],
        1,
        "big.json: larger than the limit of 268435456 bytes",
    );
    // 15. A pedestrian spawned on a vehicle's start: a fault, not a silently delayed vehicle.
    let text = format!(
        "{SHORT}\n[[vehicle]]\nstart = [150.0, 1.75]\ngoal = [20.0, 1.75]\nspeed_kmh = 30.0\n\n\
         [[pedestrian]]\nwaypoints = [[150.0, 1.75], [150.0, 8.0]]\nspeed_kmh = 5.0\n"
    );
    let f = file("spawn.toml", &text);
    refused(&["run", s(&f)], 1, "overlapping pedestrian");
}

#[test]
fn an_av2_log_with_the_schema_and_no_rows_is_refused() {
    require_shared!();
    // 10. The same columns as a real log, no row group.
    let [log, _] = scenario_files();
    let dir = tempfile::tempdir().expect("tmp");
    let empty = super::helpers::empty_log(&log, dir.path());
    let out = dir.path().join("eval.json");
    refused(
        &[
            "eval",
            "av2",
            "--scenario",
            s(&empty),
            "--map",
            s(&pit_map()),
            "--out",
            s(&out),
        ],
        1,
        "scenario_empty.parquet: holds no tracks (no rows): nothing to score",
    );
    assert!(!out.exists());
}

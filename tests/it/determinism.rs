//! Same seed ⇒ byte-identical reports across builds: the release binary under test and a second
//! build of the same source (examples/determinism_twin.rs under the `bench` profile: the
//! workspace crates unoptimised — the predictor at opt-level 1 — with debug assertions and
//! overflow checks, the dependencies those of release, so only the workspace crates compile)
//! give the same comparison JSON, Snapshot included.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

fn compare_json(bin: &Path, out: &Path) -> Vec<u8> {
    let o = Command::new(bin)
        .args([
            "compare",
            "--predictors",
            "none,cvm,snapshot,oracle",
            "--seeds",
            "1..2",
            "--jobs",
            "2",
            "--out",
        ])
        .arg(out)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("runs");
    assert!(
        o.status.success(),
        "{}: {}",
        bin.display(),
        String::from_utf8_lossy(&o.stderr)
    );
    std::fs::read(out).expect("written")
}

/// Builds the twin in the target folder of the binary under test and returns its path.
fn build_twin() -> PathBuf {
    let release = Path::new(env!("CARGO_BIN_EXE_crossloop"));
    let target = release
        .parent()
        .and_then(Path::parent)
        .expect("the binary lies in TARGET/release");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let o = Command::new(cargo)
        .args([
            "build",
            "--quiet",
            "--profile",
            "bench",
            "--example",
            "determinism_twin",
            "--message-format",
            "json",
            "--target-dir",
        ])
        .arg(target)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("cargo runs");
    assert!(
        o.status.success(),
        "the twin build failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|m| m["target"]["name"] == "determinism_twin")
        .find_map(|m| m["executable"].as_str().map(PathBuf::from))
        .expect("cargo names the twin's executable")
}

#[test]
fn release_and_twin_builds_give_byte_identical_reports() {
    let twin = build_twin();
    assert!(
        std::fs::read(&twin).expect("twin")
            != std::fs::read(env!("CARGO_BIN_EXE_crossloop")).expect("release"),
        "the twin is the release binary itself"
    );
    let dir = tempfile::tempdir().expect("tmp");
    let release = compare_json(
        Path::new(env!("CARGO_BIN_EXE_crossloop")),
        &dir.path().join("release.json"),
    );
    let other = compare_json(&twin, &dir.path().join("twin.json"));
    assert!(
        release == other,
        "release and twin builds disagree:\n{}\n---\n{}",
        String::from_utf8_lossy(&release),
        String::from_utf8_lossy(&other)
    );
}

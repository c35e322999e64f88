//! Same seed ⇒ byte-identical reports across builds: the release binary under test and a debug
//! (dev-profile) build of the same source give the same comparison JSON, Snapshot included.

use std::path::PathBuf;
use std::process::Command;

fn compare_json(bin: &std::path::Path, out: &std::path::Path) -> Vec<u8> {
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

#[test]
fn debug_and_release_builds_give_byte_identical_reports() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    // A dev-profile build of this checkout in its own target folder (cached between runs).
    let target = root.join("target").join("determinism");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let built = Command::new(cargo)
        .args(["build", "--quiet", "--bin", "crossloop", "--target-dir"])
        .arg(&target)
        .current_dir(&root)
        .status()
        .expect("cargo runs");
    assert!(built.success(), "dev build of crossloop failed");
    let dir = tempfile::tempdir().expect("tmp");
    let release = compare_json(
        std::path::Path::new(env!("CARGO_BIN_EXE_crossloop")),
        &dir.path().join("release.json"),
    );
    let debug = compare_json(
        &target.join("debug").join("crossloop"),
        &dir.path().join("debug.json"),
    );
    assert!(
        release == debug,
        "release and debug builds disagree:\n{}\n---\n{}",
        String::from_utf8_lossy(&release),
        String::from_utf8_lossy(&debug)
    );
}

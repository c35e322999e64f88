//! Training from the command line: simulated windows → `train` (checkpoint, resume, CSV, plot) →
//! the weights in the loop; and which weights a command uses (`--weights`, `CROSSLOOP_WEIGHTS`,
//! the embedded default), reported by name and hash.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

fn crossloop(args: &[&str], env: Option<(&str, &Path)>) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_crossloop"));
    c.args(args).current_dir(env!("CARGO_MANIFEST_DIR"));
    c.env_remove("CROSSLOOP_WEIGHTS");
    if let Some((k, v)) = env {
        c.env(k, v);
    }
    c.output().expect("runs")
}

fn ok(o: &Output) -> String {
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "failed: {err}");
    assert!(!err.contains("panicked"), "{err}");
    String::from_utf8_lossy(&o.stdout).into_owned() + &err
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// A short `train` run: batches of 16, 3 per epoch, one stage-1 epoch, then `extra`.
fn train_args<'a>(train: &'a Path, val: &'a Path, ck: &'a Path, extra: &[&'a str]) -> Vec<&'a str> {
    [
        "train",
        "--data",
        s(train),
        "--val",
        s(val),
        "--checkpoint",
        s(ck),
        "--batch-size",
        "16",
        "--max-batches",
        "3",
        "--stage1-epochs",
        "1",
    ]
    .into_iter()
    .chain(extra.iter().copied())
    .collect()
}

#[test]
fn simulated_windows_train_resume_and_drive_the_loop() {
    let dir = tempfile::tempdir().expect("tmp");
    let (train, val, ck) = (
        dir.path().join("t.windows"),
        dir.path().join("v.windows"),
        dir.path().join("ck"),
    );
    let text = ok(&crossloop(
        &["dataset", "sim", "--scenarios", "3", "--out", s(&train)],
        None,
    ));
    assert!(
        text.contains("windows to") && text.contains("standing"),
        "{text}"
    );
    // The same seed gives the same file, whatever the thread count.
    let again = dir.path().join("again.windows");
    ok(&crossloop(
        &[
            "dataset",
            "sim",
            "--scenarios",
            "3",
            "--jobs",
            "1",
            "--out",
            s(&again),
        ],
        None,
    ));
    assert_eq!(
        std::fs::read(&train).expect("read"),
        std::fs::read(&again).expect("read")
    );
    let val_text = ok(&crossloop(
        &[
            "dataset",
            "sim",
            "--scenarios",
            "1",
            "--first",
            "1000000",
            "--out",
            s(&val),
        ],
        None,
    ));
    // `dataset merge` writes the windows of both, in order; files of another feature mode are
    // refused, naming both.
    let count = |text: &str| -> usize {
        let n = text
            .split("wrote ")
            .nth(1)
            .and_then(|t| t.split(' ').next());
        n.and_then(|n| n.parse().ok()).expect("a window count")
    };
    let (n_train, n_val) = (count(&text), count(&val_text));
    let merged = dir.path().join("merged.windows");
    let text = ok(&crossloop(
        &["dataset", "merge", s(&train), s(&val), "--out", s(&merged)],
        None,
    ));
    assert_eq!(count(&text), n_train + n_val, "{text}");
    let cvm_errors = |data: &Path| -> Vec<f64> {
        let out = dir.path().join("errors.jsonl");
        ok(&crossloop(
            &[
                "eval",
                "windows",
                "--data",
                s(data),
                "--per-window",
                s(&out),
            ],
            None,
        ));
        let text = std::fs::read_to_string(&out).expect("per-window errors");
        text.lines()
            .map(|l| {
                let v: Value = serde_json::from_str(l).expect("json line");
                v["cvm_ade"].as_f64().expect("cvm ade")
            })
            .collect()
    };
    let mut both = cvm_errors(&train);
    both.extend(cvm_errors(&val));
    assert_eq!(cvm_errors(&merged), both, "the windows of both, in order");
    let official = dir.path().join("official.windows");
    ok(&crossloop(
        &[
            "dataset",
            "sim",
            "--scenarios",
            "1",
            "--mode",
            "official",
            "--out",
            s(&official),
        ],
        None,
    ));
    let refused = crossloop(
        &[
            "dataset",
            "merge",
            s(&train),
            s(&official),
            "--out",
            s(&dir.path().join("mixed.windows")),
        ],
        None,
    );
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success());
    assert!(
        err.contains(s(&train)) && err.contains(s(&official)) && err.contains("feature modes"),
        "{err}"
    );
    assert!(!dir.path().join("mixed.windows").exists());
    let with = |extra: &[&'static str]| train_args(&train, &val, &ck, extra);
    let out = ok(&crossloop(
        &with(&["--stage2-epochs", "0", "--lr", "1e-3"]),
        None,
    ));
    assert!(out.contains("epoch 1/1 stage 1  lr 1.0e-3"), "{out}");
    // A second start into the same folder is refused; --resume goes on, here with a stage 2.
    let refused = crossloop(&with(&["--stage2-epochs", "0"]), None);
    assert!(!refused.status.success());
    assert!(String::from_utf8_lossy(&refused.stderr).contains("--resume"));
    let out = ok(&crossloop(
        &with(&["--stage2-epochs", "1", "--resume", "--lr", "5e-4"]),
        None,
    ));
    assert!(
        out.contains("epoch 2/2 stage 2  lr 5.0e-4") && !out.contains("epoch 1/"),
        "{out}"
    );
    assert!(
        out.contains("short histories ADE") && out.contains("best short-history validation ADE"),
        "{out}"
    );
    let csv = std::fs::read_to_string(ck.join("epochs.csv")).expect("csv");
    assert_eq!(csv.lines().count(), 3, "{csv}");
    assert!(
        std::fs::read_to_string(ck.join("loss.svg"))
            .expect("plot")
            .contains("<svg")
    );
    // --init starts a fresh run from given weights: after three batches at a tiny rate its
    // validation ADE is near the shipped weights' (batch norm recalibrated on these few
    // windows), far from the seed's.
    let val_ade = |dir: &Path| -> f64 {
        let csv = std::fs::read_to_string(dir.join("epochs.csv")).expect("csv");
        let mut lines = csv.lines();
        let col = lines
            .next()
            .and_then(|h| h.split(',').position(|c| c == "val_ade"))
            .expect("val_ade column");
        lines
            .next()
            .and_then(|l| l.split(',').nth(col))
            .and_then(|v| v.parse().ok())
            .expect("first epoch's val_ade")
    };
    let shipped =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("predictor/weights/crossloop-sim-v4.bpk");
    let tuned = dir.path().join("tuned");
    let init = |out: &Path, weights: &Path| {
        let init = ["--stage2-epochs", "0", "--lr", "1e-6", "--init", s(weights)];
        crossloop(&train_args(&train, &val, out, &init), None)
    };
    ok(&init(&tuned, &shipped));
    let eval_shipped = |extra: &[&str]| {
        let args: Vec<&str> = [
            "eval",
            "windows",
            "--data",
            s(&val),
            "--weights",
            s(&shipped),
        ]
        .into_iter()
        .chain(extra.iter().copied())
        .collect();
        ok(&crossloop(&args, None))
    };
    let shipped_eval = eval_shipped(&[]);
    let shipped_ade: f64 = shipped_eval
        .split("snapshot  ADE ")
        .nth(1)
        .and_then(|t| t.split(' ').next())
        .and_then(|v| v.parse().ok())
        .expect("shipped ADE");
    // With two observed steps Snapshot's figure changes and constant velocity's does not; one
    // step is refused.
    let short = eval_shipped(&["--observed", "2"]);
    let line = |text: &str, name: &str| -> String {
        text.lines()
            .find(|l| l.trim_start().starts_with(name))
            .map(|l| l.split("weights").next().unwrap_or(l).to_string())
            .expect("a line")
    };
    assert!(short.contains("2 observed steps") && shipped_eval.contains("10 observed steps"));
    assert_eq!(line(&short, "cvm"), line(&shipped_eval, "cvm"));
    assert_ne!(line(&short, "snapshot"), line(&shipped_eval, "snapshot"));
    let one = crossloop(
        &["eval", "windows", "--data", s(&val), "--observed", "1"],
        None,
    );
    assert!(!one.status.success());
    let (fresh_ade, tuned_ade) = (val_ade(&ck), val_ade(&tuned));
    assert!(
        (tuned_ade - shipped_ade).abs() < 0.25 * shipped_ade && tuned_ade < 0.8 * fresh_ade,
        "tuned {tuned_ade}, shipped {shipped_ade}, from the seed {fresh_ade}"
    );
    let missing = dir.path().join("missing.pth");
    let refused = init(&dir.path().join("none"), &missing);
    assert!(!refused.status.success());
    assert!(
        String::from_utf8_lossy(&refused.stderr).contains(s(&missing)),
        "{}",
        String::from_utf8_lossy(&refused.stderr)
    );
    let best = ck.join("best.bpk");
    let per_window = dir.path().join("per_window.jsonl");
    let eval = ok(&crossloop(
        &[
            "eval",
            "windows",
            "--data",
            s(&val),
            "--weights",
            s(&best),
            "--per-window",
            s(&per_window),
        ],
        None,
    ));
    assert!(
        eval.contains("snapshot  ADE") && eval.contains("cvm       ADE"),
        "{eval}"
    );
    // One line per window, in file order, whose mean is the reported ADE.
    let lines: Vec<Value> = std::fs::read_to_string(&per_window)
        .expect("per-window errors")
        .lines()
        .map(|l| serde_json::from_str(l).expect("json line"))
        .collect();
    assert!(!lines.is_empty());
    assert!(lines.iter().enumerate().all(|(i, l)| l["index"] == i));
    let mean = lines
        .iter()
        .map(|l| l["cvm_ade"].as_f64().expect("cvm ade"))
        .sum::<f64>()
        / lines.len() as f64;
    assert!(
        eval.contains(&format!("cvm       ADE {mean:.4} m")),
        "{mean} {eval}"
    );
    assert!(
        lines
            .iter()
            .all(|l| l["motion"].is_string() && l["ade"].is_f64())
    );
    // The trained weights drive the loop, and the report names them.
    let run = dir.path().join("run.json");
    ok(&crossloop(
        &[
            "run",
            "builtin:crossing_demo",
            "--predictor",
            "snapshot",
            "--weights",
            s(&best),
            "--out",
            s(&run),
        ],
        None,
    ));
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(&run).expect("run")).expect("json");
    assert_eq!(report["weights"]["name"], s(&best));
    assert_eq!(report["weights"]["sha256"].as_str().map(str::len), Some(64));
}

#[test]
fn commands_say_which_weights_they_use() {
    let dir = tempfile::tempdir().expect("tmp");
    let run = dir.path().join("run.json");
    let text = ok(&crossloop(
        &[
            "run",
            "builtin:crossing_demo",
            "--predictor",
            "snapshot",
            "--out",
            s(&run),
        ],
        None,
    ));
    assert!(
        text.contains("snapshot weights: crossloop-sim-v4 (embedded) (sha256 "),
        "{text}"
    );
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(&run).expect("run")).expect("json");
    assert_eq!(report["weights"]["name"], "crossloop-sim-v4 (embedded)");
    let cmp = dir.path().join("cmp.json");
    ok(&crossloop(
        &[
            "compare",
            "builtin:crossing_demo",
            "--predictors",
            "cvm,snapshot",
            "--seeds",
            "1..1",
            "--out",
            s(&cmp),
        ],
        None,
    ));
    let c: Value =
        serde_json::from_str(&std::fs::read_to_string(&cmp).expect("cmp")).expect("json");
    assert!(
        c["runs"][0].get("weights").is_none(),
        "cvm runs name no weights"
    );
    assert_eq!(
        c["runs"][1]["weights"]["name"],
        "crossloop-sim-v4 (embedded)"
    );
    // CROSSLOOP_WEIGHTS replaces the default; a bad one is an error naming the variable and file.
    let info = ok(&crossloop(&["model", "info"], None));
    assert!(
        info.contains("weights: crossloop-sim-v4 (embedded)"),
        "{info}"
    );
    let missing = dir.path().join("nowhere.bpk");
    let o = crossloop(&["model", "info"], Some(("CROSSLOOP_WEIGHTS", &missing)));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("CROSSLOOP_WEIGHTS") && err.contains("nowhere.bpk"),
        "{err}"
    );
    let copy = dir.path().join("copy.bpk");
    std::fs::write(&copy, crossloop_predictor::default_weights::BYTES).expect("write");
    let info = ok(&crossloop(
        &["model", "info"],
        Some(("CROSSLOOP_WEIGHTS", &copy)),
    ));
    assert!(
        info.contains(&format!("weights: {}", copy.display())),
        "{info}"
    );
    let hash = crossloop_predictor::default_weights::sha256_hex(
        crossloop_predictor::default_weights::BYTES,
    );
    assert!(info.contains(&hash[..12]), "same bytes, same hash: {info}");
}

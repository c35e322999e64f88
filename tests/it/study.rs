//! `crossloop study`: determinism across `--jobs`, the oracle's consistency, and that the
//! prediction library tells constant velocity from the oracle.

use super::helpers::require_shared;
use std::process::Command;

use serde_json::Value;

const LIBRARY: [&str; 2] = [
    "builtin:prediction/kerb_stopper",
    "builtin:prediction/accelerator",
];

fn study(dir: &std::path::Path, paths: &[&str], jobs: &str, extra: &[&str]) -> (Vec<u8>, Value) {
    let out = dir.join(format!("study_{jobs}.json"));
    let md = dir.join(format!("study_{jobs}.md"));
    let o = Command::new(env!("CARGO_BIN_EXE_crossloop"))
        .arg("study")
        .args(paths)
        .args([
            "--predictors",
            "none,cvm,oracle",
            "--seeds",
            "1..3",
            "--jobs",
            jobs,
            "--out",
            out.to_str().expect("utf8"),
            "--md",
            md.to_str().expect("utf8"),
        ])
        .args(extra)
        .output()
        .expect("runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&md).expect("md written");
    assert!(text.contains("cvm − oracle"), "{text}");
    let bytes = std::fs::read(&out).expect("json written");
    let v = serde_json::from_slice(&bytes).expect("json");
    (bytes, v)
}

/// The paired interval of `predictor − other` on `metric` in `family`.
fn interval<'a>(
    v: &'a Value,
    family: &str,
    metric: &str,
    predictor: &str,
    other: &str,
) -> &'a Value {
    let f = v["families"]
        .as_array()
        .and_then(|fs| fs.iter().find(|f| f["family"] == family))
        .unwrap_or_else(|| panic!("no family {family}"));
    let m = f["metrics"]
        .as_array()
        .and_then(|ms| ms.iter().find(|m| m["metric"] == metric))
        .unwrap_or_else(|| panic!("no metric {metric}"));
    let p = m["predictors"]
        .as_array()
        .and_then(|ps| ps.iter().find(|p| p["predictor"] == predictor))
        .unwrap_or_else(|| panic!("no predictor {predictor}"));
    &p["versus"][other]
}

#[test]
fn study_is_identical_across_jobs_its_oracle_is_consistent_and_it_separates_cvm_from_the_oracle() {
    let dir = tempfile::tempdir().expect("tmp");
    let (one, v) = study(dir.path(), &LIBRARY, "1", &["--planning-aware"]);
    let (two, _) = study(dir.path(), &LIBRARY, "2", &["--planning-aware"]);
    assert!(one == two, "study JSON differs between --jobs 1 and 2");
    // 2 families × 9 variants × 3 predictors × 3 seeds.
    assert_eq!(v["runs"].as_array().map(Vec::len), Some(162));
    for f in v["families"].as_array().expect("families") {
        assert_eq!(
            f["oracle_consistent"],
            serde_json::json!([27, 27]),
            "{}",
            f["family"]
        );
    }
    // The kerb stopper never enters the road: constant velocity brakes for it (a false alarm,
    // paid in time), the oracle does not.
    let t = interval(&v, "pred-kerb-stopper", "time to goal s", "cvm", "oracle");
    assert!(t["lo"].as_f64().expect("lo") > 0.0, "{t}");
    let fa = interval(
        &v,
        "pred-kerb-stopper",
        "false-alarm brakes",
        "cvm",
        "oracle",
    );
    assert!(fa["lo"].as_f64().expect("lo") > 0.0, "{fa}");
    // The accelerator breaks into a run: constant velocity is late, the oracle brakes early and
    // gently.
    let d = interval(&v, "pred-accelerator", "max decel m/s²", "cvm", "oracle");
    assert!(d["lo"].as_f64().expect("lo") > 0.0, "{d}");
    // Planning-aware error: on the kerb stopper, no prediction (it stands where it is seen)
    // chooses as the truth would, constant velocity does not.
    let pa = interval(
        &v,
        "pred-kerb-stopper",
        "planning-aware error m/s²",
        "cvm",
        "none",
    );
    assert!(pa["lo"].as_f64().expect("lo") > 0.0, "{pa}");
    let runs = v["runs"].as_array().expect("runs");
    assert!(
        runs.iter()
            .all(|r| (r["predictor"] == "oracle") == r["planning_aware"].is_null())
    );
}

#[test]
fn two_prediction_families_on_the_pittsburgh_map_separate_cvm_from_the_oracle() {
    require_shared!();
    // Needs ../shared/av2 beside the checkout (the scenario files name the map there).
    let dir = tempfile::tempdir().expect("tmp");
    let av2 = concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/av2");
    // The straight legs: under the headed walker (the default) the runner's min-TTC interval
    // over these 27 pairs includes 0 (its wander spreads the runs).
    let (_, v) = study(dir.path(), &[av2], "2", &["--pedestrian-model", "legs"]);
    assert_eq!(v["runs"].as_array().map(Vec::len), Some(162));
    for f in v["families"].as_array().expect("families") {
        assert_eq!(f["errors"], 0, "{}", f["family"]);
        assert_eq!(
            f["oracle_consistent"],
            serde_json::json!([27, 27]),
            "{}",
            f["family"]
        );
    }
    // At the crosswalk, constant velocity makes the ego yield to a pedestrian who stays on the
    // kerb; the oracle drives on.
    let t = interval(&v, "pit-kerb-stopper", "time to goal s", "cvm", "oracle");
    assert!(t["lo"].as_f64().expect("lo") > 0.0, "{t}");
    // The runner: the oracle slows early, so its closest TTC is higher than constant velocity's.
    let ttc = interval(&v, "pit-accelerator", "min TTC s", "cvm", "oracle");
    assert!(ttc["hi"].as_f64().expect("hi") < 0.0, "{ttc}");
}

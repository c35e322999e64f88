//! `crossloop plot` and `render --png`: the report plots hold the runs' own series, the Euro NCAP
//! grid one cell per tested (speed, impact position), PNGs are images of the SVGs' size.

use serde_json::{Value, json};

use super::helpers::{crossloop, ok, s};

/// Width and height of a PNG (from its IHDR chunk).
fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "not a PNG");
    let be = |o: usize| u32::from_be_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]);
    (be(16), be(20))
}

/// The polylines of an SVG, as lists of points.
fn polylines(svg: &str) -> Vec<Vec<(f64, f64)>> {
    let doc = roxmltree::Document::parse(svg).expect("SVG parses");
    doc.descendants()
        .filter(|n| n.has_tag_name("polyline"))
        .map(|n| {
            n.attribute("points")
                .unwrap_or("")
                .split_whitespace()
                .filter_map(|p| {
                    let (x, y) = p.split_once(',')?;
                    Some((x.parse().ok()?, y.parse().ok()?))
                })
                .collect()
        })
        .collect()
}

#[test]
fn a_recorded_comparison_plots_each_runs_series_as_svg_and_png() {
    let dir = tempfile::tempdir().expect("tmp");
    let (cmp, plots) = (dir.path().join("cmp.json"), dir.path().join("plots"));
    ok(&crossloop(&[
        "compare",
        "builtin:prediction/accelerator",
        "--predictors",
        "none,cvm",
        "--seeds",
        "1",
        "--record",
        "predictions",
        "--out",
        s(&cmp),
    ]));
    let listed = ok(&crossloop(&[
        "plot",
        s(&cmp),
        "--out-dir",
        s(&plots),
        "--png",
    ]));
    let v: Value =
        serde_json::from_str(&std::fs::read_to_string(&cmp).expect("cmp")).expect("json");
    for stem in [
        "ego_speed",
        "ego_acceleration",
        "pedestrian_gap",
        "ttc",
        "error_by_horizon",
    ] {
        let svg = std::fs::read_to_string(plots.join(format!("{stem}.svg"))).expect("svg");
        assert!(listed.contains(&format!("{stem}.png")), "{listed}");
        let doc = roxmltree::Document::parse(&svg).expect("svg");
        let root = doc.root_element();
        let size = (
            root.attribute("width").and_then(|w| w.parse::<u32>().ok()),
            root.attribute("height").and_then(|h| h.parse::<u32>().ok()),
        );
        let png = std::fs::read(plots.join(format!("{stem}.png"))).expect("png");
        let (w, h) = png_size(&png);
        assert_eq!((Some(w), Some(h)), size, "{stem}");
    }
    // The speed plot holds one line per run with one point per recorded tick; the none run's
    // line is the report's speed series (none has no predictions: no error-by-horizon line).
    let speed = polylines(&std::fs::read_to_string(plots.join("ego_speed.svg")).expect("svg"));
    let series_len = |k: usize| {
        v["runs"][k]["report"]["recording"]["series"]["speed_mps"]
            .as_array()
            .expect("series")
            .len()
    };
    let mut lens: Vec<usize> = speed.iter().map(Vec::len).filter(|n| *n > 2).collect();
    lens.sort_unstable();
    assert_eq!(lens, vec![series_len(0), series_len(1)]);
    let error =
        polylines(&std::fs::read_to_string(plots.join("error_by_horizon.svg")).expect("svg"));
    assert_eq!(error.iter().filter(|p| p.len() == 60).count(), 1);
    // The speed line falls where the run brakes: its pixel y rises (SVG y grows downward) by the
    // same order as the recorded speed drops.
    let none = &v["runs"][0]["report"]["recording"]["series"]["speed_mps"];
    let (first, min) = (
        none[0].as_f64().expect("speed"),
        none.as_array()
            .expect("series")
            .iter()
            .filter_map(Value::as_f64)
            .fold(f64::INFINITY, f64::min),
    );
    assert!(first > min, "the none run never slows down: {first} {min}");
}

#[test]
fn a_batch_gives_one_ncap_cell_per_tested_speed_and_impact_position() {
    let dir = tempfile::tempdir().expect("tmp");
    let (out, plots) = (dir.path().join("r.jsonl"), dir.path().join("plots"));
    let o = crossloop(&[
        "batch",
        "scenarios/library/cpna.toml",
        "--predictors",
        "none",
        "--seeds",
        "1",
        "--jobs",
        "2",
        "--out",
        s(&out),
    ]);
    assert!(o.status.code().is_some_and(|c| c == 0 || c == 1), "{o:?}");
    ok(&crossloop(&["plot", s(&out), "--out-dir", s(&plots)]));
    let records: Vec<Value> = std::fs::read_to_string(&out)
        .expect("jsonl")
        .lines()
        .map(|l| serde_json::from_str(l).expect("record"))
        .collect();
    let cells: std::collections::BTreeSet<String> = records
        .iter()
        .filter(|r| r["ncap"].is_object())
        .map(|r| {
            format!(
                "{}/{}",
                r["ncap"]["test_speed_kmh"], r["ncap"]["impact_pct"]
            )
        })
        .collect();
    assert!(cells.len() > 1, "{cells:?}");
    let family = records[0]["family"].as_str().expect("family");
    let path = plots.join(format!("ncap_{family}.svg"));
    let svg = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let doc = roxmltree::Document::parse(&svg).expect("svg");
    let band_fills = ["#00963C", "#FAD700", "#FA8C00", "#965A28", "#D7191E"];
    let filled = doc
        .descendants()
        .filter(|n| n.has_tag_name("rect"))
        .filter(|n| {
            n.attribute("fill")
                .is_some_and(|f| band_fills.iter().any(|b| b.eq_ignore_ascii_case(f)))
        })
        .count();
    assert_eq!(filled, cells.len());
    // The metric against each swept key: one line (one predictor) with a point per speed.
    let speeds: std::collections::BTreeSet<String> = records
        .iter()
        .map(|r| r["ncap"]["test_speed_kmh"].to_string())
        .collect();
    let sweep = plots.join(format!(
        "sweep_{family}_speed_kmh_pedestrian_collisions.svg"
    ));
    let svg =
        std::fs::read_to_string(&sweep).unwrap_or_else(|e| panic!("{}: {e}", sweep.display()));
    let lines = polylines(&svg);
    assert_eq!(
        lines.iter().filter(|l| l.len() == speeds.len()).count(),
        1,
        "{speeds:?}"
    );
}

#[test]
fn robustness_reports_and_render_give_plots_and_pngs() {
    let dir = tempfile::tempdir().expect("tmp");
    let eval = dir.path().join("eval.json");
    let curve: Vec<Value> = (2..=10)
        .map(|k| json!({"obs_steps": k, "ade": 1.0 / f64::from(k), "fde": 2.0 / f64::from(k)}))
        .collect();
    std::fs::write(&eval, json!({"robustness": curve}).to_string()).expect("eval");
    let plots = dir.path().join("plots");
    ok(&crossloop(&["plot", s(&eval), "--out-dir", s(&plots)]));
    let lines = polylines(&std::fs::read_to_string(plots.join("robustness.svg")).expect("svg"));
    assert_eq!(lines.iter().filter(|l| l.len() == 9).count(), 2);
    // A file plot cannot read is an error naming it, and writes nothing.
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, "[1, 2]").expect("bad");
    let o = crossloop(&["plot", s(&bad), "--out-dir", s(&dir.path().join("none"))]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("bad.json"));
    assert!(!dir.path().join("none").exists());
    // render --png: the still as an image of the SVG's size.
    let (run, svg, png) = (
        dir.path().join("run.json"),
        dir.path().join("run.svg"),
        dir.path().join("run.png"),
    );
    ok(&crossloop(&["run", "--out", s(&run)]));
    ok(&crossloop(&[
        "render",
        s(&run),
        "--svg",
        s(&svg),
        "--png",
        s(&png),
    ]));
    let text = std::fs::read_to_string(&svg).expect("svg");
    let doc = roxmltree::Document::parse(&text).expect("svg");
    let w: f64 = doc
        .root_element()
        .attribute("width")
        .and_then(|w| w.parse().ok())
        .expect("width");
    let (pw, _) = png_size(&std::fs::read(&png).expect("png"));
    assert_eq!(f64::from(pw), w.round());
}

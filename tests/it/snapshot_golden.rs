//! Feature and open-loop parity against the official pipeline's outputs on the real AV2 log
//! (../shared/snapshot/golden/7fab2350-….json), recomputed from the parquet and the map.

use super::helpers::require_shared;
use std::collections::BTreeMap;

use burn::tensor::Device;
use crossloop_predictor::Snapshot;
use crossloop_predictor::eval::{Predictor, ade_fde, evaluate, predict};
use crossloop_predictor::features::windows::{Mode, WindowSample, benchmark_samples};
use crossloop_predictor::features::{MapVectors, Selection, social_matrix};
use crossloop_sim::map::av2;
use crossloop_sim::tracks;
use glam::DVec2;
use serde_json::Value;

use super::helpers::{pit_map, scenario_files, shared};

fn golden() -> Value {
    let text = std::fs::read_to_string(shared(
        "snapshot/golden/7fab2350-7eaf-3b7e-a39d-6937a4c1bede.json",
    ))
    .expect("golden");
    serde_json::from_str(&text).expect("json")
}

fn max_abs_diff<const N: usize>(got: &[[f32; N]], want: &Value) -> f64 {
    got.iter()
        .zip(want.as_array().expect("rows"))
        .flat_map(|(g, w)| {
            g.iter()
                .zip(w.as_array().expect("row"))
                .map(|(a, b)| (f64::from(*a) - b.as_f64().expect("num")).abs())
        })
        .fold(0.0, f64::max)
}

struct Fixture {
    golden: Value,
    samples: Vec<WindowSample>,
    map: MapVectors,
}

fn fixture() -> Fixture {
    let [pit, _] = scenario_files();
    let log = tracks::av2::load(&pit).expect("parquet");
    let map = MapVectors::from_map(&av2::load(&pit_map()).expect("map"));
    Fixture {
        golden: golden(),
        samples: benchmark_samples(&log, Mode::Official),
        map,
    }
}

#[test]
fn benchmark_windows_and_feature_matrices_match_the_official_pipeline() {
    require_shared!();
    let f = fixture();
    let by_key: BTreeMap<(String, i64), &WindowSample> = f
        .samples
        .iter()
        .map(|s| ((s.track_id.clone(), s.start_timestep), s))
        .collect();
    let gs = f.golden["samples"].as_array().expect("samples");
    let distance: Vec<&Value> = gs.iter().filter(|g| g["selection"] == "distance").collect();
    assert_eq!(
        f.samples.len(),
        distance.len(),
        "same number of benchmark samples"
    );
    for (sel_name, selection) in [("distance", Selection::Distance), ("risk", Selection::Risk)] {
        let mut n = 0;
        let mut social_bad: Vec<(String, i64)> = Vec::new();
        let mut map_bad: Vec<(String, i64)> = Vec::new();
        for g in gs.iter().filter(|g| g["selection"] == sel_name) {
            let key = (
                g["track_id"].as_str().expect("id").to_string(),
                g["start_timestep"].as_i64().expect("start"),
            );
            let s = by_key
                .get(&key)
                .unwrap_or_else(|| panic!("sample {key:?} not produced"));
            let origin = g["origin"].as_array().expect("origin");
            assert!(
                s.frame.origin.distance(DVec2::new(
                    origin[0].as_f64().expect("x"),
                    origin[1].as_f64().expect("y")
                )) < 1e-9
            );
            assert!((s.frame.theta - g["theta"].as_f64().expect("theta")).abs() < 1e-9);
            n += 1;
            if max_abs_diff(
                &social_matrix(&s.frame, &s.focal, &s.neighbours, selection),
                &g["social_matrix"],
            ) >= 1e-3
            {
                social_bad.push(key.clone());
            }
            if max_abs_diff(&f.map.matrix(&s.frame), &g["map_matrix"]) >= 1e-3 {
                map_bad.push(key);
            }
        }
        assert_eq!(n, 195);
        assert_eq!(
            social_bad,
            Vec::<(String, i64)>::new(),
            "{sel_name}: social matrices that differ"
        );
        // The one documented tie: rows 33/34 of (100061, 30) are one edge shared by two drivable
        // areas at exactly the same distance; the official stable sort on rotated float64
        // coordinates swaps them, ours (on world coordinates) does not.
        assert_eq!(
            map_bad,
            vec![("100061".to_string(), 30)],
            "{sel_name}: map matrices that differ"
        );
    }
}

#[test]
fn open_loop_ade_fde_match_per_sample_and_in_summary() {
    require_shared!();
    let f = fixture();
    let device = Device::flex();
    let gs = f.golden["samples"].as_array().expect("samples");
    for (sel_name, selection, key, file) in [
        ("distance", Selection::Distance, "main", "snapshot_main.pth"),
        ("risk", Selection::Risk, "risk", "snapshot_risk.pth"),
    ] {
        let model = Snapshot::from_pth(&shared(&format!("snapshot/weights/{file}")), &device)
            .expect("weights");
        let report = evaluate(
            "7fab2350",
            &Predictor::Snapshot(&model, &device),
            &f.samples,
            &f.map,
            selection,
            10,
        )
        .expect("eval");
        let by_key: BTreeMap<(String, i64), f64> = report
            .samples
            .iter()
            .map(|r| ((r.track_id.clone(), r.start_timestep), r.ade))
            .collect();
        let mut differ: Vec<(String, i64, f64, f64)> = Vec::new();
        let golden_samples: Vec<&Value> =
            gs.iter().filter(|g| g["selection"] == sel_name).collect();
        for g in &golden_samples {
            let k = (
                g["track_id"].as_str().expect("id").to_string(),
                g["start_timestep"].as_i64().expect("start"),
            );
            let want = g["outputs"][key]["ade"].as_f64().expect("ade");
            if (by_key[&k] - want).abs() >= 1e-3 {
                let ours = by_key[&k];
                differ.push((k.0, k.1, ours, want));
            }
        }
        assert_eq!(golden_samples.len(), 195);
        assert!(
            differ.is_empty(),
            "{sel_name}: per-sample ADE off by ≥ 1e-3 (track, start, ours, official): {differ:?}"
        );
        let summary = &f.golden["summary"][sel_name][key];
        let (ade, fde) = (
            summary["ade"].as_f64().expect("ade"),
            summary["fde"].as_f64().expect("fde"),
        );
        assert!(
            (report.summary.ade - ade).abs() <= 1e-4,
            "{sel_name}: ADE {} vs {ade}",
            report.summary.ade
        );
        assert!(
            (report.summary.fde - fde).abs() <= 1e-4,
            "{sel_name}: FDE {} vs {fde}",
            report.summary.fde
        );
    }
    // The constant-velocity baseline matches the golden CVM numbers.
    let cvm = evaluate(
        "7fab2350",
        &Predictor::Cvm,
        &f.samples,
        &f.map,
        Selection::Distance,
        10,
    )
    .expect("cvm");
    let want = &f.golden["summary"]["distance"]["cvm"];
    assert!(
        (cvm.summary.ade - want["ade"].as_f64().expect("ade")).abs() < 1e-6,
        "CVM ADE {}",
        cvm.summary.ade
    );
    assert!(
        (cvm.summary.fde - want["fde"].as_f64().expect("fde")).abs() < 1e-6,
        "CVM FDE {}",
        cvm.summary.fde
    );
}

#[test]
fn fewer_observations_change_the_prediction_but_keep_it_finite() {
    require_shared!();
    let f = fixture();
    let device = Device::flex();
    let model = Snapshot::from_pth(&shared("snapshot/weights/snapshot_main.pth"), &device)
        .expect("weights");
    let few = &f.samples[..8];
    let p2 = predict(
        &Predictor::Snapshot(&model, &device),
        few,
        &f.map,
        Selection::Distance,
        2,
    )
    .expect("k=2");
    let p10 = predict(
        &Predictor::Snapshot(&model, &device),
        few,
        &f.map,
        Selection::Distance,
        10,
    )
    .expect("k=10");
    let mut differs = false;
    for (a, b) in p2.iter().zip(&p10) {
        assert!(a.iter().all(|p| p.is_finite()));
        differs |= ade_fde(a, b).0 > 1e-4;
    }
    assert!(
        differs,
        "masking old observations must change some predictions"
    );
}

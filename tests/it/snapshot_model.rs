//! Model parity against the official PyTorch outputs in ../shared/snapshot/golden/model_cases.json.

use super::helpers::require_shared;
use burn::tensor::Device;
use crossloop_predictor::fast::{FastSnapshot, GROUP, Isa};
use crossloop_predictor::model::{
    MAP_COLS, MAP_ROWS, SOCIAL_COLS, SOCIAL_ROWS, SnapshotInput, SnapshotOutput,
};
use crossloop_predictor::{Snapshot, decode};
use serde_json::Value;

use super::helpers::shared;

/// Weight files and the key their outputs have in the golden files.
pub const WEIGHTS: [(&str, &str); 5] = [
    ("main", "snapshot_main.pth"),
    ("10ts", "snapshot_10ts.pth"),
    ("2ts", "snapshot_2ts.pth"),
    ("scratch", "snapshot_scratch.pth"),
    ("risk", "snapshot_risk.pth"),
];

fn matrix(v: &Value, rows: usize, cols: usize) -> Vec<f32> {
    let m = v.as_array().expect("rows");
    assert_eq!(m.len(), rows);
    m.iter()
        .flat_map(|r| {
            let r = r.as_array().expect("row");
            assert_eq!(r.len(), cols);
            r.iter()
                .map(|x| x.as_f64().expect("number") as f32)
                .collect::<Vec<_>>()
        })
        .collect()
}

#[test]
fn every_golden_case_matches_for_every_weight_file() {
    require_shared!();
    let golden: Value = serde_json::from_str(
        &std::fs::read_to_string(shared("snapshot/golden/model_cases.json")).expect("golden"),
    )
    .expect("json");
    let cases = golden["cases"].as_array().expect("cases");
    let mut input = SnapshotInput::default();
    for c in cases {
        input
            .social
            .extend(matrix(&c["social_matrix"], SOCIAL_ROWS, SOCIAL_COLS));
        input
            .map
            .extend(matrix(&c["map_matrix"], MAP_ROWS, MAP_COLS));
    }
    let device = Device::flex();
    for (key, file) in WEIGHTS {
        let model = Snapshot::from_pth(&shared(&format!("snapshot/weights/{file}")), &device)
            .expect("weights");
        let mut outputs = vec![(
            "burn".to_string(),
            model.forward(&input, &device).expect("forward"),
        )];
        for isa in Isa::available() {
            for group in [1, GROUP] {
                let fast = FastSnapshot::from_model(&model)
                    .with_isa(isa)
                    .expect("available")
                    .with_group(group);
                outputs.push((
                    format!("fast {} group {group}", isa.name()),
                    fast.forward(&input).expect("fast forward"),
                ));
            }
        }
        for (engine, out) in &outputs {
            let (raw_err, pos_err) = worst_errors(cases, key, out);
            assert!(raw_err < 1e-4, "{key} ({engine}): raw max error {raw_err}");
            assert!(
                pos_err < 1e-3,
                "{key} ({engine}): position max error {pos_err}"
            );
        }
    }
}

/// Largest raw-output and position errors over all cases.
fn worst_errors(cases: &[Value], key: &str, out: &SnapshotOutput) -> (f64, f64) {
    let (mut worst_raw, mut worst_pos) = (0.0f64, 0.0f64);
    for (i, c) in cases.iter().enumerate() {
        let want = &c["outputs"][key];
        let raw: Vec<f64> = want["raw"]
            .as_array()
            .expect("raw")
            .iter()
            .flat_map(|p| {
                p.as_array()
                    .expect("pair")
                    .iter()
                    .map(|x| x.as_f64().expect("num"))
            })
            .collect();
        let got = out.sample(i);
        assert_eq!(raw.len(), got.len());
        for (a, b) in raw.iter().zip(got) {
            worst_raw = worst_raw.max((a - f64::from(*b)).abs());
        }
        for (p, w) in decode::positions(got)
            .iter()
            .zip(want["positions"].as_array().expect("positions"))
        {
            let w = w.as_array().expect("xy");
            worst_pos = worst_pos
                .max((p.x - w[0].as_f64().expect("x")).hypot(p.y - w[1].as_f64().expect("y")));
        }
    }
    (worst_raw, worst_pos)
}

#[test]
fn corrupt_and_missing_weight_files_are_errors_naming_the_file() {
    require_shared!();
    let dir = tempfile::tempdir().expect("tmp");
    let bad = dir.path().join("garbage.pth");
    std::fs::write(&bad, b"definitely not a zip or pickle").expect("write");
    let device = Device::flex();
    let err = Snapshot::from_pth(&bad, &device)
        .expect_err("garbage")
        .to_string();
    assert!(err.contains("garbage.pth"), "{err}");
    let err = Snapshot::from_pth(&dir.path().join("absent.pth"), &device)
        .expect_err("absent")
        .to_string();
    assert!(err.contains("absent.pth"), "{err}");
    // A truncated copy of a real file.
    let real = std::fs::read(shared("snapshot/weights/snapshot_main.pth")).expect("read");
    let cut = dir.path().join("cut.pth");
    std::fs::write(&cut, &real[..real.len() / 2]).expect("write");
    let err = Snapshot::from_pth(&cut, &device)
        .expect_err("truncated")
        .to_string();
    assert!(err.contains("cut.pth"), "{err}");
}

#[test]
fn burnpack_round_trip_gives_identical_outputs() {
    require_shared!();
    let device = Device::flex();
    let model = Snapshot::from_pth(&shared("snapshot/weights/snapshot_main.pth"), &device)
        .expect("weights");
    let dir = tempfile::tempdir().expect("tmp");
    let path = dir.path().join("main.bpk");
    model.save_burnpack(&path).expect("save");
    let back = Snapshot::load(&path, &device).expect("load");
    let mut input = SnapshotInput::default();
    let mut social = [[0.0f32; SOCIAL_COLS]; SOCIAL_ROWS];
    social[0] = std::array::from_fn(|i| if i == 0 { -1.0 } else { 0.1 * i as f32 });
    let map = [[0.3f32, 0.5, 1.0, 2.0, 3.0, 4.0]; MAP_ROWS];
    input.push(&social, &map);
    let a = model.forward(&input, &device).expect("a");
    let b = back.forward(&input, &device).expect("b");
    assert_eq!(a, b);
    let err = Snapshot::load(&dir.path().join("absent.bpk"), &device)
        .expect_err("absent")
        .to_string();
    assert!(err.contains("absent.bpk"), "{err}");
}

#[test]
fn non_finite_or_ragged_inputs_are_errors_in_both_engines() {
    require_shared!();
    let device = Device::flex();
    let model = Snapshot::from_pth(&shared("snapshot/weights/snapshot_main.pth"), &device)
        .expect("weights");
    let fast = FastSnapshot::from_model(&model);
    let mut social = [[0.0f32; SOCIAL_COLS]; SOCIAL_ROWS];
    social[0][0] = -1.0;
    social[0][3] = f32::NAN;
    let mut input = SnapshotInput::default();
    input.push(&social, &[[0.0; MAP_COLS]; MAP_ROWS]);
    assert!(model.forward(&input, &device).is_err());
    assert!(fast.forward(&input).is_err());
    input.map.pop();
    let err = fast.forward(&input).expect_err("ragged").to_string();
    assert!(err.contains("batch of 1"), "{err}");
}

/// Thirteen samples with 1–4 agents and 20–92 map rows.
fn varied_batch() -> SnapshotInput {
    let mut input = SnapshotInput::default();
    for k in 0..13 {
        let mut social = [[0.0f32; SOCIAL_COLS]; SOCIAL_ROWS];
        social[0][0] = -1.0;
        for (i, row) in social.iter_mut().enumerate().take(1 + k % 4) {
            row[0] = if i == 0 { -1.0 } else { 0.6 };
            for (j, v) in row.iter_mut().enumerate().skip(1) {
                *v = ((i * 7 + j * 3 + k * 5) % 17) as f32 * 0.4 - 3.0;
            }
        }
        let mut map = [[0.0f32; MAP_COLS]; MAP_ROWS];
        for (i, row) in map.iter_mut().enumerate().take(20 + 6 * k) {
            for (j, v) in row.iter_mut().enumerate() {
                *v = ((i * 11 + j * 5 + k) % 23) as f32 * 0.7 - 7.0;
            }
        }
        input.push(&social, &map);
    }
    input
}

/// The fast engine's outputs of a sample do not depend on the group it runs in, its place there,
/// or the number of threads; the portable kernels agree with every wider path to 1e-5.
#[test]
fn fast_outputs_do_not_depend_on_grouping_threads_or_kernels() {
    let (m, _) =
        crossloop_predictor::default_weights::load(&Device::flex()).expect("embedded weights");
    let input = varied_batch();
    let alone: Vec<f32> = (0..input.len())
        .flat_map(|i| {
            let one = SnapshotInput {
                social: input.social[i * SOCIAL_ROWS * SOCIAL_COLS..][..SOCIAL_ROWS * SOCIAL_COLS]
                    .to_vec(),
                map: input.map[i * MAP_ROWS * MAP_COLS..][..MAP_ROWS * MAP_COLS].to_vec(),
            };
            FastSnapshot::from_model(&m).forward(&one).expect("one").raw
        })
        .collect();
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        for group in [1, 3, GROUP] {
            let fast = FastSnapshot::from_model(&m).with_group(group);
            let out = pool.install(|| fast.forward(&input)).expect("batch");
            assert_eq!(out.raw, alone, "group {group}, {threads} threads");
        }
    }
    for isa in Isa::available() {
        let out = FastSnapshot::from_model(&m)
            .with_isa(isa)
            .expect("available")
            .forward(&input)
            .expect("batch");
        let worst = out
            .raw
            .iter()
            .zip(&alone)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "{}: {worst}", isa.name());
    }
}

/// The stage profile times every stage (the encoders, each of the eight decoder layers with its
/// FLOP, the output layer) and gives exactly the outputs of the unprofiled engine.
#[test]
fn profiling_times_every_stage_and_changes_no_output() {
    let (m, _) =
        crossloop_predictor::default_weights::load(&Device::flex()).expect("embedded weights");
    let input = varied_batch();
    let fast = FastSnapshot::from_model(&m);
    let plain = fast.forward(&input).expect("forward");
    let (profiled, profile) = fast.profile(&input).expect("profile");
    assert_eq!(profiled.raw, plain.raw);
    assert_eq!(profile.samples, input.len());
    assert_eq!(profile.stages.len(), 2 + 8 + 1);
    assert!(
        profile
            .stages
            .iter()
            .all(|s| s.seconds.is_finite() && s.seconds >= 0.0)
    );
    assert!(profile.stages.iter().map(|s| s.seconds).sum::<f64>() > 0.0);
    let decoder = &profile.stages[2..10];
    assert!(decoder.iter().all(|s| s.flop.is_some_and(|f| f > 0.0)));
    assert_eq!(
        decoder
            .iter()
            .filter(|s| s.name.contains("Winograd"))
            .count(),
        7
    );
    assert!(decoder[7].name.starts_with("conv 8→1 3×3, direct"));
    // conv 32→32 on 36 × 36 by F(6×6, 3×3): 36 tiles of 8 × 8 products of 32 × 32 channels.
    assert!(
        decoder[4]
            .name
            .starts_with("conv 32→32 3×3, Winograd F(6×6, 3×3)")
    );
    assert_eq!(decoder[4].flop, Some(2.0 * (36 * 64 * 32 * 32) as f64));
}

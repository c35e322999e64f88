//! Shared helpers: paths into ../shared and small world builders.

use std::path::PathBuf;

/// Path of a file under `../shared` (tests run from the package root).
pub fn shared(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("shared")
        .join(rel)
}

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

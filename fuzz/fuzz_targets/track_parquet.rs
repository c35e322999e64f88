//! AV2 scenario parquet: load and cut benchmark windows; errors are fine, panics are not.
#![no_main]

use crossloop_predictor::features::windows::{Mode, benchmark_samples};
use crossloop_sim::tracks::av2;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = std::env::temp_dir().join(format!("crossloop-fuzz-{}.parquet", std::process::id()));
    if std::fs::write(&path, data).is_err() {
        return;
    }
    if let Ok(log) = av2::load(&path) {
        let _ = benchmark_samples(&log, Mode::Official);
        let _ = benchmark_samples(&log, Mode::Causal);
    }
});

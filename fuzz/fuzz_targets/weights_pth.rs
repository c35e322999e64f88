//! PyTorch `.pth` weights: load into the network; errors are fine, panics are not.
#![no_main]

use burn::tensor::Device;
use crossloop_predictor::Snapshot;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = std::env::temp_dir().join(format!("crossloop-fuzz-{}.pth", std::process::id()));
    if std::fs::write(&path, data).is_err() {
        return;
    }
    let _ = Snapshot::from_pth(&path, &Device::flex());
});

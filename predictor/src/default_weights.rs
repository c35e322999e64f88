//! The project's own Snapshot weights, trained with `crossloop train` on simulated windows
//! (`predictor/MODEL_CARD.md`) and embedded in the binary, and the identity (name + SHA-256) every
//! command reports for the weights it uses.

use std::path::Path;

use burn::tensor::Device;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::error::PredictorError;
use crate::model::Snapshot;

/// Name of the embedded weights.
pub const NAME: &str = "crossloop-sim-v4";

/// The embedded weights (burnpack).
pub const BYTES: &[u8] = include_bytes!("../weights/crossloop-sim-v4.bpk");

/// Which weights a run used.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct WeightsId {
    /// The embedded weights' name, or the file's path.
    pub name: String,
    /// SHA-256 of the weight file's bytes (hex).
    pub sha256: String,
}

impl std::fmt::Display for WeightsId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} (sha256 {})",
            self.name,
            &self.sha256[..self.sha256.len().min(12)]
        )
    }
}

/// SHA-256 of `bytes`, hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// The embedded weights and their identity.
pub fn load(device: &Device) -> Result<(Snapshot, WeightsId), PredictorError> {
    let model = Snapshot::from_burnpack_bytes(BYTES.to_vec(), Path::new(NAME), device)?;
    Ok((
        model,
        WeightsId {
            name: format!("{NAME} (embedded)"),
            sha256: sha256_hex(BYTES),
        },
    ))
}

/// Weights from a file (`.pth` or burnpack) and their identity.
pub fn load_file(path: &Path, device: &Device) -> Result<(Snapshot, WeightsId), PredictorError> {
    let model = Snapshot::load(path, device)?;
    let bytes = std::fs::read(path).map_err(|e| PredictorError::WeightFile {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    Ok((
        model,
        WeightsId {
            name: path.display().to_string(),
            sha256: sha256_hex(&bytes),
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_embedded_weights_load_and_are_finite() {
        let (model, id) = load(&Device::flex()).expect("embedded weights load");
        assert!(model.first_non_finite().is_none());
        assert_eq!(id.sha256.len(), 64);
        assert!(
            id.to_string()
                .starts_with("crossloop-sim-v4 (embedded) (sha256 ")
        );
    }
}

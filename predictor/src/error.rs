//! Errors of the predictor crate; each names the file and the tensor or sample.

use std::path::PathBuf;

/// Errors of loading weights, building features or evaluating.
#[derive(Debug, thiserror::Error)]
pub enum PredictorError {
    /// The weight file cannot be read as a PyTorch state dict.
    #[error("{path}: not a readable PyTorch state dict: {message}")]
    WeightFile {
        /// The file.
        path: PathBuf,
        /// What the reader said.
        message: String,
    },
    /// A tensor the network needs is not in the file.
    #[error("{path}: missing tensor `{tensor}`")]
    MissingTensor {
        /// The file.
        path: PathBuf,
        /// The tensor's state-dict name.
        tensor: String,
    },
    /// A tensor has the wrong shape, dtype or non-finite values.
    #[error("{path}: tensor `{tensor}`: {message}")]
    BadTensor {
        /// The file.
        path: PathBuf,
        /// The tensor's state-dict name.
        tensor: String,
        /// What is wrong.
        message: String,
    },
    /// The file holds tensors this network does not know.
    #[error("{path}: unexpected tensors {names:?}")]
    UnexpectedTensors {
        /// The file.
        path: PathBuf,
        /// Their names.
        names: Vec<String>,
    },
    /// An external predictor could not be started, or went wrong (crashed, hung, malformed).
    #[error("{0}")]
    External(String),
    /// An input feature matrix is malformed.
    #[error("input: {0}")]
    Input(String),
    /// The network produced NaN or infinity (the weights are broken, or the input is absurd).
    #[error("network output of sample {sample} is not finite (NaN or infinity)")]
    NonFiniteOutput {
        /// Index of the sample in its batch.
        sample: usize,
    },
    /// A predictor in the loop failed or returned an unusable prediction.
    #[error("predictor `{predictor}`: {message}")]
    Predict {
        /// The predictor's name.
        predictor: String,
        /// What went wrong.
        message: String,
    },
    /// The engine cannot run as asked on this machine.
    #[error("{0}")]
    Unsupported(String),
    /// An error from the sim crate (map or track log).
    #[error(transparent)]
    Sim(#[from] crossloop_sim::SimError),
}

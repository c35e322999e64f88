//! The Snapshot pedestrian trajectory predictor (burn), its official feature extraction, AV2
//! open-loop evaluation, and the constant-velocity baseline.
//!
//! Snapshot: Uhlemann et al., "Snapshot: Towards Application-centered Models for Pedestrian
//! Trajectory Prediction in Urban Traffic Environments", WACV workshops 2025. Weights: the
//! project's own, trained in burn and embedded ([`default_weights`]), or the official PyTorch
//! state dicts, loaded directly.

pub mod cvm;
pub mod decode;
pub mod default_weights;
pub mod error;
pub mod eval;
pub mod external;
pub mod fast;
pub mod features;
pub mod model;
pub mod plugin;
pub mod train;
pub mod weights;

pub use error::PredictorError;
pub use model::{Snapshot, SnapshotOutput};

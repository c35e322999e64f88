//! Agent behaviours and kinematics, and the per-tick spatial grid they share.

pub mod crossing;
pub mod exit;
mod grid;
pub mod junction;
pub mod kinematics;
pub mod lane_change;
pub mod pedestrian;
pub mod replay;
pub mod route;
pub mod sidewalk;
pub mod trigger;
pub mod vehicle;
pub mod walker;

pub use grid::{AgentGrid, GridEntry, Near, index_agents};

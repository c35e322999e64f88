//! Official Snapshot preprocessing, agent-centric: the agent frame, the 8 × 21 social matrix,
//! the 100 × 6 map matrix, and the AV2 benchmark windows.

pub mod frame;
pub mod map;
pub mod social;
pub mod windows;

pub use frame::AgentFrame;
pub use map::MapVectors;
pub use social::{FocalTrack, Neighbour, Selection, social_matrix};

//! crossloop world: maps, agents, physics, perception, metrics and the interface components.
//!
//! The tick is one run of the [`SimTick`] schedule. Its phases are the [`TickSystems`] sets,
//! chained in exactly one place ([`SimPlugin`]); other crates only add systems `.in_set(…)`.

pub mod agents;
pub mod components;
pub mod error;
pub mod fault;
pub mod geometry;
pub mod limits;
pub mod map;
pub mod metrics;
pub mod peer;
pub mod perception;
pub mod physics;
pub mod profile;
pub mod realism;
pub mod record;
pub mod tracks;
pub mod world;
pub mod xml;

pub use error::SimError;
pub use world::{SimConfig, SimPlugin, SimTick, Simulation, TickSystems};

/// Items most users of the crate need.
pub mod prelude {
    pub use crate::components::*;
    pub use crate::map::RoadMap;
    pub use crate::world::spawn::{EgoSpec, PedestrianSpec, SpawnQueue, VehicleSpec};
    pub use crate::world::{Clock, SimConfig, SimPlugin, SimRng, SimTick, Simulation, TickSystems};
}

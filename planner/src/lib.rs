//! crossloop ego planners. Each reads the ego's state, its route and *observed* agents (never
//! the truth) and writes the ego's [`EgoCommand`](crossloop_sim::components::EgoCommand) in the
//! Planning phase.

pub mod baseline;

use bevy_app::{App, Plugin};
use bevy_ecs::schedule::IntoScheduleConfigs;
use crossloop_sim::{SimTick, TickSystems};

pub use baseline::BaselinePlanner;

/// Adds the ego planner to the Planning phase.
#[derive(Clone, Debug, Default)]
pub struct PlannerPlugin {
    /// Planner settings.
    pub baseline: BaselinePlanner,
}

impl Plugin for PlannerPlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(self.baseline.clone())
            .add_systems(SimTick, baseline::plan.in_set(TickSystems::Planning));
    }
}

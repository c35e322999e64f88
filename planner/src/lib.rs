//! crossloop ego planners. Each reads the ego's state, its route and *observed* agents (never
//! the truth) and writes the ego's [`EgoCommand`](crossloop_sim::components::EgoCommand) in the
//! Planning phase.

pub mod baseline;
pub mod cruise;
pub mod following;
pub mod predictive;

use bevy_app::{App, Plugin};
use bevy_ecs::schedule::IntoScheduleConfigs;
use crossloop_sim::{SimTick, TickSystems};

pub use baseline::BaselinePlanner;
pub use following::Following;
pub use predictive::PredictivePlanner;

/// Which planner drives the ego.
#[derive(Clone, Debug, PartialEq)]
pub enum PlannerKind {
    /// Pure pursuit + IDM on current observations.
    Baseline(BaselinePlanner),
    /// Speed profiles checked against predicted pedestrian positions.
    Predictive(PredictivePlanner),
    /// Holds the cruise speed and reacts to nothing (no AEB).
    Cruise,
}

impl Default for PlannerKind {
    fn default() -> Self {
        PlannerKind::Baseline(BaselinePlanner::default())
    }
}

/// Adds the ego planner to the Planning phase.
#[derive(Clone, Debug, Default)]
pub struct PlannerPlugin {
    /// Planner and its settings.
    pub planner: PlannerKind,
}

impl Plugin for PlannerPlugin {
    fn build(&self, app: &mut App) {
        match &self.planner {
            PlannerKind::Baseline(cfg) => {
                app.insert_resource(cfg.clone())
                    .add_systems(SimTick, baseline::plan.in_set(TickSystems::Planning));
            }
            PlannerKind::Predictive(cfg) => {
                app.insert_resource(cfg.clone())
                    .add_systems(SimTick, predictive::plan.in_set(TickSystems::Planning));
            }
            PlannerKind::Cruise => {
                app.add_systems(SimTick, cruise::plan.in_set(TickSystems::Planning));
            }
        }
    }
}

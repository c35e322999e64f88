//! crossloop scenarios: the scenario file format, the built-in scenario library and the runner.
//! The format has no ECS dependency; the runner turns a scenario into spawn requests.

pub mod batch;
pub mod builder;
pub mod compare;
pub mod crowd;
pub mod dataset;
pub mod format;
pub mod library;
pub mod ncap;
pub mod osc;
pub mod planning_aware;
pub mod recording;
pub mod registry;
pub mod replay;
pub mod runner;
pub mod soak;
pub mod study;
pub mod verdict;
pub mod walk_on;
pub mod walker_params;

pub use format::{Scenario, ScenarioError};
pub use registry::Registry;
pub use runner::{PlannerChoice, RunOptions, RunOutput, RunReport, run};

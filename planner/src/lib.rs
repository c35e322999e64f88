//! crossloop ego planners. Each reads the ego's state, its route and *observed* agents (never
//! the truth) through the [`Planner`] interface and answers the ego's
//! [`EgoCommand`](crossloop_sim::components::EgoCommand) in the Planning phase.

pub mod baseline;
pub mod cruise;
pub mod external;
pub mod following;
pub mod host;
pub mod interface;
pub mod predictive;
pub mod probe;

use std::sync::Arc;

pub use baseline::BaselinePlanner;
pub use cruise::CruisePlanner;
pub use following::Following;
pub use host::{ActivePlanner, PlannerPlugin};
pub use interface::{EgoView, Plan, Planner, PlannerError, PlanningScene, SeenAgent};
pub use predictive::PredictivePlanner;

/// Makes a fresh planner for one run.
pub type MakePlanner = dyn Fn() -> Result<Box<dyn Planner>, PlannerError> + Send + Sync;

/// A planner registered by name: a factory called once per run.
#[derive(Clone)]
pub struct NamedPlanner {
    /// The name it is chosen by.
    pub name: Arc<str>,
    /// Makes one.
    pub make: Arc<MakePlanner>,
}

impl std::fmt::Debug for NamedPlanner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "NamedPlanner({})", self.name)
    }
}

/// Planners are the same when their names are.
impl PartialEq for NamedPlanner {
    fn eq(&self, other: &Self) -> bool {
        self.name == other.name
    }
}

/// Which planner drives the ego.
#[derive(Clone, Debug, PartialEq)]
pub enum PlannerKind {
    /// Pure pursuit + IDM on current observations.
    Baseline(BaselinePlanner),
    /// Speed profiles checked against predicted pedestrian positions.
    Predictive(PredictivePlanner),
    /// Holds the cruise speed and reacts to nothing (no AEB).
    Cruise,
    /// A planner in another process (`exec:…`), started once per run.
    External(crossloop_sim::peer::PeerSpec),
    /// A planner of the user's, made by its factory.
    Custom(NamedPlanner),
}

impl Default for PlannerKind {
    fn default() -> Self {
        PlannerKind::Baseline(BaselinePlanner::default())
    }
}

impl PlannerKind {
    /// The name written in reports.
    pub fn name(&self) -> String {
        match self {
            PlannerKind::Baseline(_) => "baseline".into(),
            PlannerKind::Predictive(_) => "predictive".into(),
            PlannerKind::Cruise => "cruise".into(),
            PlannerKind::External(spec) => spec.label(),
            PlannerKind::Custom(p) => p.name.to_string(),
        }
    }

    /// A planner for one run on the map named `map` (an external one's process starts here).
    pub fn instantiate(&self, map: &str) -> Result<Box<dyn Planner>, PlannerError> {
        Ok(match self {
            PlannerKind::Baseline(cfg) => Box::new(cfg.clone()),
            PlannerKind::Predictive(cfg) => Box::new(predictive::Predictive::new(cfg.clone())),
            PlannerKind::Cruise => Box::new(CruisePlanner),
            PlannerKind::External(spec) => Box::new(external::ExternalPlanner::start(spec, map)?),
            PlannerKind::Custom(p) => (p.make)()?,
        })
    }
}

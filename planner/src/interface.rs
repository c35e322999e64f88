//! The planner interface: what an ego planner is given each tick and what it answers. Implement
//! [`Planner`] for your own planner and run it with
//! [`PlannerPlugin::new`](crate::PlannerPlugin::new) (or register it by name with the scenario
//! runner's registry):
//!
//! ```
//! use crossloop_planner::{Plan, Planner, PlannerError, PlanningScene};
//!
//! /// Holds 5 m/s with the route-following steering of the built-in planners.
//! struct Steady;
//!
//! impl Planner for Steady {
//!     fn name(&self) -> &str {
//!         "steady"
//!     }
//!     fn plan(&mut self, scene: &PlanningScene<'_>) -> Result<Plan, PlannerError> {
//!         let accel = (5.0 - scene.ego.speed_mps()).clamp(-3.0, 1.5);
//!         Ok(Plan::new(accel, scene.ego.follow_route()))
//!     }
//! }
//! // app.add_plugins(PlannerPlugin::new(Box::new(Steady)));
//! ```

use crossloop_sim::agents::vehicle::pure_pursuit;
use crossloop_sim::components::{
    AgentId, AgentKind, Bicycle, EgoCommand, Footprint, ObservedHistory, ObservedState, Pose,
    Prediction, RoutePath, RoutePlan,
};
use crossloop_sim::map::RoadMap;
use glam::DVec2;

use crate::probe::{PlanningProbe, ProbeChoice};

/// Why a planner could not answer.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct PlannerError(pub String);

/// The ego as its planner knows it: its own state exactly, its route and goal.
#[derive(Clone, Copy, Debug)]
pub struct EgoView<'a> {
    /// The ego's id.
    pub id: AgentId,
    /// Pose (world, m / rad).
    pub pose: &'a Pose,
    /// Speed and vehicle limits.
    pub bicycle: &'a Bicycle,
    /// The route and the progress along it.
    pub route: &'a RoutePath,
    /// Crossings, lanes and the speed envelope along the route.
    pub plan: &'a RoutePlan,
    /// Footprint.
    pub footprint: &'a Footprint,
    /// Cruise speed (m/s).
    pub target_speed_mps: f64,
    /// The command in force (the planner's previous answer).
    pub command: EgoCommand,
}

impl EgoView<'_> {
    /// Speed along the heading (m/s).
    pub fn speed_mps(&self) -> f64 {
        self.bicycle.speed_mps
    }

    /// The steering angle that keeps the ego on its route (pure pursuit, as the built-in
    /// planners steer).
    pub fn follow_route(&self) -> f64 {
        pure_pursuit(self.pose, self.bicycle, self.route)
    }
}

/// Another agent as the ego's perception reports it.
#[derive(Clone, Copy, Debug)]
pub struct SeenAgent<'a> {
    /// Id.
    pub id: AgentId,
    /// Kind.
    pub kind: AgentKind,
    /// Footprint.
    pub footprint: &'a Footprint,
    /// The newest observation.
    pub latest: &'a ObservedState,
    /// Observed states, oldest first (never the truth).
    pub history: &'a ObservedHistory,
    /// The predictor's latest output for it, if any.
    pub prediction: Option<&'a Prediction>,
}

impl SeenAgent<'_> {
    /// The prediction made this tick (60 positions, 0.1 s apart), if there is one.
    pub fn fresh_prediction(&self, tick: u64) -> Option<&[DVec2]> {
        self.prediction
            .filter(|p| p.made_at_tick == tick && !p.positions.is_empty())
            .map(|p| p.positions.as_slice())
    }
}

/// What a planner sees at one tick.
pub struct PlanningScene<'a> {
    /// Current tick.
    pub tick: u64,
    /// Tick length (s).
    pub dt_s: f64,
    /// The ego.
    pub ego: EgoView<'a>,
    /// Every other agent observed at least once, in id order.
    pub agents: &'a [SeenAgent<'a>],
    /// The map.
    pub map: &'a RoadMap,
}

/// A planner's answer for one tick.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// The command for the next tick (clamped to the ego's limits by the host).
    pub command: EgoCommand,
    /// The planned speed at (k+1)·0.1 s, k = 0…59 (m/s), recorded in the run log when given.
    pub speeds_mps: Option<Vec<f64>>,
}

impl Plan {
    /// A command without a speed profile.
    pub fn new(accel_mps2: f64, steer_rad: f64) -> Self {
        Self {
            command: EgoCommand {
                accel_mps2,
                steer_rad,
            },
            speeds_mps: None,
        }
    }
}

/// An ego planner usable in the loop.
pub trait Planner: Send + Sync + 'static {
    /// Name used in reports.
    fn name(&self) -> &str;
    /// The ego's command for the next tick.
    fn plan(&mut self, scene: &PlanningScene<'_>) -> Result<Plan, PlannerError>;
    /// Planning-aware prediction error: the first acceleration chosen this tick on the
    /// predictions and the one it would choose on the true futures (`truth`), without acting
    /// on it; called after [`Planner::plan`] on the same scene. `None`: the planner offers no
    /// such probe.
    fn probe(&self, scene: &PlanningScene<'_>, truth: &PlanningProbe) -> Option<ProbeChoice> {
        let _ = (scene, truth);
        None
    }
}

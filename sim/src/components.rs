//! Plain-data components: agent identity and size, true state, routes, and the interface
//! components that the perception, predictor and planner plugins read and write.

use bevy_ecs::component::Component;
use glam::DVec2;
use serde::{Deserialize, Serialize};

use crate::geometry::Path;

/// Observation window the predictor consumes: 10 states at 10 Hz.
pub const HISTORY_LEN: usize = 10;
/// Prediction horizon: 60 steps at 10 Hz (6 s).
pub const PREDICTION_STEPS: usize = 60;
/// Time between prediction steps (s).
pub const PREDICTION_DT_S: f64 = 0.1;

/// Stable agent id, unique within a run (also the report's key).
#[derive(
    Component, Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
pub struct AgentId(pub u32);

/// `items` in ascending id order: each placed at its id when the ids are distinct and dense (one
/// per queued agent, so linear time), stably sorted otherwise.
pub fn in_id_order<T: Copy>(mut items: Vec<T>, id: impl Fn(&T) -> AgentId) -> Vec<T> {
    if items.is_sorted_by_key(&id) {
        return items;
    }
    let max = items.iter().map(|t| id(t).0 as usize).max().unwrap_or(0);
    if max <= 4 * items.len() + 1024 {
        let mut at = vec![u32::MAX; max + 1];
        let mut distinct = true;
        for (i, t) in items.iter().enumerate() {
            let slot = &mut at[id(t).0 as usize];
            distinct &= *slot == u32::MAX;
            *slot = i as u32;
        }
        if distinct {
            return at
                .iter()
                .filter_map(|&i| items.get(i as usize).copied())
                .collect();
        }
    }
    items.sort_by_key(id);
    items
}

/// What kind of road user an agent is.
#[derive(
    Component, Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum AgentKind {
    /// The vehicle under test, driven by the planner.
    Ego,
    /// Another vehicle (IDM driver).
    Vehicle,
    /// A pedestrian.
    Pedestrian,
}

impl AgentKind {
    /// Whether the agent is a motor vehicle (ego or not).
    pub fn is_vehicle(self) -> bool {
        matches!(self, AgentKind::Ego | AgentKind::Vehicle)
    }
}

/// Rectangular footprint centred on the pose (m).
#[derive(Component, Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Footprint {
    /// Extent along the heading (m).
    pub length_m: f64,
    /// Extent across the heading (m).
    pub width_m: f64,
}

impl Footprint {
    /// A passenger car (4.6 × 1.9 m).
    pub const CAR: Footprint = Footprint {
        length_m: 4.6,
        width_m: 1.9,
    };
    /// An adult pedestrian (0.5 m deep × 0.6 m wide).
    pub const PEDESTRIAN: Footprint = Footprint {
        length_m: 0.5,
        width_m: 0.6,
    };

    /// Half the diagonal: the radius of the disk that holds the footprint at any heading (m).
    pub fn half_diagonal_m(&self) -> f64 {
        0.5 * self.length_m.hypot(self.width_m)
    }
}

/// True pose (world frame).
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct Pose {
    /// Centre position (m).
    pub position: DVec2,
    /// Heading (rad, from +x, counter-clockwise).
    pub heading_rad: f64,
}

/// True velocity (world frame, m/s) and longitudinal acceleration (m/s²).
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct Velocity {
    /// Velocity vector (m/s).
    pub linear_mps: DVec2,
    /// Acceleration along the heading during the last tick (m/s²).
    pub accel_mps2: f64,
}

/// Kinematic bicycle state and limits of a vehicle (ego or not).
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct Bicycle {
    /// Speed along the heading (m/s, ≥ 0).
    pub speed_mps: f64,
    /// Wheelbase (m).
    pub wheelbase_m: f64,
    /// Largest acceleration (m/s²).
    pub max_accel_mps2: f64,
    /// Largest deceleration, positive (m/s²).
    pub max_decel_mps2: f64,
    /// Largest front-wheel angle (rad).
    pub max_steer_rad: f64,
}

impl Bicycle {
    /// A passenger car at `speed_mps`: 2.8 m wheelbase, +3 / −8 m/s², ±0.6 rad steering.
    pub fn car(speed_mps: f64) -> Self {
        Self {
            speed_mps,
            wheelbase_m: 2.8,
            max_accel_mps2: 3.0,
            max_decel_mps2: 8.0,
            max_steer_rad: 0.6,
        }
    }
}

/// The path an agent follows and its progress along it.
#[derive(Component, Clone, Debug)]
pub struct RoutePath {
    /// Path in the world frame.
    pub path: Path,
    /// Arc length already covered (m).
    pub progress_m: f64,
}

/// One observed state of an agent, as perception reports it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ObservedState {
    /// Tick of the observation.
    pub tick: u64,
    /// Observed position (world frame, m).
    pub position: DVec2,
    /// Observed heading (rad).
    pub heading_rad: f64,
    /// Observed velocity (m/s).
    pub velocity_mps: DVec2,
}

impl ObservedState {
    /// The true state at `tick`, observed exactly.
    pub fn exact(tick: u64, pose: &Pose, vel: &Velocity) -> Self {
        Self {
            tick,
            position: pose.position,
            heading_rad: pose.heading_rad,
            velocity_mps: vel.linear_mps,
        }
    }
}

/// The last [`HISTORY_LEN`] observed states of an agent, oldest first. Predictor and planner read
/// this, never the true state. Held inline (no heap), so a tick's perception and planning read
/// the histories of all agents from one contiguous column.
#[derive(Component, Clone, Copy, Debug, Default)]
pub struct ObservedHistory {
    /// Slots; `buf[..len]` are the states, oldest first.
    buf: [ObservedState; HISTORY_LEN],
    len: usize,
}

impl ObservedHistory {
    /// Appends an observation, dropping the oldest beyond [`HISTORY_LEN`].
    pub fn push(&mut self, s: ObservedState) {
        if self.len == HISTORY_LEN {
            self.buf.copy_within(1.., 0);
            self.len -= 1;
        }
        self.buf[self.len] = s;
        self.len += 1;
    }

    /// Observed states, oldest first.
    pub fn states(&self) -> &[ObservedState] {
        &self.buf[..self.len]
    }

    /// The newest observation.
    pub fn latest(&self) -> Option<&ObservedState> {
        self.states().last()
    }

    /// Forgets every observation.
    pub fn clear(&mut self) {
        self.len = 0;
    }
}

/// A predicted future of an agent (world frame), written by the predictor plugin.
#[derive(Component, Clone, Debug, Default, PartialEq)]
pub struct Prediction {
    /// Tick at which the prediction was made.
    pub made_at_tick: u64,
    /// Name of the predictor that made it (shared, not copied per agent and tick).
    pub predictor: std::sync::Arc<str>,
    /// Future positions at (k+1)·[`PREDICTION_DT_S`] after `made_at_tick`, k = 0…59 (m).
    pub positions: Vec<DVec2>,
}

/// The planner's command to the ego for the next tick.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq)]
pub struct EgoCommand {
    /// Longitudinal acceleration (m/s²; negative brakes).
    pub accel_mps2: f64,
    /// Front-wheel angle (rad, left positive).
    pub steer_rad: f64,
}

/// Marks the ego vehicle.
#[derive(Component, Clone, Copy, Debug, Default)]
pub struct Ego;

/// Ego goal: the planner's target speed and the end of its route.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct EgoGoal {
    /// Cruise speed (m/s).
    pub target_speed_mps: f64,
}

/// What lies along a vehicle's route, found once when it spawns.
#[derive(Component, Clone, Debug, Default)]
pub struct RoutePlan {
    /// Crossings on the route: (crosswalk index, enter, leave arc length in m), in route order.
    pub crossings: Vec<(usize, f64, f64)>,
    /// The lanes the route follows, in route order.
    pub lanes: Vec<crate::map::LaneSpan>,
    /// Intersection passes, in route order.
    pub passes: Vec<crate::map::JunctionPass>,
    /// Speed envelope every [`crate::agents::route::ENVELOPE_STEP_M`] of the route (m/s): the
    /// highest speed from which every curve ahead can be reached at its lateral-acceleration
    /// limit braking comfortably.
    pub speed_envelope: Vec<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn in_id_order_places_dense_ids_and_sorts_sparse_or_repeated_ones() {
        let order = |ids: &[u32]| {
            let items: Vec<(u32, usize)> = ids.iter().copied().zip(0..).collect();
            in_id_order(items, |t| AgentId(t.0))
        };
        assert_eq!(order(&[3, 1, 2, 0]), [(0, 3), (1, 1), (2, 2), (3, 0)]);
        assert_eq!(order(&[1_000_000, 5, 7]), [(5, 1), (7, 2), (1_000_000, 0)]);
        assert_eq!(order(&[2, 1, 2]), [(1, 1), (2, 0), (2, 2)]);
        assert_eq!(order(&[]), []);
    }
}

//! Metrics: pure functions of the [`RunLog`](crate::record::RunLog); they never read the world.
//! Each documents its value, unit and which direction is better.

pub mod collisions;
pub mod comfort;
pub mod distance;
pub mod progress;
pub mod ttc;

use serde::{Deserialize, Serialize};

use crate::record::RunLog;

/// Safety and comfort summary of one run (ego-centred).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SafetyMetrics {
    /// Collisions of any two agents.
    pub collisions: usize,
    /// Collisions involving the ego.
    pub ego_collisions: usize,
    /// Collisions between the ego and a pedestrian.
    pub ego_pedestrian_collisions: usize,
    /// Largest relative speed at first contact over ego collisions (m/s; lower is better).
    pub max_impact_speed_mps: Option<f64>,
    /// Smallest ego–pedestrian footprint distance (m; higher is better).
    pub min_distance_m: Option<f64>,
    /// Smallest ego time-to-collision under constant velocity (s; higher is better).
    pub min_ttc_s: Option<f64>,
    /// Largest ego deceleration (m/s², positive; lower is more comfortable).
    pub max_decel_mps2: f64,
    /// Largest |jerk| of the ego (m/s³; lower is more comfortable).
    pub max_jerk_mps3: f64,
    /// Time until the ego reached the end of its route (s; lower is better), if it did.
    pub time_to_goal_s: Option<f64>,
    /// Distance the ego covered along its route (m).
    pub progress_m: f64,
}

impl SafetyMetrics {
    /// Computes every metric from the log.
    pub fn compute(log: &RunLog) -> Self {
        let c = collisions::summarise(log);
        let (max_decel, max_jerk) = comfort::ego_decel_and_jerk(log);
        let (time_to_goal_s, progress_m) = progress::ego_progress(log);
        Self {
            collisions: c.total,
            ego_collisions: c.ego,
            ego_pedestrian_collisions: c.ego_pedestrian,
            max_impact_speed_mps: c.max_ego_impact_speed_mps,
            min_distance_m: distance::min_ego_pedestrian_distance(log),
            min_ttc_s: ttc::min_ego_ttc(log, ttc::HORIZON_S),
            max_decel_mps2: max_decel,
            max_jerk_mps3: max_jerk,
            time_to_goal_s,
            progress_m,
        }
    }
}

#[cfg(test)]
pub(crate) mod test_logs {
    //! Tiny hand-built logs for metric tests.
    use glam::DVec2;

    use crate::components::{AgentId, AgentKind, Footprint};
    use crate::record::{AgentInfo, AgentState, RunLog, TickRecord};

    /// An ego driving +x at `ego_speed` from x = 0 and a pedestrian standing at `ped`.
    pub fn ego_and_pedestrian(ego_speed: f64, ped: DVec2, ticks: u64) -> RunLog {
        let agents = vec![
            AgentInfo {
                id: AgentId(0),
                kind: AgentKind::Ego,
                footprint: Footprint::CAR,
                spawn_tick: 0,
                route_length_m: Some(100.0),
            },
            AgentInfo {
                id: AgentId(1),
                kind: AgentKind::Pedestrian,
                footprint: Footprint::PEDESTRIAN,
                spawn_tick: 0,
                route_length_m: None,
            },
        ];
        let ticks = (0..ticks)
            .map(|t| {
                let x = ego_speed * t as f64 * 0.1;
                TickRecord {
                    tick: t,
                    states: vec![
                        AgentState {
                            id: AgentId(0),
                            position: DVec2::new(x, 0.0),
                            heading_rad: 0.0,
                            velocity_mps: DVec2::new(ego_speed, 0.0),
                            accel_mps2: 0.0,
                            progress_m: Some(x),
                        },
                        AgentState {
                            id: AgentId(1),
                            position: ped,
                            heading_rad: 0.0,
                            velocity_mps: DVec2::ZERO,
                            accel_mps2: 0.0,
                            progress_m: None,
                        },
                    ],
                }
            })
            .collect();
        RunLog {
            dt_s: 0.1,
            agents,
            ticks,
            collisions: Vec::new(),
        }
    }
}

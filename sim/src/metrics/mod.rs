//! Metrics: pure functions of the [`RunLog`](crate::record::RunLog); they never read the world.
//! Each documents its value, unit and which direction is better.

pub mod accuracy;
pub mod collisions;
pub mod comfort;
pub mod conflict;
pub mod crossing;
pub mod detection;
pub mod distance;
pub mod progress;
pub mod series;
pub mod ttc;

use serde::{Deserialize, Serialize};

use crate::record::RunLog;

/// Safety, comfort and efficiency summary of one run (ego-centred).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SafetyMetrics {
    /// Collisions of any two agents.
    pub collisions: usize,
    /// Collisions involving the ego.
    pub ego_collisions: usize,
    /// Collisions between the ego and a pedestrian.
    pub ego_pedestrian_collisions: usize,
    /// Ego collisions where the ego was at fault (moving, the other in front of it or on a crossing).
    pub at_fault_collisions: usize,
    /// Largest relative speed at first contact over ego collisions (m/s; lower is better).
    pub impact_speed_mps: Option<f64>,
    /// Smallest ego–pedestrian footprint distance (m; higher is better).
    pub min_distance_m: Option<f64>,
    /// Smallest ego time-to-collision with any agent under constant velocity (s; higher is better).
    pub min_ttc_s: Option<f64>,
    /// Time exposed to ego–pedestrian TTC below τ = 1.5 s (s; lower is better).
    pub tet_s: f64,
    /// Time-integrated ego–pedestrian TTC deficit below τ = 1.5 s (s²; lower is better).
    pub tit_s2: f64,
    /// Smallest post-encroachment time on a crossing between the ego and a pedestrian (s; higher is better).
    pub pet_s: Option<f64>,
    /// Times the ego entered a crossing occupied by a pedestrian (lower is better).
    pub yield_violations: usize,
    /// Braking episodes harder than −4 m/s² (lower is better).
    pub hard_brakes: usize,
    /// Largest ego deceleration (m/s², positive; lower is more comfortable).
    pub max_decel_mps2: f64,
    /// Largest |jerk| of the ego (m/s³; lower is more comfortable).
    pub max_jerk_mps3: f64,
    /// Time until the ego reached the end of its route (s; lower is better), if it did.
    pub time_to_goal_s: Option<f64>,
    /// Time the ego stood still (s).
    pub time_stopped_s: f64,
    /// Stops with no pedestrian within 15 m (over-cautious braking; lower is better).
    pub stops_without_conflict: usize,
    /// Distance the ego covered along its route (m).
    pub progress_m: f64,
    /// Braking episodes begun with nothing in the ego's way (lower is better; `conflict`).
    #[serde(default)]
    pub false_alarm_brakes: usize,
    /// Truth conflicts within 1 s with no braking since they began (lower is better).
    #[serde(default)]
    pub missed_conflicts: usize,
    /// Braking onset minus the first pedestrian step into the ego's path (s; lower is earlier).
    #[serde(default)]
    pub brake_onset_s: Option<f64>,
}

impl SafetyMetrics {
    /// Computes every metric from the log; `crossings` are the map's crossing polygons.
    pub fn compute(log: &RunLog, crossings: &[[glam::DVec2; 4]]) -> Self {
        let c = collisions::summarise(log, crossings);
        let (max_decel, max_jerk) = comfort::ego_decel_and_jerk(log);
        let (time_to_goal_s, progress_m) = progress::ego_progress(log);
        let (tet_s, tit_s2) = ttc::ego_pedestrian_tet_tit(log, ttc::TAU_S);
        let truth = conflict::braking_vs_truth(log);
        Self {
            collisions: c.total,
            ego_collisions: c.ego,
            ego_pedestrian_collisions: c.ego_pedestrian,
            at_fault_collisions: c.at_fault,
            impact_speed_mps: c.max_ego_impact_speed_mps,
            min_distance_m: distance::min_ego_pedestrian_distance(log),
            min_ttc_s: ttc::min_ego_ttc(log, ttc::HORIZON_S),
            tet_s,
            tit_s2,
            pet_s: crossing::min_pet(log, crossings),
            yield_violations: crossing::yield_violations(log, crossings),
            hard_brakes: comfort::hard_brakes(log, comfort::HARD_BRAKE_MPS2),
            max_decel_mps2: max_decel,
            max_jerk_mps3: max_jerk,
            time_to_goal_s,
            time_stopped_s: progress::time_stopped(log),
            stops_without_conflict: progress::stops_without_conflict(log, 15.0),
            progress_m,
            false_alarm_brakes: truth.false_alarms,
            missed_conflicts: truth.missed_conflicts,
            brake_onset_s: truth.brake_onset_s,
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
        let n = ticks as usize;
        scripted(&cruise(ego_speed, n), &[vec![Some(ped); n]])
    }

    /// An ego on +x (y = 0, route 100 m) with per-tick `(x, speed, accel)`, and pedestrians with
    /// per-tick positions (`None`: not present), all at 10 Hz.
    pub fn scripted(ego: &[(f64, f64, f64)], peds: &[Vec<Option<DVec2>>]) -> RunLog {
        let mut agents = vec![AgentInfo {
            id: AgentId(0),
            kind: AgentKind::Ego,
            footprint: Footprint::CAR,
            spawn_tick: 0,
            route_length_m: Some(100.0),
            left_tick: None,
        }];
        for i in 0..peds.len() {
            agents.push(AgentInfo {
                id: AgentId(i as u32 + 1),
                kind: AgentKind::Pedestrian,
                footprint: Footprint::PEDESTRIAN,
                spawn_tick: 0,
                route_length_m: None,
                left_tick: None,
            });
        }
        let ticks = ego
            .iter()
            .enumerate()
            .map(|(t, &(x, v, a))| {
                let mut states = vec![AgentState {
                    id: AgentId(0),
                    position: DVec2::new(x, 0.0),
                    heading_rad: 0.0,
                    velocity_mps: DVec2::new(v, 0.0),
                    accel_mps2: a,
                    progress_m: Some(x),
                }];
                for (i, track) in peds.iter().enumerate() {
                    if let Some(Some(p)) = track.get(t) {
                        states.push(AgentState {
                            id: AgentId(i as u32 + 1),
                            position: *p,
                            heading_rad: 0.0,
                            velocity_mps: DVec2::ZERO,
                            accel_mps2: 0.0,
                            progress_m: None,
                        });
                    }
                }
                TickRecord {
                    tick: t as u64,
                    states,
                }
            })
            .collect();
        RunLog {
            dt_s: 0.1,
            agents,
            ticks,
            ..RunLog::default()
        }
    }

    /// `n` ticks of an ego cruising +x at `speed` from x = 0.
    pub fn cruise(speed: f64, n: usize) -> Vec<(f64, f64, f64)> {
        (0..n)
            .map(|t| (speed * 0.1 * t as f64, speed, 0.0))
            .collect()
    }
}

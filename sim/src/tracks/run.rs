//! A simulated run as a track log: every agent's true states in the AV2 track layout, so the
//! benchmark windows and features of real logs apply to simulated traffic unchanged.

use super::av2::{ObjectType, Track, TrackLog, TrackState};
use crate::components::AgentKind;
use crate::record::RunLog;

/// The run's agents as tracks (time step = tick; the ego is `AV`, a vehicle), in id order.
pub fn track_log(log: &RunLog, scenario_id: &str) -> TrackLog {
    let tracks = log
        .agents
        .iter()
        .map(|a| {
            let states = log
                .ticks
                .iter()
                .filter_map(|t| {
                    t.state(a.id).map(|s| TrackState {
                        timestep: t.tick as i64,
                        position: s.position,
                        heading_rad: s.heading_rad,
                        velocity_mps: s.velocity_mps,
                        observed: true,
                    })
                })
                .collect();
            let (id, object_type) = match a.kind {
                AgentKind::Ego => ("AV".to_string(), ObjectType::Vehicle),
                AgentKind::Vehicle => (a.id.0.to_string(), ObjectType::Vehicle),
                AgentKind::Pedestrian => (a.id.0.to_string(), ObjectType::Pedestrian),
            };
            Track {
                id,
                object_type,
                category: 2,
                states,
            }
        })
        .collect();
    TrackLog {
        scenario_id: scenario_id.to_string(),
        city: None,
        tracks,
    }
}

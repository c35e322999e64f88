//! Leaving the world: a non-ego vehicle at the end of its route, or a pedestrian at the end of a
//! path that ends off the road, is despawned after its last state is recorded; the run log keeps
//! the tick ([`crate::record::AgentInfo::left_tick`]). So is a replayed agent (not the ego) whose
//! log has no state for the next tick.

use bevy_ecs::prelude::*;

use super::pedestrian::PedestrianBehaviour;
use super::replay::Replay;
use super::vehicle::IdmDriver;
use crate::components::{AgentId, Ego, RoutePath};
use crate::record::RunLog;
use crate::world::Clock;

/// A vehicle whose centre is this close to its route's end has left (m).
const ROUTE_END_M: f64 = 0.1;

/// Despawns agents that have left and records when.
pub fn leave_world(
    mut commands: Commands,
    clock: Res<Clock>,
    mut log: ResMut<RunLog>,
    vehicles: Query<(Entity, &AgentId, &RoutePath), With<IdmDriver>>,
    peds: Query<(Entity, &AgentId, &PedestrianBehaviour)>,
    replayed: Query<(Entity, &AgentId, &Replay), Without<Ego>>,
) {
    let done_driving = vehicles
        .iter()
        .filter(|(_, _, r)| r.progress_m >= r.path.length() - ROUTE_END_M)
        .map(|(e, id, _)| (e, *id));
    let done_walking = peds
        .iter()
        .filter(|(_, _, b)| b.finished() && b.leaves_at_end)
        .map(|(e, id, _)| (e, *id));
    let next_s = (clock.tick + 2) as f64 * clock.dt_s;
    let log_ended = replayed
        .iter()
        .filter(|(_, _, r)| r.path.at(next_s).is_none())
        .map(|(e, id, _)| (e, *id));
    for (entity, id) in done_driving.chain(done_walking).chain(log_ended) {
        if let Ok(i) = log.agents.binary_search_by_key(&id, |a| a.id) {
            log.agents[i].left_tick = Some(clock.tick);
        }
        commands.entity(entity).despawn();
    }
}

//! Leaving the world: a non-ego vehicle at the end of its route, or a pedestrian at the end of a
//! path that ends off the road, is despawned after its last state is recorded; the run log keeps
//! the tick ([`crate::record::AgentInfo::left_tick`]).

use bevy_ecs::prelude::*;

use super::pedestrian::PedestrianBehaviour;
use super::vehicle::IdmDriver;
use crate::components::{AgentId, RoutePath};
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
) {
    let done_driving = vehicles
        .iter()
        .filter(|(_, _, r)| r.progress_m >= r.path.length() - ROUTE_END_M)
        .map(|(e, id, _)| (e, *id));
    let done_walking = peds
        .iter()
        .filter(|(_, _, b)| b.finished() && b.leaves_at_end)
        .map(|(e, id, _)| (e, *id));
    for (entity, id) in done_driving.chain(done_walking) {
        if let Ok(i) = log.agents.binary_search_by_key(&id, |a| a.id) {
            log.agents[i].left_tick = Some(clock.tick);
        }
        commands.entity(entity).despawn();
    }
}

//! Physics: every agent is a rapier kinematic body with a box collider from its footprint; each
//! tick the bodies are moved to the agents' poses and contacts are detected. Only this module
//! talks to rapier.

use std::sync::Mutex;

use bevy_ecs::prelude::*;
use rapier2d::glamx::{Pose2, Vec2};
use rapier2d::prelude::*;

use crate::components::{AgentId, Footprint, Pose};

/// The rapier world.
#[derive(Resource, Default)]
pub struct PhysicsState {
    world: PhysicsWorld,
}

/// Collects the agent pairs of `Started` collision events.
#[derive(Default)]
struct StartedPairs(Mutex<Vec<(AgentId, AgentId)>>);

impl EventHandler for StartedPairs {
    fn handle_collision_event(
        &self,
        _bodies: &RigidBodySet,
        colliders: &ColliderSet,
        event: CollisionEvent,
        _contact_pair: Option<&ContactPair>,
    ) {
        if let CollisionEvent::Started(c1, c2, _) = event {
            let id = |c| {
                colliders
                    .get(c)
                    .map(|c: &Collider| AgentId(c.user_data as u32))
            };
            if let (Some(a), Some(b), Ok(mut v)) = (id(c1), id(c2), self.0.lock()) {
                v.push((a.min(b), a.max(b)));
            }
        }
    }

    fn handle_contact_force_event(
        &self,
        _: Real,
        _: &RigidBodySet,
        _: &ColliderSet,
        _: &ContactPair,
        _: Real,
    ) {
    }

    fn handle_soft_body_tear_event(&self, _: &SoftBodySet, _: &SoftBodyTearEvent) {}
}

/// The rapier body of an agent.
#[derive(Component, Clone, Copy, Debug)]
pub struct PhysicsBody {
    /// Body handle.
    pub body: RigidBodyHandle,
}

/// Pairs of agents whose footprints started touching this tick, ordered by id.
#[derive(Resource, Default, Debug)]
pub struct Contacts {
    /// Newly touching pairs `(smaller id, larger id)`.
    pub started: Vec<(AgentId, AgentId)>,
}

fn rapier_pose(p: &Pose) -> Pose2 {
    Pose2::new(
        Vec2::new(p.position.x as f32, p.position.y as f32),
        p.heading_rad as f32,
    )
}

/// Creates bodies for new agents, moves all bodies to the agents' poses, and collects contacts.
pub fn detect_contacts(
    mut commands: Commands,
    mut state: ResMut<PhysicsState>,
    mut contacts: ResMut<Contacts>,
    fresh: Query<(Entity, &AgentId, &Pose, &Footprint), Without<PhysicsBody>>,
    bodies: Query<(&PhysicsBody, &Pose)>,
) {
    for (entity, id, pose, fp) in &fresh {
        let body = RigidBodyBuilder::kinematic_position_based().pose(rapier_pose(pose));
        let collider = ColliderBuilder::cuboid(0.5 * fp.length_m as f32, 0.5 * fp.width_m as f32)
            .active_collision_types(
                ActiveCollisionTypes::default()
                    | ActiveCollisionTypes::KINEMATIC_KINEMATIC
                    | ActiveCollisionTypes::KINEMATIC_FIXED,
            )
            .active_events(ActiveEvents::COLLISION_EVENTS)
            .user_data(u128::from(id.0));
        let (body, _) = state.world.insert(body, collider);
        commands.entity(entity).insert(PhysicsBody { body });
    }
    for (pb, pose) in &bodies {
        if let Some(b) = state.world.bodies.get_mut(pb.body) {
            b.set_position(rapier_pose(pose), false);
        }
    }
    let pairs = StartedPairs::default();
    state.world.detect_collisions(&(), &pairs);
    contacts.started = pairs.0.into_inner().unwrap_or_default();
    contacts.started.sort();
    contacts.started.dedup();
}

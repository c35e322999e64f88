//! Physics: every agent is a rapier box collider from its footprint, standing alone (no rigid
//! body: the agents' motion is the behaviours' business, and a body would only be a second copy
//! of each pose to keep in step); each tick the colliders that moved are set to the agents'
//! poses and contacts are detected. Contacts cannot tunnel: an agent that moved more than
//! [`CCD_MIN_MOVE_M`] in the tick has its motion swept against every footprint near its path
//! (parry shape casts between the two tick poses), so a fast car cannot pass through a
//! pedestrian between two ticks. Pedestrians touch only vehicles, so a pedestrian's collider is
//! enabled only while some vehicle is within [`gate_range`] of it (a coarse broad phase over
//! the vehicles' current poses): far from traffic it leaves rapier's tree, and the 9 of 10
//! agents that are pedestrians in a crowd cost a grid lookup instead of a tree update. Only this
//! module talks to rapier.

use std::collections::BTreeSet;
use std::sync::Mutex;

use bevy_ecs::prelude::*;
use rapier2d::glamx::{Pose2, Vec2};
use rapier2d::parry::query::{self, ShapeCastOptions};
use rapier2d::prelude::*;

use crate::agents::{AgentGrid, GridEntry};
use crate::components::{AgentId, AgentKind, Footprint, Pose};

/// An agent that moves less than this in one tick cannot pass through any footprint unseen
/// (half the smallest footprint extent, the pedestrian's 0.5 m), so its motion is not swept (m).
pub const CCD_MIN_MOVE_M: f64 = 0.25;

/// The rapier world, and the pairs of agents whose footprints touch.
#[derive(Resource, Default)]
pub struct PhysicsState {
    world: PhysicsWorld,
    touching: BTreeSet<Pair>,
    colliders: rustc_hash::FxHashMap<Entity, (ColliderHandle, AgentId)>,
    /// Scratch: the vehicles at their current poses, for gating pedestrians' colliders.
    vehicles: AgentGrid,
    /// Tests only: every pedestrian's collider stays enabled (the contacts the gate must keep).
    #[cfg(test)]
    ungated: bool,
}

/// A pair of agents, smaller id first.
type Pair = (AgentId, AgentId);

/// The agent pairs of `Started` and `Stopped` collision events.
#[derive(Default)]
struct ContactEvents(Mutex<(Vec<Pair>, Vec<Pair>)>);

fn agent_of(c: &Collider) -> AgentId {
    AgentId(c.user_data as u32)
}

fn entity_of(c: &Collider) -> Option<Entity> {
    Entity::try_from_bits((c.user_data >> 64) as u64)
}

impl EventHandler for ContactEvents {
    fn handle_collision_event(
        &self,
        _bodies: &RigidBodySet,
        colliders: &ColliderSet,
        event: CollisionEvent,
        _contact_pair: Option<&ContactPair>,
    ) {
        let (c1, c2) = (event.collider1(), event.collider2());
        let (Some(a), Some(b), Ok(mut v)) = (
            colliders.get(c1).map(agent_of),
            colliders.get(c2).map(agent_of),
            self.0.lock(),
        ) else {
            return;
        };
        let pair = (a.min(b), a.max(b));
        if event.started() {
            v.0.push(pair);
        } else {
            v.1.push(pair);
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

/// The rapier collider of an agent, with the poses it was synced to in the last two ticks.
#[derive(Component, Clone, Copy, Debug)]
pub struct PhysicsCollider {
    /// Collider handle.
    pub collider: ColliderHandle,
    /// Pose at the previous tick.
    pub prev: Pose,
    /// Pose at this tick.
    pub now: Pose,
    /// Whether the collider takes part in contact detection (a pedestrian's only while a
    /// vehicle is near).
    pub enabled: bool,
}

/// Pairs of agents whose footprints started touching this tick, ordered by id.
#[derive(Resource, Default, Debug)]
pub struct Contacts {
    /// Newly touching pairs `(smaller id, larger id)`, swept contacts included.
    pub started: Vec<(AgentId, AgentId)>,
}

/// Pedestrians touch vehicles only (their spacing is the social force's business, not a
/// collision); vehicles touch everything.
fn groups_of(kind: AgentKind) -> InteractionGroups {
    if kind == AgentKind::Pedestrian {
        InteractionGroups::new(Group::GROUP_1, Group::GROUP_2, InteractionTestMode::And)
    } else {
        InteractionGroups::new(Group::GROUP_2, Group::ALL, InteractionTestMode::And)
    }
}

fn rapier_pose(p: &Pose) -> Pose2 {
    Pose2::new(
        Vec2::new(p.position.x as f32, p.position.y as f32),
        p.heading_rad as f32,
    )
}

fn cuboid(fp: &Footprint) -> Cuboid {
    Cuboid::new(Vec2::new(0.5 * fp.length_m as f32, 0.5 * fp.width_m as f32))
}

/// Margin on swept boxes for rapier's single-precision poses (m).
const SWEPT_BOX_MARGIN_M: f64 = 0.01;

/// Corners `(min, max)` of the box that holds an agent's footprint at both tick poses, at any
/// heading (the search area for other agents).
fn swept_reach(pb: &PhysicsCollider, fp: &Footprint) -> (glam::DVec2, glam::DVec2) {
    let r = fp.half_diagonal_m();
    (
        pb.prev.position.min(pb.now.position) - glam::DVec2::splat(r),
        pb.prev.position.max(pb.now.position) + glam::DVec2::splat(r),
    )
}

/// Corners `(min, max)` of the axis-aligned box that holds an agent's footprint all along its
/// swept motion (the previous heading moved from the previous to the current position, as
/// [`swept_touch`] casts it).
fn swept_box(pb: &PhysicsCollider, fp: &Footprint) -> (glam::DVec2, glam::DVec2) {
    let (sin, cos) = pb.prev.heading_rad.sin_cos();
    let (l, w) = (0.5 * fp.length_m, 0.5 * fp.width_m);
    let half = glam::DVec2::new(cos.abs() * l + sin.abs() * w, sin.abs() * l + cos.abs() * w)
        + glam::DVec2::splat(SWEPT_BOX_MARGIN_M);
    (
        pb.prev.position.min(pb.now.position) - half,
        pb.prev.position.max(pb.now.position) + half,
    )
}

/// Whether two boxes moving linearly from their previous to their current poses (headings held
/// at the previous ones) touch at some time within the tick.
fn swept_touch(a: (&PhysicsCollider, &Footprint), b: (&PhysicsCollider, &Footprint)) -> bool {
    let motion = |pb: &PhysicsCollider| {
        let d = pb.now.position - pb.prev.position;
        Vec2::new(d.x as f32, d.y as f32)
    };
    let (pa, pb) = (rapier_pose(&a.0.prev), rapier_pose(&b.0.prev));
    let opts = ShapeCastOptions::with_max_time_of_impact(1.0);
    matches!(
        query::cast_shapes(
            &pa,
            motion(a.0),
            &cuboid(a.1),
            &pb,
            motion(b.0),
            &cuboid(b.1),
            opts
        ),
        Ok(Some(_))
    )
}

/// Slack on the pedestrian gate's range (m).
const GATE_MARGIN_M: f64 = 1.0;

/// Distance from a vehicle's current centre within which a pedestrian's collider is enabled:
/// beyond it no vehicle can touch the pedestrian this tick, at the tick's end or along the
/// swept motions, whose search areas reach at most both agents' extents and two of the tick's
/// largest moves (`extents`: at least the largest vehicle and pedestrian half-diagonals, m).
fn gate_range(extents: f64, max_move_m: f64) -> f64 {
    extents + 2.0 * max_move_m + GATE_MARGIN_M
}

/// Creates colliders for new agents, moves them to the agents' poses, collects contacts, and
/// sweeps the motion of fast agents for contacts that began and ended within the tick.
pub fn detect_contacts(
    mut commands: Commands,
    mut state: ResMut<PhysicsState>,
    mut contacts: ResMut<Contacts>,
    mut departed: RemovedComponents<PhysicsCollider>,
    fresh: Query<(Entity, &AgentId, &AgentKind, &Pose, &Footprint), Without<PhysicsCollider>>,
    mut bodies: Query<(
        Entity,
        &AgentId,
        &AgentKind,
        &mut PhysicsCollider,
        &Pose,
        &Footprint,
    )>,
) {
    for entity in departed.read() {
        if let Some((collider, id)) = state.colliders.remove(&entity) {
            state.world.remove_collider(collider);
            state.touching.retain(|(a, b)| *a != id && *b != id);
        }
    }
    for (entity, id, kind, pose, fp) in &fresh {
        let collider = ColliderBuilder::cuboid(0.5 * fp.length_m as f32, 0.5 * fp.width_m as f32)
            .position(rapier_pose(pose))
            // A collider without a body counts as fixed.
            .active_collision_types(ActiveCollisionTypes::FIXED_FIXED)
            .active_events(ActiveEvents::COLLISION_EVENTS)
            .collision_groups(groups_of(*kind))
            .user_data(u128::from(id.0) | (u128::from(entity.to_bits()) << 64));
        let collider = state.world.insert_collider(collider, None);
        state.colliders.insert(entity, (collider, *id));
        commands.entity(entity).insert(PhysicsCollider {
            collider,
            prev: *pose,
            now: *pose,
            enabled: true,
        });
    }
    let mut movers: Vec<Entity> = Vec::new();
    let mut max_move_m: f64 = 0.0;
    let mut all_move_m: f64 = 0.0;
    // The largest length and width of each kind (their box holds every footprint of the kind).
    let none = Footprint {
        length_m: 0.0,
        width_m: 0.0,
    };
    let (mut vehicle_box, mut pedestrian_box) = (none, none);
    let mut vehicles = std::mem::take(&mut state.vehicles);
    vehicles.clear();
    let mut seen: Vec<GridEntry> = Vec::new();
    for (entity, &id, &kind, mut pb, pose, fp) in &mut bodies {
        pb.prev = pb.now;
        pb.now = *pose;
        let moved = pb.now.position.distance(pb.prev.position);
        all_move_m = all_move_m.max(moved);
        if moved > CCD_MIN_MOVE_M {
            movers.push(entity);
            max_move_m = max_move_m.max(moved);
        }
        let widest = |b: &mut Footprint| {
            b.length_m = b.length_m.max(fp.length_m);
            b.width_m = b.width_m.max(fp.width_m);
        };
        if kind == AgentKind::Pedestrian {
            widest(&mut pedestrian_box);
            continue;
        }
        widest(&mut vehicle_box);
        seen.push(GridEntry {
            id,
            kind,
            position: pose.position,
            heading_rad: pose.heading_rad,
            velocity_mps: glam::DVec2::ZERO,
            footprint: *fp,
        });
        if pb.now != pb.prev
            && let Some(c) = state.world.colliders.get_mut(pb.collider)
        {
            c.set_position(rapier_pose(pose));
        }
    }
    vehicles.extend(seen);
    let range = gate_range(
        vehicle_box.half_diagonal_m() + pedestrian_box.half_diagonal_m(),
        all_move_m,
    );
    #[cfg(test)]
    let range = if state.ungated { f64::INFINITY } else { range };
    for (_, _, &kind, mut pb, pose, _) in &mut bodies {
        if kind != AgentKind::Pedestrian {
            continue;
        }
        let near = vehicles
            .near_vehicles(pose.position, range)
            .next()
            .is_some();
        if near != pb.enabled || (near && pb.now != pb.prev) {
            if let Some(c) = state.world.colliders.get_mut(pb.collider) {
                if near != pb.enabled {
                    c.set_enabled(near);
                }
                if near {
                    c.set_position(rapier_pose(pose));
                }
            }
            pb.enabled = near;
        }
    }
    state.vehicles = vehicles;
    let events = ContactEvents::default();
    state.world.detect_collisions(&(), &events);
    let (mut started, stopped) = events.0.into_inner().unwrap_or_default();
    started.sort();
    started.dedup();
    let mut swept: Vec<Pair> = Vec::new();
    for &m in &movers {
        let Ok((_, &own, &kind, pb, _, fp)) = bodies.get(m) else {
            continue;
        };
        let (lo, hi) = swept_reach(pb, fp);
        let (alo, ahi) = swept_box(pb, fp);
        // Another agent's current box lies within its own move of its swept box.
        let reach = max_move_m + 0.1;
        let aabb = Aabb::new(
            Vec2::new((lo.x - reach) as f32, (lo.y - reach) as f32),
            Vec2::new((hi.x + reach) as f32, (hi.y + reach) as f32),
        );
        for (_, c) in state
            .world
            .intersect_aabb_conservative(aabb, QueryFilter::default().groups(groups_of(kind)))
        {
            let other = agent_of(c);
            if other == own {
                continue;
            }
            let pair = (own.min(other), own.max(other));
            if state.touching.contains(&pair)
                || started.binary_search(&pair).is_ok()
                || swept.contains(&pair)
            {
                continue;
            }
            let Some(Ok((_, _, _, opb, _, ofp))) = entity_of(c).map(|e| bodies.get(e)) else {
                continue;
            };
            // Swept shapes whose boxes are apart cannot touch (a cheap test before the cast).
            let (olo, ohi) = swept_box(opb, ofp);
            let apart = olo.x > ahi.x || olo.y > ahi.y || ohi.x < alo.x || ohi.y < alo.y;
            if !apart && swept_touch((pb, fp), (opb, ofp)) {
                swept.push(pair);
            }
        }
    }
    for pair in &started {
        state.touching.insert(*pair);
    }
    for pair in &stopped {
        state.touching.remove(pair);
    }
    started.extend(swept);
    started.sort();
    started.dedup();
    contacts.started = started;
}

#[cfg(test)]
mod tests {
    use super::*;
    use bevy_ecs::system::RunSystemOnce;
    use glam::DVec2;

    fn pose(x: f64, y: f64) -> Pose {
        Pose {
            position: DVec2::new(x, y),
            heading_rad: 0.0,
        }
    }

    fn tick(world: &mut World) -> Vec<Pair> {
        world.run_system_once(detect_contacts).expect("runs");
        world.resource::<Contacts>().started.clone()
    }

    fn enabled(world: &mut World, e: Entity) -> bool {
        let handle = world.get::<PhysicsCollider>(e).expect("collider").collider;
        let state = world.resource::<PhysicsState>();
        state
            .world
            .colliders
            .get(handle)
            .expect("in rapier")
            .is_enabled()
    }

    #[test]
    fn pedestrians_far_from_traffic_leave_rapier_and_come_back_before_a_car_reaches_them() {
        let mut world = World::new();
        world.init_resource::<PhysicsState>();
        world.init_resource::<Contacts>();
        let car = world
            .spawn((
                AgentId(1),
                AgentKind::Vehicle,
                pose(0.0, 0.0),
                Footprint::CAR,
            ))
            .id();
        let far = world
            .spawn((
                AgentId(2),
                AgentKind::Pedestrian,
                pose(60.0, 0.0),
                Footprint::PEDESTRIAN,
            ))
            .id();
        let beside = world
            .spawn((
                AgentId(3),
                AgentKind::Pedestrian,
                pose(0.0, 3.0),
                Footprint::PEDESTRIAN,
            ))
            .id();
        assert!(tick(&mut world).is_empty());
        assert!(tick(&mut world).is_empty());
        assert!(!enabled(&mut world, far), "60 m from the only car");
        assert!(enabled(&mut world, beside), "3 m from the car");
        // The car drives at 30 m/s (3 m a tick): the pedestrian's collider is back in time for
        // the contact, found on the tick the boxes first overlap (front 3k + 2.3 m reaches the
        // pedestrian's back at 59.75 m: k = 20), and only once.
        let mut hits = Vec::new();
        for k in 1..=25 {
            world.entity_mut(car).insert(pose(3.0 * k as f64, 0.0));
            let started = tick(&mut world);
            hits.extend(started.into_iter().map(|p| (k, p)));
        }
        assert_eq!(hits, vec![(20, (AgentId(1), AgentId(2)))], "{hits:?}");
        assert!(!enabled(&mut world, beside), "the car is 75 m away now");
    }

    /// One agent of a drawn world: kind, start (m), heading (rad), speed (m/s), turn rate (rad/s).
    type Drawn = (bool, (f64, f64), f64, f64, f64);

    /// Every tick's started contacts of a drawn world of agents moving on arcs, with or without
    /// the pedestrian gate.
    fn contacts_of(agents: &[Drawn], ticks: usize, ungated: bool) -> Vec<Vec<Pair>> {
        let mut world = World::new();
        world.insert_resource(PhysicsState {
            ungated,
            ..PhysicsState::default()
        });
        world.init_resource::<Contacts>();
        let dt = 0.1;
        let at = |a: &Drawn, t: f64| {
            let (_, (x, y), h, v, w) = *a;
            let heading = h + w * t;
            let position = if w.abs() < 1e-9 {
                DVec2::new(x, y) + DVec2::from_angle(h) * v * t
            } else {
                DVec2::new(x, y)
                    + (DVec2::from_angle(heading) - DVec2::from_angle(h)).perp() * (-v / w)
            };
            Pose {
                position,
                heading_rad: heading,
            }
        };
        let entities: Vec<Entity> = agents
            .iter()
            .enumerate()
            .map(|(i, a)| {
                let (kind, fp) = if a.0 {
                    (AgentKind::Vehicle, Footprint::CAR)
                } else {
                    (AgentKind::Pedestrian, Footprint::PEDESTRIAN)
                };
                world.spawn((AgentId(i as u32), kind, at(a, 0.0), fp)).id()
            })
            .collect();
        (0..ticks)
            .map(|k| {
                for (a, &e) in agents.iter().zip(&entities) {
                    world.entity_mut(e).insert(at(a, k as f64 * dt));
                }
                tick(&mut world)
            })
            .collect()
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
        #[test]
        fn the_pedestrian_gate_changes_no_contact(
            agents in proptest::collection::vec(
                (
                    proptest::prelude::any::<bool>(),
                    (-60.0..60.0f64, -60.0..60.0f64),
                    -3.2..3.2f64,
                    0.0..30.0f64,
                    -1.0..1.0f64,
                ),
                2..24,
            ),
        ) {
            // Vehicles up to 30 m/s; pedestrians walk or run up to 3 m/s.
            let agents: Vec<Drawn> = agents
                .into_iter()
                .map(|(car, p, h, v, w)| (car, p, h, if car { v } else { v / 10.0 }, w))
                .collect();
            let gated = contacts_of(&agents, 60, false);
            let ungated = contacts_of(&agents, 60, true);
            proptest::prop_assert_eq!(gated, ungated);
        }
    }
}

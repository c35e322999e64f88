//! Kinematics: holonomic pedestrians and kinematic-bicycle vehicles, integrated over one tick.

use bevy_ecs::prelude::*;
use glam::DVec2;

use super::pedestrian::PedestrianBehaviour;
use super::replay::Replay;
use super::vehicle::Controls;
use super::walker::HeadedWalker;
use crate::components::{Bicycle, EgoCommand, Pose, RoutePath, Velocity};
use crate::world::Clock;

/// Moves pedestrians by their velocity; heading follows the walking direction (a headed
/// walker's own heading, which a standing walker's sway does not turn).
pub fn move_pedestrians(
    clock: Res<Clock>,
    mut peds: Query<(&mut Pose, &Velocity, Option<&HeadedWalker>), With<PedestrianBehaviour>>,
) {
    for (mut pose, vel, walker) in &mut peds {
        pose.position += vel.linear_mps * clock.dt_s;
        if let Some(w) = walker {
            pose.heading_rad = w.state.heading_rad;
        } else if vel.linear_mps.length_squared() > 1e-4 {
            pose.heading_rad = vel.linear_mps.y.atan2(vel.linear_mps.x);
        }
    }
}

/// Advances a kinematic bicycle by `dt` under `accel` and `steer`; returns the applied acceleration.
pub fn step_bicycle(pose: &mut Pose, bike: &mut Bicycle, accel: f64, steer: f64, dt: f64) -> f64 {
    let a = accel.clamp(-bike.max_decel_mps2, bike.max_accel_mps2);
    let steer = steer.clamp(-bike.max_steer_rad, bike.max_steer_rad);
    let v0 = bike.speed_mps;
    let v1 = (v0 + a * dt).max(0.0);
    let v = 0.5 * (v0 + v1);
    pose.heading_rad += v / bike.wheelbase_m * steer.tan() * dt;
    pose.position += DVec2::from_angle(pose.heading_rad) * v * dt;
    bike.speed_mps = v1;
    (v1 - v0) / dt
}

/// What the bicycle integrator reads and writes.
type BicycleQuery<'a> = (
    &'a mut Pose,
    &'a mut Velocity,
    &'a mut Bicycle,
    &'a mut RoutePath,
    Option<&'a EgoCommand>,
    Option<&'a Controls>,
);

/// Moves the ego (by its `EgoCommand`) and other vehicles (by their `Controls`), and updates
/// route progress.
pub fn move_bicycles(clock: Res<Clock>, mut q: Query<BicycleQuery, Without<Replay>>) {
    let dt = clock.dt_s;
    for (mut pose, mut vel, mut bike, mut route, cmd, controls) in &mut q {
        let (accel, steer) = match (cmd, controls) {
            (Some(c), _) => (c.accel_mps2, c.steer_rad),
            (None, Some(c)) => (c.accel_mps2, c.steer_rad),
            (None, None) => (0.0, 0.0),
        };
        vel.accel_mps2 = step_bicycle(&mut pose, &mut bike, accel, steer, dt);
        vel.linear_mps = DVec2::from_angle(pose.heading_rad) * bike.speed_mps;
        let (s, _) =
            route
                .path
                .project_near(pose.position, route.progress_m, 10.0 + bike.speed_mps * dt);
        route.progress_m = s.max(route.progress_m);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn braking_bicycle_stops_at_the_kinematic_distance() {
        let mut pose = Pose::default();
        let mut bike = Bicycle::car(10.0);
        for _ in 0..100 {
            step_bicycle(&mut pose, &mut bike, -5.0, 0.0, 0.1);
        }
        assert_eq!(bike.speed_mps, 0.0);
        assert!((pose.position.x - 10.0).abs() < 1e-9, "{}", pose.position.x);
    }
}

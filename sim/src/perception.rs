//! Perception: turns true states into each agent's observed history. Today a perfect sensor;
//! range, occlusion, noise and drop-outs slot in here without touching predictor or planner.

use bevy_ecs::prelude::*;

use crate::components::{ObservedHistory, ObservedState, Pose, Velocity};
use crate::world::Clock;

/// Appends this tick's observation of every agent.
pub fn observe(clock: Res<Clock>, mut agents: Query<(&Pose, &Velocity, &mut ObservedHistory)>) {
    for (pose, vel, mut hist) in &mut agents {
        hist.push(ObservedState {
            tick: clock.tick,
            position: pose.position,
            heading_rad: pose.heading_rad,
            velocity_mps: vel.linear_mps,
        });
    }
}

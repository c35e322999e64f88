//! Faults inside a tick. Systems never fail: the first one to find something wrong (a non-finite
//! state, a broken prediction) records a [`Fault`] here, and [`crate::Simulation::step`] turns it
//! into an error of the run, naming the tick, the agent and the quantity.

use bevy_ecs::prelude::*;

use crate::components::{AgentId, AgentKind, Pose, RoutePath, Velocity};
use crate::world::Clock;

/// What went wrong, where and when.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("tick {tick}{}: {what}", agent.map(|a| format!(", agent {}", a.0)).unwrap_or_default())]
pub struct Fault {
    /// Tick at which it was found.
    pub tick: u64,
    /// The agent concerned, if one is.
    pub agent: Option<AgentId>,
    /// What is wrong (names the quantity and the value).
    pub what: String,
}

/// The run's first fault, if any.
#[derive(Resource, Default, Debug)]
pub struct RunFault(Option<Fault>);

impl RunFault {
    /// Records `fault` unless an earlier one is already recorded.
    pub fn raise(&mut self, fault: Fault) {
        if self.0.is_none() {
            self.0 = Some(fault);
        }
    }

    /// The first fault.
    pub fn get(&self) -> Option<&Fault> {
        self.0.as_ref()
    }
}

fn kind_name(k: AgentKind) -> &'static str {
    match k {
        AgentKind::Ego => "ego",
        AgentKind::Vehicle => "vehicle",
        AgentKind::Pedestrian => "pedestrian",
    }
}

/// Stops the run at the first agent whose pose, velocity, acceleration or route progress is not
/// finite.
pub fn check_states(
    clock: Res<Clock>,
    mut fault: ResMut<RunFault>,
    agents: Query<(&AgentId, &AgentKind, &Pose, &Velocity, Option<&RoutePath>)>,
) {
    if fault.get().is_some() {
        return;
    }
    let mut worst: Option<(AgentId, String)> = None;
    for (id, kind, pose, vel, route) in &agents {
        let bad = if !pose.position.is_finite() {
            Some(format!("position {}", pose.position))
        } else if !pose.heading_rad.is_finite() {
            Some(format!("heading {} rad", pose.heading_rad))
        } else if !vel.linear_mps.is_finite() {
            Some(format!("velocity {} m/s", vel.linear_mps))
        } else if !vel.accel_mps2.is_finite() {
            Some(format!("acceleration {} m/s²", vel.accel_mps2))
        } else {
            route
                .filter(|r| !r.progress_m.is_finite())
                .map(|r| format!("route progress {} m", r.progress_m))
        };
        if let Some(what) = bad
            && worst.as_ref().is_none_or(|(w, _)| id < w)
        {
            worst = Some((*id, format!("{} has a non-finite {what}", kind_name(*kind))));
        }
    }
    if let Some((id, what)) = worst {
        fault.raise(Fault {
            tick: clock.tick,
            agent: Some(id),
            what,
        });
    }
}

//! The planner in the loop: every tick, the Planning phase hands the active [`Planner`] the
//! ego's state, the observed agents with their predictions and the map, and writes its answer
//! into the ego's [`EgoCommand`]; a failed or non-finite answer is a fault of the run.

use std::sync::Mutex;

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use crossloop_sim::components::*;
use crossloop_sim::fault::{Fault, RunFault};
use crossloop_sim::map::RoadMap;
use crossloop_sim::record::{PlanRecord, RunLog};
use crossloop_sim::world::{Clock, SimConfig};
use crossloop_sim::{SimTick, TickSystems};

use crate::BaselinePlanner;
use crate::interface::{EgoView, Planner, PlanningScene, SeenAgent};
use crate::probe::PlanningProbe;

/// The planner driving the ego.
#[derive(Resource)]
pub struct ActivePlanner(pub Box<dyn Planner>);

/// Adds a planner to the Planning phase.
pub struct PlannerPlugin {
    planner: Mutex<Option<Box<dyn Planner>>>,
}

impl PlannerPlugin {
    /// A plugin running `planner`.
    pub fn new(planner: Box<dyn Planner>) -> Self {
        Self {
            planner: Mutex::new(Some(planner)),
        }
    }
}

/// The baseline planner with default settings.
impl Default for PlannerPlugin {
    fn default() -> Self {
        Self::new(Box::new(BaselinePlanner::default()))
    }
}

impl Plugin for PlannerPlugin {
    fn build(&self, app: &mut App) {
        let Some(p) = self.planner.lock().ok().and_then(|mut p| p.take()) else {
            return;
        };
        app.insert_resource(ActivePlanner(p))
            .add_systems(SimTick, drive.in_set(TickSystems::Planning));
    }
}

/// The ego's components the host reads.
type EgoParts<'a> = (
    &'a AgentId,
    &'a Pose,
    &'a Bicycle,
    &'a RoutePath,
    &'a RoutePlan,
    &'a Footprint,
    &'a EgoGoal,
    &'a mut EgoCommand,
);

/// An agent's components the host reads.
type AgentParts<'a> = (
    &'a AgentId,
    &'a AgentKind,
    &'a Footprint,
    &'a ObservedHistory,
    Option<&'a Prediction>,
);

/// Asks the active planner for the ego's command; records its speed profile and, with a
/// [`PlanningProbe`], its choice on the true futures.
#[allow(clippy::too_many_arguments)]
pub fn drive(
    clock: Res<Clock>,
    config: Res<SimConfig>,
    map: Res<RoadMap>,
    mut active: ResMut<ActivePlanner>,
    mut fault: ResMut<RunFault>,
    mut probe: Option<ResMut<PlanningProbe>>,
    mut log: Option<ResMut<RunLog>>,
    mut egos: Query<EgoParts, With<Ego>>,
    others: Query<AgentParts, Without<Ego>>,
) {
    if fault.get().is_some() {
        return;
    }
    let mut seen = Vec::with_capacity(others.iter().len());
    seen.extend(
        others
            .iter()
            .filter_map(|(id, kind, footprint, history, prediction)| {
                Some(SeenAgent {
                    id: *id,
                    kind: *kind,
                    footprint,
                    latest: history.latest()?,
                    history,
                    prediction,
                })
            }),
    );
    let agents = in_id_order(seen, |a| a.id);
    let planner = &mut active.0;
    for (id, pose, bicycle, route, plan, footprint, goal, mut cmd) in &mut egos {
        let scene = PlanningScene {
            tick: clock.tick,
            dt_s: clock.dt_s,
            ego: EgoView {
                id: *id,
                pose,
                bicycle,
                route,
                plan,
                footprint,
                target_speed_mps: goal.target_speed_mps,
                command: *cmd,
            },
            agents: &agents,
            map: &map,
        };
        let answer = planner
            .plan(&scene)
            .map_err(|e| e.to_string())
            .and_then(|p| {
                let c = p.command;
                if !c.accel_mps2.is_finite() || !c.steer_rad.is_finite() {
                    return Err(format!(
                        "answered a non-finite command (accel {}, steer {})",
                        c.accel_mps2, c.steer_rad
                    ));
                }
                Ok(p)
            });
        let answer = match answer {
            Ok(a) => a,
            Err(message) => {
                fault.raise(Fault {
                    tick: clock.tick,
                    agent: Some(*id),
                    what: format!("planner `{}`: {message}", planner.name()),
                });
                return;
            }
        };
        if let Some(probe) = probe.as_deref_mut()
            && let Some(choice) = planner.probe(&scene, probe)
        {
            probe.choices.push(choice);
        }
        if let Some(log) = log.as_deref_mut().filter(|_| config.record) {
            if log.planner.is_empty() {
                log.planner = planner.name().to_string();
            }
            if let Some(speeds_mps) = answer.speeds_mps {
                log.plans.push(PlanRecord {
                    tick: clock.tick,
                    speeds_mps,
                });
            }
        }
        cmd.accel_mps2 = answer
            .command
            .accel_mps2
            .clamp(-bicycle.max_decel_mps2, bicycle.max_accel_mps2);
        cmd.steer_rad = answer.command.steer_rad;
    }
}

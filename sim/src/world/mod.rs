//! The world: tick schedule and phases, clock, seeded RNG, and the [`Simulation`] wrapper.

pub mod spawn;

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use bevy_ecs::schedule::{ScheduleLabel, SingleThreadedExecutor};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::error::SimError;
use crate::fault::{RunFault, check_states};
use crate::map::RoadMap;
use crate::profile::stamp;
use crate::{agents, perception, physics, record};

/// The schedule that runs one fixed tick of the simulation.
#[derive(ScheduleLabel, Debug, Clone, PartialEq, Eq, Hash)]
pub struct SimTick;

/// The phases of one tick, in the order of [`TickSystems::ORDER`] (chained in [`SimPlugin`]).
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TickSystems {
    /// Reads the [`spawn::SpawnQueue`]; spawns agents whose trigger is due.
    Spawn,
    /// Reads true poses; writes each agent's `ObservedHistory`.
    Perception,
    /// Reads observed histories and the map; writes `Prediction` (predictor plugin).
    Prediction,
    /// Reads the ego's state, observations and predictions; writes `EgoCommand` (planner plugin).
    Planning,
    /// Reads the agent grid; crossing claims, pedestrian velocities, lane changes, right of way,
    /// vehicle accelerations.
    Behaviours,
    /// Integrates poses from velocities (holonomic pedestrians, kinematic bicycles).
    Kinematics,
    /// Syncs rapier bodies to poses and detects contacts.
    Physics,
    /// Turns contacts into collision records.
    Metrics,
    /// Appends the tick's true states to the run log and advances the clock.
    Record,
}

impl TickSystems {
    /// The phases in tick order (the one place that order is written down).
    pub const ORDER: [TickSystems; 9] = [
        TickSystems::Spawn,
        TickSystems::Perception,
        TickSystems::Prediction,
        TickSystems::Planning,
        TickSystems::Behaviours,
        TickSystems::Kinematics,
        TickSystems::Physics,
        TickSystems::Metrics,
        TickSystems::Record,
    ];
}

/// World settings.
#[derive(Resource, Clone, Debug)]
pub struct SimConfig {
    /// Seed of every random draw.
    pub seed: u64,
    /// Tick length (s); 0.1 by default (10 Hz).
    pub dt_s: f64,
    /// Whether to record every agent's state each tick (the run log).
    pub record: bool,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            dt_s: 0.1,
            record: true,
        }
    }
}

/// Simulation clock: the current tick and the tick length.
#[derive(Resource, Clone, Copy, Debug)]
pub struct Clock {
    /// Ticks completed so far.
    pub tick: u64,
    /// Tick length (s).
    pub dt_s: f64,
}

impl Clock {
    /// Simulated time at the current tick (s).
    pub fn time_s(&self) -> f64 {
        self.tick as f64 * self.dt_s
    }
}

/// The run's seeded random generator: every random draw comes from here.
#[derive(Resource, Debug)]
pub struct SimRng(pub ChaCha8Rng);

/// Adds the world's resources, the tick schedule with its phases, and the core systems.
pub struct SimPlugin {
    /// World settings.
    pub config: SimConfig,
}

impl Plugin for SimPlugin {
    fn build(&self, app: &mut App) {
        let mut schedule = Schedule::new(SimTick);
        schedule.set_executor(SingleThreadedExecutor::new());
        app.add_schedule(schedule);
        app.insert_resource(self.config.clone())
            .insert_resource(Clock {
                tick: 0,
                dt_s: self.config.dt_s,
            })
            .insert_resource(SimRng(ChaCha8Rng::seed_from_u64(self.config.seed)))
            .init_resource::<spawn::SpawnQueue>()
            .init_resource::<agents::walker::PedestrianModel>()
            .init_resource::<agents::AgentGrid>()
            .init_resource::<physics::PhysicsState>()
            .init_resource::<physics::Contacts>()
            .init_resource::<record::RunLog>()
            .init_resource::<RunFault>()
            .init_resource::<agents::junction::RightOfWay>()
            .init_resource::<agents::crossing::CrossingClaims>();
        for w in TickSystems::ORDER.windows(2) {
            app.configure_sets(SimTick, w[1].after(w[0]));
        }
        app.add_systems(SimTick, stamp::<0>.before(TickSystems::ORDER[0]))
            .add_systems(
                SimTick,
                stamp::<1>
                    .after(TickSystems::ORDER[0])
                    .before(TickSystems::ORDER[1]),
            )
            .add_systems(
                SimTick,
                stamp::<2>
                    .after(TickSystems::ORDER[1])
                    .before(TickSystems::ORDER[2]),
            )
            .add_systems(
                SimTick,
                stamp::<3>
                    .after(TickSystems::ORDER[2])
                    .before(TickSystems::ORDER[3]),
            )
            .add_systems(
                SimTick,
                stamp::<4>
                    .after(TickSystems::ORDER[3])
                    .before(TickSystems::ORDER[4]),
            )
            .add_systems(
                SimTick,
                stamp::<5>
                    .after(TickSystems::ORDER[4])
                    .before(TickSystems::ORDER[5]),
            )
            .add_systems(
                SimTick,
                stamp::<6>
                    .after(TickSystems::ORDER[5])
                    .before(TickSystems::ORDER[6]),
            )
            .add_systems(
                SimTick,
                stamp::<7>
                    .after(TickSystems::ORDER[6])
                    .before(TickSystems::ORDER[7]),
            )
            .add_systems(
                SimTick,
                stamp::<8>
                    .after(TickSystems::ORDER[7])
                    .before(TickSystems::ORDER[8]),
            )
            .add_systems(SimTick, stamp::<9>.after(TickSystems::ORDER[8]));
        app.add_systems(
            SimTick,
            (
                spawn::spawn_due,
                ApplyDeferred,
                agents::replay::hand_over,
                ApplyDeferred,
            )
                .chain()
                .in_set(TickSystems::Spawn),
        )
        .add_systems(
            SimTick,
            (
                agents::index_agents,
                agents::crossing::find_claims,
                agents::pedestrian::walk,
                agents::lane_change::change_lanes,
                agents::junction::assign_right_of_way,
                agents::vehicle::drive,
            )
                .chain()
                .in_set(TickSystems::Behaviours),
        )
        .add_systems(
            SimTick,
            (
                agents::kinematics::move_pedestrians,
                agents::kinematics::move_bicycles,
                agents::replay::move_replayed,
            )
                .in_set(TickSystems::Kinematics),
        )
        .add_systems(
            SimTick,
            physics::detect_contacts.in_set(TickSystems::Physics),
        )
        .add_systems(
            SimTick,
            record::collect_collisions.in_set(TickSystems::Metrics),
        )
        .add_systems(
            SimTick,
            (
                check_states,
                record::record_tick,
                record::record_predictions,
                agents::exit::leave_world,
                record::advance_clock,
            )
                .chain()
                .in_set(TickSystems::Record),
        );
    }
}

/// A simulation: a bevy `App` holding the world, ticked with [`Simulation::step`].
pub struct Simulation {
    /// The app (add plugins here before the first step).
    pub app: App,
}

impl Simulation {
    /// A world on `map` with the core plugin and the perfect sensor (insert a
    /// [`perception::SensorModel`] resource to change it).
    pub fn new(map: RoadMap, config: SimConfig) -> Self {
        let mut sim = Self::without_perception(map, config);
        sim.app.add_plugins(perception::PerceptionPlugin::default());
        sim
    }

    /// A world on `map` with the core plugin and no perception: add a system to
    /// `TickSystems::Perception` that writes `ObservedHistory`.
    pub fn without_perception(map: RoadMap, config: SimConfig) -> Self {
        let mut app = App::new();
        app.insert_resource(map);
        app.add_plugins(SimPlugin { config });
        Self { app }
    }

    /// Runs one tick; a fault found during it (or an earlier one) is an error.
    pub fn step(&mut self) -> Result<(), SimError> {
        self.app.world_mut().run_schedule(SimTick);
        match self
            .world()
            .get_resource::<RunFault>()
            .and_then(RunFault::get)
        {
            Some(f) => Err(f.clone().into()),
            None => Ok(()),
        }
    }

    /// The world.
    pub fn world(&self) -> &World {
        self.app.world()
    }

    /// The world, mutably.
    pub fn world_mut(&mut self) -> &mut World {
        self.app.world_mut()
    }
}

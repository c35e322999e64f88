//! Embedding: a host Bevy app with its own frame loop and fixed-step schedule adds the crossloop
//! plugins and runs the simulation tick from that schedule. The run log is the one
//! `Simulation::step` gives for the same scenario (tests/it/embedding.rs checks it byte for byte).
//!
//! ```sh
//! cargo run --release --example host_app -- builtin:crossing_demo --log host.json
//! ```

use std::process::ExitCode;

use bevy_app::{App, Update};
use bevy_ecs::prelude::*;
use bevy_ecs::schedule::ScheduleLabel;
use crossloop_planner::PlannerPlugin;
use crossloop_predictor::plugin::{CvmPredictor, PredictorPlugin};
use crossloop_scenarios::compare::loop_planner;
use crossloop_scenarios::{Scenario, library, runner};
use crossloop_sim::fault::RunFault;
use crossloop_sim::perception::PerceptionPlugin;
use crossloop_sim::record::RunLog;
use crossloop_sim::world::spawn::SpawnQueue;
use crossloop_sim::{SimConfig, SimPlugin, SimTick};

/// The host's own fixed-step schedule (its physics step, say); crossloop ticks inside it.
#[derive(ScheduleLabel, Debug, Clone, PartialEq, Eq, Hash)]
struct HostFixedStep;

/// The host's frame clock: frame length and the time not yet stepped (µs, integers so that
/// five 20 ms frames make exactly one 100 ms step).
#[derive(Resource)]
struct FrameClock {
    frame_us: u64,
    step_us: u64,
    pending_us: u64,
    steps: u64,
}

/// Runs the fixed step as often as the frame's time allows (the host's accumulator).
fn fixed_steps(world: &mut World) {
    let due = {
        let mut c = world.resource_mut::<FrameClock>();
        c.pending_us += c.frame_us;
        let due = c.pending_us / c.step_us;
        c.pending_us -= due * c.step_us;
        c.steps += due;
        due
    };
    for _ in 0..due {
        world.run_schedule(HostFixedStep);
    }
}

/// The crossloop tick, as one exclusive system of the host's schedule.
fn crossloop_tick(world: &mut World) {
    world.run_schedule(SimTick);
}

/// A host app on `scenario`: the crossloop plugins (world, perception, constant velocity, the
/// scenario's planner) and its own schedules.
fn host_app(scenario: &Scenario) -> Result<App, String> {
    let map = runner::load_map(scenario).map_err(|e| e.to_string())?;
    let mut queue = SpawnQueue::default();
    runner::queue_agents(scenario, &map, scenario.seed, &mut queue).map_err(|e| e.to_string())?;
    let planner = loop_planner(scenario, None)
        .instantiate(&runner::map_name(scenario))
        .map_err(|e| e.to_string())?;
    let mut app = App::new();
    // The road's edge, where the scenario's pedestrians walk the sidewalks.
    if let Some(edges) = runner::road_edges(scenario, &map) {
        app.insert_resource(edges);
    }
    app.insert_resource(map)
        .insert_resource(queue)
        .insert_resource(runner::sensor_model(scenario))
        .add_plugins(SimPlugin {
            config: SimConfig {
                seed: scenario.seed,
                dt_s: scenario.dt_s,
                record: true,
            },
        })
        .add_plugins(PerceptionPlugin::default())
        .add_plugins(PredictorPlugin::new(Box::new(CvmPredictor)))
        .add_plugins(PlannerPlugin::new(planner))
        .insert_resource(FrameClock {
            frame_us: 20_000,
            step_us: (scenario.dt_s * 1e6).round() as u64,
            pending_us: 0,
            steps: 0,
        })
        .add_systems(HostFixedStep, crossloop_tick)
        .add_systems(Update, fixed_steps);
    app.finish();
    app.cleanup();
    Ok(app)
}

fn run() -> Result<(), String> {
    let mut scenario_arg = "builtin:crossing_demo".to_string();
    let mut log_path = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--log" => log_path = Some(args.next().ok_or("--log needs a path")?),
            _ => scenario_arg = a,
        }
    }
    let scenario = library::resolve(&scenario_arg).map_err(|e| e.to_string())?;
    let mut app = host_app(&scenario)?;
    let ticks = (scenario.duration_s / scenario.dt_s).round() as u64;
    let mut frames = 0u64;
    while app.world().resource::<FrameClock>().steps < ticks {
        app.update();
        frames += 1;
        if let Some(f) = app.world().resource::<RunFault>().get() {
            return Err(f.to_string());
        }
    }
    let log = app
        .world_mut()
        .remove_resource::<RunLog>()
        .ok_or("no run log")?;
    println!(
        "{}: {frames} host frames, {ticks} crossloop ticks, {} agents, {} collisions, planner {}, predictor {}",
        scenario.name,
        log.agents.len(),
        log.collisions.len(),
        log.planner,
        log.predictor
    );
    if let Some(path) = log_path {
        let json = serde_json::to_vec(&log).map_err(|e| e.to_string())?;
        std::fs::write(&path, json).map_err(|e| format!("{path}: {e}"))?;
    }
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

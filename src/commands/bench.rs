//! `crossloop bench`: throughput benchmarks (figures, not tests).

use std::time::Instant;

use clap::{Args, Subcommand};
use crossloop_planner::PlannerPlugin;
use crossloop_sim::agents::sidewalk::SidewalkWalk;
use crossloop_sim::geometry::Path;
use crossloop_sim::limits::{MAX_AGENTS, MAX_DURATION_S, MAX_JOBS, MAX_TICKS};
use crossloop_sim::map::builtin;
use crossloop_sim::map::road_edge::RoadEdges;
use crossloop_sim::perception::SensorModel;
use crossloop_sim::world::spawn::{
    EgoSpec, ParkedSpec, PedestrianSpec, SpawnQueue, SpawnSpec, VehicleSpec,
};
use crossloop_sim::{SimConfig, Simulation};
use glam::DVec2;

use crate::output::{note, print};
use rand::{Rng, SeedableRng};

/// Benchmark subcommands.
#[derive(Subcommand, Debug)]
pub enum BenchCommand {
    /// World tick without prediction at N agents (single thread).
    Tick(TickArgs),
    /// Snapshot inference throughput on realistic synthetic feature matrices.
    Predict(PredictArgs),
    /// Snapshot training throughput: forward, backward and Adam step of a batch of synthetic
    /// windows (what `train` does per batch).
    Train(TrainBenchArgs),
    /// Closed loop with Snapshot on every pedestrian every tick (single thread).
    Loop(LoopArgs),
    /// Replayed AV2 logs in the closed loop: logs per minute on one core, per predictor.
    Replay(ReplayBenchArgs),
    /// Cost of the external-predictor protocol per tick: a peer against the same predictor in
    /// process.
    Protocol(ProtocolArgs),
}

/// Arguments of `bench protocol`.
#[derive(Args, Debug)]
pub struct ProtocolArgs {
    /// The peer (`exec:PROGRAM ARGS…`); it should predict as `cvm` does.
    #[arg(long, default_value = "exec:python3 clients/python/cvm.py")]
    pub peer: String,
    /// Pedestrians in the crowd.
    #[arg(long, default_value_t = 20)]
    pub pedestrians: usize,
    /// Simulated seconds per run.
    #[arg(long, default_value_t = 60.0)]
    pub seconds: f64,
    /// Also time a planner peer (`exec:PROGRAM ARGS…`) against `--planner`, its in-process
    /// twin (e.g. the `cautious` of `cargo run --example custom_planner -- bench protocol …`).
    #[arg(long, requires = "planner")]
    pub planner_peer: Option<String>,
    /// The in-process planner the planner peer is timed against.
    #[arg(long, requires = "planner_peer")]
    pub planner: Option<String>,
}

/// Arguments of `bench replay`.
#[derive(Args, Debug)]
pub struct ReplayBenchArgs {
    /// AV2 `scenario_*.parquet` files or folders of them (default: ../shared/av2).
    pub paths: Vec<std::path::PathBuf>,
    /// Predictors, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "none,cvm,snapshot")]
    pub predictors: Vec<String>,
    /// Timed runs of each log per predictor (after one warm-up run).
    #[arg(long, default_value_t = 5)]
    pub repeat: usize,
    /// Logs of the split the estimate is for (the AV2 validation split by default).
    #[arg(long, default_value_t = 25_000)]
    pub split: usize,
    /// Snapshot weights (default: `CROSSLOOP_WEIGHTS`, else the embedded weights).
    #[arg(long)]
    pub weights: Option<std::path::PathBuf>,
}

/// Arguments of `bench loop`.
#[derive(Args, Debug)]
pub struct LoopArgs {
    /// Pedestrian counts to measure.
    #[arg(long, value_delimiter = ',', default_value = "1,20")]
    pub pedestrians: Vec<usize>,
    /// Simulated seconds per count.
    #[arg(long, default_value_t = 20.0)]
    pub seconds: f64,
    /// Weights (default: `CROSSLOOP_WEIGHTS`, else the embedded weights).
    #[arg(long)]
    pub weights: Option<std::path::PathBuf>,
}

/// Arguments of `bench train`.
#[derive(Args, Debug)]
pub struct TrainBenchArgs {
    /// Windows per batch.
    #[arg(long, default_value_t = 64)]
    pub batch: usize,
    /// Worker threads (the batch split across them, as `train --threads`).
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Stage-2 steps (each batch split across observation lengths 2…10).
    #[arg(long)]
    pub stage2: bool,
    /// Timed seconds (after one warm-up step).
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `bench predict`.
#[derive(Args, Debug)]
pub struct PredictArgs {
    /// Batch size.
    #[arg(long, default_value_t = 1)]
    pub batch: usize,
    /// Worker threads.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Weights (default: `CROSSLOOP_WEIGHTS`, else the embedded weights).
    #[arg(long)]
    pub weights: Option<std::path::PathBuf>,
    /// Inference engine: the burn graph (flex backend) or the fused CPU path.
    #[arg(long, value_enum, default_value = "fast")]
    pub engine: Engine,
    /// The fast engine's kernels: `portable`, `avx2+fma` or `avx512` (default: the widest this CPU
    /// has).
    #[arg(long)]
    pub isa: Option<crossloop_predictor::fast::Isa>,
    /// Samples whose encoder rows the fast engine runs as one product (1…8).
    #[arg(long, default_value_t = crossloop_predictor::fast::GROUP)]
    pub group: usize,
    /// Timed seconds (after one warm-up second).
    #[arg(long, default_value_t = 3.0)]
    pub seconds: f64,
    /// Print one JSON object (the weights, the rate and, with `--stages`, the stages).
    #[arg(long)]
    pub json: bool,
    /// Then time the fast engine stage by stage on one thread (encoders, each decoder layer,
    /// output): microseconds per sample, share, and the decoder products' GFLOP/s.
    #[arg(long)]
    pub stages: bool,
}

/// Snapshot inference engine.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum Engine {
    /// burn tensor graph on the flex CPU backend.
    Burn,
    /// Fused CPU path (`crossloop_predictor::fast`).
    Fast,
}

/// Largest `bench predict` batch.
const MAX_BATCH: usize = 65_536;

/// Forward-pass cost of one sample with direct convolutions (FLOP), as in the figure.
/// The fast engine's Winograd convolutions execute fewer, so its GFLOP/s are direct-equivalent.
pub const FLOP_PER_SAMPLE: f64 = 64.4e6;

/// Arguments of `bench tick`.
#[derive(Args, Debug)]
pub struct TickArgs {
    /// Agent counts to measure.
    #[arg(long, value_delimiter = ',', default_value = "10,100,1000,10000")]
    pub agents: Vec<usize>,
    /// Timed ticks per count (after 10 warm-up ticks).
    #[arg(long, default_value_t = 100)]
    pub ticks: usize,
    /// Print JSON lines instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Also print where each tick goes, per phase (ms).
    #[arg(long)]
    pub phases: bool,
    /// Ego perception: perfect (default) or realistic (80 m, occlusion, noise, drop-outs).
    #[arg(long, value_enum, default_value = "perfect")]
    pub perception: BenchPerception,
    /// Parked cars between the ego and the pedestrians (occluders).
    #[arg(long, default_value_t = 0)]
    pub occluders: usize,
    /// The model of the pedestrians (docs/realism.md).
    #[arg(long, value_enum, default_value = "headed")]
    pub pedestrian_model: super::dataset::PedestrianModelArg,
    /// Pedestrians choose their own way along the road's edge, each at its own distance from it
    /// (what a `[[crowd]]` member does every tick), instead of walking to a point.
    #[arg(long)]
    pub own_way: bool,
}

/// Sensor model of `bench tick`.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum BenchPerception {
    /// Every agent exactly.
    Perfect,
    /// `SensorModel::realistic()`.
    Realistic,
}

/// Runs the command.
pub fn run(cmd: BenchCommand) -> anyhow::Result<()> {
    match cmd {
        BenchCommand::Tick(a) => tick(a),
        BenchCommand::Predict(a) => predict(a),
        BenchCommand::Train(a) => train(a),
        BenchCommand::Loop(a) => closed_loop(a),
        BenchCommand::Replay(a) => replay(a),
        BenchCommand::Protocol(a) => protocol(a),
    }
}

/// Runs the crowd crossing with in-process constant velocity and with the peer; the difference
/// per tick is what the protocol costs (messages, JSON both ways, the peer's own work).
fn protocol(args: ProtocolArgs) -> anyhow::Result<()> {
    use crossloop_scenarios::PlannerChoice;
    use crossloop_scenarios::compare::{PredictorChoice, run_in_loop};
    let spec = crossloop_sim::peer::PeerSpec::parse(
        &args.peer,
        std::time::Duration::from_secs_f64(crossloop_sim::peer::DEFAULT_TIMEOUT_S),
    )
    .map_err(anyhow::Error::msg)?;
    check_crowd(&[args.pedestrians], args.seconds)?;
    let text = crowd_scenario(args.pedestrians, args.seconds);
    let scenario =
        crossloop_scenarios::Scenario::parse(&text, std::path::Path::new("bench-protocol"))?;
    let ticks = (args.seconds / scenario.dt_s).round();
    let time = |choice: &PredictorChoice,
                planner: Option<&PlannerChoice>|
     -> anyhow::Result<(f64, crossloop_scenarios::RunOutput)> {
        let t0 = Instant::now();
        let out = run_in_loop(&scenario, 1, None, choice, planner)?;
        Ok((t0.elapsed().as_secs_f64() * 1e3 / ticks, out))
    };
    let (own, a) = time(&PredictorChoice::Cvm, None)?;
    let (peer, b) = time(&PredictorChoice::External(std::sync::Arc::new(spec)), None)?;
    let same = a.report.accuracy.ade == b.report.accuracy.ade && a.report.safety == b.report.safety;
    print(&format!(
        "predictor: {} pedestrians, {ticks} ticks: in process {own:.3} ms/tick, through the protocol {peer:.3} ms/tick: {:.3} ms per tick for the protocol and the peer (start-up included); same results: {same}\n",
        args.pedestrians,
        peer - own
    ))?;
    let (Some(twin), Some(peer_spec)) = (&args.planner, &args.planner_peer) else {
        return Ok(());
    };
    let choose =
        |name: &str| super::planner_choice(Some(name), crossloop_sim::peer::DEFAULT_TIMEOUT_S);
    let (twin, peer_planner) = (choose(twin.as_str())?, choose(peer_spec.as_str())?);
    let (own, a) = time(&PredictorChoice::Cvm, twin.as_ref())?;
    let (peer, b) = time(&PredictorChoice::Cvm, peer_planner.as_ref())?;
    let same = a.report.safety == b.report.safety && a.log.ticks == b.log.ticks;
    print(&format!(
        "planner (cvm in process): in process {own:.3} ms/tick, through the protocol {peer:.3} ms/tick: {:.3} ms per tick for the protocol and the peer (start-up included); same runs: {same}\n",
        peer - own
    ))
}

/// Times whole closed-loop runs of replayed logs (loading the parquet and map, matching the
/// AV's lanes, the run and its report) on one thread.
fn replay(args: ReplayBenchArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.repeat >= 1, "--repeat must be at least 1");
    rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build_global()?;
    let paths = if args.paths.is_empty() {
        vec![std::path::PathBuf::from("../shared/av2")]
    } else {
        args.paths.clone()
    };
    let files: Vec<String> = crossloop_scenarios::batch::collect_files(&paths)?
        .into_iter()
        .filter(|f| f.ends_with(".parquet"))
        .collect();
    anyhow::ensure!(
        !files.is_empty(),
        "no AV2 scenario_*.parquet under the given paths"
    );
    let choices = super::compare::choices(&args.predictors, args.weights.clone())?;
    print(&format!(
        "{:<38} {:<9} {:>6} {:>6} {:>6} {:>10} {:>13}\n",
        "log", "predictor", "tracks", "peds", "ticks", "ms/run", "logs/min/core"
    ))?;
    for (name, choice) in args.predictors.iter().zip(&choices) {
        let mut total_s = 0.0;
        for f in &files {
            let scenario = crossloop_scenarios::library::resolve(f)?;
            let first = crossloop_scenarios::compare::run_predicting(&scenario, 0, None, choice)?;
            let t0 = Instant::now();
            for _ in 0..args.repeat {
                crossloop_scenarios::compare::run_predicting(&scenario, 0, None, choice)?;
            }
            let per_run = t0.elapsed().as_secs_f64() / args.repeat as f64;
            total_s += per_run;
            let r = first.report.replay.as_ref();
            let peds = first
                .report
                .agents
                .iter()
                .filter(|a| a.kind == crossloop_sim::components::AgentKind::Pedestrian)
                .count();
            print(&format!(
                "{:<38} {name:<9} {:>6} {peds:>6} {:>6} {:>10.1} {:>13.0}\n",
                r.map_or("?", |r| r.scenario_id.as_str()),
                r.map_or(0, |r| r.tracks.len()),
                first.report.ticks,
                per_run * 1e3,
                60.0 / per_run
            ))?;
        }
        let mean_s = total_s / files.len() as f64;
        let hours = args.split as f64 * mean_s / 3600.0;
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        print(&format!(
            "  {name}: mean {:.1} ms per log, {:.0} logs/min on one core; {} logs: {hours:.2} h on one core, {:.2} h on this machine's {cores} cores, {:.2} h on 10 such machines\n",
            mean_s * 1e3,
            60.0 / mean_s,
            args.split,
            hours / cores as f64,
            hours / (10 * cores) as f64
        ))?;
    }
    Ok(())
}

/// A world of `n` agents at constant density: one ego, 10 % vehicles on parallel straight paths
/// (40 m apart in lanes 4 m apart), the rest pedestrians on a 3 m grid walking to random points
/// (with `own_way`: along the road's edge, each at its distance from it, either way); `parked`
/// cars stand in a row 6 m apart at y = 12 m, between the ego's road and the pedestrians.
pub fn bench_world(
    n: usize,
    parked: usize,
    seed: u64,
    own_way: bool,
) -> anyhow::Result<Simulation> {
    let map = builtin::load("straight_crosswalk")?;
    let edges = own_way.then(|| RoadEdges::of(&map));
    let mut queue = SpawnQueue::default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    queue.push(
        0,
        SpawnSpec::Ego(EgoSpec::on_route(
            &map,
            DVec2::new(5.0, -1.75),
            DVec2::new(195.0, -1.75),
            11.0,
        )?),
    )?;
    let vehicles = n / 10;
    for i in 0..vehicles {
        let lane = (i / 5) as f64;
        let y = -20.0 - 4.0 * lane;
        let x0 = 40.0 * (i % 5) as f64;
        let path = Path::new(vec![DVec2::new(x0, y), DVec2::new(x0 + 1000.0, y)]);
        queue.push(
            0,
            SpawnSpec::Vehicle(VehicleSpec {
                path,
                speed_mps: 10.0,
                attentive: true,
                reaction_time_s: 1.0,
                scripted: false,
                footprint: crossloop_sim::components::Footprint::CAR,
            }),
        )?;
    }
    for i in 0..parked {
        queue.push(
            0,
            SpawnSpec::Parked(ParkedSpec {
                position: DVec2::new(6.0 * i as f64, 12.0),
                heading_rad: 0.0,
                footprint: crossloop_sim::components::Footprint::CAR,
            }),
        )?;
    }
    let peds = n.saturating_sub(vehicles + 1);
    let side = (peds as f64).sqrt().ceil() as usize;
    for i in 0..peds {
        let start = DVec2::new(3.0 * (i % side) as f64, 20.0 + 3.0 * (i / side) as f64);
        let goal = start + DVec2::new(rng.random_range(-50.0..50.0), rng.random_range(-50.0..50.0));
        let sidewalk = edges.as_ref().and_then(|e| {
            let off = -e.signed_distance(start)?;
            let side = if goal.x > start.x { -1.0 } else { 1.0 };
            Some(SidewalkWalk::new(off, side, f64::INFINITY))
        });
        queue.push(
            0,
            SpawnSpec::Pedestrian(PedestrianSpec {
                waypoints: vec![start, goal],
                speed_mps: 1.4,
                kerb_wait: None,
                hesitation: None,
                sidewalk,
                ..PedestrianSpec::walking(Vec::new(), 0.0)
            }),
        )?;
    }
    let mut sim = Simulation::new(
        map,
        SimConfig {
            seed,
            ..SimConfig::default()
        },
    );
    sim.app.insert_resource(queue);
    if let Some(edges) = edges {
        sim.app.insert_resource(edges);
    }
    sim.app.add_plugins(PlannerPlugin::default());
    Ok(sim)
}

fn tick(args: TickArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        (1..=MAX_TICKS as usize).contains(&args.ticks),
        "--ticks must be 1…{MAX_TICKS}"
    );
    anyhow::ensure!(
        args.agents.iter().all(|&n| n <= MAX_AGENTS),
        "--agents: each count must be at most {MAX_AGENTS}"
    );
    anyhow::ensure!(
        args.occluders <= MAX_AGENTS,
        "--occluders must be at most {MAX_AGENTS}"
    );
    if !args.json {
        print(&format!(
            "{:>8} {:>10} {:>12} {:>14} {:>16} {:>11}\n",
            "agents", "occluders", "ms/tick", "µs/agent/tick", "perception ms", "perception"
        ))?;
    }
    for &n in &args.agents {
        let mut sim = bench_world(n, args.occluders, 1, args.own_way)?;
        sim.app.insert_resource(
            crossloop_scenarios::format::PedestrianModelName::from(args.pedestrian_model).model(),
        );
        if let BenchPerception::Realistic = args.perception {
            sim.app.insert_resource(SensorModel::realistic());
        }
        for _ in 0..10 {
            sim.step()?;
        }
        sim.app
            .insert_resource(crossloop_sim::profile::TickProfile::default());
        let t0 = Instant::now();
        for _ in 0..args.ticks {
            sim.step()?;
        }
        let ms = t0.elapsed().as_secs_f64() * 1e3 / args.ticks as f64;
        let phases: Vec<f64> = sim
            .world()
            .get_resource::<crossloop_sim::profile::TickProfile>()
            .map(|p| {
                p.phases
                    .iter()
                    .map(|d| d.as_secs_f64() * 1e3 / args.ticks as f64)
                    .collect()
            })
            .unwrap_or_default();
        let perception_ms = phases.get(1).copied().unwrap_or(0.0);
        if args.phases {
            let split: Vec<String> = crossloop_sim::profile::PHASES
                .iter()
                .zip(&phases)
                .map(|(name, ms)| format!("{name} {ms:.3}"))
                .collect();
            note(&format!("{n} agents, ms per tick: {}", split.join(" / ")));
        }
        if args.json {
            print(&format!(
                "{}\n",
                serde_json::json!({
                    "agents": n, "occluders": args.occluders, "ticks": args.ticks,
                    "pedestrian_model": format!("{:?}", args.pedestrian_model).to_lowercase(),
                    "own_way": args.own_way,
                    "ms_per_tick": ms, "perception_ms_per_tick": perception_ms,
                })
            ))?;
        } else {
            print(&format!(
                "{n:>8} {:>10} {ms:>12.3} {:>14.3} {perception_ms:>16.3} {:>10.1}%\n",
                args.occluders,
                ms * 1e3 / n.max(1) as f64,
                100.0 * perception_ms / ms.max(1e-12)
            ))?;
        }
    }
    Ok(())
}

/// Synthetic but realistic feature matrices: a walking focal, three neighbours, a full map matrix.
fn synthetic_features(
    n: usize,
) -> Vec<(
    crossloop_predictor::train::dataset::SocialMatrix,
    crossloop_predictor::train::dataset::MapMatrix,
)> {
    use crossloop_predictor::model::{MAP_COLS, MAP_ROWS, SOCIAL_COLS, SOCIAL_ROWS};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    (0..n)
        .map(|_| {
            let mut social = [[0.0f32; SOCIAL_COLS]; SOCIAL_ROWS];
            social[0][0] = -1.0;
            for k in 0..10 {
                social[0][2 + 2 * k] = -0.13 * k as f32;
            }
            for row in social.iter_mut().skip(1).take(3) {
                row[0] = 0.6;
                for v in row.iter_mut().skip(1) {
                    *v = rng.random_range(-15.0..15.0);
                }
            }
            let mut map = [[0.0f32; MAP_COLS]; MAP_ROWS];
            for (i, row) in map.iter_mut().enumerate() {
                *row = [
                    if i % 3 == 0 { 0.3 } else { -0.9 },
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-20.0..20.0),
                    rng.random_range(-20.0..20.0),
                    rng.random_range(-20.0..20.0),
                    rng.random_range(-20.0..20.0),
                ];
            }
            (social, map)
        })
        .collect()
}

fn train(args: TrainBenchArgs) -> anyhow::Result<()> {
    use crossloop_predictor::features::windows::FUTURE_STEPS;
    use crossloop_predictor::train::{TrainConfig, Trainer, dataset::Window};
    anyhow::ensure!(
        (1..=MAX_BATCH).contains(&args.batch) && (1..=MAX_JOBS).contains(&args.threads),
        "--batch must be 1…{MAX_BATCH} and --threads 1…{MAX_JOBS}"
    );
    anyhow::ensure!(
        args.seconds.is_finite() && args.seconds > 0.0 && args.seconds <= 3600.0,
        "--seconds must be in (0, 3600]"
    );
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads)
        .build()?;
    // A pedestrian walking on at 1.3 m/s: the loss stays of the order of real training's.
    let mut future = [[0.0f32; 2]; FUTURE_STEPS];
    for (k, p) in future.iter_mut().enumerate() {
        *p = [0.13 * (k + 1) as f32, 0.0];
    }
    let batch: Vec<Window> = synthetic_features(args.batch)
        .into_iter()
        .map(|(social, map)| Window {
            social,
            map: Box::new(map),
            future,
        })
        .collect();
    let mut trainer = Trainer::new(TrainConfig {
        batch_size: args.batch,
        ..TrainConfig::default()
    })?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let (steps, secs) = pool.install(|| -> anyhow::Result<(usize, f64)> {
        trainer.step(&batch, args.stage2, &mut rng)?;
        let t0 = Instant::now();
        let mut n = 0;
        while t0.elapsed().as_secs_f64() < args.seconds || n == 0 {
            trainer.step(&batch, args.stage2, &mut rng)?;
            n += 1;
        }
        Ok((n, t0.elapsed().as_secs_f64()))
    })?;
    let ms_per_step = secs * 1e3 / steps as f64;
    let windows_per_s = (steps * args.batch) as f64 / secs;
    if args.json {
        print(&format!(
            "{}\n",
            serde_json::json!({"batch": args.batch, "threads": args.threads, "stage2": args.stage2, "steps": steps, "ms_per_step": ms_per_step, "windows_per_s": windows_per_s})
        ))
    } else {
        print(&format!(
            "training steps, batch {} on {} thread(s){}: {ms_per_step:.1} ms per step, {windows_per_s:.1} windows/s\n",
            args.batch,
            args.threads,
            if args.stage2 { ", stage 2" } else { "" }
        ))
    }
}

fn predict(args: PredictArgs) -> anyhow::Result<()> {
    use burn::tensor::Device;
    use crossloop_predictor::model::SnapshotInput;
    anyhow::ensure!(
        (1..=MAX_BATCH).contains(&args.batch) && (1..=MAX_JOBS).contains(&args.threads),
        "--batch must be 1…{MAX_BATCH} and --threads 1…{MAX_JOBS}"
    );
    anyhow::ensure!(
        (1..=crossloop_predictor::fast::GROUP).contains(&args.group),
        "--group must be 1…{}",
        crossloop_predictor::fast::GROUP
    );
    anyhow::ensure!(
        args.seconds.is_finite() && args.seconds > 0.0 && args.seconds <= 3600.0,
        "--seconds must be in (0, 3600]"
    );
    anyhow::ensure!(
        !args.stages || matches!(args.engine, Engine::Fast),
        "--stages times the fast engine's stages (--engine fast)"
    );
    rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads)
        .build_global()?;
    let device = Device::flex();
    let (model, id) = super::model::load_weights(args.weights.as_deref())?;
    if !args.json {
        print(&format!("weights: {id}\n"))?;
    }
    let mut fast =
        crossloop_predictor::fast::FastSnapshot::from_model(&model).with_group(args.group);
    if let Some(isa) = args.isa {
        fast = fast.with_isa(isa)?;
    }
    let isa = fast.isa().name();
    let mut input = SnapshotInput::default();
    for (social, map) in synthetic_features(args.batch) {
        input.push(&social, &map);
    }
    let run_for = |secs: f64| -> anyhow::Result<(usize, f64)> {
        let t0 = Instant::now();
        let mut n = 0;
        while t0.elapsed().as_secs_f64() < secs || n == 0 {
            match args.engine {
                Engine::Burn => std::hint::black_box(model.forward(&input, &device)?),
                Engine::Fast => std::hint::black_box(fast.forward(&input)?),
            };
            n += 1;
        }
        Ok((n, t0.elapsed().as_secs_f64()))
    };
    run_for(1.0)?;
    let (n, secs) = run_for(args.seconds)?;
    let ms_per_batch = secs * 1e3 / n as f64;
    let samples_per_s = (n * args.batch) as f64 / secs;
    let profile = if args.stages {
        Some(stage_profile(&fast, &input, args.seconds)?)
    } else {
        None
    };
    if args.json {
        let mut report = serde_json::json!({"weights": id.to_string(), "batch": args.batch, "threads": args.threads, "isa": isa, "samples_per_s": samples_per_s, "ms_per_batch": ms_per_batch});
        if let Some(p) = &profile {
            report["stages"] = p
                .stages
                .iter()
                .map(|s| {
                    serde_json::json!({"stage": s.name, "us_per_sample": p.per_sample(s.seconds) * 1e6, "flop_per_sample": s.flop})
                })
                .collect();
        }
        print(&format!("{report}\n"))?;
    } else {
        print(&format!(
            "{:?} ({isa})  batch {:>4}  threads {}  {:>9.3} ms/batch  {:>8.1} samples/s  {:>6.1} GFLOP/s (direct-equivalent)\n",
            args.engine,
            args.batch,
            args.threads,
            ms_per_batch,
            samples_per_s,
            samples_per_s * FLOP_PER_SAMPLE / 1e9
        ))?;
        if let Some(p) = &profile {
            print(&stage_table(p))?;
        }
    }
    Ok(())
}

/// The fast engine's stage times on `input`, summed over runs for about `seconds`.
fn stage_profile(
    fast: &crossloop_predictor::fast::FastSnapshot,
    input: &crossloop_predictor::model::SnapshotInput,
    seconds: f64,
) -> anyhow::Result<crossloop_predictor::fast::Profile> {
    let t0 = Instant::now();
    let (_, mut total) = fast.profile(input)?;
    while t0.elapsed().as_secs_f64() < seconds {
        let (_, p) = fast.profile(input)?;
        for (sum, stage) in total.stages.iter_mut().zip(p.stages) {
            sum.seconds += stage.seconds;
        }
        total.samples += p.samples;
    }
    Ok(total)
}

/// Microseconds per sample, share of the total and (decoder layers) products' GFLOP/s.
fn stage_table(p: &crossloop_predictor::fast::Profile) -> String {
    let total: f64 = p.stages.iter().map(|s| s.seconds).sum();
    let mut out = String::from(
        "stage (one thread)                          µs/sample   share   products' GFLOP/s\n",
    );
    for s in &p.stages {
        let rate = s
            .flop
            .map(|f| format!("{:>8.1}", f / p.per_sample(s.seconds) / 1e9))
            .unwrap_or_default();
        out += &format!(
            "{:<44}{:>9.1} {:>6.1} %   {rate}\n",
            s.name,
            p.per_sample(s.seconds) * 1e6,
            100.0 * s.seconds / total
        );
    }
    out += &format!("{:<44}{:>9.1}\n", "total", p.per_sample(total) * 1e6);
    out
}

/// Checks the crowd's flags: `--pedestrians` at most [`MAX_AGENTS`], `--seconds` in
/// (0, [`MAX_DURATION_S`]], before a scenario is written from them.
fn check_crowd(pedestrians: &[usize], seconds: f64) -> anyhow::Result<()> {
    if let Some(n) = pedestrians.iter().find(|&&n| n > MAX_AGENTS) {
        anyhow::bail!("--pedestrians {n}: must be at most {MAX_AGENTS}");
    }
    anyhow::ensure!(
        seconds.is_finite() && seconds > 0.0 && seconds <= MAX_DURATION_S,
        "--seconds {seconds:?}: must be in (0, {MAX_DURATION_S}] s"
    );
    Ok(())
}

/// A crossing with `n` pedestrians walking over the crosswalk and its kerbs in both directions.
fn crowd_scenario(n: usize, seconds: f64) -> String {
    let mut s = format!(
        "name = \"crowd_{n}\"\nmap = \"builtin:straight_crosswalk\"\nduration_s = {seconds}\n\n[ego]\nstart = [20.0, -1.75]\ngoal = [190.0, -1.75]\nspeed_kmh = 40.0\n"
    );
    for i in 0..n {
        let x = 98.5 + 3.0 * (i % 2) as f64 + 0.1 * (i / 2) as f64;
        let (y0, y1) = if i % 2 == 0 {
            (-9.0 - 0.8 * (i / 2) as f64, 9.0)
        } else {
            (9.0 + 0.8 * (i / 2) as f64, -9.0)
        };
        s.push_str(&format!("\n[[pedestrian]]\nwaypoints = [[{x}, {y0}], [{x}, {y1}], [{x}, {y0}]]\nspeed_kmh = 4.5\n"));
    }
    s
}

fn closed_loop(args: LoopArgs) -> anyhow::Result<()> {
    use crossloop_predictor::features::Selection;
    use crossloop_predictor::plugin::{PredictorPlugin, SnapshotPredictor};
    use crossloop_scenarios::runner::{RunOptions, build};
    use crossloop_sim::profile::{PHASES, TickProfile};
    check_crowd(&args.pedestrians, args.seconds)?;
    rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build_global()?;
    let (model, id) = super::model::load_weights(args.weights.as_deref())?;
    print(&format!("weights: {id}\n"))?;
    print(&format!(
        "{:>5} {:>10} {:>12}   per-tick split (ms): network / features / planning / physics / rest\n",
        "peds", "sim s/s", "ms/tick"
    ))?;
    for &n in &args.pedestrians {
        let text = crowd_scenario(n, args.seconds);
        let scenario =
            crossloop_scenarios::Scenario::parse(&text, std::path::Path::new("bench-loop"))?;
        let opts = RunOptions {
            planner: crossloop_planner::PlannerKind::Predictive(
                crossloop_planner::PredictivePlanner::default(),
            ),
            ..RunOptions::default()
        };
        let predictor = std::sync::Arc::new(SnapshotPredictor::new(&model, Selection::Distance));
        let mut sim = build(&scenario, &opts, |app| {
            app.add_plugins(PredictorPlugin::new(Box::new(predictor.clone())));
        })?;
        sim.app.insert_resource(TickProfile::default());
        let ticks = (args.seconds / scenario.dt_s).round() as u64;
        let t0 = Instant::now();
        for _ in 0..ticks {
            sim.step()?;
        }
        let wall = t0.elapsed().as_secs_f64();
        let profile = sim.world().resource::<TickProfile>();
        let per_tick = |d: std::time::Duration| d.as_secs_f64() * 1e3 / ticks as f64;
        let (features, network) = predictor.timings();
        let phase = |name: &str| {
            PHASES
                .iter()
                .position(|p| *p == name)
                .map_or(0.0, |i| per_tick(profile.phases[i]))
        };
        let total = wall * 1e3 / ticks as f64;
        let (net, feat, plan, phys) = (
            per_tick(network),
            per_tick(features),
            phase("planning"),
            phase("physics"),
        );
        print(&format!(
            "{n:>5} {:>10.1} {total:>12.3}   {net:.3} / {feat:.3} / {plan:.3} / {phys:.3} / {:.3}   (all but the network: {:.0} %)\n",
            args.seconds / wall,
            total - net - feat - plan - phys,
            100.0 * (total - net) / total
        ))?;
    }
    Ok(())
}

//! Perception: occlusion of the obstructed child from geometry, the zero-noise sensor against
//! the perfect one byte for byte, and the injected noise statistics.

use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use bevy_ecs::prelude::*;
use crossloop_predictor::plugin::{CvmPredictor, PredictorPlugin};
use crossloop_scenarios::Scenario;
use crossloop_scenarios::format::{PlannerName, perception_overrides};
use crossloop_scenarios::runner::{self, RunOptions, planner_for};
use crossloop_sim::components::{AgentId, AgentKind, Footprint, ObservedHistory, Pose, Velocity};
use crossloop_sim::perception::SensorModel;
use crossloop_sim::perception::tracker::Track;
use crossloop_sim::record::RunLog;
use crossloop_sim::world::Clock;
use crossloop_sim::{SimTick, TickSystems};
use glam::DVec2;

fn library(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios/library")
        .join(name)
}

/// `scenario` with the perception overrides `spec` added to its own.
fn with(scenario: &Scenario, spec: &str) -> Scenario {
    let mut s = scenario.clone();
    s.overrides
        .extend(perception_overrides(spec).expect("spec"));
    s.overridden().expect("overridden")
}

/// Whether the segment `a → b` passes through the rectangle (centre `c`, heading `h`, extents
/// `fp`) before `b` (slab clipping in the rectangle's frame; written here independently of the
/// parry ray casts the simulator uses).
fn segment_hits_box(a: DVec2, b: DVec2, c: DVec2, h: f64, fp: Footprint) -> bool {
    let rot = DVec2::from_angle(-h);
    let (p, d) = (rot.rotate(a - c), rot.rotate(b - a));
    let half = DVec2::new(0.5 * fp.length_m, 0.5 * fp.width_m);
    let (mut t0, mut t1) = (0.0f64, 1.0f64 - 1e-4);
    for (o, v, e) in [(p.x, d.x, half.x), (p.y, d.y, half.y)] {
        if v.abs() < 1e-12 {
            if o.abs() > e {
                return false;
            }
            continue;
        }
        let (mut lo, mut hi) = ((-e - o) / v, (e - o) / v);
        if lo > hi {
            std::mem::swap(&mut lo, &mut hi);
        }
        t0 = t0.max(lo);
        t1 = t1.min(hi);
        if t0 > t1 {
            return false;
        }
    }
    true
}

/// The 8 outline points: corners and edge midpoints.
fn outline(c: DVec2, h: f64, fp: Footprint) -> Vec<DVec2> {
    let f = DVec2::from_angle(h) * 0.5 * fp.length_m;
    let l = DVec2::from_angle(h).perp() * 0.5 * fp.width_m;
    vec![
        c + f + l,
        c + l,
        c - f + l,
        c - f,
        c - f - l,
        c - l,
        c + f - l,
        c + f,
    ]
}

/// The first tick at which the child is in sight of the ego's sensor past the parked cars, by
/// geometry from the logged poses (perception at tick t sees the states recorded at t − 1).
fn first_visible_by_geometry(log: &RunLog, child: AgentId, model: &SensorModel) -> Option<u64> {
    let ego = log.ego()?;
    let parked: Vec<AgentId> = log
        .agents
        .iter()
        .filter(|a| a.kind == AgentKind::Vehicle)
        .map(|a| a.id)
        .collect();
    let child_fp = log.agent(child)?.footprint;
    log.ticks.iter().map(|t| t.tick + 1).find(|&tick| {
        let (Some(e), Some(c)) = (log.state(tick - 1, ego), log.state(tick - 1, child)) else {
            return false;
        };
        let sensor = e.position + DVec2::from_angle(e.heading_rad) * model.mount_forward_m;
        let clear = outline(c.position, c.heading_rad, child_fp)
            .into_iter()
            .filter(|p| {
                parked.iter().all(|&id| {
                    let (Some(s), Some(info)) = (log.state(tick - 1, id), log.agent(id)) else {
                        return true;
                    };
                    !segment_hits_box(sensor, *p, s.position, s.heading_rad, info.footprint)
                })
            })
            .count();
        clear >= model.min_visible_points
    })
}

/// Per tick, each pedestrian's observed-history length as the predictor plugin gets it.
type Lengths = Arc<Mutex<Vec<(u64, AgentId, usize)>>>;

fn record_lengths(app: &mut bevy_app::App, into: Lengths) {
    app.add_systems(
        SimTick,
        (move |clock: Res<Clock>, q: Query<(&AgentId, &AgentKind, &ObservedHistory)>| {
            let mut v = into.lock().expect("lock");
            for (id, k, h) in &q {
                if *k == AgentKind::Pedestrian && !h.states().is_empty() {
                    v.push((clock.tick, *id, h.states().len()));
                }
            }
        })
        .after(TickSystems::Perception)
        .before(TickSystems::Prediction),
    );
}

#[test]
fn the_obstructed_child_is_seen_only_past_the_parked_car_front_then_predicted_from_1_2_3_observations()
 {
    let file = Scenario::load(&library("cpnco.toml")).expect("CPNCO");
    for (spec, latency_ticks) in [
        ("occlusion=true", 0u64),
        ("occlusion=true,start_latency_s=0.2", 2),
    ] {
        let scenario = with(&file, spec);
        let model = runner::sensor_model(&scenario);
        let lengths: Lengths = Arc::default();
        let opts = RunOptions {
            planner: planner_for(&scenario, PlannerName::Predictive),
            ..RunOptions::default()
        };
        let rec = lengths.clone();
        let out = runner::run_with(&scenario, &opts, |app| {
            app.add_plugins(PredictorPlugin::new(Box::new(CvmPredictor)));
            record_lengths(app, rec);
        })
        .expect("run");
        let child = out
            .log
            .agents
            .iter()
            .find(|a| a.kind == AgentKind::Pedestrian)
            .expect("child")
            .id;
        let expected = first_visible_by_geometry(&out.log, child, &model).expect("emerges");
        let events = out
            .report
            .perception
            .pedestrians
            .iter()
            .find(|e| e.id == child)
            .expect("events")
            .clone();
        let visible = events.first_visible.expect("seen");
        assert_eq!(visible.tick, expected, "{spec}: first visible tick");
        assert!(expected > 10, "hidden at the start: {expected}");
        // Before it, the child is in range and in view (all around): only the cars hide it.
        let start = out.log.state(0, child).expect("child").position;
        assert!(start.y < -3.7 - 0.3, "behind the cars' line: {start}");
        let tracked = events.first_tracked.expect("tracked").tick;
        assert_eq!(tracked, expected + latency_ticks, "{spec}");
        let seen: Vec<(u64, usize)> = lengths
            .lock()
            .expect("lock")
            .iter()
            .filter(|(_, id, _)| *id == child)
            .map(|(t, _, n)| (*t, *n))
            .collect();
        assert_eq!(
            seen[0].0, tracked,
            "{spec}: the first history is at the first track tick"
        );
        let first12: Vec<usize> = seen.iter().take(12).map(|(_, n)| *n).collect();
        assert_eq!(first12, [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 10, 10], "{spec}");
        // The first real prediction is made from two observations.
        let predicted = events.first_predicted.expect("predicted").tick;
        assert_eq!(predicted, tracked + 1, "{spec}");
        let d = visible.distance_m.expect("distance");
        assert!(
            d > 0.0 && d < 40.0,
            "{spec}: ego {d} m before the conflict point"
        );
    }
    // With the perfect sensor the child is seen from its first tick.
    let perfect = runner::run(&with(&file, "perfect"), &RunOptions::default()).expect("run");
    let e = &perfect.report.perception.pedestrians[0];
    assert_eq!(e.first_visible.expect("seen").tick, 0);
}

fn report_json(out: &runner::RunOutput) -> String {
    let mut r = out.report.clone();
    r.perception.sensor = SensorModel::perfect();
    serde_json::to_string(&r).expect("json")
}

#[test]
fn a_sensor_with_no_noise_drop_outs_or_latency_reproduces_the_perfect_run_byte_for_byte() {
    for name in ["cpnco.toml", "urban_four_way.toml", "urban_oncoming.toml"] {
        let file = with(
            &Scenario::load(&library(name)).expect("library file"),
            "perfect",
        );
        let choice = crossloop_scenarios::compare::PredictorChoice::Cvm;
        let run = |s: &Scenario| {
            crossloop_scenarios::compare::run_predicting(s, s.seed, None, &choice).expect("run")
        };
        let perfect = run(&file);
        // Range and field of view that hide nothing, the tracker's coasting on: the whole
        // sensor path runs (not the perfect shortcut), and must change nothing.
        let zero = with(
            &file,
            "preset=\"realistic\",range_m=1000,occlusion=false,noise_m=0,heading_noise_deg=0,dropout=0,start_latency_s=0",
        );
        assert!(!runner::sensor_model(&zero).is_perfect());
        let zero_out = run(&zero);
        assert_eq!(report_json(&perfect), report_json(&zero_out), "{name}");
        assert_eq!(perfect.log.predictions, zero_out.log.predictions, "{name}");
        // The comparison can fail: 0.1 m of noise changes the run.
        let noisy = run(&with(&zero, "noise_m=0.1"));
        assert_ne!(report_json(&perfect), report_json(&noisy), "{name}");
    }
}

/// (observed − true) position, heading and velocity errors of every non-ego agent observed
/// this tick, with the number of detections its track has had.
type Sample = (DVec2, f64, DVec2, u32);
type Errors = Arc<Mutex<Vec<Sample>>>;

fn noise_samples(spec: &str, ticks: u64) -> Vec<Sample> {
    // Different seeds, so that no two runs share noise draws.
    [
        "urban_group.toml",
        "urban_crosswalk_queue.toml",
        "urban_four_way.toml",
    ]
    .iter()
    .zip(11..)
    .flat_map(|(f, seed)| noise_samples_of(f, seed, spec, ticks))
    .collect()
}

fn noise_samples_of(name: &str, seed: u64, spec: &str, ticks: u64) -> Vec<Sample> {
    let file = Scenario::load(&library(name)).expect("library file");
    let scenario = with(&file, spec);
    let errors: Errors = Arc::default();
    let into = errors.clone();
    let opts = RunOptions {
        seed: Some(seed),
        planner: planner_for(&scenario, PlannerName::Baseline),
        ..RunOptions::default()
    };
    let mut sim = runner::build(&scenario, &opts, |app| {
        app.add_systems(
            SimTick,
            (move |clock: Res<Clock>,
                   q: Query<(&AgentKind, &Pose, &Velocity, &ObservedHistory, &Track)>| {
                let mut v = into.lock().expect("lock");
                for (k, pose, vel, h, track) in &q {
                    if let (false, Some(s)) = (*k == AgentKind::Ego, h.latest())
                        && s.tick == clock.tick
                    {
                        v.push((
                            s.position - pose.position,
                            s.heading_rad - pose.heading_rad,
                            s.velocity_mps - vel.linear_mps,
                            track.updates,
                        ));
                    }
                }
            })
            .after(TickSystems::Perception)
            .before(TickSystems::Prediction),
        );
    })
    .expect("build");
    for _ in 0..ticks {
        sim.step().expect("tick");
    }
    errors.lock().expect("lock").clone()
}

fn std_dev(xs: impl Iterator<Item = f64> + Clone) -> (f64, f64) {
    let n = xs.clone().count() as f64;
    let mean = xs.clone().sum::<f64>() / n;
    let var = xs.map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

#[test]
fn injected_noise_matches_its_sigma_within_ten_percent() {
    // Raw detections (α = 1, β = 0): the published error is the injected noise.
    let raw = noise_samples(
        "noise_m=0.2,heading_noise_deg=5,tracker_alpha=1,tracker_beta=0",
        300,
    );
    assert!(raw.len() > 2000, "{} samples", raw.len());
    let n = raw.len() as f64;
    for (axis, (mean, sd)) in [
        ("x", std_dev(raw.iter().map(|e| e.0.x))),
        ("y", std_dev(raw.iter().map(|e| e.0.y))),
    ] {
        assert!((sd / 0.2 - 1.0).abs() < 0.1, "{axis}: σ {sd}");
        assert!(
            mean.abs() < 4.0 * 0.2 / n.sqrt(),
            "{axis}: mean {mean} of {n}"
        );
    }
    let (_, sd_h) = std_dev(raw.iter().map(|e| e.1));
    assert!(
        (sd_h / 5f64.to_radians() - 1.0).abs() < 0.1,
        "heading σ {sd_h}"
    );
    // The default α–β tracker: position and velocity errors as the steady state predicts, once
    // the start-up gains have settled (tracks with 30 detections or more).
    let filtered: Vec<Sample> = noise_samples("noise_m=0.2", 300)
        .into_iter()
        .filter(|s| s.3 >= 30)
        .collect();
    assert!(filtered.len() > 1000, "{} settled samples", filtered.len());
    let (a, b) = (0.5f64, 0.1f64);
    let den = a * (4.0 - 2.0 * a - b);
    let sd_p = 0.2 * ((2.0 * a * a + 2.0 * b - 3.0 * a * b) / den).sqrt();
    let sd_v = 0.2 / 0.1 * (2.0 * b * b / den).sqrt();
    let (_, got_p) = std_dev(filtered.iter().map(|e| e.0.x));
    let (_, got_v) = std_dev(filtered.iter().map(|e| e.2.x));
    assert!(
        (got_p / sd_p - 1.0).abs() < 0.1,
        "filtered σ {got_p} vs {sd_p}"
    );
    assert!(
        (got_v / sd_v - 1.0).abs() < 0.1,
        "velocity σ {got_v} vs {sd_v}"
    );
}

#[test]
fn perception_settings_are_checked_and_swept() {
    let file = Scenario::load(&library("cpnco.toml")).expect("CPNCO");
    let mut bad = file.clone();
    bad.overrides = perception_overrides("noise_m=-1").expect("spec");
    let e = bad.overridden().expect_err("negative noise").to_string();
    assert!(e.contains("perception.noise_m"), "{e}");
    bad.overrides = perception_overrides("nosie_m=0.1").expect("spec");
    let e = bad.overridden().expect_err("typo").to_string();
    assert!(e.contains("noise_m"), "did you mean: {e}");
    let text = "name = \"o\"\nmap = \"builtin:straight_crosswalk\"\nduration_s = 5.0\n\n[perception]\nocclusion = true\n\n[[occluder]]\npolygon = [[0.0, 0.0], [1.0, 1.0]]\n";
    let e = Scenario::parse(text, std::path::Path::new("o.toml"))
        .expect_err("two points")
        .to_string();
    assert!(e.starts_with("o.toml:9:"), "{e}");
    assert!(e.contains("occluder.0.polygon"), "{e}");
    let ok = text.replace("[1.0, 1.0]]", "[1.0, 1.0], [0.0, 2.0]]");
    let s = Scenario::parse(&ok, std::path::Path::new("o.toml")).expect("three points");
    let m = runner::sensor_model(&s);
    assert!(m.occlusion && m.occluders.len() == 1 && m.occluders[0].len() == 3);
    let mut swept = file.clone();
    swept.overrides = perception_overrides("realistic").expect("spec");
    let sweep: toml::Table = toml::from_str(
        "\"perception.noise_m\" = [0.0, 0.3]\n\"perception.start_latency_s\" = [0.0, 0.5]",
    )
    .expect("toml");
    swept.sweep = Some(sweep);
    let variants = swept.variants().expect("variants");
    assert_eq!(variants.len(), 4);
    assert_eq!(
        variants[3].variant_name(),
        "CPNCO-50[noise_m=0.3,start_latency_s=0.5,perception=realistic]"
    );
    let m = runner::sensor_model(&variants[3]);
    assert_eq!((m.noise_sigma_m, m.start_latency_s), (0.3, 0.5));
    assert_eq!(m.range_m, Some(80.0));
}

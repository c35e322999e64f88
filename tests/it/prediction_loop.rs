//! Prediction in the loop: closed-loop accuracy, earlier braking, fewer or softer collisions, and
//! deterministic paired comparisons.

use super::helpers::require_shared;
use std::path::Path;

use crossloop_scenarios::Scenario;
use crossloop_scenarios::compare::{PredictorChoice, compare, run_with_predictor};
use crossloop_scenarios::runner::RunOutput;
use crossloop_sim::components::AgentKind;

use super::helpers::snapshot_choice;

fn scenario(text: &str) -> Scenario {
    Scenario::parse(text, Path::new("loop.toml")).expect("valid scenario")
}

/// First tick at which the ego brakes harder than 0.5 m/s².
fn first_brake(out: &RunOutput) -> Option<u64> {
    let ego = out.log.ego()?;
    out.log
        .ticks
        .iter()
        .find(|t| {
            out.log
                .state(t.tick, ego)
                .is_some_and(|s| s.accel_mps2 < -0.5)
        })
        .map(|t| t.tick)
}

// A walker at constant velocity: the straight legs (the headed walker's wander is not).
const CONSTANT_CROSSING: &str = r#"
name = "constant_crossing"
map = "builtin:straight_crosswalk"
duration_s = 12.0
pedestrian_model = "legs"

[ego]
start = [20.0, -1.75]
goal = [190.0, -1.75]
speed_kmh = 40.0

[[pedestrian]]
waypoints = [[100.0, -12.0], [100.0, 60.0]]
speed_kmh = 5.0
"#;

#[test]
fn constant_velocity_crossing_cvm_is_exact_snapshot_is_scored_alike_and_prediction_brakes_earlier()
{
    require_shared!();
    let s = scenario(CONSTANT_CROSSING);
    let none = run_with_predictor(&s, 1, &PredictorChoice::None).expect("none");
    let cvm = run_with_predictor(&s, 1, &PredictorChoice::Cvm).expect("cvm");
    let snap = run_with_predictor(&s, 1, &snapshot_choice()).expect("snapshot");
    let a = &cvm.report.accuracy;
    assert_eq!(a.predictor, "cvm");
    assert!(a.predictions > 30, "{a:?}");
    let ade = a.ade.expect("complete predictions");
    assert!(ade < 0.05, "CVM closed-loop ADE {ade}");
    let b = &snap.report.accuracy;
    assert_eq!(b.predictor, "snapshot");
    assert_eq!(b.predictions, a.predictions, "same set of predictions");
    assert!(b.ade.is_some_and(f64::is_finite) && b.fde.is_some_and(f64::is_finite));
    assert_eq!(none.report.accuracy.predictions, 0);
    let (tn, tc) = (
        first_brake(&none).expect("none brakes"),
        first_brake(&cvm).expect("cvm brakes"),
    );
    assert!(tc < tn, "cvm brakes at tick {tc}, none at {tn}");
    for out in [&none, &cvm, &snap] {
        assert_eq!(out.report.safety.ego_pedestrian_collisions, 0);
    }
}

/// A child darting out in front of the ego, timed to the tenth of a second: on straight legs, so
/// that the headed walker's fluctuations (tens of centimetres over the dart) do not decide
/// whether it is hit.
const DART_OUT: &str = r#"
name = "dart_out"
map = "builtin:straight_crosswalk"
duration_s = 8.0
pedestrian_model = "legs"

[ego]
start = [20.0, -1.75]
goal = [190.0, -1.75]
speed_kmh = 40.0

[[pedestrian]]
waypoints = [[60.0, -5.0], [60.0, 8.0]]
speed_kmh = 14.0
spawn_s = SPAWN
"#;

#[test]
fn a_pedestrian_darting_out_hits_the_non_predicting_ego_harder() {
    let s = scenario(&DART_OUT.replace("SPAWN", "2.5"));
    let none = run_with_predictor(&s, 1, &PredictorChoice::None).expect("none");
    let cvm = run_with_predictor(&s, 1, &PredictorChoice::Cvm).expect("cvm");
    let impact = |o: &RunOutput| o.report.safety.impact_speed_mps.unwrap_or(0.0);
    assert!(
        none.report.safety.ego_pedestrian_collisions >= 1,
        "the scenario must be critical without prediction: {:?}",
        none.report.safety
    );
    assert!(
        cvm.report.safety.ego_pedestrian_collisions == 0 || impact(&cvm) < impact(&none),
        "none {:?} vs cvm {:?}",
        none.report.safety,
        cvm.report.safety
    );
    assert!(impact(&cvm) < impact(&none));
    let ped = none
        .report
        .agents
        .iter()
        .find(|a| a.kind == AgentKind::Pedestrian)
        .expect("pedestrian");
    assert_eq!(ped.spawn_tick, 25);
}

#[test]
fn compare_is_deterministic_across_runs_and_jobs() {
    require_shared!();
    let s = crossloop_scenarios::library::load("crossing_demo").expect("builtin");
    let choices = [
        PredictorChoice::None,
        PredictorChoice::Cvm,
        snapshot_choice(),
    ];
    let seeds = [1, 2, 3];
    let one = serde_json::to_vec(&compare(&s, &choices, &seeds, 1).expect("jobs 1")).expect("json");
    let two = serde_json::to_vec(&compare(&s, &choices, &seeds, 2).expect("jobs 2")).expect("json");
    let again =
        serde_json::to_vec(&compare(&s, &choices, &seeds, 2).expect("jobs 2 again")).expect("json");
    assert_eq!(one, two);
    assert_eq!(two, again);
    // Seeds jitter the pedestrian, so runs differ between seeds.
    let cmp = compare(&s, &[PredictorChoice::None], &seeds, 1).expect("none");
    assert!(cmp.runs.windows(2).any(|w| w[0].safety != w[1].safety));
}

#[test]
fn the_oracle_predicts_the_realised_future_and_snapshot_stays_close_on_a_straight_walk() {
    require_shared!();
    let s = scenario(CONSTANT_CROSSING);
    let oracle = run_with_predictor(&s, 1, &PredictorChoice::Oracle).expect("oracle");
    let a = &oracle.report.accuracy;
    assert_eq!(a.predictor, "oracle");
    assert!(a.predictions > 30, "{a:?}");
    // The pedestrian ignores the ego, so the first pass's future is exactly what happens.
    assert!(
        a.ade.expect("complete") < 1e-9 && a.fde.expect("complete") < 1e-9,
        "{a:?}"
    );
    let snap = run_with_predictor(&s, 1, &snapshot_choice()).expect("snapshot");
    let cvm = run_with_predictor(&s, 1, &PredictorChoice::Cvm).expect("cvm");
    let b = &snap.report.accuracy;
    // A straight walk at 1.39 m/s: the learned model is within a few decimetres over 6 s (its
    // open-loop ADE on real AV2 pedestrians is 0.20 m), worse than the exact CVM, far better
    // than standing still (which would be off by 4.2 m on average).
    let ade = b.ade.expect("complete");
    assert!(ade < 0.6, "Snapshot closed-loop ADE {ade}");
    assert!(
        ade > cvm.report.accuracy.ade.expect("cvm"),
        "CVM is exact here"
    );
    assert!(b.fde.expect("complete") < 1.5, "{b:?}");
}

#[test]
fn reaction_latency_delays_the_first_brake_by_exactly_its_ticks() {
    use crossloop_planner::{PlannerKind, PredictivePlanner};
    use crossloop_predictor::plugin::{CvmPredictor, PredictorPlugin};
    use crossloop_scenarios::runner::{RunOptions, run_with};
    let s = scenario(CONSTANT_CROSSING);
    let with_latency = |latency_s: f64| {
        let opts = RunOptions {
            planner: PlannerKind::Predictive(PredictivePlanner {
                reaction_latency_s: latency_s,
                ..PredictivePlanner::default()
            }),
            ..RunOptions::default()
        };
        run_with(&s, &opts, |app| {
            app.add_plugins(PredictorPlugin::new(Box::new(CvmPredictor)));
        })
        .expect("run")
    };
    let prompt = first_brake(&with_latency(0.0)).expect("brakes");
    let late = first_brake(&with_latency(0.5)).expect("brakes");
    assert_eq!(late, prompt + 5, "0.5 s at 10 Hz is 5 ticks");
}

const SLOW_CROSSER: &str = r#"
name = "slow_crosser"
map = "builtin:straight_crosswalk"
duration_s = 50.0

[ego]
start = [20.0, -1.75]
goal = [190.0, -1.75]
speed_kmh = 40.0

[[pedestrian]]
waypoints = [[100.0, 8.0], [100.0, -8.0]]
speed_kmh = 2.0
"#;

#[test]
fn the_ego_yields_to_a_pedestrian_on_the_crossing_then_drives_on() {
    let s = scenario(SLOW_CROSSER);
    for choice in [PredictorChoice::None, PredictorChoice::Cvm] {
        let out = run_with_predictor(&s, 1, &choice).expect("run");
        let safety = &out.report.safety;
        assert_eq!(safety.yield_violations, 0, "{}: {safety:?}", choice.name());
        assert_eq!(safety.ego_collisions, 0, "{}: {safety:?}", choice.name());
        assert!(safety.time_stopped_s > 1.0, "{}: {safety:?}", choice.name());
        assert!(
            safety.time_to_goal_s.is_some(),
            "{}: drives on once the crossing is clear: {safety:?}",
            choice.name()
        );
    }
}

const CROSSING_CAR: &str = r#"
name = "crossing-car"
map = "builtin:four_way"
duration_s = 20.0
seed = 1
[ego]
start = [-60.0, -1.75]
goal = [60.0, -1.75]
speed_kmh = 30.0
[[vehicle]]
start = [1.75, -60.0]
goal = [1.75, 60.0]
speed_kmh = 30.0
motion = "scripted"
"#;

#[test]
fn a_car_crossing_the_junction_is_avoided_on_its_prediction_and_hit_without() {
    // A scripted car (it reacts to nothing) reaches the junction when the ego does. Without
    // prediction the ego sees it standing where it is and only follows what is in its lane: it
    // is hit; with constant velocity the car's predicted footprint crosses the ego's path and the
    // ego brakes in time.
    let s = scenario(CROSSING_CAR);
    let none = run_with_predictor(&s, 1, &PredictorChoice::None).expect("runs");
    let cvm = run_with_predictor(&s, 1, &PredictorChoice::Cvm).expect("runs");
    assert_eq!(none.report.safety.ego_collisions, 1);
    assert_eq!(cvm.report.safety.ego_collisions, 0);
    let braked = first_brake(&cvm).expect("cvm brakes");
    assert!(braked < first_brake(&none).unwrap_or(u64::MAX), "{braked}");
}

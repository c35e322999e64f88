//! Closed-loop runs: determinism, collisions with the right impact speed, the baseline ego stopping.

use std::path::Path;

use crossloop_scenarios::runner::{RunOptions, run};
use crossloop_scenarios::{Scenario, library};
use crossloop_sim::components::AgentKind;

fn scenario(text: &str) -> Scenario {
    Scenario::parse(text, Path::new("test.toml")).expect("valid scenario")
}

#[test]
fn same_seed_gives_byte_identical_reports() {
    let s = library::load("crossing_demo").expect("builtin");
    let opts = RunOptions {
        seed: Some(7),
        duration_s: None,
        ..RunOptions::default()
    };
    let a = serde_json::to_vec(&run(&s, &opts).expect("run").report).expect("json");
    let b = serde_json::to_vec(&run(&s, &opts).expect("run").report).expect("json");
    assert_eq!(a, b);
}

const STEP_OUT: &str = r#"
name = "step_out"
map = "builtin:straight_crosswalk"
duration_s = 6.0

[[vehicle]]
start = [10.0, -1.75]
goal = [190.0, -1.75]
speed_kmh = 50.0
attentive = ATTENTIVE
reaction_time_s = REACTION

[[pedestrian]]
waypoints = [[60.0, -4.5], [60.0, 4.0]]
speed_kmh = 5.0
spawn_s = 2.0
"#;

#[test]
fn pedestrian_stepping_in_front_of_a_vehicle_that_cannot_stop_is_one_collision_at_the_right_speed()
{
    let distracted = run(
        &scenario(
            &STEP_OUT
                .replace("ATTENTIVE", "false")
                .replace("REACTION", "1.0"),
        ),
        &RunOptions::default(),
    )
    .expect("run");
    let c = &distracted.report.collisions;
    assert_eq!(c.len(), 1, "{c:?}");
    assert!(c[0].pedestrian_involved && !c[0].ego_involved);
    let mut kinds = [c[0].a_kind, c[0].b_kind];
    kinds.sort();
    assert_eq!(kinds, [AgentKind::Vehicle, AgentKind::Pedestrian]);
    // Neither braked: the relative speed is the vector difference of the two set speeds.
    let expected = (50.0f64 / 3.6).hypot(5.0 / 3.6);
    assert!(
        (c[0].relative_speed_mps - expected).abs() < 0.5,
        "{} vs {expected}",
        c[0].relative_speed_mps
    );

    // An attentive driver with no reaction time brakes (8 m/s² at most) but the stopping
    // distance is too long: still one collision, at a lower speed.
    let attentive = |reaction: &str| {
        run(
            &scenario(
                &STEP_OUT
                    .replace("ATTENTIVE", "true")
                    .replace("REACTION", reaction),
            ),
            &RunOptions::default(),
        )
        .expect("run")
    };
    let instant = attentive("0.0");
    let c2 = &instant.report.collisions;
    assert_eq!(c2.len(), 1, "{c2:?}");
    assert!(
        c2[0].relative_speed_mps < c[0].relative_speed_mps - 1.0,
        "{c2:?}"
    );
    // With the default 1 s reaction time the pedestrian (in the path 0.5 s before impact) is hit
    // before the driver's foot reaches the brake: the distracted driver's impact speed.
    let human = attentive("1.0");
    let c3 = &human.report.collisions;
    assert_eq!(c3.len(), 1, "{c3:?}");
    assert!(
        (c3[0].relative_speed_mps - c[0].relative_speed_mps).abs() < 0.3,
        "{c3:?} vs {c:?}"
    );
}

#[test]
fn baseline_ego_stops_before_a_pedestrian_standing_in_its_lane() {
    let s = scenario(
        r#"
name = "standing"
map = "builtin:straight_crosswalk"
duration_s = 20.0

[ego]
start = [20.0, -1.75]
goal = [190.0, -1.75]
speed_kmh = 40.0

[[pedestrian]]
waypoints = [[100.0, -1.75]]
speed_kmh = 0.0
"#,
    );
    let out = run(&s, &RunOptions::default()).expect("run");
    let safety = &out.report.safety;
    assert_eq!(safety.collisions, 0);
    let d = safety.min_distance_m.expect("ego and pedestrian");
    assert!(d > 0.5 && d < 5.0, "stopped {d} m short");
    let ego = out
        .report
        .agents
        .iter()
        .find(|a| a.kind == AgentKind::Ego)
        .expect("ego");
    let last = ego.positions.last().expect("positions");
    assert!(
        last[0] < 100.0 - 2.3,
        "ego front passed the pedestrian: {last:?}"
    );
    let final_speed = out.log.ticks.last().expect("ticks").states[0]
        .velocity_mps
        .length();
    assert!(final_speed < 0.05, "{final_speed}");
    assert!(safety.max_decel_mps2 <= 8.0 + 1e-9);
}

#[test]
fn scenario_referring_to_a_missing_map_names_both_files() {
    let dir = tempfile::tempdir().expect("tmp");
    let path = dir.path().join("s.toml");
    std::fs::write(
        &path,
        "name = \"x\"\nmap = \"nowhere.json\"\nduration_s = 1.0\n",
    )
    .expect("write");
    let s = Scenario::load(&path).expect("parses");
    let err = match run(&s, &RunOptions::default()) {
        Ok(_) => panic!("missing map must fail"),
        Err(e) => e.to_string(),
    };
    assert!(
        err.contains("s.toml") && err.contains("nowhere.json"),
        "{err}"
    );
}

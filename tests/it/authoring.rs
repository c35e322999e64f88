//! Scenario authoring: start triggers (synchronised to ±0.1 s / ±0.1 m on a built-in and an AV2
//! map), malformed files (file:line:col, exit 2), obstacles, batch, shards + merge, resume, and
//! the library in JUnit.

use super::helpers::require_shared;
use std::path::{Path, PathBuf};
use std::process::Command;

use crossloop_scenarios::Scenario;
use crossloop_scenarios::format::PlannerName;
use crossloop_scenarios::runner::{RunOptions, planner_for, run_with};
use crossloop_sim::components::AgentKind;
use crossloop_sim::geometry::Path as Polyline;
use crossloop_sim::record::RunLog;
use glam::DVec2;

use super::helpers::pit_map;

fn crossloop(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_crossloop"))
        .args(args)
        .output()
        .expect("runs")
}

fn run_log(text: &str, path: &Path) -> (Scenario, RunLog) {
    let s = Scenario::parse(text, path).expect("valid scenario");
    let opts = RunOptions {
        planner: planner_for(&s, PlannerName::Baseline),
        ..RunOptions::default()
    };
    let out = run_with(&s, &opts, |_| {}).expect("runs");
    (s, out.log)
}

/// The first time (s) at which `f` changes sign along the log (linear interpolation).
fn crossing_time(log: &RunLog, f: impl Fn(u64) -> Option<f64>) -> Option<f64> {
    let mut prev: Option<(f64, f64)> = None;
    for t in &log.ticks {
        let Some(v) = f(t.tick) else { continue };
        let time = t.tick as f64 * log.dt_s;
        if let Some((pt, pv)) = prev
            && pv < 0.0
            && v >= 0.0
        {
            return Some(pt + (time - pt) * (-pv) / (v - pv));
        }
        prev = Some((time, v));
    }
    None
}

/// For a synchronised pedestrian and a cruising ego: |t_ped − t_ego| at the conflict point and
/// the pedestrian's lateral error (m) from the requested impact position when the ego's front
/// gets `front_gap` short of the pedestrian's path.
pub(super) fn sync_errors(
    log: &RunLog,
    ego_path: &Polyline,
    impact_pct: f64,
    front_gap: f64,
) -> (f64, f64) {
    let ego = log
        .agents
        .iter()
        .find(|a| a.kind == AgentKind::Ego)
        .expect("ego");
    let ped = log
        .agents
        .iter()
        .find(|a| a.kind == AgentKind::Pedestrian)
        .expect("pedestrian");
    let half_len = 0.5 * ego.footprint.length_m;
    let offset = (impact_pct / 100.0 - 0.5) * ego.footprint.width_m;
    let state = |tick: u64, id| {
        log.ticks
            .iter()
            .find(|t| t.tick == tick)
            .and_then(|t| t.state(id))
            .copied()
    };
    // Ped path ∩ offset ego line: where the pedestrian must be.
    let first = log
        .ticks
        .iter()
        .find_map(|t| t.state(ped.id))
        .expect("ped state");
    let last = log
        .ticks
        .iter()
        .rev()
        .find_map(|t| t.state(ped.id))
        .expect("ped state");
    let (ego_s, _) = ego_path
        .crossing(&[first.position, last.position], offset)
        .expect("paths cross");
    let signed = |p: DVec2| ego_path.project(p).1 - offset;
    let start_side = signed(first.position).signum();
    let t_ped = crossing_time(log, |tick| {
        Some(-start_side * signed(state(tick, ped.id)?.position))
    })
    .expect("pedestrian reaches the ego's path");
    let t_ego = crossing_time(log, |tick| {
        let s = state(tick, ego.id)?;
        Some(s.progress_m? + half_len + front_gap - ego_s)
    })
    .expect("ego reaches the conflict point");
    // Where the pedestrian is, across the ego's front, when the front gets there.
    let k = (t_ego / log.dt_s).floor() as u64;
    let frac = t_ego / log.dt_s - k as f64;
    let (a, b) = (
        state(k, ped.id).expect("ped").position,
        state(k + 1, ped.id).expect("ped").position,
    );
    let lateral = signed(a.lerp(b, frac));
    ((t_ped - t_ego).abs(), lateral.abs())
}

const NCAP_BUILTIN: &str = r#"
name = "sync"
map = "builtin:straight_crosswalk"
duration_s = 30.0
[ego]
start = [10.0, -1.75]
goal = [190.0, -1.75]
speed_kmh = SPEED
planner = "cruise"
[[pedestrian]]
waypoints = [[90.0, -5.75], [90.0, 6.0]]
size = "adult"
motion = "scripted"
speed_kmh = 5.0
accel_distance_m = 1.0
start = { when = "sync", impact_pct = IMPACT }
"#;

#[test]
fn a_synchronised_pedestrian_meets_the_ego_front_at_the_impact_position_on_a_builtin_map() {
    let path = Polyline::new(vec![DVec2::new(10.0, -1.75), DVec2::new(190.0, -1.75)]);
    for speed in [10.0, 25.0, 40.0, 60.0] {
        for impact in [0.0, 25.0, 50.0, 75.0, 100.0] {
            let text = NCAP_BUILTIN
                .replace("SPEED", &speed.to_string())
                .replace("IMPACT", &impact.to_string());
            let (_, log) = run_log(&text, Path::new("sync.toml"));
            let (dt, dy) = sync_errors(&log, &path, impact, 0.0);
            assert!(
                dt <= 0.1 && dy <= 0.1,
                "{speed} km/h, {impact} %: Δt {dt:.3} s, Δy {dy:.3} m"
            );
        }
    }
}

#[test]
fn an_ego_placed_by_time_to_the_conflict_point_keeps_a_slow_target_possible() {
    // A robustness layer: the target at 3 km/h from 4 m needs about 6 s; an ego at 60 km/h
    // starting at x = 80 reaches the conflict point (x = 120) in 2.4 s.
    let text = NCAP_BUILTIN
        .replace("SPEED", "60.0")
        .replace("IMPACT", "50.0")
        .replace(
            "[[90.0, -5.75], [90.0, 6.0]]",
            "[[120.0, -5.75], [120.0, 6.0]]",
        )
        .replace("speed_kmh = 5.0", "speed_kmh = 3.0");
    let fixed = text.replace("start = [10.0, -1.75]", "start = [80.0, -1.75]");
    let s = Scenario::parse(&fixed, Path::new("robust.toml")).expect("valid");
    let Err(err) = run_with(&s, &RunOptions::default(), |_| {}) else {
        panic!("impossible from a fixed start");
    };
    assert!(err.to_string().contains("impossible"), "{err}");
    // Placed 6.2 s before the conflict point along its route (which begins at x = 10).
    let placed = text.replace(
        "planner = \"cruise\"",
        "planner = \"cruise\"\nstart_ttc_s = 6.2",
    );
    let (_, log) = run_log(&placed, Path::new("robust.toml"));
    let ego = log.ego().expect("ego");
    let first = log.ticks[0].state(ego).expect("ego state");
    // The first record is after the first tick's move.
    let front = first.position.x + 0.5 * 4.6 - 60.0 / 3.6 * log.dt_s;
    assert!(
        (120.0 - front - 6.2 * 60.0 / 3.6).abs() < 1e-6,
        "front at {front}"
    );
    // Progress counts from where the ego starts.
    let path = Polyline::new(vec![
        DVec2::new(front - 2.3, -1.75),
        DVec2::new(190.0, -1.75),
    ]);
    let (dt, dy) = sync_errors(&log, &path, 50.0, 0.0);
    assert!(dt <= 0.1 && dy <= 0.1, "Δt {dt:.3} s, Δy {dy:.3} m");
    let too_far = text.replace(
        "planner = \"cruise\"",
        "planner = \"cruise\"\nstart_ttc_s = 30.0",
    );
    let s = Scenario::parse(&too_far, Path::new("robust.toml")).expect("valid");
    let Err(err) = run_with(&s, &RunOptions::default(), |_| {}) else {
        panic!("the route is too short for 30 s");
    };
    let err = err.to_string();
    assert!(
        err.contains("ego.start_ttc_s") && err.contains("move ego.start back"),
        "{err}"
    );
}

#[test]
fn a_synchronised_pedestrian_meets_the_ego_front_on_the_pittsburgh_map() {
    require_shared!();
    let map = pit_map();
    let text = format!(
        r#"
name = "sync-pit"
map = "{}"
duration_s = 30.0
[ego]
start = {{ lane = 38111376, s = 0.0 }}
route = [38111376, 38119951, 38111310, 38111342]
speed_kmh = SPEED
planner = "cruise"
[[pedestrian]]
waypoints = [{{ crosswalk = 2356004, side = "near", offset = -1.0 }}, {{ crosswalk = 2356004, side = "far", offset = -1.0 }}]
size = "adult"
motion = "scripted"
speed_kmh = 5.0
accel_distance_m = 1.0
start = {{ when = "sync", impact_pct = IMPACT }}
"#,
        map.display()
    );
    let s = Scenario::parse(
        &text.replace("SPEED", "20").replace("IMPACT", "50"),
        Path::new("p.toml"),
    )
    .expect("valid");
    let m = crossloop_scenarios::runner::load_map(&s).expect("map");
    let ids = [38111376, 38119951, 38111310, 38111342];
    let route = Polyline::new(
        ids.iter()
            .flat_map(|id| m.lane(*id).expect("lane").centerline.clone())
            .collect(),
    );
    for speed in [15.0, 20.0, 30.0] {
        for impact in [25.0, 50.0, 75.0] {
            let t = text
                .replace("SPEED", &speed.to_string())
                .replace("IMPACT", &impact.to_string());
            let (_, log) = run_log(&t, Path::new("p.toml"));
            let (dt, dy) = sync_errors(&log, &route, impact, 0.0);
            assert!(
                dt <= 0.1 && dy <= 0.1,
                "{speed} km/h, {impact} %: Δt {dt:.3} s, Δy {dy:.3} m"
            );
        }
    }
}

/// The first tick at which the pedestrian moves.
fn start_tick(log: &RunLog) -> u64 {
    let ped = log
        .agents
        .iter()
        .find(|a| a.kind == AgentKind::Pedestrian)
        .expect("ped");
    log.ticks
        .iter()
        .find(|t| {
            t.state(ped.id)
                .is_some_and(|s| s.velocity_mps.length() > 1e-6)
        })
        .expect("starts")
        .tick
}

#[test]
fn time_distance_and_time_to_arrival_triggers_start_the_pedestrian_when_due() {
    // The straight legs: a waiting pedestrian stands exactly still until its start (the headed
    // walker sways on its spot).
    let base = r#"
name = "t"
map = "builtin:straight_crosswalk"
duration_s = 20.0
pedestrian_model = "legs"
[ego]
start = [10.0, -1.75]
goal = [190.0, -1.75]
speed_kmh = 36.0
planner = "cruise"
[[pedestrian]]
waypoints = [[100.0, -8.0], [100.0, 8.0]]
speed_kmh = 5.0
START
"#;
    let ego_x = |log: &RunLog, tick: u64| {
        log.ticks
            .iter()
            .find(|t| t.tick == tick)
            .and_then(|t| t.states.first())
            .map(|s| s.position.x)
            .expect("ego")
    };
    // Time: walks from tick 35 (t = 3.5 s) on; before, it stands.
    let (_, log) = run_log(
        &base.replace("START", "start = { when = \"time\", at_s = 3.5 }"),
        Path::new("t.toml"),
    );
    assert_eq!(start_tick(&log), 35);
    // Distance: the ego's centre within 40 m of the pedestrian at (100, −8).
    let (_, log) = run_log(
        &base.replace(
            "START",
            "start = { when = \"ego_distance\", distance_m = 40.0 }",
        ),
        Path::new("t.toml"),
    );
    // The trigger at tick k sees the state recorded at the end of tick k − 1.
    let k = start_tick(&log) - 1;
    let d = |tick| DVec2::new(ego_x(&log, tick), -1.75).distance(DVec2::new(100.0, -8.0));
    assert!(d(k) <= 40.0 && d(k - 1) > 40.0, "{} {}", d(k), d(k - 1));
    // Time to arrival: the ego's front (x + 2.3) reaches x = 100 within 3 s at 10 m/s.
    let (_, log) = run_log(
        &base.replace(
            "START",
            "start = { when = \"ego_time_to_arrival\", tta_s = 3.0 }",
        ),
        Path::new("t.toml"),
    );
    let k = start_tick(&log) - 1;
    let tta = |tick| (100.0 - ego_x(&log, tick) - 2.3) / 10.0;
    assert!(
        tta(k) <= 3.0 + 1e-9 && tta(k - 1) > 3.0,
        "{} {}",
        tta(k),
        tta(k - 1)
    );
}

#[test]
fn parked_vehicles_stand_still_block_and_are_hit_by_a_car_that_does_not_brake() {
    let text = |planner: &str| {
        format!(
            r#"
name = "parked"
map = "builtin:straight_crosswalk"
duration_s = 15.0
[ego]
start = [10.0, -1.75]
goal = [190.0, -1.75]
speed_kmh = 30.0
planner = "{planner}"
[[obstacle]]
kind = "small_suv"
position = {{ lane = 1001, s = 10.0 }}
"#
        )
    };
    let (_, log) = run_log(&text("cruise"), Path::new("p.toml"));
    let parked = log
        .agents
        .iter()
        .find(|a| a.kind == AgentKind::Vehicle)
        .expect("parked car");
    assert!((parked.footprint.length_m - 4.5).abs() < 1e-12);
    let positions: Vec<DVec2> = log
        .ticks
        .iter()
        .filter_map(|t| t.state(parked.id).map(|s| s.position))
        .collect();
    assert_eq!(positions.len(), log.ticks.len());
    assert!(positions.iter().all(|p| *p == positions[0]));
    assert!(
        log.collisions.iter().any(|c| c.ego_involved),
        "cruise drives into it"
    );
    let (_, log) = run_log(&text("baseline"), Path::new("p.toml"));
    assert!(
        log.collisions.is_empty(),
        "the baseline planner stops behind it"
    );
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).expect("write");
    p
}

#[test]
fn malformed_scenarios_name_file_line_and_column_and_exit_2_with_nothing_written() {
    let dir = tempfile::tempdir().expect("tmp");
    let head = "name = \"bad\"\nmap = \"builtin:straight_crosswalk\"\nduration_s = 10.0\n";
    let ego = "[ego]\nstart = [10.0, -1.75]\ngoal = [190.0, -1.75]\nspeed_kmh = 40.0\n";
    let ped = |extra: &str| {
        format!(
            "[[pedestrian]]\nwaypoints = [[80.0, -5.75], [80.0, 6.0]]\nmotion = \"scripted\"\nspeed_kmh = 5.0\n{extra}"
        )
    };
    let cases: Vec<(&str, String, &str)> = vec![
        ("syntax", format!("{head}seed = = 1\n"), "syntax.toml:4:8"),
        (
            "unknown_key",
            format!("{head}{ego}sped = 3\n"),
            "unknown_key.toml:8:1: unknown field `sped`",
        ),
        (
            "did_you_mean",
            format!(
                "{head}[ego]\nstart = [10.0, -1.75]\ngoal = [190.0, -1.75]\nspeed_kmhh = 40.0\n"
            ),
            "(did you mean `speed_kmh`?)",
        ),
        (
            "bad_value",
            format!("{head}{ego}{}", ped("accel_distance_m = -1.0\n")),
            "bad_value.toml:12:20: pedestrian.0.accel_distance_m",
        ),
        (
            "unknown_lane",
            format!(
                "{head}[ego]\nstart = {{ lane = 4242, s = 0.0 }}\ngoal = [190.0, -1.75]\nspeed_kmh = 40.0\n"
            ),
            "unknown_lane.toml:5:9: ego.start: no lane 4242 on builtin:straight_crosswalk",
        ),
        (
            "unknown_crosswalk",
            format!(
                "{head}{ego}[[pedestrian]]\nwaypoints = [{{ crosswalk = 9, side = \"near\" }}, [80.0, 6.0]]\nspeed_kmh = 5.0\n"
            ),
            "unknown_crosswalk.toml:9:14: pedestrian.0.waypoints.0: no crosswalk 9",
        ),
        (
            "missing_map",
            "name = \"m\"\nmap = \"no_such_map.json\"\nduration_s = 10.0\n".to_string(),
            "no_such_map.json",
        ),
        (
            "impossible",
            format!(
                "{head}[ego]\nstart = [70.0, -1.75]\ngoal = [190.0, -1.75]\nspeed_kmh = 60.0\n{}",
                ped("start = { when = \"sync\", impact_pct = 50 }\n")
            ),
            "impossible.toml:12:9: pedestrian.0.start: impossible",
        ),
        (
            "bad_sweep",
            format!("{head}{ego}[sweep]\n\"ego.speed_kmh\" = \"60..10\"\n"),
            "bad_sweep.toml:9:19: sweep.\"ego.speed_kmh\"",
        ),
        (
            "sweep_unknown_field",
            format!("{head}{ego}[sweep]\n\"ego.speed\" = [1, 2]\n"),
            "sweep_unknown_field.toml:9:15: sweep.\"ego.speed\": variant speed=1: unknown field `speed`",
        ),
    ];
    for (name, text, expect) in cases {
        let file = write(dir.path(), &format!("{name}.toml"), &text);
        let out = dir.path().join(format!("{name}.jsonl"));
        let o = crossloop(&[
            "batch",
            file.to_str().expect("utf-8"),
            "--out",
            out.to_str().expect("utf-8"),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(expect), "{name}: `{expect}` not in: {err}");
        assert!(!err.contains("panicked"), "{name}: {err}");
        assert!(!out.exists(), "{name}: nothing is written");
    }
}

const SMALL_BATCH: &str = r#"
name = "small"
map = "builtin:straight_crosswalk"
duration_s = 12.0
seeds = [1, 2]
[ego]
start = [10.0, -1.75]
goal = [190.0, -1.75]
speed_kmh = 40.0
[[pedestrian]]
waypoints = [[80.0, -5.75], [80.0, 6.0]]
size = "child"
motion = "scripted"
speed_kmh = 5.0
accel_distance_m = 1.0
start = { when = "sync", impact_pct = 50 }
[ncap]
protocol = "T"
[expect]
max_impact_speed_kmh = 20.0
[sweep]
"ego.speed_kmh" = [20, 40, 60]
"ego.planner" = ["cruise", "predictive"]
"#;

#[test]
fn three_shards_merged_equal_the_single_run_byte_for_byte_and_resume_completes_a_cut_run() {
    let dir = tempfile::tempdir().expect("tmp");
    let file = write(dir.path(), "small.toml", SMALL_BATCH);
    let f = file.to_str().expect("utf-8");
    let p = |n: &str| dir.path().join(n).to_string_lossy().into_owned();
    let single = crossloop(&[
        "batch",
        f,
        "--out",
        &p("all.jsonl"),
        "--junit",
        &p("all.xml"),
        "--jobs",
        "2",
    ]);
    // Cruise at 40 and 60 km/h hits the child above 20 km/h: those fail, the batch exits 1.
    assert_eq!(
        single.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&single.stderr)
    );
    let all = std::fs::read(p("all.jsonl")).expect("jsonl");
    let records: Vec<serde_json::Value> = String::from_utf8_lossy(&all)
        .lines()
        .map(|l| serde_json::from_str(l).expect("json line"))
        .collect();
    assert_eq!(records.len(), 3 * 2 * 2);
    let failed: Vec<&str> = records
        .iter()
        .filter(|r| r["passed"] == false)
        .map(|r| r["variant"].as_str().expect("variant"))
        .collect();
    assert_eq!(
        failed,
        [
            "speed_kmh=40,planner=cruise",
            "speed_kmh=40,planner=cruise",
            "speed_kmh=60,planner=cruise",
            "speed_kmh=60,planner=cruise"
        ]
    );
    let mut shards = Vec::new();
    for i in 0..3 {
        let out = p(&format!("shard{i}.jsonl"));
        let o = crossloop(&["batch", f, "--shard", &format!("{i}/3"), "--out", &out]);
        assert!(matches!(o.status.code(), Some(0 | 1)));
        shards.push(out);
    }
    let mut args = vec!["merge".to_string()];
    args.extend(shards.iter().cloned());
    args.extend([
        "--out".into(),
        p("merged.jsonl"),
        "--junit".into(),
        p("merged.xml"),
    ]);
    let o = crossloop(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(o.status.code(), Some(1));
    assert_eq!(std::fs::read(p("merged.jsonl")).expect("merged"), all);
    assert_eq!(
        std::fs::read(p("merged.xml")).expect("merged junit"),
        std::fs::read(p("all.xml")).expect("junit")
    );
    // A merge with a shard missing says what is missing.
    let o = crossloop(&["merge", &shards[0], &shards[1], "--out", &p("part.jsonl")]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("jobs are missing"));
    // An interrupted batch: five whole lines and half of the sixth; --resume runs the rest.
    let text = String::from_utf8_lossy(&all).into_owned();
    let cut: usize = text.lines().take(5).map(|l| l.len() + 1).sum::<usize>() + 40;
    std::fs::write(p("cut.jsonl"), &text[..cut]).expect("cut");
    let o = crossloop(&["batch", f, "--out", &p("cut.jsonl"), "--resume"]);
    assert_eq!(o.status.code(), Some(1));
    assert_eq!(std::fs::read(p("cut.jsonl")).expect("resumed"), all);
}

#[test]
fn the_library_runs_with_cvm_every_family_passes_and_the_junit_is_valid() {
    let dir = tempfile::tempdir().expect("tmp");
    let lib = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios/library");
    let out = dir.path().join("lib.jsonl");
    let junit = dir.path().join("lib.xml");
    let o = crossloop(&[
        "batch",
        lib.to_str().expect("utf-8"),
        "--predictors",
        "cvm",
        "--jobs",
        "2",
        "--out",
        out.to_str().expect("utf-8"),
        "--junit",
        junit.to_str().expect("utf-8"),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{stdout}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    for family in [
        "CPNA",
        "CPFA",
        "CPNCO",
        "CPLA",
        "CPTA-farside-same",
        "CPTA-nearside-opposite",
    ] {
        assert!(
            stdout.contains(&format!("Euro NCAP {family} (cvm, perception ")),
            "{family}: {stdout}"
        );
    }
    let xml = std::fs::read_to_string(&junit).expect("junit");
    let doc = roxmltree::Document::parse(&xml).expect("well-formed JUnit");
    let root = doc.root_element();
    assert_eq!(root.tag_name().name(), "testsuites");
    let cases = doc
        .descendants()
        .filter(|n| n.has_tag_name("testcase"))
        .count();
    let lines = std::fs::read_to_string(&out)
        .expect("jsonl")
        .lines()
        .count();
    assert_eq!(cases, lines);
    assert_eq!(root.attribute("tests"), Some(cases.to_string().as_str()));
    assert!(cases >= 50, "{cases}");
    assert!(
        doc.descendants()
            .filter(|n| n.has_tag_name("testsuite"))
            .count()
            >= 13
    );
}

/// A CPNA-like and a CPFA-like family and a crosswalk queue on the Pittsburgh map, placed by lane
/// and crosswalk id: every NCAP cell is hit without braking (the synchronisation holds on a real
/// map) and avoided with CVM in the loop, and the urban family passes.
#[test]
fn ncap_and_urban_families_run_on_the_pittsburgh_map_by_lane_and_crosswalk_id() {
    require_shared!();
    let dir = tempfile::tempdir().expect("tmp");
    let map = pit_map();
    let ego = |planner: &str| {
        format!(
            "[ego]\nstart = {{ lane = 38111376, s = 0.0 }}\nroute = [38111376, 38119951, 38111310, 38111342]\nspeed_kmh = 20.0\npredictor = \"cvm\"\nplanner = \"{planner}\"\n"
        )
    };
    let head = |name: &str| {
        format!(
            "name = \"{name}\"\nmap = \"{}\"\nduration_s = 25.0\n",
            map.display()
        )
    };
    let near = |planner: &str| {
        format!(
            "{}{}[[pedestrian]]\nwaypoints = [{{ crosswalk = 2356004, side = \"near\", offset = -1.0 }}, {{ crosswalk = 2356004, side = \"far\", offset = -1.0 }}]\nsize = \"adult\"\nmotion = \"scripted\"\nspeed_kmh = 5.0\naccel_distance_m = 1.0\nstart = {{ when = \"sync\", impact_pct = 50 }}\n[ncap]\nprotocol = \"PIT-CPNA\"\n[sweep]\n\"ego.speed_kmh\" = [15, 20, 30]\n\"pedestrian.0.start.impact_pct\" = [25, 50, 75]\n",
            head("pit-cpna"),
            ego(planner)
        )
    };
    let far = |planner: &str| {
        format!(
            "{}{}[[pedestrian]]\nwaypoints = [{{ crosswalk = 2356004, side = \"far\", offset = -1.0 }}, {{ crosswalk = 2356004, side = \"near\", offset = -1.0 }}]\nsize = \"adult\"\nmotion = \"scripted\"\nspeed_kmh = 8.0\naccel_distance_m = 1.5\nstart = {{ when = \"sync\", impact_pct = 50 }}\n[ncap]\nprotocol = \"PIT-CPFA\"\n[sweep]\n\"ego.speed_kmh\" = [15, 20, 30]\n",
            head("pit-cpfa"),
            ego(planner)
        )
    };
    let queue = format!(
        "{}seeds = [1, 2]\n{}[[pedestrian]]\nwaypoints = [{{ crosswalk = 2356004, side = \"near\", offset = -1.5 }}, {{ crosswalk = 2356004, side = \"near\", offset = 0.0 }}, {{ crosswalk = 2356004, side = \"far\", offset = -1.5 }}]\nwalker = \"adult\"\nspawn_s = 1.0\nkerb_wait = {{ at_waypoint = 1, min_gap_s = 3.0 }}\n[[pedestrian]]\nwaypoints = [{{ crosswalk = 2356004, side = \"far\", offset = -1.5 }}, {{ crosswalk = 2356004, side = \"far\", offset = 0.0 }}, {{ crosswalk = 2356004, side = \"near\", offset = -1.5 }}]\nwalker = \"elderly\"\nspawn_s = 2.0\nkerb_wait = {{ at_waypoint = 1, min_gap_s = 3.0 }}\n[expect]\nno_collision = true\nno_yield_violation = true\n",
        head("pit-queue"),
        ego("predictive").replace("speed_kmh = 20.0", "speed_kmh = 30.0")
    );
    let batch = |files: &[(&str, String)]| {
        let sub = dir.path().join(files[0].0);
        std::fs::create_dir_all(&sub).expect("dir");
        for (name, text) in files {
            write(&sub, &format!("{name}.toml"), text);
        }
        let out = sub.join("r.jsonl");
        let o = crossloop(&[
            "batch",
            sub.to_str().expect("utf-8"),
            "--out",
            out.to_str().expect("utf-8"),
        ]);
        let text = std::fs::read_to_string(&out).unwrap_or_default();
        let records: Vec<serde_json::Value> = text
            .lines()
            .map(|l| serde_json::from_str(l).expect("json"))
            .collect();
        (o, records)
    };
    let (o, records) = batch(&[
        ("cruise_near", near("cruise")),
        ("cruise_far", far("cruise")),
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(records.len(), 12);
    for r in &records {
        assert_eq!(r["ncap"]["band"], "red", "no braking: every cell hit: {r}");
    }
    let (o, records) = batch(&[
        ("cvm_near", near("predictive")),
        ("cvm_far", far("predictive")),
        ("queue", queue),
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    assert_eq!(records.len(), 12 + 2);
    for r in records.iter().filter(|r| !r["ncap"].is_null()) {
        assert_eq!(r["ncap"]["band"], "green", "cvm in the loop avoids: {r}");
    }
}

#[test]
fn the_json_schema_in_docs_is_the_one_the_types_generate() {
    let o = crossloop(&["schema"]);
    assert!(o.status.success());
    let generated = String::from_utf8_lossy(&o.stdout).into_owned();
    let file = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("docs/scenario.schema.json");
    let shipped = std::fs::read_to_string(&file).unwrap_or_default();
    assert!(
        generated == shipped,
        "docs/scenario.schema.json is stale: run `crossloop schema --out docs/scenario.schema.json`"
    );
    let v: serde_json::Value = serde_json::from_str(&generated).expect("json");
    for key in ["ego", "pedestrian", "obstacle", "sweep", "expect", "ncap"] {
        assert!(v["properties"][key].is_object(), "{key}");
    }
    assert_eq!(v["additionalProperties"], false);
}

#[test]
fn a_scripted_vehicle_holds_its_speed_through_an_occupied_crossing_a_reactive_one_stops() {
    let text = |motion: &str| {
        format!(
            r#"
name = "v"
map = "builtin:straight_crosswalk"
duration_s = 14.0
[[vehicle]]
start = [40.0, -1.75]
goal = [190.0, -1.75]
speed_kmh = 36.0
motion = "{motion}"
[[pedestrian]]
waypoints = [[100.0, -3.0], [100.0, -1.0]]
speed_kmh = 0.5
"#
        )
    };
    let min_speed = |log: &RunLog| {
        let car = log
            .agents
            .iter()
            .find(|a| a.kind == AgentKind::Vehicle)
            .expect("car")
            .id;
        log.ticks
            .iter()
            .filter_map(|t| t.state(car))
            .filter(|s| s.position.x < 150.0)
            .map(|s| s.velocity_mps.length())
            .fold(f64::INFINITY, f64::min)
    };
    let (_, scripted) = run_log(&text("scripted"), Path::new("v.toml"));
    assert!(min_speed(&scripted) > 9.9, "{}", min_speed(&scripted));
    assert!(
        !scripted.collisions.is_empty(),
        "it drives into the pedestrian"
    );
    let (_, reactive) = run_log(&text("reactive"), Path::new("v.toml"));
    assert!(min_speed(&reactive) < 0.5, "{}", min_speed(&reactive));
    assert!(reactive.collisions.is_empty());
}

//! `[[crowd]]`: pedestrians that choose their own way along the sidewalks walk the kerb at
//! their distance from it (around the corners of an intersection, stopping on the way under the
//! headed walker), under either pedestrian model, the same for the same seed; a crowd that does not fit or a bad key is refused with
//! its place in the file; `dataset runs` cuts their windows.

use std::path::Path;

use crossloop_scenarios::format::Scenario;
use crossloop_scenarios::runner::{self, RunOptions};
use crossloop_sim::components::AgentKind;
use crossloop_sim::map::road_edge::RoadEdges;
use glam::DVec2;

use super::helpers::{crossloop, s};

fn scenario(model: &str, extra: &str) -> Scenario {
    let text = format!(
        r#"
name = "crowd-test"
map = "builtin:four_way"
duration_s = 40.0
seed = 3
pedestrian_model = "{model}"

[[crowd]]
count = 16
center = [0.0, 0.0]
radius_m = 40.0
walk_m = [40.0, 80.0]
{extra}
"#
    );
    Scenario::parse(&text, Path::new("crowd.toml")).expect("valid")
}

#[test]
fn a_crowd_walks_the_sidewalks_round_the_corners_the_same_for_a_seed() {
    for model in ["headed", "legs"] {
        let sc = scenario(model, "");
        let out = runner::run(&sc, &RunOptions::default()).expect("runs");
        let map = runner::load_map(&sc).expect("map");
        let edges = RoadEdges::of(&map);
        let walkers: Vec<_> = out
            .report
            .agents
            .iter()
            .filter(|a| a.kind == AgentKind::Pedestrian)
            .collect();
        assert_eq!(walkers.len(), 16, "{model}");
        let (mut turned, mut far, mut paused) = (0, 0, 0);
        for a in &walkers {
            let p: Vec<DVec2> = a.positions.iter().map(|&[x, y]| DVec2::new(x, y)).collect();
            // Off the road all the way, at its own distance from the edge (0.5…6 m), give or
            // take the corners it cuts and the neighbours it steps round.
            let d: Vec<f64> = p
                .iter()
                .map(|q| -edges.signed_distance(*q).expect("road edge"))
                .collect();
            assert!(d.iter().all(|d| (0.0..=7.0).contains(d)), "{model}: {d:?}");
            // Its line: most of the way within 1 m of its median distance (it wanders across the
            // sidewalk as the logs' walkers do, and an inner corner is cut on the diagonal).
            let mut sorted = d.clone();
            sorted.sort_by(f64::total_cmp);
            let median = sorted[sorted.len() / 2];
            let off_line = d.iter().filter(|x| (*x - median).abs() > 1.0).count();
            assert!(
                off_line * 5 < d.len(),
                "{model}: strays off its line: {off_line} of {} steps",
                d.len()
            );
            let walked: f64 = p.windows(2).map(|w| w[0].distance(w[1])).sum();
            far += usize::from(walked > 15.0);
            // A stand of 3 s or more before it has walked its shortest walk (40 m): a stop of its
            // own on the way, not the end of its walk.
            let steps: Vec<f64> = p.windows(2).map(|w| w[0].distance(w[1])).collect();
            let mut run = 0;
            let mut so_far = 0.0;
            for d in &steps {
                so_far += d;
                run = if *d < 0.02 { run + 1 } else { 0 };
                if run == 30 && so_far > 1.0 && so_far < 38.0 {
                    paused += 1;
                    break;
                }
            }
            let (first, last) = (p[1] - p[0], p[p.len() - 1] - p[p.len() - 2]);
            if first.length() > 1e-3 && last.length() > 1e-3 && first.angle_to(last).abs() > 1.2 {
                turned += 1;
            }
        }
        // On a four-way junction's sidewalks some walks go round a corner; most walkers get
        // far; under the headed walker some stop and stand on the way, as the logged pedestrians
        // do (its fitted stop rate), under the straight legs none.
        assert!(turned > 0, "{model}: nobody rounded a corner");
        assert!(
            far * 4 >= walkers.len() * 3,
            "{model}: only {far} walked 15 m"
        );
        if model == "headed" {
            assert!(paused > 0, "{model}: nobody stopped on the way");
        } else {
            assert_eq!(paused, 0, "{model}");
        }
        let again = runner::run(&sc, &RunOptions::default()).expect("runs");
        let json = |o: &runner::RunOutput| serde_json::to_string(&o.report).expect("json");
        assert_eq!(
            json(&out),
            json(&again),
            "{model}: not the same for the same seed"
        );
    }
}

#[test]
fn a_crowd_that_does_not_fit_or_has_a_bad_key_is_refused_with_its_place() {
    let dir = tempfile::tempdir().expect("tmp");
    let write = |name: &str, body: &str| {
        let p = dir.path().join(name);
        std::fs::write(
            &p,
            format!(
                "name = \"c\"\nmap = \"builtin:straight_crosswalk\"\nduration_s = 10.0\n\n[[crowd]]\n{body}"
            ),
        )
        .expect("write");
        p
    };
    let out = dir.path().join("out.jsonl");
    let batch = |file: &Path| crossloop(&["batch", s(file), "--out", s(&out)]);
    let full = write(
        "full.toml",
        "count = 300\ncenter = [100.0, 0.0]\nradius_m = 3.0\n",
    );
    let o = batch(&full);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("full.toml") && err.contains("of 300 members"),
        "{err}"
    );
    let typo = write(
        "typo.toml",
        "count = 3\ncentre = [100.0, 0.0]\nradius_m = 3.0\n",
    );
    let o = batch(&typo);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("typo.toml:7:1") && err.contains("centre"),
        "{err}"
    );
    let bad = write(
        "bad.toml",
        "count = 3\ncenter = [100.0, 0.0]\nradius_m = 3.0\nwalk_m = [50.0, 10.0]\n",
    );
    let o = batch(&bad);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("bad.toml:9") && err.contains("walk_m"),
        "{err}"
    );
    assert!(!out.exists(), "nothing is written");
}

#[test]
fn crowd_members_cross_at_the_crosswalk_in_a_gap_and_walk_on_along_the_far_side() {
    let text = r#"
name = "crowd-crossing"
map = "builtin:straight_crosswalk"
duration_s = 60.0
seed = 5
pedestrian_model = "headed"

[ego]
start = [10.0, -1.75]
goal = [190.0, -1.75]
speed_kmh = 40.0

[[crowd]]
count = 12
center = [100.0, 0.0]
radius_m = 25.0
walk_m = [60.0, 90.0]
cross_share = 1.0
"#;
    let sc = Scenario::parse(text, Path::new("crossing.toml")).expect("valid");
    let out = runner::run(&sc, &RunOptions::default()).expect("runs");
    assert_eq!(out.report.safety.collisions, 0, "{:?}", out.report.safety);
    let map = runner::load_map(&sc).expect("map");
    let edges = RoadEdges::of(&map);
    let (mut crossed, mut walked_on) = (0, 0);
    for a in out
        .report
        .agents
        .iter()
        .filter(|a| a.kind == AgentKind::Pedestrian)
    {
        // Every member stays in the world: one that has crossed walks on, one that has walked
        // its distance stands.
        assert_eq!(a.positions.len(), 600, "agent {:?} left", a.id);
        let (first, last) = (a.positions[0], a.positions[a.positions.len() - 1]);
        if first[1].signum() != last[1].signum() {
            crossed += 1;
            // On along the far side, away from the crosswalk's end (x = 100).
            if (last[0] - 100.0).abs() > 10.0 {
                walked_on += 1;
            }
            // Across on the crosswalk (x 98…102), not anywhere.
            for p in &a.positions {
                let q = DVec2::new(p[0], p[1]);
                if edges.signed_distance(q).expect("road") > 0.5 {
                    assert!((96.5..=103.5).contains(&p[0]), "off the crosswalk at {q}");
                }
            }
        }
        let end = DVec2::new(last[0], last[1]);
        assert!(
            edges.signed_distance(end).expect("road") < 0.0,
            "ends on the road at {end}"
        );
    }
    assert!(crossed >= 3, "only {crossed} of 12 crossed");
    assert!(
        walked_on * 2 >= crossed,
        "{walked_on} of {crossed} walked on from the crosswalk"
    );
}

/// A crosser at 140 m on the built-in straight road (kerbs at y = ±6) with `walk_on`.
fn walking_on(model: &str, end_y: f64) -> String {
    format!(
        r#"
name = "walk-on"
map = "builtin:straight_crosswalk"
duration_s = 40.0
seed = 2
pedestrian_model = "{model}"

[[pedestrian]]
waypoints = [[140.0, -8.0], [140.0, {end_y}]]
speed_kmh = 5.0
walk_on = {{ distance_m = 20.0, turn = "right" }}
"#
    )
}

#[test]
fn a_crosser_with_a_walk_on_turns_onto_the_far_sidewalk_walks_its_distance_and_stands() {
    for model in ["headed", "legs"] {
        let sc = Scenario::parse(&walking_on(model, 7.0), Path::new("w.toml")).expect("valid");
        let out = runner::run(&sc, &RunOptions::default()).expect("runs");
        let edges = RoadEdges::of(&runner::load_map(&sc).expect("map"));
        let a = &out.report.agents[0];
        // Never leaves at its last waypoint (the path ends off the road): 40 s of positions.
        assert_eq!(
            a.positions.len(),
            400,
            "{model}: left after {}",
            a.positions.len()
        );
        let at = |k: usize| DVec2::new(a.positions[k][0], a.positions[k][1]);
        let end = at(399);
        // Turned right (east, walking north) onto the sidewalk, off the road, and walked about
        // its 20 m along it before it stood.
        assert!(
            (150.0..=162.0).contains(&end.x) && edges.signed_distance(end).expect("road") < -0.4,
            "{model}: ends at {end}"
        );
        assert!(
            at(399).distance(at(349)) < 0.3,
            "{model}: still walking at the end"
        );
        // The turn is a curve, not on the spot: no tick turns it by more than 25°.
        for k in 1..398 {
            let (d0, d1) = (at(k) - at(k - 1), at(k + 1) - at(k));
            if d0.length() > 0.05 && d1.length() > 0.05 {
                assert!(
                    d0.angle_to(d1).abs() < 25f64.to_radians(),
                    "{model}: turns {:.0}° at tick {k}",
                    d0.angle_to(d1).to_degrees()
                );
            }
        }
    }
    // A hesitator that turns back walks on from its start: walking back south, right is west.
    let text = walking_on("headed", 7.0).replace(
        "waypoints = [[140.0, -8.0], ",
        "hesitate = { at_waypoint = 1, wait_s = 1.0, then = \"return\" }\nwaypoints = [[140.0, -8.0], [140.0, -4.0], ",
    );
    assert!(text.contains("[140.0, -4.0]"), "{text}");
    let sc = Scenario::parse(&text, Path::new("w.toml")).expect("valid");
    let out = runner::run(&sc, &RunOptions::default()).expect("runs");
    let end = out.report.agents[0].positions[399];
    assert!(end[0] < 130.0 && end[1] < -6.5, "ends at {end:?}");
    // A path that ends on the road has no sidewalk to walk on from: refused, with its place.
    let sc = Scenario::parse(&walking_on("headed", 3.0), Path::new("w.toml")).expect("valid");
    let err = runner::run(&sc, &RunOptions::default())
        .err()
        .expect("refused")
        .to_string();
    assert!(
        err.contains("w.toml:11:")
            && err.contains("pedestrian.0.walk_on")
            && err.contains("lies on it"),
        "{err}"
    );
}

#[test]
fn dataset_runs_cuts_the_windows_of_crowd_runs_the_same_for_any_jobs() {
    let dir = tempfile::tempdir().expect("tmp");
    let file = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/scenarios/ambient/four_way_crowd.toml"
    );
    let windows = |jobs: &str| {
        let out = dir.path().join(format!("w{jobs}.windows"));
        let o = crossloop(&[
            "dataset",
            "runs",
            file,
            "--seeds",
            "1..2",
            "--jobs",
            jobs,
            "--out",
            s(&out),
        ]);
        let text = String::from_utf8_lossy(&o.stdout).into_owned();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        (std::fs::read(&out).expect("windows"), text)
    };
    let (one, text) = windows("1");
    let (two, _) = windows("2");
    assert!(one == two, "the windows depend on --jobs");
    let n: usize = text
        .split_whitespace()
        .nth(1)
        .and_then(|w| w.parse().ok())
        .unwrap_or_else(|| panic!("{text}"));
    assert!(n > 100, "{text}");
    let o = crossloop(&[
        "dataset",
        "runs",
        "nowhere.toml",
        "--out",
        s(&dir.path().join("x.windows")),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("nowhere.toml"));
    assert!(!dir.path().join("x.windows").exists(), "nothing is written");
}

//! Traffic that behaves: leaders from the corridor (never an oncoming car), right of way at
//! intersections, yielding at crossings, pedestrian gap acceptance, footprints kept apart,
//! agents leaving the world. Every property is asserted from the run log.

use super::helpers::require_shared;
use std::path::Path;

use crossloop_scenarios::Scenario;
use crossloop_scenarios::compare::{PredictorChoice, run_with_predictor};
use crossloop_scenarios::runner::{RunOptions, run};
use crossloop_sim::agents::junction::{JunctionRule, RightOfWay};
use crossloop_sim::agents::vehicle::{Obstacle, nearest_in_corridor};
use crossloop_sim::components::{AgentId, AgentKind, Footprint, RoutePath};
use crossloop_sim::geometry::{Path as Polyline, boxes_overlap};
use crossloop_sim::map::{JunctionPass, LaneType, RoadMap, av2, builtin};
use crossloop_sim::record::RunLog;
use crossloop_sim::world::spawn::{PedestrianSpec, SpawnQueue, SpawnSpec, VehicleSpec};
use crossloop_sim::{SimConfig, Simulation};
use glam::DVec2;
use rand::{Rng, SeedableRng};

use super::helpers::pit_map;

/// The scenario example of the README, as a user copies it.
fn readme_example() -> Scenario {
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).expect("README");
    let start = readme
        .find("```toml\nname = \"crossing_demo\"")
        .expect("example")
        + 8;
    let len = readme[start..].find("```").expect("end of example");
    Scenario::parse(&readme[start..start + len], Path::new("README.md")).expect("valid")
}

/// Every tick at which a pedestrian footprint overlaps a vehicle footprint must belong to a pair
/// that has a collision record at or before it.
fn assert_footprints_apart(log: &RunLog) {
    for t in &log.ticks {
        for a in &t.states {
            let Some(ia) = log.agent(a.id).filter(|i| i.kind == AgentKind::Pedestrian) else {
                continue;
            };
            for b in &t.states {
                let Some(ib) = log.agent(b.id).filter(|i| i.kind.is_vehicle()) else {
                    continue;
                };
                let half = |f: &Footprint| DVec2::new(0.5 * f.length_m, 0.5 * f.width_m);
                let overlap = boxes_overlap(
                    (a.position, a.heading_rad, half(&ia.footprint)),
                    (b.position, b.heading_rad, half(&ib.footprint)),
                );
                let recorded = log
                    .collisions
                    .iter()
                    .any(|c| c.tick <= t.tick && (c.a, c.b) == (a.id.min(b.id), a.id.max(b.id)));
                assert!(
                    !overlap || recorded,
                    "tick {}: pedestrian {} overlaps vehicle {} with no collision recorded",
                    t.tick,
                    a.id.0,
                    b.id.0
                );
            }
        }
    }
}

#[test]
fn readme_example_reaches_the_goal_with_no_stop_but_the_pedestrian_yield() {
    let s = readme_example();
    assert_eq!(s.vehicle.len(), 1, "the example has its oncoming car");
    for predictor in [
        None,
        Some(PredictorChoice::None),
        Some(PredictorChoice::Cvm),
    ] {
        let out = match &predictor {
            None => run(&s, &RunOptions::default()).expect("run"),
            Some(choice) => run_with_predictor(&s, s.seed, choice).expect("run"),
        };
        let predictor = predictor.map(|c| c.name().to_string());
        let ego = out.log.ego().expect("ego");
        let route = out
            .log
            .agent(ego)
            .and_then(|a| a.route_length_m)
            .expect("route");
        let ped = out
            .log
            .agents
            .iter()
            .find(|a| a.kind == AgentKind::Pedestrian)
            .expect("pedestrian")
            .id;
        let crossing = &builtin::load("builtin:straight_crosswalk")
            .expect("map")
            .crosswalks[0];
        let mut reached = None;
        for t in &out.log.ticks {
            let e = t.state(ego).expect("ego state");
            let progress = e.progress_m.unwrap_or(0.0);
            if progress >= route - 0.5 {
                reached.get_or_insert(t.tick);
                continue;
            }
            // A stop (or crawl) is allowed only while the pedestrian is on, or next to, the
            // crossing: the yield. The oncoming car is never a reason.
            if e.velocity_mps.length() < 1.0 {
                let p = t
                    .state(ped)
                    .map(|p| p.position)
                    .expect("pedestrian stopping the ego");
                let near = crossing.contains(p) || (p.x - 100.0).abs() < 3.0 && p.y.abs() < 8.5;
                assert!(
                    near,
                    "{predictor:?}: ego stopped at tick {} with the pedestrian at {p}",
                    t.tick
                );
            }
        }
        assert!(
            reached.is_some(),
            "{predictor:?}: ego never reached its goal"
        );
        assert_eq!(out.report.collisions.len(), 0, "{predictor:?}");
        let car = out
            .log
            .agents
            .iter()
            .find(|a| a.kind == AgentKind::Vehicle)
            .expect("car");
        assert!(
            car.left_tick.is_some(),
            "the oncoming car drives off the map"
        );
        assert_footprints_apart(&out.log);
    }
}

fn obstacle(p: DVec2, heading: f64, speed: f64) -> Obstacle {
    Obstacle {
        position: p,
        heading_rad: heading,
        velocity_mps: DVec2::from_angle(heading) * speed,
        footprint: Footprint::CAR,
        kind: AgentKind::Vehicle,
    }
}

#[test]
fn an_oncoming_car_in_its_own_lane_is_never_a_leader_on_the_builtin_road() {
    let map = builtin::load("straight_crosswalk").expect("map");
    let r = map
        .route_between(DVec2::new(10.0, -1.75), DVec2::new(190.0, -1.75))
        .expect("route");
    let route = RoutePath {
        path: r.path,
        progress_m: 20.0,
    };
    let mut checked = 0;
    for x in (35..100).map(f64::from) {
        for (dy, dh) in [(0.0, 0.0), (-0.3, 0.1), (0.3, -0.1), (-0.45, 0.0)] {
            let oncoming = obstacle(DVec2::new(x, 1.75 + dy), std::f64::consts::PI + dh, 8.0);
            let lead = nearest_in_corridor(&route, 4.6, 1.9, 0.5, 80.0, std::iter::once(oncoming));
            assert_eq!(
                lead,
                None,
                "oncoming car at ({x}, {}) taken as a leader",
                1.75 + dy
            );
            checked += 1;
        }
        // The same car in the ego's own lane, same direction: a leader at the bumper gap.
        let ahead = obstacle(DVec2::new(x, -1.75), 0.0, 8.0);
        let (gap, speed) = nearest_in_corridor(&route, 4.6, 1.9, 0.5, 80.0, std::iter::once(ahead))
            .expect("leader in the own lane");
        assert!((gap - (x - 30.0 - 4.6)).abs() < 1e-6 && (speed - 8.0).abs() < 1e-9);
        // A car of the neighbouring same-direction lane (3.5 m over) is not one either.
        let beside = obstacle(DVec2::new(x, -1.75 - 3.5), 0.0, 8.0);
        assert_eq!(
            nearest_in_corridor(&route, 4.6, 1.9, 0.5, 80.0, std::iter::once(beside)),
            None
        );
    }
    assert!(checked > 200);
}

#[test]
fn an_oncoming_car_in_its_own_lane_is_never_a_leader_on_the_pittsburgh_map() {
    require_shared!();
    let map = av2::load(&pit_map()).expect("PIT map");
    let lanes: Vec<_> = map
        .lanes
        .iter()
        .filter(|l| l.lane_type == LaneType::Vehicle && !l.is_intersection)
        .collect();
    let mut pairs = 0;
    for a in &lanes {
        let path = a.path();
        if path.length() < 15.0 {
            continue;
        }
        for b in &lanes {
            // An opposite lane alongside: its centre line 2.5…5 m to the left, heading against.
            let oncoming: Vec<(DVec2, f64)> = b
                .centerline
                .windows(2)
                .filter_map(|w| {
                    let mid = (w[0] + w[1]) * 0.5;
                    let (s, lat) = path.project(mid);
                    let (_, t) = path.sample(s);
                    let d = (w[1] - w[0]).normalize_or_zero();
                    (s > 5.0
                        && s < path.length() - 1.0
                        && (2.5..5.0).contains(&lat)
                        && d.dot(t) < -0.9)
                        .then(|| (mid, d.y.atan2(d.x)))
                })
                .collect();
            if oncoming.is_empty() {
                continue;
            }
            pairs += 1;
            let route = RoutePath {
                path: path.clone(),
                progress_m: 0.0,
            };
            for (p, h) in oncoming {
                let lead = nearest_in_corridor(
                    &route,
                    4.6,
                    1.9,
                    0.5,
                    80.0,
                    std::iter::once(obstacle(p, h, 8.0)),
                );
                assert_eq!(
                    lead, None,
                    "lane {} → oncoming car of lane {} at {p} is a leader",
                    a.id, b.id
                );
            }
        }
    }
    assert!(
        pairs >= 10,
        "only {pairs} opposite lane pairs found on the map"
    );
}

/// Vehicles on `specs` from tick 0 on `map` under `rule`, run for `seconds`.
fn run_vehicles(map: RoadMap, specs: &[VehicleSpec], rule: JunctionRule, seconds: f64) -> RunLog {
    let mut queue = SpawnQueue::default();
    for s in specs {
        queue.push(0, SpawnSpec::Vehicle(s.clone())).expect("queue");
    }
    let mut sim = Simulation::new(map, SimConfig::default());
    sim.app.insert_resource(queue);
    sim.app.insert_resource(RightOfWay {
        rule,
        ..RightOfWay::default()
    });
    for _ in 0..(seconds / 0.1) as usize {
        sim.step().expect("tick");
    }
    sim.world().resource::<RunLog>().clone()
}

/// Whether the footprint of a vehicle at `progress` along its route touches `pass`.
fn occupies(pass: &JunctionPass, progress: f64, length: f64) -> bool {
    progress + 0.5 * length > pass.enter_m && progress - 0.5 * length < pass.leave_m
}

#[test]
fn four_way_arrivals_from_four_arms_never_share_a_conflict_zone_and_all_get_through() {
    let map = builtin::load("four_way").expect("map");
    let arms = [DVec2::X, DVec2::Y, -DVec2::X, -DVec2::Y];
    let mut runs = 0;
    for rule in [JunctionRule::Priority, JunctionRule::AllWayStop] {
        for seed in 0..12u64 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let mut specs = Vec::new();
            for (i, d) in arms.iter().enumerate() {
                // Inbound on arm i (travelling −d, right-hand traffic), out on a random other arm.
                let dist = rng.random_range(45.0..60.0);
                let start = *d * dist + d.perp() * 1.75;
                let out = arms[(i + rng.random_range(1..4)) % 4];
                let goal = out * 60.0 - out.perp() * 1.75;
                let speed = rng.random_range(25.0..50.0) / 3.6;
                specs.push(VehicleSpec::on_route(&map, start, goal, speed).expect("route"));
            }
            let passes: Vec<JunctionPass> = specs
                .iter()
                .map(|s| {
                    let p = map.junction_passes(&s.path);
                    assert_eq!(p.len(), 1);
                    p[0].clone()
                })
                .collect();
            let log = run_vehicles(map.clone(), &specs, rule, 60.0);
            assert!(
                log.collisions.is_empty(),
                "{rule:?} seed {seed}: {:?}",
                log.collisions
            );
            for t in &log.ticks {
                let inside: Vec<(usize, f64)> = (0..specs.len())
                    .filter_map(|i| {
                        let s = t.state(AgentId(i as u32))?;
                        let p = s.progress_m?;
                        occupies(&passes[i], p, 4.6).then_some((i, p))
                    })
                    .collect();
                for (x, &(i, _)) in inside.iter().enumerate() {
                    for &(j, _) in &inside[x + 1..] {
                        assert!(
                            !map.passes_conflict(&passes[i], &passes[j]),
                            "{rule:?} seed {seed} tick {}: vehicles {i} ({:?}) and {j} ({:?}) in one conflict zone",
                            t.tick,
                            passes[i].movement,
                            passes[j].movement
                        );
                    }
                }
            }
            // Everyone through and off the map within 60 s.
            for a in &log.agents {
                assert!(
                    a.left_tick.is_some(),
                    "{rule:?} seed {seed}: vehicle {} still there",
                    a.id.0
                );
            }
            runs += 1;
        }
    }
    assert_eq!(runs, 24);
}

const CROSSWALK: &str = r#"
name = "crosswalk_yield"
map = "builtin:straight_crosswalk"
duration_s = 30.0

[[vehicle]]
start = [20.0, -1.75]
goal = [195.0, -1.75]
speed_kmh = 40.0
attentive = ATTENTIVE

[[pedestrian]]
waypoints = [[100.0, -8.0], [100.0, 8.0]]
speed_kmh = 4.0
spawn_s = 3.0
"#;

#[test]
fn an_attentive_driver_stops_for_a_pedestrian_on_the_crossing_and_a_distracted_one_does_not() {
    let parse = |attentive: &str| {
        Scenario::parse(
            &CROSSWALK.replace("ATTENTIVE", attentive),
            Path::new("t.toml"),
        )
        .expect("valid")
    };
    let attentive = run(&parse("true"), &RunOptions::default()).expect("run");
    let log = &attentive.log;
    let id_of = |log: &RunLog, kind: AgentKind| {
        log.agents
            .iter()
            .find(|a| a.kind == kind)
            .expect("agent")
            .id
    };
    let (car, ped) = (
        id_of(log, AgentKind::Vehicle),
        id_of(log, AgentKind::Pedestrian),
    );
    // While the pedestrian is on the crossing, the car's front stays before it, and it stopped.
    let mut stopped = false;
    for t in &log.ticks {
        let (Some(c), Some(p)) = (t.state(car), t.state(ped)) else {
            continue;
        };
        let front = c.position.x + 2.3;
        if p.position.y.abs() < 6.0 && c.position.x < 100.0 {
            assert!(
                front < 98.0,
                "tick {}: front at {front} with the pedestrian at {}",
                t.tick,
                p.position
            );
        }
        stopped |= c.velocity_mps.length() < 0.1 && front < 98.0;
    }
    assert!(stopped, "the attentive driver never stopped");
    assert!(attentive.report.collisions.is_empty());
    assert!(
        log.agent(car).and_then(|a| a.left_tick).is_some(),
        "it drives on when clear"
    );
    assert_footprints_apart(log);

    // The distracted driver keeps its speed through the crossing.
    let distracted = run(&parse("false"), &RunOptions::default()).expect("run");
    let slowest = distracted
        .log
        .ticks
        .iter()
        .filter_map(|t| t.state(id_of(&distracted.log, AgentKind::Vehicle)))
        .filter(|c| c.position.x < 110.0)
        .map(|c| c.velocity_mps.length())
        .fold(f64::INFINITY, f64::min);
    assert!(
        slowest > 0.95 * 40.0 / 3.6,
        "distracted driver slowed to {slowest}"
    );
    assert_footprints_apart(&distracted.log);
}

#[test]
fn a_waiting_pedestrian_crosses_only_in_a_gap_of_at_least_its_critical_gap() {
    // A stream of eastbound cars 2.3…3.6 s apart at 40 km/h; a pedestrian waits at the kerb.
    let map = builtin::load("straight_crosswalk").expect("map");
    let mut queue = SpawnQueue::default();
    let mut cars = Vec::new();
    let mut tick = 0;
    for headway_ticks in [23, 27, 25, 36, 32, 0] {
        let mut v = VehicleSpec::on_route(
            &map,
            DVec2::new(40.0, -1.75),
            DVec2::new(199.0, -1.75),
            40.0 / 3.6,
        )
        .expect("route");
        v.attentive = false;
        cars.push(queue.push(tick, SpawnSpec::Vehicle(v)).expect("queue"));
        tick += headway_ticks;
    }
    let startup = 1.5;
    let ped = queue
        .push(
            0,
            SpawnSpec::Pedestrian(PedestrianSpec {
                waypoints: vec![
                    DVec2::new(100.0, -7.0),
                    DVec2::new(100.0, -6.0),
                    DVec2::new(100.0, 8.0),
                ],
                speed_mps: 1.3,
                kerb_wait: Some(crossloop_sim::agents::pedestrian::KerbWait {
                    at_waypoint: 1,
                    min_gap_s: 0.0,
                    startup_s: Some(startup),
                }),
                hesitation: None,
                ..PedestrianSpec::walking(Vec::new(), 0.0)
            }),
        )
        .expect("queue");
    let mut sim = Simulation::new(map, SimConfig::default());
    sim.app.insert_resource(queue);
    // The straight legs: it stands exactly still at the kerb (the headed walker sways there, so
    // the first tick it moves would not be the tick it went).
    sim.app
        .insert_resource(crossloop_sim::agents::walker::PedestrianModel::Legs);
    for _ in 0..300 {
        sim.step().expect("tick");
    }
    let log = sim.world().resource::<RunLog>().clone();
    // It stood at the kerb; the first tick it moves on is the tick it accepted a gap, decided
    // on the states recorded the tick before.
    let stood = log
        .ticks
        .iter()
        .find(|t| t.state(ped).is_some_and(|p| p.velocity_mps.length() < 0.05))
        .expect("it waited")
        .tick;
    let off = log
        .ticks
        .iter()
        .find(|t| t.tick > stood && t.state(ped).is_some_and(|p| p.velocity_mps.y > 0.05))
        .expect("it crossed")
        .tick;
    assert!(
        off > stood + 10,
        "it waited (stood at tick {stood}, went at {off})"
    );
    let seen = &log.ticks[(off - 1) as usize];
    let p = seen.state(ped).expect("pedestrian").position;
    for &c in &cars {
        let Some(s) = seen.state(c) else { continue };
        // Hand-computed: time for the car's front to reach the walking line (pedestrian radius
        // 0.3 m), time to clear the car's path (its half width 0.95 m + 0.5 m margin + 0.3 m).
        let to_line = 100.0 - s.position.x - 2.3 - 0.3;
        if to_line < -4.6 {
            continue;
        }
        let arrive = to_line.max(0.0) / s.velocity_mps.x;
        let clear = (-1.75 + 0.95 + 0.5 + 0.3 - p.y) / 1.3;
        assert!(
            arrive >= clear + startup - 1e-9,
            "stepped off at tick {off} with car {} arriving in {arrive:.2} s (needs {:.2} s)",
            c.0,
            clear + startup
        );
    }
    // It let at least one car pass: a gap it rejected.
    let passed = cars
        .iter()
        .filter(|&&c| seen.state(c).is_none_or(|s| s.position.x > 100.0))
        .count();
    assert!(passed >= 1);
    assert!(log.collisions.is_empty(), "{:?}", log.collisions);
    assert_footprints_apart(&log);
}

#[test]
fn a_pedestrian_never_walks_into_a_standing_car_and_a_blocked_spawn_waits() {
    let map = builtin::load("straight_crosswalk").expect("map");
    let mut queue = SpawnQueue::default();
    // A car at rest across the pedestrian's straight line, and a second car queued on the same
    // spot: it spawns once the first has left (it never does here, so it stays queued).
    let mut parked =
        VehicleSpec::on_route(&map, DVec2::new(50.0, -1.75), DVec2::new(190.0, -1.75), 0.0)
            .expect("route");
    parked.attentive = true;
    queue
        .push(0, SpawnSpec::Vehicle(parked.clone()))
        .expect("queue");
    queue.push(0, SpawnSpec::Vehicle(parked)).expect("queue");
    queue
        .push(
            0,
            SpawnSpec::Pedestrian(PedestrianSpec {
                waypoints: vec![DVec2::new(50.3, -6.0), DVec2::new(49.7, 5.0)],
                speed_mps: 1.4,
                kerb_wait: None,
                hesitation: None,
                ..PedestrianSpec::walking(Vec::new(), 0.0)
            }),
        )
        .expect("queue");
    let mut sim = Simulation::new(map, SimConfig::default());
    sim.app.insert_resource(queue);
    for _ in 0..200 {
        sim.step()
            .expect("a blocked vehicle spawn waits instead of failing the run");
    }
    let log = sim.world().resource::<RunLog>().clone();
    assert!(log.collisions.is_empty(), "{:?}", log.collisions);
    assert_footprints_apart(&log);
    // The second car is still waiting: the run log has not met it.
    assert!(log.agent(AgentId(1)).is_none());
    assert_eq!(sim.world().resource::<SpawnQueue>().len(), 1);
    // The pedestrian got around the car to the far side.
    let last = log
        .ticks
        .last()
        .and_then(|t| t.state(AgentId(2)))
        .expect("pedestrian");
    assert!(
        last.position.y > 1.0,
        "pedestrian stuck at {}",
        last.position
    );
}

#[test]
fn curves_are_taken_within_the_lateral_acceleration_limit() {
    let map = builtin::load("four_way").expect("map");
    // A left and a right turn at 50 km/h desired speed.
    let specs = [
        VehicleSpec::on_route(
            &map,
            DVec2::new(-60.0, -1.75),
            DVec2::new(1.75, 60.0),
            50.0 / 3.6,
        ),
        VehicleSpec::on_route(
            &map,
            DVec2::new(1.75, -60.0),
            DVec2::new(60.0, -1.75),
            50.0 / 3.6,
        ),
    ]
    .map(|s| s.expect("route"));
    for spec in specs {
        let log = run_vehicles(
            map.clone(),
            std::slice::from_ref(&spec),
            JunctionRule::Priority,
            30.0,
        );
        let path: &Polyline = &spec.path;
        let mut worst: f64 = 0.0;
        for w in log.ticks.windows(2) {
            let (Some(a), Some(b)) = (w[0].state(AgentId(0)), w[1].state(AgentId(0))) else {
                continue;
            };
            let yaw_rate = crossloop_sim::geometry::wrap_angle(b.heading_rad - a.heading_rad) / 0.1;
            worst = worst.max((yaw_rate * b.velocity_mps.length()).abs());
        }
        assert!(
            worst < 2.0 * 1.3,
            "lateral acceleration {worst} m/s² on {:?}",
            path.points.last()
        );
        assert!(log.agents[0].left_tick.is_some());
    }
}

#[test]
fn lane_changes_go_only_into_a_safe_gap_and_move_sideways_over_seconds() {
    use crossloop_sim::agents::lane_change::SAFE_DECEL_MPS2;
    let map = builtin::load("two_lane").expect("map");
    let (inner, outer) = (-1.75, -5.25);
    let car = |x: f64, y: f64, kmh: f64| {
        VehicleSpec::on_route(&map, DVec2::new(x, y), DVec2::new(395.0, y), kmh / 3.6)
            .expect("route")
    };
    let mut queue = SpawnQueue::default();
    // A slow car, a fast one behind it, and a platoon in the outer lane 1.5 s apart.
    queue
        .push(0, SpawnSpec::Vehicle(car(60.0, inner, 20.0)))
        .expect("queue");
    queue
        .push(0, SpawnSpec::Vehicle(car(10.0, inner, 50.0)))
        .expect("queue");
    for k in 0..6 {
        queue
            .push(15 * k, SpawnSpec::Vehicle(car(5.0, outer, 45.0)))
            .expect("queue");
    }
    let mut sim = Simulation::new(map, SimConfig::default());
    sim.app.insert_resource(queue);
    for _ in 0..400 {
        sim.step().expect("tick");
    }
    let log = sim.world().resource::<RunLog>().clone();
    assert!(log.collisions.is_empty(), "{:?}", log.collisions);
    let lane_of = |y: f64| [inner, outer].into_iter().find(|c| (y - c).abs() < 0.1);
    let mut changes = 0;
    let mut with_follower = 0;
    for a in &log.agents {
        let track: Vec<_> = log
            .ticks
            .iter()
            .filter_map(|t| t.state(a.id).map(|s| (t.tick, *s)))
            .collect();
        let mut i = 0;
        while i < track.len() {
            let Some(from) = lane_of(track[i].1.position.y) else {
                i += 1;
                continue;
            };
            // Leaving the lane: find where it settles.
            let Some(leave) = (i..track.len()).find(|&j| lane_of(track[j].1.position.y).is_none())
            else {
                break;
            };
            let Some(arrive) =
                (leave..track.len()).find(|&j| lane_of(track[j].1.position.y).is_some())
            else {
                break;
            };
            let to = lane_of(track[arrive].1.position.y).expect("lane");
            i = arrive;
            if to == from {
                continue;
            }
            changes += 1;
            let seconds = (track[arrive].0 - track[leave].0) as f64 * 0.1;
            assert!(
                (2.5..=6.0).contains(&seconds),
                "vehicle {} changed lanes in {seconds} s",
                a.id.0
            );
            // The new follower at the start of the change never brakes harder than b_safe.
            let (t0, me) = track[leave];
            let follower = log.ticks[t0 as usize]
                .states
                .iter()
                .filter(|s| {
                    s.id != a.id && (s.position.y - to).abs() < 1.0 && s.position.x < me.position.x
                })
                .max_by(|p, q| p.position.x.total_cmp(&q.position.x))
                .map(|s| s.id);
            if let Some(f) = follower {
                with_follower += 1;
                let worst = log
                    .ticks
                    .iter()
                    .filter(|t| t.tick >= t0 && t.tick < t0 + 50)
                    .filter_map(|t| t.state(f))
                    .map(|s| s.accel_mps2)
                    .fold(f64::INFINITY, f64::min);
                assert!(
                    worst >= -SAFE_DECEL_MPS2,
                    "vehicle {}'s change made follower {} brake at {worst} m/s²",
                    a.id.0,
                    f.0
                );
            }
        }
    }
    // The fast car overtook the slow one.
    let fast = log
        .ticks
        .iter()
        .filter_map(|t| t.state(AgentId(1)))
        .map(|s| s.position.x)
        .fold(0.0, f64::max);
    let slow = log
        .ticks
        .iter()
        .filter_map(|t| t.state(AgentId(0)))
        .map(|s| s.position.x)
        .fold(0.0, f64::max);
    assert!(
        changes >= 1 && fast > slow,
        "{changes} changes; fast car at {fast}, slow at {slow}"
    );
    assert!(with_follower >= 1, "no change had a follower to protect");
}

const HESITATE: &str = r#"
name = "hesitate"
map = "builtin:straight_crosswalk"
duration_s = 20.0
pedestrian_model = "MODEL"

[[pedestrian]]
waypoints = [[100.0, -8.0], [100.0, -1.0], [100.0, 8.0]]
speed_kmh = 5.0
hesitate = { at_waypoint = 1, wait_s = 2.0, then = "THEN" }
"#;

#[test]
fn a_hesitating_pedestrian_stands_in_the_lane_then_goes_on_or_turns_back() {
    // Under the headed walker the slowing and the start each spread over about a second (its
    // fitted speed relaxation), so it is below 0.5 m/s for longer than its 2 s.
    for (model, then, stands) in [
        ("legs", "continue", 16..=26),
        ("legs", "return", 16..=26),
        ("headed", "continue", 20..=40),
        ("headed", "return", 20..=40),
    ] {
        let text = HESITATE.replace("THEN", then).replace("MODEL", model);
        let s = Scenario::parse(&text, Path::new("t.toml")).expect("valid");
        let out = run(&s, &RunOptions::default()).expect("run");
        let track: Vec<_> = out
            .log
            .ticks
            .iter()
            .filter_map(|t| t.state(AgentId(0)).map(|s| (t.tick, *s)))
            .collect();
        // Standing (below 0.5 m/s) at the mid-lane waypoint for about its 2 s: the waypoint
        // counts as reached 0.3 m before it, and it slows and starts again over a few ticks.
        let standing = track
            .iter()
            .filter(|(_, s)| s.velocity_mps.length() < 0.5 && (s.position.y + 1.0).abs() < 0.6)
            .count();
        assert!(
            stands.contains(&standing),
            "{model} {then}: stood {standing} ticks"
        );
        let last = track.last().expect("track").1.position;
        let furthest = track
            .iter()
            .map(|(_, s)| s.position.y)
            .fold(f64::NEG_INFINITY, f64::max);
        match then {
            "continue" => assert!(furthest > 7.0, "{model}: went on to {furthest}"),
            _ => assert!(
                furthest < -0.5 && last.y < -7.0,
                "{model}: turned back: furthest {furthest}, last {last}"
            ),
        }
    }
}

#[test]
fn walker_kinds_draw_their_documented_speeds_and_a_scenario_needs_one_speed() {
    use crossloop_sim::agents::pedestrian::Walker;
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    for (w, mean, lo, hi) in [
        (Walker::Adult, 1.34, 1.30, 1.38),
        (Walker::Child, 1.1, 1.07, 1.13),
        (Walker::Elderly, 1.25, 1.21, 1.29),
        (Walker::Runner, 2.75, 2.73, 2.77),
    ] {
        let xs: Vec<f64> = (0..5000).map(|_| w.draw_speed_mps(&mut rng)).collect();
        let m = xs.iter().sum::<f64>() / xs.len() as f64;
        assert!((lo..hi).contains(&m), "{w:?}: mean {m} vs {mean}");
    }
    let head = "name = \"t\"\nmap = \"builtin:straight_crosswalk\"\nduration_s = 5.0\n[[pedestrian]]\nwaypoints = [[0.0, 0.0], [1.0, 0.0]]\n";
    for (extra, ok) in [
        ("walker = \"child\"\n", true),
        ("speed_kmh = 5.0\n", true),
        ("", false),
        ("speed_kmh = 5.0\nwalker = \"adult\"\n", false),
        ("walker = \"toddler\"\n", false),
    ] {
        let r = Scenario::parse(&format!("{head}{extra}"), Path::new("w.toml"));
        assert_eq!(
            r.is_ok(),
            ok,
            "{extra:?}: {:?}",
            r.err().map(|e| e.to_string())
        );
    }
}

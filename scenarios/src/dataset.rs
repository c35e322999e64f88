//! Training windows from simulated traffic: seeded, procedurally drawn scenario variants on the
//! built-in maps (crossings at crosswalks and mid-block, walking along sidewalks, waiting at
//! kerbs, hesitating and turning back, stop-and-go, groups, pedestrians reacting to vehicles, a
//! crowd choosing its own way along the sidewalks; walking on along the sidewalk from the end of
//! their paths),
//! run headless and cut into the AV2 benchmark windows of every pedestrian.
//!
//! Only the built-in maps are used: the windows (and weights trained on them) derive from
//! nothing but this project's code.

use crossloop_predictor::features::windows::{Mode, benchmark_samples};
use crossloop_predictor::features::{MapVectors, Selection};
use crossloop_predictor::train::dataset::Window;
use crossloop_sim::tracks::run::track_log;
use glam::DVec2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::builder::ScenarioBuilder;
use crate::format::crowd::CrowdEntry;
use crate::format::{
    AfterHesitation, EgoEntry, HesitateEntry, KerbWaitEntry, Motion, PedestrianEntry,
    PedestrianModelName, Position, Scenario, ScenarioError, Side, SpeedChangeEntry, TriggerEntry,
    Turn, VehicleEntry, WalkOnEntry,
};
use crate::runner::{self, RunOptions};

/// Walking speed of the drawn pedestrians: normal, mean and standard deviation (m/s), clamped to
/// 0.5…2.5 m/s. See `predictor/MODEL_CARD.md` for the calibration against AV2 tracks.
pub const WALK_SPEED_MPS: (f64, f64) = (1.5, 0.35);
/// Share of pedestrians that stand (waiting, talking) before they walk, most of them for the
/// whole run.
pub const STANDING_SHARE: f64 = 0.45;
/// How far the walking line of a sidewalk lies from the drivable area's edge (m): the median
/// of the walkers that go straight along the road in the AV2 log 7fab2350 (2.5 m; 10th–90th
/// percentile 1.8–2.9 m), docs/realism.md.
const SIDEWALK_FROM_EDGE_M: f64 = 2.5;
/// How far a walker strays from that line (m; uniform ±).
const SIDEWALK_SPREAD_M: f64 = 0.5;
/// Chance that a crowd member crosses at a crosswalk it comes to (as `scenarios/ambient/`).
const CROWD_CROSS_SHARE: f64 = 0.3;
/// Attempts at drawing a runnable variant (a drawn spawn may overlap another agent).
const ATTEMPTS: u64 = 8;

/// A straight stretch of sidewalk.
#[derive(Clone, Copy)]
struct Sidewalk {
    a: DVec2,
    b: DVec2,
    /// The sidewalk across the road from this one, as a lateral offset (m) to its line.
    across: f64,
}

/// Where things can go on a built-in map.
struct Layout {
    map: &'static str,
    /// Centre and radius of the area the crowd starts in.
    crowd_area: (DVec2, f64),
    sidewalks: Vec<Sidewalk>,
    /// Lane-following trips (start, goal) for the ego and other vehicles.
    trips: Vec<(DVec2, DVec2)>,
    crosswalks: Vec<i64>,
}

fn v(x: f64, y: f64) -> DVec2 {
    DVec2::new(x, y)
}

fn layouts() -> Vec<Layout> {
    let straight = |len: f64, south: f64, north: f64, lanes: &[(f64, bool)]| {
        (
            vec![
                Sidewalk {
                    a: v(5.0, south),
                    b: v(len - 5.0, south),
                    across: north - south,
                },
                Sidewalk {
                    a: v(5.0, north),
                    b: v(len - 5.0, north),
                    across: south - north,
                },
            ],
            lanes
                .iter()
                .map(|&(y, east)| {
                    if east {
                        (v(10.0, y), v(len - 10.0, y))
                    } else {
                        (v(len - 10.0, y), v(10.0, y))
                    }
                })
                .collect::<Vec<_>>(),
        )
    };
    // The drivable areas' edges of the built-in maps: lanes and 2.5 m parking strips.
    let e = SIDEWALK_FROM_EDGE_M;
    let (s1, t1) = straight(200.0, -6.0 - e, 6.0 + e, &[(-1.75, true), (1.75, false)]);
    let (s2, t2) = straight(
        400.0,
        -9.5 - e,
        6.0 + e,
        &[(-1.75, true), (-5.25, true), (1.75, false)],
    );
    let mut s3 = Vec::new();
    for (lo, hi) in [(-65.0, -6.0 - e), (6.0 + e, 65.0)] {
        for side in [-6.0 - e, 6.0 + e] {
            s3.push(Sidewalk {
                a: v(lo, side),
                b: v(hi, side),
                across: -2.0 * side,
            });
            s3.push(Sidewalk {
                a: v(side, lo),
                b: v(side, hi),
                across: -2.0 * side,
            });
        }
    }
    let arms = [
        v(-60.0, -1.75),
        v(60.0, 1.75),
        v(1.75, -60.0),
        v(-1.75, 60.0),
    ];
    let exits = [
        v(60.0, -1.75),
        v(-60.0, 1.75),
        v(1.75, 60.0),
        v(-1.75, -60.0),
        v(-1.75, -60.0),
        v(1.75, 60.0),
    ];
    let t3 = arms
        .iter()
        .flat_map(|a| {
            exits
                .iter()
                .filter(move |b| b.distance(*a) > 70.0)
                .map(move |b| (*a, *b))
        })
        .collect();
    let crosswalks = |name: &str| {
        crossloop_sim::map::builtin::load(name)
            .map(|m| m.crosswalks.iter().map(|c| c.id).collect())
            .unwrap_or_default()
    };
    vec![
        Layout {
            map: "straight_crosswalk",
            crowd_area: (v(100.0, 0.0), 80.0),
            sidewalks: s1,
            trips: t1,
            crosswalks: crosswalks("straight_crosswalk"),
        },
        Layout {
            map: "two_lane",
            crowd_area: (v(200.0, 0.0), 150.0),
            sidewalks: s2,
            trips: t2,
            crosswalks: crosswalks("two_lane"),
        },
        Layout {
            map: "four_way",
            crowd_area: (v(0.0, 0.0), 50.0),
            sidewalks: s3,
            trips: t3,
            crosswalks: crosswalks("four_way"),
        },
    ]
}

fn point(p: DVec2) -> Position {
    Position::Point([p.x, p.y])
}

fn speed_kmh(rng: &mut ChaCha8Rng) -> f64 {
    let (mean, sd) = WALK_SPEED_MPS;
    Normal::new(mean, sd)
        .map_or(mean, |d| d.sample(rng))
        .clamp(0.5, 2.5)
        * 3.6
}

/// Half of the time, the pedestrian waits at waypoint 1 (the kerb) for a gap of 2…5 s.
fn half_wait_at_the_kerb(e: &mut PedestrianEntry, rng: &mut ChaCha8Rng) {
    if rng.random_bool(0.5) {
        e.kerb_wait = Some(KerbWaitEntry {
            at_waypoint: 1,
            min_gap_s: rng.random_range(2.0..5.0),
            startup_s: None,
        });
    }
}

/// How far a drawn pedestrian walks on along the sidewalk from the end of its path (m): on
/// past the far kerb, or on along the kerb, rather than vanishing there.
const WALK_ON_M: f64 = 30.0;

/// A walk on of [`WALK_ON_M`], turning the way drawn from `turns`.
fn walk_on(turns: &mut ChaCha8Rng) -> Option<WalkOnEntry> {
    Some(WalkOnEntry {
        distance_m: WALK_ON_M,
        turn: Some(if turns.random_bool(0.5) {
            Turn::Left
        } else {
            Turn::Right
        }),
    })
}

/// One pedestrian's path: a behaviour drawn from the mix; its walk on's way from `turns`.
fn pedestrian(layout: &Layout, rng: &mut ChaCha8Rng, turns: &mut ChaCha8Rng) -> PedestrianEntry {
    let walk = &layout.sidewalks[rng.random_range(0..layout.sidewalks.len())];
    let dir = (walk.b - walk.a).normalize();
    let normal = dir.perp();
    let along = |t: f64| walk.a + (walk.b - walk.a) * t.clamp(0.0, 1.0);
    let jitter =
        |rng: &mut ChaCha8Rng| normal * rng.random_range(-SIDEWALK_SPREAD_M..SIDEWALK_SPREAD_M);
    let speed = speed_kmh(rng);
    let kind = rng.random_range(0..100);
    let mut p = if kind < 30 || layout.crosswalks.is_empty() && kind < 55 {
        // Along the sidewalk, either way, wandering a little, sometimes turning off at the end.
        let (t0, t1) = (rng.random_range(0.0..1.0), rng.random_range(0.0..1.0));
        let mut w = vec![point(along(t0) + jitter(rng))];
        for k in 1..rng.random_range(1..=3) {
            let t = t0 + (t1 - t0) * k as f64 / 3.0;
            w.push(point(along(t) + jitter(rng)));
        }
        w.push(point(along(t1) + jitter(rng)));
        // Turning off (into a doorway, a drive) it leaves there; else it walks on.
        let turns_off = rng.random_bool(0.4);
        if turns_off {
            let away = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            w.push(point(
                along(t1) + normal * away * rng.random_range(2.0..5.0),
            ));
        }
        PedestrianEntry {
            walk_on: if turns_off { None } else { walk_on(turns) },
            ..PedestrianEntry::new(w, speed)
        }
    } else if kind < 55 {
        // Over a crosswalk, approaching along the kerb, sometimes walking on along the far side.
        let c = layout.crosswalks[rng.random_range(0..layout.crosswalks.len())];
        let (near, far) = if rng.random_bool(0.5) {
            (Side::Near, Side::Far)
        } else {
            (Side::Far, Side::Near)
        };
        let cw = |side, offset_m| Position::Crosswalk {
            crosswalk: c,
            side,
            offset_m,
        };
        let mut e = PedestrianEntry::new(
            vec![
                cw(near, -rng.random_range(2.0..8.0)),
                cw(near, 0.0),
                cw(far, -rng.random_range(1.0..4.0)),
            ],
            speed,
        );
        half_wait_at_the_kerb(&mut e, rng);
        e.walk_on = walk_on(turns);
        e
    } else if kind < 80 {
        // Mid-block, straight or diagonal, sometimes waiting for a gap at the kerb.
        let t = rng.random_range(0.05..0.95);
        let start = along(t);
        let kerb = start + normal * walk.across.signum() * (SIDEWALK_FROM_EDGE_M - 0.3);
        let end = start + normal * walk.across + dir * rng.random_range(-6.0..6.0);
        let mut e = PedestrianEntry::new(
            vec![
                point(start - dir * rng.random_range(0.0..5.0)),
                point(kerb),
                point(end),
            ],
            speed,
        );
        half_wait_at_the_kerb(&mut e, rng);
        e.walk_on = walk_on(turns);
        e
    } else {
        // Steps out, stops on the road edge, then goes on or turns back.
        let start = along(rng.random_range(0.05..0.95));
        let edge = start
            + normal * walk.across.signum() * (SIDEWALK_FROM_EDGE_M + rng.random_range(0.0..1.5));
        let end = start + normal * walk.across;
        let mut e = PedestrianEntry::new(vec![point(start), point(edge), point(end)], speed);
        e.hesitate = Some(HesitateEntry {
            at_waypoint: 1,
            wait_s: None,
            then: if rng.random_bool(0.5) {
                AfterHesitation::Continue
            } else {
                AfterHesitation::Return
            },
        });
        e.walk_on = walk_on(turns);
        e
    };
    p.spawn_s = rng.random_range(0.0..12.0);
    if rng.random_bool(STANDING_SHARE) {
        let stood = crossloop_sim::agents::walker::WalkerParams::default().draw_stand_s(rng);
        p.start = Some(TriggerEntry::Time {
            at_s: p.spawn_s + 2.0 + stood,
        });
    }
    if p.hesitate.is_none() && p.waypoints.len() > 2 && rng.random_bool(0.2) {
        p.speed_change = Some(SpeedChangeEntry {
            at_waypoint: 1,
            speed_kmh: speed_kmh(rng) * rng.random_range(0.6..1.6),
        });
    }
    p
}

/// Mixed into a variant's seed for the ways its pedestrians turn when they walk on.
const TURN_STREAM: u64 = 0x7E4A_11C0_5EED_0A77;

/// Scenario variant `index` of the generator seeded with `seed`, drawn on attempt `attempt`.
pub fn variant(
    seed: u64,
    index: u64,
    attempt: u64,
    duration_s: f64,
) -> Result<Scenario, ScenarioError> {
    let stream = seed
        ^ index.wrapping_mul(0xA24B_AED4_963E_E407)
        ^ attempt.wrapping_mul(0x9FB2_1C65_1E98_DF25);
    let mut rng = ChaCha8Rng::seed_from_u64(stream);
    // The ways the pedestrians turn onto the sidewalk when they walk on: a stream of their own,
    // so that the variant's other draws are those without it.
    let mut turns = ChaCha8Rng::seed_from_u64(stream ^ TURN_STREAM);
    let layouts = layouts();
    let layout = &layouts[rng.random_range(0..layouts.len())];
    let (start, goal) = layout.trips[rng.random_range(0..layout.trips.len())];
    let mut b = ScenarioBuilder::new(
        &format!("dataset-{seed}-{index}"),
        &format!("builtin:{}", layout.map),
        duration_s,
    )
    .seed(u64::from(rng.random::<u32>()))
    .ego(EgoEntry::new(
        point(start),
        point(goal),
        rng.random_range(20.0..50.0),
    ));
    for _ in 0..rng.random_range(0..=3) {
        let (a, g) = layout.trips[rng.random_range(0..layout.trips.len())];
        b = b.vehicle(VehicleEntry {
            start: point(a),
            goal: point(g),
            speed_kmh: rng.random_range(20.0..50.0),
            spawn_s: rng.random_range(0.0..20.0),
            attentive: rng.random_bool(0.9),
            reaction_time_s: 1.0,
            motion: Motion::Reactive,
        });
    }
    // A path that ends on the road (a companion's, shifted off its leader's) has no sidewalk to
    // walk on from: it leaves there.
    let road = crossloop_sim::map::builtin::load(layout.map).ok();
    let sidewalk_end = |mut p: PedestrianEntry| {
        if let (Some(Position::Point([x, y])), Some(map)) = (p.waypoints.last(), &road)
            && map.on_road(DVec2::new(*x, *y))
        {
            p.walk_on = None;
        }
        p
    };
    for _ in 0..rng.random_range(3..=8) {
        let p = sidewalk_end(pedestrian(layout, &mut rng, &mut turns));
        if rng.random_bool(0.15) {
            // A group: companions on the same path, a little to the side and behind.
            for k in 1..=rng.random_range(1..=3) {
                let mut c = p.clone();
                let off = DVec2::new(0.9 * k as f64, 0.0).rotate(DVec2::from_angle(
                    rng.random_range(0.0..std::f64::consts::TAU),
                ));
                c.waypoints = c
                    .waypoints
                    .iter()
                    .map(|w| match *w {
                        Position::Point([x, y]) => Position::Point([x + off.x, y + off.y]),
                        other => other,
                    })
                    .collect();
                c.spawn_s += rng.random_range(0.0..1.0);
                c.speed_kmh = c.speed_kmh.map(|s| s * rng.random_range(0.9..1.1));
                b = b.pedestrian(sidewalk_end(c));
            }
        }
        b = b.pedestrian(p);
    }
    // Pedestrians that choose their own way along the sidewalks, stopping, crossing at the
    // crosswalks (docs/scenarios.md).
    let (center, radius_m) = layout.crowd_area;
    b = b.crowd(CrowdEntry {
        count: rng.random_range(2..=6),
        center: point(center),
        radius_m,
        speed_kmh: None,
        walk_m: [20.0, 150.0],
        standing_share: STANDING_SHARE,
        spawn_s: 0.0,
        cross_share: CROWD_CROSS_SHARE,
    });
    b.build()
}

/// The windows of variant `index`: the first of [`ATTEMPTS`] draws that runs (a drawn spawn can
/// overlap another agent; the error of the last attempt otherwise).
pub fn variant_windows_drawn(
    seed: u64,
    index: u64,
    duration_s: f64,
    mode: Mode,
    selection: Selection,
    model: PedestrianModelName,
) -> Result<Vec<Window>, ScenarioError> {
    let mut attempt = 0;
    loop {
        match variant(seed, index, attempt, duration_s).and_then(|mut s| {
            s.pedestrian_model = model;
            let seed = s.seed;
            variant_windows(&s, seed, mode, selection)
        }) {
            Err(_) if attempt + 1 < ATTEMPTS => attempt += 1,
            result => return result,
        }
    }
}

/// The benchmark windows of every pedestrian of the run of `scenario` with `seed` (10 Hz).
pub fn variant_windows(
    scenario: &Scenario,
    seed: u64,
    mode: Mode,
    selection: Selection,
) -> Result<Vec<Window>, ScenarioError> {
    let opts = RunOptions {
        seed: Some(seed),
        ..RunOptions::default()
    };
    let out = runner::run(scenario, &opts)?;
    let map = runner::load_map(scenario)?;
    let vectors = MapVectors::from_map(&map);
    let log = track_log(&out.log, &scenario.name);
    Ok(benchmark_samples(&log, mode)
        .iter()
        .map(|s| Window::from_sample(s, &vectors, selection))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_drawn_walks_on_start_off_the_road_and_a_group_walks_on_together() {
        let (mut walking_on, mut together) = (0, 0);
        for index in 0..200 {
            let s = variant(7, index, 0, 30.0).expect("valid");
            let map = runner::load_map(&s).expect("map");
            if let Err(e) = runner::preflight(&s, &map, s.seed) {
                assert!(!e.to_string().contains("walk_on"), "variant {index}: {e}");
            }
            walking_on += s.pedestrian.iter().filter(|p| p.walk_on.is_some()).count();
            // Companions copy their leader's path (shifted by under 3 m), so they turn the same
            // way; one whose shifted path ends on the road does not walk on.
            for w in s.pedestrian.windows(2) {
                let shifts: Vec<Option<DVec2>> = w[0]
                    .waypoints
                    .iter()
                    .zip(&w[1].waypoints)
                    .map(|(a, b)| match (a, b) {
                        (Position::Point(a), Position::Point(b)) => {
                            Some(DVec2::new(a[0] - b[0], a[1] - b[1]))
                        }
                        _ => None,
                    })
                    .collect();
                let group = w[0].waypoints.len() == w[1].waypoints.len()
                    && shifts.iter().all(|d| {
                        d.zip(shifts[0])
                            .is_some_and(|(d, d0)| d.distance(d0) < 1e-9 && d.length() < 3.0)
                    });
                if group && w[0].walk_on.is_some() && w[1].walk_on.is_some() {
                    assert_eq!(w[0].walk_on, w[1].walk_on, "variant {index}");
                    together += 1;
                }
            }
        }
        assert!(walking_on > 400, "{walking_on} walks on in 200 variants");
        assert!(
            together > 20,
            "{together} companions walking on beside another"
        );
    }
}

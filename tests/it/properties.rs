//! Properties of the world over randomly drawn scenarios (proptest): states stay finite,
//! collision records are well-formed, predictions start at the agent, metrics do not depend on
//! agent ids, and map features do not depend on where the scene sits in the world.

use std::collections::BTreeMap;
use std::path::Path;

use crossloop_predictor::features::{AgentFrame, MapVectors};
use crossloop_predictor::plugin::{CvmPredictor, PredictorPlugin};
use crossloop_scenarios::Scenario;
use crossloop_scenarios::runner::{RunOptions, RunOutput, run_with};
use crossloop_sim::components::AgentId;
use crossloop_sim::map::{Crosswalk, DrivableArea, Lane, RoadMap, builtin};
use crossloop_sim::metrics::SafetyMetrics;
use crossloop_sim::record::RunLog;
use glam::DVec2;
use proptest::prelude::*;

/// A drawn crossing scenario on the built-in straight road.
#[derive(Clone, Debug)]
struct Drawn {
    ego_kmh: f64,
    pedestrians: Vec<(f64, f64, f64, f64, f64)>,
    vehicles: Vec<(bool, f64, bool)>,
    seed: u64,
}

fn drawn() -> impl Strategy<Value = Drawn> {
    (
        5.0..70.0f64,
        prop::collection::vec(
            (
                60.0..140.0f64,
                -9.0..9.0f64,
                -9.0..9.0f64,
                0.0..15.0f64,
                0.0..4.0f64,
            ),
            0..5,
        ),
        prop::collection::vec((any::<bool>(), 10.0..60.0f64, any::<bool>()), 0..3),
        any::<u64>(),
    )
        .prop_map(|(ego_kmh, pedestrians, vehicles, seed)| Drawn {
            ego_kmh,
            pedestrians,
            vehicles,
            seed,
        })
}

fn toml(d: &Drawn) -> String {
    let mut s = format!(
        "name = \"drawn\"\nmap = \"builtin:straight_crosswalk\"\nduration_s = 8.0\nseed = {}\n\n[ego]\nstart = [20.0, -1.75]\ngoal = [190.0, -1.75]\nspeed_kmh = {}\n",
        d.seed, d.ego_kmh
    );
    for &(x, y0, y1, kmh, spawn) in &d.pedestrians {
        s += &format!(
            "\n[[pedestrian]]\nwaypoints = [[{x}, {y0}], [{}, {y1}]]\nspeed_kmh = {kmh}\nspawn_s = {spawn}\n",
            x + 2.0
        );
    }
    for (i, &(oncoming, kmh, attentive)) in d.vehicles.iter().enumerate() {
        let (start, goal) = if oncoming {
            ("[190.0, 1.75]", "[10.0, 1.75]")
        } else {
            ("[40.0, -1.75]", "[190.0, -1.75]")
        };
        s += &format!(
            "\n[[vehicle]]\nstart = {start}\ngoal = {goal}\nspeed_kmh = {kmh}\nattentive = {attentive}\nspawn_s = {}\n",
            2.0 * (i + 1) as f64
        );
    }
    s
}

/// Runs a drawn scenario with CVM in the loop; `None` when a spawn overlap refuses it.
fn run_drawn(d: &Drawn) -> Option<RunOutput> {
    let scenario = Scenario::parse(&toml(d), Path::new("drawn.toml")).expect("valid");
    let opts = RunOptions {
        planner: crossloop_planner::PlannerKind::Predictive(Default::default()),
        ..RunOptions::default()
    };
    match run_with(&scenario, &opts, |app| {
        app.add_plugins(PredictorPlugin::new(Box::new(CvmPredictor)));
    }) {
        Ok(out) => Some(out),
        Err(e) => {
            let msg = e.to_string();
            assert!(msg.contains("overlapping"), "unexpected failure: {msg}");
            None
        }
    }
}

/// The log with agent ids relabelled by `perm` (old id → new id), re-sorted as the sim sorts.
fn relabel(log: &RunLog, perm: &BTreeMap<AgentId, AgentId>) -> RunLog {
    let mut out = log.clone();
    for a in &mut out.agents {
        a.id = perm[&a.id];
    }
    out.agents.sort_by_key(|a| a.id);
    for t in &mut out.ticks {
        for s in &mut t.states {
            s.id = perm[&s.id];
        }
        t.states.sort_by_key(|s| s.id);
    }
    for c in &mut out.collisions {
        let (a, b) = (perm[&c.a], perm[&c.b]);
        if a > b {
            std::mem::swap(&mut c.a_kind, &mut c.b_kind);
        }
        (c.a, c.b) = (a.min(b), a.max(b));
    }
    for p in &mut out.predictions {
        p.id = perm[&p.id];
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn drawn_runs_stay_finite_with_well_formed_collisions(d in drawn()) {
        let Some(out) = run_drawn(&d) else { return Ok(()) };
        let log = &out.log;
        for t in &log.ticks {
            for s in &t.states {
                prop_assert!(s.position.is_finite() && s.heading_rad.is_finite());
                prop_assert!(s.velocity_mps.is_finite() && s.accel_mps2.is_finite());
            }
        }
        let mut seen = std::collections::BTreeSet::new();
        for c in &log.collisions {
            prop_assert!(c.a < c.b, "{c:?}");
            prop_assert!(seen.insert((c.tick, c.a, c.b)), "duplicate {c:?}");
            let kind = |id| log.agent(id).map(|a| a.kind);
            prop_assert_eq!(kind(c.a), Some(c.a_kind));
            prop_assert_eq!(kind(c.b), Some(c.b_kind));
            prop_assert!(c.relative_speed_mps.is_finite() && c.relative_speed_mps >= 0.0);
        }
        // Predictions are finite and their first point is one step from the last observation
        // (the state recorded a tick before the prediction).
        for p in &log.predictions {
            prop_assert_eq!(p.positions.len(), 60);
            prop_assert!(p.positions.iter().all(|q| q.is_finite()));
            let seen_at = log.state(p.tick - 1, p.id).expect("observed").position;
            prop_assert!(p.positions[0].distance(seen_at) < 0.5, "{:?} vs {seen_at}", p.positions[0]);
        }
    }

    #[test]
    fn metrics_do_not_depend_on_agent_ids(d in drawn(), shuffle in any::<u64>()) {
        let Some(out) = run_drawn(&d) else { return Ok(()) };
        let log = &out.log;
        let ids: Vec<AgentId> = log.agents.iter().map(|a| a.id).collect();
        let mut new = ids.clone();
        let mut r = shuffle;
        for i in (1..new.len()).rev() {
            r = r.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            new.swap(i, (r >> 33) as usize % (i + 1));
        }
        let perm: BTreeMap<AgentId, AgentId> = ids.into_iter().zip(new).collect();
        let crossings: Vec<[DVec2; 4]> = builtin::load("straight_crosswalk")
            .expect("map")
            .crosswalks
            .iter()
            .map(|c| c.polygon())
            .collect();
        let a = SafetyMetrics::compute(log, &crossings);
        let b = SafetyMetrics::compute(&relabel(log, &perm), &crossings);
        prop_assert_eq!(a, b);
    }
}

fn moved_map(map: &RoadMap, f: impl Fn(DVec2) -> DVec2) -> RoadMap {
    let pts = |v: &[DVec2]| v.iter().map(|p| f(*p)).collect::<Vec<_>>();
    let lanes: Vec<Lane> = map
        .lanes
        .iter()
        .map(|l| Lane {
            centerline: pts(&l.centerline),
            left_boundary: pts(&l.left_boundary),
            right_boundary: pts(&l.right_boundary),
            ..l.clone()
        })
        .collect();
    let crosswalks: Vec<Crosswalk> = map
        .crosswalks
        .iter()
        .map(|c| Crosswalk {
            id: c.id,
            edge1: [f(c.edge1[0]), f(c.edge1[1])],
            edge2: [f(c.edge2[0]), f(c.edge2[1])],
        })
        .collect();
    let areas: Vec<DrivableArea> = map
        .drivable_areas
        .iter()
        .map(|d| DrivableArea {
            id: d.id,
            boundary: pts(&d.boundary),
        })
        .collect();
    RoadMap::new("moved".into(), lanes, crosswalks, areas)
}

fn sorted_rows(m: &[[f32; 6]; 100]) -> Vec<[f32; 6]> {
    let mut rows = m.to_vec();
    rows.sort_by(|a, b| {
        a.iter()
            .zip(b)
            .map(|(x, y)| x.total_cmp(y))
            .find(|o| o.is_ne())
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    rows
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn map_features_do_not_depend_on_where_the_scene_sits(
        x in 40.0..160.0f64,
        y in -9.0..9.0f64,
        heading in -3.1..3.1f64,
        angle in -3.1..3.1f64,
        dx in -5000.0..5000.0f64,
        dy in -5000.0..5000.0f64,
    ) {
        let map = builtin::load("four_way").expect("map");
        let (sin, cos) = angle.sin_cos();
        let shift = DVec2::new(dx, dy);
        let f = |p: DVec2| DVec2::new(cos * p.x - sin * p.y, sin * p.x + cos * p.y) + shift;
        // The pedestrian's last two observations, and the same two moved with the scene.
        let last = DVec2::new(x, y);
        let prev = last - DVec2::from_angle(heading) * 0.13;
        let here = MapVectors::from_map(&map).matrix(&AgentFrame::from_last_two(prev, last));
        let there = MapVectors::from_map(&moved_map(&map, f))
            .matrix(&AgentFrame::from_last_two(f(prev), f(last)));
        for (a, b) in sorted_rows(&here).iter().zip(&sorted_rows(&there)) {
            for (u, v) in a.iter().zip(b) {
                prop_assert!((u - v).abs() < 2e-3, "{a:?} vs {b:?}");
            }
        }
    }
}

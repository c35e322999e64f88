//! The six Euro NCAP OpenDRIVE roads of ../shared/osc-ncap: they load, their lane graph holds,
//! routes cross the X-intersection, and `map export` → `map inspect` round-trips.

use crossloop_sim::map::{self, RoadMap};
use glam::DVec2;

use super::helpers::{crossloop, ok, require_shared, s, shared};

const ROADS: [&str; 6] = [
    "StraightRoad_NCAP_Roadmarks",
    "StraightRoad_NCAP_noRoadmarks",
    "StraightRoad_NCAP_noRoadmarks_Streetlights",
    "StraightRoad_NCAP_noRoadmarks_Streetlights_Nearside",
    "X-Intersection_NCAP",
    "X-Intersection_NCAP_noRoadmarks",
];

fn road(name: &str) -> std::path::PathBuf {
    shared(&format!("osc-ncap/OpenDRIVE/NCAP/{name}.xodr"))
}

/// Every successor starts where its lane ends (arcs meet the straight roads exactly).
fn assert_connected(m: &RoadMap) {
    for l in &m.lanes {
        for next in &l.successors {
            let n = m.lane(*next).expect("successor exists");
            let gap = l.centerline.last().expect("end").distance(n.centerline[0]);
            assert!(gap < 1e-6, "{}: {} → {next}: {gap} m", m.source, l.id);
        }
    }
}

#[test]
fn the_six_ncap_roads_load_with_a_connected_lane_graph() {
    require_shared!();
    for name in ROADS {
        let m = map::load(&road(name)).expect(name);
        assert!(
            !m.lanes.is_empty() && !m.drivable_areas.is_empty(),
            "{name}"
        );
        assert_connected(&m);
    }
    // The straight test track: two 28 m driving lanes (a 56 m wide pad), 1.5 km, border lanes
    // off the road.
    let m = map::load(&road("StraightRoad_NCAP_noRoadmarks")).expect("straight");
    let (lo, hi) = m.extent();
    assert!((hi.x - lo.x - 1500.0).abs() < 1e-9 && (hi.y - lo.y - 56.0).abs() < 1e-9);
    assert!(m.lanes.iter().all(|l| (l.width() - 28.0).abs() < 1e-9));
    assert!(m.on_road(DVec2::new(150.0, -27.0)) && !m.on_road(DVec2::new(150.0, -29.0)));
}

#[test]
fn routes_cross_the_x_intersection_every_way() {
    require_shared!();
    let m = map::load(&road("X-Intersection_NCAP")).expect("X");
    assert_eq!(m.lanes.iter().filter(|l| l.is_intersection).count(), 12);
    // The junction's centre is at (261.5, 0); roads come from the west, north, east and south.
    let from_west = DVec2::new(150.0, -1.75);
    let route = |to: DVec2| {
        m.route_between(from_west, to)
            .map(|r| r.path.length())
            .unwrap_or(f64::NAN)
    };
    let straight = route(DVec2::new(400.0, -1.75));
    let left = route(DVec2::new(263.25, 150.0));
    let right = route(DVec2::new(259.75, -150.0));
    assert!((straight - 250.0).abs() < 1.0, "straight {straight}");
    // Turns: 100 m in, a quarter circle (radius 9.75 m to the right, 13.25 m to the left), 138.5 m out.
    assert!(
        (right - (100.0 + 9.75 * std::f64::consts::FRAC_PI_2 + 138.5)).abs() < 1.5,
        "right {right}"
    );
    assert!(
        (left - (100.0 + 13.25 * std::f64::consts::FRAC_PI_2 + 138.5)).abs() < 1.5,
        "left {left}"
    );
}

#[test]
fn export_then_inspect_round_trips() {
    require_shared!();
    let dir = tempfile::tempdir().expect("tmp");
    let out = dir.path().join("x.json");
    let xodr = road("X-Intersection_NCAP");
    ok(&crossloop(&["map", "export", s(&xodr), "--out", s(&out)]));
    let a = ok(&crossloop(&["map", "inspect", s(&xodr)]));
    let b = ok(&crossloop(&["map", "inspect", s(&out)]));
    let body = |t: &str| t.lines().skip(1).collect::<Vec<_>>().join("\n");
    assert_eq!(body(&a), body(&b));
    assert!(a.contains("lanes 52 (12 in intersections)"), "{a}");
    let back = map::load(&out).expect("exported JSON loads");
    assert_connected(&back);
}

//! Real AV2 maps and scenario parquet files from ../shared.

use super::helpers::require_shared;
use crossloop_sim::map::{LaneType, av2};
use crossloop_sim::tracks;
use glam::DVec2;

use super::helpers::{austin_map, pit_map, scenario_files};

#[test]
fn both_real_maps_load_with_their_elements() {
    require_shared!();
    let pit = av2::load(&pit_map()).expect("PIT map");
    assert_eq!(
        (
            pit.lanes.len(),
            pit.crosswalks.len(),
            pit.drivable_areas.len()
        ),
        (183, 11, 13)
    );
    let austin = av2::load(&austin_map()).expect("Austin map");
    assert_eq!(
        (
            austin.lanes.len(),
            austin.crosswalks.len(),
            austin.drivable_areas.len()
        ),
        (71, 6, 2)
    );
    // File order is kept (the predictor's polygon ids depend on it).
    assert_eq!(pit.crosswalks[0].id, 2356431);
}

#[test]
fn a_route_across_pittsburgh_is_found() {
    require_shared!();
    let map = av2::load(&pit_map()).expect("PIT map");
    // Pick the two vehicle lanes farthest apart that are connected by the lane graph.
    let lanes: Vec<_> = map
        .lanes
        .iter()
        .filter(|l| l.lane_type == LaneType::Vehicle)
        .collect();
    let mut best: Option<(f64, i64, i64)> = None;
    for a in &lanes {
        for b in &lanes {
            let d = a.centerline[0].distance(b.centerline[b.centerline.len() - 1]);
            if best.is_some_and(|(bd, _, _)| d <= bd) {
                continue;
            }
            if map.lane_route(a.id, b.id).is_some() {
                best = Some((d, a.id, b.id));
            }
        }
    }
    let (d, a, b) = best.expect("some connected pair");
    assert!(d > 200.0, "longest connected pair only {d:.0} m apart");
    let route = map.lane_route(a, b).expect("route");
    assert!(route.len() > 3);
    // Consecutive lanes are successors or neighbours.
    for w in route.windows(2) {
        let l = map.lane(w[0]).expect("lane");
        assert!(
            l.successors.contains(&w[1])
                || l.left_neighbor == Some(w[1])
                || l.right_neighbor == Some(w[1])
        );
    }
    let start = map.lane(a).expect("lane").centerline[0];
    let goal = *map
        .lane(b)
        .expect("lane")
        .centerline
        .last()
        .expect("points");
    let r = map
        .route_between(start + DVec2::new(0.1, 0.0), goal)
        .expect("point route");
    assert!(r.path.length() > d * 0.9);
}

#[test]
fn malformed_map_file_names_file_and_element() {
    require_shared!();
    let dir = tempfile::tempdir().expect("tmp");
    let path = dir.path().join("broken.json");
    let text = std::fs::read_to_string(austin_map()).expect("read");
    // Break one crossing edge: a NaN-like string coordinate.
    let broken = text.replacen(
        "\"edge1\": [{\"x\": ",
        "\"edge1\": [{\"x\": \"oops\", \"was\": ",
        1,
    );
    assert_ne!(broken, text, "the fixture edit must apply");
    std::fs::write(&path, broken).expect("write");
    let err = av2::load(&path).expect_err("must fail").to_string();
    assert!(
        err.contains("broken.json")
            && err.contains("pedestrian_crossings.")
            && err.contains(".edge1.0"),
        "{err}"
    );
    let missing = av2::load(&dir.path().join("nope.json"))
        .expect_err("missing")
        .to_string();
    assert!(missing.contains("nope.json"), "{missing}");
}

#[test]
fn both_scenario_parquet_files_load() {
    require_shared!();
    let [pit, austin] = scenario_files();
    let log = tracks::av2::load(&pit).expect("pit parquet");
    assert_eq!(log.tracks.len(), 103);
    assert_eq!(log.tracks[0].id, "AV");
    assert_eq!(
        log.tracks.iter().map(|t| t.states.len()).sum::<usize>(),
        10725
    );
    let log = tracks::av2::load(&austin).expect("austin parquet");
    assert_eq!(
        log.tracks.iter().map(|t| t.states.len()).sum::<usize>(),
        2434
    );
    assert!(
        log.tracks
            .iter()
            .any(|t| t.object_type == tracks::av2::ObjectType::Pedestrian)
    );
}

#[test]
fn a_non_parquet_file_is_a_clear_error() {
    require_shared!();
    let err = tracks::av2::load(&austin_map())
        .expect_err("json is not parquet")
        .to_string();
    assert!(
        err.contains("log_map_archive") && err.contains("parquet"),
        "{err}"
    );
}

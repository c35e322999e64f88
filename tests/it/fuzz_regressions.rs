//! Inputs that once crashed a reader (found by fuzzing or by hand), kept as regression tests:
//! each must now be a clean error (or a clean success), never a panic.

use std::path::Path;

use crossloop_sim::map::av2;

/// A one-lane map whose first left-boundary x is `x`.
fn lane_map(x: &str) -> String {
    format!(
        r#"{{"lane_segments":{{"1":{{"id":1,"lane_type":"VEHICLE",
        "left_lane_boundary":[{{"x":{x},"y":1}},{{"x":10,"y":1}}],
        "right_lane_boundary":[{{"x":0,"y":-1}},{{"x":10,"y":-1}}]}}}},
        "pedestrian_crossings":{{}},"drivable_areas":{{}}}}"#
    )
}

#[test]
fn huge_finite_coordinates_are_refused_not_indexed() {
    // 1e300 passed the finiteness check and panicked inside the R-tree (nearest_lane, the
    // segment index) in `run`, `map inspect` and `eval av2`.
    for x in ["1e300", "-1e300", "1.7976931348623157e308", "10000000.5"] {
        let err = av2::parse(&lane_map(x), Path::new("huge.json"))
            .err()
            .unwrap_or_else(|| panic!("{x} accepted"))
            .to_string();
        assert!(
            err.contains("lane_segments.1.left_lane_boundary.0") && err.contains("beyond"),
            "{err}"
        );
    }
    let ok = av2::parse(&lane_map("9999999.0"), Path::new("edge.json")).expect("at the limit");
    let _ = ok.nearest_lane(glam::DVec2::ZERO, None);
}

//! AV2 map JSON: parse, index, query, and build Snapshot's map vectors; errors are fine, panics
//! are not.
#![no_main]

use std::path::Path;

use crossloop_predictor::features::MapVectors;
use crossloop_sim::map::av2;
use glam::DVec2;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(map) = av2::parse(text, Path::new("fuzz.json")) else {
        return;
    };
    let (lo, hi) = map.extent();
    for p in [lo, hi, (lo + hi) * 0.5, DVec2::ZERO] {
        let _ = map.nearest_lane(p, None);
    }
    if let (Some(a), Some(b)) = (map.lanes.first(), map.lanes.last()) {
        let _ = map.route_between(a.centerline[0], b.centerline[b.centerline.len() - 1]);
    }
    let _ = MapVectors::from_map(&map);
    let _ = av2::to_json(&map);
});

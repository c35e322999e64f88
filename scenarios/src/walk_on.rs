//! A pedestrian's walk on along the sidewalk after its last waypoint (`walk_on`): the way it
//! turns, and the distance from the road's edge it keeps, drawn as a crowd member's.

use crossloop_sim::agents::sidewalk::{SidewalkWalk, draw_from_edge_m};
use crossloop_sim::map::road_edge::RoadEdges;
use glam::DVec2;
use rand::Rng;

use crate::format::{Turn, WalkOnEntry};

/// The walk on from the end of `path` (its last two points give the last leg), drawn from
/// `rng`; an error message when the path has no last leg or the map no road edge.
pub fn walk_on(
    entry: &WalkOnEntry,
    path: &[DVec2],
    edges: &RoadEdges,
    rng: &mut impl Rng,
) -> Result<SidewalkWalk, String> {
    let [.., prev, end] = path else {
        return Err("a walk on needs a path of 2+ waypoints".into());
    };
    let leg = (*end - *prev).normalize_or_zero();
    let (_, normal) = edges
        .nearest(*end)
        .ok_or("a walk on needs a map with drivable areas (a road edge to walk along)")?;
    let kerb = normal.perp();
    let offset = draw_from_edge_m(rng);
    let left = match entry.turn {
        Some(t) => t == Turn::Left,
        None => rng.random_bool(0.5),
    };
    // Along the kerb already (its last leg nearer the kerb's direction than across it): on the
    // way it went; else the way it turns.
    let toward = if kerb.dot(leg).abs() > kerb.perp_dot(leg).abs() {
        leg
    } else if left {
        leg.perp()
    } else {
        -leg.perp()
    };
    let along = if kerb.dot(toward) >= 0.0 { kerb } else { -kerb };
    Ok(SidewalkWalk::after_path(offset, along, entry.distance_m))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crossloop_sim::map::builtin;
    use rand::SeedableRng;

    #[test]
    fn a_crosser_turns_the_way_it_is_told_or_a_drawn_one_and_one_along_the_kerb_keeps_its_way() {
        // The built-in straight road runs along x, its kerbs at y = ±6.
        let map = builtin::load("builtin:straight_crosswalk").expect("map");
        let edges = RoadEdges::of(&map);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let across = [DVec2::new(140.0, -7.0), DVec2::new(140.0, 7.0)];
        let entry = |turn| WalkOnEntry {
            distance_m: 30.0,
            turn,
        };
        // Walking north (+y), left is west (−x), right east.
        let left = walk_on(&entry(Some(Turn::Left)), &across, &edges, &mut rng).expect("walk");
        let right = walk_on(&entry(Some(Turn::Right)), &across, &edges, &mut rng).expect("walk");
        let n = DVec2::Y;
        assert!(left.crossing && right.crossing);
        let mut at_end = left;
        at_end.rejoin(across[1], &edges);
        assert!(at_end.tangent(n).distance(DVec2::NEG_X) < 1e-9);
        let mut at_end = right;
        at_end.rejoin(across[1], &edges);
        assert!(at_end.tangent(n).distance(DVec2::X) < 1e-9);
        let range = crossloop_sim::agents::sidewalk::FROM_EDGE_RANGE_M;
        assert!((range.0..=range.1).contains(&left.offset_m));
        assert_eq!(left.remaining_m, 30.0);
        // Drawn: both ways over a few seeds.
        let ways: Vec<f64> = (0..16)
            .map(|_| {
                let mut w = walk_on(&entry(None), &across, &edges, &mut rng).expect("walk");
                w.rejoin(across[1], &edges);
                w.tangent(n).x
            })
            .collect();
        assert!(ways.iter().any(|x| *x > 0.5) && ways.iter().any(|x| *x < -0.5));
        // A last leg along the kerb (east) walks on east, whatever it was told.
        let along = [DVec2::new(120.0, 8.0), DVec2::new(130.0, 8.0)];
        let mut w = walk_on(&entry(Some(Turn::Left)), &along, &edges, &mut rng).expect("walk");
        w.rejoin(along[1], &edges);
        assert!(w.tangent(n).distance(DVec2::X) < 1e-9);
        // No last leg: an error.
        assert!(walk_on(&entry(None), &along[..1], &edges, &mut rng).is_err());
    }
}

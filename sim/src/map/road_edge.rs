//! The road's edge: the outline of the union of the drivable areas (an edge two areas share lies
//! inside the road, not on its edge), and the signed distance of a point to it.

use glam::DVec2;

use super::spatial::{MapSegment, SegmentIndex, SegmentKind};
use super::{RoadMap, polygon_contains};

/// How far beyond an area's edge (m) the road is looked for to tell a shared edge from the
/// road's edge.
const PROBE_M: f64 = 0.05;

/// How near a lane's end an edge runs to count as the road's cut end at the map's border (m).
const LANE_END_M: f64 = 0.3;

/// The road edge of a map, indexed for distance queries.
#[derive(Clone, Debug, bevy_ecs::resource::Resource)]
pub struct RoadEdges {
    edges: SegmentIndex,
    /// Per edge (a segment's `owner`), whether it is where the map cuts the road off (a lane
    /// ends on it) rather than a kerb.
    cut: Vec<bool>,
    /// Whether any edge is a cut end.
    any_cut: bool,
    /// Per edge, its unit normal off the road.
    normals: Vec<DVec2>,
    /// Each drivable area's boundary with its bounding box.
    areas: Vec<(Vec<DVec2>, DVec2, DVec2)>,
}

/// Twice the signed area of a ring (positive when counter-clockwise).
fn twice_area(ring: &[DVec2]) -> f64 {
    (0..ring.len())
        .map(|i| ring[i].perp_dot(ring[(i + 1) % ring.len()]))
        .sum()
}

impl RoadEdges {
    /// The edges of `map`'s drivable areas that no other area continues beyond.
    pub fn of(map: &RoadMap) -> Self {
        let areas: Vec<(Vec<DVec2>, DVec2, DVec2)> = map
            .drivable_areas
            .iter()
            .map(|a| {
                let lo = a.boundary.iter().fold(DVec2::INFINITY, |m, p| m.min(*p));
                let hi = a
                    .boundary
                    .iter()
                    .fold(DVec2::NEG_INFINITY, |m, p| m.max(*p));
                (a.boundary.clone(), lo, hi)
            })
            .collect();
        let lane_ends: Vec<DVec2> = map
            .lanes
            .iter()
            .flat_map(|l| [l.centerline.first(), l.centerline.last()])
            .flatten()
            .copied()
            .collect();
        let mut edges = Vec::new();
        let mut cut = Vec::new();
        let mut normals = Vec::new();
        for (ring, _, _) in &areas {
            let outward = if twice_area(ring) >= 0.0 { 1.0 } else { -1.0 };
            for i in 0..ring.len() {
                let (a, b) = (ring[i], ring[(i + 1) % ring.len()]);
                let d = b - a;
                let len = d.length();
                if len < 1e-9 {
                    continue;
                }
                let normal = DVec2::new(d.y, -d.x) / len * outward;
                let probe = 0.5 * (a + b) + normal * PROBE_M;
                if !inside(&areas, probe) {
                    normals.push(normal);
                    cut.push(
                        lane_ends.iter().any(|e| {
                            crate::geometry::point_segment_distance(*e, a, b) < LANE_END_M
                        }),
                    );
                    edges.push(MapSegment {
                        a,
                        b,
                        kind: SegmentKind::DrivableArea,
                        owner: edges.len(),
                    });
                }
            }
        }
        Self {
            edges: SegmentIndex::from_segments(edges),
            any_cut: cut.iter().any(|c| *c),
            cut,
            normals,
            areas,
        }
    }

    /// The nearest point within `r` of `p` where the map cuts the road off (an edge a lane ends
    /// on, not a kerb), if any.
    pub fn road_end_within(&self, p: DVec2, r: f64) -> Option<DVec2> {
        if !self.any_cut {
            return None;
        }
        self.edges
            .within(p, r)
            .filter(|s| self.cut.get(s.owner).copied().unwrap_or(false))
            .map(|s| (s.distance(p), s))
            .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.owner.cmp(&b.1.owner)))
            .map(|(_, s)| crate::geometry::closest_on_segment(p, s.a, s.b))
    }

    /// The point of the road's edge nearest to `p` and the unit normal there that points off
    /// the road; `None` on a map without drivable areas.
    pub fn nearest(&self, p: DVec2) -> Option<(DVec2, DVec2)> {
        let s = self.edges.nearest(p)?;
        let q = crate::geometry::closest_on_segment(p, s.a, s.b);
        let outward = self.normals.get(s.owner).copied().unwrap_or(DVec2::ZERO);
        let away = p - q;
        // Off the road is the side of the nearest edge its normal points to (round a corner's
        // vertex too: a convex corner's nearest point is seen from outside the road, a reflex
        // one's from inside).
        let normal = if away.length() > 1e-6 {
            let d = away.normalize();
            if d.dot(outward) >= 0.0 { d } else { -d }
        } else {
            outward
        };
        Some((q, normal))
    }

    /// Signed distance (m) from `p` to the road's edge: positive on the carriageway (inside a
    /// drivable area), negative off it; `None` on a map without drivable areas.
    pub fn signed_distance(&self, p: DVec2) -> Option<f64> {
        let d = self.edges.nearest(p)?.distance(p);
        Some(if inside(&self.areas, p) { d } else { -d })
    }
}

/// Whether `p` lies in one of the areas (bounding boxes first).
fn inside(areas: &[(Vec<DVec2>, DVec2, DVec2)], p: DVec2) -> bool {
    areas
        .iter()
        .any(|(ring, lo, hi)| p.cmpge(*lo).all() && p.cmple(*hi).all() && polygon_contains(ring, p))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::DrivableArea;

    fn square(id: i64, x0: f64, x1: f64, clockwise: bool) -> DrivableArea {
        let mut boundary = vec![
            DVec2::new(x0, 0.0),
            DVec2::new(x1, 0.0),
            DVec2::new(x1, 10.0),
            DVec2::new(x0, 10.0),
        ];
        if clockwise {
            boundary.reverse();
        }
        DrivableArea { id, boundary }
    }

    #[test]
    fn the_shared_edge_of_two_areas_is_not_the_road_edge() {
        // Two 10 × 10 m areas side by side (one wound each way) share the edge x = 10.
        let map = RoadMap::new(
            "test".into(),
            Vec::new(),
            Vec::new(),
            vec![square(1, 0.0, 10.0, false), square(2, 10.0, 20.0, true)],
        );
        let e = RoadEdges::of(&map);
        let at = |x: f64, y: f64| e.signed_distance(DVec2::new(x, y)).expect("areas");
        // Beside the shared edge, 5 m from the road's top and bottom edges.
        assert!((at(10.5, 5.0) - 5.0).abs() < 1e-9, "{}", at(10.5, 5.0));
        assert!((at(2.0, 5.0) - 2.0).abs() < 1e-9);
        // Off the road: 3 m beyond its left edge, 1 m below it.
        assert!((at(-3.0, 5.0) + 3.0).abs() < 1e-9);
        assert!((at(15.0, -1.0) + 1.0).abs() < 1e-9);
        // The nearest edge point and the normal off the road, from either side.
        let (q, n) = e.nearest(DVec2::new(-3.0, 5.0)).expect("areas");
        assert!(q.distance(DVec2::new(0.0, 5.0)) < 1e-9 && n.distance(DVec2::NEG_X) < 1e-9);
        let (q, n) = e.nearest(DVec2::new(12.0, 9.0)).expect("areas");
        assert!(q.distance(DVec2::new(12.0, 10.0)) < 1e-9 && n.distance(DVec2::Y) < 1e-9);
        let (_, n) = e.nearest(DVec2::new(20.0, 4.0)).expect("areas");
        assert!(n.distance(DVec2::X) < 1e-9, "{n}");
        let none = RoadMap::new("empty".into(), Vec::new(), Vec::new(), Vec::new());
        assert!(RoadEdges::of(&none).signed_distance(DVec2::ZERO).is_none());
    }
}

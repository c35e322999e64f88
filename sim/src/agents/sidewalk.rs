//! Pedestrians that choose their own way along the sidewalks: a walker that follows the road's
//! edge at its own distance from it — along straight kerbs, around corners and bends — for the
//! distance it means to walk, on any map with drivable areas (built-in or AV2).

use glam::DVec2;

use crate::map::road_edge::RoadEdges;

/// How far ahead along the sidewalk the point a walker heads for lies (m): a couple of strides,
/// so that it rounds a corner on a curve rather than turning on the spot.
pub const LOOKAHEAD_M: f64 = 2.0;
/// Mean distance from the road's edge of the AV2 pedestrians off the road (every step of both
/// shared logs pooled, `realism --scenarios` histograms in 1 m bins; m, docs/realism.md).
pub const FROM_EDGE_M: f64 = 2.4;
/// Its standard deviation (m).
pub const FROM_EDGE_SD_M: f64 = 1.3;
/// The nearest and farthest a walker keeps from the edge (m).
pub const FROM_EDGE_RANGE_M: (f64, f64) = (0.5, 6.0);

/// Steps of the march along the walking line to the point ahead (a corner is rounded, an inner
/// corner turned, within one lookahead).
const MARCH_STEPS: usize = 4;

/// A pedestrian walking along the sidewalk.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SidewalkWalk {
    /// Its distance from the road's edge (m).
    pub offset_m: f64,
    /// +1: it walks with the road on its left; −1: on its right.
    pub side: f64,
    /// Distance still to walk (m); it stands once it has walked it.
    pub remaining_m: f64,
    /// Where it was when it last looked ahead.
    last: Option<DVec2>,
}

impl SidewalkWalk {
    /// A walk of `distance_m`, `offset_m` off the edge, with the road on its left (`side` +1) or
    /// right (−1).
    pub fn new(offset_m: f64, side: f64, distance_m: f64) -> Self {
        Self {
            offset_m,
            side: side.signum(),
            remaining_m: distance_m,
            last: None,
        }
    }

    /// The direction along the edge a walker on this walk takes where the edge's normal off the
    /// road is `n`.
    pub fn tangent(&self, n: DVec2) -> DVec2 {
        n.perp() * self.side
    }

    /// The point a walker at `p` heads for: [`LOOKAHEAD_M`] ahead of it along its line (its
    /// distance from the edge), marched in steps so that corners are rounded; `None` once it has
    /// walked its distance, or on a map without a road edge.
    pub fn goal(&mut self, p: DVec2, edges: &RoadEdges) -> Option<DVec2> {
        if let Some(last) = self.last {
            self.remaining_m -= p.distance(last);
        }
        self.last = Some(p);
        if self.remaining_m <= 0.0 {
            return None;
        }
        let (q0, n0) = edges.nearest(p)?;
        let mut x = p;
        for _ in 0..MARCH_STEPS {
            let (q, n) = edges.nearest(x)?;
            x = q + n * self.offset_m + self.tangent(n) * (LOOKAHEAD_M / MARCH_STEPS as f64);
        }
        let (q, n) = edges.nearest(x)?;
        // Back onto its line where it has drifted off it (heading for a point ahead alone, it
        // would cut every corner ever more).
        let drift = self.offset_m - (p - q0).dot(n0);
        Some(q + n * self.offset_m + n0 * drift)
    }

    /// Where a walker starts near `p`: the point `offset_m` off the nearest road edge, with the
    /// edge's normal off the road there; `None` on a map without a road edge.
    pub fn start_near(p: DVec2, offset_m: f64, edges: &RoadEdges) -> Option<(DVec2, DVec2)> {
        let (q, n) = edges.nearest(p)?;
        Some((q + n * offset_m, n))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::{DrivableArea, RoadMap};

    /// An L-shaped road: a 10 m wide street along x (y in 0…10) from x = −50 to 10, and one
    /// along y (x in 0…10) from y = 0 up to 60; its outer corner at (10, 0).
    fn corner() -> RoadEdges {
        let boundary = [
            (-50.0, 0.0),
            (10.0, 0.0),
            (10.0, 60.0),
            (0.0, 60.0),
            (0.0, 10.0),
            (-50.0, 10.0),
        ]
        .map(|(x, y)| DVec2::new(x, y))
        .to_vec();
        RoadEdges::of(&RoadMap::new(
            "corner".into(),
            Vec::new(),
            Vec::new(),
            vec![DrivableArea { id: 1, boundary }],
        ))
    }

    #[test]
    fn a_walker_follows_the_kerb_round_the_corner_at_its_distance_and_stops_after_its_walk() {
        let edges = corner();
        let (start, n) =
            SidewalkWalk::start_near(DVec2::new(-30.0, -1.0), 2.5, &edges).expect("road edge");
        assert!(start.distance(DVec2::new(-30.0, -2.5)) < 1e-9);
        // East along the street, the road on its left.
        let mut walk = SidewalkWalk::new(2.5, 1.0, 80.0);
        assert!(walk.tangent(n).distance(DVec2::X) < 1e-9);
        // Walk at 1.4 m/s toward each goal, 10 Hz.
        let mut p = start;
        let mut path = vec![p];
        while let Some(goal) = walk.goal(p, &edges) {
            p += (goal - p).normalize() * 0.14;
            path.push(p);
            assert!(path.len() < 1000, "never stops");
        }
        // It walked its 80 m (to within a step), kept 2.5 m off the road all the way (within
        // 0.35 m: heading for a point ahead it cuts the corner a little, as people do), and went
        // round onto the other street.
        let walked: f64 = path.windows(2).map(|w| w[0].distance(w[1])).sum();
        assert!((walked - 80.0).abs() < 0.3, "{walked}");
        for q in &path {
            let d = -edges.signed_distance(*q).expect("road");
            assert!((d - 2.5).abs() < 0.35, "{q}: {d} m off the road");
        }
        let end = path[path.len() - 1];
        assert!((end.x - 12.5).abs() < 0.2 && end.y > 20.0, "{end}");
        // Turning the corner it curves: no step turns it by more than 10°.
        for w in path.windows(3) {
            let turn = (w[1] - w[0]).angle_to(w[2] - w[1]).abs();
            assert!(turn < 10f64.to_radians(), "{w:?}");
        }
    }

    #[test]
    fn a_walker_turns_an_inner_corner_instead_of_stopping_in_it() {
        let edges = corner();
        // West of the upright street, north of the other: walking east, the road on its right,
        // into the corner where the two kerbs meet at (0, 10); it turns north along x = −2.5.
        let mut walk = SidewalkWalk::new(2.5, -1.0, 40.0);
        let mut p = DVec2::new(-30.0, 12.5);
        let mut steps = 0;
        while let Some(goal) = walk.goal(p, &edges) {
            p += (goal - p).normalize_or_zero() * 0.14;
            steps += 1;
            assert!(steps < 1000, "stuck at {p}");
        }
        assert!((p.x + 2.5).abs() < 0.3 && p.y > 20.0, "{p}");
    }

    #[test]
    fn without_a_road_edge_there_is_no_sidewalk() {
        let none = RoadEdges::of(&RoadMap::new("empty".into(), vec![], vec![], vec![]));
        assert!(SidewalkWalk::start_near(DVec2::ZERO, 2.5, &none).is_none());
        assert!(
            SidewalkWalk::new(2.5, 1.0, 10.0)
                .goal(DVec2::ZERO, &none)
                .is_none()
        );
    }
}

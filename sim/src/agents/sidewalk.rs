//! Pedestrians that choose their own way along the sidewalks: a walker that follows the road's
//! edge at its own distance from it — along straight kerbs, around corners and bends — for the
//! distance it means to walk, crosses at the crosswalks it chooses, and leaves where the map cuts
//! the road off, on any map with drivable areas (built-in or AV2).

use glam::DVec2;

use crate::map::Crosswalk;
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

/// A walker's own distance from the road's edge, drawn from `rng`: normal, [`FROM_EDGE_M`] ±
/// [`FROM_EDGE_SD_M`], kept in [`FROM_EDGE_RANGE_M`] (m).
pub fn draw_from_edge_m(rng: &mut impl rand::Rng) -> f64 {
    use rand_distr::Distribution;
    rand_distr::Normal::new(FROM_EDGE_M, FROM_EDGE_SD_M)
        .map_or(FROM_EDGE_M, |d| d.sample(rng))
        .clamp(FROM_EDGE_RANGE_M.0, FROM_EDGE_RANGE_M.1)
}

/// Share of its drift off its line a walker takes back within one lookahead: people wander
/// across a sidewalk and drift back over several strides (the logs' course deviates from the
/// kerb's direction by ≈ 10° for seconds at a time, docs/realism.md), not at once.
pub const DRIFT_CORRECTION: f64 = 0.35;

/// Steps of the march along the walking line to the point ahead (a corner is rounded, an inner
/// corner turned, within one lookahead).
const MARCH_STEPS: usize = 4;

/// How near (beyond its distance from the edge) a walker comes to a crosswalk's end before it
/// decides whether to cross there (m).
const CROSSING_REACH_M: f64 = 1.0;

/// What a sidewalk walker reads of the map: the road's edge and the crosswalks.
#[derive(Clone, Copy)]
pub struct Sidewalks<'a> {
    /// The road's edge.
    pub edges: &'a RoadEdges,
    /// The crosswalks.
    pub crosswalks: &'a [Crosswalk],
}

/// Where a sidewalk walker goes next.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Ahead {
    /// Toward this point.
    To(DVec2),
    /// Nowhere: it has walked its distance and stands.
    Done,
    /// Out of the world: its way reaches the map's border.
    Leaves,
}

/// A pedestrian walking along the sidewalk, and across at the crosswalks it chooses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SidewalkWalk {
    /// Its distance from the road's edge (m).
    pub offset_m: f64,
    /// +1: it walks with the road on its left; −1: on its right.
    pub side: f64,
    /// Distance still to walk (m); it stands once it has walked it.
    pub remaining_m: f64,
    /// Chance that it crosses at a crosswalk it comes to.
    pub cross_share: f64,
    /// The smallest gap it accepts at the kerb before it crosses (s).
    pub min_gap_s: f64,
    /// Whether it is on its way across (the crossing's way, not the sidewalk's).
    pub crossing: bool,
    /// The way it walked the sidewalk before its crossing.
    along: DVec2,
    /// The crosswalk it last came to (it decides once per crosswalk).
    decided: Option<usize>,
    /// Its own stream of draws (SplitMix64 state).
    draws: u64,
    /// Where it was when it last looked ahead.
    last: Option<DVec2>,
}

impl SidewalkWalk {
    /// A walk of `distance_m`, `offset_m` off the edge, with the road on its left (`side` +1) or
    /// right (−1); it crosses nowhere.
    pub fn new(offset_m: f64, side: f64, distance_m: f64) -> Self {
        Self {
            offset_m,
            side: side.signum(),
            remaining_m: distance_m,
            cross_share: 0.0,
            min_gap_s: 0.0,
            crossing: false,
            along: DVec2::ZERO,
            decided: None,
            draws: 0,
            last: None,
        }
    }

    /// A walk of `distance_m` along the sidewalk, `offset_m` off the edge, that begins where a
    /// pedestrian's own path (its waypoints) ends, walking the way `along` there; it crosses
    /// nowhere.
    pub fn after_path(offset_m: f64, along: DVec2, distance_m: f64) -> Self {
        Self {
            crossing: true,
            along,
            ..Self::new(offset_m, 1.0, distance_m)
        }
    }

    /// The same walk crossing at a crosswalk it comes to with chance `share`, accepting gaps of
    /// `min_gap_s` or more, its choices drawn from a stream seeded with `seed`.
    pub fn crossing_at_crosswalks(self, share: f64, min_gap_s: f64, seed: u64) -> Self {
        Self {
            cross_share: share,
            min_gap_s,
            draws: seed,
            ..self
        }
    }

    /// The next draw of its stream, uniform in [0, 1).
    fn draw(&mut self) -> f64 {
        self.draws = self.draws.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.draws;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }

    /// The way across a crosswalk whose near end a walker at `p` has come to, if it chooses to
    /// cross there: its near kerb (where it waits for a gap), its far kerb, and its line on the
    /// far sidewalk. It decides once per crosswalk it comes to.
    pub fn crossing_from(&mut self, p: DVec2, map: Sidewalks) -> Option<[DVec2; 3]> {
        if self.crossing || self.cross_share <= 0.0 {
            return None;
        }
        let (i, near, far) = map.crosswalks.iter().enumerate().find_map(|(i, c)| {
            let [a, b] = c.centerline();
            let (near, far) = if a.distance(p) <= b.distance(p) {
                (a, b)
            } else {
                (b, a)
            };
            (Some(i) != self.decided && near.distance(p) < self.offset_m + CROSSING_REACH_M)
                .then_some((i, near, far))
        })?;
        self.decided = Some(i);
        if self.draw() >= self.cross_share {
            return None;
        }
        let (_, n) = map.edges.nearest(p)?;
        self.along = self.tangent(n);
        let (_, n_far) = map
            .edges
            .nearest(far + (far - near).normalize_or_zero() * 0.5)?;
        self.crossing = true;
        Some([near, far, far + n_far * self.offset_m])
    }

    /// Back on the sidewalk at `p` after its crossing, walking on the way it went.
    pub fn rejoin(&mut self, p: DVec2, edges: &RoadEdges) {
        self.crossing = false;
        if let Some((_, n)) = edges.nearest(p)
            && self.tangent(n).dot(self.along) < 0.0
        {
            self.side = -self.side;
        }
    }

    /// The direction along the edge a walker on this walk takes where the edge's normal off the
    /// road is `n`.
    pub fn tangent(&self, n: DVec2) -> DVec2 {
        n.perp() * self.side
    }

    /// Where a walker at `p` goes next: [`LOOKAHEAD_M`] ahead of it along its line (its
    /// distance from the edge), marched in steps so that corners are rounded; it stands once it
    /// has walked its distance (or on a map without a road edge) and leaves where its line
    /// reaches the map's border (the road cut off there, not a kerb to walk round).
    pub fn goal(&mut self, p: DVec2, edges: &RoadEdges) -> Ahead {
        if let Some(last) = self.last {
            self.remaining_m -= p.distance(last);
        }
        self.last = Some(p);
        if self.remaining_m <= 0.0 {
            return Ahead::Done;
        }
        let Some((q0, n0)) = edges.nearest(p) else {
            return Ahead::Done;
        };
        let reach = self.offset_m.min(FROM_EDGE_RANGE_M.1) + LOOKAHEAD_M;
        if let Some(end) = edges.road_end_within(p, reach)
            && (end - p).dot(self.tangent(n0)) > 0.0
        {
            return Ahead::Leaves;
        }
        // The march's first step starts from p, whose nearest edge point is known.
        let step = LOOKAHEAD_M / MARCH_STEPS as f64;
        let mut x = q0 + n0 * self.offset_m + self.tangent(n0) * step;
        for _ in 1..MARCH_STEPS {
            let Some((q, n)) = edges.nearest(x) else {
                return Ahead::Done;
            };
            x = q + n * self.offset_m + self.tangent(n) * step;
        }
        let Some((q, n)) = edges.nearest(x) else {
            return Ahead::Done;
        };
        // Back toward its line where it has drifted off it (heading for a point ahead alone, it
        // would cut every corner ever more), a share at a time.
        let drift = self.offset_m - (p - q0).dot(n0);
        Ahead::To(q + n * self.offset_m + n0 * (drift * DRIFT_CORRECTION))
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
        while let Ahead::To(goal) = walk.goal(p, &edges) {
            p += (goal - p).normalize() * 0.14;
            path.push(p);
            assert!(path.len() < 1000, "never stops");
        }
        // It walked its 80 m (to within a step), kept 2.5 m off the road all the way (within
        // 0.45 m: heading for a point ahead and taking its drift back a share at a time it cuts
        // the corner a little, as people do), and went
        // round onto the other street.
        let walked: f64 = path.windows(2).map(|w| w[0].distance(w[1])).sum();
        assert!((walked - 80.0).abs() < 0.3, "{walked}");
        for q in &path {
            let d = -edges.signed_distance(*q).expect("road");
            assert!((d - 2.5).abs() < 0.45, "{q}: {d} m off the road");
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
        while let Ahead::To(goal) = walk.goal(p, &edges) {
            p += (goal - p).normalize_or_zero() * 0.14;
            steps += 1;
            assert!(steps < 1000, "stuck at {p}");
        }
        assert!((p.x + 2.5).abs() < 0.3 && p.y > 20.0, "{p}");
    }

    #[test]
    fn a_walker_crosses_at_a_crosswalk_it_chooses_once_and_leaves_at_the_maps_border() {
        let map = crate::map::builtin::load("builtin:straight_crosswalk").expect("map");
        let edges = RoadEdges::of(&map);
        let sidewalks = Sidewalks {
            edges: &edges,
            crosswalks: &map.crosswalks,
        };
        // South of the road (y = −6), 2 m off it, walking east toward the crosswalk at x = 100.
        let mut walk = SidewalkWalk::new(2.0, 1.0, 500.0).crossing_at_crosswalks(1.0, 6.0, 7);
        assert_eq!(walk.crossing_from(DVec2::new(90.0, -8.0), sidewalks), None);
        let [kerb, far, line] = walk
            .crossing_from(DVec2::new(99.0, -8.0), sidewalks)
            .expect("crosses");
        assert!(kerb.distance(DVec2::new(100.0, -6.0)) < 1e-9, "{kerb}");
        assert!(far.distance(DVec2::new(100.0, 6.0)) < 1e-9, "{far}");
        assert!(line.distance(DVec2::new(100.0, 8.0)) < 1e-9, "{line}");
        assert!(
            walk.crossing
                && walk
                    .crossing_from(DVec2::new(99.0, -8.0), sidewalks)
                    .is_none()
        );
        // On the far side it walks on east: the road now on its right.
        walk.rejoin(line, &edges);
        assert!(!walk.crossing);
        assert!(walk.tangent(DVec2::Y).distance(DVec2::X) < 1e-12);
        // It decided at that crosswalk: no second crossing back from its far end.
        assert!(
            walk.crossing_from(DVec2::new(101.0, 8.0), sidewalks)
                .is_none()
        );
        // One that never crosses walks by.
        let mut by = SidewalkWalk::new(2.0, 1.0, 500.0).crossing_at_crosswalks(0.0, 6.0, 7);
        assert!(
            by.crossing_from(DVec2::new(99.0, -8.0), sidewalks)
                .is_none()
        );
        // The road is cut off at x = 0 and 200: walking there it leaves, along the kerb it walks.
        assert!(edges.road_end_within(DVec2::new(201.0, 0.0), 1.5).is_some());
        assert!(
            edges
                .road_end_within(DVec2::new(150.0, -8.0), 5.0)
                .is_none()
        );
        let mut out = SidewalkWalk::new(2.0, 1.0, 500.0);
        assert_eq!(out.goal(DVec2::new(199.0, -8.0), &edges), Ahead::Leaves);
        assert!(matches!(
            out.goal(DVec2::new(150.0, -8.0), &edges),
            Ahead::To(_)
        ));
        // Walking away from the border near it, it walks on.
        let mut inward = SidewalkWalk::new(2.0, -1.0, 500.0);
        assert!(matches!(
            inward.goal(DVec2::new(199.0, -8.0), &edges),
            Ahead::To(_)
        ));
    }

    #[test]
    fn without_a_road_edge_there_is_no_sidewalk() {
        let none = RoadEdges::of(&RoadMap::new("empty".into(), vec![], vec![], vec![]));
        assert!(SidewalkWalk::start_near(DVec2::ZERO, 2.5, &none).is_none());
        assert!(SidewalkWalk::new(2.5, 1.0, 10.0).goal(DVec2::ZERO, &none) == Ahead::Done);
    }
}

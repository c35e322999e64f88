//! Spatial index of map segments (R-tree), for "segments near a point" queries.

use glam::DVec2;
use rstar::{AABB, PointDistance, RTree, RTreeObject};

use super::{Crosswalk, DrivableArea, Lane};
use crate::geometry::point_segment_distance;

/// What a map segment belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SegmentKind {
    /// A piece of a lane centre line.
    Centerline,
    /// A piece of a lane boundary.
    LaneBoundary,
    /// An edge of a crossing polygon.
    Crosswalk,
    /// An edge of a drivable-area boundary.
    DrivableArea,
}

/// One indexed segment; `owner` is the index of the lane, crossing or area in the map's lists.
#[derive(Clone, Copy, Debug)]
pub struct MapSegment {
    /// Start (world frame, m).
    pub a: DVec2,
    /// End (world frame, m).
    pub b: DVec2,
    /// Kind of element.
    pub kind: SegmentKind,
    /// Index of the owning element.
    pub owner: usize,
}

impl MapSegment {
    /// Distance from `p` to this segment (m).
    pub fn distance(&self, p: DVec2) -> f64 {
        point_segment_distance(p, self.a, self.b)
    }
}

impl RTreeObject for MapSegment {
    type Envelope = AABB<[f64; 2]>;

    fn envelope(&self) -> Self::Envelope {
        AABB::from_corners([self.a.x, self.a.y], [self.b.x, self.b.y])
    }
}

impl PointDistance for MapSegment {
    fn distance_2(&self, point: &[f64; 2]) -> f64 {
        let p = DVec2::new(point[0], point[1]);
        let ab = self.b - self.a;
        let len2 = ab.length_squared();
        let t = if len2 > 0.0 {
            ((p - self.a).dot(ab) / len2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        (self.a + ab * t).distance_squared(p)
    }

    /// The segment's bounding box first: most leaves a nearest search visits are farther.
    fn distance_2_if_less_or_equal(&self, point: &[f64; 2], max_distance_2: f64) -> Option<f64> {
        let (lo, hi) = (self.a.min(self.b), self.a.max(self.b));
        let p = DVec2::new(point[0], point[1]);
        if p.clamp(lo, hi).distance_squared(p) > max_distance_2 {
            return None;
        }
        let d = self.distance_2(point);
        (d <= max_distance_2).then_some(d)
    }
}

/// At most this many segments are searched one by one (for the nearest, for those within a
/// radius): below it a scan beats the tree's search (measured with `crossloop bench tick
/// --own-way`, whose built-in map's road edge has 4 segments: 14.1 → 10.9 ms per tick).
const SCAN_MAX: usize = 32;

/// R-tree over every map segment.
#[derive(Clone, Debug)]
pub struct SegmentIndex {
    tree: RTree<MapSegment>,
    /// The segments themselves when there are at most [`SCAN_MAX`] of them.
    few: Option<Vec<MapSegment>>,
}

impl SegmentIndex {
    /// Indexes lanes (centre lines and boundaries), crossing edges and drivable-area edges.
    pub fn build(lanes: &[Lane], crosswalks: &[Crosswalk], areas: &[DrivableArea]) -> Self {
        let mut segs = Vec::new();
        let mut push_line = |pts: &[DVec2], kind, owner, closed: bool| {
            for w in pts.windows(2) {
                segs.push(MapSegment {
                    a: w[0],
                    b: w[1],
                    kind,
                    owner,
                });
            }
            if closed && pts.len() > 2 {
                segs.push(MapSegment {
                    a: pts[pts.len() - 1],
                    b: pts[0],
                    kind,
                    owner,
                });
            }
        };
        for (i, l) in lanes.iter().enumerate() {
            push_line(&l.centerline, SegmentKind::Centerline, i, false);
            push_line(&l.left_boundary, SegmentKind::LaneBoundary, i, false);
            push_line(&l.right_boundary, SegmentKind::LaneBoundary, i, false);
        }
        for (i, c) in crosswalks.iter().enumerate() {
            push_line(&c.polygon(), SegmentKind::Crosswalk, i, true);
        }
        for (i, d) in areas.iter().enumerate() {
            push_line(&d.boundary, SegmentKind::DrivableArea, i, true);
        }
        Self::from_segments(segs)
    }

    /// Indexes the given segments.
    pub fn from_segments(segments: Vec<MapSegment>) -> Self {
        Self {
            few: (segments.len() <= SCAN_MAX).then(|| segments.clone()),
            tree: RTree::bulk_load(segments),
        }
    }

    /// Every segment within `radius` metres of `p`.
    pub fn within(&self, p: DVec2, radius: f64) -> impl Iterator<Item = &MapSegment> {
        let (q, r2) = ([p.x, p.y], radius * radius);
        let (few, tree) = match &self.few {
            Some(few) => (
                Some(few.iter().filter(move |s| s.distance_2(&q) <= r2)),
                None,
            ),
            None => (None, Some(self.tree.locate_within_distance(q, r2))),
        };
        few.into_iter().flatten().chain(tree.into_iter().flatten())
    }

    /// The segment nearest to `p` (a pruned search: cheaper than the first of [`Self::nearest_iter`]).
    pub fn nearest(&self, p: DVec2) -> Option<&MapSegment> {
        match &self.few {
            Some(few) => few
                .iter()
                .map(|s| (s.distance_2(&[p.x, p.y]), s))
                .min_by(|a, b| a.0.total_cmp(&b.0))
                .map(|(_, s)| s),
            None => self.tree.nearest_neighbor(&[p.x, p.y]),
        }
    }

    /// Segments in increasing distance from `p`.
    pub fn nearest_iter(&self, p: DVec2) -> impl Iterator<Item = &MapSegment> {
        self.tree.nearest_neighbor_iter(&[p.x, p.y])
    }

    /// Number of indexed segments.
    pub fn len(&self) -> usize {
        self.tree.size()
    }

    /// Whether the index is empty.
    pub fn is_empty(&self) -> bool {
        self.tree.size() == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn squared_distances_match_the_distance_and_the_box_test_never_drops_a_nearer_segment() {
        let s = MapSegment {
            a: DVec2::new(0.0, 0.0),
            b: DVec2::new(4.0, 3.0),
            kind: SegmentKind::DrivableArea,
            owner: 0,
        };
        for p in [[-1.0, 2.0], [2.0, 1.5], [5.0, 5.0], [0.0, -3.0], [4.0, 0.0]] {
            let d = s.distance(DVec2::new(p[0], p[1]));
            assert!((s.distance_2(&p) - d * d).abs() < 1e-12, "{p:?}");
            for max in [0.0, d * d * 0.99, d * d, d * d * 1.01, 100.0] {
                let got = s.distance_2_if_less_or_equal(&p, max);
                assert_eq!(got.is_some(), s.distance_2(&p) <= max, "{p:?} {max}");
            }
        }
        // A point's segment in an index is the nearest one.
        let index = SegmentIndex::from_segments(vec![
            s,
            MapSegment {
                a: DVec2::new(10.0, 0.0),
                b: DVec2::new(10.0, 5.0),
                kind: SegmentKind::DrivableArea,
                owner: 1,
            },
        ]);
        assert_eq!(
            index.nearest(DVec2::new(8.0, 1.0)).map(|s| s.owner),
            Some(1)
        );
        assert_eq!(
            index.nearest(DVec2::new(1.0, 2.0)).map(|s| s.owner),
            Some(0)
        );
    }

    #[test]
    fn a_scan_of_few_segments_and_the_tree_find_the_same_nearest_and_the_same_within_a_radius() {
        // Segments of a fan of zigzags: SCAN_MAX of them scanned, one more searched in the tree.
        let segs: Vec<MapSegment> = (0..=SCAN_MAX)
            .map(|i| {
                let x = i as f64 * 3.0;
                MapSegment {
                    a: DVec2::new(x, (i % 3) as f64),
                    b: DVec2::new(x + 2.5, 4.0 - (i % 5) as f64),
                    kind: SegmentKind::DrivableArea,
                    owner: i,
                }
            })
            .collect();
        let scanned = SegmentIndex::from_segments(segs[..SCAN_MAX].to_vec());
        let tree = SegmentIndex::from_segments(segs.clone());
        assert!(scanned.few.is_some() && tree.few.is_none());
        let tree_of_few = SegmentIndex {
            few: None,
            ..scanned.clone()
        };
        for k in 0..400 {
            let p = DVec2::new((k % 40) as f64 * 2.7 - 5.0, (k / 40) as f64 * 1.3 - 4.0);
            let d = |i: &SegmentIndex| i.nearest(p).map(|s| s.distance(p)).expect("segments");
            assert!((d(&scanned) - d(&tree_of_few)).abs() < 1e-12, "{p}");
            let all = segs
                .iter()
                .map(|s| s.distance(p))
                .fold(f64::INFINITY, f64::min);
            assert!((d(&tree) - all).abs() < 1e-12, "{p}");
            let near = |i: &SegmentIndex| {
                let mut v: Vec<usize> = i.within(p, 2.0).map(|s| s.owner).collect();
                v.sort_unstable();
                v
            };
            assert_eq!(near(&scanned), near(&tree_of_few), "{p}");
        }
    }
}

//! The 100 × 6 map matrix.
//!
//! Polygons: drivable areas (`area_boundary`, type −0.9), then crossings (type 0.3, built as
//! [edge1₀, edge1₁, edge2₁, edge2₀]), in file order. Each is made valid (an invalid polygon is
//! repaired with `geo`'s `MakeValid`; a repair that yields several polygons is dropped, as the
//! official code drops shapely's MultiPolygon) and oriented counter-clockwise; drivable areas are
//! simplified (Douglas–Peucker, 0.1 m, with GEOS's topology-preserving rules for rings: at least
//! 4 points, ring endpoint removable); then every edge longer than 5 m is split evenly into
//! ⌈len/5⌉ pieces, consecutive duplicates removed and the ring closed. For the closed ring
//! [p0 … pn−1, p0] the vectors are starts = ring, ends = ring rolled by one, so each polygon also
//! yields the zero-length vector p0→p0 (the weights were trained with it). Row = [type, id, x1, y1,
//! x2, y2] with ids 1..K normalised to 2·id/K − 1. Per sample, rows are stably sorted by the
//! official point-to-segment distance from p_T (t = BA·BC / (BC·BC + 1e-5), clamped), the 100
//! closest kept and rotated into the agent frame; zero rows pad. No radius cut.
//!
//! The polygon work is done once per map in the world frame (rigid transforms commute with it);
//! per sample an R-tree gives the nearest vectors.

use crossloop_sim::geometry::point_segment_distance;
use crossloop_sim::map::{MapSegment, RoadMap, SegmentKind};
use geo::{Coord, LineString, MakeValid, Polygon, Validation};
use glam::DVec2;
use rstar::RTree;

use super::frame::AgentFrame;
use crate::model::{MAP_COLS, MAP_ROWS};

/// Type code of drivable-area vectors.
pub const DRIVABLE_AREA: f64 = -0.9;
/// Type code of pedestrian-crossing vectors.
pub const PEDESTRIAN_CROSSING: f64 = 0.3;
/// Douglas–Peucker tolerance for drivable areas (m).
pub const SIMPLIFY_TOLERANCE_M: f64 = 0.1;
/// Longest edge before it is split (m).
pub const MAX_EDGE_M: f64 = 5.0;

/// A map's vectors in the world frame, ready for per-sample map matrices.
#[derive(Clone, Debug)]
pub struct MapVectors {
    /// [type, normalised id, x1, y1, x2, y2] in the world frame.
    rows: Vec<[f64; 6]>,
    /// The vectors as map segments; `owner` is the row index.
    tree: RTree<MapSegment>,
    /// Polygons kept (K).
    pub polygons: usize,
}

fn signed_area(ring: &[DVec2]) -> f64 {
    ring.windows(2).map(|w| w[0].perp_dot(w[1])).sum::<f64>() * 0.5
}

/// Closed ring of a valid polygon, or `None` where the official code drops it.
fn valid_ring(points: &[DVec2]) -> Option<Vec<DVec2>> {
    let ls: LineString<f64> = points.iter().map(|p| Coord { x: p.x, y: p.y }).collect();
    let poly = Polygon::new(ls, vec![]);
    let poly = if poly.is_valid() {
        poly
    } else {
        let mut mp = poly.make_valid().ok()?;
        if mp.0.len() != 1 {
            return None;
        }
        mp.0.pop()?
    };
    let mut ring: Vec<DVec2> = poly
        .exterior()
        .coords()
        .map(|c| DVec2::new(c.x, c.y))
        .collect();
    if ring.len() < 4 {
        return None;
    }
    if signed_area(&ring) < 0.0 {
        ring.reverse();
    }
    Some(ring)
}

/// GEOS `LineSegment::distance(point)`.
/// Douglas–Peucker on a closed ring with GEOS TopologyPreservingSimplifier's ring rules (a ring
/// keeps ≥ 4 points; afterwards the ring endpoint is dropped when within tolerance). Its
/// intersection checks against other rings are not reproduced (single-ring polygons here).
fn simplify_ring(ring: &[DVec2], tol: f64) -> Vec<DVec2> {
    const MIN_SIZE: usize = 4;
    fn section(
        pts: &[DVec2],
        i: usize,
        j: usize,
        depth: usize,
        tol: f64,
        out: &mut Vec<(usize, usize)>,
    ) {
        if i + 1 == j {
            out.push((i, j));
            return;
        }
        let result_size = if out.is_empty() { 0 } else { out.len() + 1 };
        // GEOS counts the top-level section as depth 1, and its worst case as depth + 1 points.
        let mut valid = !(result_size < MIN_SIZE && depth + 2 < MIN_SIZE);
        let (mut far, mut dmax) = (i + 1, -1.0);
        for k in i + 1..j {
            let d = point_segment_distance(pts[k], pts[i], pts[j]);
            if d > dmax {
                dmax = d;
                far = k;
            }
        }
        if dmax > tol {
            valid = false;
        }
        if valid {
            out.push((i, j));
            return;
        }
        section(pts, i, far, depth + 1, tol, out);
        section(pts, far, j, depth + 1, tol, out);
    }
    let mut segs = Vec::new();
    section(ring, 0, ring.len() - 1, 0, tol, &mut segs);
    let mut pts: Vec<DVec2> = segs.iter().map(|&(i, _)| ring[i]).collect();
    pts.push(ring[segs.last().map_or(0, |s| s.1)]);
    // Ring endpoint: drop p0 when the segment joining its neighbours passes within tolerance.
    if pts.len() > MIN_SIZE {
        let n = pts.len();
        let (prev, first, next) = (pts[n - 2], pts[0], pts[1]);
        if point_segment_distance(first, prev, next) <= tol {
            pts.pop();
            pts[0] = prev;
            pts.pop();
            pts.push(prev);
        }
    }
    pts
}

/// Splits edges longer than [`MAX_EDGE_M`], removes consecutive duplicates, closes the ring.
fn split_edges(ring: &[DVec2]) -> Vec<DVec2> {
    let mut out: Vec<DVec2> = Vec::new();
    for w in ring.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len = a.distance(b);
        let n = if len > MAX_EDGE_M {
            (len / MAX_EDGE_M).ceil() as usize
        } else {
            1
        };
        for j in 0..n {
            let p = a + (b - a) * (j as f64 / n as f64);
            if out.last() != Some(&p) {
                out.push(p);
            }
        }
    }
    if let Some(&first) = out.first() {
        out.push(first);
    }
    out
}

impl MapVectors {
    /// Preprocesses every drivable area and crossing of `map`.
    pub fn from_map(map: &RoadMap) -> Self {
        let mut polys: Vec<(f64, Vec<DVec2>)> = Vec::new();
        for d in &map.drivable_areas {
            if let Some(r) = valid_ring(&d.boundary) {
                polys.push((DRIVABLE_AREA, simplify_ring(&r, SIMPLIFY_TOLERANCE_M)));
            }
        }
        for c in &map.crosswalks {
            if let Some(r) = valid_ring(&c.polygon()) {
                polys.push((PEDESTRIAN_CROSSING, r));
            }
        }
        let k = polys.len();
        let mut rows = Vec::new();
        for (i, (ty, ring)) in polys.iter().enumerate() {
            let ring = split_edges(ring);
            let id = 2.0 * (i + 1) as f64 / k as f64 - 1.0;
            for (s, p) in ring.iter().enumerate() {
                let e = ring[(s + 1) % ring.len()];
                rows.push([*ty, id, p.x, p.y, e.x, e.y]);
            }
        }
        let tree = RTree::bulk_load(
            rows.iter()
                .enumerate()
                .map(|(owner, r)| MapSegment {
                    a: DVec2::new(r[2], r[3]),
                    b: DVec2::new(r[4], r[5]),
                    kind: if r[0] == DRIVABLE_AREA {
                        SegmentKind::DrivableArea
                    } else {
                        SegmentKind::Crosswalk
                    },
                    owner,
                })
                .collect(),
        );
        Self {
            rows,
            tree,
            polygons: k,
        }
    }

    /// Number of vectors.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// Whether the map has no vectors.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// The map matrix for a sample whose agent frame is `frame`.
    pub fn matrix(&self, frame: &AgentFrame) -> [[f32; MAP_COLS]; MAP_ROWS] {
        let o = frame.origin;
        // Candidates: the R-tree's nearest vectors up to the 100th distance plus a tie margin.
        let mut cand: Vec<(f64, usize)> = Vec::with_capacity(MAP_ROWS + 16);
        let mut cutoff = f64::INFINITY;
        for v in self.tree.nearest_neighbor_iter(&[o.x, o.y]) {
            let d = v.distance(o);
            if d > cutoff {
                break;
            }
            cand.push((official_distance(o, &self.rows[v.owner]), v.owner));
            if cand.len() == MAP_ROWS {
                cutoff = d + 1e-3;
            }
        }
        cand.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let mut m = [[0.0f32; MAP_COLS]; MAP_ROWS];
        for (row, &(_, i)) in m.iter_mut().zip(&cand) {
            let r = &self.rows[i];
            let a = frame.to_agent(DVec2::new(r[2], r[3]));
            let b = frame.to_agent(DVec2::new(r[4], r[5]));
            *row = [
                r[0] as f32,
                r[1] as f32,
                a.x as f32,
                a.y as f32,
                b.x as f32,
                b.y as f32,
            ];
        }
        m
    }
}

/// The official sort key: distance from `o` to the row's segment with t = BA·BC/(BC·BC + 1e-5).
fn official_distance(o: DVec2, r: &[f64; 6]) -> f64 {
    let b = DVec2::new(r[2], r[3]) - o;
    let c = DVec2::new(r[4], r[5]) - o;
    let ba = -b;
    let bc = c - b;
    let t = ba.dot(bc) / (bc.dot(bc) + 1e-5);
    if (0.0..=1.0).contains(&t) {
        (b + bc * t).length()
    } else if t < 0.0 {
        ba.length()
    } else {
        c.length()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_keeps_short_edges_and_closes_the_ring() {
        let sq = [
            DVec2::ZERO,
            DVec2::new(12.0, 0.0),
            DVec2::new(12.0, 1.0),
            DVec2::new(0.0, 1.0),
            DVec2::ZERO,
        ];
        let r = split_edges(&sq);
        // 12 m edges → 3 pieces each; 1 m edges stay: 3 + 1 + 3 + 1 = 8 points + closing point.
        assert_eq!(r.len(), 9);
        assert_eq!(r[0], r[8]);
    }

    #[test]
    fn simplify_drops_collinear_points_but_keeps_four() {
        let ring = [
            DVec2::ZERO,
            DVec2::new(5.0, 0.0),
            DVec2::new(10.0, 0.0),
            DVec2::new(10.0, 10.0),
            DVec2::new(0.0, 10.0),
            DVec2::ZERO,
        ];
        let s = simplify_ring(&ring, 0.1);
        assert_eq!(s.len(), 5, "{s:?}");
        assert!(!s.contains(&DVec2::new(5.0, 0.0)));
    }

    #[test]
    fn clockwise_rings_are_reoriented() {
        let cw = [
            DVec2::ZERO,
            DVec2::new(0.0, 1.0),
            DVec2::new(1.0, 1.0),
            DVec2::new(1.0, 0.0),
        ];
        let r = valid_ring(&cw).expect("valid");
        assert!(signed_area(&r) > 0.0);
        assert_eq!(r[0], DVec2::ZERO);
        let bowtie = [
            DVec2::ZERO,
            DVec2::new(1.0, 1.0),
            DVec2::new(1.0, 0.0),
            DVec2::new(0.0, 1.0),
        ];
        assert!(valid_ring(&bowtie).is_none());
    }
}

//! Road maps: lanes, crosswalks and drivable areas in the AV2 static-map model (world frame, m).

pub mod av2;
pub mod builtin;
pub mod conflicts;
pub mod lane_graph;
pub mod matching;
pub mod opendrive;
pub mod road_edge;
pub mod spatial;

use std::collections::BTreeMap;

use glam::DVec2;
use serde::{Deserialize, Serialize};

use crate::geometry::{Path, resample};
pub use conflicts::{JunctionPass, LaneSpan, Movement};
pub use spatial::{MapSegment, SegmentIndex, SegmentKind};

/// Loads a map file: OpenDRIVE for `.xodr`, AV2 static-map JSON otherwise.
pub fn load(path: &std::path::Path) -> Result<RoadMap, crate::SimError> {
    if is_opendrive(path) {
        opendrive::load(path)
    } else {
        av2::load(path)
    }
}

/// Whether `path` names an OpenDRIVE file (`.xodr`).
pub fn is_opendrive(path: &std::path::Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("xodr"))
}

/// AV2 lane type.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "SCREAMING_SNAKE_CASE")]
pub enum LaneType {
    /// General traffic lane.
    Vehicle,
    /// Bicycle lane.
    Bike,
    /// Bus lane.
    Bus,
}

impl LaneType {
    /// The AV2 spelling (`VEHICLE`, `BIKE`, `BUS`).
    pub fn as_str(self) -> &'static str {
        match self {
            LaneType::Vehicle => "VEHICLE",
            LaneType::Bike => "BIKE",
            LaneType::Bus => "BUS",
        }
    }
}

/// One AV2 lane segment.
#[derive(Clone, Debug)]
pub struct Lane {
    /// AV2 id.
    pub id: i64,
    /// Lane type.
    pub lane_type: LaneType,
    /// Whether the lane lies inside an intersection.
    pub is_intersection: bool,
    /// Centre line, in travel direction (given by the file or the mid-line of the boundaries).
    pub centerline: Vec<DVec2>,
    /// Left boundary, in travel direction.
    pub left_boundary: Vec<DVec2>,
    /// Right boundary, in travel direction.
    pub right_boundary: Vec<DVec2>,
    /// Lanes that continue this one.
    pub successors: Vec<i64>,
    /// Lanes this one continues.
    pub predecessors: Vec<i64>,
    /// Left neighbour (same direction).
    pub left_neighbor: Option<i64>,
    /// Right neighbour (same direction).
    pub right_neighbor: Option<i64>,
}

impl Lane {
    /// The lane's centre line as a [`Path`].
    pub fn path(&self) -> Path {
        Path::new(self.centerline.clone())
    }

    /// Mean width between the boundaries (m).
    pub fn width(&self) -> f64 {
        let l = resample(&self.left_boundary, 5);
        let r = resample(&self.right_boundary, 5);
        l.iter().zip(&r).map(|(a, b)| a.distance(*b)).sum::<f64>() / l.len().max(1) as f64
    }

    /// Closed polygon of the lane: left boundary then right boundary reversed.
    pub fn polygon(&self) -> Vec<DVec2> {
        let mut p = self.left_boundary.clone();
        p.extend(self.right_boundary.iter().rev());
        p
    }
}

/// One AV2 pedestrian crossing, given by its two long edges.
#[derive(Clone, Debug)]
pub struct Crosswalk {
    /// AV2 id.
    pub id: i64,
    /// First edge (two points).
    pub edge1: [DVec2; 2],
    /// Second edge (two points).
    pub edge2: [DVec2; 2],
}

impl Crosswalk {
    /// Polygon `[edge1₀, edge1₁, edge2₁, edge2₀]` (the AV2 API's order).
    pub fn polygon(&self) -> [DVec2; 4] {
        [self.edge1[0], self.edge1[1], self.edge2[1], self.edge2[0]]
    }

    /// The crossing's centre line from the middle of one kerb side to the other.
    pub fn centerline(&self) -> [DVec2; 2] {
        [
            (self.edge1[0] + self.edge2[0]) * 0.5,
            (self.edge1[1] + self.edge2[1]) * 0.5,
        ]
    }

    /// Whether `p` lies inside the crossing polygon.
    pub fn contains(&self, p: DVec2) -> bool {
        polygon_contains(&self.polygon(), p)
    }
}

/// One AV2 drivable area.
#[derive(Clone, Debug)]
pub struct DrivableArea {
    /// AV2 id.
    pub id: i64,
    /// Boundary ring (not repeated at the end).
    pub boundary: Vec<DVec2>,
}

/// Even-odd point-in-polygon test.
pub fn polygon_contains(poly: &[DVec2], p: DVec2) -> bool {
    let mut inside = false;
    let n = poly.len();
    for i in 0..n {
        let a = poly[i];
        let b = poly[(i + 1) % n];
        if (a.y > p.y) != (b.y > p.y) && p.x < (b.x - a.x) * (p.y - a.y) / (b.y - a.y) + a.x {
            inside = !inside;
        }
    }
    inside
}

/// Arc-length intervals `(enter, leave)` (m) along `path` where it lies inside `poly`, exact:
/// each path segment is split where it crosses the polygon's edges.
pub fn path_inside_intervals(path: &Path, poly: &[DVec2]) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::new();
    let n = poly.len();
    for (i, w) in path.points.windows(2).enumerate() {
        let (a, b) = (w[0], w[1]);
        let d = b - a;
        let len = path.s[i + 1] - path.s[i];
        let mut ts = vec![0.0, 1.0];
        for k in 0..n {
            let (c, e) = (poly[k], poly[(k + 1) % n]);
            let f = e - c;
            let den = d.perp_dot(f);
            if den.abs() < 1e-12 {
                continue;
            }
            let t = (c - a).perp_dot(f) / den;
            let u = (c - a).perp_dot(d) / den;
            if (0.0..=1.0).contains(&t) && (0.0..=1.0).contains(&u) {
                ts.push(t);
            }
        }
        ts.sort_by(f64::total_cmp);
        for t in ts.windows(2) {
            if t[1] - t[0] < 1e-12 || !polygon_contains(poly, a + d * (0.5 * (t[0] + t[1]))) {
                continue;
            }
            let (s0, s1) = (path.s[i] + t[0] * len, path.s[i] + t[1] * len);
            match out.last_mut() {
                Some(last) if (s0 - last.1).abs() < 1e-9 => last.1 = s1,
                _ => out.push((s0, s1)),
            }
        }
    }
    out
}

/// A loaded road map with its lane graph and spatial index; read-only during a run.
#[derive(Clone, Debug, bevy_ecs::resource::Resource)]
pub struct RoadMap {
    /// Where the map came from (`builtin:NAME` or a file path).
    pub source: String,
    /// Lanes in file order.
    pub lanes: Vec<Lane>,
    /// Crossings in file order.
    pub crosswalks: Vec<Crosswalk>,
    /// Drivable areas in file order.
    pub drivable_areas: Vec<DrivableArea>,
    lane_index: BTreeMap<i64, usize>,
    index: SegmentIndex,
    conflicts: BTreeMap<i64, Vec<i64>>,
}

impl RoadMap {
    /// Builds a map from its parts, indexing lanes and segments.
    pub fn new(
        source: String,
        lanes: Vec<Lane>,
        crosswalks: Vec<Crosswalk>,
        drivable_areas: Vec<DrivableArea>,
    ) -> Self {
        let lane_index = lanes.iter().enumerate().map(|(i, l)| (l.id, i)).collect();
        let index = SegmentIndex::build(&lanes, &crosswalks, &drivable_areas);
        let conflicts = conflicts::conflict_table(&lanes);
        Self {
            source,
            lanes,
            crosswalks,
            drivable_areas,
            lane_index,
            index,
            conflicts,
        }
    }

    /// The lane with AV2 id `id`.
    pub fn lane(&self, id: i64) -> Option<&Lane> {
        self.lane_index.get(&id).map(|&i| &self.lanes[i])
    }

    /// Whether `p` lies on a drivable area.
    pub fn on_road(&self, p: DVec2) -> bool {
        self.drivable_areas
            .iter()
            .any(|a| polygon_contains(&a.boundary, p))
    }

    /// The segment index ("segments near a point").
    pub fn segments(&self) -> &SegmentIndex {
        &self.index
    }

    /// Bounding box `(min, max)` of everything on the map.
    pub fn extent(&self) -> (DVec2, DVec2) {
        let mut lo = DVec2::splat(f64::INFINITY);
        let mut hi = DVec2::splat(f64::NEG_INFINITY);
        let pts = self
            .lanes
            .iter()
            .flat_map(|l| l.left_boundary.iter().chain(&l.right_boundary))
            .chain(
                self.crosswalks
                    .iter()
                    .flat_map(|c| c.edge1.iter().chain(&c.edge2)),
            )
            .chain(self.drivable_areas.iter().flat_map(|d| &d.boundary));
        for p in pts {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        if lo.x > hi.x {
            (DVec2::ZERO, DVec2::ZERO)
        } else {
            (lo, hi)
        }
    }

    /// The vehicle lane whose centre line passes closest to `p`, with that distance (m).
    pub fn nearest_lane(&self, p: DVec2, lane_type: Option<LaneType>) -> Option<(&Lane, f64)> {
        let mut best: Option<(&Lane, f64)> = None;
        for seg in self.index.nearest_iter(p).take(64) {
            if seg.kind != SegmentKind::Centerline {
                continue;
            }
            let lane = &self.lanes[seg.owner];
            if lane_type.is_some_and(|t| t != lane.lane_type) {
                continue;
            }
            let d = seg.distance(p);
            if best.is_none_or(|(_, bd)| d < bd) {
                best = Some((lane, d));
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn path_intervals_inside_a_polygon_are_exact() {
        let square = [
            DVec2::new(10.0, -2.0),
            DVec2::new(14.0, -2.0),
            DVec2::new(14.0, 2.0),
            DVec2::new(10.0, 2.0),
        ];
        // A path with a vertex inside the square and one beyond it.
        let path = Path::new(vec![
            DVec2::ZERO,
            DVec2::new(12.0, 0.0),
            DVec2::new(30.0, 0.0),
        ]);
        let iv = path_inside_intervals(&path, &square);
        assert_eq!(iv.len(), 1, "{iv:?}");
        assert!(
            (iv[0].0 - 10.0).abs() < 1e-9 && (iv[0].1 - 14.0).abs() < 1e-9,
            "{iv:?}"
        );
        // Ending inside: the interval closes at the path's end.
        let ends = Path::new(vec![DVec2::ZERO, DVec2::new(11.0, 0.0)]);
        let iv = path_inside_intervals(&ends, &square);
        assert!(
            (iv[0].0 - 10.0).abs() < 1e-9 && (iv[0].1 - 11.0).abs() < 1e-9,
            "{iv:?}"
        );
        // Passing beside it, and a path of astronomical length: no work per metre.
        let beside = Path::new(vec![DVec2::new(0.0, 5.0), DVec2::new(1e7, 5.0)]);
        assert!(path_inside_intervals(&beside, &square).is_empty());
    }
}

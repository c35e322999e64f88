//! Conflict zones at intersections: which intersection lanes vehicles may not occupy together
//! (their paths cross or merge), computed once per map, and the passes a path makes through them.

use std::collections::BTreeMap;

use glam::DVec2;

use super::{Lane, RoadMap};
use crate::geometry::{Path, heading_of, point_segment_distance, wrap_angle};

/// Two intersection lanes whose centre lines come closer than this conflict: two 1.9 m cars
/// on them would touch, with a margin (m).
pub const CONFLICT_CLEARANCE_M: f64 = 2.5;

/// How far a lane's centre line may lie from a path that follows it (m).
const FOLLOW_TOLERANCE_M: f64 = 0.5;

/// A heading change below this counts as going straight (rad, 30°).
const STRAIGHT_RAD: f64 = std::f64::consts::PI / 6.0;

/// What a vehicle does through an intersection lane.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Movement {
    /// Heading change under 30°.
    Straight,
    /// Turning right (clockwise).
    Right,
    /// Turning left (counter-clockwise).
    Left,
}

impl Lane {
    /// The movement this lane makes, from its heading change start to end.
    pub fn movement(&self) -> Movement {
        let c = &self.centerline;
        if c.len() < 2 {
            return Movement::Straight;
        }
        let h0 = heading_of(c[1] - c[0]);
        let h1 = heading_of(c[c.len() - 1] - c[c.len() - 2]);
        let turn = wrap_angle(h1 - h0);
        if turn.abs() < STRAIGHT_RAD {
            Movement::Straight
        } else if turn > 0.0 {
            Movement::Left
        } else {
            Movement::Right
        }
    }
}

/// Smallest distance between two polylines (m).
fn polyline_distance(a: &[DVec2], b: &[DVec2]) -> f64 {
    let seg = |p: &[DVec2], q: &[DVec2]| {
        q.windows(2)
            .flat_map(|w| {
                p.iter()
                    .map(move |x| point_segment_distance(*x, w[0], w[1]))
            })
            .fold(f64::INFINITY, f64::min)
    };
    seg(a, b).min(seg(b, a))
}

/// Bounding box of a polyline grown by `r`.
fn bounds(p: &[DVec2], r: f64) -> (DVec2, DVec2) {
    let lo = p.iter().fold(DVec2::splat(f64::INFINITY), |m, q| m.min(*q));
    let hi = p
        .iter()
        .fold(DVec2::splat(f64::NEG_INFINITY), |m, q| m.max(*q));
    (lo - DVec2::splat(r), hi + DVec2::splat(r))
}

/// For each intersection lane id, the intersection lanes it conflicts with: lanes that merge
/// into the same successor, or whose centre lines come within [`CONFLICT_CLEARANCE_M`]. Lanes
/// that leave the same predecessor diverge and are ordered by car-following, not by conflicts.
pub fn conflict_table(lanes: &[Lane]) -> BTreeMap<i64, Vec<i64>> {
    let inner: Vec<&Lane> = lanes
        .iter()
        .filter(|l| l.is_intersection && l.centerline.len() >= 2)
        .collect();
    let boxes: Vec<(DVec2, DVec2)> = inner
        .iter()
        .map(|l| bounds(&l.centerline, 0.5 * CONFLICT_CLEARANCE_M))
        .collect();
    let mut table: BTreeMap<i64, Vec<i64>> = inner.iter().map(|l| (l.id, Vec::new())).collect();
    for i in 0..inner.len() {
        for j in i + 1..inner.len() {
            let (a, b) = (inner[i], inner[j]);
            let shares = |x: &[i64], y: &[i64]| x.iter().any(|p| y.contains(p));
            if shares(&a.predecessors, &b.predecessors) && !shares(&a.successors, &b.successors) {
                continue;
            }
            let ((alo, ahi), (blo, bhi)) = (boxes[i], boxes[j]);
            let apart = alo.x > bhi.x || blo.x > ahi.x || alo.y > bhi.y || blo.y > ahi.y;
            let conflict = shares(&a.successors, &b.successors)
                || (!apart
                    && polyline_distance(&a.centerline, &b.centerline) < CONFLICT_CLEARANCE_M);
            if conflict {
                table.entry(a.id).or_default().push(b.id);
                table.entry(b.id).or_default().push(a.id);
            }
        }
    }
    table
}

/// Where a path follows one lane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LaneSpan {
    /// Lane id.
    pub lane: i64,
    /// Arc length where the path enters the lane (m).
    pub enter_m: f64,
    /// Arc length where the path leaves it (m).
    pub leave_m: f64,
}

/// One pass of a path through an intersection: the intersection lanes it follows there
/// (consecutive, so claimed together) and the arc lengths where it enters and leaves them.
#[derive(Clone, Debug, PartialEq)]
pub struct JunctionPass {
    /// Intersection lane ids, in driving order.
    pub lanes: Vec<i64>,
    /// Movement of the pass (of its first turning lane, straight if none turns).
    pub movement: Movement,
    /// Arc length where the path enters the first lane (m).
    pub enter_m: f64,
    /// Arc length where the path leaves the last lane (m).
    pub leave_m: f64,
}

impl RoadMap {
    /// The intersection lanes `id` conflicts with.
    pub fn conflicts_of(&self, id: i64) -> &[i64] {
        self.conflicts.get(&id).map_or(&[], Vec::as_slice)
    }

    /// Whether any lane of `a` conflicts with any lane of `b`.
    pub fn passes_conflict(&self, a: &JunctionPass, b: &JunctionPass) -> bool {
        a.lanes.iter().any(|l| {
            b.lanes.contains(l) || self.conflicts_of(*l).iter().any(|c| b.lanes.contains(c))
        })
    }

    /// The lanes whose centre line `path` follows (start, middle and end within 0.5 m of it, in
    /// the path's direction), with the arc lengths where the path enters and leaves each, in
    /// route order.
    pub fn lane_spans(&self, path: &Path) -> Vec<LaneSpan> {
        if path.points.len() < 2 {
            return Vec::new();
        }
        let (plo, phi) = bounds(&path.points, FOLLOW_TOLERANCE_M);
        let mut spans: Vec<LaneSpan> = self
            .lanes
            .iter()
            .filter(|l| l.centerline.len() >= 2)
            .filter_map(|l| {
                let c = &l.centerline;
                let (llo, lhi) = bounds(c, 0.0);
                if llo.x > phi.x || llo.y > phi.y || lhi.x < plo.x || lhi.y < plo.y {
                    return None;
                }
                let probe = [c[0], c[c.len() / 2], c[c.len() - 1]];
                let mut s = [0.0; 3];
                for (k, p) in probe.iter().enumerate() {
                    let (sk, lat) = path.project(*p);
                    if lat.abs() > FOLLOW_TOLERANCE_M {
                        return None;
                    }
                    s[k] = sk;
                }
                (s[0] < s[1] && s[1] < s[2]).then_some(LaneSpan {
                    lane: l.id,
                    enter_m: s[0],
                    leave_m: s[2],
                })
            })
            .collect();
        spans.sort_by(|a, b| a.enter_m.total_cmp(&b.enter_m));
        spans
    }

    /// The intersection passes of `path`: its [`RoadMap::lane_spans`] on intersection lanes,
    /// merged into one pass where they are consecutive.
    pub fn junction_passes(&self, path: &Path) -> Vec<JunctionPass> {
        self.passes_of(&self.lane_spans(path))
    }

    /// The intersection passes of a path that follows `spans`.
    pub fn passes_of(&self, spans: &[LaneSpan]) -> Vec<JunctionPass> {
        let spans: Vec<(f64, f64, &Lane)> = spans
            .iter()
            .filter_map(|sp| {
                let lane = self.lane(sp.lane)?;
                lane.is_intersection
                    .then_some((sp.enter_m, sp.leave_m, lane))
            })
            .collect();
        let mut out: Vec<JunctionPass> = Vec::new();
        for (enter, leave, lane) in spans {
            match out.last_mut() {
                Some(last) if enter <= last.leave_m + 1.0 => {
                    last.lanes.push(lane.id);
                    last.leave_m = last.leave_m.max(leave);
                    if last.movement == Movement::Straight {
                        last.movement = lane.movement();
                    }
                }
                _ => out.push(JunctionPass {
                    lanes: vec![lane.id],
                    movement: lane.movement(),
                    enter_m: enter,
                    leave_m: leave,
                }),
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::builtin;

    #[test]
    fn four_way_conflicts_cross_and_merge_but_not_diverge_or_run_parallel() {
        let map = builtin::load("four_way").expect("builtin");
        let c = DVec2::ZERO;
        let pass = |from: DVec2, to: DVec2| {
            let r = map.route_between(c + from, c + to).expect("route");
            let p = map.junction_passes(&r.path);
            assert_eq!(p.len(), 1, "{p:?}");
            p[0].clone()
        };
        let west_east = pass(DVec2::new(-40.0, -1.75), DVec2::new(40.0, -1.75));
        let east_west = pass(DVec2::new(40.0, 1.75), DVec2::new(-40.0, 1.75));
        let south_north = pass(DVec2::new(1.75, -40.0), DVec2::new(1.75, 40.0));
        let west_north = pass(DVec2::new(-40.0, -1.75), DVec2::new(1.75, 40.0));
        let north_west = pass(DVec2::new(-1.75, 40.0), DVec2::new(-40.0, 1.75));
        assert_eq!(west_east.movement, Movement::Straight);
        assert_eq!(west_north.movement, Movement::Left);
        assert_eq!(north_west.movement, Movement::Right);
        assert!((west_east.leave_m - west_east.enter_m - 12.0).abs() < 0.1);
        // Crossing paths conflict; opposite straight lanes run parallel 3.5 m apart.
        assert!(map.passes_conflict(&west_east, &south_north));
        assert!(!map.passes_conflict(&west_east, &east_west));
        // A left turn crosses the oncoming straight lane; a right turn merges with the
        // straight lane into the same outbound lane.
        assert!(map.passes_conflict(&west_north, &east_west));
        assert!(map.passes_conflict(&north_west, &east_west));
        // Straight and left from the same inbound lane diverge.
        assert!(!map.passes_conflict(&west_east, &west_north));
    }
}

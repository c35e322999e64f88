//! Route search on the lane graph (successors and same-direction neighbours).

use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap};

use glam::DVec2;

use super::{LaneType, RoadMap};
use crate::geometry::{Path, polyline_length};

/// Extra cost (m) of a lane change to a neighbour.
const LANE_CHANGE_COST_M: f64 = 20.0;

/// A route: the lanes to drive and the concatenated centre line from start to goal.
#[derive(Clone, Debug)]
pub struct Route {
    /// Lane ids in driving order.
    pub lanes: Vec<i64>,
    /// Centre line path from the start projection to the goal projection.
    pub path: Path,
}

impl RoadMap {
    /// Shortest lane sequence from `from` to `to` (Dijkstra on lane length; lane changes cost extra).
    pub fn lane_route(&self, from: i64, to: i64) -> Option<Vec<i64>> {
        self.lane(from)?;
        self.lane(to)?;
        let mut dist: BTreeMap<i64, u64> = BTreeMap::new();
        let mut prev: BTreeMap<i64, i64> = BTreeMap::new();
        let mut heap = BinaryHeap::new();
        dist.insert(from, 0);
        heap.push(Reverse((0u64, from)));
        while let Some(Reverse((d, id))) = heap.pop() {
            if id == to {
                let mut path = vec![to];
                let mut cur = to;
                while let Some(&p) = prev.get(&cur) {
                    path.push(p);
                    cur = p;
                }
                path.reverse();
                return Some(path);
            }
            if dist.get(&id).is_some_and(|&best| d > best) {
                continue;
            }
            let Some(lane) = self.lane(id) else { continue };
            let len_mm = (polyline_length(&lane.centerline) * 1000.0) as u64;
            let lc_mm = (LANE_CHANGE_COST_M * 1000.0) as u64;
            let edges = lane.successors.iter().map(|&s| (s, len_mm)).chain(
                lane.left_neighbor
                    .iter()
                    .chain(&lane.right_neighbor)
                    .map(|&n| (n, lc_mm)),
            );
            for (next, cost) in edges {
                if self.lane(next).is_none() {
                    continue;
                }
                let nd = d + cost;
                if dist.get(&next).is_none_or(|&best| nd < best) {
                    dist.insert(next, nd);
                    prev.insert(next, id);
                    heap.push(Reverse((nd, next)));
                }
            }
        }
        None
    }

    /// The centre line through `lanes` in driving order; a lane followed by its neighbour (a lane
    /// change) is left at once, continuing on the neighbour. `None` for an unknown lane.
    pub fn lanes_polyline(&self, lanes: &[i64]) -> Option<Vec<DVec2>> {
        let mut pts: Vec<DVec2> = Vec::new();
        for (i, id) in lanes.iter().enumerate() {
            let lane = self.lane(*id)?;
            let next_is_neighbor = lanes
                .get(i + 1)
                .is_some_and(|n| lane.left_neighbor == Some(*n) || lane.right_neighbor == Some(*n));
            if !next_is_neighbor {
                pts.extend(lane.centerline.iter().copied());
            }
        }
        Some(pts)
    }

    /// Route from the vehicle lane nearest `start` to the one nearest `goal`.
    pub fn route_between(&self, start: DVec2, goal: DVec2) -> Option<Route> {
        let (a, _) = self.nearest_lane(start, Some(LaneType::Vehicle))?;
        let (b, _) = self.nearest_lane(goal, Some(LaneType::Vehicle))?;
        let lanes = self.lane_route(a.id, b.id)?;
        let pts = self.lanes_polyline(&lanes)?;
        let full = Path::new(pts);
        let (s0, _) = full.project(start);
        let (s1, _) = full.project(goal);
        if s1 <= s0 {
            return None;
        }
        let mut cut = vec![full.sample(s0).0];
        cut.extend(
            full.points
                .iter()
                .zip(&full.s)
                .filter(|(_, s)| **s > s0 && **s < s1)
                .map(|(p, _)| *p),
        );
        cut.push(full.sample(s1).0);
        Some(Route {
            lanes,
            path: Path::new(cut),
        })
    }
}

#[cfg(test)]
mod tests {
    use crate::map::builtin;

    #[test]
    fn builtin_intersection_routes_through_the_junction() {
        let map = builtin::load("four_way").expect("builtin");
        let (lo, hi) = map.extent();
        let c = (lo + hi) * 0.5;
        let start = c + glam::DVec2::new(-40.0, -1.75);
        let goal = c + glam::DVec2::new(40.0, -1.75);
        let route = map.route_between(start, goal).expect("route");
        assert!(route.lanes.len() >= 3, "{:?}", route.lanes);
        assert!(
            (route.path.length() - 80.0).abs() < 2.0,
            "{}",
            route.path.length()
        );
    }
}

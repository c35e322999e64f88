//! Map matching: the lane route a logged vehicle path follows (for a replayed log's ego and for
//! logged vehicles handed to a driver model).

use glam::DVec2;

use super::lane_graph::Route;
use super::spatial::SegmentKind;
use super::{LaneType, RoadMap};
use crate::geometry::{Path, heading_of, polyline_length, wrap_angle};

/// Largest distance from a logged position to the centre line of its lane (m).
const MATCH_RADIUS_M: f64 = 3.0;
/// Largest difference between a logged heading and its lane's direction (rad; 45°).
const MATCH_HEADING_RAD: f64 = std::f64::consts::FRAC_PI_4;
/// Logged positions closer than this to the last matched one are skipped (m).
const SAMPLE_SPACING_M: f64 = 1.0;
/// Most lanes a gap between two matched lanes is bridged with.
const MAX_BRIDGE_LANES: usize = 4;
/// How far a matched route continues past the last logged position (m).
const CONTINUE_M: f64 = 80.0;
/// Most lanes added to continue a route.
const MAX_CONTINUE_LANES: usize = 20;

impl RoadMap {
    /// The vehicle lanes whose centre lines pass within 3 m of `p` in direction `heading_rad`
    /// (within 45°), nearest first.
    pub fn lanes_at(&self, p: DVec2, heading_rad: f64) -> Vec<i64> {
        let mut out = Vec::new();
        for seg in self.segments().nearest_iter(p).take(256) {
            if seg.distance(p) > MATCH_RADIUS_M {
                break;
            }
            if seg.kind != SegmentKind::Centerline {
                continue;
            }
            let lane = &self.lanes[seg.owner];
            let along = wrap_angle(heading_of(seg.b - seg.a) - heading_rad).abs();
            if lane.lane_type == LaneType::Vehicle
                && along <= MATCH_HEADING_RAD
                && !out.contains(&lane.id)
            {
                out.push(lane.id);
            }
        }
        out
    }

    /// The lane route that the logged states `(position, heading)` follow, continued 80 m past
    /// the last one along the straightest successors; its path starts at the first state's
    /// projection. A state keeps the lane of the one before while that lane is still under it;
    /// where lanes split (a junction) the one that stays under the states longest is taken.
    /// `None` when no state lies on a vehicle lane in its direction.
    pub fn match_route(&self, states: &[(DVec2, f64)]) -> Option<Route> {
        let mut samples: Vec<Vec<i64>> = Vec::new();
        let mut last: Option<DVec2> = None;
        for &(p, h) in states {
            if last.is_some_and(|q| q.distance(p) < SAMPLE_SPACING_M) {
                continue;
            }
            last = Some(p);
            samples.push(self.lanes_at(p, h));
        }
        let stays = |i: usize, id: i64| samples[i..].iter().take_while(|c| c.contains(&id)).count();
        let mut kept: Vec<i64> = Vec::new();
        for (i, cands) in samples.iter().enumerate() {
            if kept.last().is_some_and(|cur| cands.contains(cur)) {
                continue;
            }
            let best = cands
                .iter()
                .enumerate()
                .max_by(|(ra, a), (rb, b)| stays(i, **a).cmp(&stays(i, **b)).then(rb.cmp(ra)));
            if let Some((_, id)) = best {
                kept.push(*id);
            }
        }
        let mut lanes: Vec<i64> = vec![*kept.first()?];
        for &next in &kept[1..] {
            if lanes.contains(&next) {
                continue;
            }
            let from = *lanes.last()?;
            if let Some(bridge) = self.lane_route(from, next)
                && bridge.len() <= MAX_BRIDGE_LANES + 1
            {
                lanes.extend(&bridge[1..]);
            }
        }
        let end = states.last()?.0;
        self.continue_lanes(&mut lanes, end);
        let full = Path::new(self.lanes_polyline(&lanes)?);
        let (s0, _) = full.project(states.first()?.0);
        Some(Route {
            lanes,
            path: full.after(s0),
        })
    }

    /// Appends the straightest successors to `lanes` until they reach 80 m past `end`.
    fn continue_lanes(&self, lanes: &mut Vec<i64>, end: DVec2) {
        for _ in 0..MAX_CONTINUE_LANES {
            let Some(pts) = self.lanes_polyline(lanes) else {
                return;
            };
            let path = Path::new(pts);
            if path.length() - path.project(end).0 >= CONTINUE_M {
                return;
            }
            let Some(lane) = lanes.last().and_then(|id| self.lane(*id)) else {
                return;
            };
            let out_dir = |c: &[DVec2]| heading_of(c[c.len() - 1] - c[c.len() - 2]);
            let in_dir = |c: &[DVec2]| heading_of(c[1] - c[0]);
            if lane.centerline.len() < 2 {
                return;
            }
            let here = out_dir(&lane.centerline);
            let next = lane
                .successors
                .iter()
                .filter_map(|id| self.lane(*id))
                .filter(|l| l.centerline.len() >= 2 && !lanes.contains(&l.id))
                .min_by(|a, b| {
                    let turn = |l: &super::Lane| wrap_angle(in_dir(&l.centerline) - here).abs();
                    turn(a).total_cmp(&turn(b)).then(a.id.cmp(&b.id))
                });
            match next {
                Some(l) if polyline_length(&l.centerline) > 0.0 => lanes.push(l.id),
                _ => return,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::map::builtin;
    use glam::DVec2;

    #[test]
    fn a_logged_drive_through_the_junction_matches_its_lanes_and_continues() {
        let map = builtin::load("four_way").expect("builtin");
        let (lo, hi) = map.extent();
        let c = (lo + hi) * 0.5;
        let straight = map
            .route_between(c + DVec2::new(-40.0, -1.75), c + DVec2::new(40.0, -1.75))
            .expect("route");
        // A logged drive along it, 0.4 m off the centre line, with heading noise.
        let states: Vec<(DVec2, f64)> = (0..=60)
            .map(|k| {
                let (p, t) = straight.path.sample(k as f64);
                (p - t.perp() * 0.4, 0.05 * ((k % 3) as f64 - 1.0))
            })
            .collect();
        let route = map.match_route(&states).expect("matched");
        assert_eq!(&route.lanes[..straight.lanes.len()], &straight.lanes[..]);
        let (s_end, lat) = route.path.project(states[60].0);
        assert!(lat.abs() < 0.5, "{lat}");
        assert!(
            route.path.length() - s_end >= 20.0,
            "continued past the log"
        );
        assert!(route.path.points[0].distance(states[0].0) < 0.5);
        // Driving against the lane's direction before the junction matches nothing.
        let against: Vec<(DVec2, f64)> = states[..15]
            .iter()
            .map(|(p, h)| (*p, h + std::f64::consts::PI))
            .collect();
        assert!(map.match_route(&against).is_none());
    }
}

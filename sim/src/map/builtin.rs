//! Built-in procedural maps, made in code; the embedded default (`builtin:NAME`).
//!
//! - `straight_crosswalk`: a 200 m straight two-lane road (3.5 m lanes, eastbound south of y = 0),
//!   2.5 m parking strips on both sides (part of the drivable area) and a 4 m mid-block crossing at
//!   x = 98…102 m.
//! - `two_lane`: a 400 m straight road with two eastbound lanes (inner at y = −1.75, outer at
//!   y = −5.25, neighbours of each other) and one westbound lane, 2.5 m parking strips, and a 4 m
//!   mid-block crossing at x = 198…202 m.
//! - `four_way`: two such roads crossing at the origin (junction box ±6 m, arms to ±67 m), straight,
//!   left- and right-turn connectors, and a crossing on each arm at 7…11 m from the centre.

use glam::DVec2;

use super::{Crosswalk, DrivableArea, Lane, LaneType, RoadMap};
use crate::error::SimError;

/// Names of the built-in maps.
pub const NAMES: &[&str] = &["straight_crosswalk", "four_way", "two_lane"];

/// Lane width of the built-in maps (m).
pub const LANE_WIDTH_M: f64 = 3.5;

/// Loads a built-in map by name (with or without the `builtin:` prefix).
pub fn load(name: &str) -> Result<RoadMap, SimError> {
    match name.strip_prefix("builtin:").unwrap_or(name) {
        "straight_crosswalk" => Ok(straight_crosswalk()),
        "four_way" => Ok(four_way()),
        "two_lane" => Ok(two_lane()),
        other => Err(SimError::UnknownMap(other.to_string())),
    }
}

struct LaneBuilder {
    lanes: Vec<Lane>,
    next_id: i64,
}

impl LaneBuilder {
    fn new() -> Self {
        Self {
            lanes: Vec::new(),
            next_id: 1000,
        }
    }

    /// Adds a lane along `centerline` and returns its id.
    fn lane(&mut self, centerline: Vec<DVec2>, is_intersection: bool) -> i64 {
        let id = self.next_id;
        self.next_id += 1;
        let offset = |sign: f64| -> Vec<DVec2> {
            (0..centerline.len())
                .map(|i| {
                    let a = centerline[i.saturating_sub(1)];
                    let b = centerline[(i + 1).min(centerline.len() - 1)];
                    let n = (b - a).normalize_or(DVec2::X).perp();
                    centerline[i] + n * sign * LANE_WIDTH_M * 0.5
                })
                .collect()
        };
        self.lanes.push(Lane {
            id,
            lane_type: LaneType::Vehicle,
            is_intersection,
            left_boundary: offset(1.0),
            right_boundary: offset(-1.0),
            centerline,
            successors: Vec::new(),
            predecessors: Vec::new(),
            left_neighbor: None,
            right_neighbor: None,
        });
        id
    }

    /// A straight lane from `a` to `b` cut into `pieces` connected segments; returns (first, last).
    fn chain(&mut self, a: DVec2, b: DVec2, pieces: usize) -> (i64, i64) {
        let mut ids = Vec::new();
        for k in 0..pieces {
            let p = a.lerp(b, k as f64 / pieces as f64);
            let q = a.lerp(b, (k + 1) as f64 / pieces as f64);
            ids.push(self.lane(vec![p, p.lerp(q, 0.5), q], false));
        }
        for w in ids.windows(2) {
            self.link(w[0], w[1]);
        }
        (ids[0], ids[ids.len() - 1])
    }

    fn link(&mut self, from: i64, to: i64) {
        for l in &mut self.lanes {
            if l.id == from {
                l.successors.push(to);
            }
            if l.id == to {
                l.predecessors.push(from);
            }
        }
    }
}

fn straight_crosswalk() -> RoadMap {
    let mut b = LaneBuilder::new();
    let h = LANE_WIDTH_M * 0.5;
    b.chain(DVec2::new(0.0, -h), DVec2::new(200.0, -h), 4);
    b.chain(DVec2::new(200.0, h), DVec2::new(0.0, h), 4);
    let half = LANE_WIDTH_M + 2.5;
    let crosswalks = vec![Crosswalk {
        id: 1,
        edge1: [DVec2::new(98.0, -half), DVec2::new(98.0, half)],
        edge2: [DVec2::new(102.0, -half), DVec2::new(102.0, half)],
    }];
    let areas = vec![DrivableArea {
        id: 1,
        boundary: vec![
            DVec2::new(0.0, -half),
            DVec2::new(200.0, -half),
            DVec2::new(200.0, half),
            DVec2::new(0.0, half),
        ],
    }];
    RoadMap::new(
        "builtin:straight_crosswalk".into(),
        b.lanes,
        crosswalks,
        areas,
    )
}

fn two_lane() -> RoadMap {
    let mut b = LaneBuilder::new();
    let h = LANE_WIDTH_M * 0.5;
    let pieces = 4;
    let (inner, _) = b.chain(DVec2::new(0.0, -h), DVec2::new(400.0, -h), pieces);
    let (outer, _) = b.chain(
        DVec2::new(0.0, -h - LANE_WIDTH_M),
        DVec2::new(400.0, -h - LANE_WIDTH_M),
        pieces,
    );
    b.chain(DVec2::new(400.0, h), DVec2::new(0.0, h), pieces);
    for k in 0..pieces as i64 {
        for l in &mut b.lanes {
            if l.id == inner + k {
                l.right_neighbor = Some(outer + k);
            }
            if l.id == outer + k {
                l.left_neighbor = Some(inner + k);
            }
        }
    }
    let (south, north) = (-2.0 * LANE_WIDTH_M - 2.5, LANE_WIDTH_M + 2.5);
    let crosswalks = vec![Crosswalk {
        id: 1,
        edge1: [DVec2::new(198.0, south), DVec2::new(198.0, north)],
        edge2: [DVec2::new(202.0, south), DVec2::new(202.0, north)],
    }];
    let areas = vec![DrivableArea {
        id: 1,
        boundary: vec![
            DVec2::new(0.0, south),
            DVec2::new(400.0, south),
            DVec2::new(400.0, north),
            DVec2::new(0.0, north),
        ],
    }];
    RoadMap::new("builtin:two_lane".into(), b.lanes, crosswalks, areas)
}

fn four_way() -> RoadMap {
    let mut b = LaneBuilder::new();
    let h = LANE_WIDTH_M * 0.5;
    let bx = LANE_WIDTH_M + 2.5;
    let end = 67.0;
    // For each arm direction d (unit vector from the centre outwards): inbound and outbound lanes.
    let dirs = [DVec2::X, DVec2::Y, -DVec2::X, -DVec2::Y];
    let mut inbound = Vec::new();
    let mut outbound = Vec::new();
    for d in dirs {
        let right_of_inbound = d.perp(); // inbound travels along −d; its right side is +perp(d)
        let a = d * end + right_of_inbound * h;
        let z = d * bx + right_of_inbound * h;
        inbound.push(b.chain(a, z, 2));
        let a = d * bx - right_of_inbound * h;
        let z = d * end - right_of_inbound * h;
        outbound.push(b.chain(a, z, 2));
    }
    for (i, d_in) in dirs.iter().enumerate() {
        let start = *d_in * bx + d_in.perp() * h;
        let heading_in = -*d_in;
        for (j, d_out) in dirs.iter().enumerate() {
            if i == j {
                continue;
            }
            let stop = *d_out * bx - d_out.perp() * h;
            // Quadratic Bézier through the corner where the two lane lines meet.
            let ctrl = if heading_in.dot(*d_out).abs() > 0.5 {
                (start + stop) * 0.5
            } else {
                let t = (stop - start).dot(d_out.perp()) / heading_in.dot(d_out.perp());
                start + heading_in * t
            };
            let pts: Vec<DVec2> = (0..=8)
                .map(|k| {
                    let t = k as f64 / 8.0;
                    start * (1.0 - t) * (1.0 - t) + ctrl * 2.0 * t * (1.0 - t) + stop * t * t
                })
                .collect();
            let id = b.lane(pts, true);
            b.link(inbound[i].1, id);
            b.link(id, outbound[j].0);
        }
    }
    let mut crosswalks = Vec::new();
    for (k, d) in dirs.iter().enumerate() {
        let n = d.perp();
        let w = bx;
        crosswalks.push(Crosswalk {
            id: k as i64 + 1,
            edge1: [*d * (bx + 1.0) - n * w, *d * (bx + 1.0) + n * w],
            edge2: [*d * (bx + 5.0) - n * w, *d * (bx + 5.0) + n * w],
        });
    }
    let mut ring = Vec::new();
    for d in dirs {
        let n = d.perp();
        ring.push(d * end - n * bx);
        ring.push(d * end + n * bx);
        ring.push((d + n) * bx);
    }
    let areas = vec![DrivableArea {
        id: 1,
        boundary: ring,
    }];
    RoadMap::new("builtin:four_way".into(), b.lanes, crosswalks, areas)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_maps_round_trip_through_av2_json() {
        for name in NAMES {
            let map = load(name).expect("builtin");
            let text = serde_json::to_string(&super::super::av2::to_json(&map)).expect("json");
            let back = super::super::av2::parse(&text, std::path::Path::new(name)).expect("parse");
            assert_eq!(back.lanes.len(), map.lanes.len());
            assert_eq!(back.crosswalks.len(), map.crosswalks.len());
            assert_eq!(back.drivable_areas.len(), map.drivable_areas.len());
            assert_eq!(back.lanes[3].successors, map.lanes[3].successors);
        }
    }

    #[test]
    fn straight_road_route_follows_the_eastbound_lane() {
        let map = load("straight_crosswalk").expect("builtin");
        let route = map
            .route_between(DVec2::new(10.0, -1.75), DVec2::new(190.0, -1.75))
            .expect("route");
        assert_eq!(route.lanes.len(), 4);
        assert!((route.path.length() - 180.0).abs() < 1e-6);
        assert!(map.crosswalks[0].contains(DVec2::new(100.0, 0.0)));
    }

    #[test]
    fn unknown_builtin_is_an_error() {
        assert!(load("moon_base").is_err());
    }
}

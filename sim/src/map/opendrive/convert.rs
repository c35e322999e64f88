//! [`OpenDrive`] → [`RoadMap`]: lane pieces of at most [`PIECE_M`] with successors from the lane,
//! road and junction links, neighbours, drivable areas per run of drivable lanes, crosswalks.

use std::collections::BTreeMap;

use glam::DVec2;

use super::{Contact, LaneDef, OpenDrive, Road, RoadLink, Rule};
use crate::map::{Crosswalk, DrivableArea, Lane, LaneType, RoadMap};

/// Longest lane piece (m): AV2 lane segments are tens of metres, and so are these.
pub const PIECE_M: f64 = 50.0;
/// Largest chord error of a sampled curve (m).
const CHORD_M: f64 = 0.005;

/// A lane of the lane graph, by OpenDRIVE lane type.
fn graph_type(kind: &str) -> Option<LaneType> {
    match kind {
        "driving" | "bidirectional" | "entry" | "exit" | "onRamp" | "offRamp"
        | "connectingRamp" | "HOV" | "taxi" | "slipLane" => Some(LaneType::Vehicle),
        "bus" => Some(LaneType::Bus),
        "biking" => Some(LaneType::Bike),
        _ => None,
    }
}

/// Part of the carriageway (drivable area), by OpenDRIVE lane type.
fn drivable(kind: &str) -> bool {
    graph_type(kind).is_some() || matches!(kind, "parking" | "shoulder" | "stop")
}

/// Whether lane `id` of `road` is driven along s.
fn forward(road: &Road, id: i32) -> bool {
    (id < 0) == (road.rule == Rule::Right)
}

type Key = (usize, usize, i32);

pub(super) fn road_map(d: &OpenDrive) -> RoadMap {
    let road_index: BTreeMap<&str, usize> = d
        .roads
        .iter()
        .enumerate()
        .map(|(i, r)| (r.id.as_str(), i))
        .collect();
    let mut lanes: Vec<Lane> = Vec::new();
    let mut pieces: BTreeMap<Key, Vec<usize>> = BTreeMap::new();
    let mut areas = Vec::new();
    for (ri, road) in d.roads.iter().enumerate() {
        for (si, sec) in road.sections.iter().enumerate() {
            let (s0, s1) = (sec.s, road.section_end(si));
            let n = ((s1 - s0) / PIECE_M).ceil().max(1.0) as usize;
            // Lanes left-outermost to right-outermost.
            let across: Vec<&LaneDef> = sec.left.iter().rev().chain(&sec.right).collect();
            for k in 0..n {
                let (a, b) = (
                    s0 + (s1 - s0) * k as f64 / n as f64,
                    s0 + (s1 - s0) * (k + 1) as f64 / n as f64,
                );
                let samples = samples(road, si, a, b);
                for l in &across {
                    let Some(lane_type) = graph_type(&l.kind) else {
                        continue;
                    };
                    let key = (ri, si, l.id);
                    let idx = lanes.len();
                    lanes.push(lane_piece(road, l.id, lane_type, &samples, idx as i64 + 1));
                    pieces.entry(key).or_default().push(idx);
                }
                areas.extend(area_runs(road, &across, &samples, areas.len()));
            }
        }
    }
    link(d, &road_index, &pieces, &mut lanes);
    let mut crosswalks = Vec::new();
    for road in &d.roads {
        for c in &road.crosswalks {
            crosswalks.push(crosswalk(c.corners, crosswalks.len() as i64 + 1));
        }
    }
    RoadMap::new(d.source.clone(), lanes, crosswalks, areas)
}

/// s values of one piece: its ends, every record start inside it, and curve or width samples.
fn samples(road: &Road, si: usize, a: f64, b: f64) -> Vec<f64> {
    let sec = &road.sections[si];
    let mut breaks = vec![a, b];
    breaks.extend(road.plan_view.0.iter().map(|g| g.s));
    breaks.extend(road.lane_offset.breaks());
    for l in sec.left.iter().chain(&sec.right) {
        breaks.extend(l.width.breaks().map(|x| x + sec.s));
    }
    breaks.retain(|&s| s >= a && s <= b);
    breaks.sort_by(f64::total_cmp);
    breaks.dedup_by(|x, y| (*x - *y).abs() < 1e-9);
    let linear = road.lane_offset.is_linear()
        && sec
            .left
            .iter()
            .chain(&sec.right)
            .all(|l| l.width.is_linear());
    let mut out = Vec::new();
    for w in breaks.windows(2) {
        let (lo, hi) = (w[0], w[1]);
        let mid = 0.5 * (lo + hi);
        let mut step: f64 = match road.plan_view.at(mid).and_then(|g| g.max_curvature()) {
            Some(k) if k < 1e-12 => f64::INFINITY,
            Some(k) => (8.0 * CHORD_M / k).sqrt().clamp(0.2, 2.0),
            None => 0.5,
        };
        if !linear {
            step = step.min(1.0);
        }
        let n = if step.is_finite() {
            ((hi - lo) / step).ceil().max(1.0) as usize
        } else {
            1
        };
        for i in 0..n {
            out.push(lo + (hi - lo) * i as f64 / n as f64);
        }
    }
    out.push(b);
    out
}

/// One lane piece over `samples`, in travel order.
fn lane_piece(road: &Road, id: i32, lane_type: LaneType, samples: &[f64], av2_id: i64) -> Lane {
    let mut centre = Vec::with_capacity(samples.len());
    let mut inner = Vec::with_capacity(samples.len());
    let mut outer = Vec::with_capacity(samples.len());
    for &s in samples {
        let (ti, to) = road.lane_t(id, s).unwrap_or((0.0, 0.0));
        inner.push(road.point(s, ti).0);
        outer.push(road.point(s, to).0);
        centre.push(road.point(s, 0.5 * (ti + to)).0);
    }
    if !forward(road, id) {
        for v in [&mut centre, &mut inner, &mut outer] {
            v.reverse();
        }
    }
    // Looking along travel, the centre lane (inner edge) is on the left under right-hand
    // traffic, on the right under left-hand traffic.
    let (left_boundary, right_boundary) = if road.rule == Rule::Right {
        (inner, outer)
    } else {
        (outer, inner)
    };
    Lane {
        id: av2_id,
        lane_type,
        is_intersection: road.junction.is_some(),
        centerline: centre,
        left_boundary,
        right_boundary,
        successors: Vec::new(),
        predecessors: Vec::new(),
        left_neighbor: None,
        right_neighbor: None,
    }
}

/// One drivable-area polygon per run of adjacent drivable lanes across the road.
fn area_runs(road: &Road, across: &[&LaneDef], samples: &[f64], first: usize) -> Vec<DrivableArea> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < across.len() {
        if !drivable(&across[i].kind) {
            i += 1;
            continue;
        }
        let mut j = i;
        while j + 1 < across.len() && drivable(&across[j + 1].kind) {
            j += 1;
        }
        // The run's highest t: the top lane's outer edge if it is left of the centre, else its
        // inner edge; the lowest t the other way round.
        let top = |s: f64| {
            let (ti, to) = road.lane_t(across[i].id, s).unwrap_or((0.0, 0.0));
            if across[i].id > 0 { to } else { ti }
        };
        let bottom = |s: f64| {
            let (ti, to) = road.lane_t(across[j].id, s).unwrap_or((0.0, 0.0));
            if across[j].id > 0 { ti } else { to }
        };
        let mut ring: Vec<DVec2> = samples.iter().map(|&s| road.point(s, top(s)).0).collect();
        ring.extend(samples.iter().rev().map(|&s| road.point(s, bottom(s)).0));
        out.push(DrivableArea {
            id: (first + out.len()) as i64 + 1,
            boundary: ring,
        });
        i = j + 1;
    }
    out
}

/// Successors (pieces in travel order; lane, road and junction links at section and road ends),
/// predecessors as their inverse, and same-direction neighbours.
fn link(
    d: &OpenDrive,
    road_index: &BTreeMap<&str, usize>,
    pieces: &BTreeMap<Key, Vec<usize>>,
    lanes: &mut [Lane],
) {
    let id_of = |i: usize| i as i64 + 1;
    let mut edges: Vec<(usize, usize)> = Vec::new();
    for (&(ri, si, lid), list) in pieces {
        let road = &d.roads[ri];
        let fwd = forward(road, lid);
        let travel: Vec<usize> = if fwd {
            list.clone()
        } else {
            list.iter().rev().copied().collect()
        };
        edges.extend(travel.windows(2).map(|w| (w[0], w[1])));
        let (Some(&last), Some(def)) = (travel.last(), lane_def(road, si, lid)) else {
            continue;
        };
        for target in next_lanes(d, road_index, ri, si, def, fwd) {
            let into = pieces.get(&target).and_then(|t| {
                let r = &d.roads[target.0];
                if forward(r, target.2) {
                    t.first()
                } else {
                    t.last()
                }
            });
            if let Some(&to) = into {
                edges.push((last, to));
            }
        }
        // Neighbours: the same piece of the adjacent lane on the same side.
        for (k, &idx) in list.iter().enumerate() {
            let side = lid.signum();
            let closer = pieces.get(&(ri, si, lid - side)).and_then(|v| v.get(k));
            let farther = pieces.get(&(ri, si, lid + side)).and_then(|v| v.get(k));
            let (left, right) = if road.rule == Rule::Right {
                (closer, farther)
            } else {
                (farther, closer)
            };
            lanes[idx].left_neighbor = left.map(|&i| id_of(i));
            lanes[idx].right_neighbor = right.map(|&i| id_of(i));
        }
    }
    edges.sort_unstable();
    edges.dedup();
    for (a, b) in edges {
        let (ia, ib) = (lanes[a].id, lanes[b].id);
        lanes[a].successors.push(ib);
        lanes[b].predecessors.push(ia);
    }
}

fn lane_def(road: &Road, si: usize, id: i32) -> Option<&LaneDef> {
    let sec = road.sections.get(si)?;
    sec.left.iter().chain(&sec.right).find(|l| l.id == id)
}

/// The (road, section, lane) keys traffic on `def` goes on to at its travel end.
fn next_lanes(
    d: &OpenDrive,
    road_index: &BTreeMap<&str, usize>,
    ri: usize,
    si: usize,
    def: &LaneDef,
    fwd: bool,
) -> Vec<Key> {
    let road = &d.roads[ri];
    let lane_link = if fwd { def.successor } else { def.predecessor };
    let inner_next = if fwd {
        (si + 1 < road.sections.len()).then_some(si + 1)
    } else {
        si.checked_sub(1)
    };
    if let Some(next) = inner_next {
        return lane_link.map(|l| vec![(ri, next, l)]).unwrap_or_default();
    }
    let enter = |rj: usize, contact: Contact, lane: i32| -> Option<Key> {
        let r = &d.roads[rj];
        // Entering at its start, the lane must run along s; at its end, against it.
        (forward(r, lane) == (contact == Contact::Start)).then(|| {
            let sec = if contact == Contact::Start {
                0
            } else {
                r.sections.len() - 1
            };
            (rj, sec, lane)
        })
    };
    let road_link = if fwd {
        &road.successor
    } else {
        &road.predecessor
    };
    match road_link {
        Some(RoadLink::Road(id, contact)) => lane_link
            .and_then(|l| enter(*road_index.get(id.as_str())?, *contact, l))
            .into_iter()
            .collect(),
        Some(RoadLink::Junction(j)) => d
            .junction(j)
            .into_iter()
            .flat_map(|j| &j.connections)
            .filter(|c| c.incoming == road.id)
            .flat_map(|c| {
                c.lane_links
                    .iter()
                    .filter(|(from, _)| *from == def.id)
                    .filter_map(move |&(_, to)| {
                        enter(*road_index.get(c.connecting.as_str())?, c.contact, to)
                    })
            })
            .collect(),
        None => Vec::new(),
    }
}

/// A crossing from four corners: its two long sides are the edges pedestrians walk along.
fn crosswalk(c: [DVec2; 4], id: i64) -> Crosswalk {
    let long_01 = c[0].distance(c[1]) + c[2].distance(c[3]);
    let long_12 = c[1].distance(c[2]) + c[3].distance(c[0]);
    if long_01 >= long_12 {
        Crosswalk {
            id,
            edge1: [c[0], c[1]],
            edge2: [c[3], c[2]],
        }
    } else {
        Crosswalk {
            id,
            edge1: [c[1], c[2]],
            edge2: [c[0], c[3]],
        }
    }
}

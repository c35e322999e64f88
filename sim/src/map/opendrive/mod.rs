//! ASAM OpenDRIVE road networks (`.xodr`): the file's roads, lanes and junctions, positions on them
//! (road / lane coordinates), and their conversion to the AV2 lane-graph model every run uses.
//!
//! The subset read: plan views of lines, arcs, spirals and parametric cubics; lane offsets; lane
//! sections with lane widths (cubic in s); lane and road links; junction connections; crosswalk
//! objects (outline or box). Elevation, superelevation and road marks do not matter in 2-D and are
//! skipped; `<poly3>` geometry, `<border>` lane records and other elements that would change where
//! a lane lies are refused with file:line:col. docs/opendrive.md has the mapping.

mod convert;
pub mod geometry;
mod read;

use std::path::Path;

use glam::DVec2;

use super::RoadMap;
use crate::error::SimError;
use crate::limits::{MAX_MAP_FILE_BYTES, read_text};
use geometry::{Piecewise, PlanView};

/// Traffic drives on the right (`RHT`, the default) or the left (`LHT`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rule {
    /// Right-hand traffic: lanes right of the reference line run along s.
    Right,
    /// Left-hand traffic: lanes left of the reference line run along s.
    Left,
}

/// Which end of a road a link reaches.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Contact {
    /// s = 0.
    Start,
    /// s = length.
    End,
}

/// A road's predecessor or successor.
#[derive(Clone, Debug, PartialEq)]
pub enum RoadLink {
    /// Another road, at one of its ends.
    Road(String, Contact),
    /// A junction.
    Junction(String),
}

/// One lane of a lane section.
#[derive(Clone, Debug)]
pub struct LaneDef {
    /// OpenDRIVE lane id (positive left of the reference line, negative right).
    pub id: i32,
    /// The lane's `type` (`driving`, `sidewalk`, `border`, …).
    pub kind: String,
    /// Width records, s relative to the section's start.
    pub width: Piecewise,
    /// The lane it continues, in the previous section or road.
    pub predecessor: Option<i32>,
    /// The lane that continues it, in the next section or road.
    pub successor: Option<i32>,
}

/// One `<laneSection>`.
#[derive(Clone, Debug)]
pub struct LaneSection {
    /// Start s (m).
    pub s: f64,
    /// Left lanes, id 1, 2, … (outwards).
    pub left: Vec<LaneDef>,
    /// Right lanes, id −1, −2, … (outwards).
    pub right: Vec<LaneDef>,
}

/// A crosswalk object: four corners in the world frame.
#[derive(Clone, Debug)]
pub struct CrosswalkObject {
    /// The object's id.
    pub id: String,
    /// Corners in outline order.
    pub corners: [DVec2; 4],
}

/// One `<road>`.
#[derive(Clone, Debug)]
pub struct Road {
    /// Road id.
    pub id: String,
    /// Reference-line length (m).
    pub length: f64,
    /// The junction the road belongs to (`None` for `-1`).
    pub junction: Option<String>,
    /// Driving side.
    pub rule: Rule,
    /// What precedes s = 0.
    pub predecessor: Option<RoadLink>,
    /// What follows s = length.
    pub successor: Option<RoadLink>,
    /// Reference line.
    pub plan_view: PlanView,
    /// Lateral offset of the centre lane from the reference line (m, in road s).
    pub lane_offset: Piecewise,
    /// Lane sections in s order.
    pub sections: Vec<LaneSection>,
    /// Crosswalk objects.
    pub crosswalks: Vec<CrosswalkObject>,
    /// How many other objects the road holds (skipped: street lamps, trees, …).
    pub other_objects: usize,
}

/// One junction connection: lanes of an incoming road linked to lanes of a connecting road.
#[derive(Clone, Debug)]
pub struct Connection {
    /// The road traffic comes from.
    pub incoming: String,
    /// The road inside the junction.
    pub connecting: String,
    /// The connecting road's end that touches the incoming road.
    pub contact: Contact,
    /// (incoming lane, connecting lane) pairs.
    pub lane_links: Vec<(i32, i32)>,
}

/// One `<junction>`.
#[derive(Clone, Debug)]
pub struct Junction {
    /// Junction id.
    pub id: String,
    /// Its connections.
    pub connections: Vec<Connection>,
}

/// A parsed OpenDRIVE file.
#[derive(Clone, Debug)]
pub struct OpenDrive {
    /// Where it came from.
    pub source: String,
    /// Roads in file order.
    pub roads: Vec<Road>,
    /// Junctions in file order.
    pub junctions: Vec<Junction>,
}

/// Loads an OpenDRIVE file as a road map.
pub fn load(path: &Path) -> Result<RoadMap, SimError> {
    Ok(OpenDrive::load(path)?.to_road_map())
}

impl OpenDrive {
    /// Reads and parses an OpenDRIVE file.
    pub fn load(path: &Path) -> Result<Self, SimError> {
        let text = read_text(path, MAX_MAP_FILE_BYTES)?;
        Self::parse(&text, path)
    }

    /// Parses OpenDRIVE XML; `path` names the source in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self, SimError> {
        read::parse(text, path)
    }

    /// The road with id `id`.
    pub fn road(&self, id: &str) -> Option<&Road> {
        self.roads.iter().find(|r| r.id == id)
    }

    /// The junction with id `id`.
    pub fn junction(&self, id: &str) -> Option<&Junction> {
        self.junctions.iter().find(|j| j.id == id)
    }

    /// The lane graph, drivable areas and crossings in the AV2 model.
    pub fn to_road_map(&self) -> RoadMap {
        convert::road_map(self)
    }

    /// World point and reference-line heading at road coordinates (`s`, `t`) of road `road`.
    pub fn road_pose(&self, road: &str, s: f64, t: f64) -> Result<(DVec2, f64), String> {
        Ok(self.road_holding(road, s)?.point(s, t))
    }

    /// Road `road`, which must hold `s`.
    fn road_holding(&self, road: &str, s: f64) -> Result<&Road, String> {
        let r = self
            .road(road)
            .ok_or_else(|| format!("no road `{road}` in {}", self.source))?;
        if !(-1e-6..=r.length + 1e-6).contains(&s) {
            return Err(format!("s = {s} m is off road `{road}` (0…{} m)", r.length));
        }
        Ok(r)
    }

    /// World point and the lane's travel heading at lane coordinates: `offset` (m, to the left of
    /// the lane's centre line, looking along s) from the centre of lane `lane` at `s`.
    pub fn lane_pose(
        &self,
        road: &str,
        lane: i32,
        s: f64,
        offset: f64,
    ) -> Result<(DVec2, f64), String> {
        let r = self.road_holding(road, s)?;
        let (inner, outer) = r
            .lane_t(lane, s)
            .ok_or_else(|| format!("road `{road}` has no lane {lane} at s = {s} m"))?;
        let (p, h) = r.point(s, 0.5 * (inner + outer) + offset);
        let along = (lane < 0) == (r.rule == Rule::Right);
        Ok((p, if along { h } else { h + std::f64::consts::PI }))
    }
}

impl Road {
    /// The lane section that holds `s`.
    pub fn section_at(&self, s: f64) -> Option<(usize, &LaneSection)> {
        let i = self.sections.partition_point(|x| x.s <= s + 1e-9);
        let i = i.checked_sub(1)?;
        Some((i, &self.sections[i]))
    }

    /// End s of section `i`.
    pub fn section_end(&self, i: usize) -> f64 {
        self.sections.get(i + 1).map_or(self.length, |x| x.s)
    }

    /// World point at (`s`, `t`) and the reference line's heading there.
    pub fn point(&self, s: f64, t: f64) -> (DVec2, f64) {
        let (p, h) = self.plan_view.pose(s);
        (p + DVec2::from_angle(h).perp() * t, h)
    }

    /// Lateral (t) bounds `(inner, outer)` of lane `lane` at `s`: inner toward the centre lane.
    pub fn lane_t(&self, lane: i32, s: f64) -> Option<(f64, f64)> {
        let (_, sec) = self.section_at(s)?;
        let ds = s - sec.s;
        let side = if lane > 0 { &sec.left } else { &sec.right };
        let sign = if lane > 0 { 1.0 } else { -1.0 };
        let mut t = self.lane_offset.at(s);
        for l in side {
            let w = l.width.at(ds).max(0.0);
            if l.id == lane {
                return Some((t, t + sign * w));
            }
            t += sign * w;
        }
        None
    }
}

#[cfg(test)]
mod tests;

//! AV2 static map JSON (`log_map_archive_*.json`): loading with element-level errors, and export.

use std::path::Path as FsPath;

use glam::DVec2;
use serde_json::{Map, Value, json};

use super::{Crosswalk, DrivableArea, Lane, LaneType, RoadMap};
use crate::error::SimError;
use crate::geometry::resample;
use crate::limits::{MAX_COORD_M, MAX_MAP_FILE_BYTES, MAX_POLYLINE_POINTS, coord_ok, read_text};

/// Loads an AV2 map file.
pub fn load(path: &FsPath) -> Result<RoadMap, SimError> {
    let text = read_text(path, MAX_MAP_FILE_BYTES)?;
    parse(&text, path)
}

/// Parses AV2 map JSON; `path` only names the source in errors.
pub fn parse(text: &str, path: &FsPath) -> Result<RoadMap, SimError> {
    let root: Value = serde_json::from_str(text).map_err(|e| SimError::Json {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let p = Parser { path };
    let root = p.object(&root, "")?;
    let mut lanes = Vec::new();
    for (key, v) in p.section(root, "lane_segments")? {
        lanes.push(p.lane(&format!("lane_segments.{key}"), v)?);
    }
    let mut crosswalks = Vec::new();
    for (key, v) in p.section(root, "pedestrian_crossings")? {
        crosswalks.push(p.crosswalk(&format!("pedestrian_crossings.{key}"), v)?);
    }
    let mut areas = Vec::new();
    for (key, v) in p.section(root, "drivable_areas")? {
        areas.push(p.area(&format!("drivable_areas.{key}"), v)?);
    }
    Ok(RoadMap::new(
        path.display().to_string(),
        lanes,
        crosswalks,
        areas,
    ))
}

struct Parser<'a> {
    path: &'a FsPath,
}

impl Parser<'_> {
    fn err(&self, element: &str, message: impl Into<String>) -> SimError {
        SimError::MapElement {
            path: self.path.to_path_buf(),
            element: if element.is_empty() {
                "(root)".into()
            } else {
                element.into()
            },
            message: message.into(),
        }
    }

    fn object<'v>(&self, v: &'v Value, at: &str) -> Result<&'v Map<String, Value>, SimError> {
        v.as_object()
            .ok_or_else(|| self.err(at, "expected an object"))
    }

    fn section<'v>(
        &self,
        root: &'v Map<String, Value>,
        name: &str,
    ) -> Result<&'v Map<String, Value>, SimError> {
        match root.get(name) {
            None => Err(self.err(name, "missing section")),
            Some(v) => self.object(v, name),
        }
    }

    fn field<'v>(
        &self,
        o: &'v Map<String, Value>,
        at: &str,
        name: &str,
    ) -> Result<&'v Value, SimError> {
        o.get(name)
            .ok_or_else(|| self.err(&format!("{at}.{name}"), "missing field"))
    }

    fn id(&self, o: &Map<String, Value>, at: &str, key: &str) -> Result<i64, SimError> {
        match o.get("id") {
            Some(v) => {
                let id = v
                    .as_i64()
                    .ok_or_else(|| self.err(&format!("{at}.id"), "expected an integer id"))?;
                if key != id.to_string() {
                    return Err(self.err(
                        &format!("{at}.id"),
                        format!("id {id} differs from its key \"{key}\""),
                    ));
                }
                Ok(id)
            }
            None => key
                .parse()
                .map_err(|_| self.err(at, "no `id` field and the key is not an integer")),
        }
    }

    fn points(&self, v: &Value, at: &str, min: usize) -> Result<Vec<DVec2>, SimError> {
        let arr = v
            .as_array()
            .ok_or_else(|| self.err(at, "expected an array of points"))?;
        if arr.len() < min {
            return Err(self.err(
                at,
                format!("expected at least {min} points, found {}", arr.len()),
            ));
        }
        if arr.len() > MAX_POLYLINE_POINTS {
            return Err(self.err(
                at,
                format!(
                    "{} points is over the limit of {MAX_POLYLINE_POINTS}",
                    arr.len()
                ),
            ));
        }
        arr.iter()
            .enumerate()
            .map(|(i, pt)| {
                let here = format!("{at}.{i}");
                let o = self.object(pt, &here)?;
                let x = o.get("x").and_then(Value::as_f64);
                let y = o.get("y").and_then(Value::as_f64);
                match (x, y) {
                    (Some(x), Some(y)) if coord_ok(x) && coord_ok(y) => Ok(DVec2::new(x, y)),
                    (Some(x), Some(y)) if x.is_finite() && y.is_finite() => Err(self.err(
                        &here,
                        format!("coordinate ({x}, {y}) is beyond ±{MAX_COORD_M} m"),
                    )),
                    _ => Err(self.err(&here, "expected finite numbers `x` and `y`")),
                }
            })
            .collect()
    }

    fn ids(&self, o: &Map<String, Value>, at: &str, name: &str) -> Result<Vec<i64>, SimError> {
        let here = format!("{at}.{name}");
        match o.get(name) {
            None | Some(Value::Null) => Ok(Vec::new()),
            Some(Value::Array(a)) => a
                .iter()
                .map(|v| {
                    v.as_i64()
                        .ok_or_else(|| self.err(&here, "expected integer lane ids"))
                })
                .collect(),
            Some(_) => Err(self.err(&here, "expected an array of lane ids")),
        }
    }

    fn opt_id(
        &self,
        o: &Map<String, Value>,
        at: &str,
        name: &str,
    ) -> Result<Option<i64>, SimError> {
        match o.get(name) {
            None | Some(Value::Null) => Ok(None),
            Some(v) => v
                .as_i64()
                .map(Some)
                .ok_or_else(|| self.err(&format!("{at}.{name}"), "expected an integer or null")),
        }
    }

    fn lane(&self, at: &str, v: &Value) -> Result<Lane, SimError> {
        let o = self.object(v, at)?;
        let key = at.rsplit('.').next().unwrap_or_default();
        let id = self.id(o, at, key)?;
        let left = self.points(
            self.field(o, at, "left_lane_boundary")?,
            &format!("{at}.left_lane_boundary"),
            2,
        )?;
        let right = self.points(
            self.field(o, at, "right_lane_boundary")?,
            &format!("{at}.right_lane_boundary"),
            2,
        )?;
        let centerline = match o.get("centerline") {
            Some(c) => self.points(c, &format!("{at}.centerline"), 2)?,
            None => midline(&left, &right),
        };
        let lane_type = match self.field(o, at, "lane_type")?.as_str() {
            Some("VEHICLE") => LaneType::Vehicle,
            Some("BIKE") => LaneType::Bike,
            Some("BUS") => LaneType::Bus,
            other => {
                return Err(self.err(
                    &format!("{at}.lane_type"),
                    format!("expected VEHICLE, BIKE or BUS, found {other:?}"),
                ));
            }
        };
        let is_intersection = match o.get("is_intersection") {
            None => false,
            Some(b) => b.as_bool().ok_or_else(|| {
                self.err(&format!("{at}.is_intersection"), "expected true or false")
            })?,
        };
        Ok(Lane {
            id,
            lane_type,
            is_intersection,
            centerline,
            left_boundary: left,
            right_boundary: right,
            successors: self.ids(o, at, "successors")?,
            predecessors: self.ids(o, at, "predecessors")?,
            left_neighbor: self.opt_id(o, at, "left_neighbor_id")?,
            right_neighbor: self.opt_id(o, at, "right_neighbor_id")?,
        })
    }

    fn crosswalk(&self, at: &str, v: &Value) -> Result<Crosswalk, SimError> {
        let o = self.object(v, at)?;
        let key = at.rsplit('.').next().unwrap_or_default();
        let id = self.id(o, at, key)?;
        let edge = |name: &str| -> Result<[DVec2; 2], SimError> {
            let here = format!("{at}.{name}");
            let pts = self.points(self.field(o, at, name)?, &here, 2)?;
            match pts.as_slice() {
                [a, b] => Ok([*a, *b]),
                _ => Err(self.err(
                    &here,
                    format!("expected exactly 2 points, found {}", pts.len()),
                )),
            }
        };
        Ok(Crosswalk {
            id,
            edge1: edge("edge1")?,
            edge2: edge("edge2")?,
        })
    }

    fn area(&self, at: &str, v: &Value) -> Result<DrivableArea, SimError> {
        let o = self.object(v, at)?;
        let key = at.rsplit('.').next().unwrap_or_default();
        let id = self.id(o, at, key)?;
        let boundary = self.points(
            self.field(o, at, "area_boundary")?,
            &format!("{at}.area_boundary"),
            3,
        )?;
        Ok(DrivableArea { id, boundary })
    }
}

/// Mid-line of two boundaries, both resampled to the larger point count.
fn midline(left: &[DVec2], right: &[DVec2]) -> Vec<DVec2> {
    let n = left.len().max(right.len()).max(2);
    let l = resample(left, n);
    let r = resample(right, n);
    l.iter().zip(&r).map(|(a, b)| (*a + *b) * 0.5).collect()
}

fn points_json(pts: &[DVec2]) -> Value {
    Value::Array(
        pts.iter()
            .map(|p| json!({"x": p.x, "y": p.y, "z": 0.0}))
            .collect(),
    )
}

/// The map as AV2 static-map JSON (lanes with centre lines, crossings, drivable areas).
pub fn to_json(map: &RoadMap) -> Value {
    let mut lanes = Map::new();
    for l in &map.lanes {
        lanes.insert(
            l.id.to_string(),
            json!({
                "id": l.id,
                "is_intersection": l.is_intersection,
                "lane_type": l.lane_type.as_str(),
                "centerline": points_json(&l.centerline),
                "left_lane_boundary": points_json(&l.left_boundary),
                "left_lane_mark_type": "NONE",
                "right_lane_boundary": points_json(&l.right_boundary),
                "right_lane_mark_type": "NONE",
                "successors": l.successors,
                "predecessors": l.predecessors,
                "left_neighbor_id": l.left_neighbor,
                "right_neighbor_id": l.right_neighbor,
            }),
        );
    }
    let mut crossings = Map::new();
    for c in &map.crosswalks {
        crossings.insert(
            c.id.to_string(),
            json!({"id": c.id, "edge1": points_json(&c.edge1), "edge2": points_json(&c.edge2)}),
        );
    }
    let mut areas = Map::new();
    for d in &map.drivable_areas {
        areas.insert(
            d.id.to_string(),
            json!({"id": d.id, "area_boundary": points_json(&d.boundary)}),
        );
    }
    json!({"drivable_areas": areas, "lane_segments": lanes, "pedestrian_crossings": crossings})
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_err(text: &str, expect: &str) {
        match parse(text, FsPath::new("bad.json")) {
            Ok(_) => panic!("expected an error containing `{expect}`"),
            Err(e) => {
                let msg = e.to_string();
                assert!(msg.contains("bad.json") && msg.contains(expect), "{msg}");
            }
        }
    }

    const LANE_OK: &str = r#""left_lane_boundary":[{"x":0,"y":1},{"x":10,"y":1}],
        "right_lane_boundary":[{"x":0,"y":-1},{"x":10,"y":-1}],"lane_type":"VEHICLE""#;

    #[test]
    fn malformed_maps_name_the_element() {
        check_err("{", "EOF");
        check_err(
            r#"{"lane_segments":{},"pedestrian_crossings":{}}"#,
            "drivable_areas",
        );
        check_err(
            r#"{"lane_segments":{"123":{"id":123,"centerline":[{"x":1}],"left_lane_boundary":[],"right_lane_boundary":[],"lane_type":"VEHICLE"}},"pedestrian_crossings":{},"drivable_areas":{}}"#,
            "lane_segments.123.left_lane_boundary",
        );
        check_err(
            &format!(
                r#"{{"lane_segments":{{"7":{{"id":7,{LANE_OK},"centerline":[{{"x":1,"y":2}},{{"x":"a","y":2}}]}}}},"pedestrian_crossings":{{}},"drivable_areas":{{}}}}"#
            ),
            "lane_segments.7.centerline.1",
        );
        check_err(
            &format!(
                r#"{{"lane_segments":{{"7":{{"id":7,{}}}}},"pedestrian_crossings":{{}},"drivable_areas":{{}}}}"#,
                LANE_OK.replace("VEHICLE", "TRAM")
            ),
            "lane_segments.7.lane_type",
        );
        check_err(
            &format!(
                r#"{{"lane_segments":{{"7":{{"id":8,{LANE_OK}}}}},"pedestrian_crossings":{{}},"drivable_areas":{{}}}}"#
            ),
            "lane_segments.7.id",
        );
        check_err(
            r#"{"lane_segments":{},"pedestrian_crossings":{"5":{"id":5,"edge1":[{"x":0,"y":0},{"x":1,"y":0},{"x":2,"y":0}],"edge2":[{"x":0,"y":1},{"x":1,"y":1}]}},"drivable_areas":{}}"#,
            "pedestrian_crossings.5.edge1",
        );
    }

    #[test]
    fn midline_is_used_when_centerline_is_absent() {
        let text = format!(
            r#"{{"lane_segments":{{"7":{{"id":7,{LANE_OK}}}}},"pedestrian_crossings":{{}},"drivable_areas":{{}}}}"#
        );
        let map = parse(&text, FsPath::new("m.json")).expect("parses");
        let c = &map.lanes[0].centerline;
        assert!(c.iter().all(|p| p.y.abs() < 1e-12) && c.len() == 2);
    }
}

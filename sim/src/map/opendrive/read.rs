//! OpenDRIVE XML → [`OpenDrive`], with file:line:col errors.

use std::path::Path;

use glam::DVec2;

use super::geometry::{Curve, Geometry, Piecewise, PlanView, Poly3};
use super::{
    Connection, Contact, CrosswalkObject, Junction, LaneDef, LaneSection, OpenDrive, Road,
    RoadLink, Rule,
};
use crate::error::SimError;
use crate::limits::{MAX_COORD_M, MAX_ROAD_LENGTH_M};
use crate::xml::{self, Node, XmlFile, child, children, elements};

pub(super) fn parse(text: &str, path: &Path) -> Result<OpenDrive, SimError> {
    let doc = xml::parse(text, path)?;
    let f = XmlFile { path, doc: &doc };
    let root = doc.root_element();
    if root.tag_name().name() != "OpenDRIVE" {
        return Err(f.err(
            root,
            "not an OpenDRIVE file (the root element is not <OpenDRIVE>)",
        ));
    }
    let mut roads = Vec::new();
    let mut junctions = Vec::new();
    let mut total = 0.0;
    for node in elements(root) {
        match node.tag_name().name() {
            "road" => {
                let r = road(&f, node)?;
                total += r.length;
                if total > 10.0 * MAX_ROAD_LENGTH_M {
                    return Err(f.err(
                        node,
                        format!(
                            "the roads add up to over {} km, the limit",
                            10.0 * MAX_ROAD_LENGTH_M / 1000.0
                        ),
                    ));
                }
                if roads.iter().any(|o: &Road| o.id == r.id) {
                    return Err(f.err(node, format!("a second road with id `{}`", r.id)));
                }
                roads.push(r);
            }
            "junction" => junctions.push(junction(&f, node)?),
            _ => {}
        }
    }
    if roads.is_empty() {
        return Err(f.err(root, "no <road>"));
    }
    let drive = OpenDrive {
        source: path.display().to_string(),
        roads,
        junctions,
    };
    check_links(&f, root, &drive)?;
    Ok(drive)
}

fn road(f: &XmlFile, node: Node) -> Result<Road, SimError> {
    let id = f.attr(node, "id")?.to_string();
    let length = f.f64(node, "length")?;
    if !(length > 0.0 && length <= MAX_ROAD_LENGTH_M) {
        return Err(f.err(
            node,
            format!("road `{id}`: length {length} m is not in (0, {MAX_ROAD_LENGTH_M}] m"),
        ));
    }
    let junction = match f.attr(node, "junction")? {
        "-1" => None,
        j => Some(j.to_string()),
    };
    let rule = match node.attribute("rule") {
        None | Some("RHT") => Rule::Right,
        Some("LHT") => Rule::Left,
        Some(other) => {
            return Err(f.err(node, format!("rule `{other}`: expected RHT or LHT")));
        }
    };
    let (mut predecessor, mut successor) = (None, None);
    if let Some(link) = child(node, "link") {
        if let Some(p) = child(link, "predecessor") {
            predecessor = Some(road_link(f, p)?);
        }
        if let Some(s) = child(link, "successor") {
            successor = Some(road_link(f, s)?);
        }
    }
    let pv = child(node, "planView").ok_or_else(|| f.err(node, "missing <planView>"))?;
    let plan_view = plan_view(f, pv)?;
    let lanes = child(node, "lanes").ok_or_else(|| f.err(node, "missing <lanes>"))?;
    let mut lane_offset = Vec::new();
    for o in children(lanes, "laneOffset") {
        lane_offset.push(poly3(f, o, "s")?);
    }
    let mut sections = Vec::new();
    for sec in children(lanes, "laneSection") {
        let s = lane_section(f, sec)?;
        if sections.last().is_some_and(|p: &LaneSection| s.s <= p.s) || s.s >= length {
            return Err(f.err(sec, format!("s = {} m is not after the previous section and before the road's end ({length} m)", s.s)));
        }
        sections.push(s);
    }
    if sections.first().is_none_or(|s| s.s > 1e-9) {
        return Err(f.err(lanes, "the first <laneSection> must start at s = 0"));
    }
    let mut road = Road {
        id,
        length,
        junction,
        rule,
        predecessor,
        successor,
        plan_view,
        lane_offset: Piecewise(lane_offset),
        sections,
        crosswalks: Vec::new(),
        other_objects: 0,
    };
    if let Some(objects) = child(node, "objects") {
        for o in children(objects, "object") {
            if o.attribute("type") == Some("crosswalk") {
                let c = crosswalk(f, o, &road)?;
                road.crosswalks.push(c);
            } else {
                road.other_objects += 1;
            }
        }
    }
    Ok(road)
}

fn road_link(f: &XmlFile, node: Node) -> Result<RoadLink, SimError> {
    let id = f.attr(node, "elementId")?.to_string();
    match f.attr(node, "elementType")? {
        "road" => Ok(RoadLink::Road(id, contact(f, node)?)),
        "junction" => Ok(RoadLink::Junction(id)),
        other => Err(f.err(
            node,
            format!("elementType `{other}`: expected road or junction"),
        )),
    }
}

fn contact(f: &XmlFile, node: Node) -> Result<Contact, SimError> {
    match f.attr(node, "contactPoint")? {
        "start" => Ok(Contact::Start),
        "end" => Ok(Contact::End),
        other => Err(f.err(
            node,
            format!("contactPoint `{other}`: expected start or end"),
        )),
    }
}

fn plan_view(f: &XmlFile, node: Node) -> Result<PlanView, SimError> {
    let mut out: Vec<Geometry> = Vec::new();
    for g in children(node, "geometry") {
        let s = f.f64(g, "s")?;
        let length = f.f64(g, "length")?;
        if length < 0.0 {
            return Err(f.err(g, format!("length {length} m is negative")));
        }
        if out.last().is_some_and(|p| s < p.s) {
            return Err(f.err(g, "geometry records must be in s order"));
        }
        let start = DVec2::new(f.f64(g, "x")?, f.f64(g, "y")?);
        let hdg = f.f64(g, "hdg")?;
        let shape = elements(g)
            .next()
            .ok_or_else(|| f.err(g, "no shape (line, arc, spiral, paramPoly3)"))?;
        let curve = match shape.tag_name().name() {
            "line" => Curve::Line,
            "arc" => Curve::Arc(curvature(f, shape, "curvature")?),
            "spiral" => Curve::Spiral(
                curvature(f, shape, "curvStart")?,
                curvature(f, shape, "curvEnd")?,
            ),
            "paramPoly3" => {
                let c = |n: &str| f.f64(shape, n);
                let normalized = match shape.attribute("pRange") {
                    None | Some("normalized") => true,
                    Some("arcLength") => false,
                    Some(o) => {
                        return Err(f.err(
                            shape,
                            format!("pRange `{o}`: expected arcLength or normalized"),
                        ));
                    }
                };
                Curve::ParamPoly3 {
                    u: [c("aU")?, c("bU")?, c("cU")?, c("dU")?],
                    v: [c("aV")?, c("bV")?, c("cV")?, c("dV")?],
                    normalized,
                }
            }
            other => {
                return Err(f.err(
                    shape,
                    format!(
                        "<{other}> geometry: not supported (line, arc, spiral, paramPoly3 are)"
                    ),
                ));
            }
        };
        out.push(Geometry {
            s,
            start,
            hdg,
            length,
            curve,
        });
    }
    if out.is_empty() {
        return Err(f.err(node, "no <geometry>"));
    }
    Ok(PlanView(out))
}

fn curvature(f: &XmlFile, node: Node, name: &str) -> Result<f64, SimError> {
    let k = f.f64(node, name)?;
    if k.abs() > 10.0 {
        return Err(f.err(node, format!("`{name}` = {k} 1/m: a radius under 0.1 m")));
    }
    Ok(k)
}

fn poly3(f: &XmlFile, node: Node, s_name: &str) -> Result<Poly3, SimError> {
    let coef = [
        f.f64(node, "a")?,
        f.f64(node, "b")?,
        f.f64(node, "c")?,
        f.f64(node, "d")?,
    ];
    Ok(Poly3 {
        s: f.f64(node, s_name)?,
        coef,
    })
}

fn lane_section(f: &XmlFile, node: Node) -> Result<LaneSection, SimError> {
    let s = f.f64(node, "s")?;
    let side = |name: &str, sign: i32| -> Result<Vec<LaneDef>, SimError> {
        let Some(side) = child(node, name) else {
            return Ok(Vec::new());
        };
        let mut lanes = Vec::new();
        for l in children(side, "lane") {
            lanes.push(lane(f, l)?);
        }
        lanes.sort_by_key(|l: &LaneDef| l.id.abs());
        for (i, l) in lanes.iter().enumerate() {
            if l.id != sign * (i as i32 + 1) {
                return Err(f.err(
                    side,
                    format!(
                        "<{name}> lanes must be numbered {}, {}, … without gaps; found {}",
                        sign,
                        2 * sign,
                        l.id
                    ),
                ));
            }
        }
        Ok(lanes)
    };
    Ok(LaneSection {
        s,
        left: side("left", 1)?,
        right: side("right", -1)?,
    })
}

fn lane(f: &XmlFile, node: Node) -> Result<LaneDef, SimError> {
    let id = f.i32(node, "id")?;
    if child(node, "border").is_some() {
        return Err(f.err(node, "<border> lane records: not supported (give <width>)"));
    }
    let mut width = Vec::new();
    for w in children(node, "width") {
        let rec = poly3(f, w, "sOffset")?;
        if width.last().is_some_and(|p: &Poly3| rec.s < p.s) {
            return Err(f.err(w, "width records must be in sOffset order"));
        }
        width.push(rec);
    }
    if width.is_empty() {
        return Err(f.err(node, format!("lane {id} has no <width>")));
    }
    let link = child(node, "link");
    let linked = |name: &str| -> Result<Option<i32>, SimError> {
        match link.and_then(|l| child(l, name)) {
            Some(n) => Ok(Some(f.i32(n, "id")?)),
            None => Ok(None),
        }
    };
    Ok(LaneDef {
        id,
        kind: f.attr(node, "type")?.to_string(),
        width: Piecewise(width),
        predecessor: linked("predecessor")?,
        successor: linked("successor")?,
    })
}

fn junction(f: &XmlFile, node: Node) -> Result<Junction, SimError> {
    let mut connections = Vec::new();
    for c in children(node, "connection") {
        let mut lane_links = Vec::new();
        for l in children(c, "laneLink") {
            lane_links.push((f.i32(l, "from")?, f.i32(l, "to")?));
        }
        connections.push(Connection {
            incoming: f.attr(c, "incomingRoad")?.to_string(),
            connecting: f.attr(c, "connectingRoad")?.to_string(),
            contact: contact(f, c)?,
            lane_links,
        });
    }
    Ok(Junction {
        id: f.attr(node, "id")?.to_string(),
        connections,
    })
}

/// A crosswalk from its outline (`cornerRoad` or `cornerLocal`, four corners) or its box
/// (`length` along the object's heading, `width` across).
fn crosswalk(f: &XmlFile, node: Node, road: &Road) -> Result<CrosswalkObject, SimError> {
    let id = f.attr(node, "id")?.to_string();
    let s = f.f64(node, "s")?;
    let t = f.f64(node, "t")?;
    let hdg = f.f64_or(node, "hdg", 0.0)?;
    let (origin, road_hdg) = road.point(s.clamp(0.0, road.length), t);
    let heading = road_hdg + hdg;
    let local = |u: f64, v: f64| origin + DVec2::from_angle(heading).rotate(DVec2::new(u, v));
    let outline = child(node, "outlines")
        .and_then(|o| child(o, "outline"))
        .or_else(|| child(node, "outline"));
    let corners: Vec<DVec2> = match outline {
        Some(o) => {
            let mut pts = Vec::new();
            for c in elements(o) {
                match c.tag_name().name() {
                    "cornerRoad" => {
                        let (p, _) =
                            road.point(f.f64(c, "s")?.clamp(0.0, road.length), f.f64(c, "dt")?);
                        pts.push(p);
                    }
                    "cornerLocal" => pts.push(local(f.f64(c, "u")?, f.f64(c, "v")?)),
                    other => {
                        return Err(f.err(
                            c,
                            format!("<{other}> in a crosswalk outline: not supported"),
                        ));
                    }
                }
            }
            pts
        }
        None => {
            let (l, w) = (f.f64(node, "length")? / 2.0, f.f64(node, "width")? / 2.0);
            vec![local(-l, -w), local(l, -w), local(l, w), local(-l, w)]
        }
    };
    let corners: [DVec2; 4] = corners.try_into().map_err(|c: Vec<DVec2>| {
        f.err(
            node,
            format!("crosswalk `{id}`: {} outline corners, expected 4", c.len()),
        )
    })?;
    if corners
        .iter()
        .any(|p| p.x.abs() > MAX_COORD_M || p.y.abs() > MAX_COORD_M)
    {
        return Err(f.err(
            node,
            format!("crosswalk `{id}` lies beyond the coordinate limit"),
        ));
    }
    Ok(CrosswalkObject { id, corners })
}

/// Every road and junction a link names exists.
fn check_links(f: &XmlFile, root: Node, d: &OpenDrive) -> Result<(), SimError> {
    let road_node = |id: &str| {
        children(root, "road")
            .find(|n| n.attribute("id") == Some(id))
            .unwrap_or(root)
    };
    for r in &d.roads {
        for link in [&r.predecessor, &r.successor].into_iter().flatten() {
            let missing = match link {
                RoadLink::Road(id, _) => d.road(id).is_none().then(|| format!("road `{id}`")),
                RoadLink::Junction(id) => {
                    d.junction(id).is_none().then(|| format!("junction `{id}`"))
                }
            };
            if let Some(what) = missing {
                return Err(f.err(
                    road_node(&r.id),
                    format!("road `{}` links to {what}, which is not in the file", r.id),
                ));
            }
        }
    }
    for j in &d.junctions {
        for c in &j.connections {
            for id in [&c.incoming, &c.connecting] {
                if d.road(id).is_none() {
                    let node = children(root, "junction")
                        .find(|n| n.attribute("id") == Some(j.id.as_str()))
                        .unwrap_or(root);
                    return Err(f.err(
                        node,
                        format!(
                            "junction `{}` connects road `{id}`, which is not in the file",
                            j.id
                        ),
                    ));
                }
            }
        }
    }
    Ok(())
}

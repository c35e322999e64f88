//! One concrete OpenSCENARIO file → crossloop scenario TOML.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crossloop_sim::map::opendrive::OpenDrive;
use crossloop_sim::xml::{self, Document, Node, XmlFile, child, children, elements};
use glam::DVec2;
use toml::{Table, Value};

use super::catalog::{self, CatalogTexts, declare, resolve};
use super::expr::Scope;
use super::{beside, file_err};
use crate::format::{Scenario, ScenarioError};

/// A converted scenario: its TOML and where it came from.
#[derive(Clone, Debug)]
pub struct Converted {
    /// The scenario's name.
    pub name: String,
    /// The parameter set it was made with (`NAME=VALUE,…`; empty for a plain file).
    pub variant: String,
    /// The crossloop scenario TOML (notes on what was accepted without effect as comments).
    pub toml: String,
}

impl Converted {
    /// The converted scenario, validated; errors name `source` (the `.xosc`).
    pub fn scenario(&self, source: &Path) -> Result<Scenario, ScenarioError> {
        let mut s = Scenario::parse(&self.toml, &converted_name(source))?;
        s.base_dir = source.parent().map(Path::to_path_buf).unwrap_or_default();
        s.variant = self.variant.clone();
        Ok(s)
    }
}

/// How errors in the converted TOML name it.
fn converted_name(source: &Path) -> PathBuf {
    PathBuf::from(format!("{} (converted)", source.display()))
}

/// An entity's kind and bounding box.
#[derive(Clone, Debug)]
struct Entity {
    name: String,
    pedestrian: bool,
    /// Bounding-box centre ahead of the reference point (m).
    center_x: f64,
    length: f64,
    width: f64,
}

/// A pose, with its lane coordinates when it was given by them.
#[derive(Clone, Debug)]
struct Pose {
    p: DVec2,
    h: f64,
    lane: Option<(String, i32, f64, f64)>,
}

/// A synchronised start: where the ego's reference point is (`master`) when the entity's is
/// `target_s` along its trajectory, reaching `speed` `steady_m` before it.
#[derive(Clone, Debug)]
struct Sync {
    master: Pose,
    target_s: f64,
    speed: f64,
    steady_m: f64,
}

/// What Init and the storyboard give an entity.
#[derive(Clone, Debug, Default)]
struct Plan {
    pose: Option<Pose>,
    speed: Option<f64>,
    trajectory: Option<Vec<DVec2>>,
    sync: Option<Sync>,
    /// A speed change that starts when the ego comes within a distance.
    go: Option<Go>,
}

/// A `SpeedAction` started by the ego's approach (`RelativeDistanceCondition`).
#[derive(Clone, Debug)]
struct Go {
    /// Distance at which it starts (m).
    distance: f64,
    /// Between the boxes (`freespace`) rather than the reference points.
    freespace: bool,
    /// Target speed (m/s).
    speed: f64,
    /// Distance over which the speed is reached from standing (m).
    accel_m: f64,
}

struct Ctx<'a, 'i> {
    f: XmlFile<'a, 'i>,
    docs: &'a [(PathBuf, Document<'a>)],
    scope: Scope,
    road: &'a OpenDrive,
    notes: Vec<String>,
}

/// The roads a file's variants name, each read once.
pub(super) type Roads = BTreeMap<PathBuf, OpenDrive>;

/// Converts the scenario file `path` (its text `text`) with parameters `set` in place of their
/// declared values; the variant is labelled by the parameters named in `shown`; its road comes
/// from `roads` (read into it the first time).
pub(super) fn convert_file(
    path: &Path,
    text: &str,
    set: &[(String, String)],
    shown: &[&str],
    roads: &mut Roads,
) -> Result<Converted, ScenarioError> {
    let doc = xml::parse(text, path).map_err(file_err)?;
    let f = XmlFile { path, doc: &doc };
    let root = doc.root_element();
    if root.tag_name().name() != "OpenSCENARIO" {
        return Err(file_err(f.err(root, "not an OpenSCENARIO file")));
    }
    if child(root, "ParameterValueDistribution").is_some() {
        return Err(file_err(
            f.err(root, "a parameter distribution of a parameter distribution"),
        ));
    }
    let mut scope = Scope::default();
    declare(f, root, &mut scope, set)?;
    for (name, _) in set {
        if !scope.has(name) {
            return Err(file_err(f.err(
                root,
                format!("the distribution sets `{name}`, which this file does not declare"),
            )));
        }
    }
    let texts = CatalogTexts::read(f, root, &scope)?;
    let docs = texts.parse()?;
    let logic = child(root, "RoadNetwork")
        .and_then(|r| child(r, "LogicFile"))
        .ok_or_else(|| file_err(f.err(root, "missing <RoadNetwork><LogicFile>")))?;
    let map_path = beside(path, &resolve(f, logic, "filepath", &scope)?);
    if !roads.contains_key(&map_path) {
        let road = OpenDrive::load(&map_path).map_err(|e| file_err(f.err(logic, e.to_string())))?;
        roads.insert(map_path.clone(), road);
    }
    let road = &roads[&map_path];
    let map_abs = std::fs::canonicalize(&map_path).unwrap_or(map_path);
    let mut cx = Ctx {
        f,
        docs: &docs,
        scope,
        road,
        notes: Vec::new(),
    };
    let entities = cx.entities(root)?;
    let story =
        child(root, "Storyboard").ok_or_else(|| file_err(f.err(root, "missing <Storyboard>")))?;
    let mut plans: BTreeMap<String, Plan> = BTreeMap::new();
    cx.init(story, &entities, &mut plans)?;
    cx.stories(story, &entities, &mut plans)?;
    let ego = entities
        .iter()
        .find(|e| e.name.eq_ignore_ascii_case("ego"))
        .ok_or_else(|| file_err(f.err(root, "no entity named `Ego` (the vehicle under test)")))?;
    let ego_plan = plans.get(&ego.name).cloned().unwrap_or_default();
    let duration = cx.duration(story, ego, &ego_plan, cx.catch_up(ego, &entities, &plans))?;
    let name = cx
        .scope
        .get("Scenario_ID")
        .map(str::to_string)
        .unwrap_or_else(|| {
            path.file_stem()
                .map_or("scenario".into(), |s| s.to_string_lossy().into_owned())
        });
    let table = cx.table(&name, &map_abs, duration, ego, &entities, &plans)?;
    let variant = set
        .iter()
        .filter(|(k, _)| shown.contains(&k.as_str()))
        .map(|(k, v)| {
            let shown = if v.contains('/') {
                Path::new(v)
                    .file_stem()
                    .map_or(v.clone(), |s| s.to_string_lossy().into_owned())
            } else {
                v.clone()
            };
            format!("{k}={shown}")
        })
        .collect::<Vec<_>>()
        .join(",");
    let mut toml_text = format!(
        "# Converted by `crossloop convert` from {}{}.\n",
        path.display(),
        if set.is_empty() {
            String::new()
        } else {
            let all: Vec<String> = set.iter().map(|(k, v)| format!("{k}={v}")).collect();
            format!(" with {}", all.join(", "))
        }
    );
    for n in &cx.notes {
        toml_text.push_str(&format!("# {n}\n"));
    }
    toml_text.push_str(&toml::to_string(&table).map_err(|e| file_err(f.err(root, e.to_string())))?);
    Ok(Converted {
        name,
        variant,
        toml: toml_text,
    })
}

impl<'a, 'i> Ctx<'a, 'i> {
    fn err(&self, f: XmlFile, node: Node, m: impl Into<String>) -> ScenarioError {
        file_err(f.err(node, m))
    }

    fn num(&self, f: XmlFile, node: Node, name: &str, scope: &Scope) -> Result<f64, ScenarioError> {
        let v = resolve(f, node, name, scope)?;
        f.number(node, name, &v).map_err(file_err)
    }

    fn num_or(
        &self,
        f: XmlFile,
        node: Node,
        name: &str,
        scope: &Scope,
        d: f64,
    ) -> Result<f64, ScenarioError> {
        if node.attribute(name).is_some() {
            self.num(f, node, name, scope)
        } else {
            Ok(d)
        }
    }

    fn entities(&self, root: Node) -> Result<Vec<Entity>, ScenarioError> {
        let f = self.f;
        let list =
            child(root, "Entities").ok_or_else(|| self.err(f, root, "missing <Entities>"))?;
        let mut out = Vec::new();
        for obj in children(list, "ScenarioObject") {
            let name = f.attr(obj, "name").map_err(file_err)?.to_string();
            let (ef, node, scope) = match child(obj, "CatalogReference") {
                Some(r) => catalog::entry(f, r, self.docs, &self.scope)?,
                None => {
                    let n = elements(obj)
                        .find(|n| {
                            matches!(n.tag_name().name(), "Vehicle" | "Pedestrian" | "MiscObject")
                        })
                        .ok_or_else(|| {
                            self.err(
                                f,
                                obj,
                                "expected a <CatalogReference>, <Vehicle> or <Pedestrian>",
                            )
                        })?;
                    (f, n, self.scope.clone())
                }
            };
            let pedestrian = match node.tag_name().name() {
                "Pedestrian" => true,
                "Vehicle" => {
                    let cat = node.attribute("vehicleCategory").unwrap_or("car");
                    if !matches!(cat, "car" | "van" | "truck" | "bus") {
                        return Err(self.err(ef, node, format!("entity `{name}`: a {cat}: not supported (crossloop has cars and pedestrians)")));
                    }
                    false
                }
                other => {
                    return Err(self.err(
                        ef,
                        node,
                        format!("entity `{name}`: <{other}>: not supported"),
                    ));
                }
            };
            let bb = child(node, "BoundingBox")
                .ok_or_else(|| self.err(ef, node, "missing <BoundingBox>"))?;
            let (c, d) = (
                child(bb, "Center").ok_or_else(|| self.err(ef, bb, "missing <Center>"))?,
                child(bb, "Dimensions").ok_or_else(|| self.err(ef, bb, "missing <Dimensions>"))?,
            );
            out.push(Entity {
                name,
                pedestrian,
                center_x: self.num(ef, c, "x", &scope)?,
                length: self.num(ef, d, "length", &scope)?,
                width: self.num(ef, d, "width", &scope)?,
            });
        }
        Ok(out)
    }

    /// A `<Position>`'s pose; `placed` holds the entities positioned so far (relative positions).
    fn position(
        &self,
        f: XmlFile,
        pos: Node,
        scope: &Scope,
        placed: &BTreeMap<String, Plan>,
    ) -> Result<Pose, ScenarioError> {
        let inner = elements(pos)
            .next()
            .ok_or_else(|| self.err(f, pos, "an empty <Position>"))?;
        let orientation = |base: f64| -> Result<f64, ScenarioError> {
            match child(inner, "Orientation") {
                None => Ok(base),
                Some(o) => {
                    let h = self.num_or(f, o, "h", scope, 0.0)?;
                    match o.attribute("type") {
                        Some("absolute") => Ok(h),
                        None | Some("relative") => Ok(base + h),
                        Some(t) => Err(self.err(f, o, format!("orientation type `{t}`"))),
                    }
                }
            }
        };
        let lane_pose =
            |road: String, lane: i32, s: f64, offset: f64| -> Result<Pose, ScenarioError> {
                let (p, h) = self
                    .road
                    .lane_pose(&road, lane, s, offset)
                    .map_err(|m| self.err(f, inner, m))?;
                Ok(Pose {
                    p,
                    h: orientation(h)?,
                    lane: Some((road, lane, s, offset)),
                })
            };
        match inner.tag_name().name() {
            "WorldPosition" => Ok(Pose {
                p: DVec2::new(self.num(f, inner, "x", scope)?, self.num(f, inner, "y", scope)?),
                h: self.num_or(f, inner, "h", scope, 0.0)?,
                lane: None,
            }),
            "LanePosition" => {
                let road = resolve(f, inner, "roadId", scope)?;
                let lane = self.num(f, inner, "laneId", scope)?;
                if lane.fract() != 0.0 {
                    return Err(self.err(f, inner, format!("laneId {lane} is not an integer")));
                }
                lane_pose(
                    road,
                    lane as i32,
                    self.num(f, inner, "s", scope)?,
                    self.num_or(f, inner, "offset", scope, 0.0)?,
                )
            }
            "RoadPosition" => {
                let road = resolve(f, inner, "roadId", scope)?;
                let (p, h) = self
                    .road
                    .road_pose(&road, self.num(f, inner, "s", scope)?, self.num(f, inner, "t", scope)?)
                    .map_err(|m| self.err(f, inner, m))?;
                Ok(Pose {
                    p,
                    h: orientation(h)?,
                    lane: None,
                })
            }
            "RelativeLanePosition" => {
                let of = resolve(f, inner, "entityRef", scope)?;
                if self.num_or(f, inner, "dLane", scope, 0.0)? != 0.0 {
                    return Err(self.err(f, inner, "dLane other than 0: not supported"));
                }
                if inner.attribute("dsLane").is_some() {
                    return Err(self.err(f, inner, "dsLane: not supported (give ds)"));
                }
                let Some((road, lane, s, _)) = placed
                    .get(&of)
                    .and_then(|p| p.pose.as_ref())
                    .and_then(|p| p.lane.clone())
                else {
                    return Err(self.err(f, inner, format!("`{of}` has no lane position (yet) to be relative to")));
                };
                lane_pose(
                    road,
                    lane,
                    s + self.num_or(f, inner, "ds", scope, 0.0)?,
                    self.num_or(f, inner, "offset", scope, 0.0)?,
                )
            }
            other => Err(self.err(f, inner, format!("<{other}>: not supported (WorldPosition, LanePosition, RoadPosition, RelativeLanePosition are)"))),
        }
    }

    /// The polyline of a `TrajectoryRef` (catalog reference or inline trajectory).
    fn trajectory(
        &self,
        f: XmlFile,
        node: Node,
        scope: &Scope,
    ) -> Result<Vec<DVec2>, ScenarioError> {
        let (tf, traj, tscope) = if let Some(r) = child(node, "CatalogReference") {
            catalog::entry(f, r, self.docs, scope)?
        } else if let Some(t) = child(node, "Trajectory") {
            let mut s = scope.clone();
            declare(f, t, &mut s, &[])?;
            (f, t, s)
        } else {
            return Err(self.err(f, node, "expected a <CatalogReference> or <Trajectory>"));
        };
        let shape = child(traj, "Shape")
            .and_then(|s| elements(s).next())
            .ok_or_else(|| self.err(tf, traj, "missing <Shape>"))?;
        if shape.tag_name().name() != "Polyline" {
            return Err(self.err(
                tf,
                shape,
                format!(
                    "<{}> trajectories: not supported (Polyline is)",
                    shape.tag_name().name()
                ),
            ));
        }
        let mut pts = Vec::new();
        for v in children(shape, "Vertex") {
            let pos = child(v, "Position").ok_or_else(|| self.err(tf, v, "missing <Position>"))?;
            pts.push(self.position(tf, pos, &tscope, &BTreeMap::new())?.p);
        }
        if pts.len() < 2 {
            return Err(self.err(tf, shape, "a trajectory needs two vertices or more"));
        }
        Ok(pts)
    }

    fn init(
        &mut self,
        story: Node,
        entities: &[Entity],
        plans: &mut BTreeMap<String, Plan>,
    ) -> Result<(), ScenarioError> {
        let f = self.f;
        let Some(actions) = child(story, "Init").and_then(|i| child(i, "Actions")) else {
            return Ok(());
        };
        for a in elements(actions) {
            match a.tag_name().name() {
                "GlobalAction" => {
                    let g = elements(a).next().ok_or_else(|| self.err(f, a, "empty"))?;
                    if g.tag_name().name() == "EnvironmentAction" {
                        self.notes.push("accepted without effect: EnvironmentAction (crossloop's perception has no weather or lighting model)".into());
                    } else {
                        return Err(self.err(
                            f,
                            g,
                            format!("<{}> in Init: not supported", g.tag_name().name()),
                        ));
                    }
                }
                "Private" => {
                    let who = resolve(f, a, "entityRef", &self.scope)?;
                    if !entities.iter().any(|e| e.name == who) {
                        return Err(self.err(f, a, format!("no entity `{who}`")));
                    }
                    for pa in children(a, "PrivateAction") {
                        let act = elements(pa)
                            .next()
                            .ok_or_else(|| self.err(f, pa, "empty"))?;
                        self.private_init(act, &who, plans)?;
                    }
                }
                other => return Err(self.err(f, a, format!("<{other}> in Init: not supported"))),
            }
        }
        Ok(())
    }

    fn private_init(
        &mut self,
        act: Node,
        who: &str,
        plans: &mut BTreeMap<String, Plan>,
    ) -> Result<(), ScenarioError> {
        let f = self.f;
        match act.tag_name().name() {
            "TeleportAction" => {
                let pos =
                    child(act, "Position").ok_or_else(|| self.err(f, act, "missing <Position>"))?;
                let pose = self.position(f, pos, &self.scope, plans)?;
                plans.entry(who.to_string()).or_default().pose = Some(pose);
            }
            "LongitudinalAction" => {
                let speed = child(act, "SpeedAction")
                    .and_then(|s| child(s, "SpeedActionTarget"))
                    .and_then(|t| child(t, "AbsoluteTargetSpeed"))
                    .ok_or_else(|| {
                        self.err(
                            f,
                            act,
                            "only a SpeedAction to an AbsoluteTargetSpeed is supported in Init",
                        )
                    })?;
                let v = self.num(f, speed, "value", &self.scope)?;
                plans.entry(who.to_string()).or_default().speed = Some(v);
            }
            "RoutingAction" => {
                let follow = child(act, "FollowTrajectoryAction").ok_or_else(|| {
                    self.err(
                        f,
                        act,
                        "only FollowTrajectoryAction is supported in a RoutingAction",
                    )
                })?;
                if let Some(t) = child(follow, "TimeReference").and_then(|t| child(t, "Timing")) {
                    return Err(self.err(
                        f,
                        t,
                        "a timed trajectory: not supported (TimeReference None is)",
                    ));
                }
                let r = child(follow, "TrajectoryRef")
                    .or_else(|| child(follow, "Trajectory").map(|_| follow))
                    .ok_or_else(|| self.err(f, follow, "missing <TrajectoryRef>"))?;
                let pts = self.trajectory(f, r, &self.scope)?;
                plans.entry(who.to_string()).or_default().trajectory = Some(pts);
            }
            other => return Err(self.err(f, act, format!("<{other}> in Init: not supported"))),
        }
        Ok(())
    }

    fn stories(
        &mut self,
        story: Node,
        entities: &[Entity],
        plans: &mut BTreeMap<String, Plan>,
    ) -> Result<(), ScenarioError> {
        let f = self.f;
        for s in children(story, "Story") {
            for act in children(s, "Act") {
                let act_name = act.attribute("name").unwrap_or("?").to_string();
                if let Some(t) = child(act, "StartTrigger")
                    && !self.static_trigger(f, t)?
                {
                    self.notes.push(format!("act `{act_name}` never starts with these parameters (its start condition is false)"));
                    continue;
                }
                if let Some(t) = child(act, "StopTrigger") {
                    return Err(self.err(f, t, "an act's StopTrigger: not supported"));
                }
                for group in children(act, "ManeuverGroup") {
                    let actors: Vec<String> = child(group, "Actors")
                        .into_iter()
                        .flat_map(|a| children(a, "EntityRef"))
                        .map(|e| resolve(f, e, "entityRef", &self.scope))
                        .collect::<Result<_, _>>()?;
                    for a in &actors {
                        if !entities.iter().any(|e| &e.name == a) {
                            return Err(self.err(f, group, format!("no entity `{a}`")));
                        }
                    }
                    for m in elements(group) {
                        match m.tag_name().name() {
                            "Actors" => {}
                            "Maneuver" => {
                                let scope = self.scope.clone();
                                self.maneuver(f, m, &scope, &actors, plans)?;
                            }
                            "CatalogReference" => {
                                let (mf, node, mut scope) =
                                    catalog::entry(f, m, self.docs, &self.scope)?;
                                // The catalog maneuver also sees the scenario's parameters.
                                for (k, v) in self.scope.pairs() {
                                    if !scope.has(k) {
                                        scope.set(k, v.to_string());
                                    }
                                }
                                self.maneuver(mf, node, &scope, &actors, plans)?;
                            }
                            other => {
                                return Err(self.err(f, m, format!("<{other}>: not supported")));
                            }
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// A start trigger of parameter conditions, decided now.
    fn static_trigger(&self, f: XmlFile, t: Node) -> Result<bool, ScenarioError> {
        let mut any = false;
        for g in children(t, "ConditionGroup") {
            let mut all = true;
            for c in children(g, "Condition") {
                let p = child(c, "ByValueCondition")
                    .and_then(|b| child(b, "ParameterCondition"))
                    .ok_or_else(|| self.err(f, c, "an act's start condition other than a ParameterCondition: not supported"))?;
                let name = f.attr(p, "parameterRef").map_err(file_err)?;
                let have = self
                    .scope
                    .get(name)
                    .ok_or_else(|| self.err(f, p, format!("parameter `{name}` is not declared")))?;
                let want = resolve(f, p, "value", &self.scope)?;
                let ord = match (have.parse::<f64>(), want.parse::<f64>()) {
                    (Ok(a), Ok(b)) => a.partial_cmp(&b),
                    _ => Some(have.cmp(want.as_str())),
                };
                let ok = match f.attr(p, "rule").map_err(file_err)? {
                    "equalTo" => ord == Some(std::cmp::Ordering::Equal),
                    "notEqualTo" => ord != Some(std::cmp::Ordering::Equal),
                    "greaterThan" => ord == Some(std::cmp::Ordering::Greater),
                    "lessThan" => ord == Some(std::cmp::Ordering::Less),
                    "greaterOrEqual" => ord != Some(std::cmp::Ordering::Less),
                    "lessOrEqual" => ord != Some(std::cmp::Ordering::Greater),
                    r => return Err(self.err(f, p, format!("rule `{r}`"))),
                };
                all &= ok;
            }
            any |= all;
        }
        Ok(any)
    }

    fn maneuver(
        &mut self,
        f: XmlFile,
        m: Node,
        scope: &Scope,
        actors: &[String],
        plans: &mut BTreeMap<String, Plan>,
    ) -> Result<(), ScenarioError> {
        let mut scope = scope.clone();
        declare(f, m, &mut scope, &[])?;
        for ev in children(m, "Event") {
            let name = ev.attribute("name").unwrap_or("?").to_string();
            let actions: Vec<Node> = children(ev, "Action")
                .map(|a| {
                    elements(a)
                        .next()
                        .ok_or_else(|| self.err(f, a, "an empty action"))
                })
                .collect::<Result<_, _>>()?;
            let bookkeeping = actions.iter().all(|a| {
                a.tag_name().name() == "GlobalAction" && child(*a, "VariableAction").is_some()
            });
            if bookkeeping {
                self.notes.push(format!("accepted without effect: event `{name}` sets variables for stop conditions (crossloop records collisions and speeds itself)"));
                continue;
            }
            let approach = match child(ev, "StartTrigger") {
                Some(t) => Some(self.approach(f, t, &scope, &name)?),
                None => None,
            };
            for a in actions {
                let inner = elements(a)
                    .next()
                    .ok_or_else(|| self.err(f, a, "an empty action"))?;
                match (a.tag_name().name(), inner.tag_name().name()) {
                    ("PrivateAction", "LongitudinalAction") if approach.is_some() => {
                        let (distance, freespace) = approach.unwrap_or_default();
                        let (speed, accel_m) = self.speed_change(f, inner, &scope)?;
                        for who in actors {
                            plans.entry(who.clone()).or_default().go = Some(Go {
                                distance,
                                freespace,
                                speed,
                                accel_m,
                            });
                        }
                    }
                    ("PrivateAction", "SynchronizeAction") if approach.is_none() => {
                        for who in actors {
                            let sync = self.sync(f, inner, &scope, plans)?;
                            plans.entry(who.clone()).or_default().sync = Some(sync);
                        }
                    }
                    ("PrivateAction", "AppearanceAction") => {
                        self.notes.push(format!(
                            "accepted without effect: AppearanceAction in event `{name}` (lights)"
                        ));
                    }
                    (_, other) => {
                        return Err(self.err(
                            f,
                            inner,
                            format!("<{other}> in event `{name}`: not supported"),
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// An event's start: the ego within a distance of the actor (one `RelativeDistanceCondition`,
    /// rule `lessThan`/`lessOrEqual`, longitudinal or Euclidean): (distance, freespace).
    fn approach(
        &self,
        f: XmlFile,
        t: Node,
        scope: &Scope,
        event: &str,
    ) -> Result<(f64, bool), ScenarioError> {
        let conds: Vec<Node> = children(t, "ConditionGroup")
            .flat_map(|g| children(g, "Condition"))
            .collect();
        let Some(&c) = conds.first() else {
            return Err(self.err(f, t, "an empty StartTrigger"));
        };
        let by = child(c, "ByEntityCondition");
        let cond = by
            .and_then(|b| child(b, "EntityCondition"))
            .or_else(|| child(c, "ByValueCondition"))
            .and_then(|x| elements(x).next());
        let kind = cond.map_or("?".to_string(), |n| n.tag_name().name().to_string());
        let unsupported = |node: Node, why: &str| {
            self.err(
                f,
                node,
                format!("{kind} in the StartTrigger of event `{event}`: not supported{why}"),
            )
        };
        let Some(rel) = cond.filter(|n| n.tag_name().name() == "RelativeDistanceCondition") else {
            return Err(unsupported(
                c,
                " (a RelativeDistanceCondition on the Ego is)",
            ));
        };
        if conds.len() > 1 {
            return Err(unsupported(t, ": one condition only"));
        }
        if self.num_or(f, c, "delay", scope, 0.0)? != 0.0 {
            return Err(unsupported(c, ": a delay"));
        }
        let triggering: Vec<String> = by
            .and_then(|b| child(b, "TriggeringEntities"))
            .into_iter()
            .flat_map(|t| children(t, "EntityRef"))
            .map(|e| resolve(f, e, "entityRef", scope))
            .collect::<Result<_, _>>()?;
        if triggering.len() != 1 || !triggering[0].eq_ignore_ascii_case("ego") {
            return Err(unsupported(c, ": only the Ego's approach"));
        }
        match f.attr(rel, "rule").map_err(file_err)? {
            "lessThan" | "lessOrEqual" => {}
            r => return Err(unsupported(rel, &format!(": rule `{r}`"))),
        }
        match rel
            .attribute("relativeDistanceType")
            .unwrap_or("euclidianDistance")
        {
            "longitudinal" | "euclidianDistance" => {}
            other => {
                return Err(unsupported(
                    rel,
                    &format!(": relativeDistanceType `{other}`"),
                ));
            }
        }
        let freespace = resolve(f, rel, "freespace", scope)? == "true";
        Ok((self.num(f, rel, "value", scope)?, freespace))
    }

    /// A `SpeedAction` to an absolute speed: (speed, distance to reach it from standing) for
    /// `step` (0) and `linear` dynamics over a time, a distance or a rate.
    fn speed_change(
        &self,
        f: XmlFile,
        act: Node,
        scope: &Scope,
    ) -> Result<(f64, f64), ScenarioError> {
        let sa = child(act, "SpeedAction")
            .ok_or_else(|| self.err(f, act, "only a SpeedAction is supported"))?;
        let target = child(sa, "SpeedActionTarget")
            .and_then(|t| child(t, "AbsoluteTargetSpeed"))
            .ok_or_else(|| self.err(f, sa, "only an AbsoluteTargetSpeed is supported"))?;
        let v = self.num(f, target, "value", scope)?;
        let dyn_ = child(sa, "SpeedActionDynamics")
            .ok_or_else(|| self.err(f, sa, "missing <SpeedActionDynamics>"))?;
        let x = self.num(f, dyn_, "value", scope)?;
        let accel_m = match (
            f.attr(dyn_, "dynamicsShape").map_err(file_err)?,
            f.attr(dyn_, "dynamicsDimension").map_err(file_err)?,
        ) {
            ("step", _) => 0.0,
            ("linear", "time") => 0.5 * v * x,
            ("linear", "distance") => x,
            ("linear", "rate") if x > 0.0 => v * v / (2.0 * x),
            (shape, dim) => {
                return Err(self.err(
                    f,
                    dyn_,
                    format!("{shape} speed dynamics over {dim}: not supported (step, linear are)"),
                ));
            }
        };
        Ok((v, accel_m))
    }

    fn sync(
        &self,
        f: XmlFile,
        s: Node,
        scope: &Scope,
        plans: &BTreeMap<String, Plan>,
    ) -> Result<Sync, ScenarioError> {
        let master_ref = resolve(f, s, "masterEntityRef", scope)?;
        if !master_ref.eq_ignore_ascii_case("ego") {
            return Err(self.err(
                f,
                s,
                format!("synchronised to `{master_ref}`: only to the Ego"),
            ));
        }
        let mpos = child(s, "TargetPositionMaster")
            .ok_or_else(|| self.err(f, s, "missing <TargetPositionMaster>"))?;
        let master = self.position(f, mpos, scope, plans)?;
        let tpos = child(s, "TargetPosition")
            .and_then(|t| child(t, "TrajectoryPosition"))
            .ok_or_else(|| self.err(f, s, "only a <TargetPosition> on the entity's trajectory (TrajectoryPosition) is supported"))?;
        let target_s = self.num(f, tpos, "s", scope)?;
        let fin = child(s, "FinalSpeed")
            .and_then(|x| child(x, "AbsoluteSpeed"))
            .ok_or_else(|| self.err(f, s, "only a <FinalSpeed> as <AbsoluteSpeed> is supported"))?;
        let speed = self.num(f, fin, "value", scope)?;
        let steady = child(fin, "TargetDistanceSteadyState")
            .ok_or_else(|| self.err(f, fin, "only <TargetDistanceSteadyState> is supported"))?;
        Ok(Sync {
            master,
            target_s,
            speed,
            steady_m: self.num(f, steady, "distance", scope)?,
        })
    }

    /// The run's length from the StopTrigger: the first group that fires at a known time.
    /// When the ego, holding its speed, reaches the last pedestrian that walks off ahead of it
    /// when it approaches (`Go`; CPLA): a collision there ends the file's run a second later.
    fn catch_up(
        &self,
        ego: &Entity,
        entities: &[Entity],
        plans: &BTreeMap<String, Plan>,
    ) -> Option<f64> {
        let ep = plans.get(&ego.name)?;
        let (epose, v) = (ep.pose.as_ref()?, ep.speed?);
        let dir = DVec2::from_angle(epose.h);
        let centre = epose.p + dir * ego.center_x;
        let mut last: Option<f64> = None;
        for ent in entities.iter().filter(|e| e.pedestrian) {
            let Some(plan) = plans.get(&ent.name) else {
                continue;
            };
            let (Some(go), Some(pose)) = (&plan.go, &plan.pose) else {
                continue;
            };
            let gap0 = (pose.p - centre).dot(dir) - 0.5 * (ego.length + ent.length);
            let along = if go.freespace {
                go.distance
            } else {
                go.distance - ego.center_x - 0.5 * (ego.length + ent.length)
            };
            if v <= 0.0 || gap0 < 0.0 || DVec2::from_angle(pose.h).dot(dir) <= 0.0 {
                continue;
            }
            let t_go = ((gap0 - along) / v).max(0.0);
            let walked = |t: f64| {
                let t = (t - t_go).max(0.0);
                let t_acc = if go.speed > 0.0 {
                    2.0 * go.accel_m / go.speed
                } else {
                    0.0
                };
                if t < t_acc {
                    0.5 * go.speed / t_acc * t * t
                } else {
                    go.accel_m + go.speed * (t - t_acc)
                }
            };
            let mut t = 0.0;
            while t < crossloop_sim::limits::MAX_DURATION_S && v * t < gap0 + walked(t) {
                t += 0.1;
            }
            if t < crossloop_sim::limits::MAX_DURATION_S {
                last = Some(last.map_or(t, |l: f64| l.max(t)));
            }
        }
        last
    }

    fn duration(
        &mut self,
        story: Node,
        ego: &Entity,
        plan: &Plan,
        catch_up: Option<f64>,
    ) -> Result<f64, ScenarioError> {
        let f = self.f;
        let t = child(story, "StopTrigger").ok_or_else(|| {
            self.err(
                f,
                story,
                "missing <StopTrigger>: crossloop runs a fixed duration",
            )
        })?;
        let mut best: Option<f64> = None;
        for g in children(t, "ConditionGroup") {
            // An AND group fires no earlier than its conditions at known times; one without any
            // (collision, standstill, speeds: what the run records anyway) sets no time.
            let mut group: Option<f64> = None;
            for c in children(g, "Condition") {
                let delay = self.num_or(f, c, "delay", &self.scope, 0.0)?;
                let cond = child(c, "ByEntityCondition")
                    .and_then(|b| child(b, "EntityCondition"))
                    .or_else(|| child(c, "ByValueCondition"))
                    .and_then(|x| elements(x).next())
                    .ok_or_else(|| self.err(f, c, "an empty condition"))?;
                let at = match cond.tag_name().name() {
                    "SimulationTimeCondition" => Some(self.num(f, cond, "value", &self.scope)?),
                    "TraveledDistanceCondition" => {
                        let v = plan.speed.filter(|v| *v > 0.0).ok_or_else(|| {
                            self.err(
                                f,
                                cond,
                                format!("`{}` has no initial speed to travel with", ego.name),
                            )
                        })?;
                        Some(self.num(f, cond, "value", &self.scope)? / v)
                    }
                    "CollisionCondition"
                    | "VariableCondition"
                    | "StandStillCondition"
                    | "SpeedCondition"
                    | "RelativeSpeedCondition" => None,
                    other => {
                        return Err(self.err(
                            f,
                            cond,
                            format!("{other} in the StopTrigger: not supported"),
                        ));
                    }
                };
                if let Some(a) = at {
                    group = Some(group.map_or(a + delay, |g: f64| g.max(a + delay)));
                }
            }
            if let Some(g) = group {
                best = Some(best.map_or(g, |b: f64| b.min(g)));
            }
        }
        let d = best.ok_or_else(|| self.err(f, t, "no condition group of the StopTrigger ends at a known time (SimulationTime or the ego's TraveledDistance): crossloop runs a fixed duration"))?;
        // A braking ego may stand still before its distance: the run goes on until it could
        // have stopped from its speed at 3 m/s², and a second more.
        let stop = plan.speed.unwrap_or(0.0) / 3.0 + 1.0;
        self.notes.push(format!("the StopTrigger's first group at a known time ends it at {d:.2} s; the run lasts {stop:.2} s longer (time for the ego to stop at 3 m/s², and 1 s); collision and standstill conditions are not needed (the run records them)"));
        let d = match catch_up {
            Some(t) if t + 1.0 > d => {
                self.notes.push(format!("the ego holding its speed reaches the target walking ahead at {t:.2} s: the run lasts until a second after that (the file's run ends a second after a collision), and the time to stop"));
                t + 1.0
            }
            _ => d,
        };
        Ok((((d + stop) * 10.0).ceil() / 10.0).max(1.0))
    }

    fn table(
        &self,
        name: &str,
        map: &Path,
        duration: f64,
        ego: &Entity,
        entities: &[Entity],
        plans: &BTreeMap<String, Plan>,
    ) -> Result<Table, ScenarioError> {
        let f = self.f;
        let root = f.doc.root_element();
        let xy = |p: DVec2| Value::Array(vec![Value::Float(round(p.x)), Value::Float(round(p.y))]);
        let plan_of = |e: &Entity| plans.get(&e.name).cloned().unwrap_or_default();
        let mut t = Table::new();
        t.insert("name".into(), name.into());
        t.insert("map".into(), map.display().to_string().into());
        t.insert("duration_s".into(), Value::Float(duration));
        let ep = plan_of(ego);
        let epose = ep
            .pose
            .clone()
            .ok_or_else(|| self.err(f, root, "the Ego has no TeleportAction in Init"))?;
        let speed = ep.speed.unwrap_or(0.0);
        let dir = DVec2::from_angle(epose.h);
        let mut e = Table::new();
        e.insert("start".into(), xy(epose.p + dir * ego.center_x));
        let reach = speed * duration + 50.0;
        let goal = match &epose.lane {
            Some((road, lane, s, offset)) => {
                let length = self.road.road(road).map_or(0.0, |r| r.length);
                let (_, road_h) = self
                    .road
                    .road_pose(road, *s, 0.0)
                    .map_err(|m| self.err(f, root, m))?;
                let s_goal = if (epose.h - road_h).cos() >= 0.0 {
                    (*s + reach).min(length)
                } else {
                    (*s - reach).max(0.0)
                };
                self.road
                    .lane_pose(road, *lane, s_goal, *offset)
                    .map_err(|m| self.err(f, root, m))?
                    .0
            }
            None => epose.p + dir * reach,
        };
        e.insert("goal".into(), xy(goal));
        e.insert("speed_kmh".into(), Value::Float(round(speed * 3.6)));
        e.insert("length_m".into(), Value::Float(ego.length));
        e.insert("width_m".into(), Value::Float(ego.width));
        t.insert("ego".into(), Value::Table(e));
        let mut peds = Vec::new();
        let mut obstacles = Vec::new();
        for ent in entities.iter().filter(|x| x.name != ego.name) {
            let plan = plan_of(ent);
            if ent.pedestrian {
                peds.push(Value::Table(
                    self.pedestrian(ent, &plan, ego, &ep, duration)?,
                ));
            } else {
                if plan.speed.is_some_and(|v| v != 0.0)
                    || plan.trajectory.is_some()
                    || plan.sync.is_some()
                {
                    return Err(self.err(
                        f,
                        root,
                        format!(
                            "vehicle `{}` moves: other moving vehicles are not supported yet",
                            ent.name
                        ),
                    ));
                }
                let pose = plan.pose.ok_or_else(|| {
                    self.err(
                        f,
                        root,
                        format!("vehicle `{}` has no TeleportAction in Init", ent.name),
                    )
                })?;
                let mut o = Table::new();
                o.insert(
                    "position".into(),
                    xy(pose.p + DVec2::from_angle(pose.h) * ent.center_x),
                );
                o.insert("kind".into(), "box".into());
                o.insert("length_m".into(), Value::Float(ent.length));
                o.insert("width_m".into(), Value::Float(ent.width));
                o.insert(
                    "heading_deg".into(),
                    Value::Float(round(pose.h.to_degrees().rem_euclid(360.0))),
                );
                obstacles.push(Value::Table(o));
            }
        }
        if !peds.is_empty() {
            t.insert("pedestrian".into(), Value::Array(peds));
        }
        if !obstacles.is_empty() {
            t.insert("obstacle".into(), Value::Array(obstacles));
            let mut p = Table::new();
            p.insert("occlusion".into(), true.into());
            t.insert("perception".into(), Value::Table(p));
        }
        if let Some(id) = self.scope.get("Scenario_ID") {
            let mut n = Table::new();
            n.insert("protocol".into(), id.into());
            t.insert("ncap".into(), Value::Table(n));
        }
        Ok(t)
    }

    fn pedestrian(
        &self,
        ent: &Entity,
        plan: &Plan,
        ego: &Entity,
        ego_plan: &Plan,
        duration: f64,
    ) -> Result<Table, ScenarioError> {
        let f = self.f;
        let root = f.doc.root_element();
        let pts = match (&plan.trajectory, &plan.go, &plan.pose) {
            (Some(t), _, _) => t.clone(),
            // Walking on along its heading, as far as it could in the run.
            (None, Some(go), Some(pose)) => {
                let reach = go.speed * duration + 10.0;
                vec![pose.p, pose.p + DVec2::from_angle(pose.h) * reach]
            }
            _ => {
                return Err(self.err(
                    f,
                    root,
                    format!(
                        "pedestrian `{}` has neither a trajectory (FollowTrajectoryAction in Init) nor a speed change",
                        ent.name
                    ),
                ));
            }
        };
        let mut p = Table::new();
        p.insert(
            "waypoints".into(),
            Value::Array(
                pts.iter()
                    .map(|q| Value::Array(vec![Value::Float(round(q.x)), Value::Float(round(q.y))]))
                    .collect(),
            ),
        );
        let mut size = Table::new();
        size.insert("length_m".into(), Value::Float(ent.length));
        size.insert("width_m".into(), Value::Float(ent.width));
        p.insert("size".into(), Value::Table(size));
        p.insert("motion".into(), "scripted".into());
        if let (None, Some(go)) = (&plan.sync, &plan.go) {
            let (Some(pose), Some(epose)) = (&plan.pose, ego_plan.pose.as_ref()) else {
                return Err(self.err(
                    f,
                    root,
                    format!(
                        "pedestrian `{}` and the Ego need a TeleportAction in Init",
                        ent.name
                    ),
                ));
            };
            let dir = DVec2::from_angle(epose.h);
            let ego_centre = epose.p + dir * ego.center_x;
            let lateral = (pose.p - ego_centre).dot(dir.perp());
            // Ego centre to pedestrian centre along the lane when the condition fires.
            let along = if go.freespace {
                go.distance + 0.5 * ego.length + 0.5 * ent.length
            } else {
                go.distance - ego.center_x
            };
            let mut start = Table::new();
            start.insert("when".into(), "ego_distance".into());
            start.insert(
                "distance_m".into(),
                Value::Float(round(along.hypot(lateral))),
            );
            p.insert("speed_kmh".into(), Value::Float(round(go.speed * 3.6)));
            p.insert("accel_distance_m".into(), Value::Float(round(go.accel_m)));
            p.insert("start".into(), Value::Table(start));
            return Ok(p);
        }
        let Some(sync) = &plan.sync else {
            let v = plan.speed.ok_or_else(|| {
                self.err(
                    f,
                    root,
                    format!(
                        "pedestrian `{}` has neither a SynchronizeAction nor a speed",
                        ent.name
                    ),
                )
            })?;
            p.insert("speed_kmh".into(), Value::Float(round(v * 3.6)));
            return Ok(p);
        };
        let dir = DVec2::from_angle(sync.master.h);
        let left = dir.perp();
        let target = along(&pts, sync.target_s);
        let lateral = |q: DVec2| (q - sync.master.p).dot(left);
        let cross = crossing(&pts, sync.master.p, dir).ok_or_else(|| {
            self.err(
                f,
                root,
                format!(
                    "pedestrian `{}`: its trajectory never crosses the Ego's path",
                    ent.name
                ),
            )
        })?;
        let front_gap = (cross - sync.master.p).dot(dir) - (ego.center_x + 0.5 * ego.length);
        let geometric = 50.0 + 100.0 * lateral(target) / ego.width;
        let pct = match self
            .scope
            .get("ImpactLocation")
            .and_then(|v| v.parse::<f64>().ok())
        {
            Some(il) => {
                let nearside = lateral(pts[0]) < 0.0;
                let pct = if nearside { il } else { 100.0 - il };
                if ((pct - geometric) * ego.width / 100.0).abs() > 0.1 {
                    return Err(self.err(f, root, format!("ImpactLocation {il} % puts the impact {:.2} m from where the SynchronizeAction's target position meets the Ego's front", ((pct - geometric) * ego.width / 100.0).abs())));
                }
                pct
            }
            None => geometric,
        };
        let accel = sync.target_s - sync.steady_m;
        if accel < 0.0 {
            return Err(self.err(
                f,
                root,
                format!(
                    "pedestrian `{}` reaches its final speed {} m before it starts",
                    ent.name, -accel
                ),
            ));
        }
        p.insert("speed_kmh".into(), Value::Float(round(sync.speed * 3.6)));
        p.insert("accel_distance_m".into(), Value::Float(round(accel)));
        let mut start = Table::new();
        start.insert("when".into(), "sync".into());
        start.insert("impact_pct".into(), Value::Float(round(pct)));
        start.insert("front_gap_m".into(), Value::Float(round(front_gap)));
        p.insert("start".into(), Value::Table(start));
        Ok(p)
    }
}

/// Rounded to a micrometre (stable TOML text).
fn round(v: f64) -> f64 {
    let r = (v * 1e6).round() / 1e6;
    if r == 0.0 { 0.0 } else { r }
}

/// The point `s` metres along polyline `pts` (clamped).
fn along(pts: &[DVec2], s: f64) -> DVec2 {
    let mut left = s.max(0.0);
    for w in pts.windows(2) {
        let len = w[0].distance(w[1]);
        if left <= len && len > 0.0 {
            return w[0].lerp(w[1], left / len);
        }
        left -= len;
    }
    pts.last().copied().unwrap_or_default()
}

/// Where polyline `pts` first crosses the line through `origin` along `dir`.
fn crossing(pts: &[DVec2], origin: DVec2, dir: DVec2) -> Option<DVec2> {
    let side = |q: DVec2| (q - origin).perp_dot(dir);
    pts.windows(2).find_map(|w| {
        let (a, b) = (side(w[0]), side(w[1]));
        (a.signum() != b.signum() || a == 0.0).then(|| {
            let t = if a == b { 0.0 } else { a / (a - b) };
            w[0].lerp(w[1], t)
        })
    })
}

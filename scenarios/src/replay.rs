//! Real logs in the loop: an AV2 motion-forecasting scenario replayed around the ego. Every track
//! is replayed at its logged steps (objects appear and disappear as logged); the ego starts at
//! the AV's first state on the lanes matched from the AV's path and is driven by the planner, or
//! replayed too. Logged vehicles and pedestrians can be handed to the simulator's models.

use std::path::{Path, PathBuf};

use crossloop_sim::agents::replay::{Handover, HandoverTo, LoggedPath, LoggedState, Replay};
use crossloop_sim::components::{AgentId, AgentKind};
use crossloop_sim::geometry::{Path as Polyline, boxes_overlap};
use crossloop_sim::map::RoadMap;
use crossloop_sim::record::CollisionRecord;
use crossloop_sim::tracks::av2::{self, ObjectType, Track, TrackLog};
use crossloop_sim::world::spawn::{EgoSpec, ReplaySpec, SpawnQueue, SpawnSpec};
use glam::DVec2;
use serde::{Deserialize, Serialize};

use crate::format::{ReplayAgents, ReplayEgo, ReplayEntry, Scenario, ScenarioError, kmh_to_mps};

/// Scenario names of replayed AV2 logs start with this (`av2/<scenario id>`).
pub const FAMILY_PREFIX: &str = "av2/";
/// The family a report groups a scenario under: every replayed AV2 log together (each is one
/// sample of real traffic), any other scenario under its own name.
pub fn family_group(name: &str) -> &str {
    if name.starts_with(FAMILY_PREFIX) {
        "av2 logs"
    } else {
        name
    }
}

/// Time between AV2 logged steps (s).
pub const AV2_STEP_S: f64 = 0.1;
/// A pedestrian counts as near the AV's path within this distance of a logged AV position (m).
pub const NEAR_ROUTE_M: f64 = 20.0;
/// A logged vehicle is handed to a driver once it moves faster than this (m/s).
const MOVING_MPS: f64 = 1.0;
/// Walking speed of a handed-over pedestrian that was never logged walking (m/s).
const DEFAULT_WALK_MPS: f64 = 1.3;
/// A logged speed above this counts as walking (m/s).
const WALKING_MPS: f64 = 0.3;

/// One logged track in the run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReplayedTrack {
    /// AV2 track id.
    pub track: String,
    /// AV2 object type (`vehicle`, `pedestrian`, …).
    pub object_type: String,
    /// The agent it became (`None`: one logged state, nothing to replay).
    pub id: Option<AgentId>,
    /// First and last logged step.
    pub steps: [i64; 2],
    /// Tick from which a model moves it instead of the log (`None`: replayed throughout).
    pub handover_tick: Option<u64>,
}

/// What a run replayed from a log.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReplayReport {
    /// The parquet file.
    pub log: String,
    /// The log's scenario id.
    pub scenario_id: String,
    /// The log's city, when the file says.
    pub city: Option<String>,
    /// Where the ego came from.
    pub ego: ReplayEgo,
    /// What moved the other agents.
    pub agents: ReplayAgents,
    /// Logged time span (s).
    pub span_s: f64,
    /// Lanes matched from the AV's logged path (the ego's route).
    pub ego_route_lanes: Vec<i64>,
    /// Pedestrian tracks within 20 m of a logged AV position.
    pub pedestrians_near_route: usize,
    /// Every track but the AV's, in file order.
    pub tracks: Vec<ReplayedTrack>,
    /// Collisions of the ego with an agent that was being replayed (it could not yield).
    pub ego_collisions_with_replayed: usize,
    /// Where the logged boxes themselves overlap (the data's own collisions; the AV's only when
    /// it is replayed), tick by the run's convention.
    pub logged_overlaps: Vec<LoggedOverlap>,
}

/// Two logged boxes that start to overlap (pedestrian pairs excepted, as in the physics).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct LoggedOverlap {
    /// Tick whose recorded state (the logged step after it) first overlaps.
    pub tick: u64,
    /// Smaller agent id.
    pub a: AgentId,
    /// Larger agent id.
    pub b: AgentId,
}

/// Onsets of overlap between logged boxes at the logged steps each track is recorded at (all
/// but its first), for the tracks `ids` (index into `log.tracks` → agent) with the footprints
/// they are given; AV2 steps are ticks at dt = 0.1 s.
fn logged_overlaps(log: &TrackLog, first: i64, ids: &[(usize, AgentId)]) -> Vec<LoggedOverlap> {
    let half = |t: ObjectType| {
        let f = t.footprint();
        DVec2::new(0.5 * f.length_m, 0.5 * f.width_m)
    };
    let reach = |t: ObjectType| half(t).length();
    let mut touching: std::collections::BTreeSet<(AgentId, AgentId)> = Default::default();
    let mut out = Vec::new();
    let Some((_, last)) = log.steps() else {
        return out;
    };
    for step in first + 1..=last {
        let here: Vec<(AgentId, ObjectType, &av2::TrackState)> = ids
            .iter()
            .filter_map(|&(i, id)| {
                let t = &log.tracks[i];
                let s = t.at(step)?;
                (t.states[0].timestep < step).then_some((id, t.object_type, s))
            })
            .collect();
        let mut now = std::collections::BTreeSet::new();
        for (i, (a, ta, sa)) in here.iter().enumerate() {
            for (b, tb, sb) in &here[i + 1..] {
                if *ta == ObjectType::Pedestrian && *tb == ObjectType::Pedestrian {
                    continue;
                }
                if sa.position.distance(sb.position) > reach(*ta) + reach(*tb) {
                    continue;
                }
                let overlap = boxes_overlap(
                    (sa.position, sa.heading_rad, half(*ta)),
                    (sb.position, sb.heading_rad, half(*tb)),
                );
                if overlap {
                    let pair = (*a.min(b), *a.max(b));
                    if !touching.contains(&pair) {
                        out.push(LoggedOverlap {
                            tick: (step - first - 1) as u64,
                            a: pair.0,
                            b: pair.1,
                        });
                    }
                    now.insert(pair);
                }
            }
        }
        touching = now;
    }
    out.sort_by_key(|o| (o.tick, o.a, o.b));
    out
}

impl ReplayReport {
    /// Counts the ego's collisions with agents that were replayed when they happened.
    pub fn count_collisions(&mut self, collisions: &[CollisionRecord]) {
        let replayed_at = |id: AgentId, tick: u64| {
            self.tracks
                .iter()
                .any(|t| t.id == Some(id) && t.handover_tick.is_none_or(|h| h > tick))
        };
        self.ego_collisions_with_replayed = collisions
            .iter()
            .filter(|c| c.ego_involved)
            .filter(|c| {
                let other = if c.a_kind == AgentKind::Ego { c.b } else { c.a };
                replayed_at(other, c.tick)
            })
            .count();
    }
}

/// The highest logged speed of a track (m/s).
fn top_speed(t: &Track) -> f64 {
    t.states
        .iter()
        .map(|s| s.velocity_mps.length())
        .fold(0.0, f64::max)
}

/// A track's logged path, steps counted from the log's first step.
fn logged_path(track: &Track, first_step: i64) -> Option<LoggedPath> {
    let steps: Vec<(i64, LoggedState)> = track
        .states
        .iter()
        .map(|s| {
            (
                s.timestep - first_step,
                LoggedState {
                    position: s.position,
                    heading_rad: s.heading_rad,
                    velocity_mps: s.velocity_mps,
                },
            )
        })
        .collect();
    LoggedPath::from_steps(AV2_STEP_S, &steps)
}

/// `route` started at `p` (the agent's own position, not its projection on the lane).
fn from_point(p: DVec2, route: &Polyline) -> Polyline {
    let mut points = vec![p];
    points.extend(route.after(1.0).points);
    Polyline::new(points)
}

/// The log file of `entry`, resolved against the scenario's folder.
pub fn log_path(scenario: &Scenario, entry: &ReplayEntry) -> PathBuf {
    let p = PathBuf::from(&entry.log);
    if p.is_absolute() {
        p
    } else {
        scenario.base_dir.join(p)
    }
}

/// Pedestrian tracks with a logged position within 20 m of a logged AV position.
pub fn pedestrians_near(log: &TrackLog) -> usize {
    let Some(av) = log.av() else { return 0 };
    log.tracks
        .iter()
        .filter(|t| t.object_type == ObjectType::Pedestrian)
        .filter(|t| {
            t.states.iter().any(|s| {
                av.states
                    .iter()
                    .any(|a| a.position.distance(s.position) <= NEAR_ROUTE_M)
            })
        })
        .count()
}

/// Loads the log of `entry`, checks it against `map` (the scenario's map, from `map_path`),
/// and queues the ego and every track; returns what was replayed and the ego.
pub fn queue(
    scenario: &Scenario,
    entry: &ReplayEntry,
    map: &RoadMap,
    map_path: &Path,
    queue: &mut SpawnQueue,
) -> Result<(ReplayReport, EgoSpec), ScenarioError> {
    let path = log_path(scenario, entry);
    let file = |e| ScenarioError::File(e);
    let log = av2::load(&path).map_err(file)?;
    av2::check_map(&path, &log, map_path, map).map_err(file)?;
    let invalid = |m: String| ScenarioError::Invalid {
        path: path.clone(),
        line_col: None,
        field: "replay.log".into(),
        message: m,
    };
    let (first, last) = log.steps().ok_or_else(|| invalid("no tracks".into()))?;
    let near = pedestrians_near(&log);
    if near < entry.min_pedestrians {
        return Err(ScenarioError::Skipped {
            path: path.clone(),
            reason: format!(
                "{near} pedestrians within {NEAR_ROUTE_M} m of the AV's path (min_pedestrians = {})",
                entry.min_pedestrians
            ),
        });
    }
    let av = log
        .av()
        .ok_or_else(|| invalid("no `AV` track: the ego starts where the AV does".into()))?;
    let av_path = logged_path(av, first).ok_or_else(|| invalid("`AV` track is empty".into()))?;
    let av_states: Vec<(DVec2, f64)> = av
        .states
        .iter()
        .map(|s| (s.position, s.heading_rad))
        .collect();
    let route = map.match_route(&av_states).ok_or_else(|| {
        invalid(format!(
            "the AV's logged path lies on no vehicle lane of {} (in its direction)",
            map.source
        ))
    })?;
    let av0 = av.states[0];
    let heading = DVec2::from_angle(av0.heading_rad);
    let ego_path = from_point(av0.position, &route.path);
    let sim = |source| ScenarioError::Sim {
        path: path.clone(),
        source,
    };
    let mut ego = EgoSpec {
        path: ego_path,
        speed_mps: av0.velocity_mps.dot(heading).max(0.0),
        target_speed_mps: entry.target_speed_kmh.map_or(top_speed(av), kmh_to_mps),
        footprint: ObjectType::Vehicle.footprint(),
        replay: None,
    };
    if entry.ego == ReplayEgo::Log {
        ego.replay = Some(Replay {
            path: av_path,
            handover: None,
        });
    }
    let ego_id = queue.push(0, SpawnSpec::Ego(ego.clone())).map_err(sim)?;
    let dt = scenario.dt_s;
    let from_tick = (entry.reactive_from_s / dt - 1e-9).ceil().max(0.0) as u64;
    let mut tracks = Vec::new();
    let mut ids: Vec<(usize, AgentId)> = Vec::new();
    if entry.ego == ReplayEgo::Log
        && let Some(i) = log.tracks.iter().position(|t| t.id == "AV")
    {
        ids.push((i, ego_id));
    }
    for (index, t) in log.tracks.iter().enumerate().filter(|(_, t)| t.id != "AV") {
        let logged = logged_path(t, first);
        let spawn = logged.as_ref().and_then(|p| p.spawn_tick(dt));
        let mut record = ReplayedTrack {
            track: t.id.clone(),
            object_type: t.object_type.name().into(),
            id: None,
            steps: [
                t.states.first().map_or(0, |s| s.timestep),
                t.states.last().map_or(0, |s| s.timestep),
            ],
            handover_tick: None,
        };
        if let (Some(logged), Some(spawn)) = (logged, spawn) {
            let handover = handover(t, first, entry.agents, from_tick.max(spawn), dt, map);
            record.handover_tick = handover.as_ref().map(|h| h.tick);
            let spec = ReplaySpec {
                kind: t.object_type.agent_kind(),
                footprint: t.object_type.footprint(),
                replay: Replay {
                    path: logged,
                    handover,
                },
            };
            let id = queue.push(spawn, SpawnSpec::Replayed(spec)).map_err(sim)?;
            if record.handover_tick.is_none() {
                ids.push((index, id));
            }
            record.id = Some(id);
        }
        tracks.push(record);
    }
    let report = ReplayReport {
        log: path.display().to_string(),
        scenario_id: log.scenario_id.clone(),
        city: log.city.clone(),
        ego: entry.ego,
        agents: entry.agents,
        span_s: (last - first) as f64 * AV2_STEP_S,
        ego_route_lanes: route.lanes,
        pedestrians_near_route: near,
        tracks,
        ego_collisions_with_replayed: 0,
        logged_overlaps: logged_overlaps(&log, first, &ids),
    };
    Ok((report, ego))
}

/// The hand-over of track `t` under `agents`, not before tick `from_tick`: a pedestrian walks at
/// its mean logged walking speed, along the sidewalk for its logged length when it walks off the
/// road, else to its last logged position ([`HandoverTo::Walker`]); a vehicle, bus or motorcycle
/// drives its matched lanes from the first step it moves (one that never moves, or moves off
/// the lanes, stays replayed).
fn handover(
    t: &Track,
    first_step: i64,
    agents: ReplayAgents,
    from_tick: u64,
    dt: f64,
    map: &RoadMap,
) -> Option<Handover> {
    let step_of_tick = |k: u64| (k as f64 * dt / AV2_STEP_S).ceil() as i64 + first_step;
    match (agents, t.object_type) {
        (ReplayAgents::Reactive, ObjectType::Pedestrian) => {
            let walking: Vec<f64> = t
                .states
                .iter()
                .map(|s| s.velocity_mps.length())
                .filter(|v| *v > WALKING_MPS)
                .collect();
            let speed = if walking.is_empty() {
                DEFAULT_WALK_MPS
            } else {
                walking.iter().sum::<f64>() / walking.len() as f64
            };
            let from = step_of_tick(from_tick);
            let ahead: Vec<DVec2> = t
                .states
                .iter()
                .filter(|s| s.timestep >= from)
                .map(|s| s.position)
                .collect();
            Some(Handover {
                tick: from_tick,
                to: HandoverTo::Walker {
                    destination: t.states.last()?.position,
                    speed_mps: speed.clamp(0.5, 2.5),
                    walk_m: ahead.windows(2).map(|w| w[0].distance(w[1])).sum(),
                },
            })
        }
        (
            ReplayAgents::Reactive | ReplayAgents::ReactiveVehicles,
            ObjectType::Vehicle | ObjectType::Bus | ObjectType::Motorcyclist,
        ) => {
            let from = step_of_tick(from_tick);
            let i = t
                .states
                .iter()
                .position(|s| s.timestep >= from && s.velocity_mps.length() > MOVING_MPS)?;
            let rest: Vec<(DVec2, f64)> = t.states[i..]
                .iter()
                .map(|s| (s.position, s.heading_rad))
                .collect();
            let route = map.match_route(&rest)?;
            let tick = (((t.states[i].timestep - first_step) as f64 * AV2_STEP_S) / dt - 1e-9)
                .ceil()
                .max(from_tick as f64) as u64;
            Some(Handover {
                tick,
                to: HandoverTo::Driver {
                    path: from_point(t.states[i].position, &route.path),
                    desired_speed_mps: top_speed(t),
                },
            })
        }
        _ => None,
    }
}

/// The AV2 map beside `parquet`: the one `log_map_archive_*.json` in its folder.
pub fn map_beside(parquet: &Path) -> Result<PathBuf, ScenarioError> {
    let dir = parquet.parent().unwrap_or(Path::new("."));
    let io = |source| {
        ScenarioError::File(crossloop_sim::SimError::Io {
            path: dir.to_path_buf(),
            source,
        })
    };
    let mut maps: Vec<PathBuf> = std::fs::read_dir(if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    })
    .map_err(io)?
    .filter_map(|e| e.ok().map(|e| e.path()))
    .filter(|p| {
        p.file_name().is_some_and(|n| {
            let n = n.to_string_lossy();
            n.starts_with("log_map_archive_") && n.ends_with(".json")
        })
    })
    .collect();
    maps.sort();
    match maps.len() {
        1 => Ok(maps.remove(0)),
        n => Err(ScenarioError::Invalid {
            path: parquet.to_path_buf(),
            line_col: None,
            field: "map".into(),
            message: format!(
                "{n} `log_map_archive_*.json` files beside it in {}; pass the map with --map",
                dir.display()
            ),
        }),
    }
}

/// The closed-loop scenario of an AV2 scenario parquet on `map` (default: the map beside it),
/// running the whole log with the planner ego and logged agents.
pub fn scenario_for(parquet: &Path, map: Option<&Path>) -> Result<Scenario, ScenarioError> {
    let log = av2::load(parquet).map_err(ScenarioError::File)?;
    let map = match map {
        Some(m) => m.to_path_buf(),
        None => map_beside(parquet)?,
    };
    let (first, last) = log.steps().unwrap_or((0, 0));
    let span_s = ((last - first) as f64 * AV2_STEP_S).max(AV2_STEP_S);
    let abs = |p: &Path| {
        std::fs::canonicalize(p)
            .or_else(|_| std::path::absolute(p))
            .unwrap_or_else(|_| p.to_path_buf())
    };
    let mut t = toml::Table::new();
    let id = if log.scenario_id.is_empty() {
        parquet
            .file_stem()
            .map_or_else(String::new, |s| s.to_string_lossy().into_owned())
    } else {
        log.scenario_id.clone()
    };
    t.insert("name".into(), format!("{FAMILY_PREFIX}{id}").into());
    t.insert("map".into(), abs(&map).display().to_string().into());
    t.insert("duration_s".into(), span_s.into());
    let mut replay = toml::Table::new();
    replay.insert("log".into(), abs(parquet).display().to_string().into());
    t.insert("replay".into(), replay.into());
    let text = toml::to_string(&t).map_err(|e| ScenarioError::Invalid {
        path: parquet.to_path_buf(),
        line_col: None,
        field: "replay".into(),
        message: e.to_string(),
    })?;
    let mut s = Scenario::parse(&text, parquet)?;
    s.base_dir = parquet.parent().map(Path::to_path_buf).unwrap_or_default();
    Ok(s)
}

/// Whether `p` is an AV2 scenario parquet (`scenario_*.parquet`).
pub fn is_av2_scenario(p: &Path) -> bool {
    p.extension().is_some_and(|e| e == "parquet")
        && p.file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with("scenario_"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn type_names_are_av2_names() {
        assert_eq!(ObjectType::RiderlessBicycle.name(), "riderless_bicycle");
        assert_eq!(ObjectType::Pedestrian.name(), "pedestrian");
    }

    #[test]
    fn every_type_has_a_footprint_and_only_pedestrians_are_pedestrians() {
        for t in ObjectType::ALL {
            let fp = t.footprint();
            assert!(fp.length_m > 0.0 && fp.width_m > 0.0, "{t:?}");
            assert_eq!(
                t.agent_kind() == AgentKind::Pedestrian,
                t == ObjectType::Pedestrian
            );
        }
    }
}

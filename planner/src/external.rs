//! External planners: a separate process, in any language, that speaks the crossloop planner
//! protocol over its standard input and output — one JSON object per line, one request and one
//! command per tick (docs/protocol.md). A peer that crashes, hangs past the timeout or answers
//! something malformed is an error of the run naming the tick and the message.

use std::sync::Mutex;

use crossloop_sim::components::{AgentKind, PREDICTION_DT_S, PREDICTION_STEPS};
use crossloop_sim::peer::{Peer, PeerSpec};
use serde::{Deserialize, Serialize};

use crate::interface::{Plan, Planner, PlannerError, PlanningScene};
use crossloop_sim::components::EgoCommand;

/// Protocol name and version, sent and expected in the hello messages.
pub const PROTOCOL: &str = "crossloop-planner/1";

/// A message to the peer.
#[derive(Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
enum Request<'a> {
    /// The first message, once per run.
    Hello {
        protocol: &'a str,
        dt_s: f64,
        steps: usize,
        map: &'a str,
    },
    /// One tick's question.
    Plan {
        tick: u64,
        ego: EgoMessage,
        /// The route and its crossings: in the first request and whenever the route changes.
        #[serde(skip_serializing_if = "Option::is_none")]
        route: Option<RouteMessage>,
        agents: Vec<AgentMessage>,
    },
    /// The run is over.
    Bye,
}

/// The ego's state in a request.
#[derive(Serialize)]
struct EgoMessage {
    id: u32,
    position: [f64; 2],
    heading_rad: f64,
    speed_mps: f64,
    accel_mps2: f64,
    steer_rad: f64,
    progress_m: f64,
    route_length_m: f64,
    target_speed_mps: f64,
    length_m: f64,
    width_m: f64,
    wheelbase_m: f64,
    max_accel_mps2: f64,
    max_decel_mps2: f64,
}

/// The ego's route: its polyline and the crossings on it (arc lengths from its start).
#[derive(Serialize)]
struct RouteMessage {
    points: Vec<[f64; 2]>,
    crossings: Vec<[f64; 2]>,
}

/// One observed agent in a request.
#[derive(Serialize)]
struct AgentMessage {
    id: u32,
    kind: AgentKind,
    length_m: f64,
    width_m: f64,
    position: [f64; 2],
    heading_rad: f64,
    velocity_mps: [f64; 2],
    #[serde(skip_serializing_if = "Option::is_none")]
    history: Option<Vec<[f64; 2]>>,
    /// This tick's prediction (60 points) or `null`; left out (`None`) in binary mode.
    #[serde(skip_serializing_if = "Option::is_none")]
    prediction: Option<Option<Vec<[f64; 2]>>>,
    /// `history` as base64 of little-endian f64 (x, y per point), for a peer that asked for it.
    #[serde(skip_serializing_if = "Option::is_none")]
    history_b64: Option<String>,
    /// `prediction` likewise (`null` when there is none); left out in JSON mode.
    #[serde(skip_serializing_if = "Option::is_none")]
    prediction_b64: Option<Option<String>>,
}

/// Points as base64 of little-endian f64, x then y.
fn b64(points: impl Iterator<Item = glam::DVec2>) -> String {
    use base64::Engine as _;
    let bytes: Vec<u8> = points
        .flat_map(|p| [p.x.to_le_bytes(), p.y.to_le_bytes()])
        .flatten()
        .collect();
    base64::engine::general_purpose::STANDARD.encode(bytes)
}

/// A message from the peer.
#[derive(Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
enum Answer {
    /// A second hello (out of place).
    Hello {},
    /// One tick's command; without `steer_rad` the ego follows its route.
    Command {
        tick: u64,
        accel_mps2: f64,
        steer_rad: Option<f64>,
        speeds_mps: Option<Vec<f64>>,
    },
    /// The peer cannot go on.
    Error { message: String },
}

/// A planner in another process.
pub struct ExternalPlanner {
    label: String,
    peer_name: String,
    peer: Mutex<Peer>,
    /// Whether the peer asked for base64 histories and predictions.
    binary: bool,
    /// (points, length) of the route last sent.
    sent_route: Option<(usize, f64)>,
}

impl ExternalPlanner {
    /// Starts the peer of `spec` and exchanges hellos; `map` names the run's map.
    pub fn start(spec: &PeerSpec, map: &str) -> Result<Self, PlannerError> {
        let label = spec.label();
        let fail = |m: String| PlannerError(format!("`{label}`: {m}"));
        let mut peer = Peer::start(spec).map_err(fail)?;
        let hello = peer
            .handshake(
                &Request::Hello {
                    protocol: PROTOCOL,
                    dt_s: PREDICTION_DT_S,
                    steps: PREDICTION_STEPS,
                    map,
                },
                PROTOCOL,
            )
            .map_err(fail)?;
        let (peer_name, binary) = (hello.name, hello.binary);
        Ok(Self {
            label,
            peer_name,
            peer: Mutex::new(peer),
            binary,
            sent_route: None,
        })
    }

    /// The name the peer gave in its hello.
    pub fn peer_name(&self) -> &str {
        &self.peer_name
    }
}

fn xy(p: glam::DVec2) -> [f64; 2] {
    [p.x, p.y]
}

impl Planner for ExternalPlanner {
    fn name(&self) -> &str {
        &self.label
    }

    fn plan(&mut self, scene: &PlanningScene<'_>) -> Result<Plan, PlannerError> {
        let fail = PlannerError;
        let e = &scene.ego;
        let path = &e.route.path;
        let key = (path.points.len(), path.length());
        let route = (self.sent_route != Some(key)).then(|| RouteMessage {
            points: path.points.iter().copied().map(xy).collect(),
            crossings: e.plan.crossings.iter().map(|c| [c.1, c.2]).collect(),
        });
        let request = Request::Plan {
            tick: scene.tick,
            ego: EgoMessage {
                id: e.id.0,
                position: xy(e.pose.position),
                heading_rad: e.pose.heading_rad,
                speed_mps: e.bicycle.speed_mps,
                accel_mps2: e.command.accel_mps2,
                steer_rad: e.command.steer_rad,
                progress_m: e.route.progress_m,
                route_length_m: path.length(),
                target_speed_mps: e.target_speed_mps,
                length_m: e.footprint.length_m,
                width_m: e.footprint.width_m,
                wheelbase_m: e.bicycle.wheelbase_m,
                max_accel_mps2: e.bicycle.max_accel_mps2,
                max_decel_mps2: e.bicycle.max_decel_mps2,
            },
            route,
            agents: scene
                .agents
                .iter()
                .map(|a| {
                    let history = a.history.states().iter().map(|s| s.position);
                    let prediction = a.fresh_prediction(scene.tick);
                    let mut m = AgentMessage {
                        id: a.id.0,
                        kind: a.kind,
                        length_m: a.footprint.length_m,
                        width_m: a.footprint.width_m,
                        position: xy(a.latest.position),
                        heading_rad: a.latest.heading_rad,
                        velocity_mps: xy(a.latest.velocity_mps),
                        history: None,
                        prediction: None,
                        history_b64: None,
                        prediction_b64: None,
                    };
                    if self.binary {
                        m.history_b64 = Some(b64(history));
                        m.prediction_b64 = Some(prediction.map(|p| b64(p.iter().copied())));
                    } else {
                        m.history = Some(history.map(xy).collect());
                        m.prediction =
                            Some(prediction.map(|p| p.iter().copied().map(xy).collect()));
                    }
                    m
                })
                .collect(),
        };
        let peer = self
            .peer
            .get_mut()
            .map_err(|_| fail("the peer's lock is poisoned".into()))?;
        peer.send(&request).map_err(fail)?;
        self.sent_route = Some(key);
        match peer.receive().map_err(fail)? {
            Answer::Command {
                tick,
                accel_mps2,
                steer_rad,
                speeds_mps,
            } if tick == scene.tick => {
                if let Some(s) = &speeds_mps
                    && s.len() != PREDICTION_STEPS
                {
                    return Err(fail(format!(
                        "`speeds_mps` holds {} speeds (needs {PREDICTION_STEPS})",
                        s.len()
                    )));
                }
                Ok(Plan {
                    command: EgoCommand {
                        accel_mps2,
                        steer_rad: steer_rad.unwrap_or_else(|| e.follow_route()),
                    },
                    speeds_mps,
                })
            }
            Answer::Command { tick, .. } => Err(fail(format!(
                "answered for tick {tick} (out of step with the run)"
            ))),
            Answer::Error { message } => Err(fail(format!("the peer says: {message}"))),
            Answer::Hello { .. } => Err(fail("answered with a second hello".into())),
        }
    }
}

impl Drop for ExternalPlanner {
    fn drop(&mut self) {
        if let Ok(peer) = self.peer.get_mut() {
            peer.close(&Request::Bye);
        }
    }
}

//! External predictors: a separate process, in any language, that speaks the crossloop predictor
//! protocol over its standard input and output — one JSON object per line, one request and one
//! answer per tick (docs/protocol.md). A peer that crashes, hangs past the timeout or answers
//! something malformed is an error of the run naming the tick and the message, never a silent
//! fallback.

use crossloop_sim::components::{AgentKind, HISTORY_LEN, PREDICTION_DT_S, PREDICTION_STEPS};
use std::sync::Mutex;

use crossloop_sim::peer::{Peer, PeerSpec};
use glam::DVec2;
use serde::{Deserialize, Serialize};

use crate::PredictorError;
use crate::plugin::{Scene, TrajectoryPredictor};

/// Protocol name and version, sent and expected in the hello messages.
pub const PROTOCOL: &str = "crossloop-predictor/1";
pub use crossloop_sim::peer::DEFAULT_TIMEOUT_S;

/// A message to the peer.
#[derive(Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
enum Request<'a> {
    /// The first message: what the peer is asked to do, once per run.
    Hello {
        protocol: &'a str,
        dt_s: f64,
        steps: usize,
        history: usize,
        map: &'a str,
    },
    /// One tick's question.
    Predict {
        tick: u64,
        tracks: Vec<TrackMessage>,
        pedestrians: Vec<u32>,
    },
    /// The run is over.
    Bye,
}

/// One observed agent in a request.
#[derive(Serialize)]
struct TrackMessage {
    id: u32,
    kind: AgentKind,
    history: Vec<[f64; 2]>,
}

/// A message from the peer.
#[derive(Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
enum Answer {
    /// A second hello (out of place).
    Hello {},
    /// One tick's answer: a trajectory per pedestrian asked for, in order, as JSON numbers or
    /// as base64 of little-endian f64 (pedestrian, step, x / y), one of the two.
    Prediction {
        tick: u64,
        trajectories: Option<Vec<Vec<[f64; 2]>>>,
        trajectories_b64: Option<String>,
    },
    /// The peer cannot go on.
    Error { message: String },
}

/// A predictor in another process.
pub struct ExternalPredictor {
    label: String,
    peer_name: String,
    peer: Mutex<Peer>,
}

/// Trajectories from base64 of little-endian f64: pedestrian, step, x then y.
fn decode_b64(text: &str) -> Result<Vec<Vec<DVec2>>, String> {
    use base64::Engine as _;
    let bytes = base64::engine::general_purpose::STANDARD
        .decode(text)
        .map_err(|e| format!("`trajectories_b64` is not base64: {e}"))?;
    let per = PREDICTION_STEPS * 16;
    if bytes.len() % per != 0 {
        return Err(format!(
            "`trajectories_b64` holds {} bytes, not a multiple of {per} ({PREDICTION_STEPS} steps × x, y × 8 bytes)",
            bytes.len()
        ));
    }
    let value = |c: &[u8]| f64::from_le_bytes(c.try_into().unwrap_or([0; 8]));
    Ok(bytes
        .chunks_exact(per)
        .map(|t| {
            t.chunks_exact(16)
                .map(|p| DVec2::new(value(&p[..8]), value(&p[8..])))
                .collect()
        })
        .collect())
}

impl ExternalPredictor {
    /// Starts the peer of `spec` and exchanges hellos; `map` names the run's map (a path or
    /// `builtin:NAME`) for a peer that wants map features of its own.
    pub fn start(spec: &PeerSpec, map: &str) -> Result<Self, PredictorError> {
        let label = spec.label();
        let fail = |m: String| PredictorError::External(format!("`{label}`: {m}"));
        let mut peer = Peer::start(spec).map_err(fail)?;
        let hello = peer
            .handshake(
                &Request::Hello {
                    protocol: PROTOCOL,
                    dt_s: PREDICTION_DT_S,
                    steps: PREDICTION_STEPS,
                    history: HISTORY_LEN,
                    map,
                },
                PROTOCOL,
            )
            .map_err(fail)?;
        let peer_name = hello.name;
        Ok(Self {
            label,
            peer_name,
            peer: Mutex::new(peer),
        })
    }

    /// The name the peer gave in its hello.
    pub fn peer_name(&self) -> &str {
        &self.peer_name
    }
}

impl TrajectoryPredictor for ExternalPredictor {
    fn name(&self) -> &str {
        &self.label
    }

    fn predict(&self, scene: &Scene<'_>) -> Result<Vec<Vec<DVec2>>, PredictorError> {
        // The run's fault names the tick and the predictor.
        let fail = PredictorError::External;
        let mut peer = self
            .peer
            .lock()
            .map_err(|_| fail("the peer's lock is poisoned".into()))?;
        let request = Request::Predict {
            tick: scene.tick,
            tracks: scene
                .tracks
                .iter()
                .map(|t| TrackMessage {
                    id: t.id.0,
                    kind: t.kind,
                    history: t.history.iter().map(|p| [p.x, p.y]).collect(),
                })
                .collect(),
            pedestrians: scene
                .pedestrians
                .iter()
                .map(|&i| scene.tracks[i].id.0)
                .collect(),
        };
        peer.send(&request).map_err(fail)?;
        match peer.receive().map_err(fail)? {
            Answer::Prediction {
                tick,
                trajectories,
                trajectories_b64,
            } if tick == scene.tick => match (trajectories, trajectories_b64) {
                (Some(t), None) => Ok(t
                    .into_iter()
                    .map(|t| t.into_iter().map(DVec2::from_array).collect())
                    .collect()),
                (None, Some(b)) => decode_b64(&b).map_err(fail),
                _ => Err(fail(
                    "a prediction needs `trajectories` or `trajectories_b64`, one of them".into(),
                )),
            },
            Answer::Prediction { tick, .. } => Err(fail(format!(
                "answered for tick {tick} (out of step with the run)"
            ))),
            Answer::Error { message } => Err(fail(format!("the peer says: {message}"))),
            Answer::Hello { .. } => Err(fail("answered with a second hello".into())),
        }
    }
}

impl Drop for ExternalPredictor {
    fn drop(&mut self) {
        if let Ok(peer) = self.peer.get_mut() {
            peer.close(&Request::Bye);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn binary_trajectories_decode_exactly_and_a_wrong_length_is_an_error() {
        use base64::Engine as _;
        let points: Vec<f64> = (0..2 * PREDICTION_STEPS * 2)
            .map(|i| i as f64 * 0.1 + 1e-13)
            .collect();
        let bytes: Vec<u8> = points.iter().flat_map(|v| v.to_le_bytes()).collect();
        let text = base64::engine::general_purpose::STANDARD.encode(&bytes);
        let t = decode_b64(&text).expect("decodes");
        assert_eq!(t.len(), 2);
        assert_eq!(
            t[1][PREDICTION_STEPS - 1],
            DVec2::new(points[238], points[239])
        );
        let short = base64::engine::general_purpose::STANDARD.encode(&bytes[..100]);
        assert!(decode_b64(&short).is_err());
        assert!(decode_b64("not base64!").is_err());
    }

    #[test]
    fn a_program_that_does_not_exist_is_an_error_naming_it() {
        let spec = PeerSpec::parse("exec:/no/such/program", std::time::Duration::from_secs(1))
            .expect("spec");
        let err = ExternalPredictor::start(&spec, "builtin:x")
            .err()
            .expect("refused")
            .to_string();
        assert!(err.contains("/no/such/program"), "{err}");
    }
}

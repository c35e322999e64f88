//! External predictors: a separate process, in any language, that speaks the crossloop predictor
//! protocol over its standard input and output — one JSON object per line, one request and one
//! answer per tick (docs/protocol.md). A peer that crashes, hangs past the timeout or answers
//! something malformed is an error of the run naming the tick and the message, never a silent
//! fallback.

use std::collections::VecDeque;
use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crossloop_sim::components::{AgentKind, HISTORY_LEN, PREDICTION_DT_S, PREDICTION_STEPS};
use glam::DVec2;
use serde::{Deserialize, Serialize};

use crate::PredictorError;
use crate::plugin::{Scene, TrajectoryPredictor};

/// Protocol name and version, sent and expected in the hello messages.
pub const PROTOCOL: &str = "crossloop-predictor/1";
/// Default time a peer may take for one answer (s).
pub const DEFAULT_TIMEOUT_S: f64 = 10.0;
/// Lines of the peer's standard error kept for error messages.
const STDERR_LINES: usize = 10;
/// Longest excerpt of a malformed answer quoted in an error (characters).
const EXCERPT_CHARS: usize = 200;

/// How to start an external predictor.
#[derive(Clone, Debug, PartialEq)]
pub struct ExternalSpec {
    /// Program and arguments.
    pub argv: Vec<String>,
    /// Time the peer may take for one answer.
    pub timeout: Duration,
}

impl ExternalSpec {
    /// From `exec:PROGRAM ARGS…`, split like a POSIX shell would (quotes and backslashes, no
    /// expansion).
    pub fn parse(spec: &str, timeout: Duration) -> Result<Self, PredictorError> {
        let bad = |m: &str| PredictorError::External(format!("`{spec}`: {m}"));
        let command = spec
            .strip_prefix("exec:")
            .ok_or_else(|| bad("give exec:PROGRAM ARGS…"))?;
        let argv = shlex::split(command).ok_or_else(|| bad("unbalanced quotes"))?;
        if argv.is_empty() {
            return Err(bad("no program"));
        }
        Ok(Self { argv, timeout })
    }

    /// The name used in reports: `exec:` and the command.
    pub fn label(&self) -> String {
        format!("exec:{}", self.argv.join(" "))
    }
}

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
    /// The peer's hello.
    Hello { protocol: String, name: String },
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

/// The last lines the peer wrote on standard error, and whether it has closed it.
#[derive(Default)]
struct StderrTail {
    lines: VecDeque<String>,
    closed: bool,
}

/// A running peer.
struct Peer {
    child: Child,
    stdin: Option<ChildStdin>,
    lines: Receiver<std::io::Result<String>>,
    stderr: Arc<Mutex<StderrTail>>,
}

/// A predictor in another process.
pub struct ExternalPredictor {
    label: String,
    peer_name: String,
    timeout: Duration,
    peer: Mutex<Peer>,
}

fn excerpt(s: &str) -> String {
    let mut e: String = s.chars().take(EXCERPT_CHARS).collect();
    if e.len() < s.len() {
        e.push('…');
    }
    e
}

impl Peer {
    /// What the peer wrote on standard error last, for an error message.
    fn stderr_tail(&self) -> String {
        let lines = self
            .stderr
            .lock()
            .map(|t| t.lines.clone())
            .unwrap_or_default();
        if lines.is_empty() {
            String::new()
        } else {
            format!(
                "; its stderr ends: {}",
                lines.into_iter().collect::<Vec<_>>().join(" | ")
            )
        }
    }

    fn send(&mut self, request: &Request<'_>) -> Result<(), String> {
        let mut line = serde_json::to_string(request).map_err(|e| e.to_string())?;
        line.push('\n');
        let stdin = self.stdin.as_mut().ok_or("its input is closed")?;
        stdin
            .write_all(line.as_bytes())
            .and_then(|()| stdin.flush())
            .map_err(|e| format!("cannot write to it ({e}): it has exited{}", self.exit()))
    }

    /// How the peer ended, if it has (waiting briefly for it and for its last stderr lines).
    fn exit(&mut self) -> String {
        let deadline = Instant::now() + Duration::from_millis(500);
        let mut status = None;
        while Instant::now() < deadline {
            if status.is_none() {
                status = self.child.try_wait().ok().flatten();
            }
            let closed = self.stderr.lock().is_ok_and(|t| t.closed);
            if status.is_some() && closed {
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        match status {
            Some(status) => format!(" with {status}{}", self.stderr_tail()),
            None => self.stderr_tail(),
        }
    }

    fn receive(&mut self, timeout: Duration) -> Result<Answer, String> {
        let line = match self.lines.recv_timeout(timeout) {
            Ok(Ok(line)) => line,
            Ok(Err(e)) => return Err(format!("cannot read its answer: {e}")),
            Err(RecvTimeoutError::Timeout) => {
                let _ = self.child.kill();
                return Err(format!(
                    "no answer within {:.1} s (killed){}",
                    timeout.as_secs_f64(),
                    self.stderr_tail()
                ));
            }
            Err(RecvTimeoutError::Disconnected) => {
                return Err(format!("it exited before answering{}", self.exit()));
            }
        };
        serde_json::from_str(&line)
            .map_err(|e| format!("malformed answer `{}`: {e}", excerpt(line.trim_end())))
    }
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
    pub fn start(spec: &ExternalSpec, map: &str) -> Result<Self, PredictorError> {
        let label = spec.label();
        let fail = |m: String| PredictorError::External(format!("`{label}`: {m}"));
        let mut child = Command::new(&spec.argv[0])
            .args(&spec.argv[1..])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| fail(format!("cannot start `{}`: {e}", spec.argv[0])))?;
        let stdout = child
            .stdout
            .take()
            .ok_or_else(|| fail("no stdout".into()))?;
        let stderr = child
            .stderr
            .take()
            .ok_or_else(|| fail("no stderr".into()))?;
        let (tx, lines) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let end = line.is_err();
                if tx.send(line).is_err() || end {
                    break;
                }
            }
        });
        let tail: Arc<Mutex<StderrTail>> = Arc::default();
        let keep = tail.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if let Ok(mut t) = keep.lock() {
                    if t.lines.len() == STDERR_LINES {
                        t.lines.pop_front();
                    }
                    t.lines.push_back(line);
                }
            }
            if let Ok(mut t) = keep.lock() {
                t.closed = true;
            }
        });
        let mut peer = Peer {
            stdin: child.stdin.take(),
            child,
            lines,
            stderr: tail,
        };
        peer.send(&Request::Hello {
            protocol: PROTOCOL,
            dt_s: PREDICTION_DT_S,
            steps: PREDICTION_STEPS,
            history: HISTORY_LEN,
            map,
        })
        .map_err(|m| fail(format!("hello: {m}")))?;
        let peer_name = match peer.receive(spec.timeout) {
            Ok(Answer::Hello { protocol, name }) if protocol == PROTOCOL => name,
            Ok(Answer::Hello { protocol, .. }) => {
                return Err(fail(format!(
                    "speaks `{protocol}`, crossloop speaks `{PROTOCOL}`"
                )));
            }
            Ok(Answer::Error { message }) => return Err(fail(format!("hello: {message}"))),
            Ok(Answer::Prediction { .. }) => {
                return Err(fail("answered the hello with a prediction".into()));
            }
            Err(m) => return Err(fail(format!("hello: {m}"))),
        };
        Ok(Self {
            label,
            peer_name,
            timeout: spec.timeout,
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
        match peer.receive(self.timeout).map_err(fail)? {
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
        let Ok(peer) = self.peer.get_mut() else {
            return;
        };
        let _ = peer.send(&Request::Bye);
        peer.stdin = None;
        let deadline = Instant::now() + Duration::from_secs(1);
        while Instant::now() < deadline {
            if matches!(peer.child.try_wait(), Ok(Some(_))) {
                return;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        let _ = peer.child.kill();
        let _ = peer.child.wait();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_split_like_a_shell_and_bad_ones_are_refused() {
        let t = Duration::from_secs(1);
        let s = ExternalSpec::parse("exec:python3 'my dir/cvm.py' --fast", t).expect("spec");
        assert_eq!(s.argv, ["python3", "my dir/cvm.py", "--fast"]);
        assert_eq!(s.label(), "exec:python3 my dir/cvm.py --fast");
        assert!(ExternalSpec::parse("exec:", t).is_err());
        assert!(ExternalSpec::parse("exec:python3 'open", t).is_err());
        assert!(ExternalSpec::parse("python3 cvm.py", t).is_err());
    }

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
        let spec =
            ExternalSpec::parse("exec:/no/such/program", Duration::from_secs(1)).expect("spec");
        let err = ExternalPredictor::start(&spec, "builtin:x")
            .err()
            .expect("refused")
            .to_string();
        assert!(err.contains("/no/such/program"), "{err}");
    }
}

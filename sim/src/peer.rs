//! A peer process: a program in any language that exchanges one JSON object per line with the
//! simulation over its standard input and output (the external predictor and planner protocols,
//! docs/protocol.md). Answers are awaited with a timeout; a peer that crashes, hangs or writes
//! something malformed yields an error message that says which, with the end of its stderr.

use std::collections::VecDeque;
use std::io::{BufRead, BufReader, Read, Write};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// Default time a peer may take for one answer (s).
pub const DEFAULT_TIMEOUT_S: f64 = 10.0;
/// Lines of the peer's standard error kept for error messages.
const STDERR_LINES: usize = 10;
/// Longest excerpt of a malformed answer quoted in an error (characters).
const EXCERPT_CHARS: usize = 200;
/// Longest line a peer may write on its standard output (bytes, newline included): a longer one
/// stops the run with a fault naming the peer (10 000 predicted pedestrians as JSON take ≈ 25 MB).
pub const MAX_LINE_BYTES: usize = 64 << 20;
/// Longest part of a standard-error line kept for error messages (bytes); the rest is dropped.
const STDERR_LINE_BYTES: usize = 4096;

/// How to start a peer: `exec:PROGRAM ARGS…` and the time it may take per answer.
#[derive(Clone, Debug, PartialEq)]
pub struct PeerSpec {
    /// Program and arguments.
    pub argv: Vec<String>,
    /// Time the peer may take for one answer.
    pub timeout: Duration,
}

impl PeerSpec {
    /// From `exec:PROGRAM ARGS…`, split like a POSIX shell would (quotes and backslashes, no
    /// expansion).
    pub fn parse(spec: &str, timeout: Duration) -> Result<Self, String> {
        let bad = |m: &str| format!("`{spec}`: {m}");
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

/// What the peer said in its hello.
#[derive(Clone, Debug, Deserialize)]
pub struct PeerHello {
    /// The name it gives itself.
    pub name: String,
    /// Whether it asks for binary (base64 f64) arrays where the protocol offers them.
    #[serde(default)]
    pub binary: bool,
}

/// The last lines the peer wrote on standard error, and whether it has closed it.
#[derive(Default)]
struct StderrTail {
    lines: VecDeque<String>,
    closed: bool,
}

/// A running peer process.
pub struct Peer {
    child: Child,
    stdin: Option<ChildStdin>,
    lines: Receiver<std::io::Result<String>>,
    stderr: Arc<Mutex<StderrTail>>,
    timeout: Duration,
}

fn excerpt(s: &str) -> String {
    let mut e: String = s.chars().take(EXCERPT_CHARS).collect();
    if e.len() < s.len() {
        e.push('…');
    }
    e
}

/// One read of at most a bounded number of bytes from a peer's stream.
#[derive(Debug, PartialEq)]
enum Chunk {
    /// A whole line (or the stream's unterminated last one), newline removed.
    Line(Vec<u8>),
    /// `max` bytes of a line that goes on; the next read continues inside that line.
    Part(Vec<u8>),
    /// The stream has ended.
    End,
}

/// Reads up to the next newline, at most `max` bytes (newline included), so a peer that never
/// ends its line cannot grow the buffer without bound.
fn read_chunk(r: &mut impl BufRead, max: usize) -> std::io::Result<Chunk> {
    let mut bytes = Vec::new();
    let n = r.take(max as u64).read_until(b'\n', &mut bytes)?;
    if n == 0 {
        return Ok(Chunk::End);
    }
    if bytes.last() == Some(&b'\n') {
        bytes.pop();
        if bytes.last() == Some(&b'\r') {
            bytes.pop();
        }
        return Ok(Chunk::Line(bytes));
    }
    if bytes.len() == max {
        return Ok(Chunk::Part(bytes));
    }
    Ok(Chunk::Line(bytes))
}

impl Peer {
    /// Starts the program of `spec` with piped standard streams.
    pub fn start(spec: &PeerSpec) -> Result<Self, String> {
        let mut child = Command::new(&spec.argv[0])
            .args(&spec.argv[1..])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| format!("cannot start `{}`: {e}", spec.argv[0]))?;
        let stdout = child.stdout.take().ok_or("no stdout")?;
        let stderr = child.stderr.take().ok_or("no stderr")?;
        let (tx, lines) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let mut reader = BufReader::new(stdout);
            loop {
                let line = match read_chunk(&mut reader, MAX_LINE_BYTES) {
                    Ok(Chunk::End) => break,
                    Ok(Chunk::Line(bytes)) => String::from_utf8(bytes).map_err(|_| {
                        std::io::Error::new(std::io::ErrorKind::InvalidData, "not UTF-8 text")
                    }),
                    Ok(Chunk::Part(_)) => Err(std::io::Error::other(format!(
                        "it wrote a line longer than the limit of {} MiB",
                        MAX_LINE_BYTES >> 20
                    ))),
                    Err(e) => Err(e),
                };
                let end = line.is_err();
                if tx.send(line).is_err() || end {
                    break;
                }
            }
        });
        let tail: Arc<Mutex<StderrTail>> = Arc::default();
        let keep = tail.clone();
        std::thread::spawn(move || {
            let mut reader = BufReader::new(stderr);
            let mut rest_of_long_line = false;
            while let Ok(chunk) = read_chunk(&mut reader, STDERR_LINE_BYTES) {
                let (bytes, cut) = match chunk {
                    Chunk::End => break,
                    Chunk::Line(bytes) => (bytes, false),
                    Chunk::Part(bytes) => (bytes, true),
                };
                if !std::mem::replace(&mut rest_of_long_line, cut) {
                    let mut line = String::from_utf8_lossy(&bytes).into_owned();
                    if cut {
                        line.push('…');
                    }
                    if let Ok(mut t) = keep.lock() {
                        if t.lines.len() == STDERR_LINES {
                            t.lines.pop_front();
                        }
                        t.lines.push_back(line);
                    }
                }
            }
            if let Ok(mut t) = keep.lock() {
                t.closed = true;
            }
        });
        Ok(Self {
            stdin: child.stdin.take(),
            child,
            lines,
            stderr: tail,
            timeout: spec.timeout,
        })
    }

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

    /// Writes `message` as one line.
    pub fn send(&mut self, message: &impl Serialize) -> Result<(), String> {
        let mut line = serde_json::to_string(message).map_err(|e| e.to_string())?;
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

    /// The next line, parsed; a peer silent past the timeout is killed.
    pub fn receive<T: DeserializeOwned>(&mut self) -> Result<T, String> {
        let line = match self.lines.recv_timeout(self.timeout) {
            Ok(Ok(line)) => line,
            Ok(Err(e)) => {
                let _ = self.child.kill();
                return Err(format!("cannot read its answer: {e} (killed)"));
            }
            Err(RecvTimeoutError::Timeout) => {
                let _ = self.child.kill();
                return Err(format!(
                    "no answer within {:.1} s (killed){}",
                    self.timeout.as_secs_f64(),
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

    /// Sends `hello` and reads the peer's: `{"type": "hello", "protocol": …, "name": …}` in
    /// `protocol`, or an error saying why not (its refusal, another protocol, another message).
    pub fn handshake(
        &mut self,
        hello: &impl Serialize,
        protocol: &str,
    ) -> Result<PeerHello, String> {
        use serde_json::Value;
        self.send(hello).map_err(|m| format!("hello: {m}"))?;
        let v: Value = self.receive().map_err(|m| format!("hello: {m}"))?;
        let text = |key: &str| v.get(key).and_then(Value::as_str).unwrap_or_default();
        match text("type") {
            "hello" if text("protocol") == protocol => serde_json::from_value(v.clone())
                .map_err(|e| format!("hello: malformed answer: {e}")),
            "hello" => Err(format!(
                "speaks `{}`, crossloop speaks `{protocol}`",
                text("protocol")
            )),
            "error" => Err(format!("hello: {}", text("message"))),
            "" => Err(format!(
                "hello: malformed answer `{}`: no type",
                excerpt(&v.to_string())
            )),
            other => Err(format!("answered the hello with a {other}")),
        }
    }

    /// Sends `bye`, closes the peer's input and waits up to a second for it to exit (then kills
    /// it).
    pub fn close(&mut self, bye: &impl Serialize) {
        let _ = self.send(bye);
        self.stdin = None;
        let deadline = Instant::now() + Duration::from_secs(1);
        while Instant::now() < deadline {
            if matches!(self.child.try_wait(), Ok(Some(_))) {
                return;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_are_read_up_to_a_bound() {
        let mut r = std::io::Cursor::new(b"ab\r\nabcdefgh\nxyz".to_vec());
        assert_eq!(
            read_chunk(&mut r, 4).ok(),
            Some(Chunk::Line(b"ab".to_vec()))
        );
        assert_eq!(
            read_chunk(&mut r, 4).ok(),
            Some(Chunk::Part(b"abcd".to_vec()))
        );
        assert_eq!(
            read_chunk(&mut r, 4).ok(),
            Some(Chunk::Part(b"efgh".to_vec()))
        );
        assert_eq!(read_chunk(&mut r, 4).ok(), Some(Chunk::Line(Vec::new())));
        assert_eq!(
            read_chunk(&mut r, 4).ok(),
            Some(Chunk::Line(b"xyz".to_vec()))
        );
        assert_eq!(read_chunk(&mut r, 4).ok(), Some(Chunk::End));
        let mut exact = std::io::Cursor::new(b"abcd\n".to_vec());
        assert_eq!(
            read_chunk(&mut exact, 5).ok(),
            Some(Chunk::Line(b"abcd".to_vec()))
        );
    }

    #[test]
    fn commands_split_like_a_shell_and_bad_ones_are_refused() {
        let t = Duration::from_secs(1);
        let s = PeerSpec::parse("exec:python3 'my dir/cvm.py' --fast", t).expect("spec");
        assert_eq!(s.argv, ["python3", "my dir/cvm.py", "--fast"]);
        assert_eq!(s.label(), "exec:python3 my dir/cvm.py --fast");
        assert!(PeerSpec::parse("exec:", t).is_err());
        assert!(PeerSpec::parse("exec:python3 'open", t).is_err());
        assert!(PeerSpec::parse("python3 cvm.py", t).is_err());
    }

    #[test]
    fn a_program_that_does_not_exist_is_an_error_naming_it() {
        let spec = PeerSpec::parse("exec:/no/such/program", Duration::from_secs(1)).expect("spec");
        let err = Peer::start(&spec).err().expect("refused");
        assert!(err.contains("/no/such/program"), "{err}");
    }
}

//! Training windows on disk: one compact binary file per dataset, read window by window.
//!
//! Layout (little endian): magic `CLWINDS1`; `u32` header length + JSON [`DatasetHeader`]; the
//! windows; an index of `u64` window offsets; `u64` window count; magic `CLWEND01`. A window is
//! the social matrix (8 × 21 `f32`), `u8` map rows in use + that many rows of 6 `f32` (the rest
//! of the 100 rows are zero), and the 60 future positions in the agent frame (60 × 2 `f32`).
//! A file is written beside its path and renamed into place when complete, so an interrupted
//! write leaves no half file and never replaces an older one.

use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use glam::DVec2;
use serde::{Deserialize, Serialize};

use crate::features::windows::{FUTURE_STEPS, Mode, WindowSample};
use crate::features::{MapVectors, Selection, social_matrix};
use crate::model::{MAP_COLS, MAP_ROWS, SOCIAL_COLS, SOCIAL_ROWS};

const MAGIC: &[u8; 8] = b"CLWINDS1";
const END: &[u8; 8] = b"CLWEND01";
const MAX_HEADER_BYTES: u32 = 1 << 20;
/// Bytes of the largest window (all 100 map rows in use).
const MAX_WINDOW_BYTES: usize =
    4 * (SOCIAL_ROWS * SOCIAL_COLS + MAP_ROWS * MAP_COLS + 2 * FUTURE_STEPS) + 1;

/// A social matrix.
pub type SocialMatrix = [[f32; SOCIAL_COLS]; SOCIAL_ROWS];
/// A map matrix.
pub type MapMatrix = [[f32; MAP_COLS]; MAP_ROWS];

/// One training window: the network's inputs and the true future (agent frame, m).
#[derive(Clone, Debug, PartialEq)]
pub struct Window {
    /// Social matrix (all 10 observations).
    pub social: SocialMatrix,
    /// Map matrix.
    pub map: Box<MapMatrix>,
    /// The 60 future positions at 10 Hz (agent frame, m).
    pub future: [[f32; 2]; FUTURE_STEPS],
}

impl Window {
    /// The window of one benchmark sample: its features in `selection` order and its true future.
    pub fn from_sample(sample: &WindowSample, map: &MapVectors, selection: Selection) -> Self {
        let f = &sample.frame;
        let mut future = [[0.0f32; 2]; FUTURE_STEPS];
        for (dst, p) in future.iter_mut().zip(&sample.ground_truth) {
            let q = f.to_agent(*p);
            *dst = [q.x as f32, q.y as f32];
        }
        Self {
            social: social_matrix(f, &sample.focal, &sample.neighbours, selection),
            map: Box::new(map.matrix(f)),
            future,
        }
    }

    /// The focal's newest and previous observed positions (agent frame).
    pub fn last_two(&self) -> (DVec2, DVec2) {
        let row = &self.social[0];
        let p = |x: f32, y: f32| DVec2::new(f64::from(x), f64::from(y));
        (p(row[3], row[4]), p(row[1], row[2]))
    }

    /// The true future as positions (agent frame).
    pub fn future_positions(&self) -> Vec<DVec2> {
        self.future
            .iter()
            .map(|q| DVec2::new(f64::from(q[0]), f64::from(q[1])))
            .collect()
    }
}

/// What a dataset holds and where it came from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetHeader {
    /// Feature mode of the windows.
    pub mode: Mode,
    /// Neighbour ordering of the social matrices.
    pub selection: Selection,
    /// How it was made (command, seeds, scenarios or files), for the record.
    pub source: String,
}

/// Errors of reading or writing a dataset file; each names the file and the window.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// An I/O error.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The file is not a dataset, or is damaged.
    #[error("{path}: {message}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> DatasetError + '_ {
    move |source| DatasetError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn format_error(path: &Path, message: String) -> DatasetError {
    DatasetError::Format {
        path: path.to_path_buf(),
        message,
    }
}

/// Writes windows to a dataset file.
pub struct DatasetWriter {
    path: PathBuf,
    partial: PathBuf,
    out: BufWriter<File>,
    offsets: Vec<u64>,
    position: u64,
}

impl DatasetWriter {
    /// Starts `path` (written as `path.partial` until [`DatasetWriter::finish`]).
    pub fn create(path: &Path, header: &DatasetHeader) -> Result<Self, DatasetError> {
        let mut partial = path.as_os_str().to_owned();
        partial.push(".partial");
        let partial = PathBuf::from(partial);
        let file = File::create(&partial).map_err(io(&partial))?;
        let mut out = BufWriter::new(file);
        let json = serde_json::to_vec(header).map_err(|e| format_error(path, e.to_string()))?;
        let len = u32::try_from(json.len()).map_err(|e| format_error(path, e.to_string()))?;
        out.write_all(MAGIC).map_err(io(&partial))?;
        out.write_all(&len.to_le_bytes()).map_err(io(&partial))?;
        out.write_all(&json).map_err(io(&partial))?;
        Ok(Self {
            path: path.to_path_buf(),
            position: (MAGIC.len() + 4 + json.len()) as u64,
            partial,
            out,
            offsets: Vec::new(),
        })
    }

    /// Appends one window; windows with non-finite values are refused.
    pub fn push(&mut self, w: &Window) -> Result<(), DatasetError> {
        let values = w
            .social
            .iter()
            .flatten()
            .chain(w.map.iter().flatten())
            .chain(w.future.iter().flatten());
        if values.clone().any(|v| !v.is_finite()) {
            return Err(format_error(
                &self.path,
                format!("window {} holds NaN or infinity", self.offsets.len()),
            ));
        }
        let rows = w
            .map
            .iter()
            .rposition(|r| r.iter().any(|v| *v != 0.0))
            .map_or(0, |i| i + 1);
        let mut buf = Vec::with_capacity(MAX_WINDOW_BYTES);
        w.social
            .iter()
            .flatten()
            .for_each(|v| buf.extend(v.to_le_bytes()));
        buf.push(rows as u8);
        w.map[..rows]
            .iter()
            .flatten()
            .for_each(|v| buf.extend(v.to_le_bytes()));
        w.future
            .iter()
            .flatten()
            .for_each(|v| buf.extend(v.to_le_bytes()));
        self.out.write_all(&buf).map_err(io(&self.partial))?;
        self.offsets.push(self.position);
        self.position += buf.len() as u64;
        Ok(())
    }

    /// Windows written so far.
    pub fn len(&self) -> usize {
        self.offsets.len()
    }

    /// Whether no window was written yet.
    pub fn is_empty(&self) -> bool {
        self.offsets.is_empty()
    }

    /// Writes the index and moves the file into place; returns the number of windows.
    pub fn finish(mut self) -> Result<usize, DatasetError> {
        for o in &self.offsets {
            self.out
                .write_all(&o.to_le_bytes())
                .map_err(io(&self.partial))?;
        }
        self.out
            .write_all(&(self.offsets.len() as u64).to_le_bytes())
            .map_err(io(&self.partial))?;
        self.out.write_all(END).map_err(io(&self.partial))?;
        let file = self
            .out
            .into_inner()
            .map_err(|e| io(&self.partial)(e.into_error()))?;
        file.sync_all().map_err(io(&self.partial))?;
        std::fs::rename(&self.partial, &self.path).map_err(io(&self.path))?;
        Ok(self.offsets.len())
    }
}

/// Reads windows of a dataset file by index (the whole file is never held in memory).
pub struct Dataset {
    path: PathBuf,
    header: DatasetHeader,
    offsets: Vec<u64>,
    end_of_windows: u64,
    file: BufReader<File>,
}

impl Dataset {
    /// Opens and checks a dataset file (magic, header, index).
    pub fn open(path: &Path) -> Result<Self, DatasetError> {
        let file = File::open(path).map_err(io(path))?;
        let size = file.metadata().map_err(io(path))?.len();
        let mut file = BufReader::new(file);
        let bad = |m: &str| format_error(path, format!("not a crossloop dataset: {m}"));
        let mut magic = [0u8; 8];
        file.read_exact(&mut magic)
            .map_err(|_| bad("shorter than its magic"))?;
        if &magic != MAGIC {
            return Err(bad("wrong magic (expected CLWINDS1)"));
        }
        let mut len = [0u8; 4];
        file.read_exact(&mut len).map_err(|_| bad("no header"))?;
        let len = u32::from_le_bytes(len);
        if len > MAX_HEADER_BYTES || u64::from(len) + 12 + 16 > size {
            return Err(bad("header length out of range"));
        }
        let mut json = vec![0u8; len as usize];
        file.read_exact(&mut json).map_err(io(path))?;
        let header: DatasetHeader = serde_json::from_slice(&json)
            .map_err(|e| format_error(path, format!("header: {e}")))?;
        let first = 12 + u64::from(len);
        let mut tail = [0u8; 16];
        file.seek(SeekFrom::Start(size - 16)).map_err(io(path))?;
        file.read_exact(&mut tail).map_err(io(path))?;
        if &tail[8..] != END {
            return Err(bad("no end marker (an interrupted or truncated write)"));
        }
        let count = u64::from_le_bytes(tail[..8].try_into().map_err(|_| bad("count"))?);
        let index_bytes = count.checked_mul(8).filter(|b| first + b + 16 <= size);
        let Some(index_bytes) = index_bytes else {
            return Err(bad("window count does not fit the file"));
        };
        let end_of_windows = size - 16 - index_bytes;
        file.seek(SeekFrom::Start(end_of_windows))
            .map_err(io(path))?;
        let mut raw = vec![0u8; index_bytes as usize];
        file.read_exact(&mut raw).map_err(io(path))?;
        let offsets: Vec<u64> = raw
            .chunks_exact(8)
            .map(|c| u64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
            .collect();
        let ordered = offsets.windows(2).all(|w| w[0] < w[1]);
        if !ordered
            || offsets.first().is_some_and(|o| *o != first)
            || offsets.last().is_some_and(|o| *o >= end_of_windows)
        {
            return Err(bad("window index out of order or out of range"));
        }
        Ok(Self {
            path: path.to_path_buf(),
            header,
            offsets,
            end_of_windows,
            file,
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The header.
    pub fn header(&self) -> &DatasetHeader {
        &self.header
    }

    /// Number of windows.
    pub fn len(&self) -> usize {
        self.offsets.len()
    }

    /// Whether the dataset holds no window.
    pub fn is_empty(&self) -> bool {
        self.offsets.is_empty()
    }

    /// Window `i`.
    pub fn get(&mut self, i: usize) -> Result<Window, DatasetError> {
        let path = self.path.clone();
        let bad = |m: String| format_error(&path, format!("window {i}: {m}"));
        let start = *self
            .offsets
            .get(i)
            .ok_or_else(|| bad("no such window".into()))?;
        let end = self
            .offsets
            .get(i + 1)
            .copied()
            .unwrap_or(self.end_of_windows);
        let len = (end - start) as usize;
        if len > MAX_WINDOW_BYTES {
            return Err(bad(format!("{len} bytes, more than a window can hold")));
        }
        let mut buf = vec![0u8; len];
        self.file.seek(SeekFrom::Start(start)).map_err(io(&path))?;
        self.file.read_exact(&mut buf).map_err(io(&path))?;
        let social_bytes = 4 * SOCIAL_ROWS * SOCIAL_COLS;
        let rows = *buf
            .get(social_bytes)
            .ok_or_else(|| bad("truncated".into()))? as usize;
        if rows > MAP_ROWS || len != social_bytes + 1 + 4 * (rows * MAP_COLS + 2 * FUTURE_STEPS) {
            return Err(bad(format!("{len} bytes do not match {rows} map rows")));
        }
        let floats = |b: &[u8]| -> Vec<f32> {
            b.chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect()
        };
        let social = floats(&buf[..social_bytes]);
        let map = floats(&buf[social_bytes + 1..social_bytes + 1 + 4 * rows * MAP_COLS]);
        let future = floats(&buf[social_bytes + 1 + 4 * rows * MAP_COLS..]);
        if social
            .iter()
            .chain(&map)
            .chain(&future)
            .any(|v| !v.is_finite())
        {
            return Err(bad("holds NaN or infinity".into()));
        }
        let mut w = Window {
            social: [[0.0; SOCIAL_COLS]; SOCIAL_ROWS],
            map: Box::new([[0.0; MAP_COLS]; MAP_ROWS]),
            future: [[0.0; 2]; FUTURE_STEPS],
        };
        for (r, row) in w.social.iter_mut().enumerate() {
            row.copy_from_slice(&social[r * SOCIAL_COLS..(r + 1) * SOCIAL_COLS]);
        }
        for (r, row) in w.map.iter_mut().take(rows).enumerate() {
            row.copy_from_slice(&map[r * MAP_COLS..(r + 1) * MAP_COLS]);
        }
        for (k, p) in w.future.iter_mut().enumerate() {
            *p = [future[2 * k], future[2 * k + 1]];
        }
        Ok(w)
    }
}

/// Motion statistics of a set of windows' futures, for calibrating simulated pedestrians against
/// real tracks.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct WindowStats {
    /// Windows.
    pub windows: usize,
    /// Mean speed over the 6 s future (path length / 6 s), m/s.
    pub mean_speed_mps: f64,
    /// Median of that speed (m/s).
    pub median_speed_mps: f64,
    /// Standard deviation of that speed (m/s).
    pub sd_speed_mps: f64,
    /// Mean of that speed over windows moving at 0.3 m/s or more (m/s).
    pub moving_speed_mps: f64,
    /// Share of windows whose pedestrian stands (under 0.1 m/s over the future).
    pub standing_share: f64,
    /// Mean absolute heading change from the first to the last second of the future, over
    /// windows that move at least 1 m in each (deg).
    pub mean_turn_deg: f64,
}

/// Below this mean speed over the future (m/s) a window's pedestrian counts as standing.
pub const STANDING_FUTURE_MPS: f64 = 0.1;

/// Mean speed over a window's future: its path length from the last observation over 6 s (m/s).
pub fn future_speed_mps(future: &[[f32; 2]; FUTURE_STEPS]) -> f64 {
    let mut prev = [0.0f32, 0.0];
    let mut length = 0.0f64;
    for p in future {
        length += f64::from(p[0] - prev[0]).hypot(f64::from(p[1] - prev[1]));
        prev = *p;
    }
    length / (FUTURE_STEPS as f64 / 10.0)
}

/// A change of speed (m/s) from the last observed step to the last second of the future beyond
/// which a moving window's pedestrian counts as slowing or speeding up.
pub const SPEED_CHANGE_MPS: f64 = 0.3;

/// What a window's pedestrian does over its future, for errors by kind of motion.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MotionClass {
    /// Stands (mean speed below [`STANDING_FUTURE_MPS`]).
    Standing,
    /// Moves on at about its observed speed.
    Steady,
    /// Slows down or stops.
    Slowing,
    /// Speeds up or starts.
    Speeding,
}

impl MotionClass {
    /// Every class, in report order.
    pub const ALL: [Self; 4] = [Self::Standing, Self::Steady, Self::Slowing, Self::Speeding];

    /// Its name in reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Standing => "standing",
            Self::Steady => "steady",
            Self::Slowing => "slowing",
            Self::Speeding => "speeding",
        }
    }

    /// The class of `w`: the speed of its last observed step against its future's.
    pub fn of(w: &Window) -> Self {
        if future_speed_mps(&w.future) < STANDING_FUTURE_MPS {
            return Self::Standing;
        }
        let (prev, last) = w.last_two();
        let observed = (last - prev).length() * 10.0;
        let [a, b] = [w.future[FUTURE_STEPS - 11], w.future[FUTURE_STEPS - 1]];
        let end = f64::from(b[0] - a[0]).hypot(f64::from(b[1] - a[1]));
        if end < observed - SPEED_CHANGE_MPS {
            Self::Slowing
        } else if end > observed + SPEED_CHANGE_MPS {
            Self::Speeding
        } else {
            Self::Steady
        }
    }
}

impl WindowStats {
    /// Statistics of windows' futures ([`Window::future`]).
    pub fn of_futures(futures: &[[[f32; 2]; FUTURE_STEPS]]) -> Self {
        let mut speeds = Vec::new();
        let mut turns = Vec::new();
        for future in futures {
            speeds.push(future_speed_mps(future));
            let d = |a: [f32; 2], b: [f32; 2]| (f64::from(b[0] - a[0]), f64::from(b[1] - a[1]));
            let first = d([0.0, 0.0], future[9]);
            let last = d(future[FUTURE_STEPS - 11], future[FUTURE_STEPS - 1]);
            if first.0.hypot(first.1) >= 1.0 && last.0.hypot(last.1) >= 1.0 {
                let a = last.1.atan2(last.0) - first.1.atan2(first.0);
                let a = (a + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI)
                    - std::f64::consts::PI;
                turns.push(a.abs().to_degrees());
            }
        }
        let n = speeds.len();
        if n == 0 {
            return Self::default();
        }
        let mean = speeds.iter().sum::<f64>() / n as f64;
        let sd = (speeds.iter().map(|s| (s - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
        let standing =
            speeds.iter().filter(|s| **s < STANDING_FUTURE_MPS).count() as f64 / n as f64;
        let moving: Vec<f64> = speeds.iter().copied().filter(|s| *s >= 0.3).collect();
        speeds.sort_by(f64::total_cmp);
        Self {
            windows: n,
            mean_speed_mps: mean,
            median_speed_mps: speeds[n / 2],
            sd_speed_mps: sd,
            moving_speed_mps: if moving.is_empty() {
                0.0
            } else {
                moving.iter().sum::<f64>() / moving.len() as f64
            },
            standing_share: standing,
            mean_turn_deg: if turns.is_empty() {
                0.0
            } else {
                turns.iter().sum::<f64>() / turns.len() as f64
            },
        }
    }
}

impl std::fmt::Display for WindowStats {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} windows: speed mean {:.2} m/s, median {:.2}, sd {:.2}, of the moving (≥ 0.3 m/s) {:.2}; standing {:.1} %; turn over the future {:.1}° mean",
            self.windows,
            self.mean_speed_mps,
            self.median_speed_mps,
            self.sd_speed_mps,
            self.moving_speed_mps,
            100.0 * self.standing_share,
            self.mean_turn_deg
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn window(seed: f32) -> Window {
        let mut w = Window {
            social: [[0.0; SOCIAL_COLS]; SOCIAL_ROWS],
            map: Box::new([[0.0; MAP_COLS]; MAP_ROWS]),
            future: std::array::from_fn(|k| [seed * k as f32, -seed]),
        };
        w.social[0] = std::array::from_fn(|c| seed + c as f32);
        for r in 0..(seed as usize % 7) {
            w.map[r] = [1.0, r as f32, seed, 2.0, 3.0, 4.0];
        }
        w
    }

    fn header() -> DatasetHeader {
        DatasetHeader {
            mode: Mode::Causal,
            selection: Selection::Distance,
            source: "test".into(),
        }
    }

    #[test]
    fn windows_round_trip_in_any_order() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("d.windows");
        let mut w = DatasetWriter::create(&path, &header()).expect("create");
        let all: Vec<Window> = (1..=9).map(|s| window(s as f32)).collect();
        for x in &all {
            w.push(x).expect("push");
        }
        assert!(!path.exists(), "the file appears only when finished");
        assert_eq!(w.finish().expect("finish"), 9);
        let mut d = Dataset::open(&path).expect("open");
        assert_eq!(d.header(), &header());
        for i in [8, 0, 4, 3] {
            assert_eq!(d.get(i).expect("get"), all[i]);
        }
        assert!(d.get(9).is_err());
    }

    #[test]
    fn damaged_files_are_named_errors() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("d.windows");
        let mut w = DatasetWriter::create(&path, &header()).expect("create");
        w.push(&window(3.0)).expect("push");
        let mut nan = window(2.0);
        nan.future[5][0] = f32::NAN;
        assert!(
            w.push(&nan)
                .expect_err("a NaN window is refused")
                .to_string()
                .contains("window 1 holds NaN")
        );
        w.finish().expect("finish");
        let bytes = std::fs::read(&path).expect("read");
        let cut = dir.path().join("cut.windows");
        std::fs::write(&cut, &bytes[..bytes.len() - 3]).expect("write");
        let e = Dataset::open(&cut)
            .err()
            .expect("truncated file refused")
            .to_string();
        assert!(e.contains("cut.windows") && e.contains("end marker"), "{e}");
        let other = dir.path().join("other.windows");
        std::fs::write(&other, b"PAR1 not a dataset at all").expect("write");
        let e = Dataset::open(&other).err().expect("refused").to_string();
        assert!(e.contains("wrong magic"), "{e}");
    }
}

//! Input limits: sizes and values beyond these are refused with a clear error before anything
//! large is allocated. Documented, with their reasons, in docs/limits.md.

use std::io::Read;
use std::path::Path;

use crate::error::SimError;

/// Largest coordinate magnitude accepted in maps, track logs and scenarios (m). AV2 city frames
/// stay within ±10 km; UTM-sized values (≈ 10⁶ m) still fit.
pub const MAX_COORD_M: f64 = 1.0e7;
/// Most points in one polyline (lane boundary, centre line, area boundary, waypoint list).
pub const MAX_POLYLINE_POINTS: usize = 100_000;
/// Longest OpenDRIVE road (m); the roads of one file add up to at most ten times this.
pub const MAX_ROAD_LENGTH_M: f64 = 100_000.0;
/// Largest map file read (bytes); AV2 map archives are a few MB.
pub const MAX_MAP_FILE_BYTES: u64 = 256 << 20;
/// Largest scenario file read (bytes).
pub const MAX_SCENARIO_FILE_BYTES: u64 = 4 << 20;
/// Largest track-log (parquet) file read (bytes).
pub const MAX_TRACK_FILE_BYTES: u64 = 1 << 30;
/// Most rows in a track log.
pub const MAX_TRACK_ROWS: usize = 10_000_000;
/// Largest time-step index in a track log (AV2 logs have 110 or a few hundred).
pub const MAX_TIMESTEP: i64 = 100_000;
/// Most agents in one scenario.
pub const MAX_AGENTS: usize = 10_000;
/// Longest simulated duration (s).
pub const MAX_DURATION_S: f64 = 3_600.0;
/// Shortest tick (s).
pub const MIN_DT_S: f64 = 1.0e-3;
/// Most ticks in one run.
pub const MAX_TICKS: u64 = 1_000_000;
/// Most recorded agent states in one run (ticks × agents): bounds the run log's memory.
pub const MAX_RECORDED_STATES: u64 = 20_000_000;
/// Fastest vehicle speed accepted (m/s, = 250 km/h).
pub const MAX_VEHICLE_SPEED_MPS: f64 = 250.0 / 3.6;
/// Fastest pedestrian speed accepted (m/s, = 45 km/h, a sprinter).
pub const MAX_PEDESTRIAN_SPEED_MPS: f64 = 45.0 / 3.6;
/// Most seeds in one sweep.
pub const MAX_SEEDS: u64 = 100_000;
/// Most parallel jobs.
pub const MAX_JOBS: usize = 256;

/// Whether a coordinate is finite and within [`MAX_COORD_M`].
pub fn coord_ok(v: f64) -> bool {
    v.is_finite() && v.abs() <= MAX_COORD_M
}

/// Reads a whole file as text, refusing anything that is not a regular file or is larger than
/// `limit` bytes (so `/dev/zero` or a FIFO cannot make it read forever).
pub fn read_text(path: &Path, limit: u64) -> Result<String, SimError> {
    let io = |source| SimError::Io {
        path: path.to_path_buf(),
        source,
    };
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        return Err(SimError::Limit {
            path: path.to_path_buf(),
            message: "not a regular file".into(),
        });
    }
    let too_large = || SimError::Limit {
        path: path.to_path_buf(),
        message: format!("larger than the limit of {limit} bytes"),
    };
    if meta.len() > limit {
        return Err(too_large());
    }
    let file = std::fs::File::open(path).map_err(io)?;
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    file.take(limit + 1).read_to_end(&mut bytes).map_err(io)?;
    if bytes.len() as u64 > limit {
        return Err(too_large());
    }
    String::from_utf8(bytes).map_err(|e| SimError::Limit {
        path: path.to_path_buf(),
        message: format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
    })
}

//! Reader for AV2 motion-forecasting scenario parquet files (`scenario_*.parquet`).

use std::path::Path;

use glam::DVec2;
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::record::RowAccessor;

use crate::error::SimError;
use crate::limits::{MAX_COORD_M, MAX_TIMESTEP, MAX_TRACK_FILE_BYTES, MAX_TRACK_ROWS, coord_ok};

/// AV2 object type.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum ObjectType {
    /// `vehicle`.
    Vehicle,
    /// `pedestrian`.
    Pedestrian,
    /// `motorcyclist`.
    Motorcyclist,
    /// `cyclist`.
    Cyclist,
    /// `bus`.
    Bus,
    /// `static`.
    Static,
    /// `background`.
    Background,
    /// `construction`.
    Construction,
    /// `riderless_bicycle`.
    RiderlessBicycle,
    /// `unknown`.
    Unknown,
}

impl ObjectType {
    fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "vehicle" => Self::Vehicle,
            "pedestrian" => Self::Pedestrian,
            "motorcyclist" => Self::Motorcyclist,
            "cyclist" => Self::Cyclist,
            "bus" => Self::Bus,
            "static" => Self::Static,
            "background" => Self::Background,
            "construction" => Self::Construction,
            "riderless_bicycle" => Self::RiderlessBicycle,
            "unknown" => Self::Unknown,
            _ => return None,
        })
    }
}

/// One state of a track.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrackState {
    /// Time step index (10 Hz).
    pub timestep: i64,
    /// Position (city frame, m).
    pub position: DVec2,
    /// Heading (rad).
    pub heading_rad: f64,
    /// Velocity (m/s).
    pub velocity_mps: DVec2,
    /// The file's `observed` flag.
    pub observed: bool,
}

/// One track, states in time order.
#[derive(Clone, Debug, PartialEq)]
pub struct Track {
    /// Track id as in the file (`AV` for the ego).
    pub id: String,
    /// Object type.
    pub object_type: ObjectType,
    /// The file's `object_category`.
    pub category: i64,
    /// States ordered by time step.
    pub states: Vec<TrackState>,
}

impl Track {
    /// The state at `timestep`, if the track has one.
    pub fn at(&self, timestep: i64) -> Option<&TrackState> {
        let first = self.states.first()?.timestep;
        let i = usize::try_from(timestep - first).ok()?;
        self.states.get(i).filter(|s| s.timestep == timestep)
    }
}

/// A scenario's tracks in order of first appearance in the file.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackLog {
    /// Scenario id.
    pub scenario_id: String,
    /// Tracks.
    pub tracks: Vec<Track>,
}

/// Loads an AV2 scenario parquet file.
pub fn load(path: &Path) -> Result<TrackLog, SimError> {
    let perr = |message: String| SimError::Parquet {
        path: path.to_path_buf(),
        message,
    };
    let io = |source| SimError::Io {
        path: path.to_path_buf(),
        source,
    };
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        return Err(perr("not a regular file".into()));
    }
    if meta.len() > MAX_TRACK_FILE_BYTES {
        return Err(perr(format!(
            "{} bytes is over the limit of {MAX_TRACK_FILE_BYTES} bytes",
            meta.len()
        )));
    }
    let file = std::fs::File::open(path).map_err(io)?;
    let reader =
        SerializedFileReader::new(file).map_err(|e| perr(format!("not a parquet file: {e}")))?;
    let schema = reader.metadata().file_metadata().schema_descr_ptr();
    let col = |name: &str| -> Result<usize, SimError> {
        schema
            .columns()
            .iter()
            .position(|c| c.name() == name)
            .ok_or_else(|| perr(format!("missing column `{name}`")))
    };
    let (c_obs, c_id, c_type, c_cat, c_ts) = (
        col("observed")?,
        col("track_id")?,
        col("object_type")?,
        col("object_category")?,
        col("timestep")?,
    );
    let (c_x, c_y, c_h, c_vx, c_vy, c_scn) = (
        col("position_x")?,
        col("position_y")?,
        col("heading")?,
        col("velocity_x")?,
        col("velocity_y")?,
        col("scenario_id")?,
    );
    let total_rows = reader.metadata().file_metadata().num_rows();
    if usize::try_from(total_rows).map_or(true, |n| n > MAX_TRACK_ROWS) {
        return Err(perr(format!(
            "{total_rows} rows is over the limit of {MAX_TRACK_ROWS}"
        )));
    }
    let rows = reader.get_row_iter(None).map_err(|e| perr(e.to_string()))?;
    let mut scenario_id = String::new();
    let mut tracks: Vec<Track> = Vec::new();
    let mut index: std::collections::HashMap<String, usize> = std::collections::HashMap::new();
    for (r, row) in rows.enumerate() {
        let row = row.map_err(|e| perr(format!("row {r}: {e}")))?;
        let field = |what: &str, e: parquet::errors::ParquetError| {
            perr(format!("row {r}: column `{what}`: {e}"))
        };
        let id = row
            .get_string(c_id)
            .map_err(|e| field("track_id", e))?
            .clone();
        let type_name = row
            .get_string(c_type)
            .map_err(|e| field("object_type", e))?;
        let object_type = ObjectType::parse(type_name).ok_or_else(|| {
            perr(format!(
                "row {r}: column `object_type`: unknown type `{type_name}`"
            ))
        })?;
        let state = TrackState {
            timestep: row.get_long(c_ts).map_err(|e| field("timestep", e))?,
            position: DVec2::new(
                row.get_double(c_x).map_err(|e| field("position_x", e))?,
                row.get_double(c_y).map_err(|e| field("position_y", e))?,
            ),
            heading_rad: row.get_double(c_h).map_err(|e| field("heading", e))?,
            velocity_mps: DVec2::new(
                row.get_double(c_vx).map_err(|e| field("velocity_x", e))?,
                row.get_double(c_vy).map_err(|e| field("velocity_y", e))?,
            ),
            observed: row.get_bool(c_obs).map_err(|e| field("observed", e))?,
        };
        if !(coord_ok(state.position.x) && coord_ok(state.position.y)) {
            return Err(perr(format!(
                "row {r}: track `{id}`: position {} is not finite or beyond ±{MAX_COORD_M} m",
                state.position
            )));
        }
        if !(state.heading_rad.is_finite() && state.velocity_mps.is_finite()) {
            return Err(perr(format!(
                "row {r}: track `{id}`: non-finite heading or velocity"
            )));
        }
        if !(0..=MAX_TIMESTEP).contains(&state.timestep) {
            return Err(perr(format!(
                "row {r}: track `{id}`: time step {} outside 0…{MAX_TIMESTEP}",
                state.timestep
            )));
        }
        if scenario_id.is_empty() {
            scenario_id = row
                .get_string(c_scn)
                .map_err(|e| field("scenario_id", e))?
                .clone();
        }
        let category = row
            .get_long(c_cat)
            .map_err(|e| field("object_category", e))?;
        let i = *index.entry(id.clone()).or_insert_with(|| {
            tracks.push(Track {
                id: id.clone(),
                object_type,
                category,
                states: Vec::new(),
            });
            tracks.len() - 1
        });
        tracks[i].states.push(state);
    }
    for t in &mut tracks {
        t.states.sort_by_key(|s| s.timestep);
        if let Some(w) = t.states.windows(2).find(|w| w[0].timestep == w[1].timestep) {
            return Err(perr(format!(
                "track `{}`: two states at time step {}",
                t.id, w[0].timestep
            )));
        }
    }
    Ok(TrackLog {
        scenario_id,
        tracks,
    })
}

//! Reader for AV2 motion-forecasting scenario parquet files (`scenario_*.parquet`).

use std::path::Path;

use glam::DVec2;
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::record::RowAccessor;

use crate::components::{AgentKind, Footprint};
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
    /// Every type, in the order above.
    pub const ALL: [ObjectType; 10] = [
        Self::Vehicle,
        Self::Pedestrian,
        Self::Motorcyclist,
        Self::Cyclist,
        Self::Bus,
        Self::Static,
        Self::Background,
        Self::Construction,
        Self::RiderlessBicycle,
        Self::Unknown,
    ];

    /// The file's name of the type (`riderless_bicycle`, …).
    pub fn name(self) -> &'static str {
        match self {
            Self::Vehicle => "vehicle",
            Self::Pedestrian => "pedestrian",
            Self::Motorcyclist => "motorcyclist",
            Self::Cyclist => "cyclist",
            Self::Bus => "bus",
            Self::Static => "static",
            Self::Background => "background",
            Self::Construction => "construction",
            Self::RiderlessBicycle => "riderless_bicycle",
            Self::Unknown => "unknown",
        }
    }

    fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.name() == s)
    }

    /// The footprint the type is given (AV2 logs carry no sizes): car 4.6 × 1.9 m, bus
    /// 12 × 2.55 m, motorcycle 2.2 × 0.8 m, bicycle 1.8 × 0.6 m, pedestrian 0.5 × 0.6 m, and
    /// 1 × 1 m for static, background, construction and unknown objects.
    pub fn footprint(self) -> Footprint {
        let fp = |length_m, width_m| Footprint { length_m, width_m };
        match self {
            Self::Vehicle => Footprint::CAR,
            Self::Bus => fp(12.0, 2.55),
            Self::Motorcyclist => fp(2.2, 0.8),
            Self::Cyclist | Self::RiderlessBicycle => fp(1.8, 0.6),
            Self::Pedestrian => Footprint::PEDESTRIAN,
            Self::Static | Self::Background | Self::Construction | Self::Unknown => fp(1.0, 1.0),
        }
    }

    /// The agent kind of the type: pedestrians are pedestrians (predicted, and touching vehicles
    /// only); every other road user and object is a vehicle-kind body.
    pub fn agent_kind(self) -> AgentKind {
        if self == Self::Pedestrian {
            AgentKind::Pedestrian
        } else {
            AgentKind::Vehicle
        }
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
    /// The file's `city` column (`austin`, `PIT`, …), when it has one.
    pub city: Option<String>,
    /// Tracks.
    pub tracks: Vec<Track>,
}

impl TrackLog {
    /// The `AV` track (the logging vehicle), if the log has one.
    pub fn av(&self) -> Option<&Track> {
        self.tracks.iter().find(|t| t.id == "AV")
    }

    /// Time steps from the first to the last state of any track.
    pub fn steps(&self) -> Option<(i64, i64)> {
        let first = self
            .tracks
            .iter()
            .filter_map(|t| t.states.first())
            .map(|s| s.timestep)
            .min()?;
        let last = self
            .tracks
            .iter()
            .filter_map(|t| t.states.last())
            .map(|s| s.timestep)
            .max()?;
        Some((first, last))
    }
}

/// AV2 city names and the codes its map file names use.
const CITY_CODES: [(&str, &str); 6] = [
    ("austin", "ATX"),
    ("dearborn", "DTW"),
    ("miami", "MIA"),
    ("palo-alto", "PAO"),
    ("pittsburgh", "PIT"),
    ("washington-dc", "WDC"),
];

/// Checks that `map` (loaded from `map_path`) is the map of `log` (read from `log_path`): a map
/// file named for another log (`log_map_archive_<id>…`) or another city (`…____<CODE>_city_…`)
/// is refused, and so is a map whose extent (plus 50 m) holds fewer than half of the logged
/// positions (the map of another place).
pub fn check_map(
    log_path: &Path,
    log: &TrackLog,
    map_path: &Path,
    map: &crate::map::RoadMap,
) -> Result<(), SimError> {
    let mismatch = |message: String| SimError::MapMismatch {
        path: map_path.to_path_buf(),
        message,
    };
    let stem = map_path
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    let named = stem.strip_prefix("log_map_archive_");
    let id = named.map(|s| s.split("____").next().unwrap_or(s));
    if let Some(id) = id
        && !log.scenario_id.is_empty()
        && id != log.scenario_id
    {
        return Err(mismatch(format!(
            "map of log `{id}`, but {} is log `{}`; pass the map of the same log",
            log_path.display(),
            log.scenario_id
        )));
    }
    let map_city = named
        .and_then(|s| s.split("____").nth(1))
        .and_then(|c| c.split("_city_").next());
    if let (Some(code), Some(city)) = (map_city, log.city.as_deref()) {
        let log_code = CITY_CODES
            .iter()
            .find(|(name, c)| name.eq_ignore_ascii_case(city) || c.eq_ignore_ascii_case(city))
            .map_or(city, |(_, c)| c);
        if !log_code.eq_ignore_ascii_case(code) {
            return Err(mismatch(format!(
                "a map of city {code}, but {} was logged in {city}",
                log_path.display()
            )));
        }
    }
    let (lo, hi) = map.extent();
    let (lo, hi) = (lo - DVec2::splat(50.0), hi + DVec2::splat(50.0));
    let (mut on, mut all) = (0usize, 0usize);
    for s in log.tracks.iter().flat_map(|t| &t.states) {
        all += 1;
        on += usize::from(s.position.cmpge(lo).all() && s.position.cmple(hi).all());
    }
    if all > 0 && 2 * on < all {
        return Err(mismatch(format!(
            "only {on} of {all} track positions of {} lie on this map (extent {lo} … {hi}); is it the map of another place?",
            log_path.display()
        )));
    }
    Ok(())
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
    let c_city = schema.columns().iter().position(|c| c.name() == "city");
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
    let mut city: Option<String> = None;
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
        if let Some(c) = c_city
            && city.is_none()
        {
            city = Some(row.get_string(c).map_err(|e| field("city", e))?.clone());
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
        city,
        tracks,
    })
}

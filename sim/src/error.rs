//! Errors of the sim crate; every one names the file and the place in it.

use std::path::PathBuf;

/// Errors raised while loading maps, track logs or building a world.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A file is not valid JSON of the expected shape.
    #[error("{path}: {message}")]
    Json {
        /// The file.
        path: PathBuf,
        /// What serde said, with line and column.
        message: String,
    },
    /// A map element is malformed; `element` is a dotted path such as `lane_segments.123.centerline`.
    #[error("{path}: {element}: {message}")]
    MapElement {
        /// The file.
        path: PathBuf,
        /// The element's dotted path.
        element: String,
        /// What is wrong with it.
        message: String,
    },
    /// An XML file (OpenDRIVE, OpenSCENARIO) is malformed or uses something not supported.
    #[error("{path}:{line}:{col}: {message}")]
    Xml {
        /// The file.
        path: PathBuf,
        /// 1-based line of the element.
        line: u32,
        /// 1-based column of the element.
        col: u32,
        /// What is wrong, after the element's tag (`<road>: …`) where there is one.
        message: String,
    },
    /// A parquet track log is malformed.
    #[error("{path}: {message}")]
    Parquet {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A map that is not the map of the track log it is used with.
    #[error("{path}: {message}")]
    MapMismatch {
        /// The map file.
        path: PathBuf,
        /// What does not match.
        message: String,
    },
    /// An unknown built-in map name.
    #[error("unknown built-in map `{0}` (known: {known})", known = crate::map::builtin::NAMES.join(", "))]
    UnknownMap(String),
    /// A spawn request that cannot be placed on the map.
    #[error("spawn: {0}")]
    Spawn(String),
    /// An input beyond the documented limits (docs/limits.md).
    #[error("{path}: {message}")]
    Limit {
        /// The file (or `-` for a command-line value).
        path: PathBuf,
        /// Which limit, and the value found.
        message: String,
    },
    /// Something went wrong inside a tick (a non-finite state, a broken prediction).
    #[error(transparent)]
    Fault(#[from] crate::fault::Fault),
}

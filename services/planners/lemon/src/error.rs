//! Error type of the planner library.

use thiserror::Error;

/// Everything that can go wrong while reading a map, a robot or planning.
#[derive(Debug, Error)]
pub enum LemonError {
    /// A line of an obstacle point file is not two finite numbers.
    #[error("points file line {line}: {reason}")]
    BadPointLine {
        /// One-based line number.
        line: usize,
        /// What was wrong with the line.
        reason: String,
    },
    /// The map has no obstacle point or no free pixel.
    #[error("empty map: {0}")]
    EmptyMap(String),
    /// The map would need more pixels than allowed.
    #[error("map too large: {width} x {height} pixels (limit {limit} pixels)")]
    MapTooLarge {
        /// Width in pixels.
        width: usize,
        /// Height in pixels.
        height: usize,
        /// Maximum number of pixels.
        limit: usize,
    },
    /// A floor plan image could not be decoded.
    #[error("image: {0}")]
    Image(String),
    /// A numeric parameter is out of its valid range.
    #[error("invalid parameter `{name}`: {reason}")]
    InvalidParameter {
        /// Name of the field or option.
        name: String,
        /// What was wrong.
        reason: String,
    },
    /// A map description (ROS YAML) or its image is wrong; the message never quotes the file.
    #[error("map file: field `{field}` {reason}")]
    MapFile {
        /// The YAML key (or `yaml` for the document itself).
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The robot description could not be parsed.
    #[error("robot description: {0}")]
    RobotConfig(String),
    /// The start pose is not a collision-free configuration.
    #[error("start pose ({x:.3}, {y:.3}, {theta:.3}) is in collision with an obstacle or outside the map")]
    StartInCollision {
        /// x in metres.
        x: f64,
        /// y in metres.
        y: f64,
        /// Heading in radians.
        theta: f64,
    },
    /// I/O error with the path that failed.
    #[error("{path}: {source}")]
    Io {
        /// File that could not be read or written.
        path: String,
        /// Underlying error.
        source: std::io::Error,
    },
}

/// Result alias of the library.
pub type Result<T> = std::result::Result<T, LemonError>;

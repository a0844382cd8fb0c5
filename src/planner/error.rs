//! Typed errors of the planner: bad input is refused before the search starts, and the search
//! itself fails only when the goal cannot be reached or its bound is hit.

use std::fmt;

use thiserror::Error;

use crate::error::ConfigError;

/// Which end of the plan a point error is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Endpoint {
    /// The vehicle's position at the present map's time.
    Start,
    /// Where the vehicle is to go.
    Goal,
}

impl fmt::Display for Endpoint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Start => "Start",
            Self::Goal => "Goal",
        })
    }
}

/// A plan that cannot be made. Nothing is planned; the caller's inputs are untouched.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PlanError {
    /// The planner's configuration is invalid (the error names the field).
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The series holds no map, not even the present one.
    #[error("Map series has no map")]
    NoMap,
    /// A geometry number the maps cannot be laid out with.
    #[error("Map geometry {name} = {value} must be {requirement}")]
    InvalidGeometry {
        /// The geometry field (`origin_x`, `origin_y`, `resolution`, `nx`, `ny`).
        name: &'static str,
        /// The value given.
        value: f64,
        /// What it must be.
        requirement: &'static str,
    },
    /// A map whose number of cells is not `nx * ny`.
    #[error("Map {map} has {len} cells, its geometry needs {expected}")]
    SizeMismatch {
        /// Index of the map in the series (0 = the present map).
        map: usize,
        /// Cells given.
        len: usize,
        /// `nx * ny`.
        expected: usize,
    },
    /// A map time that is NaN or infinite.
    #[error("Map {map} has a non-finite time {time}")]
    NonFiniteTime {
        /// Index of the map in the series.
        map: usize,
        /// The time given (s).
        time: f64,
    },
    /// A map not strictly later than the one before it.
    #[error("Map {map} time {time} does not follow the previous map's time {previous}")]
    TimeNotIncreasing {
        /// Index of the map in the series.
        map: usize,
        /// Its time (s).
        time: f64,
        /// The previous map's time (s).
        previous: f64,
    },
    /// An occupancy probability that is NaN or outside [0, 1]. Refused, not clamped: the
    /// estimator's maps are in [0, 1], so such a value is a conversion bug upstream.
    #[error("Map {map} cell {index} has probability {value}, outside [0, 1]")]
    BadProbability {
        /// Index of the map in the series.
        map: usize,
        /// Row-major index of the cell (x fastest).
        index: usize,
        /// The value given.
        value: f64,
    },
    /// A start or goal coordinate that is NaN or infinite.
    #[error("{endpoint} ({x}, {y}) is not finite")]
    NonFinitePoint {
        /// Start or goal.
        endpoint: Endpoint,
        /// x given (m).
        x: f64,
        /// y given (m).
        y: f64,
    },
    /// A start or goal outside the field rectangle.
    #[error("{endpoint} ({x}, {y}) is outside the field")]
    OutsideField {
        /// Start or goal.
        endpoint: Endpoint,
        /// x given (m).
        x: f64,
        /// y given (m).
        y: f64,
    },
    /// A series so long for its time step that the search's states cannot be numbered.
    #[error("Map series spans {layers} time steps, too many to search")]
    TooManyLayers {
        /// Time steps from t0 to where the maps settle.
        layers: f64,
    },
    /// Every way to the goal enters a blocked cell (see `PlannerConfig::blocking_probability`).
    #[error(
        "Goal cannot be reached without entering a blocked cell ({expansions} states searched)"
    )]
    Unreachable {
        /// States expanded before the search ran out of them.
        expansions: usize,
    },
    /// The search expanded `max_expansions` states without reaching the goal.
    #[error("Search reached max_expansions = {max_expansions} before the goal")]
    SearchBound {
        /// The bound that was hit.
        max_expansions: usize,
    },
}

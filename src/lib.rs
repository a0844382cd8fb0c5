//! probmap: the probability map of an environment with moving, indistinguishable obstacles
//! (Jun & D'Andrea), as a plain estimator library and, behind the `node` feature, a ROS 2 node.
//!
//! The estimator modules know nothing of ROS: [`grid`] (field and index conventions), [`belief`]
//! (one obstacle's mass), [`motion`] (prediction, eq. 2), [`sensor`] (the cone and eq. 1),
//! [`association`] (Algorithm 1, eq. 7-11), [`map`] (Map_T, eq. 3), [`estimator`] (D, time and
//! scans), [`sim`] (a seeded RoboFlag world with ground truth), and [`sum`] (compensated sums).
#![warn(missing_docs)]

pub mod association;
pub mod belief;
pub mod error;
pub mod estimator;
pub mod grid;
pub mod map;
pub mod motion;
pub mod planner;
pub mod sensor;
pub mod sim;
pub mod sum;

#[cfg(feature = "node")]
pub mod ros;

pub use belief::Belief;
pub use error::{ConfigError, EstimateError, ScanError};
pub use estimator::{Decision, DecisionKind, Estimator, EstimatorConfig, Scan};
pub use grid::{Cell, Grid, Pose2, Window};
pub use sensor::Detection;

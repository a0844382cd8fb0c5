//! The sensor: a cone at the vehicle pose, Gaussian noise, the measurement update (eq. 1) and
//! negative information from what a scan did not see.
//!
//! STUB: the API is fixed; the bodies are being written.

use crate::belief::Belief;
use crate::error::{ConfigError, EstimateError};
use crate::grid::{Grid, Pose2, Window};

/// One detected obstacle in the map frame: position (m) and heading (rad).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Detection {
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
    /// Heading (rad).
    pub yaw: f64,
}

/// The `sensor.*` parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorParams {
    /// Cone radius R_s (m).
    pub range: f64,
    /// Cone full aperture Omega_r (rad).
    pub angle: f64,
    /// Position noise standard deviation (m).
    pub sigma_xy: f64,
    /// Heading noise standard deviation of the wrapped normal (rad).
    pub sigma_theta: f64,
    /// Probability P_d that an obstacle inside the cone is detected.
    pub detection_probability: f64,
}

impl Default for SensorParams {
    fn default() -> Self {
        Self {
            range: 10.0,
            angle: std::f64::consts::FRAC_PI_3,
            sigma_xy: 0.5,
            sigma_theta: 0.2,
            detection_probability: 0.9,
        }
    }
}

impl SensorParams {
    /// Checks every number (finite, positive, P_d in (0, 1], angle in (0, 2*pi]).
    pub fn validate(&self) -> Result<(), ConfigError> {
        todo!("SensorParams::validate")
    }

    /// The field of view at `vehicle`.
    pub fn cone(&self, vehicle: Pose2) -> Cone {
        Cone {
            apex: vehicle,
            range: self.range,
            half_angle: 0.5 * self.angle,
        }
    }
}

/// The field of view: a circular sector of radius `range` and half-angle `half_angle` about the
/// apex's yaw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cone {
    /// Vehicle pose.
    pub apex: Pose2,
    /// Radius (m).
    pub range: f64,
    /// Half the aperture (rad).
    pub half_angle: f64,
}

impl Cone {
    /// Whether point (x, y) is inside the cone.
    pub fn contains(&self, x: f64, y: f64) -> bool {
        let _ = (x, y);
        todo!("Cone::contains")
    }
}

/// Fraction of each (x, y) cell that lies inside a cone, over the window bounding it.
#[derive(Debug, Clone, PartialEq)]
pub struct Coverage {
    /// Cells the cone touches; `None` when the cone misses the field.
    pub window: Option<Window>,
    /// Fraction in [0, 1] per cell of the window, `[iy - y0][ix - x0]`.
    pub fraction: Vec<f64>,
}

/// The cone's coverage of every cell it touches.
pub fn coverage(grid: &Grid, cone: &Cone) -> Coverage {
    let _ = (grid, cone);
    todo!("sensor::coverage")
}

/// f(m | x) integrated over each state cell and masked by the cone, on a window around the
/// detection; laid out as a belief, `[k][iy - y0][ix - x0]`. Values are relative (any constant
/// factor cancels in eq. 1 and eq. 4).
#[derive(Debug, Clone, PartialEq)]
pub struct Likelihood {
    /// Cells where the likelihood is not negligible.
    pub window: Window,
    /// Likelihood per state cell of the window.
    pub values: Vec<f64>,
}

impl SensorParams {
    /// The likelihood of `detection`, or `None` when it is zero on every cell of the cone.
    pub fn likelihood(
        &self,
        grid: &Grid,
        cone: &Coverage,
        detection: &Detection,
    ) -> Option<Likelihood> {
        let _ = (grid, cone, detection);
        todo!("SensorParams::likelihood")
    }
}

/// Eq. 4: the posterior of an obstacle whose prior is uniform, i.e. the normalised likelihood.
pub fn posterior_from_uniform(grid: &Grid, likelihood: &Likelihood, time: f64) -> Belief {
    let _ = (grid, likelihood, time);
    todo!("sensor::posterior_from_uniform")
}

/// Eq. 1: b <- b * f(m|x) / sum(b * f(m|x)). Refuses, leaving `belief` untouched, when the
/// belief and the likelihood do not overlap.
pub fn measurement_update(
    belief: &mut Belief,
    likelihood: &Likelihood,
) -> Result<(), EstimateError> {
    let _ = (belief, likelihood);
    todo!("sensor::measurement_update")
}

/// Negative information: b <- b * (1 - P_d * coverage), renormalised, for an obstacle the scan
/// did not see.
pub fn negative_update(
    belief: &mut Belief,
    coverage: &Coverage,
    detection_probability: f64,
) -> Result<(), EstimateError> {
    let _ = (belief, coverage, detection_probability);
    todo!("sensor::negative_update")
}

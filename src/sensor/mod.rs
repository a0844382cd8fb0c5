//! The sensor: a cone at the vehicle pose, Gaussian noise, the measurement update (eq. 1) and
//! negative information from what a scan did not see. The math is docs/MODEL.md, "The sensor and
//! eq. 1" and "Negative information".
//!
//! The likelihood f(m | x) of a detection m = (x_m, y_m, theta_m) given the state
//! x = (x, y, theta) is
//!
//! ```text
//! f(m | x) = N(x_m - x; sigma_xy) * N(y_m - y; sigma_xy) * WN(theta_m - theta; sigma_theta)
//!            * [ (x, y) inside the cone ]
//! ```
//!
//! with N the normal density and WN the wrapped normal, integrated over each state cell (not
//! sampled at its centre; docs/MODEL.md "Cell-integrated likelihoods" says why) and weighed by
//! the fraction of the cell inside the cone.
//!
//! - `cone.rs`: the [`Cone`], its sector geometry and its [`Coverage`] of the cells;
//! - `likelihood.rs`: the cell-integrated [`Likelihood`] and its 6-sigma cut;
//! - `update.rs`: eq. 1 ([`measurement_update`]), eq. 4 ([`posterior_from_uniform`]) and
//!   negative information ([`negative_update`]);
//! - `erf.rs`: the error function and the normal's mass over an interval.

mod cone;
mod erf;
mod likelihood;
mod update;

use std::f64::consts::TAU;

use crate::error::ConfigError;
use crate::grid::{Cell, Window};

pub use cone::{coverage, Cone, Coverage};
pub use erf::{erf, erfc, normal_mass};
pub use likelihood::{Likelihood, LIKELIHOOD_CUTOFF_SIGMAS};
pub use update::{
    measurement_update, negative_update, posterior_from_uniform, RENORMALISE_TOLERANCE,
};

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
    /// Checks every number (finite, positive, P_d in (0, 1], angle in (0, 2*pi]); the error
    /// names the parameter as docs/INTERFACE.md does (`sensor.range`, ...).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let all = [
            ("sensor.range", self.range),
            ("sensor.angle", self.angle),
            ("sensor.sigma_xy", self.sigma_xy),
            ("sensor.sigma_theta", self.sigma_theta),
            ("sensor.detection_probability", self.detection_probability),
        ];
        for (name, value) in all {
            if !value.is_finite() {
                return Err(ConfigError::NotFinite { name, value });
            }
        }
        for (name, value) in all {
            if value <= 0.0 {
                return Err(ConfigError::NotPositive { name, value });
            }
        }
        for (name, value, max) in [
            ("sensor.angle", self.angle, TAU),
            (
                "sensor.detection_probability",
                self.detection_probability,
                1.0,
            ),
        ] {
            if value > max {
                return Err(ConfigError::OutOfRange {
                    name,
                    value,
                    min: 0.0,
                    max,
                });
            }
        }
        Ok(())
    }
}

// Windows of cells, shared by the cone's coverage and the likelihood.

/// The cells of `grid` whose extent along one axis meets `[lo, hi]` (m), as a half-open index
/// range; empty when the interval misses the field.
fn cells_meeting(lo: f64, hi: f64, origin: f64, resolution: f64, n: usize) -> (usize, usize) {
    let first = ((lo - origin) / resolution).floor();
    let last = ((hi - origin) / resolution).floor();
    if !(first.is_finite() && last.is_finite()) || last < 0.0 || first >= n as f64 {
        return (0, 0);
    }
    let first = first.max(0.0) as usize;
    let last = (last.min(n as f64 - 1.0)) as usize;
    (first, last + 1)
}

/// The tightest window holding every positive value of `values` (laid out over `window`, one
/// layer), or `None` when none is positive.
fn positive_bounds(values: &[f64], window: Window) -> Option<Window> {
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for (i, &v) in values.iter().enumerate() {
        if v > 0.0 {
            let (ix, iy) = (window.x0 + i % window.nx, window.y0 + i / window.nx);
            x0 = x0.min(ix);
            y0 = y0.min(iy);
            x1 = x1.max(ix + 1);
            y1 = y1.max(iy + 1);
        }
    }
    (x1 > 0).then(|| Window {
        x0,
        y0,
        nx: x1 - x0,
        ny: y1 - y0,
    })
}

/// `layers` layers of `values` laid out over `from`, cut down to `to` (inside `from`).
fn crop(values: &[f64], from: Window, to: Window, layers: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(to.cells() * layers);
    for layer in values.chunks_exact(from.cells()).take(layers) {
        for iy in to.y0..to.y1() {
            let start = from.offset(Cell::new(to.x0, iy));
            out.extend_from_slice(&layer[start..start + to.nx]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::belief::Belief;
    use crate::grid::{Grid, Pose2};

    /// A sensor whose cone covers the whole paper field from the origin.
    pub(super) fn everywhere() -> SensorParams {
        SensorParams {
            range: 100.0,
            angle: TAU,
            ..SensorParams::default()
        }
    }

    /// Eq. 4's posterior of a detection at (x, y) with position noise `sigma` (heading 1 rad,
    /// sigma_theta 1 rad), at time 2.5 s.
    pub(super) fn blob(g: &Grid, x: f64, y: f64, sigma: f64) -> Belief {
        let p = SensorParams {
            sigma_xy: sigma,
            sigma_theta: 1.0,
            ..everywhere()
        };
        let cov = coverage(g, &p.cone(Pose2::default()));
        let lik = p
            .likelihood(g, &cov, &Detection { x, y, yaw: 1.0 })
            .unwrap();
        posterior_from_uniform(g, &lik, 2.5)
    }

    #[test]
    fn validate_names_the_parameter() {
        assert_eq!(SensorParams::default().validate(), Ok(()));
        let bad = |f: fn(&mut SensorParams)| {
            let mut p = SensorParams::default();
            f(&mut p);
            p.validate().unwrap_err()
        };
        assert!(matches!(
            bad(|p| p.range = f64::NAN),
            ConfigError::NotFinite {
                name: "sensor.range",
                ..
            }
        ));
        assert!(matches!(
            bad(|p| p.range = 0.0),
            ConfigError::NotPositive {
                name: "sensor.range",
                ..
            }
        ));
        assert!(matches!(
            bad(|p| p.angle = 7.0),
            ConfigError::OutOfRange {
                name: "sensor.angle",
                ..
            }
        ));
        assert!(matches!(
            bad(|p| p.sigma_xy = -1.0),
            ConfigError::NotPositive {
                name: "sensor.sigma_xy",
                ..
            }
        ));
        assert!(matches!(
            bad(|p| p.sigma_theta = f64::INFINITY),
            ConfigError::NotFinite {
                name: "sensor.sigma_theta",
                ..
            }
        ));
        assert!(matches!(
            bad(|p| p.detection_probability = 1.5),
            ConfigError::OutOfRange {
                name: "sensor.detection_probability",
                ..
            }
        ));
        let full = SensorParams {
            angle: TAU,
            detection_probability: 1.0,
            ..SensorParams::default()
        };
        assert_eq!(full.validate(), Ok(()));
        assert_eq!(
            bad(|p| p.detection_probability = 0.0).to_string(),
            "Parameter sensor.detection_probability must be positive, got 0"
        );
    }
}

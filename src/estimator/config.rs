//! What the estimator is built from ([`EstimatorConfig`]) and how it spends its work
//! ([`EstimatorTuning`], a field of the configuration), both checked before anything is built.

use crate::association::{AssociationMethod, AssociationSpace};
use crate::error::ConfigError;
use crate::grid::Grid;
use crate::motion::MotionParams;
use crate::sensor::SensorParams;

/// How the estimator spends its work. None of it changes the paper's math beyond the stated
/// epsilon; the defaults suit both the paper's field and a 400 x 400 one (the measurements
/// behind them: docs/PERFORMANCE.md, "src/estimator.rs").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorTuning {
    /// Beliefs' cells a prediction step must touch before it is split across the cores
    /// (default 50 000; `usize::MAX`: never, 0: always, for every phase). The p_i of a detection
    /// (likelihood cells times obstacles), negative information (beliefs' cells) and the fusion
    /// of Map_T with every P_i(c) (field cells times obstacles) go parallel at 20 times as many
    /// cells, for a cell of them costs a twentieth of a predicted one. Below the threshold the
    /// hand-off to the other threads costs more than it saves. Either way the results are the
    /// same bits.
    pub parallel_min_cells: usize,
    /// Most probability mass a belief's support trimming may drop per prediction step
    /// (default 1e-12; 0 disables trimming). At most 1e-6. See docs/MODEL.md "Support
    /// trimming".
    pub support_epsilon: f64,
    /// Longest jump (s) predicted step by step (default 60 s); a longer one makes every belief
    /// the model's long-run belief. Why that is sound: docs/MODEL.md "The long-run belief for
    /// long jumps".
    pub max_prediction_horizon: f64,
    /// Side (m) of the coarse level's cells (default 1.0, the paper's cell; 0 turns the level
    /// off). The cells are f x f of the field's, f the largest integer up to
    /// `coarse_cell / resolution` dividing both cell counts; with f < 2 there is no coarse level,
    /// so a field of 1 m cells (the paper's) is untouched. See docs/MODEL.md "The coarse level".
    pub coarse_cell: f64,
    /// Fewest heading bins of the coarse level (default 36, at least 4): the field's bins are
    /// pooled h at a time, h the largest divisor of `heading_bins` leaving at least this many.
    pub coarse_heading_bins: usize,
    /// Position spread (in coarse cells) from which a belief is held at the coarse level: the
    /// standard deviation along its narrower principal axis (default 2, at least 0.5; why 2:
    /// docs/MODEL.md "The coarse level").
    pub coarsen_spread: f64,
}

impl Default for EstimatorTuning {
    fn default() -> Self {
        Self {
            parallel_min_cells: 50_000,
            support_epsilon: 1e-12,
            max_prediction_horizon: 60.0,
            coarse_cell: 1.0,
            coarse_heading_bins: 36,
            coarsen_spread: 2.0,
        }
    }
}

impl EstimatorTuning {
    /// Checks the numbers: the epsilon finite in [0, 1e-6], the horizon finite and positive, the
    /// coarse cell finite and not negative, at least 4 coarse heading bins, the coarsening
    /// spread finite and at least 0.5 coarse cells.
    pub fn validate(&self) -> Result<(), ConfigError> {
        ConfigError::require_in("support_epsilon", self.support_epsilon, 0.0, 1e-6)?;
        ConfigError::require_in("coarse_cell", self.coarse_cell, 0.0, f64::INFINITY)?;
        ConfigError::require_in(
            "coarse_heading_bins",
            self.coarse_heading_bins as f64,
            4.0,
            f64::INFINITY,
        )?;
        ConfigError::require_in("coarsen_spread", self.coarsen_spread, 0.5, f64::INFINITY)?;
        let horizon = self.max_prediction_horizon;
        if !horizon.is_finite() {
            return Err(ConfigError::NotFinite {
                name: "max_prediction_horizon",
                value: horizon,
            });
        }
        if horizon <= 0.0 {
            return Err(ConfigError::NotPositive {
                name: "max_prediction_horizon",
                value: horizon,
            });
        }
        Ok(())
    }
}

/// Everything the estimator is built from; the fields mirror the node's parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimatorConfig {
    /// The field and its cells.
    pub grid: Grid,
    /// l, the number of obstacles (`obstacle_count`, default 8).
    pub obstacle_count: usize,
    /// Longest prediction step (s, `dt`, default 0.5).
    pub dt: f64,
    /// The a-priori motion statistics.
    pub motion: MotionParams,
    /// The sensor.
    pub sensor: SensorParams,
    /// Where p_i is integrated (`association.space`, default xyt).
    pub association_space: AssociationSpace,
    /// Joint assignment on eq. 7 (the paper, default) or the nearest-neighbour baseline
    /// (`association.method`).
    pub association_method: AssociationMethod,
    /// Detections a new obstacle needs before it is confirmed (`association.confirm_new_after`,
    /// default 1 = the paper: at once). How N > 1 is read: docs/MODEL.md "Deferred
    /// confirmation".
    pub confirm_new_after: usize,
    /// Whether scans that miss an obstacle lower its mass in the cone (`negative_information`).
    pub negative_information: bool,
    /// Footprint radius for the map (m, `obstacle_radius`, default 0 = centres).
    pub obstacle_radius: f64,
    /// How much older than the beliefs a scan may be and still be applied (s, `max_scan_age`).
    pub max_scan_age: f64,
    /// How the estimator spends its work (default [`EstimatorTuning::default`]; the coarse
    /// level's numbers are the node's `coarse.*`, the rest library settings).
    pub tuning: EstimatorTuning,
}

impl EstimatorConfig {
    /// The paper's RoboFlag scenario with the sensor we chose (see README).
    pub fn paper() -> Self {
        Self {
            grid: Grid::paper(),
            obstacle_count: 8,
            dt: 0.5,
            motion: MotionParams::default(),
            sensor: SensorParams::default(),
            association_space: AssociationSpace::Xyt,
            association_method: AssociationMethod::Joint,
            confirm_new_after: 1,
            negative_information: true,
            obstacle_radius: 0.0,
            max_scan_age: 1.0,
            tuning: EstimatorTuning::default(),
        }
    }

    /// Checks every number, naming the parameter of docs/INTERFACE.md that is wrong, and the
    /// tuning ([`EstimatorTuning::validate`]). The grid is checked again here because its fields
    /// are public and may not have come from [`Grid::new`]; the motion parameters are checked by
    /// [`crate::motion::build`].
    pub fn validate(&self) -> Result<(), ConfigError> {
        let g = &self.grid;
        // The extents below derive from the resolution: blame it first when it is the culprit.
        if !g.resolution.is_finite() {
            return Err(ConfigError::NotFinite {
                name: "resolution",
                value: g.resolution,
            });
        }
        if g.resolution <= 0.0 {
            return Err(ConfigError::NotPositive {
                name: "resolution",
                value: g.resolution,
            });
        }
        Grid::new(
            g.length(),
            g.width(),
            g.origin_x,
            g.origin_y,
            g.resolution,
            g.heading_bins,
        )?;
        if !self.dt.is_finite() {
            return Err(ConfigError::NotFinite {
                name: "dt",
                value: self.dt,
            });
        }
        if self.dt <= 0.0 {
            return Err(ConfigError::NotPositive {
                name: "dt",
                value: self.dt,
            });
        }
        if self.obstacle_count < 1 {
            return Err(ConfigError::OutOfRange {
                name: "obstacle_count",
                value: self.obstacle_count as f64,
                min: 1.0,
                max: f64::INFINITY,
            });
        }
        if self.confirm_new_after < 1 {
            return Err(ConfigError::OutOfRange {
                name: "association.confirm_new_after",
                value: self.confirm_new_after as f64,
                min: 1.0,
                max: f64::INFINITY,
            });
        }
        for (name, value) in [
            ("max_scan_age", self.max_scan_age),
            ("obstacle_radius", self.obstacle_radius),
        ] {
            ConfigError::require_in(name, value, 0.0, f64::INFINITY)?;
        }
        self.sensor.validate()?;
        self.tuning.validate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimator::Estimator;

    fn refused(change: impl FnOnce(&mut EstimatorConfig)) -> ConfigError {
        let mut config = EstimatorConfig::paper();
        change(&mut config);
        config.validate().expect_err("the config should be refused")
    }

    #[test]
    fn bad_numbers_are_refused_naming_the_parameter() {
        assert_eq!(
            refused(|c| c.dt = f64::NAN).to_string(),
            "Parameter dt must be finite, got NaN"
        );
        assert!(matches!(
            refused(|c| c.dt = 0.0),
            ConfigError::NotPositive { name: "dt", .. }
        ));
        assert!(matches!(
            refused(|c| c.obstacle_count = 0),
            ConfigError::OutOfRange {
                name: "obstacle_count",
                ..
            }
        ));
        assert!(matches!(
            refused(|c| c.confirm_new_after = 0),
            ConfigError::OutOfRange {
                name: "association.confirm_new_after",
                ..
            }
        ));
        assert!(matches!(
            refused(|c| c.max_scan_age = -0.1),
            ConfigError::OutOfRange {
                name: "max_scan_age",
                ..
            }
        ));
        assert!(matches!(
            refused(|c| c.obstacle_radius = f64::INFINITY),
            ConfigError::NotFinite {
                name: "obstacle_radius",
                ..
            }
        ));
        assert!(matches!(
            refused(|c| c.grid.nx = 0),
            ConfigError::NotPositive {
                name: "field.length",
                ..
            }
        ));
        assert!(matches!(
            refused(|c| c.grid.resolution = -1.0),
            ConfigError::NotPositive {
                name: "resolution",
                ..
            }
        ));
    }

    #[test]
    fn bad_tuning_is_refused_naming_the_number() {
        let bad = |change: fn(&mut EstimatorTuning)| {
            let mut t = EstimatorTuning::default();
            change(&mut t);
            t.validate().unwrap_err()
        };
        assert!(matches!(
            bad(|t| t.support_epsilon = 1e-3),
            ConfigError::OutOfRange {
                name: "support_epsilon",
                ..
            }
        ));
        assert!(matches!(
            bad(|t| t.support_epsilon = f64::NAN),
            ConfigError::NotFinite { .. }
        ));
        assert!(matches!(
            bad(|t| t.max_prediction_horizon = 0.0),
            ConfigError::NotPositive {
                name: "max_prediction_horizon",
                ..
            }
        ));
        // A config holding a bad tuning is refused with it, and no estimator is built.
        let wrong = EstimatorTuning {
            max_prediction_horizon: f64::INFINITY,
            ..EstimatorTuning::default()
        };
        let config = EstimatorConfig {
            tuning: wrong,
            ..EstimatorConfig::paper()
        };
        assert_eq!(config.validate(), Err(wrong.validate().unwrap_err()));
        assert!(matches!(
            Estimator::new(config, 0.0),
            Err(ConfigError::NotFinite {
                name: "max_prediction_horizon",
                ..
            })
        ));
    }
}

//! Typed errors, one enum per boundary: configuration (at start) and input (in the loop).

use thiserror::Error;

/// A configuration the estimator cannot run with. Raised at construction; nothing is built.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ConfigError {
    /// A number that must be finite is NaN or infinite.
    #[error("Parameter {name} must be finite, got {value}")]
    NotFinite {
        /// Parameter name, as in docs/INTERFACE.md.
        name: &'static str,
        /// The value given.
        value: f64,
    },
    /// A number that must be positive is zero or negative.
    #[error("Parameter {name} must be positive, got {value}")]
    NotPositive {
        /// Parameter name, as in docs/INTERFACE.md.
        name: &'static str,
        /// The value given.
        value: f64,
    },
    /// A number outside its declared range.
    #[error("Parameter {name} = {value} is outside [{min}, {max}]")]
    OutOfRange {
        /// Parameter name, as in docs/INTERFACE.md.
        name: &'static str,
        /// The value given.
        value: f64,
        /// Smallest allowed value.
        min: f64,
        /// Largest allowed value.
        max: f64,
    },
    /// A field extent that the cells do not tile.
    #[error("Parameter {name} = {extent} is not a whole multiple of resolution {resolution}")]
    NotMultipleOfResolution {
        /// Parameter name, as in docs/INTERFACE.md.
        name: &'static str,
        /// The extent given (m).
        extent: f64,
        /// The cell side (m).
        resolution: f64,
    },
    /// Any other inconsistency, explained.
    #[error("Parameter {name}: {reason}")]
    Invalid {
        /// Parameter name, as in docs/INTERFACE.md.
        name: &'static str,
        /// What is wrong with it.
        reason: String,
    },
}

impl ConfigError {
    /// Checks that parameter `name` is finite and within the closed range [min, max].
    pub fn require_in(name: &'static str, value: f64, min: f64, max: f64) -> Result<(), Self> {
        if !value.is_finite() {
            return Err(Self::NotFinite { name, value });
        }
        if !(min..=max).contains(&value) {
            return Err(Self::OutOfRange {
                name,
                value,
                min,
                max,
            });
        }
        Ok(())
    }
}

/// A numerical operation on a belief that would leave it invalid; the belief is left untouched.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum EstimateError {
    /// The mass to normalise is zero or not finite (e.g. a likelihood disjoint from the belief).
    #[error("Belief has no mass to normalise (total {total})")]
    NoMass {
        /// The total found.
        total: f64,
    },
}

/// A scan refused as a whole; the estimator's state is untouched.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ScanError {
    /// A stamp, pose or detection number is NaN or infinite.
    #[error("Scan has a non-finite {what}")]
    NotFinite {
        /// Which number.
        what: &'static str,
    },
    /// The scan is older than the beliefs by more than `max_scan_age`.
    #[error("Scan stamped {stamp:.3} s is {age:.3} s older than the beliefs, beyond max_scan_age {max_age:.3} s")]
    TooOld {
        /// The scan's stamp (s).
        stamp: f64,
        /// How much older than the beliefs (s).
        age: f64,
        /// The allowed age (s).
        max_age: f64,
    },
}

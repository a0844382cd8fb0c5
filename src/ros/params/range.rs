//! The interval of allowed numbers of a declared parameter, and numbers as a user types them.

use std::fmt;

/// An interval of allowed numbers; each end open or closed, infinite ends allowed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    /// Lower end.
    pub min: f64,
    /// Whether `min` itself is allowed.
    pub min_inclusive: bool,
    /// Upper end.
    pub max: f64,
    /// Whether `max` itself is allowed.
    pub max_inclusive: bool,
}

impl Range {
    /// Every finite number.
    pub const FINITE: Range = Range::closed(f64::NEG_INFINITY, f64::INFINITY);
    /// `(0, inf)`.
    pub const POSITIVE: Range = Range {
        min: 0.0,
        min_inclusive: false,
        max: f64::INFINITY,
        max_inclusive: false,
    };
    /// `[0, inf)`.
    pub const NON_NEGATIVE: Range = Range::closed(0.0, f64::INFINITY);

    /// `[min, max]` (infinite ends stay open: the value must be finite anyway).
    pub const fn closed(min: f64, max: f64) -> Range {
        Range {
            min,
            min_inclusive: true,
            max,
            max_inclusive: true,
        }
    }

    /// `(min, max]`.
    pub const fn left_open(min: f64, max: f64) -> Range {
        Range {
            min,
            min_inclusive: false,
            max,
            max_inclusive: true,
        }
    }

    /// Whether `v` lies in the interval (NaN never does).
    pub fn contains(&self, v: f64) -> bool {
        let above = if self.min_inclusive {
            v >= self.min
        } else {
            v > self.min
        };
        let below = if self.max_inclusive {
            v <= self.max
        } else {
            v < self.max
        };
        above && below
    }
}

impl fmt::Display for Range {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.min == f64::NEG_INFINITY && self.max == f64::INFINITY {
            return f.write_str("the finite numbers");
        }
        let lo = if self.min_inclusive && self.min.is_finite() {
            '['
        } else {
            '('
        };
        let hi = if self.max_inclusive && self.max.is_finite() {
            ']'
        } else {
            ')'
        };
        write!(f, "{lo}{}, {}{hi}", num(self.min), num(self.max))
    }
}

/// A number as a user would type it: `-inf`, `inf`, `0.5`, `60`.
pub(super) fn num(v: f64) -> String {
    if v == f64::INFINITY {
        "inf".into()
    } else if v == f64::NEG_INFINITY {
        "-inf".into()
    } else {
        // Debug keeps the decimal point (60.0), so a double reads as one.
        format!("{v:?}")
    }
}

//! Phase 1: the scan checked whole, then each detection on its own (docs/MODEL.md "Time",
//! "Detections near the cone's edge").

use super::{Scan, ScanContext};
use crate::error::ScanError;
use crate::estimator::{Estimator, Reason};
use crate::sensor::{Detection, Likelihood};

impl Estimator {
    /// Refuses a scan that is not finite or too old; nothing is touched.
    pub(super) fn check_scan(&self, scan: &Scan) -> Result<(), ScanError> {
        if !scan.stamp.is_finite() {
            return Err(ScanError::NotFinite { what: "stamp" });
        }
        if !scan.vehicle.is_finite() {
            return Err(ScanError::NotFinite {
                what: "vehicle pose",
            });
        }
        let age = self.time - scan.stamp;
        if age > self.config.max_scan_age {
            return Err(ScanError::TooOld {
                stamp: scan.stamp,
                age,
                max_age: self.config.max_scan_age,
            });
        }
        Ok(())
    }
}

/// The likelihood of detection `d` (eq. 1's, cut to the cone), or why it is rejected. In
/// order: every number finite, inside the field (the closed rectangle R), some mass on a cell
/// the cone covers.
pub(super) fn detection(ctx: &ScanContext, d: &Detection) -> Result<Likelihood, Reason> {
    if !(d.x.is_finite() && d.y.is_finite() && d.yaw.is_finite()) {
        return Err(Reason::NotFinite);
    }
    if !ctx.grid.contains(d.x, d.y) {
        return Err(Reason::OutsideField { x: d.x, y: d.y });
    }
    ctx.sensor
        .likelihood(ctx.grid, &ctx.coverage, d)
        .ok_or(Reason::OutsideCone { x: d.x, y: d.y })
}

/// The likelihood of a detection that passed [`detection`], computed again (the same numbers).
pub(super) fn likelihood_again(ctx: &ScanContext, d: &Detection) -> Likelihood {
    ctx.sensor
        .likelihood(ctx.grid, &ctx.coverage, d)
        .expect("the likelihood existed when the detection was scored")
}

//! Phase 5: negative information (docs/MODEL.md "Negative information"): a scan that does not
//! detect an obstacle of D is evidence too.

use rayon::prelude::*;

use super::ScanContext;
use crate::estimator::{worth_splitting, Track};
use crate::sensor::negative_update;

/// Every obstacle of D the scan did not detect (`detected`, by position in `tracks`):
/// b(c) <- b(c) (1 - P_d coverage(c)), renormalised; a coarse belief reads the coverage averaged
/// over each block, exactly the fine update of its refined belief, coarsened. Across the cores
/// when those beliefs' cells reach the cheap phases' threshold. Returns how many updates were
/// refused (nothing would be left); those beliefs are left as they were.
pub(super) fn apply(ctx: &ScanContext, tracks: &mut [Track], detected: &[bool]) -> u64 {
    let p_d = ctx.sensor.detection_probability;
    let missed = |(track, &seen): (&mut Track, &bool)| {
        let cover = match &ctx.coarse_coverage {
            Some(c) if !track.belief.level().is_fine() => c,
            _ => &ctx.coverage,
        };
        !seen && negative_update(&mut track.belief, cover, p_d).is_err()
    };
    let cells: usize = tracks
        .iter()
        .zip(detected.iter())
        .filter(|(_, &seen)| !seen)
        .map(|(t, _)| t.belief.mass().len())
        .sum();
    let refused = if worth_splitting(cells, ctx.parallel_cheap) {
        tracks
            .par_iter_mut()
            .zip(detected.par_iter())
            .map(missed)
            .filter(|&refused| refused)
            .count()
    } else {
        tracks
            .iter_mut()
            .zip(detected.iter())
            .map(missed)
            .filter(|&refused| refused)
            .count()
    };
    refused as u64
}

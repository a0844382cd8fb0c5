//! Phase 2: every usable detection scored against every obstacle of D (eq. 7), on the
//! predicted beliefs, before any update of the scan (docs/MODEL.md "The score p_i").

use rayon::prelude::*;

use super::{check, Scan, ScanContext};
use crate::association::score;
use crate::estimator::workspace::ScanBuffers;
use crate::estimator::{worth_splitting, ScanOutcome, Track};
use crate::sensor::Likelihood;

/// Checks each detection of `scan` ([`check::detection`]) and scores each usable one: its p_i
/// row in `work.rows`, its index in `work.usable`. Every detection's decision is written as
/// not applied (with the reason of a rejected one), which association and the update complete
/// for the usable ones; `outcome` then holds exactly one decision per detection.
///
/// The likelihoods are not kept: a flood of detections would hold one each, while at most l
/// of them are applied, and those are computed again by the update (the same numbers).
pub(super) fn check_and_score(
    ctx: &ScanContext,
    scan: &Scan,
    tracks: &[Track],
    work: &mut ScanBuffers,
    outcome: &mut ScanOutcome,
) {
    work.usable.clear();
    for (index, d) in scan.detections.iter().enumerate() {
        let reason = match check::detection(ctx, d) {
            Ok(likelihood) => {
                let n = work.usable.len();
                if work.rows.len() == n {
                    work.rows.push(Vec::with_capacity(ctx.l));
                }
                row(ctx, &likelihood, tracks, &mut work.rows[n]);
                work.usable.push(index);
                None
            }
            Err(reason) => Some(reason),
        };
        let spare = &mut work.spare_scores;
        outcome.unapplied(index, d, ctx.threshold, ctx.m, reason, spare);
    }
    // Decisions beyond this scan's keep their buffers for the next scans.
    outcome.truncate(scan.detections.len(), &mut work.spare_scores);
}

/// p_i (eq. 7) of one detection against every obstacle of D, by position in `tracks`, into
/// `row`. A coarse belief is scored against the likelihood summed into its coarse cells, which
/// is eq. 7 against the refined belief (docs/MODEL.md "The coarse level"). Across the cores
/// when the likelihood's cells times the obstacles reach the cheap phases' threshold.
fn row(ctx: &ScanContext, likelihood: &Likelihood, tracks: &[Track], row: &mut Vec<f64>) {
    row.clear();
    row.resize(ctx.m, 0.0);
    let coarse_likelihood = ctx.coarse.map(|c| likelihood.coarsened(c.level));
    let p_i = |(p, t): (&mut f64, &Track)| {
        *p = match (ctx.coarse, &coarse_likelihood) {
            (Some(c), Some(l)) if !t.belief.level().is_fine() => {
                score(&c.grid, ctx.space, l, &t.belief)
            }
            _ => score(ctx.grid, ctx.space, likelihood, &t.belief),
        };
    };
    let cells = likelihood.values.len() * ctx.m;
    if worth_splitting(cells, ctx.parallel_cheap) {
        row.par_iter_mut().zip(tracks.par_iter()).for_each(p_i);
    } else {
        row.iter_mut().zip(tracks.iter()).for_each(p_i);
    }
}

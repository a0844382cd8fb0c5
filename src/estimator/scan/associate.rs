//! Phase 3: the scan's usable detections associated with D jointly, and what each decision
//! reports of it: the scores, the best obstacle (Algorithm 1's k) and P(error) (eq. 8-11;
//! docs/MODEL.md "Algorithm 1", "The joint assignment", "How likely an association is wrong").

use std::cmp::Ordering;

use super::{Scan, ScanContext};
use crate::association::nearest::{mahalanobis2, nearest_neighbour};
use crate::association::{
    associate, p_error_matched, p_error_new, AssociationMethod, Choice, ErrorProbability,
};
use crate::estimator::workspace::ScanBuffers;
use crate::estimator::{Decision, Track};

/// The choice for each usable detection, in order. The paper's way: the joint assignment over
/// the p_i rows, with a "new" slot for each of the l - m undetected obstacles; one detection is
/// Algorithm 1 exactly (strict `>`, ties to new, the lowest index on a tie between obstacles).
/// The baseline's way (`association.method: nearest`): gated nearest neighbour on the beliefs'
/// position moments.
pub(super) fn choices(
    ctx: &ScanContext,
    scan: &Scan,
    tracks: &[Track],
    work: &ScanBuffers,
) -> Vec<Choice> {
    let rows = &work.rows[..work.usable.len()];
    let choices = match ctx.method {
        AssociationMethod::Joint => associate(rows, ctx.threshold, ctx.l - ctx.m),
        AssociationMethod::Nearest => nearest(ctx, scan, tracks, &work.usable),
    };
    debug_assert_eq!(choices.len(), rows.len());
    choices
}

/// Gated nearest neighbour ([`nearest_neighbour`]) of the usable detections against the
/// position mean and covariance of each obstacle's predicted belief.
fn nearest(ctx: &ScanContext, scan: &Scan, tracks: &[Track], usable: &[usize]) -> Vec<Choice> {
    let moments: Vec<_> = tracks
        .iter()
        .map(|t| t.belief.position_moments(ctx.grid))
        .collect();
    let d2: Vec<Vec<f64>> = usable
        .iter()
        .map(|&i| {
            let z = (scan.detections[i].x, scan.detections[i].y);
            moments
                .iter()
                .map(|m| mahalanobis2(z, m, ctx.sensor.sigma_xy))
                .collect()
        })
        .collect();
    nearest_neighbour(&d2, ctx.l - ctx.m)
}

/// Writes a usable detection's scores into its decision: (id, p_i) for every obstacle of D, and
/// k = argmax p_i with its p (0 and `None` when D is empty).
pub(super) fn record_scores(decision: &mut Decision, tracks: &[Track], row: &[f64]) {
    decision
        .scores
        .extend(tracks.iter().map(|t| t.id).zip(row.iter().copied()));
    let best = best(row);
    decision.best = best.map(|(j, _)| tracks[j].id);
    decision.p_best = best.map_or(0.0, |(_, p)| p);
}

/// argmax of `row` with the lowest index on a tie: only a strictly larger p replaces the best.
fn best(row: &[f64]) -> Option<(usize, f64)> {
    row.iter()
        .enumerate()
        .fold(None, |best: Option<(usize, f64)>, (j, &p)| match best {
            Some((_, q)) if p.partial_cmp(&q) != Some(Ordering::Greater) => best,
            _ => Some((j, p)),
        })
}

/// P(error) of a detection given its choice, with a = 1/threshold and the sums over D before
/// the scan: eq. 10 (with eq. 9's bounds) for a match or a forced one, taking the p of the
/// obstacle it went to; eq. 11 for a new one; none (NaN) for one left unassigned.
pub(super) fn error_probability(
    ctx: &ScanContext,
    choice: Choice,
    row: &[f64],
) -> ErrorProbability {
    let a = 1.0 / ctx.threshold;
    let sum_p: f64 = row.iter().sum();
    match choice {
        Choice::Matched(j) | Choice::Forced(j) => p_error_matched(a, row[j], sum_p, ctx.l, ctx.m),
        Choice::New => p_error_new(a, sum_p, ctx.l, ctx.m),
        Choice::Unassigned => ErrorProbability {
            p_error: f64::NAN,
            bounds: None,
        },
    }
}

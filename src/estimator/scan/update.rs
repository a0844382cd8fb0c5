//! Phase 4: each usable detection applied as associated (docs/MODEL.md "The measurement update
//! (eq. 1) and eq. 4"): eq. 1 on its obstacle's belief, or eq. 4 for a new obstacle; its
//! decision completed.

use super::{associate, bookkeeping, check, Scan, ScanContext};
use crate::association::Choice;
use crate::estimator::workspace::ScanBuffers;
use crate::estimator::{DecisionKind, Reason, ScanOutcome, Track};
use crate::sensor::{measurement_update, posterior_from_uniform, Likelihood};

/// Applies every usable detection by its choice and completes its decision (kind, obstacle,
/// scores, P(error), reason): a matched or forced one updates its obstacle (marked detected in
/// `work.detected`), a new one is added to `work.new_tracks` (D itself is extended by the
/// bookkeeping), an unassigned one is rejected.
pub(super) fn apply(
    ctx: &ScanContext,
    scan: &Scan,
    choices: &[Choice],
    tracks: &mut [Track],
    work: &mut ScanBuffers,
    outcome: &mut ScanOutcome,
) {
    work.detected.clear();
    work.detected.resize(ctx.m, false);
    work.new_tracks.clear();
    let used = work.usable.iter().zip(&work.rows).zip(choices);
    for ((&index, row), &choice) in used {
        let decision = &mut outcome.decisions[index];
        associate::record_scores(decision, tracks, row);
        let likelihood = || check::likelihood_again(ctx, &scan.detections[index]);
        let (kind, obstacle, reason) = match choice {
            Choice::Matched(j) | Choice::Forced(j) => {
                work.detected[j] = true;
                let track = &mut tracks[j];
                let reason = match update(ctx, track, &likelihood()) {
                    Updated::Fine => None,
                    Updated::Refined => {
                        outcome.refined += 1;
                        None
                    }
                    Updated::Reinitialised => {
                        outcome.reinitialised += 1;
                        Some(Reason::Reinitialised { obstacle: track.id })
                    }
                };
                let forced = matches!(choice, Choice::Forced(_));
                let kind = if forced {
                    DecisionKind::Forced
                } else {
                    DecisionKind::Matched
                };
                (
                    kind,
                    Some(track.id),
                    reason.or(forced.then_some(Reason::Forced)),
                )
            }
            Choice::New => {
                let (kind, id) = start_new(ctx, &likelihood(), tracks, &mut work.new_tracks);
                (kind, Some(id), None)
            }
            Choice::Unassigned => (DecisionKind::Rejected, None, Some(Reason::NoObstacleLeft)),
        };
        let error = associate::error_probability(ctx, choice, row);
        let decision = &mut outcome.decisions[index];
        decision.kind = kind;
        decision.obstacle = obstacle;
        decision.reason = reason;
        decision.p_error = error.p_error;
        decision.p_error_bounds = error.bounds;
    }
}

/// How eq. 1 went for a matched or forced obstacle.
enum Updated {
    /// Applied to a fine belief.
    Fine,
    /// Applied to a coarse belief, refined over the likelihood's window first.
    Refined,
    /// Belief and likelihood were disjoint: started afresh from eq. 4.
    Reinitialised,
}

/// Eq. 1 on `track`'s belief, b <- b L / sum(b L). A coarse belief is refined over the
/// likelihood's window first (exact for its piecewise-constant density) and comes back at the
/// field's level. When the product has no mass (only a forced match can get there: a match has
/// p_j > threshold > 0) the detection is the best we know of the obstacle now, so it is started
/// afresh from eq. 4.
fn update(ctx: &ScanContext, track: &mut Track, likelihood: &Likelihood) -> Updated {
    let was_coarse = !track.belief.level().is_fine();
    match measurement_update(&mut track.belief, likelihood) {
        Ok(()) if was_coarse => Updated::Refined,
        Ok(()) => Updated::Fine,
        Err(_) => {
            track.belief = posterior_from_uniform(ctx.grid, likelihood, ctx.time);
            Updated::Reinitialised
        }
    }
}

/// A new obstacle from eq. 4 (the posterior of a uniform prior, the normalised likelihood)
/// under the lowest id free in D and among the scan's new ones, confirmed at once when
/// `confirm_new_after` is 1 (`New`), tentative otherwise.
fn start_new(
    ctx: &ScanContext,
    likelihood: &Likelihood,
    tracks: &[Track],
    new_tracks: &mut Vec<Track>,
) -> (DecisionKind, usize) {
    let id = bookkeeping::lowest_free_id(ctx.l, tracks, new_tracks)
        .expect("associate keeps new obstacles within |D^c|");
    let confirmed = ctx.confirm_after <= 1;
    new_tracks.push(Track {
        id,
        belief: posterior_from_uniform(ctx.grid, likelihood, ctx.time),
        confirmed,
    });
    let kind = if confirmed {
        DecisionKind::New
    } else {
        DecisionKind::Tentative
    };
    (kind, id)
}

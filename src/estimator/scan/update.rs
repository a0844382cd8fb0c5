//! Phase 4: each usable detection applied as associated (docs/MODEL.md "The measurement update
//! (eq. 1) and eq. 4"): eq. 1 on its obstacle's belief, or eq. 4 for a new obstacle; its
//! decision completed.

use super::{associate, bookkeeping, check, Scan, ScanContext};
use crate::association::Choice;
use crate::estimator::workspace::ScanBuffers;
use crate::estimator::{DecisionKind, Reason, ScanOutcome, Track};
use crate::sensor::{measurement_update, posterior_from_uniform, Detection, Likelihood};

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
        associate::record_scores(&mut outcome.decisions[index], tracks, row);
        let detection = &scan.detections[index];
        let applied = match choice {
            Choice::Matched(j) | Choice::Forced(j) => {
                work.detected[j] = true;
                let forced = matches!(choice, Choice::Forced(_));
                onto_obstacle(ctx, detection, &mut tracks[j], forced, outcome)
            }
            Choice::New => start_new(ctx, detection, tracks, &mut work.new_tracks),
            Choice::Unassigned => Applied {
                kind: DecisionKind::Rejected,
                obstacle: None,
                reason: Some(Reason::NoObstacleLeft),
            },
        };
        let error = associate::error_probability(ctx, choice, row);
        let decision = &mut outcome.decisions[index];
        decision.kind = applied.kind;
        decision.obstacle = applied.obstacle;
        decision.reason = applied.reason;
        decision.p_error = error.p_error;
        decision.p_error_bounds = error.bounds;
    }
}

/// What applying one detection decided.
struct Applied {
    kind: DecisionKind,
    obstacle: Option<usize>,
    reason: Option<Reason>,
}

/// A matched or `forced` detection applied to its obstacle by eq. 1 ([`update`]), the scan's
/// refinements and reinitialisations counted in `outcome`. A forced one says which case
/// forced it: the l - m obstacles of D^c before the scan, none (every obstacle already
/// detected) or all taken by other detections of the scan.
fn onto_obstacle(
    ctx: &ScanContext,
    detection: &Detection,
    track: &mut Track,
    forced: bool,
    outcome: &mut ScanOutcome,
) -> Applied {
    let undetected = ctx.l - ctx.m;
    let reason = match update(ctx, track, &check::likelihood_again(ctx, detection)) {
        Updated::Fine => None,
        Updated::Refined => {
            outcome.refined += 1;
            None
        }
        Updated::Reinitialised => {
            outcome.reinitialised += 1;
            let obstacle = track.id;
            Some(Reason::Reinitialised {
                obstacle,
                undetected,
            })
        }
    };
    let (kind, reason) = if forced {
        let forced = Reason::Forced { undetected };
        (DecisionKind::Forced, reason.or(Some(forced)))
    } else {
        (DecisionKind::Matched, reason)
    };
    Applied {
        kind,
        obstacle: Some(track.id),
        reason,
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
    detection: &Detection,
    tracks: &[Track],
    new_tracks: &mut Vec<Track>,
) -> Applied {
    let id = bookkeeping::lowest_free_id(ctx.l, tracks, new_tracks)
        .expect("associate keeps new obstacles within |D^c|");
    let confirmed = ctx.confirm_after <= 1;
    let likelihood = check::likelihood_again(ctx, detection);
    new_tracks.push(Track {
        id,
        belief: posterior_from_uniform(ctx.grid, &likelihood, ctx.time),
        confirmed,
    });
    let kind = if confirmed {
        DecisionKind::New
    } else {
        DecisionKind::Tentative
    };
    Applied {
        kind,
        obstacle: Some(id),
        reason: None,
    }
}

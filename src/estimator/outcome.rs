//! What a scan did ([`ScanOutcome`]: a [`Decision`] per detection and the counts of what was
//! unusual), and what the estimator has done in all ([`ScanStats`]).

use crate::sensor::Detection;

/// How a detection was decided.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DecisionKind {
    /// Associated with a detected obstacle whose p beat the threshold.
    Matched,
    /// A new obstacle, added to D.
    New,
    /// Associated with the best obstacle although p did not beat the threshold (D^c empty).
    Forced,
    /// A new obstacle not yet confirmed (`confirm_new_after` > 1).
    Tentative,
    /// Not applied; see `reason`.
    Rejected,
}

impl DecisionKind {
    /// The `decision` value of the association status.
    pub fn as_str(&self) -> &'static str {
        match self {
            DecisionKind::Matched => "matched",
            DecisionKind::New => "new",
            DecisionKind::Forced => "forced",
            DecisionKind::Tentative => "tentative",
            DecisionKind::Rejected => "rejected",
        }
    }
}

/// Why a detection was rejected, or what was unusual about an applied one. The node's
/// `ros::convert` writes each as the sentence of the association status (docs/INTERFACE.md).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Reason {
    /// Rejected: a number of the detection is NaN or infinite.
    NotFinite,
    /// Rejected: the detection at (x, y) (m, map frame) lies outside the field R.
    OutsideField {
        /// x (m).
        x: f64,
        /// y (m).
        y: f64,
    },
    /// Rejected: the likelihood of the detection at (x, y) has no mass on any cell the cone
    /// covers (docs/MODEL.md "Detections near the cone's edge").
    OutsideCone {
        /// x (m).
        x: f64,
        /// y (m).
        y: f64,
    },
    /// Rejected: the scan has more detections than the joint assignment has slots, and this
    /// one got none (docs/MODEL.md "The joint assignment").
    NoObstacleLeft,
    /// Forced: no score beat the threshold and no undetected obstacle was left for it, either
    /// because D^c was empty (every obstacle already detected, `undetected` 0) or because the
    /// joint assignment gave all `undetected` obstacles of D^c to other detections of the scan.
    Forced {
        /// |D^c| = l - m before the scan.
        undetected: usize,
    },
    /// Forced onto `obstacle` (only a forced match can get here: a match overlaps its belief),
    /// whose belief did not overlap the detection (eq. 1 had nothing left), so it was started
    /// afresh from eq. 4: the posterior of a uniform prior.
    Reinitialised {
        /// The obstacle's id.
        obstacle: usize,
        /// |D^c| = l - m before the scan, as in [`Reason::Forced`].
        undetected: usize,
    },
}

/// The association decision for one detection, with the paper's quantities.
///
/// In a scan of several detections every decision is computed against D as it was before the
/// scan (m, the p_i, and hence eq. 9-11), as if each detection were the scan's only one; the
/// joint assignment only decides which obstacle each one goes to.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// Index of the detection in its scan.
    pub detection_index: usize,
    /// The detection (map frame).
    pub detection: Detection,
    /// What was decided.
    pub kind: DecisionKind,
    /// Obstacle id (1..=l) the detection was applied to; `None` when rejected.
    pub obstacle: Option<usize>,
    /// The value p_k was held against.
    pub threshold: f64,
    /// k = argmax over D of p_i (the lowest id on a tie); `None` when D was empty or the
    /// detection was rejected.
    pub best: Option<usize>,
    /// p_k (0 when D was empty, NaN when rejected).
    pub p_best: f64,
    /// (id, p_i) for every i in D before the scan, by id; empty when rejected.
    pub scores: Vec<(usize, f64)>,
    /// m = |D| before the scan.
    pub detected_before: usize,
    /// P(error): eq. 10 (matched, forced) or eq. 11 (new, tentative); NaN when rejected.
    /// Eq. 10 takes the p of the obstacle the detection was applied to, which is p_best except
    /// when the joint assignment gave the best obstacle to another detection of the scan.
    pub p_error: f64,
    /// Eq. 9's bounds (l-1)/(a p + l - 1) and (l-1)/l, for matched and forced, with the p of
    /// eq. 10. They are the paper's formulas, published as such; they bound eq. 10 only under
    /// premises the paper leaves implicit (docs/MODEL.md "When eq. 9's bounds really bound"):
    /// the lower bound needs a * (sum_p - p) >= m - 1, the upper bound p to be the largest score
    /// and above the threshold (or m = l).
    pub p_error_bounds: Option<(f64, f64)>,
    /// Why a detection was rejected, or what was unusual about an applied one (a forced match,
    /// a belief that had to be reinitialised).
    pub reason: Option<Reason>,
}

/// What one scan did: a decision per detection, in the scan's order, and counts of what was
/// unusual. [`crate::Estimator::apply_scan_into`] writes it; a caller that keeps one from scan
/// to scan lets every decision's buffer be reused, so that a steady scan allocates none.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ScanOutcome {
    /// One decision per detection, in the scan's order; empty when the scan was refused.
    pub decisions: Vec<Decision>,
    /// Whether the scan was older than the beliefs, and so applied to them as they stood.
    pub late: bool,
    /// Forced matches whose belief did not overlap the detection and was reinitialised.
    pub reinitialised: u64,
    /// Coarse beliefs refined to the field's level by a detection.
    pub refined: u64,
    /// Negative updates refused (the cone held all of a belief's mass at P_d = 1).
    pub negative_updates_refused: u64,
    /// Tentative obstacles dropped back to D^c unconfirmed.
    pub tentative_dropped: u64,
}

impl ScanOutcome {
    /// Detections rejected.
    pub fn rejected(&self) -> usize {
        self.decisions
            .iter()
            .filter(|d| d.kind == DecisionKind::Rejected)
            .count()
    }

    /// Detections applied (matched, forced, new, tentative).
    pub fn applied(&self) -> usize {
        self.decisions.len() - self.rejected()
    }

    /// Empties it (a refused scan): no decisions, every score buffer into `spare`.
    pub(super) fn clear(&mut self, spare: &mut Vec<Vec<(usize, f64)>>) {
        self.truncate(0, spare);
        self.start(false);
    }

    /// Zeroes the counts for a new scan, `late` or not; the decisions are rewritten in place.
    pub(super) fn start(&mut self, late: bool) {
        self.late = late;
        self.reinitialised = 0;
        self.refined = 0;
        self.negative_updates_refused = 0;
        self.tentative_dropped = 0;
    }

    /// Keeps the first `n` decisions; the score buffers of the others go into `spare`.
    pub(super) fn truncate(&mut self, n: usize, spare: &mut Vec<Vec<(usize, f64)>>) {
        for mut d in self.decisions.drain(n.min(self.decisions.len())..) {
            d.scores.clear();
            spare.push(d.scores);
        }
    }

    /// Writes the decision of detection `index` (the next one: `index` is at most the number
    /// of decisions held) as not applied, with `reason`: its state before association, which
    /// the later phases complete for a usable detection. Its score buffer is the old decision's,
    /// or one from `spare`, emptied.
    pub(super) fn unapplied(
        &mut self,
        index: usize,
        detection: &Detection,
        threshold: f64,
        detected_before: usize,
        reason: Option<Reason>,
        spare: &mut Vec<Vec<(usize, f64)>>,
    ) {
        let mut scores = match self.decisions.get_mut(index) {
            Some(old) => std::mem::take(&mut old.scores),
            None => spare.pop().unwrap_or_default(),
        };
        scores.clear();
        let decision = Decision {
            detection_index: index,
            detection: *detection,
            kind: DecisionKind::Rejected,
            obstacle: None,
            threshold,
            best: None,
            p_best: f64::NAN,
            scores,
            detected_before,
            p_error: f64::NAN,
            p_error_bounds: None,
            reason,
        };
        match self.decisions.get_mut(index) {
            Some(old) => *old = decision,
            None => self.decisions.push(decision),
        }
    }
}

/// What the estimator has done: the scans it applied (refused scans are the caller's to count:
/// refusing leaves the state untouched) and its predictions.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ScanStats {
    /// Scans applied.
    pub scans_applied: u64,
    /// Of those, scans older than the beliefs (applied to the current beliefs).
    pub late_scans: u64,
    /// Detections rejected (non-finite, outside the field or the cone, no obstacle left).
    pub detections_rejected: u64,
    /// Detections applied (matched, forced, new, tentative).
    pub detections_applied: u64,
    /// Forced matches whose belief did not overlap the detection and was reinitialised.
    pub reinitialised: u64,
    /// Negative updates refused (the cone held all of a belief's mass at P_d = 1); that belief
    /// was left as it was.
    pub negative_updates_refused: u64,
    /// Tentative obstacles dropped back to D^c unconfirmed.
    pub tentative_dropped: u64,
    /// Prediction steps taken, one belief one step (those computing the long-run belief
    /// included).
    pub prediction_steps: u64,
    /// Prediction steps after which a belief's window was trimmed.
    pub support_trims: u64,
    /// Probability mass dropped by support trimming, summed over every belief and step (each
    /// step's share taken of a belief of mass 1, before it was renormalised).
    pub trimmed_mass: f64,
    /// Jumps longer than `max_prediction_horizon` that made every belief the long-run belief.
    pub long_run_jumps: u64,
    /// Beliefs moved to the coarse level after a prediction step.
    pub coarsened: u64,
    /// Coarse beliefs refined to the field's level by a detection (matched or forced).
    pub refined: u64,
}

impl ScanStats {
    /// Counts one applied scan and its decisions (the first half of a scan,
    /// [`crate::Estimator::decide_scan_into`]).
    pub(super) fn record_decisions(&mut self, scan: &ScanOutcome) {
        let rejected = scan.rejected() as u64;
        self.scans_applied += 1;
        self.late_scans += u64::from(scan.late);
        self.detections_rejected += rejected;
        self.detections_applied += scan.decisions.len() as u64 - rejected;
        self.reinitialised += scan.reinitialised;
        self.refined += scan.refined;
    }

    /// Counts what a scan's negative information and bookkeeping did (the second half of a
    /// scan, [`crate::Estimator::finish_scan`]).
    pub(super) fn record_finish(&mut self, scan: &ScanOutcome) {
        self.negative_updates_refused += scan.negative_updates_refused;
        self.tentative_dropped += scan.tentative_dropped;
    }
}

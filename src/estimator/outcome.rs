//! What a scan did: a decision per detection, and the estimator's running counts.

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
    /// premises the paper leaves implicit. The lower bound needs a * (sum_p - p) >= m - 1, e.g.
    /// every other obstacle of D scoring at least the threshold (the paper's proof takes m = 1
    /// as the minimum): an obstacle of D far from the detection (p_i ~ 0) puts eq. 10 below it.
    /// The upper bound needs p to be the largest score and above the threshold (or m = l).
    pub p_error_bounds: Option<(f64, f64)>,
    /// Why a detection was rejected, or what was unusual about an applied one (a forced match
    /// whose belief had to be reinitialised).
    pub reason: Option<String>,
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

//! Association of detections with indistinguishable obstacles (section 4): the scores p_i
//! (eq. 7), Algorithm 1, the joint assignment of a scan, and the error probabilities (eq. 8-11).
//!
//! STUB: the API is fixed; the bodies are being written.

use crate::belief::Belief;
use crate::grid::Grid;
use crate::sensor::Likelihood;

/// Where p_i is integrated (`association.space`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AssociationSpace {
    /// Over the full state (x, y, theta): a uniform prior scores 1/(2*pi*|R|), the paper's threshold.
    #[default]
    Xyt,
    /// Over (x, y) after integrating theta out (eq. 5-7 as printed): a uniform prior scores 1/|R|.
    Xy,
}

impl AssociationSpace {
    /// The score of a uniform prior, against which p_k is held.
    pub fn threshold(&self, grid: &Grid) -> f64 {
        match self {
            AssociationSpace::Xyt => grid.uniform_density(),
            AssociationSpace::Xy => 1.0 / grid.area(),
        }
    }
}

/// p_i (eq. 7) of `belief` (the obstacle's predicted prior) for the detection with `likelihood`.
pub fn score(
    grid: &Grid,
    space: AssociationSpace,
    likelihood: &Likelihood,
    belief: &Belief,
) -> f64 {
    let _ = (grid, space, likelihood, belief);
    todo!("association::score")
}

/// What one detection is associated with; indices are columns of the score matrix.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Choice {
    /// An already detected obstacle whose score beats the threshold.
    Matched(usize),
    /// A new obstacle from D^c.
    New,
    /// An already detected obstacle taken although no score beat the threshold, since D^c was empty.
    Forced(usize),
    /// No obstacle left for it (more detections than obstacles).
    Unassigned,
}

/// Algorithm 1 for a single detection: `scores[j]` = p of detected obstacle j, `undetected` = |D^c|.
/// Matched iff max p > threshold (strictly); ties go to "new".
pub fn algorithm1(scores: &[f64], threshold: f64, undetected: usize) -> Choice {
    let _ = (scores, threshold, undetected);
    todo!("association::algorithm1")
}

/// The joint association of one scan: `scores[d][j]` = p of detected obstacle j for detection d.
/// Each obstacle takes at most one detection and at most `undetected` detections are new; the
/// assignment maximises the sum of log scores, "new" scoring the threshold. One detection gives
/// exactly [`algorithm1`].
pub fn associate(scores: &[Vec<f64>], threshold: f64, undetected: usize) -> Vec<Choice> {
    let _ = (scores, threshold, undetected);
    todo!("association::associate")
}

/// P(error) of a decision and, for a match, the bounds of eq. 9.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorProbability {
    /// Eq. 10 (matched) or eq. 11 (new).
    pub p_error: f64,
    /// Eq. 9's (lower, upper) bounds, for a match.
    pub bounds: Option<(f64, f64)>,
}

/// Eq. 10 and eq. 9, for a match to k: `a` = 1/threshold (2*pi*|R|), `p_k` its score, `sum_p` the
/// sum of p_i over D, `l` obstacles in all, `m` = |D| before the decision.
pub fn p_error_matched(a: f64, p_k: f64, sum_p: f64, l: usize, m: usize) -> ErrorProbability {
    let _ = (a, p_k, sum_p, l, m);
    todo!("association::p_error_matched")
}

/// Eq. 11, for a detection declared new.
pub fn p_error_new(a: f64, sum_p: f64, l: usize, m: usize) -> ErrorProbability {
    let _ = (a, sum_p, l, m);
    todo!("association::p_error_new")
}

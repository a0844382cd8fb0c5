//! Association of detections with indistinguishable obstacles (section 4): the scores p_i
//! (eq. 7), Algorithm 1, the joint assignment of a scan, and the error probabilities (eq. 8-11);
//! beside them the gated nearest neighbour the evaluation compares them with ([`nearest`]).

use std::cmp::Ordering;
use std::ops::{Add, Sub};

use crate::belief::Belief;
use crate::grid::{Cell, Grid};
use crate::sensor::Likelihood;

pub mod nearest;

/// How a scan's detections are associated with D (`association.method`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AssociationMethod {
    /// The paper's: eq. 7's scores, Algorithm 1 for one detection, the joint assignment of a
    /// scan ([`associate`]).
    #[default]
    Joint,
    /// The baseline a plain tracker would use: gated nearest neighbour on the beliefs' means and
    /// covariances ([`nearest::nearest_neighbour`]); the scores are still computed and reported.
    Nearest,
}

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
///
/// Xyt: with L the likelihood per state cell and V the cell volume, the posterior density from a
/// uniform prior (eq. 4) is g = L / (V sum L) and the prior density f_i = b_i / V, so
///
/// ```text
/// p_i = sum_c g(c) f_i(c) V = sum_c L(c) b_i(c) / (V sum_c L(c))      (1/(m^2 rad))
/// ```
///
/// and a uniform b_i = 1/N (N V = 2*pi*|R|) gives 1/(2*pi*|R|) exactly.
///
/// Xy (eq. 5-7 as printed): theta is integrated out of both first, g_xy = L_xy / (A sum L) and
/// h_i = b_xy / A with A the cell area, so p_i = sum_c L_xy(c) b_xy(c) / (A sum L) (1/m^2), and
/// a uniform b_i gives 1/|R|.
///
/// Zero when the belief and the likelihood do not overlap.
///
/// `grid`, `likelihood` and `belief` are of one level: for a coarse belief, its own grid
/// ([`Belief::own_grid`]) and the likelihood coarsened to it ([`Likelihood::coarsened`]). That is
/// eq. 7 at the field level against the refined belief, exactly: with w(c, C) the share of fine
/// cell c in coarse cell C and the refined prior b(c) = sum_C w(c, C) B_C / (f^2 h),
/// sum_c L(c) b(c) / (V sum L) = sum_C G_C B_C / (V_C sum G), where G_C = sum_c w(c, C) L(c) is the
/// coarsened likelihood (sum G = sum L) and V_C = f^2 h V the coarse cell volume; a uniform
/// B_C = 1/N_C (N_C V_C = 2*pi*|R|) still gives the threshold exactly.
pub fn score(
    grid: &Grid,
    space: AssociationSpace,
    likelihood: &Likelihood,
    belief: &Belief,
) -> f64 {
    let bins = belief.heading_bins();
    let (bw, lw) = (belief.window(), likelihood.window);
    debug_assert_eq!(grid.heading_bins, bins, "the grid is not the belief's own");
    assert_eq!(
        likelihood.values.len(),
        lw.cells() * bins,
        "likelihood does not fit its window and the belief's heading bins"
    );
    let total = sum4(&likelihood.values);
    let Some(overlap) = bw.intersection(&lw) else {
        return 0.0;
    };
    let (b, l) = (belief.mass(), &likelihood.values);
    // Row slices of layer k over the overlap, in the belief and in the likelihood.
    let rows = |k: usize| {
        (overlap.y0..overlap.y1()).map(move |iy| {
            let bs = k * bw.cells() + bw.offset(Cell::new(overlap.x0, iy));
            let ls = k * lw.cells() + lw.offset(Cell::new(overlap.x0, iy));
            (&b[bs..bs + overlap.nx], &l[ls..ls + overlap.nx])
        })
    };
    match space {
        AssociationSpace::Xyt => {
            let joint: f64 = (0..bins).flat_map(rows).map(|(br, lr)| dot4(br, lr)).sum();
            joint / (grid.cell_volume() * total)
        }
        AssociationSpace::Xy => {
            let mut b_xy = vec![0.0; overlap.cells()];
            let mut l_xy = vec![0.0; overlap.cells()];
            for k in 0..bins {
                for (row, (br, lr)) in rows(k).enumerate() {
                    let at = row * overlap.nx;
                    let (bo, lo) = (
                        &mut b_xy[at..at + overlap.nx],
                        &mut l_xy[at..at + overlap.nx],
                    );
                    bo.iter_mut().zip(br).for_each(|(o, v)| *o += v);
                    lo.iter_mut().zip(lr).for_each(|(o, v)| *o += v);
                }
            }
            let joint: f64 = b_xy.iter().zip(&l_xy).map(|(b, l)| b * l).sum();
            joint / (grid.cell_area() * total)
        }
    }
}

/// The sum of `values` in four interleaved partial sums, so that it vectorises: a score's
/// likelihood total and dot products are a few thousand terms, summed once per obstacle and
/// detection. Rounding differs from a sequential sum in the last places only.
fn sum4(values: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let mut chunks = values.chunks_exact(4);
    for c in &mut chunks {
        for i in 0..4 {
            acc[i] += c[i];
        }
    }
    let tail: f64 = chunks.remainder().iter().sum();
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// The dot product of `a` and `b` (equal lengths) in four interleaved partial sums.
fn dot4(a: &[f64], b: &[f64]) -> f64 {
    debug_assert_eq!(a.len(), b.len());
    let mut acc = [0.0; 4];
    let (mut ca, mut cb) = (a.chunks_exact(4), b.chunks_exact(4));
    for (x, y) in (&mut ca).zip(&mut cb) {
        for i in 0..4 {
            acc[i] += x[i] * y[i];
        }
    }
    let tail: f64 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// What one detection is associated with; indices are columns of the score matrix.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Choice {
    /// An already detected obstacle whose score beats the threshold.
    Matched(usize),
    /// A new obstacle from D^c.
    New,
    /// An already detected obstacle taken although no score beat the threshold, since no obstacle
    /// of D^c was left for it: D^c was empty, or the scan's other detections took its obstacles.
    Forced(usize),
    /// No obstacle left for it (more detections than obstacles).
    Unassigned,
}

/// Scores are densities (1/(m^2 rad) or 1/m^2). A NaN or negative score counts as 0 (no
/// evidence) and a score above this cap counts as the cap, so that the joint solver's sums stay
/// finite; [`algorithm1`] and [`associate`] read scores through the same rule.
pub const MAX_SCORE: f64 = 1e100;

/// A score as both deciders read it: NaN and negative values 0, capped at [`MAX_SCORE`].
fn sanitize(s: f64) -> f64 {
    if s > 0.0 {
        s.min(MAX_SCORE)
    } else {
        0.0
    }
}

/// Algorithm 1 for a single detection: `scores[j]` = p of detected obstacle j, `undetected` = |D^c|.
/// Matched iff max p > threshold (strictly); ties go to "new".
///
/// k is the first index of the largest score. Below or at the threshold the detection is new if
/// D^c is not empty, else `Forced(k)`; with D empty and D^c empty it is `Unassigned`.
pub fn algorithm1(scores: &[f64], threshold: f64, undetected: usize) -> Choice {
    let mut best: Option<(usize, f64)> = None;
    for (j, &s) in scores.iter().enumerate() {
        let s = sanitize(s);
        if best.is_none_or(|(_, b)| s > b) {
            best = Some((j, s));
        }
    }
    match best {
        Some((k, p)) if p > threshold => Choice::Matched(k),
        _ if undetected > 0 => Choice::New,
        Some((k, _)) => Choice::Forced(k),
        None => Choice::Unassigned,
    }
}

/// The cost of one detection-slot pairing (or a sum of them) for the assignment, compared
/// lexicographically, smaller is better:
/// 1. `zeros`: how many pairings have score 0 (log 0 = -inf, so one such pairing is worse than
///    any number of positive ones, and no infinity enters the arithmetic);
/// 2. `neg_log`: minus the sum of log scores of the other pairings (eq. 7's p, "new" at the
///    threshold): the joint likelihood of the scan's association;
/// 3. `neg_score`: minus the sum of the scores, which breaks the ties of 2 that rounding of the
///    logarithm creates, so that for one pairing the order is exactly the order of the scores;
/// 4. `slot`: 0 for "new", j + 1 for obstacle j: ties go to "new", then to the lowest index;
/// 5. `detection`: the detection's index, which decides which detections a flood leaves out.
///
/// For one detection, then, the best slot is the one with the largest score, "new" on a tie
/// with the threshold, the lowest obstacle index on a tie between obstacles: Algorithm 1 by
/// construction of the order, whatever exact solver finds the minimum.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Cost {
    zeros: i64,
    neg_log: f64,
    neg_score: f64,
    slot: i64,
    detection: i64,
}

impl Cost {
    fn pairing(score: f64, slot: i64, detection: usize) -> Self {
        let s = sanitize(score);
        Cost {
            zeros: i64::from(s == 0.0),
            neg_log: if s > 0.0 { -s.ln() } else { 0.0 },
            neg_score: -s,
            slot,
            detection: detection as i64,
        }
    }

    fn cmp(&self, other: &Self) -> Ordering {
        self.zeros
            .cmp(&other.zeros)
            .then(self.neg_log.total_cmp(&other.neg_log))
            .then(self.neg_score.total_cmp(&other.neg_score))
            .then(self.slot.cmp(&other.slot))
            .then(self.detection.cmp(&other.detection))
    }
}

impl Add for Cost {
    type Output = Cost;
    fn add(self, o: Cost) -> Cost {
        Cost {
            zeros: self.zeros + o.zeros,
            neg_log: self.neg_log + o.neg_log,
            neg_score: self.neg_score + o.neg_score,
            slot: self.slot + o.slot,
            detection: self.detection + o.detection,
        }
    }
}

impl Sub for Cost {
    type Output = Cost;
    fn sub(self, o: Cost) -> Cost {
        Cost {
            zeros: self.zeros - o.zeros,
            neg_log: self.neg_log - o.neg_log,
            neg_score: self.neg_score - o.neg_score,
            slot: self.slot - o.slot,
            detection: self.detection - o.detection,
        }
    }
}

/// The Hungarian algorithm (Kuhn-Munkres with potentials, shortest augmenting paths; the
/// O(n^2 m) form): assigns each of the `rows` rows a distinct column of `cols >= rows`,
/// minimising the sum of `cost(row, col)`. Returns the column of each row.
///
/// Works over any ordered group of costs; here the lexicographic [`Cost`], whose float parts
/// carry the usual rounding of the potentials (exact for the first row, whose potentials are 0).
fn hungarian(rows: usize, cols: usize, cost: impl Fn(usize, usize) -> Cost) -> Vec<usize> {
    assert!(rows <= cols, "hungarian: {rows} rows > {cols} columns");
    // 1-based, index 0 is the virtual start column; p[j] = row holding column j (0 = free).
    let zero = Cost::default();
    let mut u = vec![zero; rows + 1];
    let mut v = vec![zero; cols + 1];
    let mut p = vec![0usize; cols + 1];
    let mut way = vec![0usize; cols + 1];
    let mut minv: Vec<Option<Cost>> = vec![None; cols + 1];
    let mut used = vec![false; cols + 1];
    for i in 1..=rows {
        p[0] = i;
        let mut j0 = 0;
        minv.iter_mut().for_each(|m| *m = None);
        used.iter_mut().for_each(|x| *x = false);
        loop {
            used[j0] = true;
            let i0 = p[j0];
            let mut delta: Option<Cost> = None;
            let mut j1 = 0;
            for j in 1..=cols {
                if used[j] {
                    continue;
                }
                let cur = cost(i0 - 1, j - 1) - u[i0] - v[j];
                if minv[j].is_none_or(|m| cur.cmp(&m) == Ordering::Less) {
                    minv[j] = Some(cur);
                    way[j] = j0;
                }
                let m = minv[j].expect("set above");
                if delta.is_none_or(|d| m.cmp(&d) == Ordering::Less) {
                    delta = Some(m);
                    j1 = j;
                }
            }
            let delta = delta.expect("rows <= cols leaves a free column");
            for j in 0..=cols {
                if used[j] {
                    u[p[j]] = u[p[j]] + delta;
                    v[j] = v[j] - delta;
                } else if let Some(m) = minv[j] {
                    minv[j] = Some(m - delta);
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        // Augment along the alternating path back to the start.
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut col_of_row = vec![0; rows];
    for j in 1..=cols {
        if p[j] != 0 {
            col_of_row[p[j] - 1] = j - 1;
        }
    }
    col_of_row
}

/// The joint association of one scan: `scores[d][j]` = p of detected obstacle j for detection d.
/// Each obstacle takes at most one detection and at most `undetected` detections are new; the
/// assignment maximises the sum of log scores, "new" scoring the threshold. One detection gives
/// exactly [`algorithm1`].
///
/// The slots are the m detected obstacles and min(`undetected`, n) "new" slots. Every detection
/// gets a slot while slots last (a detection that cannot be new, D^c being exhausted, is put on
/// a remaining obstacle as `Forced` if its score does not beat the threshold); with more
/// detections than slots the ones whose pairings help the sum least are `Unassigned`. Among
/// assignments of equal sum the order of the private `Cost` decides: fewer zero scores, then
/// larger log sum, larger score sum, "new" before obstacles and low obstacle indices before high,
/// low detection indices before high.
///
/// Cost: with n detections and C slots, O(n^2 C) when n <= C (C <= m + |D^c| = l). A flood
/// (n > C) is cut first, exactly: in an optimal assignment each obstacle holds one of the C
/// detections that score it best (if it held another, one of those C would be free and could
/// take its place at a gain), and the new slots go to the lowest-index detections no obstacle
/// holds, all among the first C; so keeping the union of the per-obstacle top C and the first C
/// loses nothing. That is O(n m log C) to select and O(C^2 K) for the assignment of the
/// K <= (m + 1) C kept detections, with the slots as rows.
/// All rows of `scores` must have the same length m.
pub fn associate(scores: &[Vec<f64>], threshold: f64, undetected: usize) -> Vec<Choice> {
    let n = scores.len();
    let m = scores.first().map_or(0, Vec::len);
    assert!(
        scores.iter().all(|row| row.len() == m),
        "associate: score rows of different lengths"
    );
    let new_slots = undetected.min(n);
    let slots = new_slots + m;
    // Slot s < new_slots is "new"; slot new_slots + j is obstacle j.
    let cost = |d: usize, s: usize| -> Cost {
        if s < new_slots {
            Cost::pairing(threshold, 0, d)
        } else {
            let j = s - new_slots;
            Cost::pairing(scores[d][j], j as i64 + 1, d)
        }
    };
    let choice = |d: usize, s: usize| -> Choice {
        if s < new_slots {
            Choice::New
        } else {
            let j = s - new_slots;
            if sanitize(scores[d][j]) > threshold {
                Choice::Matched(j)
            } else {
                Choice::Forced(j)
            }
        }
    };
    let mut out = vec![Choice::Unassigned; n];
    if slots == 0 || n == 0 {
        return out;
    }
    if n <= slots {
        // The costs once (a logarithm each), not at every visit of the solver.
        let table: Vec<Cost> = (0..n)
            .flat_map(|d| (0..slots).map(move |s| (d, s)))
            .map(|(d, s)| cost(d, s))
            .collect();
        let solved = hungarian(n, slots, |d, s| table[d * slots + s]);
        for (d, s) in solved.into_iter().enumerate() {
            out[d] = choice(d, s);
        }
        return out;
    }
    // A flood: keep the detections that can appear in an optimal assignment (see above).
    let kept = flood_candidates(scores, slots, m);
    let k = kept.len();
    let table: Vec<Cost> = (0..slots)
        .flat_map(|s| kept.iter().map(move |&d| (d, s)))
        .map(|(d, s)| cost(d, s))
        .collect();
    let slot_of = hungarian(slots, k, |s, c| table[s * k + c]);
    for (s, c) in slot_of.into_iter().enumerate() {
        let d = kept[c];
        out[d] = choice(d, s);
    }
    out
}

/// The detections worth keeping when there are more than `slots` of them: for each of the `m`
/// obstacles the `slots` best by the pairing order (larger score, then lower index), and the
/// first `slots` by index (the new slots go to the lowest-index detections no obstacle holds,
/// which lie among them); sorted by index.
///
/// One pass over the rows with a bounded min-heap per obstacle: O(n m log C), reading the score
/// matrix in its own order.
fn flood_candidates(scores: &[Vec<f64>], slots: usize, m: usize) -> Vec<usize> {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;

    /// A detection ranked within one obstacle's column; the smallest is the worst kept.
    #[derive(PartialEq)]
    struct Ranked {
        score: f64,
        detection: usize,
    }
    impl Eq for Ranked {}
    impl PartialOrd for Ranked {
        fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
            Some(self.cmp(other))
        }
    }
    impl Ord for Ranked {
        fn cmp(&self, other: &Self) -> Ordering {
            // Worse = smaller score, then larger index.
            self.score
                .total_cmp(&other.score)
                .then(other.detection.cmp(&self.detection))
        }
    }

    let n = scores.len();
    let mut best: Vec<BinaryHeap<Reverse<Ranked>>> = (0..m)
        .map(|_| BinaryHeap::with_capacity(slots + 1))
        .collect();
    for (d, row) in scores.iter().enumerate() {
        for (heap, &s) in best.iter_mut().zip(row) {
            let score = sanitize(s);
            // Rows come in index order, so a later row displaces a kept one only by scoring
            // strictly more.
            if heap.len() < slots {
                heap.push(Reverse(Ranked {
                    score,
                    detection: d,
                }));
            } else if heap.peek().is_some_and(|worst| score > worst.0.score) {
                heap.pop();
                heap.push(Reverse(Ranked {
                    score,
                    detection: d,
                }));
            }
        }
    }
    let mut keep = vec![false; n];
    keep[..slots].iter_mut().for_each(|k| *k = true);
    for heap in &best {
        heap.iter().for_each(|r| keep[r.0.detection] = true);
    }
    (0..n).filter(|&d| keep[d]).collect()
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
///
/// Eq. 8 gives P(i = k | m^(T)) = p_k / sum_j p_j over all l obstacles, the l - m undetected
/// ones scoring 1/a each, so (multiplying through by a)
///
/// ```text
/// P(error) = 1 - a p_k / (a sum_{i in D} p_i + (l - m))                          (eq. 10)
/// (l - 1) / (a p_k + l - 1) <= P(error) <= (l - 1) / l                           (eq. 9)
/// ```
///
/// The upper bound holds when k is the argmax and a p_k > 1 (a match). The lower bound needs
/// more: the paper's proof ("the minimum occurs when m = 1") trades the other obstacles of D for
/// undetected ones scoring 1/a, which lowers the denominator only if each of them scored at
/// least 1/a. When another tracked obstacle scores below the threshold (the usual case: it is
/// elsewhere), eq. 10 can fall below the printed lower bound; `tests/association_math.rs` works
/// such a case by hand. The bounds are reported as printed; for a forced decision neither needs
/// to hold. When every p is 0 and D^c is empty eq. 10 is 0/0:
/// nothing tells the l obstacles apart, and P(error) is taken as (l - 1)/l, the upper bound.
pub fn p_error_matched(a: f64, p_k: f64, sum_p: f64, l: usize, m: usize) -> ErrorProbability {
    debug_assert!(l >= 1 && m <= l, "p_error_matched: l = {l}, m = {m}");
    let others = l as f64 - 1.0;
    let denominator = a * sum_p + (l - m) as f64;
    let upper = others / l as f64;
    let p_error = if denominator > 0.0 {
        1.0 - a * p_k / denominator
    } else {
        upper
    };
    let lower = if others > 0.0 {
        others / (a * p_k + others)
    } else {
        0.0
    };
    ErrorProbability {
        p_error,
        bounds: Some((lower, upper)),
    }
}

/// Eq. 11, for a detection declared new: the probability that it is one of D after all,
///
/// ```text
/// P(error) = a sum_{i in D} p_i / (a sum_{i in D} p_i + (l - m))                 (eq. 11)
/// ```
///
/// With m = l (no obstacle left to be new) it is 1.
pub fn p_error_new(a: f64, sum_p: f64, l: usize, m: usize) -> ErrorProbability {
    debug_assert!(m <= l, "p_error_new: l = {l}, m = {m}");
    let detected = a * sum_p;
    let denominator = detected + (l - m) as f64;
    let p_error = if denominator > 0.0 {
        detected / denominator
    } else {
        1.0
    };
    ErrorProbability {
        p_error,
        bounds: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn algorithm1_strict_threshold_and_ties() {
        let t = 0.5;
        assert_eq!(algorithm1(&[0.2, 0.7, 0.7], t, 3), Choice::Matched(1));
        assert_eq!(algorithm1(&[0.5, 0.1], t, 1), Choice::New);
        assert_eq!(algorithm1(&[0.5, 0.1], t, 0), Choice::Forced(0));
        assert_eq!(algorithm1(&[0.0, 0.0], t, 0), Choice::Forced(0));
        assert_eq!(algorithm1(&[], t, 2), Choice::New);
        assert_eq!(algorithm1(&[], t, 0), Choice::Unassigned);
        assert_eq!(algorithm1(&[f64::NAN, 0.6], t, 0), Choice::Matched(1));
    }

    #[test]
    fn one_detection_ties_and_zeros_match_algorithm1() {
        let t = 0.25;
        for row in [
            vec![0.25, 0.25],
            vec![0.0, 0.0, 0.0],
            vec![0.1, 0.25, 0.3, 0.3],
            vec![t * (1.0 + f64::EPSILON), t],
            vec![],
        ] {
            for u in 0..3 {
                assert_eq!(
                    associate(std::slice::from_ref(&row), t, u)[0],
                    algorithm1(&row, t, u),
                    "{row:?}, undetected {u}"
                );
            }
        }
    }

    #[test]
    fn flood_keeps_the_best_and_assigns_at_most_the_slots() {
        // 500 detections, two obstacles, one undetected: three assigned, the two obstacles to
        // the detections that score them best.
        let mut scores = vec![vec![1e-3, 1e-3]; 500];
        scores[123] = vec![5.0, 0.2];
        scores[321] = vec![4.0, 3.0];
        let out = associate(&scores, 0.01, 1);
        assert_eq!(out[123], Choice::Matched(0));
        assert_eq!(out[321], Choice::Matched(1));
        assert_eq!(out.iter().filter(|c| **c == Choice::New).count(), 1);
        assert_eq!(
            out[0],
            Choice::New,
            "ties among floods go to the first index"
        );
        assert_eq!(
            out.iter().filter(|c| **c == Choice::Unassigned).count(),
            497
        );
    }

    #[test]
    fn eq10_zero_denominator_is_the_no_information_value() {
        let e = p_error_matched(100.0, 0.0, 0.0, 4, 4);
        assert_eq!(e.p_error, 0.75);
        assert_eq!(p_error_new(100.0, 0.0, 4, 4).p_error, 1.0);
        assert_eq!(p_error_new(100.0, 0.0, 4, 1).p_error, 0.0);
    }
}

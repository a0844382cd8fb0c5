//! The nearest-neighbour baseline (docs/MODEL.md "Nearest-neighbour baseline"): what a plain
//! tracker does instead of eq. 7 and Algorithm 1, kept to measure what they are worth
//! (docs/EVALUATION.md).
//!
//! Each obstacle of D is summed up by its belief's position mean mu_j and covariance P_j, each
//! detection z_i by its position. The innovation covariance is S_ij = P_j + sigma_xy^2 I, and
//!
//! ```text
//! d2_ij = (z_i - mu_j)^T S_ij^-1 (z_i - mu_j)
//! ```
//!
//! is chi-square with 2 degrees of freedom when z_i comes from obstacle j; a pair is inside the
//! gate when d2_ij <= GATE_D2 (its 99 % quantile). Pairs inside the gate are taken greedily,
//! smallest d2 first (global nearest neighbour, greedy: no detection or obstacle twice). A
//! detection left over is new while D^c has room, otherwise forced onto the nearest obstacle not
//! yet taken (the joint assignment's rule when no obstacle is free), otherwise unassigned.

use super::Choice;

/// chi-square(2) 99 % quantile: -2 ln 0.01.
pub const GATE_D2: f64 = 9.210_340_371_976_184;

/// A belief's position summary: mean (m) and covariance (m^2), as `Belief::position_moments`.
pub type Moments = ((f64, f64), [[f64; 2]; 2]);

/// d2 of a detection at `z` from an obstacle with `moments`, the detection's noise `sigma_xy`.
pub fn mahalanobis2(z: (f64, f64), moments: &Moments, sigma_xy: f64) -> f64 {
    let ((mx, my), p) = moments;
    let r2 = sigma_xy * sigma_xy;
    let (a, b, d) = (p[0][0] + r2, p[0][1], p[1][1] + r2);
    let det = a * d - b * b;
    let (dx, dy) = (z.0 - mx, z.1 - my);
    // S^-1 = [[d, -b], [-b, a]] / det.
    (d * dx * dx - 2.0 * b * dx * dy + a * dy * dy) / det
}

/// The choices of the detections with distances `d2[i][j]` (detection i, obstacle j of D) when
/// `undetected` obstacles are in D^c (module doc).
pub fn nearest_neighbour(d2: &[Vec<f64>], undetected: usize) -> Vec<Choice> {
    let obstacles = d2.first().map_or(0, Vec::len);
    let mut pairs: Vec<(f64, usize, usize)> = d2
        .iter()
        .enumerate()
        .flat_map(|(i, row)| row.iter().enumerate().map(move |(j, &d)| (d, i, j)))
        .filter(|&(d, _, _)| d <= GATE_D2)
        .collect();
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then((a.1, a.2).cmp(&(b.1, b.2))));
    let mut choices = vec![Choice::Unassigned; d2.len()];
    let mut taken = vec![false; obstacles];
    for (_, i, j) in pairs {
        if choices[i] == Choice::Unassigned && !taken[j] {
            choices[i] = Choice::Matched(j);
            taken[j] = true;
        }
    }
    let mut room = undetected;
    for (i, choice) in choices.iter_mut().enumerate() {
        if *choice != Choice::Unassigned {
            continue;
        }
        if room > 0 {
            *choice = Choice::New;
            room -= 1;
        } else if let Some(j) = nearest_free(&d2[i], &taken) {
            *choice = Choice::Forced(j);
            taken[j] = true;
        }
    }
    choices
}

/// The obstacle nearest by d2 among those not taken (the lowest index on a tie).
fn nearest_free(row: &[f64], taken: &[bool]) -> Option<usize> {
    (0..row.len())
        .filter(|&j| !taken[j])
        .min_by(|&a, &b| row[a].total_cmp(&row[b]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distance_by_hand() {
        // P = diag(3, 0) + sigma^2 = 1: S = diag(4, 1); r = (2, 1): d2 = 4/4 + 1/1 = 2.
        let m: Moments = ((1.0, 1.0), [[3.0, 0.0], [0.0, 0.0]]);
        assert!((mahalanobis2((3.0, 2.0), &m, 1.0) - 2.0).abs() < 1e-12);
        // A correlated P: S = [[2, 1], [1, 2]], det 3, r = (1, 1): (2 - 2 + 2) / 3 = 2/3.
        let m: Moments = ((0.0, 0.0), [[1.0, 1.0], [1.0, 1.0]]);
        assert!((mahalanobis2((1.0, 1.0), &m, 1.0) - 2.0 / 3.0).abs() < 1e-12);
    }

    #[test]
    fn the_gate_is_the_chi_square_99_percent_quantile() {
        // P(chi2_2 > g) = exp(-g / 2) for two degrees of freedom.
        assert!(((-GATE_D2 / 2.0).exp() - 0.01).abs() < 1e-15);
    }

    #[test]
    fn greedy_by_distance_then_new_then_forced() {
        use Choice::*;
        // Detection 0 is nearest obstacle 1, detection 1 nearer still to obstacle 1 and inside
        // the gate of obstacle 0 too: the closest pair (1, 1) goes first, then (0, 0).
        let d2 = vec![vec![4.0, 1.0], vec![5.0, 0.5]];
        assert_eq!(nearest_neighbour(&d2, 0), vec![Matched(0), Matched(1)]);
        // Outside every gate: new while D^c has room, then forced onto the nearest free one.
        let far = vec![vec![50.0, 20.0], vec![30.0, 40.0], vec![60.0, 70.0]];
        assert_eq!(nearest_neighbour(&far, 1), vec![New, Forced(0), Forced(1)]);
        assert_eq!(nearest_neighbour(&far, 3), vec![New, New, New]);
        // More detections than obstacles and no room: the last one is unassigned.
        let crowd = vec![vec![1.0], vec![2.0]];
        assert_eq!(nearest_neighbour(&crowd, 0), vec![Matched(0), Unassigned]);
        // D empty: every detection new while there is room.
        assert_eq!(
            nearest_neighbour(&[vec![], vec![]], 1),
            vec![New, Unassigned]
        );
    }
}

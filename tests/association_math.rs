//! Test idea: the association math of section 4 against independent truth. A uniform prior must
//! score exactly the threshold of its space (that is what makes the threshold the score of an
//! undetected obstacle); eq. 9-11 are checked against numbers worked by hand below; the joint
//! assignment is checked against a brute-force enumeration of every assignment on seeded random
//! score matrices (with zeros and exact ties to the threshold), against Algorithm 1 on thousands
//! of one-detection matrices, and on a scene where deciding detections one by one would give two
//! detections the same obstacle.

mod support;

use probmap::association::{
    algorithm1, associate, p_error_matched, p_error_new, score, AssociationSpace, Choice,
};
use probmap::sensor::SensorParams;
use probmap::{Belief, Cell, Grid, Pose2};
use rand::rngs::StdRng;
use rand::Rng;
use support::{detection, fresh_belief, likelihood, seeded};

/// The default sensor (`SensorParams::default()`) with position noise `sigma_xy`.
fn sensor(sigma_xy: f64) -> SensorParams {
    SensorParams {
        sigma_xy,
        ..SensorParams::default()
    }
}

/// The uniform belief with every cell exactly 1/N. (`Belief::uniform` renormalises after filling,
/// and the plain sum of N equal terms it divides by is off by up to N ulp: 1.1e-11 on the paper's
/// 86400 cells, which would show in a 1e-12 comparison.)
fn uniform(grid: &Grid) -> Belief {
    let mut b = Belief::uniform(grid, 0.0);
    let n = grid.cells() as f64;
    b.mass_mut().iter_mut().for_each(|m| *m = 1.0 / n);
    b
}

#[test]
fn a_uniform_prior_scores_exactly_the_threshold_in_both_spaces() {
    let grids = [
        Grid::paper(),
        Grid::new(12.5, 7.5, 3.0, -2.0, 0.25, 16).unwrap(),
    ];
    for grid in &grids {
        let uniform = uniform(grid);
        let (cx, cy) = (
            grid.origin_x + 0.5 * grid.length(),
            grid.origin_y + 0.5 * grid.width(),
        );
        // In the open, against a wall, in a corner, and cut by the cone's edge.
        let cases = [
            (Pose2::new(cx - 5.0, cy, 0.0), (cx - 1.1, cy + 0.3)),
            (
                Pose2::new(grid.origin_x + 0.2, cy, 0.0),
                (grid.origin_x + 0.4, cy),
            ),
            (
                Pose2::new(grid.origin_x + 1.0, grid.origin_y + 1.0, 0.8),
                (grid.origin_x + 0.1, grid.origin_y + 0.1),
            ),
            (Pose2::new(cx - 5.0, cy, 0.0), (cx - 1.0, cy + 2.3)),
        ];
        for (vehicle, (x, y)) in cases {
            let lik = likelihood(grid, &sensor(0.5), vehicle, detection(x, y, 2.0));
            for space in [AssociationSpace::Xyt, AssociationSpace::Xy] {
                let p = score(grid, space, &lik, &uniform);
                let t = space.threshold(grid);
                assert!(
                    ((p - t) / t).abs() < 1e-12,
                    "{space:?} at ({x}, {y}): {p:e} vs threshold {t:e}"
                );
            }
        }
        // Belief::uniform itself, renormalised by a plain sum, is within its 1e-11.
        let lik = likelihood(grid, &sensor(0.5), cases[0].0, detection(cx - 1.1, cy, 0.0));
        let p = score(
            grid,
            AssociationSpace::Xyt,
            &lik,
            &Belief::uniform(grid, 0.0),
        );
        let t = AssociationSpace::Xyt.threshold(grid);
        assert!(((p - t) / t).abs() < 1e-10);
        // The thresholds themselves: 1/(2 pi |R|) and 1/|R|.
        let area = grid.length() * grid.width();
        assert_eq!(
            AssociationSpace::Xyt.threshold(grid),
            1.0 / (std::f64::consts::TAU * area)
        );
        assert_eq!(AssociationSpace::Xy.threshold(grid), 1.0 / area);
    }
    // The paper's: 1/(4800 pi).
    let t = AssociationSpace::Xyt.threshold(&Grid::paper());
    assert!((t * 4800.0 * std::f64::consts::PI - 1.0).abs() < 1e-15);
}

#[test]
fn score_is_the_integral_of_posterior_times_prior_density() {
    let grid = Grid::paper();
    let vehicle = Pose2::new(-8.0, 0.0, 0.0);
    let prior = fresh_belief(&grid, &sensor(1.5), detection(0.0, 0.0, 0.0));
    let lik = likelihood(&grid, &sensor(0.5), vehicle, detection(1.0, 0.5, 0.3));
    // Independently, over the whole field with densities: g = L / (V sum L), f = b / V,
    // p = sum g f V (xyt); g_xy and h marginals over theta with the cell area (xy).
    let (v, a) = (grid.cell_volume(), grid.cell_area());
    let lw = lik.window;
    let l_at = |k: usize, iy: usize, ix: usize| {
        if lw.contains(Cell::new(ix, iy)) {
            lik.values[k * lw.cells() + lw.offset(Cell::new(ix, iy))]
        } else {
            0.0
        }
    };
    let total_l: f64 = lik.values.iter().sum();
    let (mut xyt, mut xy) = (0.0, 0.0);
    for iy in 0..grid.ny {
        for ix in 0..grid.nx {
            let (mut g_xy, mut h_xy) = (0.0, 0.0);
            for k in 0..grid.heading_bins {
                let g = l_at(k, iy, ix) / (v * total_l);
                let f = prior.get(k, Cell::new(ix, iy)) / v;
                xyt += g * f * v;
                g_xy += g * grid.d_theta();
                h_xy += f * grid.d_theta();
            }
            xy += g_xy * h_xy * a;
        }
    }
    let got = score(&grid, AssociationSpace::Xyt, &lik, &prior);
    assert!(((got - xyt) / xyt).abs() < 1e-12, "{got:e} vs {xyt:e}");
    let got = score(&grid, AssociationSpace::Xy, &lik, &prior);
    assert!(((got - xy) / xy).abs() < 1e-12, "{got:e} vs {xy:e}");
    // The obstacle was just there: far above the threshold. A belief elsewhere scores 0.
    assert!(xyt > 100.0 * AssociationSpace::Xyt.threshold(&grid));
    let elsewhere = fresh_belief(&grid, &sensor(0.5), detection(15.0, 10.0, 0.0));
    assert_eq!(score(&grid, AssociationSpace::Xyt, &lik, &elsewhere), 0.0);
}

/// Worked by hand: l = 3 obstacles, a = 1/threshold = 100, D = {1, 2} (m = 2), so one obstacle
/// is undetected and scores 1/a = 0.01.
#[test]
fn eq9_to_eq11_by_hand() {
    let (a, l, m) = (100.0, 3, 2);

    // Matched to obstacle 1 with p_1 = 0.05, p_2 = 0.02:
    //   a p_k = 5, a (p_1 + p_2) = 7, l - m = 1,
    //   eq. 10: P(error) = 1 - 5 / (7 + 1) = 3/8 = 0.375;
    //   eq. 8 the long way: P(i = 1) = 0.05 / (0.05 + 0.02 + 0.01) = 0.625, error 0.375;
    //   eq. 9: (l - 1)/(a p_k + l - 1) = 2/7 = 0.285714..., (l - 1)/l = 2/3.
    let e = p_error_matched(a, 0.05, 0.07, l, m);
    assert!((e.p_error - 0.375).abs() < 1e-12);
    assert!((e.p_error - (1.0 - 0.05 / 0.08)).abs() < 1e-12);
    let (lower, upper) = e.bounds.unwrap();
    assert!((lower - 2.0 / 7.0).abs() < 1e-12);
    assert!((upper - 2.0 / 3.0).abs() < 1e-12);
    assert!(lower <= e.p_error && e.p_error <= upper);

    // Declared new with p_1 = 0.004, p_2 = 0.001 (both below 0.01):
    //   a (p_1 + p_2) = 0.5, eq. 11: P(error) = 0.5 / (0.5 + 1) = 1/3.
    let e = p_error_new(a, 0.005, l, m);
    assert!((e.p_error - 1.0 / 3.0).abs() < 1e-12);
    assert_eq!(e.bounds, None);

    // Eq. 9's lower bound needs every other obstacle of D to score at least the threshold (the
    // paper's "minimum occurs when m = 1" replaces them by undetected ones scoring 1/a). With
    // p_1 = 0.05 and p_2 = 0.002 (a p_2 = 0.2 < 1):
    //   a (p_1 + p_2) = 5.2, eq. 10: P(error) = 1 - 5 / 6.2 = 6/31 = 0.193548...,
    //   below the printed lower bound 2/7; the upper bound 2/3 still holds.
    let e = p_error_matched(a, 0.05, 0.052, l, m);
    assert!((e.p_error - 6.0 / 31.0).abs() < 1e-12);
    let (lower, upper) = e.bounds.unwrap();
    assert!((lower - 2.0 / 7.0).abs() < 1e-12);
    assert!(e.p_error < lower && e.p_error <= upper);

    // The first detection (m = 0, D empty) declared new: eq. 11 = 0 / (0 + 3) = 0.
    assert_eq!(p_error_new(a, 0.0, l, 0).p_error, 0.0);
    // l = 1, matched: nobody else to confuse it with; eq. 9 gives [0, 0] and eq. 10 gives
    // 1 - a p / (a p + 0) = 0.
    let e = p_error_matched(a, 0.2, 0.2, 1, 1);
    assert!(e.p_error.abs() < 1e-15);
    assert_eq!(e.bounds, Some((0.0, 0.0)));
}

#[test]
fn two_detections_beside_two_tracked_obstacles_get_different_obstacles() {
    let grid = Grid::paper();
    let vehicle = Pose2::new(-8.0, 0.5, 0.0);
    // Two tracked obstacles, 3 m apart, each known to about 1.5 m.
    let tracked: Vec<Belief> = [0.0, 3.0]
        .iter()
        .map(|&x| fresh_belief(&grid, &sensor(1.5), detection(x, 0.0, 0.0)))
        .collect();
    // Both detections are nearer obstacle 0 than obstacle 1.
    let detections = [detection(1.0, 0.0, 0.0), detection(1.4, 0.0, 0.0)];
    let t = AssociationSpace::Xyt.threshold(&grid);
    let scores: Vec<Vec<f64>> = detections
        .iter()
        .map(|&m| {
            let lik = likelihood(&grid, &sensor(0.5), vehicle, m);
            tracked
                .iter()
                .map(|b| score(&grid, AssociationSpace::Xyt, &lik, b))
                .collect()
        })
        .collect();
    // One by one, Algorithm 1 would put both on obstacle 0.
    for row in &scores {
        assert!(row[0] > row[1] && row[1] > t, "{row:?}");
        assert_eq!(algorithm1(row, t, 6), Choice::Matched(0));
    }
    // Jointly: the pairing with the larger product of scores, worked out here.
    let straight = scores[0][0].ln() + scores[1][1].ln();
    let crossed = scores[0][1].ln() + scores[1][0].ln();
    let want = if straight >= crossed {
        [Choice::Matched(0), Choice::Matched(1)]
    } else {
        [Choice::Matched(1), Choice::Matched(0)]
    };
    assert_eq!(associate(&scores, t, 6), want);
    assert_eq!(want, [Choice::Matched(0), Choice::Matched(1)]);
}

/// A score drawn for the random matrices: zero, exactly the threshold, or log-uniform over
/// four decades about it.
fn random_score(rng: &mut StdRng, t: f64) -> f64 {
    match rng.gen_range(0..6) {
        0 => 0.0,
        1 => t,
        _ => t * 10f64.powf(rng.gen_range(-2.0..2.0)),
    }
}

/// (assigned, zero-score pairings, sum of log scores) of an assignment, "new" scoring `t`.
fn objective(scores: &[Vec<f64>], t: f64, choice: &[Choice]) -> (usize, usize, f64) {
    let (mut assigned, mut zeros, mut log) = (0, 0, 0.0);
    for (d, c) in choice.iter().enumerate() {
        let s = match *c {
            Choice::Matched(j) | Choice::Forced(j) => scores[d][j],
            Choice::New => t,
            Choice::Unassigned => continue,
        };
        assigned += 1;
        if s == 0.0 {
            zeros += 1;
        } else {
            log += s.ln();
        }
    }
    (assigned, zeros, log)
}

/// The best objective over every assignment: most detections assigned, then fewest zero scores,
/// then the largest log sum.
fn brute_force(scores: &[Vec<f64>], t: f64, undetected: usize) -> (usize, usize, f64) {
    let m = scores.first().map_or(0, Vec::len);
    let mut best: Option<(usize, usize, f64)> = None;
    let mut choice = vec![Choice::Unassigned; scores.len()];
    fn walk(
        d: usize,
        used: &mut Vec<bool>,
        new: usize,
        choice: &mut Vec<Choice>,
        ctx: (&[Vec<f64>], f64, usize),
        best: &mut Option<(usize, usize, f64)>,
    ) {
        let (scores, t, undetected) = ctx;
        if d == scores.len() {
            let o = objective(scores, t, choice);
            let better = match *best {
                None => true,
                Some(b) => {
                    (o.0, std::cmp::Reverse(o.1)) > (b.0, std::cmp::Reverse(b.1))
                        || (o.0 == b.0 && o.1 == b.1 && o.2 > b.2)
                }
            };
            if better {
                *best = Some(o);
            }
            return;
        }
        choice[d] = Choice::Unassigned;
        walk(d + 1, used, new, choice, ctx, best);
        if new < undetected {
            choice[d] = Choice::New;
            walk(d + 1, used, new + 1, choice, ctx, best);
        }
        for j in 0..used.len() {
            if !used[j] {
                used[j] = true;
                choice[d] = Choice::Matched(j);
                walk(d + 1, used, new, choice, ctx, best);
                used[j] = false;
            }
        }
    }
    walk(
        0,
        &mut vec![false; m],
        0,
        &mut choice,
        (scores, t, undetected),
        &mut best,
    );
    best.unwrap()
}

#[test]
fn joint_assignment_equals_brute_force_on_random_matrices() {
    let mut rng = seeded(20240607);
    let t = 1e-4;
    for case in 0..1500 {
        let n = rng.gen_range(1..=5);
        let m = rng.gen_range(0..=4);
        let u = rng.gen_range(0..=3);
        let scores: Vec<Vec<f64>> = (0..n)
            .map(|_| (0..m).map(|_| random_score(&mut rng, t)).collect())
            .collect();
        let got = associate(&scores, t, u);
        let want = brute_force(&scores, t, u);
        let have = objective(&scores, t, &got);
        assert_eq!(
            (have.0, have.1),
            (want.0, want.1),
            "case {case}: {scores:?} u={u}"
        );
        assert!(
            (have.2 - want.2).abs() <= 1e-9 * (1.0 + want.2.abs()),
            "case {case}: log sum {} vs {}: {scores:?} u={u} -> {got:?}",
            have.2,
            want.2
        );
        // Feasible, labelled as it must be: each obstacle once, at most u new, Matched iff the
        // score beats the threshold; and never Forced while a new slot is left unused.
        let mut taken = vec![false; m];
        let mut new = 0;
        for (d, c) in got.iter().enumerate() {
            match *c {
                Choice::Matched(j) | Choice::Forced(j) => {
                    assert!(!taken[j], "case {case}: obstacle {j} twice");
                    taken[j] = true;
                    assert_eq!(matches!(c, Choice::Matched(_)), scores[d][j] > t);
                }
                Choice::New => new += 1,
                Choice::Unassigned => {}
            }
        }
        assert!(new <= u);
        if got.iter().any(|c| matches!(c, Choice::Forced(_))) {
            assert_eq!(new, u.min(n), "case {case}: forced with a new slot free");
        }
    }
}

#[test]
fn one_detection_is_algorithm1_exactly() {
    let mut rng = seeded(7);
    let t = 1.0 / (4800.0 * std::f64::consts::PI);
    let mut seen = [0usize; 4];
    for _ in 0..5000 {
        let m = rng.gen_range(0..=6);
        let u = rng.gen_range(0..=2);
        let row: Vec<f64> = (0..m)
            .map(|_| match rng.gen_range(0..8) {
                0 => 0.0,
                1 => t,
                // The neighbours of the threshold, where a logarithm could blur the order.
                2 => f64::from_bits(t.to_bits() + 1),
                3 => f64::from_bits(t.to_bits() - 1),
                // Repeated values, for ties between obstacles.
                4 => 2.5 * t,
                _ => t * 10f64.powf(rng.gen_range(-3.0..3.0)),
            })
            .collect();
        let want = algorithm1(&row, t, u);
        assert_eq!(
            associate(std::slice::from_ref(&row), t, u),
            vec![want],
            "{row:?} u={u}"
        );
        seen[match want {
            Choice::Matched(_) => 0,
            Choice::New => 1,
            Choice::Forced(_) => 2,
            Choice::Unassigned => 3,
        }] += 1;
    }
    assert!(
        seen.iter().all(|&s| s > 0),
        "every outcome exercised: {seen:?}"
    );
}

#[test]
fn a_flood_of_detections_assigns_at_most_the_obstacles() {
    // l = 8: six tracked, two undetected; 20000 detections of which six sit on the tracked
    // obstacles.
    let mut rng = seeded(99);
    let t = 1e-4;
    let n = 20_000;
    let mut scores: Vec<Vec<f64>> = (0..n)
        .map(|_| (0..6).map(|_| t * rng.gen_range(0.0..0.5)).collect())
        .collect();
    let real: Vec<usize> = (0..6).map(|j| 1000 + 3000 * j).collect();
    for (j, &d) in real.iter().enumerate() {
        scores[d][j] = 50.0 * t;
    }
    let got = associate(&scores, t, 2);
    for (j, &d) in real.iter().enumerate() {
        assert_eq!(got[d], Choice::Matched(j));
    }
    assert_eq!(got.iter().filter(|c| **c == Choice::New).count(), 2);
    assert_eq!(
        got.iter().filter(|c| **c == Choice::Unassigned).count(),
        n - 8
    );
}

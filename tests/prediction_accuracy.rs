//! Test idea: the grid's target-free RoboFlag model (eq. 2) is an approximation of the true
//! obstacle dynamics, so measure it against those dynamics simulated exactly, with particles,
//! in code that shares nothing with the grid filter (docs/MODEL.md "How good the prediction is").
//!
//! Truth: every particle has a target uniform over R, heads for it at v_m = 5 m/s, stops when it
//! gets there, and draws a new target at the jumps of a Poisson process of rate 1.6/s. The
//! simulation is event-driven (exponential waiting times, straight segments between), so it has
//! no time step of its own.
//!
//! Initial condition, and why: a detection m = (-15, 0, heading 0) with sigma_xy 0.5 and
//! sigma_theta 0.2 on the paper's field (60 x 40, 1 m cells, 36 bins, dt 0.5). The obstacle's
//! state in the true dynamics is (position, target); its heading is not a free variable but the
//! direction from the position to the target. Before the detection, position and target are
//! independent and uniform over R. The detection measures position and heading, so the correct
//! posterior of the true state is
//!     p(x, T | m) ~ 1_R(x) 1_R(T) N(m_xy; x, sigma_xy^2) WN(m_theta; dir(x -> T), sigma_theta).
//! We draw it exactly by rejection: x from the Gaussian (redrawn if outside R), T uniform over R,
//! accepted with probability WN(m_theta - dir(x -> T)) / WN(0). Its (x, theta) marginal is
//! N * WN * h(theta | x), with h the direction-to-a-uniform-target density: not quite the grid's
//! posterior from a uniform prior (eq. 4), N * WN, which assumes every heading equally likely a
//! priori. At (-15, 0) looking along +x, h varies by about 4% over +-sigma_theta, so the two
//! differ little; the test keeps the difference because it is what the estimator really does
//! (eq. 4 on the grid), and the particles what the world really does. Drawing heading from the
//! grid posterior and then a target along it (target distance with density ~ r up to the wall)
//! gives the same particles up to that 4% tilt.
//!
//! The grid belief starts as the cell-integrated eq. 4 posterior, built here from Gaussians
//! integrated over each cell and heading bin (and checked equal to the estimator's own,
//! `sensor::posterior_from_uniform`, seen by a cone that covers it whole). Both are propagated to 0.5, 1, 1.5, 3, 5 and 10 s,
//! and the (x, y) marginal of the belief is compared with the particle histogram on the same
//! cells by total variation, 0.5 * sum |p - q|. With N particles the histogram alone is off by
//! about sum_c sqrt(p_c / (2 pi N)) in TV (printed as the sampling floor): 10^6 particles keep
//! that near 0.02 once the mass covers the field, where 10^5 would leave it at 0.06.

mod support;

use std::f64::consts::{PI, TAU};

use probmap::motion::{
    self, MotionModel, MotionParams, RoboFlagModel, ShiftScheme, SwitchTiming, Workspace,
};
use probmap::sensor::SensorParams;
use probmap::{Belief, Cell, Detection, Grid, Window};
use rand::Rng;
use rand_distr::{Exp, StandardNormal};
use support::{fresh_belief, seeded};

const SPEED: f64 = 5.0;
const RATE: f64 = 1.6;
const DT: f64 = 0.5;
const DETECTION: (f64, f64, f64) = (-15.0, 0.0, 0.0);
const SIGMA_XY: f64 = 0.5;
const SIGMA_THETA: f64 = 0.2;
const PARTICLES: usize = 1_000_000;
/// Horizons as whole steps of dt, and docs/MODEL.md's targets for each.
const HORIZONS: [(usize, f64); 6] = [
    (1, 0.17),
    (2, 0.15),
    (3, 0.13),
    (6, 0.07),
    (10, 0.07),
    (20, 0.07),
];

/// Wrapped-normal density (unnormalised) of the heading error `d`.
fn wrapped_normal(d: f64, sigma: f64) -> f64 {
    (-3..=3)
        .map(|m| {
            let e = d + TAU * m as f64;
            (-0.5 * e * e / (sigma * sigma)).exp()
        })
        .sum()
}

/// Signed angle difference in (-pi, pi].
fn angle_diff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(TAU);
    if d > PI {
        d - TAU
    } else {
        d
    }
}

/// Histograms (fraction of particles per cell, `[iy][ix]`) of the true dynamics at each of
/// `times` (ascending, s).
fn simulate_truth(grid: &Grid, particles: usize, seed: u64, times: &[f64]) -> Vec<Vec<f64>> {
    let mut rng = seeded(seed);
    let switches = Exp::new(RATE).unwrap();
    let (x0, y0) = (grid.origin_x, grid.origin_y);
    let (x1, y1) = (x0 + grid.length(), y0 + grid.width());
    let peak = wrapped_normal(0.0, SIGMA_THETA);
    let mut hist = vec![vec![0.0; grid.cells_xy()]; times.len()];
    let weight = 1.0 / particles as f64;
    for _ in 0..particles {
        // Rejection draw from p(x, T | m), see the opening comment.
        let (mut x, mut y, mut tx, mut ty) = loop {
            let x = DETECTION.0 + SIGMA_XY * rng.sample::<f64, _>(StandardNormal);
            let y = DETECTION.1 + SIGMA_XY * rng.sample::<f64, _>(StandardNormal);
            if !(x0..=x1).contains(&x) || !(y0..=y1).contains(&y) {
                continue;
            }
            let tx = rng.gen_range(x0..x1);
            let ty = rng.gen_range(y0..y1);
            let heading = (ty - y).atan2(tx - x);
            let accept = wrapped_normal(angle_diff(DETECTION.2, heading), SIGMA_THETA) / peak;
            if rng.gen::<f64>() < accept {
                break (x, y, tx, ty);
            }
        };
        let mut t = 0.0;
        let mut next_switch = rng.sample(switches);
        for (h, &until) in hist.iter_mut().zip(times) {
            loop {
                let stop = next_switch.min(until);
                // Head for the target; stop on it.
                let (dx, dy) = (tx - x, ty - y);
                let dist = dx.hypot(dy);
                let step = SPEED * (stop - t);
                if dist <= step {
                    (x, y) = (tx, ty);
                } else {
                    x += dx / dist * step;
                    y += dy / dist * step;
                }
                t = stop;
                if next_switch > until {
                    break;
                }
                tx = rng.gen_range(x0..x1);
                ty = rng.gen_range(y0..y1);
                next_switch += rng.sample(switches);
            }
            let Cell { ix, iy } = grid.cell_of(x, y).expect("particles stay in R");
            h[iy * grid.nx + ix] += weight;
        }
    }
    hist
}

/// The error function to about 1e-7 (Abramowitz and Stegun 7.1.26): plenty for an initial
/// condition whose errors are compared at the 0.01 level.
fn erf(x: f64) -> f64 {
    let t = 1.0 / (1.0 + 0.3275911 * x.abs());
    let poly = t
        * (0.254829592
            + t * (-0.284496736 + t * (1.421413741 + t * (-1.453152027 + t * 1.061405429))));
    (1.0 - poly * (-x * x).exp()).copysign(x)
}

/// P(a < X < b) for X ~ N(mu, sigma^2).
fn gauss_interval(a: f64, b: f64, mu: f64, sigma: f64) -> f64 {
    let s = sigma * std::f64::consts::SQRT_2;
    0.5 * (erf((b - mu) / s) - erf((a - mu) / s))
}

/// The eq. 4 posterior of the detection from a uniform prior: position Gaussian and wrapped
/// normal heading, each integrated over its cell and bin, on an 8 x 8 window around it.
fn detection_posterior(grid: &Grid) -> Belief {
    let Cell { ix: cx, iy: cy } = grid.cell_of(DETECTION.0, DETECTION.1).unwrap();
    let window = Window {
        x0: cx - 4,
        y0: cy - 4,
        nx: 8,
        ny: 8,
    };
    let res = grid.resolution;
    let d_theta = grid.d_theta();
    let mut mass = Vec::with_capacity(window.cells() * grid.heading_bins);
    for k in 0..grid.heading_bins {
        let centre = grid.bin_heading(k);
        let pk: f64 = (-2..=2)
            .map(|m| {
                let lo = centre - 0.5 * d_theta + TAU * m as f64;
                gauss_interval(lo, lo + d_theta, DETECTION.2, SIGMA_THETA)
            })
            .sum();
        for iy in window.y0..window.y1() {
            let y = grid.origin_y + iy as f64 * res;
            let py = gauss_interval(y, y + res, DETECTION.1, SIGMA_XY);
            for ix in window.x0..window.x1() {
                let x = grid.origin_x + ix as f64 * res;
                let px = gauss_interval(x, x + res, DETECTION.0, SIGMA_XY);
                mass.push(pk * py * px);
            }
        }
    }
    Belief::from_mass(window, grid.heading_bins, mass, 0.0).unwrap()
}

fn total_variation(p: &[f64], q: &[f64]) -> f64 {
    0.5 * p.iter().zip(q).map(|(a, b)| (a - b).abs()).sum::<f64>()
}

/// TV between the model's belief and the particle histograms at each horizon.
fn measure(grid: &Grid, model: &dyn MotionModel, truth: &[Vec<f64>]) -> Vec<f64> {
    let mut belief = detection_posterior(grid);
    let mut work = Workspace::new();
    let mut out = Vec::new();
    let mut done = 0;
    for ((steps, _), hist) in HORIZONS.iter().zip(truth) {
        while done < *steps {
            model.predict(grid, &mut belief, DT, &mut work);
            done += 1;
        }
        assert!((belief.time - *steps as f64 * DT).abs() < 1e-9);
        out.push(total_variation(&belief.field_marginal(grid), hist));
    }
    out
}

fn row(label: &str, values: &[f64]) -> String {
    let cells: String = values.iter().map(|v| format!("{v:>7.3}")).collect();
    format!("{label:<34}{cells}")
}

#[test]
fn roboflag_prediction_is_close_to_the_true_dynamics() {
    let grid = Grid::paper();
    let times: Vec<f64> = HORIZONS.iter().map(|(s, _)| *s as f64 * DT).collect();
    let truth = simulate_truth(&grid, PARTICLES, 20240501, &times);
    let floor: Vec<f64> = truth
        .iter()
        .map(|h| {
            h.iter()
                .map(|p| (p / (2.0 * PI * PARTICLES as f64)).sqrt())
                .sum::<f64>()
        })
        .collect();
    let params = MotionParams::default();
    let default = motion::build(&grid, &params, DT).unwrap();
    let roboflag = RoboFlagModel::new(&grid, &params, DT).unwrap();
    let bilinear = roboflag.clone().with_shift(ShiftScheme::Bilinear);
    let refined = roboflag.with_timing(SwitchTiming::Refined { nodes: 2 });
    let tv_default = measure(&grid, default.as_ref(), &truth);
    let tv_bilinear = measure(&grid, &bilinear, &truth);
    let tv_refined = measure(&grid, &refined, &truth);
    println!("{}", row("horizon (s)", &times));
    println!(
        "{}",
        row("target (docs/MODEL.md)", &HORIZONS.map(|(_, t)| t))
    );
    println!("{}", row("particle sampling floor", &floor));
    println!("{}", row("default (PPM shift, E[s|s<tau])", &tv_default));
    println!("{}", row("bilinear shift, E[s|s<tau]", &tv_bilinear));
    println!("{}", row("PPM shift, refined timing", &tv_refined));
    for (i, (&(steps, target), t)) in HORIZONS.iter().zip(&times).enumerate() {
        assert!(
            tv_default[i] <= target,
            "TV {:.3} at {t} s ({steps} steps) above the target {target}",
            tv_default[i]
        );
        assert!(
            tv_refined[i] <= target,
            "refined: TV {:.3} at {t} s",
            tv_refined[i]
        );
    }
    // What ShiftScheme's and SwitchTiming's docs claim: the PPM shift is sharper than the
    // bilinear one where the belief is still sharp (measured: 0.05 or more lower up to 1.5 s),
    // and the refined timing is closer at every horizon, most at 3 s and beyond (measured:
    // about half the default's TV there).
    for i in 0..3 {
        assert!(
            tv_default[i] < tv_bilinear[i] - 0.03,
            "PPM not sharper at {} s",
            times[i]
        );
    }
    for i in 0..6 {
        assert!(
            tv_refined[i] < tv_default[i],
            "refined not closer at {} s",
            times[i]
        );
    }
    for i in 3..6 {
        assert!(
            tv_refined[i] < 0.75 * tv_default[i],
            "refined not closer at {} s",
            times[i]
        );
    }
}

#[test]
fn the_initial_belief_is_the_estimators_eq4_posterior() {
    let grid = Grid::paper();
    let sensor = SensorParams {
        sigma_xy: SIGMA_XY,
        sigma_theta: SIGMA_THETA,
        ..SensorParams::default()
    };
    let (x, y, yaw) = DETECTION;
    let estimator = fresh_belief(&grid, &sensor, Detection { x, y, yaw });
    let ours = detection_posterior(&grid);
    let mut worst: f64 = 0.0;
    for k in 0..grid.heading_bins {
        for iy in 0..grid.ny {
            for ix in 0..grid.nx {
                worst = worst.max(
                    (estimator.get(k, Cell::new(ix, iy)) - ours.get(k, Cell::new(ix, iy))).abs(),
                );
            }
        }
    }
    // Our window is 8 sigma wide (tails beyond hold 1e-15), our erf good to 1e-7: measured
    // 3e-8 at most.
    println!("largest difference {worst:e}");
    assert!(worst < 1e-6, "largest difference {worst:e}");
}

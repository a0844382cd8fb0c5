//! Test idea: invariants of prediction (eq. 2) that hold whatever the motion model's accuracy,
//! checked on both models, every shift scheme that matters and the refined switch timing:
//! - mass stays 1 (to 1e-9) over 1000 steps for obstacles started mid-field, pointing into a
//!   wall and pointing into a corner, with and without process noise;
//! - without retargeting (switch_rate 0) and without noise, the mean moves speed*tau per step
//!   along the heading (0, pi/2, a diagonal, and one pointing back), to 1e-9 m (the remap moves
//!   the first moment exactly, however sharp the belief), until the mass nears a wall, for a
//!   one-cell belief and a Gaussian blob, in whole steps of dt and in shorter ones;
//! - with retargeting, mass stays inside the disc of radius speed*t + one cell around the
//!   initial support, but for the numerical front: a conservative remap of cell averages
//!   spreads a front by a fraction of a cell per move (any linear split does; bilinear most),
//!   so what lies beyond is bounded, not zero: below 1e-4 beyond one cell, 1e-6 beyond four
//!   (the test prints what it finds). Step by step the bound is exact: mass moves at most the
//!   step's margin (reach rounded up, plus one cell per leg after the first) from where it was;
//! - the window grows by at most that margin per step, clipped to the field;
//! - a step allocates nothing once the window has stopped growing (a counting allocator), nor
//!   when beliefs of different sizes and models are predicted in turn with one workspace.

#[path = "support/counting.rs"]
mod counting;

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

use counting::on_this_thread;
use probmap::motion::{
    ConstantVelocityModel, MotionModel, MotionParams, RoboFlagModel, ShiftScheme, SwitchTiming,
    Workspace,
};
use probmap::{Belief, Cell, Grid, Window};

const DT: f64 = 0.5;

/// All of a belief's mass in one cell and one heading bin (all bins if `bin` is None).
fn point_belief(grid: &Grid, cell: Cell, bin: Option<usize>) -> Belief {
    let window = Window {
        x0: cell.ix,
        y0: cell.iy,
        nx: 1,
        ny: 1,
    };
    let mass = (0..grid.heading_bins)
        .map(|k| if bin.is_none_or(|b| b == k) { 1.0 } else { 0.0 })
        .collect();
    Belief::from_mass(window, grid.heading_bins, mass, 0.0).unwrap()
}

/// A Gaussian blob of `sigma` cells around cell (cx, cy) in heading bin `bin`.
fn blob(grid: &Grid, cx: usize, cy: usize, sigma: f64, bin: usize) -> Belief {
    let r = (4.0 * sigma).ceil() as usize;
    let window = Window {
        x0: cx - r,
        y0: cy - r,
        nx: 2 * r + 1,
        ny: 2 * r + 1,
    };
    let mut mass = vec![0.0; window.cells() * grid.heading_bins];
    for iy in 0..window.ny {
        for ix in 0..window.nx {
            let (dx, dy) = (ix as f64 - r as f64, iy as f64 - r as f64);
            mass[bin * window.cells() + iy * window.nx + ix] =
                (-0.5 * (dx * dx + dy * dy) / (sigma * sigma)).exp();
        }
    }
    Belief::from_mass(window, grid.heading_bins, mass, 0.0).unwrap()
}

fn models(grid: &Grid, params: &MotionParams) -> Vec<(&'static str, Box<dyn MotionModel>)> {
    let roboflag = || RoboFlagModel::new(grid, params, DT).unwrap();
    vec![
        ("roboflag", Box::new(roboflag())),
        (
            "roboflag refined",
            Box::new(roboflag().with_timing(SwitchTiming::Refined { nodes: 2 })),
        ),
        (
            "roboflag bilinear",
            Box::new(roboflag().with_shift(ShiftScheme::Bilinear)),
        ),
        (
            "constant velocity",
            Box::new(ConstantVelocityModel::new(grid, params, DT).unwrap()),
        ),
    ]
}

#[test]
fn mass_stays_one_over_1000_steps_mid_field_at_a_wall_and_in_a_corner() {
    // A small field keeps 1000 steps cheap (and puts the mass against walls all the time); 8
    // bins make 180 and 225 degrees bin centres.
    let grid = Grid::new(12.0, 8.0, 0.0, 0.0, 1.0, 8).unwrap();
    let quiet = MotionParams::default();
    let noisy = MotionParams {
        position_noise: 0.5,
        heading_noise: 0.5,
        ..MotionParams::default()
    };
    // Both models with and without noise; the other shift and timing variants without.
    let runs = models(&grid, &quiet)
        .into_iter()
        .map(|m| (quiet.clone(), m))
        .chain(
            models(&grid, &noisy)
                .into_iter()
                .filter(|(name, _)| *name == "roboflag" || *name == "constant velocity")
                .map(|m| (noisy.clone(), m)),
        );
    for (params, (name, model)) in runs {
        {
            // Mid-field; against the left wall heading into it (pi); in the lower-left corner
            // heading into it (5 pi / 4).
            for (ix, iy, bin) in [(6, 4, 1), (0, 4, 4), (0, 0, 5)] {
                let mut belief = point_belief(&grid, Cell::new(ix, iy), Some(bin));
                let mut work = Workspace::new();
                let mut worst: f64 = 0.0;
                for _ in 0..1000 {
                    model.predict(&grid, &mut belief, DT, &mut work);
                    worst = worst.max((belief.total() - 1.0).abs());
                    assert!(belief.mass().iter().all(|&m| m >= 0.0));
                }
                assert!(
                    worst < 1e-9,
                    "{name} {params:?} from ({ix}, {iy}): mass off by {worst:e}"
                );
                assert!((belief.time - 500.0).abs() < 1e-9);
            }
        }
    }
}

#[test]
fn without_switching_the_mean_moves_speed_tau_along_the_heading() {
    // 24 bins: 0, pi/2, pi/4 and 195 degrees are bin centres.
    let grid = Grid::new(60.0, 40.0, -30.0, -20.0, 1.0, 24).unwrap();
    let params = MotionParams {
        switch_rate: 0.0,
        ..MotionParams::default()
    };
    let d_theta = grid.d_theta();
    for (name, model) in models(&grid, &params) {
        for heading in [0.0, FRAC_PI_2, FRAC_PI_4, PI + PI / 12.0] {
            let bin = (heading / d_theta).round() as usize;
            // Start on the side the heading leaves from, so the run is long.
            let (dir_x, dir_y) = (heading.cos(), heading.sin());
            let cx = (30.0 - 14.0 * dir_x.signum() * (dir_x.abs() > 1e-9) as u8 as f64) as usize;
            let cy = (20.0 - 6.0 * dir_y.signum() * (dir_y.abs() > 1e-9) as u8 as f64) as usize;
            for (tau, sigma) in [(DT, 1.0), (0.3, 1.0), (DT, 0.0)] {
                let mut belief = if sigma > 0.0 {
                    blob(&grid, cx, cy, sigma, bin)
                } else {
                    point_belief(&grid, Cell::new(cx, cy), Some(bin))
                };
                let ((x0, y0), _) = belief.position_moments(&grid);
                let mut work = Workspace::new();
                let mut steps = 0;
                loop {
                    // Walls stop mass, and with it the mean: stop once more than 1e-13 of the
                    // mass lies within a step and two cells of a wall.
                    let near = (params.speed * tau / grid.resolution).ceil() as usize + 2;
                    let m = belief.field_marginal(&grid);
                    let at_walls: f64 = (0..grid.ny)
                        .flat_map(|iy| (0..grid.nx).map(move |ix| (ix, iy)))
                        .filter(|&(ix, iy)| {
                            ix < near || iy < near || ix + near >= grid.nx || iy + near >= grid.ny
                        })
                        .map(|(ix, iy)| m[iy * grid.nx + ix])
                        .sum();
                    if at_walls > 1e-13 {
                        break;
                    }
                    model.predict(&grid, &mut belief, tau, &mut work);
                    steps += 1;
                    let ((x, y), _) = belief.position_moments(&grid);
                    let travelled = params.speed * tau * steps as f64;
                    let (ex, ey) = (x0 + travelled * dir_x, y0 + travelled * dir_y);
                    assert!(
                        (x - ex).abs() < 1e-9 && (y - ey).abs() < 1e-9,
                        "{name}, heading {heading:.3}, tau {tau}, step {steps}: mean ({x:.5}, {y:.5}), expected ({ex:.5}, {ey:.5})"
                    );
                }
                assert!(
                    steps >= 4,
                    "{name}, heading {heading:.3}: only {steps} steps"
                );
            }
        }
    }
}

/// Distance (m) between the squares of cells a and b.
fn cell_distance(grid: &Grid, a: (usize, usize), b: (usize, usize)) -> f64 {
    let gap = |i: usize, j: usize| (i.abs_diff(j) as f64 - 1.0).max(0.0) * grid.resolution;
    gap(a.0, b.0).hypot(gap(a.1, b.1))
}

/// Bounding box of the cells with mass (grid indices, inclusive).
fn support(grid: &Grid, belief: &Belief) -> (usize, usize, usize, usize) {
    let m = belief.field_marginal(grid);
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for iy in 0..grid.ny {
        for ix in 0..grid.nx {
            if m[iy * grid.nx + ix] > 0.0 {
                (x0, y0, x1, y1) = (x0.min(ix), y0.min(iy), x1.max(ix), y1.max(iy));
            }
        }
    }
    (x0, y0, x1, y1)
}

#[test]
fn with_switching_mass_stays_in_the_reachable_disc() {
    let grid = Grid::paper();
    let params = MotionParams::default();
    let roboflag = RoboFlagModel::new(&grid, &params, DT).unwrap();
    let cases: [(&str, RoboFlagModel, usize); 2] = [
        ("default", roboflag.clone(), 1),
        (
            "refined",
            roboflag.with_timing(SwitchTiming::Refined { nodes: 2 }),
            2,
        ),
    ];
    for (name, model, extra) in cases {
        for (cx, cy, bin) in [
            (30, 20, Some(0)),
            (30, 20, None),
            (5, 20, Some(0)),
            (0, 0, None),
        ] {
            let mut belief = point_belief(&grid, Cell::new(cx, cy), bin);
            let mut work = Workspace::new();
            let (mut near, mut far): (f64, f64) = (0.0, 0.0);
            for step in 1..=12 {
                let before = support(&grid, &belief);
                model.predict(&grid, &mut belief, DT, &mut work);
                // Step by step, exactly: nothing beyond the old support plus the margin.
                let margin = (params.speed * DT / grid.resolution).ceil() as usize + extra;
                let after = support(&grid, &belief);
                assert!(
                    after.0 + margin >= before.0
                        && after.1 + margin >= before.1
                        && after.2 <= before.2 + margin
                        && after.3 <= before.3 + margin,
                    "{name} from ({cx}, {cy}), step {step}: support {after:?} beyond {before:?} + {margin}"
                );
                // Overall: the disc speed * t around the initial cell.
                let reach = params.speed * DT * step as f64;
                let m = belief.field_marginal(&grid);
                let (mut beyond_one, mut beyond_four) = (0.0, 0.0);
                for iy in 0..grid.ny {
                    for ix in 0..grid.nx {
                        let d = cell_distance(&grid, (ix, iy), (cx, cy));
                        if d > reach + grid.resolution {
                            beyond_one += m[iy * grid.nx + ix];
                        }
                        if d > reach + 4.0 * grid.resolution {
                            beyond_four += m[iy * grid.nx + ix];
                        }
                    }
                }
                near = near.max(beyond_one);
                far = far.max(beyond_four);
            }
            println!(
                "{name} from ({cx}, {cy}) bin {bin:?}: mass beyond reach + 1 cell {near:.1e}, + 4 cells {far:.1e}"
            );
            assert!(
                near < 1e-4 && far < 1e-6,
                "{name} from ({cx}, {cy}): {near:e}, {far:e}"
            );
        }
    }
}

#[test]
fn the_window_grows_no_faster_than_the_reach() {
    let grid = Grid::new(30.0, 20.0, -15.0, -10.0, 1.0, 36).unwrap();
    let noisy = MotionParams {
        position_noise: 0.3,
        ..MotionParams::default()
    };
    for params in [MotionParams::default(), noisy] {
        for (name, model) in models(&grid, &params) {
            let extra = if name == "roboflag refined" { 2 } else { 1 };
            for tau in [DT, 0.2] {
                let mut belief = point_belief(&grid, Cell::new(8, 13), None);
                let mut work = Workspace::new();
                for _ in 0..30 {
                    if belief.window() == grid.full_window() {
                        break;
                    }
                    let before = belief.window();
                    model.predict(&grid, &mut belief, tau, &mut work);
                    let after = belief.window();
                    let sigma = params.position_noise * tau.sqrt() / grid.resolution;
                    let blur = if sigma > 0.0 {
                        (4.0 * sigma).ceil() as usize
                    } else {
                        0
                    };
                    let reach = model.reach(tau);
                    assert!((reach - params.speed * tau).abs() < 1e-12);
                    let margin = (reach / grid.resolution).ceil() as usize + extra + blur;
                    let bound = before.grown(margin, &grid);
                    assert_eq!(after.union(&before), after, "{name}: the window shrank");
                    assert_eq!(
                        bound.union(&after),
                        bound,
                        "{name}, tau {tau}: {after:?} grew beyond {before:?} + {margin}"
                    );
                }
                assert_eq!(belief.window(), grid.full_window());
            }
        }
    }
}

#[test]
fn a_step_allocates_nothing_once_the_window_stops_growing() {
    let grid = Grid::paper();
    let params = MotionParams {
        position_noise: 0.3,
        heading_noise: 0.2,
        ..MotionParams::default()
    };
    for (name, model) in models(&grid, &params) {
        let mut belief = Belief::uniform(&grid, 0.0);
        // The first steps size the workspace; variable steps reuse it.
        let mut work = Workspace::new();
        model.predict(&grid, &mut belief, DT, &mut work);
        model.predict(&grid, &mut belief, 0.3, &mut work);
        let (allocations, ()) = on_this_thread(|| {
            for tau in [DT, 0.3, 0.45, DT] {
                model.predict(&grid, &mut belief, tau, &mut work);
            }
        });
        assert_eq!(
            allocations, 0,
            "{name}: {allocations} allocations in four steps"
        );
        assert!((belief.total() - 1.0).abs() < 1e-12);
    }
}

#[test]
fn beliefs_of_different_sizes_share_a_workspace_without_allocating() {
    // As in the estimator, where one workspace serves fine and coarse beliefs of any window:
    // three fields, their beliefs predicted in turn. A step's result is swapped into the
    // belief only when that leaves the workspace a buffer at least as large; a small belief's
    // buffer swapped into it would have to grow again for the next large belief, every step.
    let params = MotionParams {
        position_noise: 0.3,
        heading_noise: 0.2,
        ..MotionParams::default()
    };
    let fields = [
        Grid::paper(),
        Grid::new(12.0, 8.0, 0.0, 0.0, 1.0, 8).unwrap(),
        Grid::new(30.0, 20.0, -15.0, -10.0, 1.0, 36).unwrap(),
    ];
    let mut runs: Vec<(Grid, Box<dyn MotionModel>, Belief)> = Vec::new();
    for grid in fields {
        for (_, model) in models(&grid, &params) {
            runs.push((grid.clone(), model, Belief::uniform(&grid, 0.0)));
        }
    }
    let mut work = Workspace::new();
    let mut tick = |runs: &mut Vec<(Grid, Box<dyn MotionModel>, Belief)>| {
        for (grid, model, belief) in runs.iter_mut() {
            model.predict(grid, belief, DT, &mut work);
        }
    };
    // The first tick sizes the workspace.
    tick(&mut runs);
    let (allocations, ()) = on_this_thread(|| {
        for _ in 0..3 {
            tick(&mut runs);
        }
    });
    assert_eq!(allocations, 0, "{allocations} allocations in three ticks");
    assert!(runs.iter().all(|(_, _, b)| (b.total() - 1.0).abs() < 1e-12));
}

#[test]
fn long_and_empty_predictions() {
    let grid = Grid::paper();
    let model = RoboFlagModel::new(&grid, &MotionParams::default(), DT).unwrap();
    // tau > dt is taken in equal steps of at most dt: 1.2 s is three steps of 0.4 s.
    let mut once = point_belief(&grid, Cell::new(30, 20), Some(5));
    let mut thrice = once.clone();
    let mut work = Workspace::new();
    model.predict(&grid, &mut once, 1.2, &mut work);
    for _ in 0..3 {
        model.predict(&grid, &mut thrice, 0.4, &mut work);
    }
    // (0.4 and 1.2 / 3 differ in the last bit; compare to rounding, and never print a belief.)
    assert_eq!(once.window(), thrice.window());
    let worst = once
        .mass()
        .iter()
        .zip(thrice.mass())
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-15, "{worst:e}");
    assert!((once.time - 1.2).abs() < 1e-15 && (thrice.time - 1.2).abs() < 1e-12);
    // tau = 0 changes nothing.
    let before = once.clone();
    model.predict(&grid, &mut once, 0.0, &mut work);
    assert!(once == before, "tau = 0 changed the belief");
}

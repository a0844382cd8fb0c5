//! Timing and instruction-count harness for prediction (eq. 2): how long one step of the motion
//! model takes, next to the memcpy floor of the same bytes (speed belongs in benchmarks and
//! examples, never in assertions; docs/PERFORMANCE.md keeps the figures).
//!
//!     cargo run --release --no-default-features --example motion_timing -- [what] [scale]
//!
//! `what`:
//! - `steps` (the default): the best and median of several runs of one prediction step on the
//!   paper's scale (60 x 40 cells of 1 m, 36 bins) and the large one (400 x 400 cells of
//!   0.25 m, 72 bins), for a belief spread over the whole field and for a fresh detection;
//! - `ticks`: a whole tick's prediction and Map_T fusion for the beliefs a mission leaves
//!   (detections staggered over the last 10 s: 8 at paper scale, 32 at the large one), on one
//!   thread and on two; with `PROBMAP_TIMING_EACH=1` also each belief alone, with
//!   `PROBMAP_TIMING_SUPPORT=1` how much of the windows an epsilon cut of the support would keep;
//! - `fresh`: only the paper's fresh detection, many runs;
//! - `count` (full field and fresh detection), `count-young` (a detection 2.5 s old) or
//!   `count-tick` (eight detections 2 to 3 s old, as in the benchmarks' paper scene): one step
//!   for an instruction count, the same however busy the machine is:
//!   `valgrind --tool=callgrind --toggle-collect='*counted_step*' target/release/examples/motion_timing count`.
//!
//! `scale` (`paper` or `large`) limits `steps` and `ticks` to one scale.

// The starting beliefs are the prediction tests' own (tests/prediction_answers).
#[path = "../tests/support/mod.rs"]
mod support;

use std::f64::consts::TAU;
use std::hint::black_box;
use std::time::Instant;

use probmap::motion::{
    ConstantVelocityModel, MotionModel, MotionParams, RoboFlagModel, ShiftScheme, Workspace,
};
use probmap::{Belief, Grid};
use support::sampled_detection;

const DT: f64 = 0.5;

/// The large scale of issue 5: a 100 x 100 m field of 0.25 m cells, 72 bins.
fn large_grid() -> Grid {
    Grid::new(100.0, 100.0, -50.0, -50.0, 0.25, 72).unwrap()
}

/// Best and median of `runs` timings of `f` (ms); `setup` runs before each, untimed.
fn best_of<T>(runs: usize, mut setup: impl FnMut() -> T, mut f: impl FnMut(&mut T)) -> (f64, f64) {
    let mut times: Vec<f64> = (0..runs)
        .map(|_| {
            let mut input = setup();
            let start = Instant::now();
            f(&mut input);
            let t = start.elapsed().as_secs_f64() * 1e3;
            black_box(&input);
            t
        })
        .collect();
    times.sort_by(f64::total_cmp);
    (times[0], times[runs / 2])
}

/// The floor for `belief`: copying its mass bytes once into a buffer allocated beforehand.
fn memcpy_floor(belief: &Belief, runs: usize) -> (f64, f64) {
    let src = belief.mass().to_vec();
    let mut dst = vec![0.0; src.len()];
    best_of(
        runs,
        || (),
        |_| black_box(&mut dst).copy_from_slice(black_box(&src)),
    )
}

/// Times one step of `model` from `belief` (each run from a clone made outside the timing, so
/// every run does the same work, with a workspace that has served it once) and prints it next
/// to the belief's memcpy floor.
fn report(what: &str, model: &dyn MotionModel, grid: &Grid, belief: &Belief, runs: usize) {
    let (floor, _) = memcpy_floor(belief, runs.max(20));
    let mut work = Workspace::new();
    model.predict(grid, &mut belief.clone(), DT, &mut work);
    let (best, median) = best_of(
        runs,
        || belief.clone(),
        |b| model.predict(grid, black_box(b), DT, &mut work),
    );
    let w = belief.window();
    println!(
        "{what:<40} {:>3} x {:<3} best {best:>9.3} ms  median {median:>9.3} ms  floor {floor:>8.4} ms  {:>6.1}x",
        w.nx,
        w.ny,
        best / floor
    );
}

fn spread(model: &dyn MotionModel, grid: &Grid, mut belief: Belief, steps: usize) -> Belief {
    let mut work = Workspace::new();
    for _ in 0..steps {
        model.predict(grid, &mut belief, DT, &mut work);
    }
    belief
}

/// One step of every belief of `beliefs`, alone in its own function so that callgrind can
/// count just it (the clones are made before).
#[inline(never)]
fn counted_step(
    model: &dyn MotionModel,
    grid: &Grid,
    beliefs: &mut [Belief],
    work: &mut Workspace,
) {
    for b in beliefs {
        model.predict(grid, black_box(b), DT, work);
    }
}

/// One step for an instruction count: `case` is "" (the full field and the fresh detection),
/// "-tick" (the eight beliefs of the benchmarks' paper scene, detected 2 to 3 s ago) or
/// "-young" (one of 2.5 s).
fn count(case: &str) {
    let paper = Grid::paper();
    let model = RoboFlagModel::new(&paper, &MotionParams::default(), DT).unwrap();
    let fresh = sampled_detection(&paper, -15.0, 0.0, 0.0);
    let mut beliefs = match case {
        "-tick" => staggered(&model, &paper, 8, (4, 6)),
        "-young" => vec![spread(&model, &paper, fresh.clone(), 5)],
        _ => vec![spread(&model, &paper, fresh.clone(), 30), fresh],
    };
    // Once uncounted first, so that the workspace has reached its size, as in a running
    // estimator.
    let mut work = Workspace::new();
    for b in beliefs.clone().iter_mut() {
        model.predict(&paper, b, DT, &mut work);
    }
    counted_step(&model, &paper, &mut beliefs, &mut work);
}

fn steps(only: &str) {
    let params = MotionParams::default();
    let paper = Grid::paper();
    let model = RoboFlagModel::new(&paper, &params, DT).unwrap();
    let fresh = sampled_detection(&paper, -15.0, 0.0, 0.0);
    if only == "fresh" {
        report("paper fresh detection", &model, &paper, &fresh, 20000);
        return;
    }
    if only.is_empty() || only == "paper" {
        let young = spread(&model, &paper, fresh.clone(), 3);
        let full = spread(&model, &paper, fresh.clone(), 30);
        assert_eq!(full.window(), paper.full_window());
        report("paper full field", &model, &paper, &full, 100);
        let bilinear = model.clone().with_shift(ShiftScheme::Bilinear);
        report("paper full field, bilinear", &bilinear, &paper, &full, 100);
        let cv = ConstantVelocityModel::new(&paper, &params, DT).unwrap();
        report(
            "paper full field, constant velocity",
            &cv,
            &paper,
            &full,
            100,
        );
        report("paper fresh detection", &model, &paper, &fresh, 300);
        report("paper detection 1.5 s old", &model, &paper, &young, 100);
    }
    if only.is_empty() || only == "large" {
        let grid = large_grid();
        let model = RoboFlagModel::new(&grid, &params, DT).unwrap();
        let fresh = sampled_detection(&grid, 0.0, 0.0, 0.3);
        let mid = spread(&model, &grid, fresh.clone(), 10);
        let full = spread(&model, &grid, mid.clone(), 10);
        assert_eq!(full.window(), grid.full_window());
        report("large full field", &model, &grid, &full, 5);
        report("large detection 5 s old", &model, &grid, &mid, 8);
        report("large fresh detection", &model, &grid, &fresh, 100);
    }
}

/// `count` beliefs detected at staggered times (obstacle i seen `steps.0 + (steps.1 - steps.0)
/// i / (count - 1)` steps of dt ago, rounded, at a seeded place and heading), predicted to now.
fn staggered(
    model: &dyn MotionModel,
    grid: &Grid,
    count: usize,
    steps: (usize, usize),
) -> Vec<Belief> {
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut uniform = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..count)
        .map(|i| {
            let x = grid.origin_x + grid.length() * (0.1 + 0.8 * uniform());
            let y = grid.origin_y + grid.width() * (0.1 + 0.8 * uniform());
            let span = (steps.1 - steps.0) as f64;
            let steps = steps.0 + (span * i as f64 / (count - 1) as f64).round() as usize;
            spread(
                model,
                grid,
                sampled_detection(grid, x, y, TAU * uniform()),
                steps,
            )
        })
        .collect()
}

/// Best and median of `runs` ticks (ms): every belief predicted by dt, on `threads` threads
/// (beliefs dealt out in turn, each thread with a workspace of its own kept from run to run),
/// then Map_T fused; each run from clones made outside the timing.
fn time_tick(
    model: &dyn MotionModel,
    grid: &Grid,
    beliefs: &[Belief],
    threads: usize,
    runs: usize,
) -> ((f64, f64), (f64, f64)) {
    let mut map = Vec::new();
    let mut fuse_times = Vec::new();
    let mut workspaces: Vec<Workspace> = (0..threads).map(|_| Workspace::new()).collect();
    let predict = best_of(
        runs,
        || beliefs.to_vec(),
        |beliefs| {
            std::thread::scope(|scope| {
                let mut shares: Vec<Vec<&mut Belief>> = (0..threads).map(|_| Vec::new()).collect();
                for (i, b) in beliefs.iter_mut().enumerate() {
                    shares[i % threads].push(b);
                }
                for (share, work) in shares.into_iter().zip(workspaces.iter_mut()) {
                    scope.spawn(move || {
                        for b in share {
                            model.predict(grid, b, DT, work);
                        }
                    });
                }
            });
            let start = Instant::now();
            probmap::map::fused_map(grid, beliefs.iter(), 0, None, &mut map);
            fuse_times.push(start.elapsed().as_secs_f64() * 1e3);
        },
    );
    fuse_times.sort_by(f64::total_cmp);
    (predict, (fuse_times[0], fuse_times[runs / 2]))
}

/// How much of each window an epsilon cut would keep: the bounding box of the (x, y) cells
/// whose marginal exceeds eps, and the mass outside it.
fn support_report(name: &str, grid: &Grid, beliefs: &[Belief], cells: usize) {
    for eps in [1e-15, 1e-12, 1e-9] {
        let (mut kept, mut dropped) = (0usize, 0.0f64);
        for b in beliefs {
            let w = b.window();
            let m = b.xy_marginal();
            let (mut x0, mut x1, mut y0, mut y1) = (usize::MAX, 0, usize::MAX, 0);
            for iy in 0..w.ny {
                for ix in 0..w.nx {
                    if m[iy * w.nx + ix] > eps {
                        (x0, x1, y0, y1) = (x0.min(ix), x1.max(ix + 1), y0.min(iy), y1.max(iy + 1));
                    }
                }
            }
            kept += (x1 - x0) * (y1 - y0) * grid.heading_bins;
            let inside: f64 = (y0..y1)
                .flat_map(|iy| (x0..x1).map(move |ix| (ix, iy)))
                .map(|(ix, iy)| m[iy * w.nx + ix])
                .sum();
            dropped = dropped.max(1.0 - inside);
        }
        println!(
            "{name}: cells of marginal > {eps:e}: bounding boxes hold {:.1}% of the windows' cells; largest mass outside {dropped:.1e}",
            100.0 * kept as f64 / cells as f64
        );
    }
}

fn ticks(only: &str) {
    let params = MotionParams::default();
    let cases = [
        ("paper", Grid::paper(), 8, 20),
        ("large", large_grid(), 32, 3),
    ];
    for (name, grid, count, runs) in cases {
        if !(only.is_empty() || only == name) {
            continue;
        }
        let model = RoboFlagModel::new(&grid, &params, DT).unwrap();
        let beliefs = staggered(&model, &grid, count, (0, 20));
        let cells: usize = beliefs.iter().map(|b| b.mass().len()).sum();
        if std::env::var("PROBMAP_TIMING_SUPPORT").is_ok() {
            support_report(name, &grid, &beliefs, cells);
        }
        let bytes = cells as f64 * 8.0 / 1e6;
        let src: Vec<f64> = vec![0.5; cells];
        let mut dst = vec![0.0; cells];
        let floor = best_of(runs.max(5), || (), |_| dst.copy_from_slice(black_box(&src)));
        println!(
            "{name}: {count} beliefs, {bytes:.1} MB of mass, memcpy floor {:.3} ms",
            floor.0
        );
        if std::env::var("PROBMAP_TIMING_EACH").is_ok() {
            let mut work = Workspace::new();
            for b in &beliefs {
                let (best, _) = best_of(
                    runs,
                    || b.clone(),
                    |b| model.predict(&grid, b, DT, &mut work),
                );
                let w = b.window();
                let n = b.mass().len();
                println!(
                    "  {:>3} x {:<3} {best:>9.3} ms  {:>5.1} ns/cell",
                    w.nx,
                    w.ny,
                    best * 1e6 / n as f64
                );
            }
        }
        for threads in [1, 2] {
            let ((best, median), (fuse, _)) = time_tick(&model, &grid, &beliefs, threads, runs);
            println!(
                "  {threads} thread(s): predict all best {best:.3} ms (median {median:.3}), {:.1}x floor; fuse {fuse:.3} ms",
                best / floor.0
            );
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let what = args.first().map_or("steps", String::as_str);
    let scale = args.get(1).map_or("", String::as_str);
    match what {
        "steps" => steps(scale),
        "fresh" => steps("fresh"),
        "ticks" => ticks(scale),
        "count" | "count-tick" | "count-young" => count(&what["count".len()..]),
        _ => panic!(
            "Unknown harness {what:?}: steps, fresh, ticks, count, count-tick or count-young"
        ),
    }
}

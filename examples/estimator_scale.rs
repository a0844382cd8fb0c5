//! Times the estimator's tick through its public API at the two scales of issue 5, for the
//! before/after tables of the closing notes (speed belongs here and in the criterion benchmarks,
//! not in tests).
//!
//! `cargo run --release --no-default-features --example estimator_scale -- [paper|large|both]
//! [reps]` builds the scale's state, then times, each from a fresh clone of it (the clone is not
//! timed):
//! - `predict`: `predict_to(now + dt)`, one prediction step of every belief;
//! - `scan_1` / `scan_10`: `apply_scan` at the beliefs' time with 1 and 10 detections drawn
//!   uniformly in the cone of a vehicle at the field's centre (association, eq. 1, negative
//!   information);
//! - `tick_10`: `apply_scan` stamped dt ahead with 10 detections (prediction + scan).
//!
//! Each is run serially (`parallel_min_cells` = usize::MAX) and with the default tuning (both
//! cores when it pays); min and median over the repetitions are printed.
//!
//! The states, as `benches/scene` builds them: paper, 60 x 40 cells of 1 m, 36 heading bins,
//! l = 8, detected 2 to 3 s ago; large, 400 x 400 cells of 0.25 m, 72 bins, l = 32, detected at
//! ages spaced evenly over the last 10 s (seeded). Each belief starts as the normalised likelihood
//! of its detection (eq. 4) and is predicted to `now` by an estimator of its own, so the state is
//! exactly what the estimator's prediction (support trimming included) leaves.

use std::f64::consts::TAU;
use std::time::Instant;

use probmap::estimator::{EstimatorTuning, Track};
use probmap::sensor::{coverage, posterior_from_uniform, Detection, SensorParams};
use probmap::{Estimator, EstimatorConfig, Grid, Pose2, Scan};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;

struct State {
    name: &'static str,
    estimator: Estimator,
    vehicle: Pose2,
    seed: u64,
}

fn build(name: &'static str) -> State {
    let (grid, l, seed) = match name {
        "paper" => (Grid::paper(), 8, 5),
        _ => (
            Grid::new(100.0, 100.0, -50.0, -50.0, 0.25, 72).expect("a valid field"),
            32,
            6,
        ),
    };
    let config = EstimatorConfig {
        grid: grid.clone(),
        obstacle_count: l,
        ..EstimatorConfig::paper()
    };
    let dt = config.dt;
    let mut rng = StdRng::seed_from_u64(seed);
    let ages: Vec<f64> = if name == "paper" {
        (0..l)
            .map(|_| dt * f64::from(rng.gen_range(4u32..=6)))
            .collect()
    } else {
        let mut ages: Vec<f64> = (0..l)
            .map(|i| dt * (20.0 * i as f64 / (l - 1) as f64).round())
            .collect();
        for i in (1..l).rev() {
            ages.swap(i, rng.gen_range(0..=i));
        }
        ages
    };
    let detections: Vec<Detection> = (0..l)
        .map(|_| Detection {
            x: grid.origin_x + rng.gen_range(1.0..grid.length() - 1.0),
            y: grid.origin_y + rng.gen_range(1.0..grid.width() - 1.0),
            yaw: rng.gen_range(0.0..TAU),
        })
        .collect();
    let vehicle = Pose2::new(
        grid.origin_x + 0.5 * grid.length(),
        grid.origin_y + 0.5 * grid.width(),
        rng.gen_range(0.0..TAU),
    );
    let now = 10.0;
    // A fresh obstacle's belief is its likelihood, whatever cone saw it: one that sees everything.
    let wide = SensorParams {
        range: 2.0 * (grid.length() + grid.width()),
        angle: TAU,
        ..SensorParams::default()
    };
    let seen = coverage(&grid, &wide.cone(Pose2::default()));
    let tracks: Vec<Track> = detections
        .par_iter()
        .zip(&ages)
        .enumerate()
        .map(|(i, (d, &age))| {
            let likelihood = wide.likelihood(&grid, &seen, d).expect("inside the field");
            let track = Track {
                id: i + 1,
                belief: posterior_from_uniform(&grid, &likelihood, now - age),
                confirmed: true,
            };
            let mut alone = Estimator::with_tracks(config.clone(), now - age, vec![track])
                .expect("a valid track");
            alone
                .set_tuning(EstimatorTuning {
                    parallel_min_cells: usize::MAX,
                    ..EstimatorTuning::default()
                })
                .expect("valid tuning");
            alone.predict_to(now);
            alone.tracks()[0].clone()
        })
        .collect();
    let estimator = Estimator::with_tracks(config, now, tracks).expect("valid tracks");
    State {
        name,
        estimator,
        vehicle,
        seed,
    }
}

impl State {
    /// `n` detections uniform over the vehicle's cone, inside the field (seeded by n).
    fn scan(&self, n: usize, stamp: f64) -> Scan {
        let grid = self.estimator.grid();
        let mut rng = StdRng::seed_from_u64(self.seed * 1000 + n as u64);
        let cone = self.estimator.config().sensor.cone(self.vehicle);
        let mut detections = Vec::with_capacity(n);
        while detections.len() < n {
            let r = cone.range * rng.gen_range(0.0f64..1.0).sqrt();
            let a = self.vehicle.yaw + rng.gen_range(-cone.half_angle..cone.half_angle);
            let (x, y) = (self.vehicle.x + r * a.cos(), self.vehicle.y + r * a.sin());
            if grid.contains(x, y) {
                detections.push(Detection {
                    x,
                    y,
                    yaw: rng.gen_range(0.0..TAU),
                });
            }
        }
        Scan {
            stamp,
            vehicle: self.vehicle,
            detections,
        }
    }

    fn describe(&self) -> String {
        let e = &self.estimator;
        let cells: Vec<usize> = e.tracks().iter().map(|t| t.belief.mass().len()).collect();
        let total: usize = cells.iter().sum();
        format!(
            "{}: {} x {} cells, {} bins, l = {}; belief cells {} in all ({:.0} MB), widest {}, \
             trimmed so far {:.3e}",
            self.name,
            e.grid().nx,
            e.grid().ny,
            e.grid().heading_bins,
            e.tracks().len(),
            total,
            total as f64 * 8e-6,
            cells.iter().max().unwrap_or(&0),
            e.stats().trimmed_mass,
        )
    }
}

/// min and median (ms) of `reps` runs of `f` on a fresh clone of `base` each.
fn time(base: &Estimator, reps: usize, mut f: impl FnMut(&mut Estimator)) -> (f64, f64) {
    let mut times: Vec<f64> = (0..reps)
        .map(|_| {
            let mut e = base.clone();
            let start = Instant::now();
            f(&mut e);
            let t = start.elapsed().as_secs_f64() * 1e3;
            drop(e);
            t
        })
        .collect();
    times.sort_by(f64::total_cmp);
    (times[0], times[times.len() / 2])
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let which = args.get(1).map_or("both", String::as_str);
    let reps: Option<usize> = args.get(2).and_then(|r| r.parse().ok());
    let names: &[&'static str] = match which {
        "paper" => &["paper"],
        "large" => &["large"],
        _ => &["paper", "large"],
    };
    println!(
        "rayon threads: {}, load average: {}",
        rayon::current_num_threads(),
        std::fs::read_to_string("/proc/loadavg")
            .unwrap_or_default()
            .trim()
    );
    for &name in names {
        let started = Instant::now();
        let state = build(name);
        println!(
            "{} (built in {:.1} s)",
            state.describe(),
            started.elapsed().as_secs_f64()
        );
        let reps = reps.unwrap_or(if name == "paper" { 30 } else { 3 });
        let now = state.estimator.time();
        let dt = state.estimator.config().dt;
        let (scan_1, scan_10, ahead_10) = (
            state.scan(1, now),
            state.scan(10, now),
            state.scan(10, now + dt),
        );
        for (mode, threshold) in [
            ("serial", usize::MAX),
            ("default", EstimatorTuning::default().parallel_min_cells),
        ] {
            let mut base = state.estimator.clone();
            base.set_tuning(EstimatorTuning {
                parallel_min_cells: threshold,
                ..EstimatorTuning::default()
            })
            .expect("valid tuning");
            let rows = [
                ("predict", time(&base, reps, |e| e.predict_to(now + dt))),
                (
                    "scan_1",
                    time(&base, reps, |e| {
                        e.apply_scan(&scan_1).expect("a valid scan");
                    }),
                ),
                (
                    "scan_10",
                    time(&base, reps, |e| {
                        e.apply_scan(&scan_10).expect("a valid scan");
                    }),
                ),
                (
                    "tick_10",
                    time(&base, reps, |e| {
                        e.apply_scan(&ahead_10).expect("a valid scan");
                    }),
                ),
            ];
            for (what, (min, median)) in rows {
                println!(
                    "{name:6} {mode:8} {what:8} min {min:10.3} ms  median {median:10.3} ms  ({reps} reps)"
                );
            }
        }
    }
}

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
//! Each in four modes, interleaved; printed: min and median wall time over the repetitions, and
//! the mean CPU time of all the process's threads (what the call cost, whatever else ran):
//! - `before`: no support trimming (`support_epsilon` 0, the state built without it too) and
//!   serial (`parallel_min_cells` usize::MAX): the tick as it was before issue 5;
//! - `serial`: trimming, serial;
//! - `parallel`: trimming, every phase split across the cores (`parallel_min_cells` 0);
//! - `default`: the default tuning (trimming, cores above the default threshold).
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

fn build(name: &'static str, support_epsilon: f64) -> State {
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
                    support_epsilon,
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

/// CPU time (ns) of every thread of the process so far, from the kernel's scheduler
/// statistics: unlike wall time it does not count the waits for a core another process holds.
fn cpu_ns() -> u64 {
    std::fs::read_dir("/proc/self/task")
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|task| std::fs::read_to_string(task.path().join("schedstat")).ok())
        .filter_map(|s| s.split_whitespace().next()?.parse::<u64>().ok())
        .sum()
}

/// A call on the estimator that is timed.
type Call<'a> = Box<dyn Fn(&mut Estimator) + 'a>;

/// One timed call on a fresh clone of `base` (the clone is not timed): wall and CPU time, ms.
fn once(base: &Estimator, f: &dyn Fn(&mut Estimator)) -> (f64, f64) {
    let mut e = base.clone();
    let (start, cpu) = (Instant::now(), cpu_ns());
    f(&mut e);
    let t = start.elapsed().as_secs_f64() * 1e3;
    let c = (cpu_ns() - cpu) as f64 * 1e-6;
    drop(e);
    (t, c)
}

/// The tuning and the support epsilon the state is built with, of each mode.
fn mode(name: &str) -> (EstimatorTuning, f64) {
    let default = EstimatorTuning::default();
    let eps = default.support_epsilon;
    match name {
        "before" => (
            EstimatorTuning {
                parallel_min_cells: usize::MAX,
                support_epsilon: 0.0,
                ..default
            },
            0.0,
        ),
        "serial" => (
            EstimatorTuning {
                parallel_min_cells: usize::MAX,
                ..default
            },
            eps,
        ),
        "parallel" => (
            EstimatorTuning {
                parallel_min_cells: 0,
                ..default
            },
            eps,
        ),
        _ => (default, eps),
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let which = args.get(1).map_or("both", String::as_str);
    let reps: Option<usize> = args.get(2).and_then(|r| r.parse().ok());
    let modes: Vec<String> = args
        .get(3)
        .map_or("before,serial,parallel,default", String::as_str)
        .split(',')
        .map(str::to_string)
        .collect();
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
        // One state per support epsilon the modes build with.
        let mut states: Vec<(f64, State)> = Vec::new();
        for m in &modes {
            let eps = mode(m).1;
            if states.iter().all(|(e, _)| *e != eps) {
                let started = Instant::now();
                let state = build(name, eps);
                println!(
                    "{} (support_epsilon {eps:e}, built in {:.1} s)",
                    state.describe(),
                    started.elapsed().as_secs_f64()
                );
                states.push((eps, state));
            }
        }
        let reps = reps.unwrap_or(if name == "paper" { 30 } else { 3 });
        let state = &states[0].1;
        let now = state.estimator.time();
        let dt = state.estimator.config().dt;
        let (scan_1, scan_10, ahead_10) = (
            state.scan(1, now),
            state.scan(10, now),
            state.scan(10, now + dt),
        );
        let calls: [(&str, Call); 4] = [
            (
                "predict",
                Box::new(move |e: &mut Estimator| e.predict_to(now + dt)),
            ),
            (
                "scan_1",
                Box::new(|e: &mut Estimator| {
                    e.apply_scan(&scan_1).expect("a valid scan");
                }),
            ),
            (
                "scan_10",
                Box::new(|e: &mut Estimator| {
                    e.apply_scan(&scan_10).expect("a valid scan");
                }),
            ),
            (
                "tick_10",
                Box::new(|e: &mut Estimator| {
                    e.apply_scan(&ahead_10).expect("a valid scan");
                }),
            ),
        ];
        let bases: Vec<Estimator> = modes
            .iter()
            .map(|m| {
                let (tuning, eps) = mode(m);
                let state = &states.iter().find(|(e, _)| *e == eps).expect("built").1;
                let mut base = state.estimator.clone();
                base.set_tuning(tuning).expect("valid tuning");
                base
            })
            .collect();
        // Interleaved, so that a change in the machine's load hits every mode alike.
        let mut samples = vec![vec![Vec::new(); calls.len()]; modes.len()];
        for _ in 0..reps {
            for (c, (_, call)) in calls.iter().enumerate() {
                for (m, base) in bases.iter().enumerate() {
                    samples[m][c].push(once(base, call.as_ref()));
                }
            }
        }
        for (c, (what, _)) in calls.iter().enumerate() {
            for (m, mode) in modes.iter().enumerate() {
                let mut wall: Vec<f64> = samples[m][c].iter().map(|s: &(f64, f64)| s.0).collect();
                // The kernel counts CPU time in scheduler ticks: the mean over the repetitions.
                let cpu = samples[m][c].iter().map(|s| s.1).sum::<f64>() / reps as f64;
                wall.sort_by(f64::total_cmp);
                println!(
                    "{name:6} {what:8} {mode:9} wall min {:10.3} median {:10.3} ms, cpu mean \
                     {:10.3} ms ({reps} reps)",
                    wall[0],
                    wall[wall.len() / 2],
                    cpu
                );
            }
        }
    }
}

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
//! - `tick_10`: `apply_scan` stamped dt ahead with 10 detections (prediction + scan);
//! - `forecast`: `Estimator::forecast`, the predicted maps for horizons [0.5, 1, 1.5, 2, 3] s
//!   (issue 13), into a fresh `Forecast` (so the beliefs' copy is a clone, where the node's
//!   steady tick copies them into the buffers it kept: a little more than the node pays).
//!
//! Each in four modes, interleaved; printed: min and median wall time over the repetitions, and
//! the mean CPU time of all the process's threads (what the call cost, whatever else ran):
//! - `before`: no support trimming (`support_epsilon` 0) nor coarse level (`coarse_cell` 0),
//!   the state built without them too, and serial (`parallel_min_cells` usize::MAX): the tick
//!   as it was before issue 5;
//! - `serial`: trimming, serial;
//! - `parallel`: trimming, every phase split across the cores (`parallel_min_cells` 0);
//! - `default`: the default tuning (trimming, cores above the default threshold).
//!
//! The states are the benchmarks' (`benches/scene`, [`scene::Scene::build_with`], the `before`
//! one built with its own tuning): paper, 60 x 40 cells of 1 m, 36 heading bins, l = 8,
//! detected 2 to 3 s ago; large, 400 x 400 cells of 0.25 m, 72 bins, l = 32, detected at ages
//! spaced evenly over the last 10 s (seeded), each belief predicted to `now` from its
//! detection's likelihood (eq. 4).

// The benchmarks' scenes: the state is built in one place.
#[path = "../benches/scene/mod.rs"]
#[allow(dead_code)]
mod scene;

use std::time::Instant;

use probmap::estimator::{EstimatorTuning, Forecast};
use probmap::{Estimator, EstimatorConfig, Scan};
use scene::{Scale, Scene};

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

/// The tuning of each mode.
fn mode(name: &str) -> EstimatorTuning {
    let default = EstimatorTuning::default();
    match name {
        "before" => EstimatorTuning {
            parallel_min_cells: usize::MAX,
            support_epsilon: 0.0,
            coarse_cell: 0.0,
            ..default
        },
        "serial" => EstimatorTuning {
            parallel_min_cells: usize::MAX,
            ..default
        },
        "parallel" => EstimatorTuning {
            parallel_min_cells: 0,
            ..default
        },
        _ => default,
    }
}

/// The tuning a mode's state is built with: the mode's, but for the use of the cores (the
/// build predicts each belief on one core, whatever the mode).
fn built_with(name: &str) -> EstimatorTuning {
    EstimatorTuning {
        parallel_min_cells: EstimatorTuning::default().parallel_min_cells,
        ..mode(name)
    }
}

/// The command line: `[paper|large|both] [reps] [modes]`.
struct Args {
    scales: Vec<Scale>,
    /// Repetitions of each call in each mode; by default 30 at paper scale, 3 at large.
    reps: Option<usize>,
    modes: Vec<String>,
}

impl Args {
    fn parse() -> Self {
        let args: Vec<String> = std::env::args().collect();
        let which = args.get(1).map_or("both", String::as_str);
        Args {
            scales: Scale::from_name(which).map_or(Scale::ALL.to_vec(), |s| vec![s]),
            reps: args.get(2).and_then(|r| r.parse().ok()),
            modes: args
                .get(3)
                .map_or("before,serial,parallel,default", String::as_str)
                .split(',')
                .map(str::to_string)
                .collect(),
        }
    }
}

/// One state of `scale` per tuning the modes build with (modes that build alike share one).
fn build_states(scale: Scale, modes: &[String]) -> Vec<(EstimatorTuning, Scene)> {
    let mut states: Vec<(EstimatorTuning, Scene)> = Vec::new();
    for m in modes {
        let tuning = built_with(m);
        if states.iter().all(|(t, _)| *t != tuning) {
            let started = Instant::now();
            let scene = Scene::build_with(scale, tuning);
            println!(
                "{} (support_epsilon {:e}, coarse_cell {}, built in {:.1} s)",
                scene.describe(),
                tuning.support_epsilon,
                tuning.coarse_cell,
                started.elapsed().as_secs_f64()
            );
            states.push((tuning, scene));
        }
    }
    states
}

/// The timed calls on `scene`'s state, named.
fn calls(scene: &Scene) -> Vec<(&'static str, Call<'static>)> {
    let (now, dt) = (scene.now, scene.estimator.config().dt);
    let (scan_1, scan_10) = (scene.scan(1), scene.scan(10));
    let ahead_10 = Scan {
        stamp: now + dt,
        ..scan_10.clone()
    };
    vec![
        (
            "predict",
            Box::new(move |e: &mut Estimator| e.predict_to(now + dt)),
        ),
        (
            "scan_1",
            Box::new(move |e: &mut Estimator| {
                e.apply_scan(&scan_1).expect("a valid scan");
            }),
        ),
        (
            "scan_10",
            Box::new(move |e: &mut Estimator| {
                e.apply_scan(&scan_10).expect("a valid scan");
            }),
        ),
        (
            "tick_10",
            Box::new(move |e: &mut Estimator| {
                e.apply_scan(&ahead_10).expect("a valid scan");
            }),
        ),
        (
            "forecast",
            Box::new(|e: &mut Estimator| {
                let mut forecast = Forecast::new(&[0.5, 1.0, 1.5, 2.0, 3.0]).expect("valid");
                e.forecast(&mut forecast);
            }),
        ),
    ]
}

/// Each mode's estimator: the state its tuning was built with, run with the mode's tuning.
fn bases(modes: &[String], states: &[(EstimatorTuning, Scene)]) -> Vec<Estimator> {
    modes
        .iter()
        .map(|m| {
            let built = built_with(m);
            let scene = &states.iter().find(|(t, _)| *t == built).expect("built").1;
            let e = &scene.estimator;
            let config = EstimatorConfig {
                tuning: mode(m),
                ..e.config().clone()
            };
            Estimator::with_tracks(config, e.time(), e.tracks().to_vec()).expect("valid tracks")
        })
        .collect()
}

/// (wall, CPU) ms of every repetition, by mode then call: the calls interleaved, so that a
/// change in the machine's load hits every mode alike.
fn sample(bases: &[Estimator], calls: &[(&str, Call)], reps: usize) -> Vec<Vec<Vec<(f64, f64)>>> {
    let mut samples = vec![vec![Vec::new(); calls.len()]; bases.len()];
    for _ in 0..reps {
        for (c, (_, call)) in calls.iter().enumerate() {
            for (m, base) in bases.iter().enumerate() {
                samples[m][c].push(once(base, call.as_ref()));
            }
        }
    }
    samples
}

/// One line per call and mode: wall min and median, mean CPU time.
fn print_table(
    name: &str,
    calls: &[(&str, Call)],
    modes: &[String],
    samples: &[Vec<Vec<(f64, f64)>>],
) {
    for (c, (what, _)) in calls.iter().enumerate() {
        for (m, mode) in modes.iter().enumerate() {
            let runs = &samples[m][c];
            let mut wall: Vec<f64> = runs.iter().map(|s| s.0).collect();
            // The kernel counts CPU time in scheduler ticks: the mean over the repetitions.
            let cpu = runs.iter().map(|s| s.1).sum::<f64>() / runs.len() as f64;
            wall.sort_by(f64::total_cmp);
            println!(
                "{name:6} {what:8} {mode:9} wall min {:10.3} median {:10.3} ms, cpu mean \
                 {:10.3} ms ({} reps)",
                wall[0],
                wall[wall.len() / 2],
                cpu,
                runs.len()
            );
        }
    }
}

fn main() {
    let args = Args::parse();
    println!(
        "rayon threads: {}, load average: {}",
        rayon::current_num_threads(),
        std::fs::read_to_string("/proc/loadavg")
            .unwrap_or_default()
            .trim()
    );
    for &scale in &args.scales {
        let states = build_states(scale, &args.modes);
        let reps = args
            .reps
            .unwrap_or(if scale == Scale::Paper { 30 } else { 3 });
        let calls = calls(&states[0].1);
        let bases = bases(&args.modes, &states);
        let samples = sample(&bases, &calls, reps);
        print_table(scale.name(), &calls, &args.modes, &samples);
    }
}

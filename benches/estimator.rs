//! Criterion benchmarks of the estimator at the paper's scale and a large one (issue 5), and the
//! floor they are held against: copying the same belief bytes once.
//!
//! `cargo bench --bench estimator` runs everything (about ten minutes on the shared 2-core
//! machine; the large state takes a minute to build and a large prediction step seconds);
//! `cargo bench --bench estimator -- paper` only the paper's scale. Each group is one scale (see
//! `scene/mod.rs` for the two states), and every benchmark calls the estimator's own API:
//! - `predict_one` / `predict_all` / `predict_all_cores`: `Estimator::predict_to` one dt ahead,
//!   of the widest belief alone, of all of them on this thread, of all of them split across the
//!   cores (`EstimatorTuning::parallel_min_cells` 0), each from a fresh clone (below);
//! - `predict_one_steady` / `predict_all_steady`: the same step as `predict_one` /
//!   `predict_all`, from the same state `clone_from`'d into an estimator that has predicted
//!   it before: no buffer outgrown, no allocation, as in the node's steady tick (the fresh
//!   variants also count allocating the grown windows and touching their memory first);
//! - `memcpy_one` / `memcpy_all`: the floor, each belief's mass copied once into a buffer of its
//!   size (the bytes a prediction step must at least read and write);
//! - `scan/1` / `scan/10`: `Estimator::apply_scan` at the beliefs' time (association, eq. 1,
//!   negative information) with 1 and 10 detections in the cone, default tuning;
//! - `fuse`: `Estimator::fused_map`, Map_T (eq. 3) over the field;
//! - `occupancy_all`: `Estimator::occupancy` for every id, as the node asks after fusing;
//!   `fuse_and_occupancy`: both in one pass (`Estimator::fused_map_and_occupancy`, as the node
//!   asks);
//! - `encode_map`: `probability_map` (OccupancyGrid) and `probability_map_raw`
//!   (Float32MultiArray) filled by `probmap::ros::convert` and encoded to CDR bytes;
//!   `encode_beliefs`: `beliefs/obstacle_<i>` and `beliefs_raw`, which the node also publishes
//!   after every step with its default parameters (both need the `node` feature, on by default);
//! - `tick` / `tick_cores`: predict all + fuse + encode_map, on this thread / across the cores;
//!   `tick_steady`: `tick` from the steady state of `predict_all_steady`;
//!   `tick_all` / `tick_all_cores`: the node's default tick (`publish.raw` and
//!   `publish.belief_grids` true): predict all + `fuse_and_occupancy` + encode_map +
//!   encode_beliefs, every phase on this thread / each across the cores as the node splits it;
//! - `forecast` / `forecast_cores`: `Estimator::forecast`, the predicted maps of horizons
//!   [0.5, 1, 1.5, 2, 3] s (issue 13: six prediction steps of a copy of the beliefs and five
//!   maps), in its steady state (the `Forecast` reused), on this thread / across the cores; the
//!   node adds it to every tick with `prediction.horizons` set so;
//! - `mission_step` (paper only): one scan of the seeded RoboFlag mission through
//!   `Estimator::apply_scan` (prediction to its stamp included) and `fused_map`, in steady state.
//!
//! Every mutating benchmark starts each iteration from the same state, made outside the timed
//! region: a fresh clone of the estimator, or for the `_steady` ones the state `clone_from`'d
//! into a warm estimator (checked, before they run, to predict what a fresh clone does). After
//! the criterion groups, a summary prints each prediction time, fresh and steady, as a ratio to
//! its memcpy floor, from the same samples criterion took.

// Each benchmark binary uses its own part of the shared scene.
#[allow(dead_code)]
mod scene;

use std::collections::BTreeMap;
use std::hint::black_box;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use criterion::{BenchmarkId, Criterion, SamplingMode};
use probmap::estimator::Forecast;
use probmap::map::{self, Occupancies};
use probmap::{Belief, Estimator};
use scene::{Cores, Scale, Scene};

/// The horizons of the forecast benchmarks (s): issue 13's.
const FORECAST_HORIZONS: [f64; 5] = [0.5, 1.0, 1.5, 2.0, 3.0];

/// Per-iteration times (s) of every timed call, by benchmark id, for the closing summary.
static SAMPLES: Mutex<BTreeMap<String, Vec<f64>>> = Mutex::new(BTreeMap::new());

/// Times `routine` on a fresh `setup()` each iteration; setup and drop are not timed.
fn timed<S, R>(
    b: &mut criterion::Bencher,
    id: &str,
    mut setup: impl FnMut() -> S,
    mut routine: impl FnMut(&mut S) -> R,
) {
    b.iter_custom(|iters| {
        let mut total = Duration::ZERO;
        for _ in 0..iters {
            let mut state = setup();
            let start = Instant::now();
            black_box(routine(&mut state));
            total += start.elapsed();
            drop(state);
        }
        record(id, total, iters)
    });
}

/// Times `routine` on `warm` each iteration after `warm.clone_from(from)` (not timed): the
/// state is `from`'s, in the buffers of an estimator that has run `routine` from it before, as
/// the node's estimator runs its steady ticks (no buffer outgrown, nothing allocated).
fn timed_steady<R>(
    b: &mut criterion::Bencher,
    id: &str,
    from: &Estimator,
    warm: &mut Estimator,
    mut routine: impl FnMut(&mut Estimator) -> R,
) {
    b.iter_custom(|iters| {
        let mut total = Duration::ZERO;
        for _ in 0..iters {
            warm.clone_from(from);
            let start = Instant::now();
            black_box(routine(warm));
            total += start.elapsed();
        }
        record(id, total, iters)
    });
}

/// Keeps one sample (the mean time of `iters` calls taking `total`) for the summary; returns
/// `total`.
fn record(id: &str, total: Duration, iters: u64) -> Duration {
    SAMPLES
        .lock()
        .expect("no panic holds the lock")
        .entry(id.to_string())
        .or_default()
        .push(total.as_secs_f64() / iters as f64);
    total
}

/// An estimator that has predicted `from` to `next` twice, from a clone and then in its own
/// buffers: warm for [`timed_steady`]. Checked to hold, after the second, what a fresh clone
/// predicted to `next` holds.
fn warmed(from: &Estimator, next: f64) -> Estimator {
    let mut fresh = from.clone();
    fresh.predict_to(next);
    let mut warm = from.clone();
    warm.predict_to(next);
    warm.clone_from(from);
    warm.predict_to(next);
    assert_eq!(
        warm.tracks(),
        fresh.tracks(),
        "steady and fresh predict alike"
    );
    warm
}

/// The beliefs' masses copied once into `into` (preallocated, same lengths).
fn copy_masses<'a>(beliefs: impl Iterator<Item = &'a Belief>, into: &mut [Vec<f64>]) {
    for (b, dst) in beliefs.zip(into) {
        dst.copy_from_slice(b.mass());
    }
}

/// Every bench of one scale, registered in the order of docs/PERFORMANCE.md's tables. Long on
/// purpose: each registration is a few lines over the same scene, estimators and buffers, and
/// the list reads as the report does; split, every part would take all of them as arguments.
fn bench_scale(c: &mut Criterion, scene: &Scene) {
    let name = scene.name;
    println!("{}", scene.describe());
    let mut group = c.benchmark_group(name);
    if name == "large" {
        // Each iteration clones a gigabyte of beliefs first: few, flat samples.
        group
            .sample_size(10)
            .sampling_mode(SamplingMode::Flat)
            .warm_up_time(Duration::from_secs(1))
            .measurement_time(Duration::from_secs(10));
    }
    let id = |what: &str| format!("{name}/{what}");
    let next = scene.now + scene.estimator.config().dt;
    let one = scene.widest();
    let serial = scene.estimator_on(Cores::One);
    let cores = scene.estimator_on(Cores::All);
    #[cfg(feature = "node")]
    let grid = scene.grid();

    // The floor first: the same bytes, copied once.
    let buffers = |e: &Estimator| -> Vec<Vec<f64>> {
        e.tracks()
            .iter()
            .map(|t| vec![0.0; t.belief.mass().len()])
            .collect()
    };
    let mut dst_one = buffers(&one);
    group.bench_function("memcpy_one", |b| {
        timed(
            b,
            &id("memcpy_one"),
            || one.clone(),
            |e| copy_masses(e.tracks().iter().map(|t| &t.belief), &mut dst_one),
        )
    });
    let mut dst_all = buffers(&serial);
    group.bench_function("memcpy_all", |b| {
        timed(
            b,
            &id("memcpy_all"),
            || serial.clone(),
            |e| copy_masses(e.tracks().iter().map(|t| &t.belief), &mut dst_all),
        )
    });
    drop((dst_one, dst_all));

    for (what, from) in [
        ("predict_one", &one),
        ("predict_all", &serial),
        ("predict_all_cores", &cores),
    ] {
        group.bench_function(what, |b| {
            timed(b, &id(what), || from.clone(), |e| e.predict_to(next))
        });
    }
    for (what, from) in [
        ("predict_one_steady", &one),
        ("predict_all_steady", &serial),
    ] {
        let mut warm = warmed(from, next);
        group.bench_function(what, |b| {
            timed_steady(b, &id(what), from, &mut warm, |e| e.predict_to(next))
        });
    }

    for n in [1, 10] {
        let scan = scene.scan(n);
        group.bench_with_input(BenchmarkId::new("scan", n), &scan, |b, scan| {
            timed(
                b,
                &id(&format!("scan/{n}")),
                || scene.estimator.clone(),
                |e| e.apply_scan(scan).expect("a fresh scan").len(),
            )
        });
    }

    let (mut work, mut map) = (map::Workspace::new(), Vec::new());
    group.bench_function("fuse", |b| {
        timed(
            b,
            &id("fuse"),
            || (),
            |_| scene.estimator.fused_map(&mut work, &mut map),
        )
    });
    let mut occupancy = Vec::new();
    group.bench_function("occupancy_all", |b| {
        timed(
            b,
            &id("occupancy_all"),
            || (),
            |_| Scene::occupancy_all(&scene.estimator, &mut occupancy),
        )
    });
    let mut occupancies = Occupancies::new();
    group.bench_function("fuse_and_occupancy", |b| {
        timed(
            b,
            &id("fuse_and_occupancy"),
            || (),
            |_| Scene::fuse_and_occupancy(&scene.estimator, &mut work, &mut map, &mut occupancies),
        )
    });

    #[cfg(feature = "node")]
    let mut msgs = scene::Messages::default();
    #[cfg(feature = "node")]
    {
        scene.estimator.fused_map(&mut work, &mut map);
        Scene::occupancy_all(&scene.estimator, &mut occupancy);
        group.bench_function("encode_map", |b| {
            timed(b, &id("encode_map"), || (), |_| msgs.encode_map(grid, &map))
        });
        group.bench_function("encode_beliefs", |b| {
            timed(
                b,
                &id("encode_beliefs"),
                || (),
                |_| msgs.encode_beliefs(grid, &occupancy),
            )
        });
    }
    drop(occupancy);

    for (what, from) in [("tick", &serial), ("tick_cores", &cores)] {
        group.bench_function(what, |b| {
            timed(
                b,
                &id(what),
                || from.clone(),
                |e| {
                    e.predict_to(next);
                    e.fused_map(&mut work, &mut map);
                    #[cfg(feature = "node")]
                    msgs.encode_map(grid, &map);
                },
            )
        });
    }
    let mut warm = warmed(&serial, next);
    group.bench_function("tick_steady", |b| {
        timed_steady(b, &id("tick_steady"), &serial, &mut warm, |e| {
            e.predict_to(next);
            e.fused_map(&mut work, &mut map);
            #[cfg(feature = "node")]
            msgs.encode_map(grid, &map);
        })
    });
    drop(warm);
    #[cfg(feature = "node")]
    {
        let mut occupancy = Occupancies::new();
        for (what, from, on) in [
            ("tick_all", &serial, Cores::One),
            ("tick_all_cores", &cores, Cores::All),
        ] {
            let mut msgs = scene::Messages::on(on);
            group.bench_function(what, |b| {
                timed(
                    b,
                    &id(what),
                    || from.clone(),
                    |e| {
                        e.predict_to(next);
                        Scene::fuse_and_occupancy(e, &mut work, &mut map, &mut occupancy);
                        let fields: Vec<&[f64]> = occupancy.iter().collect();
                        msgs.encode_map(grid, &map) + msgs.encode_beliefs(grid, &fields)
                    },
                )
            });
        }
    }
    // The estimator is not changed by a forecast: no clone, the Forecast's buffers reused.
    for (what, from) in [("forecast", &serial), ("forecast_cores", &cores)] {
        let mut forecast = Forecast::new(&FORECAST_HORIZONS).expect("valid horizons");
        from.forecast(&mut forecast);
        group.bench_function(what, |b| {
            timed(b, &id(what), || (), |_| from.forecast(&mut forecast))
        });
    }
    if name == "paper" {
        bench_mission(&mut group);
    }
    group.finish();
}

/// The estimator itself on the seeded RoboFlag mission (`SimConfig::paper(1)`), after 120 s of
/// it: each iteration is one scan dt later, `Estimator::apply_scan` (prediction to the stamp,
/// association, eq. 1, negative information) and `Estimator::fused_map`. The world's step is
/// not timed. The mission goes on from iteration to iteration, so this is its steady state.
fn bench_mission(group: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>) {
    use probmap::sim::{Sim, SimConfig};
    use probmap::EstimatorConfig;
    let mut sim = Sim::new(SimConfig::paper(1));
    let mut estimator = Estimator::new(EstimatorConfig::paper(), 0.0).expect("the paper's config");
    for _ in 0..240 {
        let scan = sim.step().scan;
        estimator
            .apply_scan(&scan)
            .expect("the mission's scans are fresh");
    }
    let (mut work, mut map) = (probmap::map::Workspace::new(), Vec::new());
    group.bench_function("mission_step", |b| {
        timed(
            b,
            "paper/mission_step",
            || sim.step().scan,
            |scan| {
                let decisions = estimator.apply_scan(scan).expect("a fresh scan");
                estimator.fused_map(&mut work, &mut map);
                decisions.len()
            },
        )
    });
}

fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Prints each prediction's median time as a ratio to its floor's median.
fn summary() {
    let samples = SAMPLES.lock().expect("no panic holds the lock");
    let get = |id: &str| samples.get(id).map(|v| median(v));
    println!("\nprediction against the memcpy floor (medians of criterion's samples):");
    for scale in Scale::ALL {
        let name = scale.name();
        for (what, floor) in [
            ("predict_one", "memcpy_one"),
            ("predict_all", "memcpy_all"),
            ("predict_all_cores", "memcpy_all"),
            ("predict_one_steady", "memcpy_one"),
            ("predict_all_steady", "memcpy_all"),
        ] {
            let (Some(t), Some(f)) = (
                get(&format!("{name}/{what}")),
                get(&format!("{name}/{floor}")),
            ) else {
                continue;
            };
            println!(
                "  {name}/{what:<22} {:>10.3} ms  {floor} {:>9.3} ms  ratio {:>6.1}",
                t * 1e3,
                f * 1e3,
                t / f
            );
        }
    }
    for (id, v) in samples.iter() {
        if !id.contains("predict") && !id.contains("memcpy") {
            println!("  {id:<29} {:>10.3} ms", median(v) * 1e3);
        }
    }
}

fn main() {
    let mut c = Criterion::default().configure_from_args();
    // A filter naming one scale skips building the other (the large one takes a minute).
    let args: Vec<String> = std::env::args().collect();
    let wanted = |scale: Scale| {
        // An option's number (`--measurement-time 3`) is no filter.
        let filters: Vec<&String> = args
            .iter()
            .skip(1)
            .filter(|a| !a.starts_with('-') && a.parse::<f64>().is_err())
            .collect();
        // A filter that names no scale may match benchmarks of either.
        filters.is_empty()
            || filters.iter().any(|f| {
                f.contains(scale.name()) || !Scale::ALL.iter().any(|s| f.contains(s.name()))
            })
    };
    for scale in Scale::ALL {
        if wanted(scale) {
            let scene = Scene::build(scale);
            bench_scale(&mut c, &scene);
        }
    }
    c.final_summary();
    summary();
}

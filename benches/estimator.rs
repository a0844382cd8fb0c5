//! Criterion benchmarks of the estimator at the paper's scale and a large one (issue 5), and the
//! floor they are held against: copying the same belief bytes once.
//!
//! `cargo bench --bench estimator` runs everything (a few minutes; the large state takes a
//! minute to build); `cargo bench --bench estimator -- paper` only the paper's scale. Each group
//! is one scale (see `scene/mod.rs` for the two states):
//! - `predict_one` / `predict_all` / `predict_all_2threads`: one prediction step of dt, of the
//!   widest belief, of all of them on this thread, of all of them split over two threads;
//! - `memcpy_one` / `memcpy_all`: the floor, each belief's mass copied once into a buffer of its
//!   size (the bytes a prediction step must at least read and write);
//! - `scan_1` / `scan_10`: one scan update with association, 1 and 10 detections in the cone;
//! - `fuse`: Map_T (eq. 3) over the field; `occupancy_all`: every obstacle's P_i(c) over the
//!   field, one after the other; `fuse_and_occupancy`: both in one pass over the beliefs;
//! - `encode_map`: `probability_map` (OccupancyGrid) and `probability_map_raw`
//!   (Float32MultiArray) filled by `probmap::ros::convert` and encoded to CDR bytes;
//! - `encode_beliefs`: each obstacle's P_i(c), `beliefs/obstacle_<i>` and `beliefs_raw`, which
//!   the node also publishes after every step with its default parameters;
//! - `tick` / `tick_2threads`: predict all (on this thread / on two) + fuse + encode_map.
//!
//! The encoding benchmarks need the `node` feature (on by default).
//!
//! Every mutating benchmark starts each iteration from a fresh copy of the scene's beliefs,
//! made outside the timed region, so each measures one step from the same state. After the
//! criterion groups, a summary prints each prediction time as a ratio to its memcpy floor,
//! from the same samples criterion took.

// Each benchmark binary uses its own part of the shared scene.
#[allow(dead_code)]
mod scene;

use std::collections::BTreeMap;
use std::hint::black_box;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use criterion::{BenchmarkId, Criterion, SamplingMode};
use probmap::map::MapScratch;
use probmap::Belief;
use scene::{Scale, Scene};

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
        SAMPLES
            .lock()
            .expect("no panic holds the lock")
            .entry(id.to_string())
            .or_default()
            .push(total.as_secs_f64() / iters as f64);
        total
    });
}

/// The beliefs' masses copied once into `into` (preallocated, same lengths).
fn copy_masses(beliefs: &[Belief], into: &mut [Vec<f64>]) {
    for (b, dst) in beliefs.iter().zip(into) {
        dst.copy_from_slice(b.mass());
    }
}

fn bench_scale(c: &mut Criterion, scene: &Scene) {
    let name = scene.name;
    println!("{}", scene.describe());
    let mut group = c.benchmark_group(name);
    if name == "large" {
        // Each iteration copies a gigabyte of beliefs first: few, flat samples.
        group
            .sample_size(10)
            .sampling_mode(SamplingMode::Flat)
            .warm_up_time(Duration::from_secs(1))
            .measurement_time(Duration::from_secs(10));
    }
    let widest = scene.widest();
    let one = std::slice::from_ref(&scene.beliefs[widest]);
    let fresh_one = || one.to_vec();
    let fresh_all = || scene.beliefs.clone();
    let id = |what: &str| format!("{name}/{what}");

    // The floor first: the same bytes, copied once.
    let mut dst_one: Vec<Vec<f64>> = one.iter().map(|b| vec![0.0; b.mass().len()]).collect();
    group.bench_function("memcpy_one", |b| {
        timed(b, &id("memcpy_one"), fresh_one, |s| {
            copy_masses(s, &mut dst_one)
        })
    });
    let mut dst_all: Vec<Vec<f64>> = scene
        .beliefs
        .iter()
        .map(|b| vec![0.0; b.mass().len()])
        .collect();
    group.bench_function("memcpy_all", |b| {
        timed(b, &id("memcpy_all"), fresh_all, |s| {
            copy_masses(s, &mut dst_all)
        })
    });
    drop((dst_one, dst_all));

    group.bench_function("predict_one", |b| {
        timed(b, &id("predict_one"), fresh_one, |s| scene.predict_all(s))
    });
    group.bench_function("predict_all", |b| {
        timed(b, &id("predict_all"), fresh_all, |s| scene.predict_all(s))
    });
    group.bench_function("predict_all_2threads", |b| {
        timed(b, &id("predict_all_2threads"), fresh_all, |s| {
            scene.predict_all_threads(s, 2)
        })
    });

    for n in [1, 10] {
        let detections = scene.scan(n);
        group.bench_with_input(BenchmarkId::new("scan", n), &detections, |b, d| {
            timed(b, &id(&format!("scan/{n}")), fresh_all, |s| {
                scene.scan_update(s, d)
            })
        });
    }

    let (mut map, mut scratch) = (Vec::new(), MapScratch::new());
    group.bench_function("fuse", |b| {
        timed(
            b,
            &id("fuse"),
            || (),
            |_| scene.fuse(&scene.beliefs, &mut scratch, &mut map),
        )
    });

    let mut occupancy = Vec::new();
    group.bench_function("occupancy_all", |b| {
        timed(
            b,
            &id("occupancy_all"),
            || (),
            |_| scene.occupancy_all(&scene.beliefs, &mut scratch, &mut occupancy),
        )
    });
    group.bench_function("fuse_and_occupancy", |b| {
        timed(
            b,
            &id("fuse_and_occupancy"),
            || (),
            |_| scene.fuse_and_occupancy(&scene.beliefs, &mut scratch, &mut map, &mut occupancy),
        )
    });
    drop(occupancy);

    #[cfg(feature = "node")]
    let mut msgs = scene::Messages::default();
    #[cfg(feature = "node")]
    {
        scene.fuse(&scene.beliefs, &mut scratch, &mut map);
        let fused = map.clone();
        group.bench_function("encode_map", |b| {
            timed(
                b,
                &id("encode_map"),
                || (),
                |_| scene.encode_map(&fused, &mut msgs),
            )
        });
        group.bench_function("encode_beliefs", |b| {
            timed(
                b,
                &id("encode_beliefs"),
                || (),
                |_| scene.encode_beliefs(&scene.beliefs, &mut scratch, &mut msgs),
            )
        });
    }

    group.bench_function("tick", |b| {
        timed(b, &id("tick"), fresh_all, |s| {
            scene.predict_all(s);
            scene.fuse(s, &mut scratch, &mut map);
            #[cfg(feature = "node")]
            scene.encode_map(&map, &mut msgs);
        })
    });
    group.bench_function("tick_2threads", |b| {
        timed(b, &id("tick_2threads"), fresh_all, |s| {
            scene.predict_all_threads(s, 2);
            scene.fuse(s, &mut scratch, &mut map);
            #[cfg(feature = "node")]
            scene.encode_map(&map, &mut msgs);
        })
    });
    group.finish();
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
            ("predict_all_2threads", "memcpy_all"),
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
        let filters: Vec<&String> = args
            .iter()
            .skip(1)
            .filter(|a| !a.starts_with('-'))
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

//! Times `planner::plan` at the paper's scale: a 60 x 40 m field of 1 m cells, the present map
//! and maps predicted for the horizons 0.5, 1, 1.5, 2 and 3 s, the default planner (8 m/s,
//! radius 1 m, risk_weight 100 s), on one thread with one reused workspace:
//! `cargo run --release --example planner_scale`.
//!
//! The maps are seeded and random-ish, shaped like the estimator's: eight obstacles, each a
//! Gaussian blob of unit mass (a belief) that drifts at up to 5 m/s (the paper's obstacle
//! speed) and spreads with the horizon as a prediction does, fused by eq. 3. Each of several
//! start/goal pairs across the field is planned repeatedly (50 times, or the first argument);
//! the table gives the mean time per plan and the states the search expanded. Times are the
//! thread's CPU time (`/proc/thread-self/schedstat`, wall time where that is missing) summed
//! over the repeats, so that waiting for a core on a loaded machine does not count.

use std::time::Instant;

use probmap::planner::{self, MapGeometry, MapSeries, PlannerConfig, Point, TimedMap, Workspace};
use probmap::Grid;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// Map_t of eight drifting, spreading unit-mass blobs, eq. 3 over the obstacles.
fn series(rng: &mut StdRng, horizons: &[f64]) -> MapSeries {
    let geometry = MapGeometry::from(&Grid::paper());
    let blobs: Vec<[f64; 4]> = (0..8)
        .map(|_| {
            let heading = rng.gen_range(0.0..std::f64::consts::TAU);
            let speed = rng.gen_range(0.0..5.0);
            [
                rng.gen_range(-25.0..25.0),
                rng.gen_range(-15.0..15.0),
                speed * heading.cos(),
                speed * heading.sin(),
            ]
        })
        .collect();
    let times = std::iter::once(0.0).chain(horizons.iter().copied());
    let maps = times
        .map(|t| {
            // From a sharp detection (sigma 0.5 m) to a spread of 2.5 m per second.
            let sigma2 = 0.25 + (2.5 * t) * (2.5 * t);
            let mut occupancy = Vec::with_capacity(geometry.nx * geometry.ny);
            for iy in 0..geometry.ny {
                for ix in 0..geometry.nx {
                    let x = geometry.origin_x + ix as f64 + 0.5;
                    let y = geometry.origin_y + iy as f64 + 0.5;
                    let free: f64 = blobs
                        .iter()
                        .map(|b| {
                            let d2 = (x - b[0] - b[2] * t).powi(2) + (y - b[1] - b[3] * t).powi(2);
                            let p = (-d2 / (2.0 * sigma2)).exp() / (std::f64::consts::TAU * sigma2);
                            1.0 - p.min(1.0)
                        })
                        .product();
                    occupancy.push((1.0 - free).clamp(0.0, 1.0));
                }
            }
            TimedMap { time: t, occupancy }
        })
        .collect();
    MapSeries { geometry, maps }
}

/// This thread's CPU time (s), or the wall time since `start` if the kernel does not say.
fn cpu_time(start: Instant) -> f64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
        .map_or_else(|| start.elapsed().as_secs_f64(), |ns| ns * 1e-9)
}

fn main() {
    let horizons = [0.5, 1.0, 1.5, 2.0, 3.0];
    let config = PlannerConfig::default();
    let mut work = Workspace::default();
    let mut rng = StdRng::seed_from_u64(2024);
    let pairs = [
        ((-29.0, -19.0), (29.0, 19.0)),
        ((-29.0, 0.0), (29.0, 0.0)),
        ((0.0, -19.5), (0.0, 19.5)),
        ((-20.0, 15.0), (25.0, -18.0)),
        ((-5.0, -5.0), (5.0, 5.0)),
    ];
    let repeats: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(50)
        .max(1);
    let epoch = Instant::now();
    println!("map  start -> goal               mean (ms)  expansions  collisions  time (s)");
    let (mut total, mut plans) = (0.0, 0);
    for map in 0..4 {
        let series = series(&mut rng, &horizons);
        for &((sx, sy), (gx, gy)) in &pairs {
            let (start, goal) = (Point::new(sx, sy), Point::new(gx, gy));
            let begin = cpu_time(epoch);
            let mut last = None;
            for _ in 0..repeats {
                last = Some(planner::plan(&series, start, goal, &config, &mut work));
            }
            let spent = cpu_time(epoch) - begin;
            let plan = last.expect("at least one repeat").expect("a plan");
            println!(
                "{map}    ({sx:>5}, {sy:>5}) -> ({gx:>5}, {gy:>5})  {:>9.3}  {:>10}  {:>10.4}  {:>8.3}",
                spent / repeats as f64 * 1e3,
                plan.expansions,
                plan.expected_collisions,
                plan.travel_time,
            );
            total += spent;
            plans += repeats;
        }
    }
    println!(
        "all {plans} plans: mean {:.3} ms of CPU time per plan",
        total / plans as f64 * 1e3
    );
}

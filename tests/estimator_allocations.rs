//! Test idea: in steady state (every belief's window has stopped changing) a tick of the
//! estimator allocates nothing of its own. A counting global allocator counts every allocation
//! of the process (this file holds one test, so nothing else runs beside it):
//! - `predict_to` one dt ahead allocates nothing, serially and split across a pool of two
//!   threads, once the estimator's per-worker motion workspaces have served the beliefs (the
//!   steps that made the state steady sized them);
//! - while the beliefs still spread (detected 2 s ago), a step of `predict_to` allocates at most
//!   two buffers per belief anew for the grown windows (its mass, its worker's workspace), and
//!   the support trimming that cuts them back nothing (it cuts in place); a cut that allocated
//!   would exceed that bound;
//! - a state restored by `clone_from` into an estimator that has predicted the same step from
//!   it before predicts that step again allocating nothing, while the beliefs still spread, and
//!   as a fresh clone does (the benchmarks' steady variants);
//! - `apply_scan_into` with a reused outcome, or its two halves `decide_scan_into` and
//!   `finish_scan` (as the node calls them), allocates exactly what the library calls
//!   it makes allocate (the cone's coverage, the likelihoods, the assignment, eq. 1 or eq. 4,
//!   negative information), each counted here on a copy of the state: any allocation the
//!   estimator adds of its own fails the test. Scans with 0, 1 and 3 detections along a
//!   simulated mission, matched and forced, after a first pass that sizes the buffers;
//! - the map pass with every obstacle's P_i(c) (`fused_map_and_occupancy`) allocates nothing
//!   once its buffers have grown, whichever ids are detected, serially and split across a pool
//!   of two threads (once each worker's buffers have grown);
//! - a forecast (the maps at T + h for horizons [0.5, 1, 1.5, 2, 3] s) allocates nothing once
//!   its first one has sized its copy of the beliefs, serially and split across the pool.

#[path = "support/counting.rs"]
mod counting;
mod support;

use counting::in_process;
use probmap::association::{associate, score, AssociationSpace};
use probmap::estimator::{EstimatorTuning, Forecast, Reason, ScanOutcome, Track};
use probmap::map::{Occupancies, Workspace};
use probmap::sensor::{
    coverage, measurement_update, negative_update, posterior_from_uniform, Detection,
};
use probmap::sim::{Sim, SimConfig};
use probmap::{Decision, Estimator, EstimatorConfig, Pose2, Scan};
use support::{detection, fresh_tracks};

/// Eight obstacles detected 30 s ago, by an estimator of `tuning`: every window is the field and
/// stays it.
fn steady_state(tuning: EstimatorTuning) -> Estimator {
    let est = detected_ago(30.0, tuning);
    let grid = est.grid();
    assert!(est
        .tracks()
        .iter()
        .all(|t| t.belief.window() == grid.full_window()));
    est
}

/// Eight obstacles detected `age` s ago (spread over the paper's field), predicted to `age` by
/// an estimator of `tuning`.
fn detected_ago(age: f64, tuning: EstimatorTuning) -> Estimator {
    let config = EstimatorConfig {
        tuning,
        ..EstimatorConfig::paper()
    };
    let detections: Vec<Detection> = (0..8)
        .map(|i| detection(-25.0 + 7.0 * i as f64, -15.0 + 4.0 * i as f64, i as f64))
        .collect();
    let tracks = fresh_tracks(&config.grid, &config.sensor, &detections);
    let mut est = Estimator::with_tracks(config, 0.0, tracks).unwrap();
    est.predict_to(age);
    est
}

/// What the library calls `apply_scan` makes for `scan` allocate, each counted on a copy of
/// the state: the cone's coverage, each detection's likelihood (twice: scored, then applied),
/// the assignment, eq. 1 (or eq. 4 for a new obstacle), and the negative information of every
/// obstacle not detected. `decided` is the scan's outcome, from a copy of the estimator.
fn library_allocations(est: &Estimator, scan: &Scan, decided: &[Decision]) -> usize {
    let (grid, sensor) = (est.grid(), &est.config().sensor);
    let threshold = est.config().association_space.threshold(grid);
    let (mut n, cone) = in_process(|| coverage(grid, &sensor.cone(scan.vehicle)));
    let mut rows = Vec::new();
    for d in &scan.detections {
        let (k, likelihood) = in_process(|| sensor.likelihood(grid, &cone, d).unwrap());
        n += 2 * k;
        rows.push(
            est.tracks()
                .iter()
                .map(|t| score(grid, AssociationSpace::Xyt, &likelihood, &t.belief))
                .collect::<Vec<_>>(),
        );
    }
    let undetected = est.config().obstacle_count - est.tracks().len();
    n += in_process(|| associate(&rows, threshold, undetected)).0;
    for (d, decision) in scan.detections.iter().zip(decided) {
        let likelihood = sensor.likelihood(grid, &cone, d).unwrap();
        let id = decision.obstacle.expect("applied");
        // A forced match whose belief missed the detection starts afresh (eq. 4).
        let reinitialised = matches!(decision.reason, Some(Reason::Reinitialised { .. }));
        n += match est.track(id) {
            Some(track) if !reinitialised => {
                let mut belief = track.belief.clone();
                in_process(|| measurement_update(&mut belief, &likelihood).unwrap()).0
            }
            _ => in_process(|| posterior_from_uniform(grid, &likelihood, 0.0)).0,
        };
    }
    for track in est.tracks() {
        if decided.iter().all(|d| d.obstacle != Some(track.id)) {
            let mut belief = track.belief.clone();
            let p_d = sensor.detection_probability;
            n += in_process(|| negative_update(&mut belief, &cone, p_d)).0;
        }
    }
    n
}

/// The phases of a steady tick, each counted on its own below: prediction, support trimming,
/// scans, the map pass and the forecast.
#[test]
fn a_steady_tick_allocates_nothing_of_its_own() {
    let steady = steady_state(EstimatorTuning::default());
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    // The pool's threads start (and allocate their own state) before anything is counted:
    // built just above, they may still be starting when the first step is measured.
    pool.broadcast(|_| ());
    // The steps that brought `steady` here sized its motion workspaces, one per worker, each
    // serving the same chunk of beliefs in the serial and the split path; a clone has them too.
    let mut sim = Sim::new(SimConfig::paper(3));
    let vehicles: Vec<Pose2> = (0..30).map(|_| sim.step().scan.vehicle).collect();
    for threshold in [usize::MAX, 0] {
        let tuning = EstimatorTuning {
            parallel_min_cells: threshold,
            ..EstimatorTuning::default()
        };
        let mut est = steady_state(tuning);
        predictions_allocate_nothing(&mut est, &pool, threshold);
        trimming_allocates_at_most_the_growth(&est, &pool, threshold);
        restored_state_predicts_again_allocating_nothing(&est, &pool, threshold);
        scans_allocate_only_what_the_library_does(&mut est, &pool, &vehicles, threshold);
    }
    map_pass_allocates_nothing(&steady, &pool);
    forecast_allocates_nothing(&steady, &pool);
}

/// Four steady steps of `est` allocate nothing.
fn predictions_allocate_nothing(est: &mut Estimator, pool: &rayon::ThreadPool, threshold: usize) {
    let dt = est.config().dt;
    for _ in 0..4 {
        let t = est.time() + dt;
        let (n, ()) = pool.install(|| in_process(|| est.predict_to(t)));
        assert_eq!(
            n, 0,
            "predict_to allocated (parallel_min_cells {threshold})"
        );
    }
}

/// Beliefs still spreading: each step grows every window by its margin and trims it back to its
/// support. The cut is made in place: it allocates nothing, only the growth may need a belief's
/// buffer or its worker's workspace anew.
fn trimming_allocates_at_most_the_growth(
    est: &Estimator,
    pool: &rayon::ThreadPool,
    threshold: usize,
) {
    let dt = est.config().dt;
    let mut young = detected_ago(2.0, est.tuning());
    let trimmed = |e: &Estimator| -> Vec<f64> {
        let ids = e.tracks().iter().map(|t| t.id);
        ids.map(|id| e.trimmed_mass(id).expect("in D")).collect()
    };
    for step in 0..6 {
        let t = young.time() + dt;
        let before = trimmed(&young);
        let (n, ()) = pool.install(|| in_process(|| young.predict_to(t)));
        let cut = before
            .iter()
            .zip(trimmed(&young))
            .filter(|(b, a)| a > b)
            .count();
        assert!(cut > 0, "step {step}: no support was trimmed");
        assert!(
            n <= 2 * young.tracks().len(),
            "step {step} (parallel_min_cells {threshold}): {n} allocations for {} beliefs, \
             {cut} of them cut",
            young.tracks().len()
        );
    }
}

/// A state restored by `clone_from` into an estimator that has predicted the same step from it
/// before (the benchmarks' steady variants): the step again allocates nothing, though every
/// belief still spreads (detected 2 s ago, each window grown by the step), nor does the
/// restoring, and the beliefs and counts are what a fresh clone's step gives. A fresh clone's
/// step allocates (its buffers hold their windows only), so the count tells the two apart.
fn restored_state_predicts_again_allocating_nothing(
    est: &Estimator,
    pool: &rayon::ThreadPool,
    threshold: usize,
) {
    let young = detected_ago(2.0, est.tuning());
    let t = young.time() + young.config().dt;
    let mut fresh = young.clone();
    let (n, ()) = pool.install(|| in_process(|| fresh.predict_to(t)));
    assert!(n > 0, "a fresh clone's growing step allocated nothing");
    let mut warm = young.clone();
    pool.install(|| warm.predict_to(t));
    for round in 0..3 {
        let (restoring, ()) = in_process(|| warm.clone_from(&young));
        let (n, ()) = pool.install(|| in_process(|| warm.predict_to(t)));
        assert_eq!(
            (restoring, n),
            (0, 0),
            "round {round} (parallel_min_cells {threshold}): allocations restoring, predicting"
        );
        assert_eq!(warm.tracks(), fresh.tracks(), "round {round}");
        assert_eq!(warm.stats(), fresh.stats(), "round {round}");
    }
}

/// Scans along the simulated vehicle's mission: empty, one detection half way along the cone's
/// axis, three along it (at 0.3, 0.5 and 0.7 of the range). The first pass sizes the buffers
/// (decisions, score rows); in the second the estimator allocates only what the library calls
/// it makes allocate (`library_allocations`).
fn scans_allocate_only_what_the_library_does(
    est: &mut Estimator,
    pool: &rayon::ThreadPool,
    vehicles: &[Pose2],
    threshold: usize,
) {
    let mut outcome = ScanOutcome::default();
    let (mut seen, mut several) = (0, 0);
    for (i, &vehicle) in vehicles.iter().chain(vehicles).enumerate() {
        let steady = i >= vehicles.len();
        let along: &[f64] = match i % 3 {
            0 => &[],
            1 => &[0.5],
            _ => &[0.3, 0.5, 0.7],
        };
        let range = est.config().sensor.range;
        let detections: Vec<Detection> = along
            .iter()
            .map(|f| Detection {
                x: vehicle.x + f * range * vehicle.yaw.cos(),
                y: vehicle.y + f * range * vehicle.yaw.sin(),
                yaw: vehicle.yaw,
            })
            .collect();
        if detections.iter().any(|d| !est.grid().contains(d.x, d.y)) {
            continue;
        }
        let scan = Scan {
            stamp: est.time(),
            vehicle,
            detections,
        };
        let decided = est.clone().apply_scan(&scan).unwrap();
        let expected = library_allocations(est, &scan, &decided);
        // Every other scan in its two halves, as the node applies it (decisions, then negative
        // information and bookkeeping): the two together allocate what the whole does.
        let (n, ()) = if i % 2 == 0 {
            pool.install(|| in_process(|| est.apply_scan_into(&scan, &mut outcome).unwrap()))
        } else {
            let (decided, ()) =
                pool.install(|| in_process(|| est.decide_scan_into(&scan, &mut outcome).unwrap()));
            let (finished, ()) = pool.install(|| in_process(|| est.finish_scan(&mut outcome)));
            (decided + finished, ())
        };
        assert!(
            n == expected || !steady,
            "scan {i} ({} detections, parallel_min_cells {}): the estimator \
             allocated {} of its own",
            scan.detections.len(),
            threshold,
            n as i64 - expected as i64
        );
        assert_eq!(format!("{:?}", outcome.decisions), format!("{decided:?}"));
        if steady {
            seen += scan.detections.len();
            several += usize::from(scan.detections.len() > 1);
        }
    }
    assert!(
        seen >= 5 && several >= 2,
        "{seen} detections, {several} in threes"
    );
}

/// The map pass with every obstacle's P_i(c), as the node asks for it, with ids that are not
/// 1..n (2, 5 and 7 detected): nothing once its buffers have grown. Serial first, as at the
/// paper's scale; then split across the cores (by default from a million cells of the detected
/// obstacles' fields; `parallel_min_cells` 0 forces it), on the pool of two threads: nothing
/// either, once the first call has sized every worker's buffers.
fn map_pass_allocates_nothing(steady: &Estimator, pool: &rayon::ThreadPool) {
    let some: Vec<Track> = steady
        .tracks()
        .iter()
        .filter(|t| [2, 5, 7].contains(&t.id))
        .cloned()
        .collect();
    let est = Estimator::with_tracks(steady.config().clone(), steady.time(), some).unwrap();
    let (mut work, mut map, mut occupancy) = (Workspace::new(), Vec::new(), Occupancies::new());
    est.fused_map_and_occupancy(&mut work, &mut map, &mut occupancy);
    let (n, ()) = in_process(|| est.fused_map_and_occupancy(&mut work, &mut map, &mut occupancy));
    assert_eq!(n, 0, "fused_map_and_occupancy allocated");
    let config = EstimatorConfig {
        tuning: EstimatorTuning {
            parallel_min_cells: 0,
            ..EstimatorTuning::default()
        },
        ..est.config().clone()
    };
    let split = Estimator::with_tracks(config, est.time(), est.tracks().to_vec()).unwrap();
    pool.install(|| split.fused_map_and_occupancy(&mut work, &mut map, &mut occupancy));
    for call in 0..3 {
        let (n, ()) = pool.install(|| {
            in_process(|| split.fused_map_and_occupancy(&mut work, &mut map, &mut occupancy))
        });
        assert_eq!(
            n, 0,
            "call {call}: fused_map_and_occupancy split across the cores allocated"
        );
    }
}

/// The forecast: its first call clones the estimator into its copy and sizes the maps and the
/// stops; from then on the beliefs are copied into the copy's buffers, predicted by the copy's
/// own per-worker workspaces and fused in its workspace.
fn forecast_allocates_nothing(steady: &Estimator, pool: &rayon::ThreadPool) {
    let dt = steady.config().dt;
    for threshold in [usize::MAX, 0] {
        let config = EstimatorConfig {
            tuning: EstimatorTuning {
                parallel_min_cells: threshold,
                ..EstimatorTuning::default()
            },
            ..steady.config().clone()
        };
        let tracks = steady.tracks().to_vec();
        let mut est = Estimator::with_tracks(config, steady.time(), tracks).unwrap();
        let mut forecast = Forecast::new(&[0.5, 1.0, 1.5, 2.0, 3.0]).unwrap();
        pool.install(|| est.forecast(&mut forecast));
        for call in 0..3 {
            est.predict_to(est.time() + dt);
            let (n, ()) = pool.install(|| in_process(|| est.forecast(&mut forecast)));
            assert_eq!(
                n, 0,
                "call {call}: the forecast allocated (parallel_min_cells {threshold})"
            );
        }
    }
}

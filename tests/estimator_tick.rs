//! Test idea: the estimator's tick made fast and bounded must compute what the plain tick does.
//! - Bit for bit: a seeded RoboFlag run (false alarms included, so that new, matched and forced
//!   decisions, negative information and several detections per scan all occur) gives the same
//!   decisions, beliefs and counters, to the last bit, whether every phase is split across two
//!   threads (a pool of two, whatever the machine) or run serially.
//! - Support trimming accounts for every bit it drops: one prediction step of the estimator is
//!   the motion model's step (taken here on a copy) with edge lines removed; the mass of the
//!   copy outside the trimmed window is the mass the counters report, kept + dropped is the
//!   copy's total to rounding, the kept cells are the copy's divided by the kept mass, and no
//!   step drops more than the epsilon. Run with the default epsilon (1e-12, which mostly drops
//!   lines that hold exactly nothing) and a coarse one (1e-7) that drops real mass.
//! - A stamp absurdly far ahead (a year, 1e300 s) does not hang: the jump takes at most twice
//!   the horizon's steps of one belief (computing the long-run belief), every belief becomes the long-run belief, the clock is the
//!   stamp, and the beliefs still hold mass 1.
//! - The long-run belief is what prediction converges to: it is a fixed point of a step, and
//!   a point mass in a corner, heading out of the field, predicted for the default horizon
//!   (60 s), is within 2e-4 of it in total variation (measured 6.7e-5); after 10 s it is not
//!   (0.45).

mod support;

use probmap::estimator::{EstimatorTuning, Track};
use probmap::motion::Workspace;
use probmap::sim::{Sim, SimConfig};
use probmap::sum::compensated_sum;
use probmap::{Belief, Cell, Detection, Estimator, EstimatorConfig, Pose2, Scan, Window};
use support::fingerprint;

/// The paper's configuration with its tuning changed by `change`.
fn tuned(change: impl FnOnce(&mut EstimatorTuning)) -> EstimatorConfig {
    let mut config = EstimatorConfig::paper();
    change(&mut config.tuning);
    config
}

#[test]
fn parallel_ticks_are_bit_for_bit_the_serial_ones() {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("a pool of two threads");
    let config = SimConfig {
        false_alarm_rate: 0.5,
        ..SimConfig::paper(11)
    };
    let mut sim = Sim::new(config);
    let mut serial = Estimator::new(tuned(|t| t.parallel_min_cells = usize::MAX), 0.0).unwrap();
    let mut parallel = Estimator::new(tuned(|t| t.parallel_min_cells = 0), 0.0).unwrap();
    let (mut several, mut negative) = (0, 0);
    for step in 0..60 {
        let scan = sim.step().scan;
        several += usize::from(scan.detections.len() > 1);
        let a = serial.apply_scan(&scan).expect("a valid scan");
        let b = pool.install(|| parallel.apply_scan(&scan).expect("a valid scan"));
        // Debug prints every f64 as its shortest round trip: equal text, equal bits (NaN too).
        assert_eq!(
            format!("{a:?}"),
            format!("{b:?}"),
            "decisions of scan {step}"
        );
        assert!(
            fingerprint(serial.tracks()) == fingerprint(parallel.tracks()),
            "beliefs after scan {step}"
        );
        negative += serial.tracks().len().saturating_sub(a.len());
        // A timer tick between scans, as the node runs.
        let tick = scan.stamp + 0.25;
        serial.predict_to(tick);
        pool.install(|| parallel.predict_to(tick));
        assert!(
            fingerprint(serial.tracks()) == fingerprint(parallel.tracks()),
            "beliefs after tick {step}"
        );
    }
    let (s, p) = (serial.stats(), parallel.stats());
    assert_eq!(format!("{s:?}"), format!("{p:?}"));
    assert_eq!(s.trimmed_mass.to_bits(), p.trimmed_mass.to_bits());
    // The run exercised what it claims to.
    assert!(
        s.detections_applied >= 20 && several >= 3 && negative > 0,
        "{s:?}"
    );
    assert!(s.support_trims > 0, "{s:?}");
}

/// A fresh obstacle at (x, y) heading `yaw`, as the estimator starts one (eq. 4).
fn fresh(est: &mut Estimator, stamp: f64, x: f64, y: f64, yaw: f64) {
    let d = Detection { x, y, yaw };
    // From 5 m behind the detection, looking at it.
    let vehicle = Pose2::new(x - 5.0 * yaw.cos(), y - 5.0 * yaw.sin(), yaw);
    let decisions = est
        .apply_scan(&Scan {
            stamp,
            vehicle,
            detections: vec![d],
        })
        .expect("a valid scan");
    assert!(decisions[0].obstacle.is_some(), "{:?}", decisions[0]);
}

/// Steps `est` (built with `support_epsilon` = `epsilon`) 40 times by dt and checks every step's
/// trimming against the motion model's untrimmed step of a copy. Returns the mass dropped in
/// all.
fn check_trimming(est: &mut Estimator, epsilon: f64) -> f64 {
    assert_eq!(est.tuning().support_epsilon, epsilon);
    let grid = est.grid().clone();
    let dt = est.config().dt;
    let ids: Vec<usize> = est.tracks().iter().map(|t| t.id).collect();
    let mut dropped_in_all = 0.0;
    let mut trimmed_steps = 0;
    for _ in 0..40 {
        let before = est.stats();
        let per_track: Vec<f64> = ids
            .iter()
            .map(|&id| est.trimmed_mass(id).unwrap())
            .collect();
        let untrimmed: Vec<Belief> = est
            .tracks()
            .iter()
            .map(|t| {
                let mut b = t.belief.clone();
                est.motion()
                    .predict(&grid, &mut b, dt, &mut Workspace::new());
                b
            })
            .collect();
        est.predict_to(est.time() + dt);
        let after = est.stats();
        let mut dropped_step = 0.0;
        for ((track, copy), (&id, &was)) in est
            .tracks()
            .iter()
            .zip(&untrimmed)
            .zip(ids.iter().zip(&per_track))
        {
            let (kept_window, full) = (track.belief.window(), copy.window());
            assert_eq!(kept_window.union(&full), full, "the window only shrinks");
            let (inside, outside) = split_mass(copy, kept_window, grid.heading_bins);
            // The counter's increase, to the rounding of the sum it is added to.
            let counted = est.trimmed_mass(id).unwrap() - was;
            assert!(
                (counted - outside).abs() <= 1e-12 * outside + 4.0 * f64::EPSILON * was,
                "obstacle {id}: counted {counted:e}, outside {outside:e}"
            );
            assert!(outside <= epsilon, "obstacle {id} dropped {outside:e}");
            // Kept + dropped is all of it, to rounding.
            assert!(
                (inside + counted - copy.total()).abs() < 1e-14,
                "obstacle {id}: {inside} + {counted:e} vs {}",
                copy.total()
            );
            assert!((track.belief.total() - 1.0).abs() < 1e-12);
            if kept_window != full {
                trimmed_steps += 1;
                assert_kept_cells_are_the_copys(&track.belief, copy, inside);
            }
            dropped_step += counted;
        }
        assert!(
            (after.trimmed_mass - before.trimmed_mass - dropped_step).abs() <= 1e-12 * epsilon,
            "the total counter is the sum of the obstacles'"
        );
        dropped_in_all += dropped_step;
    }
    assert!(
        trimmed_steps > 0,
        "trimming never happened: the test would prove nothing"
    );
    dropped_in_all
}

/// The mass of `copy` inside and outside `kept`, cell by cell (compensated sums: a plain one
/// over 10^5 cells is off by more than the mass dropped).
fn split_mass(copy: &Belief, kept: Window, bins: usize) -> (f64, f64) {
    let full = copy.window();
    let (mut inside, mut outside) = (Vec::new(), Vec::new());
    for k in 0..bins {
        for iy in full.y0..full.y1() {
            for ix in full.x0..full.x1() {
                let m = copy.get(k, Cell::new(ix, iy));
                if kept.contains(Cell::new(ix, iy)) {
                    inside.push(m);
                } else {
                    outside.push(m);
                }
            }
        }
    }
    (compensated_sum(&inside), compensated_sum(&outside))
}

/// The kept cells of `kept` are those of the untrimmed `copy`, renormalised by the mass `inside`.
fn assert_kept_cells_are_the_copys(kept: &Belief, copy: &Belief, inside: f64) {
    let w = kept.window();
    for k in 0..kept.heading_bins() {
        for iy in w.y0..w.y1() {
            for ix in w.x0..w.x1() {
                let cell = Cell::new(ix, iy);
                let (got, want) = (kept.get(k, cell), copy.get(k, cell) / inside);
                assert!((got - want).abs() <= 1e-14 * want.max(1e-300));
            }
        }
    }
}

/// Two obstacles just detected, by an estimator trimming at `epsilon`.
fn two_fresh_obstacles(epsilon: f64) -> Estimator {
    let config = tuned(|t| t.support_epsilon = epsilon);
    let mut est = Estimator::new(config, 0.0).unwrap();
    fresh(&mut est, 0.0, -15.0, 0.0, 0.0);
    fresh(&mut est, 0.0, 20.0, 12.0, 2.5);
    assert_eq!(est.tracks().len(), 2);
    est
}

#[test]
fn support_trimming_accounts_for_every_bit_it_drops() {
    let mut est = two_fresh_obstacles(1e-12);
    let dropped = check_trimming(&mut est, 1e-12);
    assert!(dropped <= 80.0 * 1e-12);
    let mut coarse = two_fresh_obstacles(1e-7);
    let dropped = check_trimming(&mut coarse, 1e-7);
    assert!(
        dropped > 1e-9,
        "a coarse epsilon drops real mass: {dropped:e}"
    );
    assert!((coarse.stats().trimmed_mass - dropped).abs() < 1e-20);
}

#[test]
fn a_stamp_far_ahead_is_the_long_run_belief_in_bounded_work() {
    let mut est = two_fresh_obstacles(EstimatorTuning::default().support_epsilon);
    let horizon = est.tuning().max_prediction_horizon;
    let dt = est.config().dt;
    // Within the horizon: predicted step by step.
    let before = est.stats().prediction_steps;
    est.predict_to(horizon);
    assert_eq!(
        est.stats().prediction_steps - before,
        2 * (horizon / dt) as u64
    );
    assert_eq!(est.stats().long_run_jumps, 0);

    // A scan stamped a year later, from the corner looking out of the field (its cone misses
    // the field, so no negative information touches the beliefs).
    let year = horizon + 365.0 * 24.0 * 3600.0;
    let before = est.stats().prediction_steps;
    let decisions = est
        .apply_scan(&Scan {
            stamp: year,
            vehicle: Pose2::new(-30.0, -20.0, 1.25 * std::f64::consts::PI),
            detections: vec![],
        })
        .expect("a valid scan");
    assert!(decisions.is_empty());
    let steps = est.stats().prediction_steps - before;
    assert!(
        steps >= 1 && steps <= (2.0 * horizon / dt).ceil() as u64,
        "{steps} steps for a year"
    );
    assert_eq!((est.time(), est.stats().long_run_jumps), (year, 1));
    // Both beliefs are the long-run one.
    let long_run = est.long_run_belief().clone();
    for track in est.tracks() {
        assert_eq!(track.belief.window(), est.grid().full_window());
        assert_eq!(track.belief.time, year);
        assert!((track.belief.total() - 1.0).abs() < 1e-12);
        assert_eq!(track.belief.mass(), long_run.mass());
    }

    // predict_to as far as f64 goes: the long-run belief again, now at no cost.
    let before = est.stats().prediction_steps;
    est.predict_to(1e300);
    assert_eq!(est.stats().prediction_steps, before);
    assert_eq!((est.time(), est.stats().long_run_jumps), (1e300, 2));
    for track in est.tracks() {
        assert_eq!(track.belief.mass(), long_run.mass());
    }
    // And with D empty a far jump only moves the clock.
    let mut empty = Estimator::new(EstimatorConfig::paper(), 0.0).unwrap();
    empty.predict_to(1e9);
    assert_eq!(empty.time(), 1e9);
    assert_eq!(empty.stats().prediction_steps, 0);
}

#[test]
fn the_long_run_belief_is_what_prediction_converges_to() {
    let config = EstimatorConfig::paper();
    let grid = config.grid.clone();
    let mut est = Estimator::new(config, 0.0).unwrap();
    let long_run = est.long_run_belief().clone();
    assert_eq!(long_run.window(), grid.full_window());
    assert!((long_run.total() - 1.0).abs() < 1e-12);
    let tv = |a: &Belief, b: &Belief| {
        let mut sum = 0.0;
        for k in 0..grid.heading_bins {
            for iy in 0..grid.ny {
                for ix in 0..grid.nx {
                    sum += (a.get(k, Cell::new(ix, iy)) - b.get(k, Cell::new(ix, iy))).abs();
                }
            }
        }
        0.5 * sum
    };
    // A fixed point of one step.
    let mut stepped = long_run.clone();
    est.motion()
        .predict(&grid, &mut stepped, 0.5, &mut Workspace::new());
    assert!(tv(&stepped, &long_run) < 1e-11);
    // A point mass in the corner cell, heading out of the field (225 deg), predicted for the
    // horizon in whole steps.
    let bins = grid.heading_bins;
    let corner = Track {
        id: 1,
        belief: Belief::from_mass(
            Window {
                x0: 0,
                y0: 0,
                nx: 1,
                ny: 1,
            },
            bins,
            (0..bins)
                .map(|k| if k == 5 * bins / 8 { 1.0 } else { 0.0 })
                .collect(),
            0.0,
        )
        .unwrap(),
        confirmed: true,
    };
    let mut est = Estimator::with_tracks(EstimatorConfig::paper(), 0.0, vec![corner]).unwrap();
    // Far from it after 10 s: it is the horizon that brings it there.
    est.predict_to(10.0);
    let distance = tv(&est.tracks()[0].belief, &long_run);
    assert!(distance > 0.1, "TV after 10 s: {distance}");
    let horizon = est.tuning().max_prediction_horizon;
    est.predict_to(horizon);
    assert_eq!(est.stats().long_run_jumps, 0);
    let distance = tv(&est.tracks()[0].belief, &long_run);
    assert!(distance < 2e-4, "TV after the horizon: {distance:e}");
}

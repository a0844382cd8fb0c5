//! Test idea: run the estimator on the seeded RoboFlag world of `probmap::sim` (paper section
//! 5.1: dt 0.5 s, lambda 1.6 /s, 60 x 40 m, v_m 5 m/s, 8 obstacles; our sensor: range 10 m,
//! 60 deg aperture, sigma_xy 0.5 m, sigma_theta 0.2 rad, P_d 0.9; the vehicle at 8 m/s between
//! (-25, 0) and (25, 0)), where the truth behind every detection is known, and check two things.
//!
//! 1. One detection per scan: the joint assignment `associate` must decide exactly as the paper's
//!    Algorithm 1 (`algorithm1`) on the same scores, on every scan of a 500-scan run, and the
//!    estimator's decision must be that choice.
//! 2. The association agrees with the truth on a 120 s run, in two senses. The matched/new
//!    decision agrees when a first sighting is `new` (or `tentative`) and a detection of an
//!    obstacle seen before is `matched` or `forced`, to any track. The identity agrees, precisely: over the
//!    detections of true obstacles that the estimator applied (rejected detections, i.e. noisy
//!    positions outside the field, are not decisions and are left out; the paper's run has no
//!    false alarms), a detection of a true obstacle seen before agrees when it is `matched` or
//!    `forced` to the track that obstacle's previous applied detection was assigned to; a first
//!    sighting agrees when it is `new` (or `tentative`). After each detection the obstacle's
//!    track becomes the one this detection was assigned to, right or wrong, so one mistake
//!    costs one disagreement, not every later detection.
//!
//! Measured on this code (share of agreeing detections, 120 s, 240 scans), per seed: see
//! `MEASURED` below for the figures and `MARGIN` for what the test allows.

mod support;

use probmap::association::{algorithm1, associate, Choice};
use std::f64::consts::FRAC_PI_2;

use probmap::sensor::SensorParams;
use probmap::sim::{Sim, SimConfig};
use probmap::{DecisionKind, Estimator, EstimatorConfig, Scan};
use support::paper_estimator;

#[test]
fn with_one_detection_per_scan_the_joint_assignment_is_algorithm_1() {
    // A wider sensor than the paper's (20 m, 90 deg) sees about three obstacles a scan; each
    // detection of a sim scan is fed as a scan of its own at the scan's stamp (the paper's
    // Algorithm 1 takes detections one at a time too), until 500 such scans have been decided.
    // Negative information is off: a sub-scan must not count as "not seen" an obstacle that a
    // sibling sub-scan of the same instant did see.
    let sensor = SensorParams {
        range: 20.0,
        angle: FRAC_PI_2,
        ..SensorParams::default()
    };
    let mut sim = Sim::new(SimConfig {
        sensor: sensor.clone(),
        ..SimConfig::paper(500)
    });
    let config = EstimatorConfig {
        sensor,
        negative_information: false,
        ..EstimatorConfig::paper()
    };
    let mut est = Estimator::new(config, 0.0).expect("a valid config");
    let l = est.config().obstacle_count;
    let (mut single, mut kinds) = (0, [0usize; 3]);
    'run: loop {
        let s = sim.step();
        for &detection in &s.scan.detections {
            if single == 500 {
                break 'run;
            }
            let scan = Scan {
                stamp: s.scan.stamp,
                vehicle: s.scan.vehicle,
                detections: vec![detection],
            };
            let before = est.tracks().len();
            let d = est
                .apply_scan(&scan)
                .expect("sim scans are valid")
                .remove(0);
            if d.kind == DecisionKind::Rejected {
                continue;
            }
            single += 1;
            let scores: Vec<f64> = d.scores.iter().map(|(_, p)| *p).collect();
            let undetected = l - d.detected_before;
            assert_eq!(d.detected_before, before);
            let paper = algorithm1(&scores, d.threshold, undetected);
            let joint = associate(std::slice::from_ref(&scores), d.threshold, undetected);
            assert_eq!(joint, vec![paper], "scores {scores:?}");
            // The estimator's decision is that choice, on the obstacle of that column.
            let ids: Vec<usize> = d.scores.iter().map(|(i, _)| *i).collect();
            match paper {
                Choice::Matched(j) => {
                    assert_eq!((d.kind, d.obstacle), (DecisionKind::Matched, Some(ids[j])));
                    kinds[0] += 1;
                }
                Choice::Forced(j) => {
                    assert_eq!((d.kind, d.obstacle), (DecisionKind::Forced, Some(ids[j])));
                    kinds[1] += 1;
                }
                Choice::New => {
                    assert_eq!(d.kind, DecisionKind::New);
                    kinds[2] += 1;
                }
                Choice::Unassigned => panic!("one detection always has an obstacle"),
            }
        }
    }
    println!(
        "500 single-detection scans in {:.0} s: matched {}, forced {}, new {}",
        sim.time(),
        kinds[0],
        kinds[1],
        kinds[2]
    );
    // The run exercises every branch that exists with l = 8.
    assert!(kinds[0] > 100 && kinds[2] > 0 && kinds[1] > 0, "{kinds:?}");
}

/// Agreement counts of one run, split by how long the obstacle had gone unseen.
#[derive(Debug, Default)]
struct Agreement {
    /// (agreeing, all) first sightings.
    first: (usize, usize),
    /// (agreeing, all) detections of an obstacle last detected at most 1 s (two scans) before.
    soon: (usize, usize),
    /// (agreeing, all) detections of an obstacle unseen for longer.
    later: (usize, usize),
    /// Detections of true obstacles the estimator rejected (noise put them outside the field).
    rejected: usize,
    /// Detections whose matched-or-new decision alone agrees with the truth: `new`/`tentative`
    /// for a first sighting, `matched`/`forced` (to any track) for an obstacle seen before.
    matched_or_new: usize,
}

impl Agreement {
    fn decided(&self) -> usize {
        self.first.1 + self.soon.1 + self.later.1
    }

    fn matched_or_new_share(&self) -> f64 {
        self.matched_or_new as f64 / self.decided() as f64
    }

    fn share(&self) -> f64 {
        (self.first.0 + self.soon.0 + self.later.0) as f64 / self.decided() as f64
    }
}

/// A 120 s RoboFlag run with the paper's parameters, scored as the module docs define.
fn roboflag_run(seed: u64) -> Agreement {
    let mut sim = Sim::new(SimConfig::paper(seed));
    let mut est = paper_estimator();
    let l = est.config().obstacle_count;
    // The track each true obstacle's last applied detection went to, and when (index = true id).
    let mut last: Vec<Option<(usize, f64)>> = vec![None; l + 1];
    let mut score = Agreement::default();
    while sim.time() < 120.0 - 1e-9 {
        let s = sim.step();
        let decisions = est.apply_scan(&s.scan).expect("sim scans are valid");
        for (d, truth) in decisions.iter().zip(&s.truth) {
            let Some(id) = *truth else { continue };
            if d.kind == DecisionKind::Rejected {
                score.rejected += 1;
                continue;
            }
            let (class, agrees) = match last[id] {
                None => (
                    &mut score.first,
                    matches!(d.kind, DecisionKind::New | DecisionKind::Tentative),
                ),
                Some((track, when)) => (
                    if s.scan.stamp - when <= 1.0 + 1e-9 {
                        &mut score.soon
                    } else {
                        &mut score.later
                    },
                    matches!(d.kind, DecisionKind::Matched | DecisionKind::Forced)
                        && d.obstacle == Some(track),
                ),
            };
            class.0 += usize::from(agrees);
            class.1 += 1;
            let seen_before = last[id].is_some();
            let decided_matched = matches!(d.kind, DecisionKind::Matched | DecisionKind::Forced);
            score.matched_or_new += usize::from(seen_before == decided_matched);
            last[id] = d.obstacle.map(|track| (track, s.scan.stamp));
        }
    }
    score
}

/// The seeds run, and the agreement measured on each when the test was written (overall share,
/// and the share of re-detections within 1 s), with motion, sensor and association as merged on
/// main. Measured over seeds 1-8, overall: 0.563, 0.532, 0.562, 0.560, 0.525, 0.546, 0.479,
/// 0.508 (mean 0.534); re-detections within 1 s: 55/55, 37/41, 49/53, 51/57, 42/44, 42/45,
/// 26/28, 47/50 (0.90-1.00); first sightings `new`: 3, 4, 4, 4, 5, 4, 5, 5 of 8; detections
/// after a longer gap: 11/66 to 20/69 (17-29 %).
/// An obstacle re-seen within a scan or two is kept almost always; one unseen for longer than
/// a few seconds has spread over much of the field (lambda = 1.6 /s retargets it every 0.6 s),
/// several lost obstacles then score above the threshold near the vehicle's path (so a first
/// sighting there is often matched to one of them), and indistinguishable obstacles are told
/// apart at little better than chance: the paper's algorithm, not a defect of the code.
/// The matched-or-new decision alone (the paper's question: "is it a new one or a previously
/// detected one?") agrees with the truth far more often: 0.926, 0.928, 0.954 on seeds 1-3.
const MEASURED: [(u64, f64, f64, f64); 3] = [
    (1, 0.926, 0.563, 1.0),
    (2, 0.928, 0.532, 0.902),
    (3, 0.954, 0.562, 0.925),
];

/// How far below the measured figure a share may fall: 0.04 for the matched-or-new decision
/// (about 5 of 120 decisions), 0.05 for the identity (about 6 of 120 decisions;
/// a changed decision shifts later ones too, and the grid models may still be tuned), 0.08 for
/// re-detections within 1 s (about 4 of 50).
const MARGIN: (f64, f64, f64) = (0.04, 0.05, 0.08);

#[test]
fn seeded_120_s_roboflag_run_agrees_with_the_truth() {
    // The seeds are independent runs: one thread each.
    let runs: Vec<Agreement> = std::thread::scope(|scope| {
        let handles: Vec<_> = MEASURED
            .iter()
            .map(|&(seed, _, _, _)| scope.spawn(move || roboflag_run(seed)))
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for ((seed, matched_or_new, overall, soon), a) in MEASURED.into_iter().zip(runs) {
        let soon_share = a.soon.0 as f64 / a.soon.1 as f64;
        println!(
            "seed {seed}: matched/new decision agrees for {:.3}; the identity too for {:.3} of {} \
             detections (measured {overall:.3}); first sightings {}/{}, re-seen within 1 s {}/{} \
             ({soon_share:.3}), later {}/{}; {} rejected",
            a.matched_or_new_share(),
            a.share(),
            a.decided(),
            a.first.0,
            a.first.1,
            a.soon.0,
            a.soon.1,
            a.later.0,
            a.later.1,
            a.rejected
        );
        assert!(
            a.decided() > 50 && a.soon.1 > 20,
            "too few detections to judge: {a:?}"
        );
        assert!(
            a.matched_or_new_share() >= matched_or_new - MARGIN.0,
            "seed {seed}: matched/new agreement {:.3} fell below {matched_or_new} - {}",
            a.matched_or_new_share(),
            MARGIN.0
        );
        assert!(
            a.share() >= overall - MARGIN.1,
            "seed {seed}: agreement {:.3} fell below {overall} - {}",
            a.share(),
            MARGIN.1
        );
        assert!(
            soon_share >= soon - MARGIN.2,
            "seed {seed}: re-detections within 1 s agree {soon_share:.3}, below {soon} - {}",
            MARGIN.2
        );
    }
}

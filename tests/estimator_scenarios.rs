//! Test idea: drive the whole estimator (prediction, association, measurement and negative
//! updates, the map) through scripted scans with exact detections on the paper's field, and check
//! what the paper and docs/MODEL.md say must hold: every belief keeps mass 1, the Figure 3 situations
//! are decided as the paper decides them, one scan's detections go to different obstacles, bad
//! input is refused without touching the state, the map of an empty world is
//! 1 - (1 - cell_area/|R|)^l, and every published P(error) is eq. 10 or 11 of its own scores.
//!
//! The sensor is `SensorParams::default()` (range 10 m, 60 deg aperture, sigma_xy 0.5 m,
//! sigma_theta 0.2 rad, P_d 0.9); the motion is the paper's (v_m 5 m/s, lambda 1.6 /s, dt 0.5 s).

mod support;

use std::f64::consts::{FRAC_PI_2, PI};

use probmap::estimator::Reason;
use probmap::map::Workspace;
use probmap::sim::{Sim, SimConfig};
use probmap::{Decision, DecisionKind, Detection, Estimator, EstimatorConfig, Scan, ScanError};
use support::{behind, detection, fingerprint, paper_estimator, scan, sighting};

/// Applies a scan that must be accepted.
fn apply(est: &mut Estimator, s: &Scan) -> Vec<Decision> {
    est.apply_scan(s).expect("the scan should be applied")
}

fn p_of(decision: &Decision, id: usize) -> f64 {
    decision
        .scores
        .iter()
        .find(|(i, _)| *i == id)
        .map(|(_, p)| *p)
        .unwrap_or_else(|| panic!("no score for obstacle {id} in {decision:?}"))
}

#[test]
fn mass_stays_one_over_1000_steps_against_a_wall_and_in_a_corner() {
    let mut est = paper_estimator();
    // Against the east wall (x = 30), heading into it; in the south-west corner, heading into it.
    let wall = detection(29.5, 0.0, 0.0);
    let corner = detection(-29.5, -19.5, 1.25 * PI);
    let d = apply(&mut est, &scan(0.0, (22.0, 0.0, 0.0), &[wall]));
    assert_eq!(d[0].kind, DecisionKind::New);
    let d = apply(&mut est, &scan(0.0, (-24.0, -14.0, 1.25 * PI), &[corner]));
    assert_eq!(d[0].kind, DecisionKind::New);
    assert_eq!(est.tracks().len(), 2);
    let mut worst: f64 = 0.0;
    for step in 1..=1000 {
        let t = 0.5 * step as f64;
        est.predict_to(t);
        // Every 25 steps the vehicle looks at the wall and the corner and sees nothing there:
        // negative information on top of the prediction.
        if step % 25 == 0 {
            apply(&mut est, &scan(t, (22.0, 0.0, 0.0), &[]));
            apply(&mut est, &scan(t, (-24.0, -14.0, 1.25 * PI), &[]));
        }
        for track in est.tracks() {
            assert_eq!(track.belief.time, t);
            assert!(track.belief.mass().iter().all(|m| *m >= 0.0));
            worst = worst.max((track.belief.total() - 1.0).abs());
        }
        assert!(worst <= 1e-9, "step {step}: mass off by {worst}");
    }
    assert_eq!(est.time(), 500.0);
    println!("largest |mass - 1| over 1000 steps: {worst:.2e}");
}

#[test]
fn predict_to_takes_steps_of_at_most_dt_and_lands_on_the_time() {
    let mut est = paper_estimator();
    let d = detection(0.0, 0.0, 0.0);
    apply(&mut est, &sighting(0.0, d));
    est.predict_to(1.3);
    assert_eq!(est.time(), 1.3);
    assert_eq!(est.tracks()[0].belief.time, 1.3);
    // Earlier or non-finite times do nothing.
    let before = fingerprint(est.tracks());
    est.predict_to(1.0);
    est.predict_to(f64::NAN);
    assert_eq!(est.time(), 1.3);
    assert_eq!(fingerprint(est.tracks()), before);
    // 1.3 s = 0.5 + 0.5 + 0.3: the same as stepping by hand.
    let mut by_hand = paper_estimator();
    apply(&mut by_hand, &sighting(0.0, d));
    by_hand.predict_to(0.5);
    by_hand.predict_to(1.0);
    by_hand.predict_to(1.3);
    assert_eq!(fingerprint(est.tracks()), fingerprint(by_hand.tracks()));
}

/// Figure 3 (a): one obstacle seen, then lost for 3 s; a detection 40 m away is a new obstacle.
/// In 3 s an obstacle reaches at most 15 m (+ the sensor noise), so obstacle 1 has no mass near
/// the detection: p_1 ~ 0, far below the threshold 1/(4800 pi), and eq. 11,
/// a p_1 / (a p_1 + l - m), is ~0. Asserted: p_1 < 1e-6 * threshold and P(error) < 1e-6.
#[test]
fn figure_3a_a_far_detection_is_a_new_obstacle() {
    let mut est = paper_estimator();
    let first = detection(-20.0, 0.0, 0.0);
    let d = apply(&mut est, &sighting(0.0, first));
    assert_eq!((d[0].kind, d[0].obstacle), (DecisionKind::New, Some(1)));
    // Lost: the vehicle looks away for 3 s.
    for k in 1..=6 {
        apply(&mut est, &scan(0.5 * k as f64, (0.0, 15.0, FRAC_PI_2), &[]));
    }
    let far = detection(20.0, 0.0, PI);
    let d = apply(&mut est, &sighting(3.0, far));
    let d = &d[0];
    let threshold = 1.0 / (4800.0 * PI);
    assert!((d.threshold - threshold).abs() < 1e-18);
    assert_eq!((d.kind, d.obstacle), (DecisionKind::New, Some(2)));
    assert_eq!((d.detected_before, d.best), (1, Some(1)));
    let p1 = p_of(d, 1);
    assert!(p1 < 1e-6 * threshold, "p_1 = {p1:e}");
    assert!(d.p_error < 1e-6, "eq. 11 gives {:e}", d.p_error);
    assert_eq!(
        est.tracks().iter().map(|t| t.id).collect::<Vec<_>>(),
        [1, 2]
    );
}

/// Figure 3 (b): two obstacles tracked; a detection elsewhere is new, with p_1 < p_2 < threshold.
/// Positions: obstacle 1 is seen at (-20, 10) and obstacle 2 at (4, -10), both heading +x, at
/// t = 0; the detection comes at t = 1 s at (13, -10) heading +x. Obstacle 1 is 36 m away,
/// beyond its 5 m reach (+ noise): p_1 = 0. Obstacle 2's farthest mass, the 20 % (e^(-1.6)) that
/// kept its heading, is 5 m down the road at (9, -10), 4 m short of the detection: only the
/// tails overlap (the two sightings' 0.5 m noise, 0.7 m combined, and the spread the grid's
/// prediction adds), so p_2 is positive but far below the threshold (measured: 3 % of it).
#[test]
fn figure_3b_a_detection_between_two_tracks_is_new_with_ordered_scores() {
    let mut est = paper_estimator();
    let o1 = detection(-20.0, 10.0, 0.0);
    let o2 = detection(4.0, -10.0, 0.0);
    apply(&mut est, &sighting(0.0, o1));
    apply(&mut est, &sighting(0.0, o2));
    let new = detection(13.0, -10.0, 0.0);
    let d = apply(&mut est, &scan(1.0, (13.0, -2.0, 1.5 * PI), &[new]));
    let d = &d[0];
    let (p1, p2) = (p_of(d, 1), p_of(d, 2));
    println!("p_1 = {p1:e}, p_2 = {p2:e}, threshold = {:e}", d.threshold);
    assert!(p1 < p2, "p_1 = {p1:e}, p_2 = {p2:e}");
    assert!(p2 < 0.5 * d.threshold, "p_2 = {p2:e}");
    assert_eq!(p1, 0.0);
    assert_eq!(
        (d.kind, d.obstacle, d.best),
        (DecisionKind::New, Some(3), Some(2))
    );
    assert_eq!(d.detected_before, 2);
}

/// Figure 3 (c): a detection where a tracked obstacle is predicted is matched to it, with
/// P(error) inside eq. 9's bounds. Obstacle 1 is seen at (0, 0) heading +x; 0.5 s later its
/// unswitched mass (e^(-0.8) = 45 %) is at (2.5, 0), where the detection comes.
/// - Alone in D (m = 1), eq. 10 is 7 / (a p_1 + 7): eq. 9's lower bound itself, its minimum.
/// - With obstacle 2 seen at (1, 1) heading -y, 1.8 m from the detection: its switched mass
///   (55 %) covers a disc of 2.5 m around it, so p_2 beats the threshold too, and P(error) lies
///   strictly inside the bounds. (Eq. 9's lower bound holds only when the other obstacles of D
///   score at least about the threshold: a far obstacle with p_i ~ 0 would put eq. 10 below it.)
#[test]
fn figure_3c_a_detection_at_a_prediction_is_matched_within_the_bounds() {
    let again = detection(2.5, 0.0, 0.0);
    let o1 = detection(0.0, 0.0, 0.0);
    let a = 1.0 / (1.0 / (4800.0 * PI));

    let mut alone = paper_estimator();
    apply(&mut alone, &sighting(0.0, o1));
    let d = apply(&mut alone, &sighting(0.5, again));
    let d = &d[0];
    assert_eq!(
        (d.kind, d.obstacle, d.best),
        (DecisionKind::Matched, Some(1), Some(1))
    );
    assert!(d.p_best > d.threshold);
    let (lower, upper) = d.p_error_bounds.expect("a match has bounds");
    // Eq. 9 by hand: l = 8.
    assert!((lower - 7.0 / (a * d.p_best + 7.0)).abs() < 1e-12);
    assert!((upper - 7.0 / 8.0).abs() < 1e-15);
    assert!((d.p_error - lower).abs() < 1e-12, "{d:?}");
    println!(
        "m = 1: p_1 = {:e} ({:.0} x threshold), P(error) = {:e} = lower bound",
        d.p_best,
        d.p_best / d.threshold,
        d.p_error
    );
    // The update pulled obstacle 1 onto the detection.
    let ((x, y), _) = alone
        .track(1)
        .unwrap()
        .belief
        .position_moments(alone.grid());
    assert!((x - 2.5).hypot(y) < 0.5, "mean ({x}, {y})");

    let mut two = paper_estimator();
    let o2 = detection(1.0, 1.0, 1.5 * PI);
    apply(&mut two, &scan(0.0, (-5.0, 0.5, 0.0), &[o1, o2]));
    let d = apply(&mut two, &sighting(0.5, again));
    let d = &d[0];
    assert_eq!(
        (d.kind, d.obstacle, d.best),
        (DecisionKind::Matched, Some(1), Some(1))
    );
    let (p1, p2) = (p_of(d, 1), p_of(d, 2));
    assert!(p1 > p2 && p2 > d.threshold, "p_1 = {p1:e}, p_2 = {p2:e}");
    let (lower, upper) = d.p_error_bounds.unwrap();
    assert!(lower < d.p_error && d.p_error < upper, "{d:?}");
    println!(
        "m = 2: p_1 = {p1:e}, p_2 = {p2:e} ({:.0} x threshold), P(error) = {:e} in ({lower:e}, {upper:e})",
        p2 / d.threshold,
        d.p_error
    );
}

/// Two obstacles heading +x side by side, 3 m apart; 0.5 s later two detections fall between
/// their predictions, both nearer obstacle 1 (1.0 m and 1.4 m from it, 2.0 m and 1.6 m from
/// obstacle 2). One by one, both would pick obstacle 1; jointly they go to different obstacles,
/// the nearer to 1 and the other to 2 (1.0^2 + 1.6^2 < 1.4^2 + 2.0^2).
#[test]
fn two_detections_in_one_scan_get_different_obstacles() {
    let mut est = paper_estimator();
    let (a, b) = (detection(0.0, 0.0, 0.0), detection(0.0, 3.0, 0.0));
    let d = apply(&mut est, &scan(0.0, (-6.0, 1.5, 0.0), &[a, b]));
    assert_eq!(
        d.iter().map(|d| (d.kind, d.obstacle)).collect::<Vec<_>>(),
        [(DecisionKind::New, Some(1)), (DecisionKind::New, Some(2))]
    );
    let (d0, d1) = (detection(2.5, 1.4, 0.0), detection(2.5, 1.0, 0.0));
    let d = apply(&mut est, &scan(0.5, (-3.0, 1.5, 0.0), &[d0, d1]));
    for d in &d {
        assert_eq!(d.kind, DecisionKind::Matched, "{d:?}");
        assert_eq!(d.best, Some(1), "each alone would take obstacle 1: {d:?}");
    }
    assert_eq!(d[0].obstacle, Some(2));
    assert_eq!(d[1].obstacle, Some(1));
    // Eq. 10 of a detection uses the p of the obstacle it went to.
    let a = 1.0 / d[0].threshold;
    let sum: f64 = d[0].scores.iter().map(|(_, p)| p).sum();
    let expected = 1.0 - a * p_of(&d[0], 2) / (a * sum + 6.0);
    assert!((d[0].p_error - expected).abs() < 1e-12);
}

#[test]
fn a_scan_too_old_is_refused_and_the_state_is_untouched() {
    let mut est = paper_estimator();
    let d = detection(0.0, 0.0, 0.0);
    apply(&mut est, &sighting(0.0, d));
    est.predict_to(3.0);
    let (before, time, stats) = (fingerprint(est.tracks()), est.time(), est.stats());
    let seen = detection(5.0, 0.0, 0.0);
    // max_scan_age is 1 s: 1.5 s old is too old.
    match est.apply_scan(&sighting(1.5, seen)) {
        Err(ScanError::TooOld {
            stamp,
            age,
            max_age,
        }) => assert_eq!((stamp, age, max_age), (1.5, 1.5, 1.0)),
        other => panic!("expected TooOld, got {other:?}"),
    }
    for bad in [
        sighting(f64::NAN, seen),
        sighting(f64::INFINITY, seen),
        scan(3.0, (f64::NAN, 0.0, 0.0), &[seen]),
    ] {
        assert!(matches!(
            est.apply_scan(&bad),
            Err(ScanError::NotFinite { .. })
        ));
    }
    assert_eq!(fingerprint(est.tracks()), before);
    assert_eq!((est.time(), est.stats()), (time, stats));
    // A late scan within max_scan_age is applied to the beliefs as they stand.
    let d = apply(&mut est, &scan(2.5, behind(&seen), &[]));
    assert!(d.is_empty());
    assert_eq!(est.time(), 3.0);
    assert_eq!(est.stats().late_scans, 1);
    assert_ne!(
        fingerprint(est.tracks()),
        before,
        "the empty scan is negative information"
    );
}

#[test]
fn bad_detections_are_rejected_and_the_others_applied() {
    let mut est = paper_estimator();
    let vehicle = (0.0, 0.0, 0.0);
    let detections = [
        detection(f64::NAN, 1.0, 0.0),
        detection(5.0, 0.0, f64::INFINITY),
        detection(5.0, 0.0, 0.0),
        detection(31.0, 0.0, 0.0),
        // Behind the vehicle, far outside the cone.
        detection(-5.0, 0.0, 0.0),
        detection(8.0, 1.0, FRAC_PI_2),
    ];
    let d = apply(&mut est, &scan(0.0, vehicle, &detections));
    let kinds: Vec<_> = d.iter().map(|d| d.kind).collect();
    use DecisionKind::*;
    assert_eq!(kinds, [Rejected, Rejected, New, Rejected, Rejected, New]);
    for d in d.iter().filter(|d| d.kind == Rejected) {
        assert!(d.reason.is_some() && d.obstacle.is_none() && d.p_error.is_nan());
    }
    assert!(matches!(d[3].reason, Some(Reason::OutsideField { .. })));
    assert!(matches!(d[4].reason, Some(Reason::OutsideCone { .. })));
    assert_eq!((d[2].obstacle, d[5].obstacle), (Some(1), Some(2)));
    assert_eq!(est.tracks().len(), 2);
    assert_eq!(est.stats().detections_rejected, 4);
    for t in est.tracks() {
        assert!((t.belief.total() - 1.0).abs() < 1e-12);
    }
}

#[test]
fn with_nothing_detected_the_map_is_the_uniform_prior_everywhere() {
    let mut est = paper_estimator();
    let expected = 1.0 - (1.0 - 1.0 / 2400.0f64).powi(8);
    let (mut work, mut map) = (Workspace::new(), Vec::new());
    est.fused_map(&mut work, &mut map);
    assert_eq!(map.len(), 2400);
    assert!(
        map.iter().all(|c| (c - expected).abs() < 1e-15),
        "{expected}"
    );
    // Empty scans and time change nothing while D is empty.
    apply(&mut est, &scan(0.5, (0.0, 0.0, 0.0), &[]));
    est.predict_to(10.0);
    est.fused_map(&mut work, &mut map);
    assert!(map.iter().all(|c| (c - expected).abs() < 1e-15));
    for id in 1..=8 {
        assert!(est
            .occupancy(id)
            .iter()
            .all(|p| (p - 1.0 / 2400.0).abs() < 1e-18));
    }
}

#[test]
fn the_map_is_eq_3_of_the_beliefs() {
    let mut est = paper_estimator();
    let d = detection(0.0, 0.0, 0.0);
    apply(&mut est, &sighting(0.0, d));
    est.predict_to(1.0);
    let (mut work, mut map) = (Workspace::new(), Vec::new());
    est.fused_map(&mut work, &mut map);
    let p1 = est.occupancy(1);
    let u: f64 = 1.0 / 2400.0;
    for (c, (m, p)) in map.iter().zip(&p1).enumerate() {
        let expected = 1.0 - (1.0 - p) * (1.0 - u).powi(7);
        assert!((m - expected).abs() < 1e-12, "cell {c}: {m} vs {expected}");
    }
    assert!((p1.iter().sum::<f64>() - 1.0).abs() < 1e-9);
}

/// Deferred confirmation with N = 2: a detection starts a tentative obstacle, its second
/// detection confirms it; a tentative obstacle not seen in 2 scans in a row goes back to D^c
/// and its id is free again.
#[test]
fn tentative_obstacles_are_confirmed_or_dropped() {
    let config = EstimatorConfig {
        confirm_new_after: 2,
        ..EstimatorConfig::paper()
    };
    let mut est = Estimator::new(config, 0.0).unwrap();
    let real = detection(0.0, 0.0, 0.0);
    let ghost = detection(0.0, 4.0, 0.0);
    let d = apply(&mut est, &scan(0.0, (-6.0, 2.0, 0.0), &[real, ghost]));
    assert_eq!(
        d.iter().map(|d| (d.kind, d.obstacle)).collect::<Vec<_>>(),
        [
            (DecisionKind::Tentative, Some(1)),
            (DecisionKind::Tentative, Some(2))
        ]
    );
    assert!(est.tracks().iter().all(|t| !t.confirmed));
    // Eq. 11 for a tentative decision; D was empty, so 0.
    assert_eq!(d[0].p_error, 0.0);
    // The real one is seen again where it went; the ghost is not.
    let again = detection(2.5, 0.0, 0.0);
    let d = apply(&mut est, &scan(0.5, (-3.0, 0.0, 0.0), &[again]));
    assert_eq!((d[0].kind, d[0].obstacle), (DecisionKind::Matched, Some(1)));
    assert!(est.track(1).unwrap().confirmed);
    let ghost_seen = est.sightings(2).expect("the ghost is still in D");
    assert_eq!((ghost_seen.detections, ghost_seen.missed), (1, 1));
    assert_eq!(est.sightings(1).map(|s| s.detections), Some(2));
    // A second scan without the ghost drops it.
    apply(&mut est, &scan(1.0, (-3.0, 0.0, 0.0), &[]));
    assert_eq!(est.tracks().iter().map(|t| t.id).collect::<Vec<_>>(), [1]);
    assert_eq!((est.undetected(), est.stats().tentative_dropped), (7, 1));
    // The freed id is the lowest free one for the next new obstacle.
    let other = detection(-20.0, 15.0, 0.0);
    let d = apply(&mut est, &sighting(1.5, other));
    assert_eq!(
        (d[0].kind, d[0].obstacle),
        (DecisionKind::Tentative, Some(2))
    );
}

/// The paper's estimator for `l` obstacles, with two of them detected at time 0 in one scan,
/// at (-20, 0) and (-20, 5).
fn two_detected(l: usize) -> Estimator {
    let config = EstimatorConfig {
        obstacle_count: l,
        ..EstimatorConfig::paper()
    };
    let mut est = Estimator::new(config, 0.0).unwrap();
    let (a, b) = (detection(-20.0, 0.0, 0.0), detection(-20.0, 5.0, 0.0));
    apply(&mut est, &scan(0.0, (-26.0, 2.5, 0.0), &[a, b]));
    est
}

/// When D^c is empty a detection that beats no threshold is forced to the best obstacle.
#[test]
fn with_every_obstacle_detected_a_far_detection_is_forced() {
    let mut est = two_detected(2);
    let far = detection(20.0, 0.0, 0.0);
    let d = apply(&mut est, &sighting(1.0, far));
    assert_eq!(d[0].kind, DecisionKind::Forced);
    assert!(d[0].obstacle.is_some() && d[0].reason.is_some());
    assert!(d[0].p_error_bounds.is_some());
    // The forced obstacle now sits at the detection, reinitialised or updated.
    let id = d[0].obstacle.unwrap();
    let ((x, y), _) = est.track(id).unwrap().belief.position_moments(est.grid());
    assert!((x - 20.0).hypot(y) < 0.5, "mean ({x}, {y})");
    assert!((est.track(id).unwrap().belief.total() - 1.0).abs() < 1e-12);
}

/// Regression: a forced decision was described as "every obstacle already detected" even when
/// D^c was not empty and the joint assignment had given its obstacles to other detections of
/// the same scan. Its reason now carries |D^c| before the scan.
#[test]
fn a_forced_detection_says_whether_d_c_was_empty_or_taken_by_the_scan() {
    let mut est = two_detected(3);
    // Two far detections, one undetected obstacle left: one is new, the other forced.
    let (c, e) = (detection(20.0, 0.0, 0.0), detection(20.0, 5.0, 0.0));
    let d = apply(&mut est, &scan(1.0, (14.0, 2.5, 0.0), &[c, e]));
    let mut kinds: Vec<_> = d.iter().map(|d| d.kind).collect();
    kinds.sort_by_key(|k| k.as_str());
    assert_eq!(kinds, [DecisionKind::Forced, DecisionKind::New]);
    let forced = d.iter().find(|d| d.kind == DecisionKind::Forced).unwrap();
    assert!(
        matches!(
            forced.reason,
            Some(Reason::Forced { undetected: 1 } | Reason::Reinitialised { undetected: 1, .. })
        ),
        "{:?}",
        forced.reason
    );
    // With every obstacle detected, the forced one says so.
    let far = detection(0.0, -15.0, 0.0);
    let d = apply(&mut est, &sighting(2.0, far));
    assert_eq!(d[0].kind, DecisionKind::Forced);
    assert!(
        matches!(
            d[0].reason,
            Some(Reason::Forced { undetected: 0 } | Reason::Reinitialised { undetected: 0, .. })
        ),
        "{:?}",
        d[0].reason
    );
}

/// Every decision of a seeded RoboFlag run: P(error) recomputed by hand from the decision's own
/// scores, threshold and m with eq. 10 (matched, forced; with eq. 9's bounds) or eq. 11 (new).
#[test]
fn every_p_error_is_eq_10_or_11_of_its_own_scores() {
    let mut sim = Sim::new(SimConfig {
        false_alarm_rate: 0.3,
        ..SimConfig::paper(21)
    });
    let mut est = paper_estimator();
    let l = 8.0;
    let mut checked = [0usize; 3];
    let mut below_lower = 0;
    for _ in 0..120 {
        let s = sim.step();
        let ids_before: Vec<usize> = est.tracks().iter().map(|t| t.id).collect();
        for d in apply(&mut est, &s.scan) {
            if d.kind == DecisionKind::Rejected {
                assert!(d.p_error.is_nan());
                continue;
            }
            assert_eq!(d.detected_before, ids_before.len());
            assert_eq!(
                d.scores.iter().map(|(i, _)| *i).collect::<Vec<_>>(),
                ids_before
            );
            let a = 1.0 / d.threshold;
            let m = d.detected_before as f64;
            let sum: f64 = d.scores.iter().map(|(_, p)| p).sum();
            match d.kind {
                DecisionKind::Matched | DecisionKind::Forced => {
                    let p = p_of(&d, d.obstacle.unwrap());
                    let expected = 1.0 - a * p / (a * sum + (l - m));
                    assert!((d.p_error - expected).abs() < 1e-12, "{d:?}");
                    let (lo, hi) = d.p_error_bounds.unwrap();
                    assert!((lo - (l - 1.0) / (a * p + l - 1.0)).abs() < 1e-12);
                    assert!((hi - (l - 1.0) / l).abs() < 1e-15);
                    // Eq. 9 as the paper proves it: the lower bound holds iff
                    // a (sum - p) >= m - 1; the upper bound for the best score above threshold.
                    if a * (sum - p) >= m - 1.0 + 1e-9 {
                        assert!(d.p_error >= lo - 1e-12, "{d:?}");
                    } else if a * (sum - p) < m - 1.0 - 1e-9 {
                        assert!(d.p_error < lo, "{d:?}");
                        below_lower += 1;
                    }
                    if d.kind == DecisionKind::Matched {
                        if d.best == d.obstacle {
                            assert!(d.p_error <= hi + 1e-12, "{d:?}");
                        }
                        checked[0] += 1;
                    } else {
                        checked[1] += 1;
                    }
                }
                DecisionKind::New | DecisionKind::Tentative => {
                    let expected = a * sum / (a * sum + (l - m));
                    assert!((d.p_error - expected).abs() < 1e-12, "{d:?}");
                    assert!(d.p_error_bounds.is_none());
                    checked[2] += 1;
                }
                DecisionKind::Rejected => unreachable!(),
            }
        }
    }
    println!("checked matched/forced/new: {checked:?}; below eq. 9's lower bound: {below_lower}");
    assert!(checked[0] > 10 && checked[2] > 0, "{checked:?}");
}

/// A flood: 3000 detections in one scan. Each obstacle takes at most one detection, so at most
/// l = 8 are applied (2 matched or forced to the tracked obstacles, 6 new); the rest are
/// rejected as having no obstacle left, and every belief still sums to 1.
#[test]
fn a_flood_of_detections_applies_at_most_l_of_them() {
    let mut est = paper_estimator();
    let (a, b) = (detection(3.0, -1.0, 0.0), detection(3.0, 1.0, 0.0));
    apply(&mut est, &scan(0.0, (0.0, 0.0, 0.0), &[a, b]));
    // A 60 x 50 lattice, 0.1 m apart, 2-8 m ahead of the vehicle: the points off the cone lie
    // within the likelihood's reach of it, so none is rejected as outside it.
    let flood: Vec<Detection> = (0..3000)
        .map(|i| {
            detection(
                2.0 + 0.1 * (i % 60) as f64,
                -2.5 + 0.1 * (i / 60) as f64,
                0.0,
            )
        })
        .collect();
    let d = apply(&mut est, &scan(0.5, (0.0, 0.0, 0.0), &flood));
    assert_eq!(d.len(), 3000);
    let applied: Vec<&Decision> = d
        .iter()
        .filter(|d| d.kind != DecisionKind::Rejected)
        .collect();
    assert_eq!(applied.len(), 8);
    let mut ids: Vec<usize> = applied.iter().map(|d| d.obstacle.unwrap()).collect();
    ids.sort();
    assert_eq!(ids, (1..=8).collect::<Vec<_>>());
    assert_eq!(
        applied
            .iter()
            .filter(|d| d.kind == DecisionKind::New)
            .count(),
        6
    );
    let no_obstacle = d
        .iter()
        .filter(|d| d.kind == DecisionKind::Rejected && d.reason == Some(Reason::NoObstacleLeft))
        .count();
    assert_eq!(no_obstacle, 2992);
    assert_eq!(est.tracks().len(), 8);
    for t in est.tracks() {
        assert!((t.belief.total() - 1.0).abs() < 1e-12);
    }
}

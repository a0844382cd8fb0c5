//! A scan applied to the estimator, in named phases over typed data (docs/MODEL.md "Time",
//! "Detections near the cone's edge", "Association", "Negative information", "Deferred
//! confirmation"):
//! 1. [`check`]: the scan is refused whole, the state untouched, when its stamp or the vehicle
//!    pose is not finite or it is older than the beliefs by more than `max_scan_age`; otherwise
//!    the beliefs are predicted to its stamp (a late scan is applied to them as they stand: the
//!    grid filter keeps no history to rewind). Then each detection on its own: one with a
//!    non-finite number, outside the field or outside the sensor cone (its likelihood has no
//!    mass on a cell the cone covers) is rejected, and the others are still applied;
//! 2. [`score`]: every usable detection against every obstacle of D, on the PREDICTED beliefs
//!    (eq. 7), all before any update of the scan;
//! 3. [`associate`]: the detections assigned jointly ([`crate::association::associate`]); one
//!    detection is exactly Algorithm 1;
//! 4. [`update`]: a matched or forced detection updates its obstacle (eq. 1), a new one starts
//!    from the posterior of a uniform prior (eq. 4) under the lowest free id;
//! 5. [`negative`]: with `negative_information`, every obstacle of D the scan did not detect has
//!    its mass in the cone lowered by the factor (1 - P_d coverage);
//! 6. [`bookkeeping`]: sightings counted, unconfirmed obstacles missed too often dropped, the
//!    new ones added to D.

mod associate;
mod bookkeeping;
mod check;
mod negative;
mod score;
mod update;

use super::{
    CoarseLevel, Decision, Estimator, EstimatorConfig, ScanOutcome, Sightings, Track,
    CHEAP_PHASE_FACTOR,
};
use crate::association::{AssociationMethod, AssociationSpace};
use crate::error::ScanError;
use crate::grid::{Grid, Pose2};
use crate::sensor::{coverage, Coverage, Detection, SensorParams};

/// One sensor scan in the map frame: every obstacle seen; empty means "looked, saw nothing".
#[derive(Debug, Clone, PartialEq)]
pub struct Scan {
    /// Time of the scan (s, on the estimator's clock).
    pub stamp: f64,
    /// Vehicle pose at the stamp (for the cone).
    pub vehicle: Pose2,
    /// The detections, in the map frame.
    pub detections: Vec<Detection>,
}

impl Estimator {
    /// Predicts to the scan's stamp, associates its detections and applies them, then the
    /// negative information (the phases of `scan/`): one decision per detection, in the scan's
    /// order. Refused whole (state untouched) when not finite or too old.
    ///
    /// A scan older than the beliefs by at most `max_scan_age` is applied to the current beliefs
    /// (no retrodiction: docs/MODEL.md "Time"); one stamped more than `max_prediction_horizon`
    /// ahead finds every belief the long-run belief ([`Estimator::predict_to`]).
    pub fn apply_scan(&mut self, scan: &Scan) -> Result<Vec<Decision>, ScanError> {
        let mut outcome = ScanOutcome {
            decisions: Vec::with_capacity(scan.detections.len()),
            ..ScanOutcome::default()
        };
        self.apply_scan_into(scan, &mut outcome)?;
        Ok(outcome.decisions)
    }

    /// [`Estimator::apply_scan`], written into `outcome` with what the scan did: its decisions
    /// and each decision's `scores` are reused from scan to scan, so a caller that keeps one
    /// allocates no decisions in steady state. Emptied when the scan is refused.
    ///
    /// It is [`Estimator::decide_scan_into`] then [`Estimator::finish_scan`].
    pub fn apply_scan_into(
        &mut self,
        scan: &Scan,
        outcome: &mut ScanOutcome,
    ) -> Result<(), ScanError> {
        self.decide_scan_into(scan, outcome)?;
        self.finish_scan(outcome);
        Ok(())
    }

    /// The first half of [`Estimator::apply_scan_into`], for a caller that reports the
    /// decisions before the rest is done (the node's association statuses): the scan checked
    /// and predicted to, then check, score, associate and update (phases 1 to 4), so that every
    /// decision of `outcome` is final (kind, obstacle, scores, P(error), reason) and each
    /// matched or forced obstacle holds its posterior (eq. 1). The negative information and the
    /// bookkeeping (phases 5 and 6: the obstacles the scan missed, sightings, the new obstacles
    /// into D) wait for [`Estimator::finish_scan`], which any other call that changes the
    /// estimator makes first; until then D is as before the scan but for those posteriors.
    /// Refused whole (state untouched, `outcome` emptied) as `apply_scan_into` is.
    pub fn decide_scan_into(
        &mut self,
        scan: &Scan,
        outcome: &mut ScanOutcome,
    ) -> Result<(), ScanError> {
        self.decide_scan_by(scan, None, outcome)
    }

    /// [`Estimator::decide_scan_into`] for a scan taken by `sensor` (one vehicle's of several,
    /// each with its own cone, noise and P_d) instead of the configuration's; its
    /// [`Estimator::finish_scan`] takes the same sensor. The sensor is checked by the caller
    /// ([`SensorParams::validate`]).
    pub fn decide_scan_by(
        &mut self,
        scan: &Scan,
        sensor: Option<&SensorParams>,
        outcome: &mut ScanOutcome,
    ) -> Result<(), ScanError> {
        self.finish_pending_scan();
        if let Err(e) = self.check_scan(scan) {
            outcome.clear(&mut self.work.scan.spare_scores);
            return Err(e);
        }
        outcome.start(scan.stamp < self.time);
        self.predict_to(scan.stamp);

        let (config, coarse) = (&self.config, self.coarse.as_ref());
        let sensor = sensor.unwrap_or(&config.sensor).clone();
        let ctx = ScanContext::new(config, sensor, coarse, &self.tracks, scan, self.time);
        let work = &mut self.work.scan;
        let tracks = &mut self.tracks;
        score::check_and_score(&ctx, scan, tracks, work, outcome);
        let choices = associate::choices(&ctx, scan, tracks, work);
        update::apply(&ctx, scan, &choices, tracks, work, outcome);
        self.stats.record_decisions(outcome);
        work.pending = Some(ctx.into_pending());
        Ok(())
    }

    /// The second half of [`Estimator::apply_scan_into`] for the scan
    /// [`Estimator::decide_scan_into`] decided last: its negative information and bookkeeping
    /// (phases 5 and 6), their counts into `outcome`. Nothing when no scan waits for them.
    pub fn finish_scan(&mut self, outcome: &mut ScanOutcome) {
        let Some(pending) = self.work.scan.pending.take() else {
            return;
        };
        let coarse = self.coarse.as_ref();
        let ctx = ScanContext::resumed(&self.config, coarse, pending, self.time);
        let work = &mut self.work.scan;
        let mut d = Detected {
            tracks: &mut self.tracks,
            sightings: &mut self.sightings,
            trimmed: &mut self.trimmed,
        };
        if self.config.negative_information {
            outcome.negative_updates_refused = negative::apply(&ctx, d.tracks, &work.detected);
        }
        outcome.tentative_dropped = bookkeeping::finish(&ctx, &mut d, work);
        self.stats.record_finish(outcome);
    }

    /// Finishes a scan decided and not finished yet ([`Estimator::finish_scan`]), its counts
    /// into the estimator's stats alone: what every call that changes the estimator does first.
    pub(super) fn finish_pending_scan(&mut self) {
        if self.work.scan.pending.is_some() {
            let mut counts = ScanOutcome::default();
            self.finish_scan(&mut counts);
        }
    }
}

/// What a scan decided and not finished keeps for its negative information and bookkeeping:
/// the parts of its [`ScanContext`] that are computed, not read from the configuration.
#[derive(Debug, Clone)]
pub(super) struct PendingScan {
    /// The sensor that took it.
    sensor: SensorParams,
    /// m = |D| before the scan.
    m: usize,
    coverage: Coverage,
    /// Whether a belief was held at the coarse level when the scan was decided.
    coarse_in_use: bool,
    coarse_coverage: Option<Coverage>,
}

/// What every phase of one scan reads, fixed once its beliefs are predicted to its stamp.
struct ScanContext<'a> {
    grid: &'a Grid,
    /// The sensor that took the scan: the configuration's, or its vehicle's own.
    sensor: SensorParams,
    space: AssociationSpace,
    /// Joint (the paper's) or nearest neighbour (the baseline).
    method: AssociationMethod,
    /// The value p_k is held against (eq. 7's uniform score).
    threshold: f64,
    /// l, the number of obstacles.
    l: usize,
    /// m = |D| before the scan.
    m: usize,
    /// Detections a new obstacle needs before it is confirmed.
    confirm_after: usize,
    /// The beliefs' time (s): a new obstacle's belief holds for it.
    time: f64,
    /// The cone's coverage of every cell.
    coverage: Coverage,
    /// The coarse level, only when a belief is held there.
    coarse: Option<&'a CoarseLevel>,
    /// The coverage averaged over each coarse block, when negative information needs it.
    coarse_coverage: Option<Coverage>,
    /// Cells from which scoring and negative information go parallel: they cost a twentieth of
    /// prediction per cell.
    parallel_cheap: usize,
}

impl<'a> ScanContext<'a> {
    fn new(
        config: &'a EstimatorConfig,
        sensor: SensorParams,
        coarse: Option<&'a CoarseLevel>,
        tracks: &[Track],
        scan: &Scan,
        time: f64,
    ) -> Self {
        let coverage = coverage(&config.grid, &sensor.cone(scan.vehicle));
        let coarse = coarse.filter(|_| tracks.iter().any(|t| !t.belief.level().is_fine()));
        let coarse_coverage = coarse
            .filter(|_| config.negative_information)
            .map(|c| coverage.coarsened(c.level));
        let pending = PendingScan {
            sensor,
            m: tracks.len(),
            coverage,
            coarse_in_use: coarse.is_some(),
            coarse_coverage,
        };
        Self::resumed(config, coarse, pending, time)
    }

    /// The context of a scan decided earlier, from what it kept (`pending`): the same as when
    /// it was decided.
    fn resumed(
        config: &'a EstimatorConfig,
        coarse: Option<&'a CoarseLevel>,
        pending: PendingScan,
        time: f64,
    ) -> Self {
        let grid = &config.grid;
        Self {
            grid,
            sensor: pending.sensor,
            space: config.association_space,
            method: config.association_method,
            threshold: config.association_space.threshold(grid),
            l: config.obstacle_count,
            m: pending.m,
            confirm_after: config.confirm_new_after,
            time,
            coverage: pending.coverage,
            coarse: coarse.filter(|_| pending.coarse_in_use),
            coarse_coverage: pending.coarse_coverage,
            parallel_cheap: config
                .tuning
                .parallel_min_cells
                .saturating_mul(CHEAP_PHASE_FACTOR),
        }
    }

    /// What the scan's later phases need of it once it is decided.
    fn into_pending(self) -> PendingScan {
        PendingScan {
            sensor: self.sensor,
            m: self.m,
            coverage: self.coverage,
            coarse_in_use: self.coarse.is_some(),
            coarse_coverage: self.coarse_coverage,
        }
    }
}

/// D as a scan changes it: the tracks with their sightings and trimmed mass by id.
struct Detected<'a> {
    tracks: &'a mut Vec<Track>,
    sightings: &'a mut [Sightings],
    trimmed: &'a mut [f64],
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::association::AssociationMethod;
    use crate::estimator::DecisionKind;
    use crate::sim::{Sim, SimConfig};
    use std::f64::consts::PI;

    /// A scan decided and then finished is the scan applied, bit for bit: the same decisions,
    /// beliefs, sightings, counts and stats, along a seeded mission (one with false alarms, so
    /// that some scans hold several detections and some obstacles are missed) with a timer tick
    /// between the scans; and a decided scan left unfinished is finished by the next call that
    /// changes the estimator, here the tick. After the decision alone, every obstacle the scan
    /// did not detect still holds its belief predicted to the stamp (no negative information
    /// yet, which the finish then applies) and no new obstacle is in D. A clone taken while a
    /// scan waits finishes it as the original does.
    #[test]
    fn a_scan_decided_then_finished_is_the_scan_applied() {
        let mut sim = Sim::new(SimConfig {
            false_alarm_rate: 0.5,
            ..SimConfig::paper(7)
        });
        let config = EstimatorConfig::paper();
        let mut applied = Estimator::new(config.clone(), 0.0).unwrap();
        let mut split = Estimator::new(config.clone(), 0.0).unwrap();
        let mut left = Estimator::new(config, 0.0).unwrap();
        let (mut a, mut b, mut c) = Default::default();
        let (mut waited, mut new) = (0, 0);
        for step in 0..40 {
            let scan = sim.step().scan;
            let mut predicted = split.clone();
            predicted.predict_to(scan.stamp);
            applied.apply_scan_into(&scan, &mut a).unwrap();
            split.decide_scan_into(&scan, &mut b).unwrap();
            // Debug prints every f64 as its shortest round trip: equal text, equal bits.
            let decided = |o: &ScanOutcome| {
                let counts = (o.late, o.reinitialised, o.refined);
                format!("{:?} {counts:?}", o.decisions)
            };
            assert_eq!(decided(&a), decided(&b), "decisions of scan {step}");
            let matched: Vec<usize> = b.decisions.iter().filter_map(|d| d.obstacle).collect();
            for (before, now) in predicted.tracks().iter().zip(split.tracks()) {
                if !matched.contains(&now.id) {
                    assert_eq!(
                        before, now,
                        "obstacle {} after scan {step}'s decision",
                        now.id
                    );
                }
            }
            assert_eq!(split.tracks().len(), predicted.tracks().len());
            let missed = |e: &Estimator| {
                e.tracks()
                    .iter()
                    .filter(|t| !matched.contains(&t.id))
                    .map(|t| t.belief.clone())
                    .collect::<Vec<_>>()
            };
            waited += usize::from(missed(&split) != missed(&applied));
            new += usize::from(applied.tracks().len() > split.tracks().len());
            split.finish_scan(&mut b);
            assert_eq!(format!("{a:?}"), format!("{b:?}"), "outcome of scan {step}");
            assert_eq!(applied.tracks(), split.tracks(), "D after scan {step}");
            left.decide_scan_into(&scan, &mut c).unwrap();
            // A clone of an estimator with a scan waiting finishes that scan as the original.
            let mut cloned = left.clone();
            let tick = scan.stamp + 0.25;
            for e in [&mut applied, &mut split, &mut left, &mut cloned] {
                e.predict_to(tick);
            }
            assert_eq!(applied.tracks(), left.tracks(), "D after tick {step}");
            assert_eq!(
                left.tracks(),
                cloned.tracks(),
                "D of the clone after tick {step}"
            );
            for e in [&split, &left, &cloned] {
                assert_eq!(format!("{:?}", applied.stats()), format!("{:?}", e.stats()));
                for id in 1..=8 {
                    assert_eq!(applied.sightings(id), e.sightings(id), "sightings of {id}");
                }
            }
        }
        assert!(
            waited >= 30 && new >= 6,
            "{waited} scans with negative information, {new} with new obstacles"
        );
    }

    /// The nearest-neighbour baseline looks at positions only: a detection where obstacle 1 is
    /// predicted to be, but heading the other way, is obstacle 1 to it, while eq. 7 over
    /// (x, y, theta) finds it unlike obstacle 1 (sigma_theta 0.2 rad against a turn of pi; no
    /// retargeting, so the belief keeps its heading) and the paper's association calls it new.
    /// Both take a detection that agrees in heading too.
    #[test]
    fn nearest_neighbour_matches_on_position_where_eq7_sees_the_heading() {
        let decide = |method, yaw| {
            let config = EstimatorConfig {
                obstacle_count: 2,
                association_method: method,
                motion: crate::motion::MotionParams {
                    switch_rate: 0.0,
                    ..Default::default()
                },
                ..EstimatorConfig::paper()
            };
            let mut est = Estimator::new(config, 0.0).unwrap();
            let vehicle = Pose2::new(-18.0, 0.0, 0.0);
            let first = Detection {
                x: -10.0,
                y: 0.0,
                yaw: 0.0,
            };
            let seen = est
                .apply_scan(&Scan {
                    stamp: 0.0,
                    vehicle,
                    detections: vec![first],
                })
                .unwrap();
            assert_eq!(seen[0].kind, DecisionKind::New);
            est.predict_to(0.5);
            let ((x, y), _) = est.tracks()[0].belief.position_moments(est.grid());
            let again = Detection { x, y, yaw };
            let scan = Scan {
                stamp: 0.5,
                vehicle,
                detections: vec![again],
            };
            est.apply_scan(&scan).unwrap()[0].kind
        };
        use AssociationMethod::{Joint, Nearest};
        assert_eq!(decide(Nearest, PI), DecisionKind::Matched);
        assert_eq!(decide(Joint, PI), DecisionKind::New);
        assert_eq!(decide(Nearest, 0.0), DecisionKind::Matched);
        assert_eq!(decide(Joint, 0.0), DecisionKind::Matched);
    }
}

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
    pub fn apply_scan_into(
        &mut self,
        scan: &Scan,
        outcome: &mut ScanOutcome,
    ) -> Result<(), ScanError> {
        self.apply_scan_by(scan, None, outcome)
    }

    /// [`Estimator::apply_scan_into`] for a scan taken by `sensor` (one vehicle's of several,
    /// each with its own cone, noise and P_d) instead of the configuration's. The sensor is
    /// checked by the caller ([`SensorParams::validate`]).
    pub fn apply_scan_by(
        &mut self,
        scan: &Scan,
        sensor: Option<&SensorParams>,
        outcome: &mut ScanOutcome,
    ) -> Result<(), ScanError> {
        if let Err(e) = self.check_scan(scan) {
            outcome.clear(&mut self.work.scan.spare_scores);
            return Err(e);
        }
        outcome.start(scan.stamp < self.time);
        self.predict_to(scan.stamp);

        let (config, coarse) = (&self.config, self.coarse.as_ref());
        let sensor = sensor.unwrap_or(&config.sensor);
        let ctx = ScanContext::new(config, sensor, coarse, &self.tracks, scan, self.time);
        let work = &mut self.work.scan;
        let mut d = Detected {
            tracks: &mut self.tracks,
            sightings: &mut self.sightings,
            trimmed: &mut self.trimmed,
        };
        score::check_and_score(&ctx, scan, d.tracks, work, outcome);
        let choices = associate::choices(&ctx, scan, d.tracks, work);
        update::apply(&ctx, scan, &choices, d.tracks, work, outcome);
        if self.config.negative_information {
            outcome.negative_updates_refused = negative::apply(&ctx, d.tracks, &work.detected);
        }
        outcome.tentative_dropped = bookkeeping::finish(&ctx, &mut d, work);
        self.stats.record(outcome);
        Ok(())
    }
}

/// What every phase of one scan reads, fixed once its beliefs are predicted to its stamp.
struct ScanContext<'a> {
    grid: &'a Grid,
    sensor: &'a SensorParams,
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
        sensor: &'a SensorParams,
        coarse: Option<&'a CoarseLevel>,
        tracks: &[Track],
        scan: &Scan,
        time: f64,
    ) -> Self {
        let grid = &config.grid;
        let coverage = coverage(grid, &sensor.cone(scan.vehicle));
        let coarse = coarse.filter(|_| tracks.iter().any(|t| !t.belief.level().is_fine()));
        let coarse_coverage = coarse
            .filter(|_| config.negative_information)
            .map(|c| coverage.coarsened(c.level));
        Self {
            grid,
            sensor,
            space: config.association_space,
            method: config.association_method,
            threshold: config.association_space.threshold(grid),
            l: config.obstacle_count,
            m: tracks.len(),
            confirm_after: config.confirm_new_after,
            time,
            coverage,
            coarse,
            coarse_coverage,
            parallel_cheap: config
                .tuning
                .parallel_min_cells
                .saturating_mul(CHEAP_PHASE_FACTOR),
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
    use std::f64::consts::PI;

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

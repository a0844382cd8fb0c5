//! The estimator: the detected set D and its beliefs, their time, prediction to a stamp, and
//! scans applied through association and the measurement update.
//!
//! One scan, in order (MODEL.md "Association", "Time"):
//! 1. the scan is refused whole, the state untouched, when its stamp or the vehicle pose is not
//!    finite, or when it is older than the beliefs by more than `max_scan_age`;
//! 2. the beliefs are predicted to the stamp when the scan is newer than they are. A late scan
//!    (older, within `max_scan_age`) is applied to the current beliefs as they stand: the grid
//!    filter keeps no history to rewind, and an obstacle moves at most `speed * max_scan_age`
//!    in the meantime;
//! 3. each detection is checked on its own: one with a non-finite number, outside the field or
//!    outside the sensor cone (its likelihood is zero on every cell the cone covers) is rejected,
//!    and the others are still applied;
//! 4. every remaining detection is scored against every obstacle in D, on the PREDICTED beliefs
//!    (eq. 7, before any detection of the scan is applied), and the scan is associated jointly
//!    ([`associate`]): one detection gives exactly Algorithm 1;
//! 5. matched and forced detections update their obstacle (eq. 1); a new one starts from the
//!    posterior of a uniform prior (eq. 4) under the lowest free id;
//! 6. with `negative_information`, every obstacle in D not detected in the scan has its mass in
//!    the cone lowered by the factor (1 - P_d * coverage).
//!
//! Deferred confirmation (`confirm_new_after` = N > 1, the paper's remedy for false alarms,
//! section 4.2), as we read it: a detection declared new starts a *tentative* obstacle (decision
//! [`DecisionKind::Tentative`]). A tentative obstacle is in D like any other (it is scored, can be
//! matched, counts in m and in the map) and becomes confirmed on its N-th detection. If N scans in
//! a row pass without a detection of it, whatever the cone looked at, it is dropped back to D^c:
//! its id is freed and its belief forgotten. Every applied scan counts, so that a false alarm is
//! dropped after N scans however the vehicle moves. N = 1 is the paper: new obstacles are
//! confirmed at once and the decision is [`DecisionKind::New`].

use crate::association::{
    associate, p_error_matched, p_error_new, score, AssociationSpace, Choice, ErrorProbability,
};
use crate::belief::Belief;
use crate::error::{ConfigError, ScanError};
use crate::grid::{Grid, Pose2};
use crate::map::{self, Footprint};
use crate::motion::{self, MotionModel, MotionParams};
use crate::sensor::{
    coverage, measurement_update, negative_update, posterior_from_uniform, Detection, SensorParams,
};

/// Prediction steps shorter than this (s) only advance the clock: they would move no mass.
const MIN_STEP: f64 = 1e-9;

/// Everything the estimator is built from; the fields mirror the node's parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimatorConfig {
    /// The field and its cells.
    pub grid: Grid,
    /// l, the number of obstacles (`obstacle_count`, default 8).
    pub obstacle_count: usize,
    /// Longest prediction step (s, `dt`, default 0.5).
    pub dt: f64,
    /// The a-priori motion statistics.
    pub motion: MotionParams,
    /// The sensor.
    pub sensor: SensorParams,
    /// Where p_i is integrated (`association.space`, default xyt).
    pub association_space: AssociationSpace,
    /// Detections a new obstacle needs before it is confirmed (`association.confirm_new_after`,
    /// default 1 = the paper: at once). See the module docs for how N > 1 is read.
    pub confirm_new_after: usize,
    /// Whether scans that miss an obstacle lower its mass in the cone (`negative_information`).
    pub negative_information: bool,
    /// Footprint radius for the map (m, `obstacle_radius`, default 0 = centres).
    pub obstacle_radius: f64,
    /// How much older than the beliefs a scan may be and still be applied (s, `max_scan_age`).
    pub max_scan_age: f64,
}

impl EstimatorConfig {
    /// The paper's RoboFlag scenario with the sensor we chose (see README).
    pub fn paper() -> Self {
        Self {
            grid: Grid::paper(),
            obstacle_count: 8,
            dt: 0.5,
            motion: MotionParams::default(),
            sensor: SensorParams::default(),
            association_space: AssociationSpace::Xyt,
            confirm_new_after: 1,
            negative_information: true,
            obstacle_radius: 0.0,
            max_scan_age: 1.0,
        }
    }

    /// Checks every number, naming the parameter of INTERFACE.md that is wrong. The grid is
    /// checked again here because its fields are public and may not have come from
    /// [`Grid::new`]; the motion parameters are checked by [`motion::build`].
    pub fn validate(&self) -> Result<(), ConfigError> {
        let g = &self.grid;
        // The extents below derive from the resolution: blame it first when it is the culprit.
        if !g.resolution.is_finite() {
            return Err(ConfigError::NotFinite {
                name: "resolution",
                value: g.resolution,
            });
        }
        if g.resolution <= 0.0 {
            return Err(ConfigError::NotPositive {
                name: "resolution",
                value: g.resolution,
            });
        }
        Grid::new(
            g.length(),
            g.width(),
            g.origin_x,
            g.origin_y,
            g.resolution,
            g.heading_bins,
        )?;
        if !self.dt.is_finite() {
            return Err(ConfigError::NotFinite {
                name: "dt",
                value: self.dt,
            });
        }
        if self.dt <= 0.0 {
            return Err(ConfigError::NotPositive {
                name: "dt",
                value: self.dt,
            });
        }
        if self.obstacle_count < 1 {
            return Err(ConfigError::OutOfRange {
                name: "obstacle_count",
                value: self.obstacle_count as f64,
                min: 1.0,
                max: f64::INFINITY,
            });
        }
        if self.confirm_new_after < 1 {
            return Err(ConfigError::OutOfRange {
                name: "association.confirm_new_after",
                value: self.confirm_new_after as f64,
                min: 1.0,
                max: f64::INFINITY,
            });
        }
        for (name, value) in [
            ("max_scan_age", self.max_scan_age),
            ("obstacle_radius", self.obstacle_radius),
        ] {
            if !value.is_finite() {
                return Err(ConfigError::NotFinite { name, value });
            }
            if value < 0.0 {
                return Err(ConfigError::OutOfRange {
                    name,
                    value,
                    min: 0.0,
                    max: f64::INFINITY,
                });
            }
        }
        self.sensor.validate()
    }
}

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

/// How a detection was decided.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DecisionKind {
    /// Associated with a detected obstacle whose p beat the threshold.
    Matched,
    /// A new obstacle, added to D.
    New,
    /// Associated with the best obstacle although p did not beat the threshold (D^c empty).
    Forced,
    /// A new obstacle not yet confirmed (`confirm_new_after` > 1).
    Tentative,
    /// Not applied; see `reason`.
    Rejected,
}

impl DecisionKind {
    /// The `decision` value of the association status.
    pub fn as_str(&self) -> &'static str {
        match self {
            DecisionKind::Matched => "matched",
            DecisionKind::New => "new",
            DecisionKind::Forced => "forced",
            DecisionKind::Tentative => "tentative",
            DecisionKind::Rejected => "rejected",
        }
    }
}

/// The association decision for one detection, with the paper's quantities.
///
/// In a scan of several detections every decision is computed against D as it was before the
/// scan (m, the p_i, and hence eq. 9-11), as if each detection were the scan's only one; the
/// joint assignment only decides which obstacle each one goes to.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// Index of the detection in its scan.
    pub detection_index: usize,
    /// The detection (map frame).
    pub detection: Detection,
    /// What was decided.
    pub kind: DecisionKind,
    /// Obstacle id (1..=l) the detection was applied to; `None` when rejected.
    pub obstacle: Option<usize>,
    /// The value p_k was held against.
    pub threshold: f64,
    /// k = argmax over D of p_i (the lowest id on a tie); `None` when D was empty or the
    /// detection was rejected.
    pub best: Option<usize>,
    /// p_k (0 when D was empty, NaN when rejected).
    pub p_best: f64,
    /// (id, p_i) for every i in D before the scan, by id; empty when rejected.
    pub scores: Vec<(usize, f64)>,
    /// m = |D| before the scan.
    pub detected_before: usize,
    /// P(error): eq. 10 (matched, forced) or eq. 11 (new, tentative); NaN when rejected.
    /// Eq. 10 takes the p of the obstacle the detection was applied to, which is p_best except
    /// when the joint assignment gave the best obstacle to another detection of the scan.
    pub p_error: f64,
    /// Eq. 9's bounds (l-1)/(a p + l - 1) and (l-1)/l, for matched and forced, with the p of
    /// eq. 10. They are the paper's formulas, published as such; they bound eq. 10 only under
    /// premises the paper leaves implicit. The lower bound needs a * (sum_p - p) >= m - 1, e.g.
    /// every other obstacle of D scoring at least the threshold (the paper's proof takes m = 1
    /// as the minimum): an obstacle of D far from the detection (p_i ~ 0) puts eq. 10 below it.
    /// The upper bound needs p to be the largest score and above the threshold (or m = l).
    pub p_error_bounds: Option<(f64, f64)>,
    /// Why a detection was rejected, or what was unusual about an applied one (a forced match
    /// whose belief had to be reinitialised).
    pub reason: Option<String>,
}

/// A detected obstacle: its id and belief.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    /// Obstacle id, 1..=l.
    pub id: usize,
    /// Its belief over X.
    pub belief: Belief,
    /// False while a new obstacle awaits `confirm_new_after` detections.
    pub confirmed: bool,
}

/// How often an obstacle of D has been seen, for deferred confirmation.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Sightings {
    /// Scans that detected it since it entered D.
    pub detections: usize,
    /// Applied scans in a row, up to now, that did not detect it.
    pub missed: usize,
}

/// What the estimator has done with the scans it applied (refused scans are the caller's to
/// count: refusing leaves the state untouched).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ScanStats {
    /// Scans applied.
    pub scans_applied: u64,
    /// Of those, scans older than the beliefs (applied to the current beliefs).
    pub late_scans: u64,
    /// Detections rejected (non-finite, outside the field or the cone, no obstacle left).
    pub detections_rejected: u64,
    /// Detections applied (matched, forced, new, tentative).
    pub detections_applied: u64,
    /// Forced matches whose belief did not overlap the detection and was reinitialised.
    pub reinitialised: u64,
    /// Negative updates refused (the cone held all of a belief's mass at P_d = 1); that belief
    /// was left as it was.
    pub negative_updates_refused: u64,
    /// Tentative obstacles dropped back to D^c unconfirmed.
    pub tentative_dropped: u64,
}

/// The estimator state: D with its beliefs, D^c implicit and uniform.
pub struct Estimator {
    config: EstimatorConfig,
    motion: Box<dyn MotionModel>,
    footprint: Option<Footprint>,
    time: f64,
    /// D, sorted by id.
    tracks: Vec<Track>,
    /// Sightings of obstacle id at index id - 1 (meaningful while id is in D).
    sightings: Vec<Sightings>,
    stats: ScanStats,
}

impl std::fmt::Debug for Estimator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Estimator")
            .field("time", &self.time)
            .field(
                "detected",
                &self.tracks.iter().map(|t| t.id).collect::<Vec<_>>(),
            )
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

impl Estimator {
    /// An estimator with every obstacle undetected at time `start` (s). Every number of `config`
    /// is checked first ([`EstimatorConfig::validate`]); the motion model and the footprint are
    /// built once, here.
    pub fn new(config: EstimatorConfig, start: f64) -> Result<Self, ConfigError> {
        config.validate()?;
        if !start.is_finite() {
            return Err(ConfigError::NotFinite {
                name: "start",
                value: start,
            });
        }
        let motion = motion::build(&config.grid, &config.motion, config.dt)?;
        let footprint = Footprint::disc(&config.grid, config.obstacle_radius);
        Ok(Self {
            sightings: vec![Sightings::default(); config.obstacle_count],
            config,
            motion,
            footprint,
            time: start,
            tracks: Vec::new(),
            stats: ScanStats::default(),
        })
    }

    /// The configuration it was built from.
    pub fn config(&self) -> &EstimatorConfig {
        &self.config
    }

    /// The grid.
    pub fn grid(&self) -> &Grid {
        &self.config().grid
    }

    /// The time the beliefs hold for (s).
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The detected obstacles D (confirmed and tentative), by id.
    pub fn tracks(&self) -> &[Track] {
        &self.tracks
    }

    /// The detected obstacle `id`, if it is in D.
    pub fn track(&self, id: usize) -> Option<&Track> {
        self.tracks.iter().find(|t| t.id == id)
    }

    /// How often obstacle `id` has been seen, while it is in D.
    pub fn sightings(&self, id: usize) -> Option<Sightings> {
        self.track(id).map(|t| self.sightings[t.id - 1])
    }

    /// |D^c|, the obstacles never detected (or dropped back): l - |D|.
    pub fn undetected(&self) -> usize {
        self.config.obstacle_count - self.tracks.len()
    }

    /// Counts of what the applied scans did.
    pub fn stats(&self) -> ScanStats {
        self.stats
    }

    /// The motion model in use.
    pub fn motion(&self) -> &dyn MotionModel {
        self.motion.as_ref()
    }

    /// Predicts every belief to `t` in steps of at most dt; earlier `t` does nothing.
    ///
    /// The steps are dt long but the last, which is what remains (a step under 1 ns only moves
    /// the clock). D^c needs no prediction: its obstacles stay uniform. A non-finite `t` does
    /// nothing.
    pub fn predict_to(&mut self, t: f64) {
        if !t.is_finite() || t <= self.time {
            return;
        }
        let dt = self.config.dt;
        let mut remaining = t - self.time;
        while remaining >= MIN_STEP {
            let tau = remaining.min(dt);
            for track in &mut self.tracks {
                self.motion
                    .predict(&self.config.grid, &mut track.belief, tau);
            }
            remaining -= tau;
        }
        // Set the clock exactly, not as a sum of steps that rounds.
        self.time = t;
        for track in &mut self.tracks {
            track.belief.time = t;
        }
    }

    /// Predicts to the scan's stamp, associates its detections and applies them, then the
    /// negative information. Refused whole (state untouched) when not finite or too old.
    ///
    /// A scan older than the beliefs by at most `max_scan_age` is applied to the current beliefs
    /// (no retrodiction; see the module docs). Returns one decision per detection, in the scan's
    /// order.
    pub fn apply_scan(&mut self, scan: &Scan) -> Result<Vec<Decision>, ScanError> {
        if !scan.stamp.is_finite() {
            return Err(ScanError::NotFinite { what: "stamp" });
        }
        if !scan.vehicle.is_finite() {
            return Err(ScanError::NotFinite {
                what: "vehicle pose",
            });
        }
        let age = self.time - scan.stamp;
        if age > self.config.max_scan_age {
            return Err(ScanError::TooOld {
                stamp: scan.stamp,
                age,
                max_age: self.config.max_scan_age,
            });
        }
        if scan.stamp > self.time {
            self.predict_to(scan.stamp);
        } else if age > 0.0 {
            self.stats.late_scans += 1;
        }
        self.stats.scans_applied += 1;

        let grid = &self.config.grid;
        let sensor = &self.config.sensor;
        let space = self.config.association_space;
        let threshold = space.threshold(grid);
        let l = self.config.obstacle_count;
        let m = self.tracks.len();
        let coverage = coverage(grid, &sensor.cone(scan.vehicle));

        // Check each detection on its own and score the usable ones with eq. 7 against the
        // predicted beliefs, all before any update of this scan. The likelihoods are not kept:
        // a flood of detections would hold one each, while at most l of them are applied, and
        // those are computed again below (the same numbers, deterministically).
        let mut decisions: Vec<Decision> = Vec::with_capacity(scan.detections.len());
        let mut usable: Vec<usize> = Vec::new();
        let mut scores: Vec<Vec<f64>> = Vec::new();
        for (index, d) in scan.detections.iter().enumerate() {
            let refusal = if !(d.x.is_finite() && d.y.is_finite() && d.yaw.is_finite()) {
                Some("Detection has a non-finite number".to_string())
            } else if !grid.contains(d.x, d.y) {
                Some(format!(
                    "Detection at ({:.3}, {:.3}) is outside the field",
                    d.x, d.y
                ))
            } else {
                match sensor.likelihood(grid, &coverage, d) {
                    Some(likelihood) => {
                        usable.push(index);
                        scores.push(
                            self.tracks
                                .iter()
                                .map(|t| score(grid, space, &likelihood, &t.belief))
                                .collect(),
                        );
                        None
                    }
                    None => Some(format!(
                        "Detection at ({:.3}, {:.3}) is outside the sensor cone",
                        d.x, d.y
                    )),
                }
            };
            decisions.push(Decision {
                detection_index: index,
                detection: *d,
                kind: DecisionKind::Rejected,
                obstacle: None,
                threshold,
                best: None,
                p_best: f64::NAN,
                scores: Vec::new(),
                detected_before: m,
                p_error: f64::NAN,
                p_error_bounds: None,
                reason: refusal,
            });
        }

        let choices = associate(&scores, threshold, l - m);
        debug_assert_eq!(choices.len(), usable.len());

        let a = 1.0 / threshold;
        let confirm_after = self.config.confirm_new_after;
        let mut detected = vec![false; m];
        let mut new_tracks: Vec<Track> = Vec::new();
        for (&index, (row, choice)) in usable.iter().zip(scores.iter().zip(choices.iter())) {
            let likelihood = || {
                sensor
                    .likelihood(grid, &coverage, &scan.detections[index])
                    .expect("the likelihood existed when the detection was scored")
            };
            let decision = &mut decisions[index];
            decision.scores = self
                .tracks
                .iter()
                .map(|t| t.id)
                .zip(row.iter().copied())
                .collect();
            // argmax with the lowest id on a tie: only a strictly larger p replaces the best.
            let best = row
                .iter()
                .enumerate()
                .fold(None, |best: Option<(usize, f64)>, (j, &p)| match best {
                    Some((_, q)) if p.partial_cmp(&q) != Some(std::cmp::Ordering::Greater) => best,
                    _ => Some((j, p)),
                });
            decision.best = best.map(|(j, _)| self.tracks[j].id);
            decision.p_best = best.map_or(0.0, |(_, p)| p);
            decision.reason = None;
            let sum_p: f64 = row.iter().sum();
            let (kind, obstacle, error) = match *choice {
                Choice::Matched(j) | Choice::Forced(j) => {
                    let track = &mut self.tracks[j];
                    let likelihood = likelihood();
                    if measurement_update(&mut track.belief, &likelihood).is_err() {
                        // Disjoint belief and likelihood: only a forced match can get here
                        // (a match has p_j > threshold > 0). The detection is the best we
                        // know of the obstacle now, so start it afresh from eq. 4.
                        track.belief = posterior_from_uniform(grid, &likelihood, self.time);
                        self.stats.reinitialised += 1;
                        decision.reason = Some(format!(
                            "Obstacle {}'s belief did not overlap the detection; reinitialised \
                             from a uniform prior",
                            track.id
                        ));
                    }
                    let seen = &mut self.sightings[track.id - 1];
                    seen.detections += 1;
                    if seen.detections >= confirm_after {
                        track.confirmed = true;
                    }
                    detected[j] = true;
                    let kind = if matches!(choice, Choice::Matched(_)) {
                        DecisionKind::Matched
                    } else {
                        decision.reason.get_or_insert_with(|| {
                            "Forced: no score beat the threshold and no undetected obstacle was left".to_string()
                        });
                        DecisionKind::Forced
                    };
                    (
                        kind,
                        Some(track.id),
                        p_error_matched(a, row[j], sum_p, l, m),
                    )
                }
                Choice::New => {
                    let id = lowest_free_id(l, &self.tracks, &new_tracks)
                        .expect("associate keeps new obstacles within |D^c|");
                    let confirmed = confirm_after <= 1;
                    new_tracks.push(Track {
                        id,
                        belief: posterior_from_uniform(grid, &likelihood(), self.time),
                        confirmed,
                    });
                    self.sightings[id - 1] = Sightings {
                        detections: 1,
                        missed: 0,
                    };
                    let kind = if confirmed {
                        DecisionKind::New
                    } else {
                        DecisionKind::Tentative
                    };
                    (kind, Some(id), p_error_new(a, sum_p, l, m))
                }
                Choice::Unassigned => {
                    decision.reason =
                        Some("No obstacle left for it: the scan has more detections than l".into());
                    (
                        DecisionKind::Rejected,
                        None,
                        ErrorProbability {
                            p_error: f64::NAN,
                            bounds: None,
                        },
                    )
                }
            };
            decision.kind = kind;
            decision.obstacle = obstacle;
            decision.p_error = error.p_error;
            decision.p_error_bounds = error.bounds;
        }

        // Negative information for the obstacles of D this scan did not see.
        if self.config.negative_information {
            let p_d = sensor.detection_probability;
            for (track, _) in self.tracks.iter_mut().zip(&detected).filter(|(_, &d)| !d) {
                if negative_update(&mut track.belief, &coverage, p_d).is_err() {
                    self.stats.negative_updates_refused += 1;
                }
            }
        }

        // Tentative obstacles missed N scans in a row go back to D^c.
        for (track, &seen) in self.tracks.iter().zip(&detected) {
            let missed = &mut self.sightings[track.id - 1].missed;
            *missed = if seen { 0 } else { *missed + 1 };
        }
        let before = self.tracks.len();
        let sightings = &self.sightings;
        self.tracks
            .retain(|t| t.confirmed || sightings[t.id - 1].missed < confirm_after);
        self.stats.tentative_dropped += (before - self.tracks.len()) as u64;

        self.tracks.append(&mut new_tracks);
        self.tracks.sort_by_key(|t| t.id);

        let rejected = decisions
            .iter()
            .filter(|d| d.kind == DecisionKind::Rejected)
            .count() as u64;
        self.stats.detections_rejected += rejected;
        self.stats.detections_applied += decisions.len() as u64 - rejected;
        Ok(decisions)
    }

    /// Map_T (eq. 3) over the field, `[iy][ix]`, into `out`.
    pub fn fused_map(&self, out: &mut Vec<f64>) {
        map::fused_map(
            &self.config.grid,
            self.tracks.iter().map(|t| &t.belief),
            self.undetected(),
            self.footprint.as_ref(),
            out,
        );
    }

    /// P_i(c) of obstacle `id` (1..=l) over the field; uniform for an undetected id.
    ///
    /// Panics when `id` is not in 1..=l.
    pub fn occupancy(&self, id: usize) -> Vec<f64> {
        assert!(
            (1..=self.config.obstacle_count).contains(&id),
            "Obstacle id {id} is not in 1..={}",
            self.config.obstacle_count
        );
        match self.track(id) {
            Some(track) => {
                map::occupancy(&self.config.grid, &track.belief, self.footprint.as_ref())
            }
            None => map::undetected_occupancy(&self.config.grid, self.footprint.as_ref()),
        }
    }
}

/// The lowest id in 1..=l held neither by D nor by an obstacle added in this scan.
fn lowest_free_id(l: usize, tracks: &[Track], added: &[Track]) -> Option<usize> {
    (1..=l).find(|id| !tracks.iter().chain(added).any(|t| t.id == *id))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn refused(change: impl FnOnce(&mut EstimatorConfig)) -> ConfigError {
        let mut config = EstimatorConfig::paper();
        change(&mut config);
        config.validate().expect_err("the config should be refused")
    }

    #[test]
    fn bad_numbers_are_refused_naming_the_parameter() {
        assert_eq!(
            refused(|c| c.dt = f64::NAN).to_string(),
            "Parameter dt must be finite, got NaN"
        );
        assert!(matches!(
            refused(|c| c.dt = 0.0),
            ConfigError::NotPositive { name: "dt", .. }
        ));
        assert!(matches!(
            refused(|c| c.obstacle_count = 0),
            ConfigError::OutOfRange {
                name: "obstacle_count",
                ..
            }
        ));
        assert!(matches!(
            refused(|c| c.confirm_new_after = 0),
            ConfigError::OutOfRange {
                name: "association.confirm_new_after",
                ..
            }
        ));
        assert!(matches!(
            refused(|c| c.max_scan_age = -0.1),
            ConfigError::OutOfRange {
                name: "max_scan_age",
                ..
            }
        ));
        assert!(matches!(
            refused(|c| c.obstacle_radius = f64::INFINITY),
            ConfigError::NotFinite {
                name: "obstacle_radius",
                ..
            }
        ));
        assert!(matches!(
            refused(|c| c.grid.nx = 0),
            ConfigError::NotPositive {
                name: "field.length",
                ..
            }
        ));
        assert!(matches!(
            refused(|c| c.grid.resolution = -1.0),
            ConfigError::NotPositive {
                name: "resolution",
                ..
            }
        ));
    }

    #[test]
    fn the_lowest_free_id_fills_gaps_first() {
        let g = Grid::new(4.0, 4.0, 0.0, 0.0, 1.0, 4).unwrap();
        let track = |id| Track {
            id,
            belief: Belief::uniform(&g, 0.0),
            confirmed: true,
        };
        assert_eq!(lowest_free_id(3, &[], &[]), Some(1));
        assert_eq!(lowest_free_id(3, &[track(1), track(3)], &[]), Some(2));
        assert_eq!(lowest_free_id(3, &[track(1), track(3)], &[track(2)]), None);
        assert_eq!(lowest_free_id(4, &[track(2)], &[track(1)]), Some(3));
    }
}

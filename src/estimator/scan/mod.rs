//! A scan applied: checked, scored (eq. 7), associated (Algorithm 1 or jointly), applied
//! (eq. 1, eq. 4), negative information, and the bookkeeping of D.

use rayon::prelude::*;

use super::{
    worth_splitting, Decision, DecisionKind, Estimator, Sightings, Track, Work, CHEAP_PHASE_FACTOR,
};
use crate::association::{
    associate, p_error_matched, p_error_new, score, Choice, ErrorProbability,
};
use crate::error::ScanError;
use crate::grid::Pose2;
use crate::sensor::{
    coverage, measurement_update, negative_update, posterior_from_uniform, Detection,
};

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
    /// negative information. Refused whole (state untouched) when not finite or too old.
    ///
    /// A scan older than the beliefs by at most `max_scan_age` is applied to the current beliefs
    /// (no retrodiction; see the module docs); one stamped more than `max_prediction_horizon`
    /// ahead finds every belief the long-run belief ([`Estimator::predict_to`]). Returns one
    /// decision per detection, in the scan's order.
    pub fn apply_scan(&mut self, scan: &Scan) -> Result<Vec<Decision>, ScanError> {
        let mut decisions = Vec::with_capacity(scan.detections.len());
        self.apply_scan_into(scan, &mut decisions)?;
        Ok(decisions)
    }

    /// [`Estimator::apply_scan`], its decisions written into `decisions`: the vector and each
    /// decision's `scores` are reused from scan to scan, so a caller that keeps them allocates
    /// no decisions in steady state. Emptied when the scan is refused.
    pub fn apply_scan_into(
        &mut self,
        scan: &Scan,
        decisions: &mut Vec<Decision>,
    ) -> Result<(), ScanError> {
        if let Err(e) = self.check_scan(scan) {
            decisions.clear();
            return Err(e);
        }
        if scan.stamp > self.time {
            self.predict_to(scan.stamp);
        } else if scan.stamp < self.time {
            self.stats.late_scans += 1;
        }
        self.stats.scans_applied += 1;

        // Scoring and negative information cost a twentieth of prediction per cell.
        let parallel_cheap = self
            .config
            .tuning
            .parallel_min_cells
            .saturating_mul(CHEAP_PHASE_FACTOR);
        let grid = &self.config.grid;
        let sensor = &self.config.sensor;
        let space = self.config.association_space;
        let threshold = space.threshold(grid);
        let l = self.config.obstacle_count;
        let m = self.tracks.len();
        let coverage = coverage(grid, &sensor.cone(scan.vehicle));
        // The coarse level's views of the scan, needed only when a belief is held there.
        let coarse = self
            .coarse
            .as_ref()
            .filter(|_| self.tracks.iter().any(|t| !t.belief.level().is_fine()));
        let coarse_coverage = coarse
            .filter(|_| self.config.negative_information)
            .map(|c| coverage.coarsened(c.level));
        let Work {
            usable,
            rows,
            spare_scores,
            spare_reasons,
            detected,
            new_tracks,
            ..
        } = &mut self.work;
        let tracks = &mut self.tracks;

        // Check each detection on its own and score the usable ones with eq. 7 against the
        // predicted beliefs, all before any update of this scan. The likelihoods are not kept:
        // a flood of detections would hold one each, while at most l of them are applied, and
        // those are computed again below (the same numbers, deterministically).
        usable.clear();
        for (index, d) in scan.detections.iter().enumerate() {
            let refusal = if !(d.x.is_finite() && d.y.is_finite() && d.yaw.is_finite()) {
                Some(reuse(
                    spare_reasons,
                    format_args!("Detection has a non-finite number"),
                ))
            } else if !grid.contains(d.x, d.y) {
                Some(reuse(
                    spare_reasons,
                    format_args!("Detection at ({:.3}, {:.3}) is outside the field", d.x, d.y),
                ))
            } else {
                match sensor.likelihood(grid, &coverage, d) {
                    Some(likelihood) => {
                        if rows.len() == usable.len() {
                            rows.push(Vec::with_capacity(l));
                        }
                        let row = &mut rows[usable.len()];
                        row.clear();
                        row.resize(m, 0.0);
                        let coarse_likelihood = coarse.map(|c| likelihood.coarsened(c.level));
                        let p_i = |(p, t): (&mut f64, &Track)| {
                            *p = match (coarse, &coarse_likelihood) {
                                (Some(c), Some(l)) if !t.belief.level().is_fine() => {
                                    score(&c.grid, space, l, &t.belief)
                                }
                                _ => score(grid, space, &likelihood, &t.belief),
                            };
                        };
                        let cells = likelihood.values.len() * m;
                        if worth_splitting(cells, parallel_cheap) {
                            row.par_iter_mut().zip(tracks.par_iter()).for_each(p_i);
                        } else {
                            row.iter_mut().zip(tracks.iter()).for_each(p_i);
                        }
                        usable.push(index);
                        None
                    }
                    None => Some(reuse(
                        spare_reasons,
                        format_args!(
                            "Detection at ({:.3}, {:.3}) is outside the sensor cone",
                            d.x, d.y
                        ),
                    )),
                }
            };
            let fresh = Decision {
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
            };
            match decisions.get_mut(index) {
                // Keep the old decision's score vector: its allocation is reused below.
                Some(old) => {
                    spare_reasons.extend(old.reason.take());
                    let scores = std::mem::take(&mut old.scores);
                    *old = Decision { scores, ..fresh };
                    old.scores.clear();
                }
                None => decisions.push(Decision {
                    scores: spare_scores.pop().unwrap_or_default(),
                    ..fresh
                }),
            }
        }
        // Decisions beyond this scan's keep their vectors and strings for the next scans.
        for mut d in decisions.drain(scan.detections.len()..) {
            d.scores.clear();
            spare_scores.push(d.scores);
            spare_reasons.extend(d.reason);
        }

        let scores = &rows[..usable.len()];
        let choices = associate(scores, threshold, l - m);
        debug_assert_eq!(choices.len(), usable.len());

        let a = 1.0 / threshold;
        let confirm_after = self.config.confirm_new_after;
        detected.clear();
        detected.resize(m, false);
        new_tracks.clear();
        for (&index, (row, choice)) in usable.iter().zip(scores.iter().zip(choices.iter())) {
            let likelihood = || {
                sensor
                    .likelihood(grid, &coverage, &scan.detections[index])
                    .expect("the likelihood existed when the detection was scored")
            };
            let decision = &mut decisions[index];
            decision
                .scores
                .extend(tracks.iter().map(|t| t.id).zip(row.iter().copied()));
            // argmax with the lowest id on a tie: only a strictly larger p replaces the best.
            let best = row
                .iter()
                .enumerate()
                .fold(None, |best: Option<(usize, f64)>, (j, &p)| match best {
                    Some((_, q)) if p.partial_cmp(&q) != Some(std::cmp::Ordering::Greater) => best,
                    _ => Some((j, p)),
                });
            decision.best = best.map(|(j, _)| tracks[j].id);
            decision.p_best = best.map_or(0.0, |(_, p)| p);
            decision.reason = None;
            let sum_p: f64 = row.iter().sum();
            let (kind, obstacle, error) = match *choice {
                Choice::Matched(j) | Choice::Forced(j) => {
                    let track = &mut tracks[j];
                    let likelihood = likelihood();
                    let was_coarse = !track.belief.level().is_fine();
                    // A coarse belief is refined over the likelihood's window first (exact
                    // for its piecewise-constant density) and comes back at the field's level.
                    let updated = measurement_update(&mut track.belief, &likelihood);
                    if updated.is_ok() && was_coarse {
                        self.stats.refined += 1;
                    }
                    if updated.is_err() {
                        // Disjoint belief and likelihood: only a forced match can get here
                        // (a match has p_j > threshold > 0). The detection is the best we
                        // know of the obstacle now, so start it afresh from eq. 4.
                        track.belief = posterior_from_uniform(grid, &likelihood, self.time);
                        self.stats.reinitialised += 1;
                        decision.reason = Some(reuse(
                            spare_reasons,
                            format_args!(
                                "Obstacle {}'s belief did not overlap the detection; \
                                 reinitialised from a uniform prior",
                                track.id
                            ),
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
                            reuse(
                                spare_reasons,
                                format_args!(
                                    "Forced: no score beat the threshold and no undetected \
                                     obstacle was left"
                                ),
                            )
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
                    let id = lowest_free_id(l, tracks, new_tracks)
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
                    self.trimmed[id - 1] = 0.0;
                    let kind = if confirmed {
                        DecisionKind::New
                    } else {
                        DecisionKind::Tentative
                    };
                    (kind, Some(id), p_error_new(a, sum_p, l, m))
                }
                Choice::Unassigned => {
                    decision.reason = Some(reuse(
                        spare_reasons,
                        format_args!(
                            "No obstacle left for it: the scan has more detections than l"
                        ),
                    ));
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
            let missed = |(track, &seen): (&mut Track, &bool)| {
                let cover = match &coarse_coverage {
                    Some(c) if !track.belief.level().is_fine() => c,
                    _ => &coverage,
                };
                !seen && negative_update(&mut track.belief, cover, p_d).is_err()
            };
            let cells: usize = tracks
                .iter()
                .zip(detected.iter())
                .filter(|(_, &seen)| !seen)
                .map(|(t, _)| t.belief.mass().len())
                .sum();
            let refused = if worth_splitting(cells, parallel_cheap) {
                tracks
                    .par_iter_mut()
                    .zip(detected.par_iter())
                    .map(missed)
                    .filter(|&refused| refused)
                    .count()
            } else {
                tracks
                    .iter_mut()
                    .zip(detected.iter())
                    .map(missed)
                    .filter(|&refused| refused)
                    .count()
            };
            self.stats.negative_updates_refused += refused as u64;
        }

        // Tentative obstacles missed N scans in a row go back to D^c.
        for (track, &seen) in tracks.iter().zip(detected.iter()) {
            let missed = &mut self.sightings[track.id - 1].missed;
            *missed = if seen { 0 } else { *missed + 1 };
        }
        let before = tracks.len();
        let sightings = &self.sightings;
        tracks.retain(|t| t.confirmed || sightings[t.id - 1].missed < confirm_after);
        self.stats.tentative_dropped += (before - tracks.len()) as u64;

        tracks.append(new_tracks);
        // Ids are distinct: an unstable sort orders them the same, without a buffer.
        tracks.sort_unstable_by_key(|t| t.id);

        let rejected = decisions
            .iter()
            .filter(|d| d.kind == DecisionKind::Rejected)
            .count() as u64;
        self.stats.detections_rejected += rejected;
        self.stats.detections_applied += decisions.len() as u64 - rejected;
        Ok(())
    }

    /// Refuses a scan that is not finite or too old; nothing is touched.
    fn check_scan(&self, scan: &Scan) -> Result<(), ScanError> {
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
        Ok(())
    }
}

/// `args` written into a string from `spare` (or a new one): a reason that allocates nothing
/// once the strings have grown.
fn reuse(spare: &mut Vec<String>, args: std::fmt::Arguments) -> String {
    use std::fmt::Write;
    let mut text = spare.pop().unwrap_or_default();
    text.clear();
    text.write_fmt(args)
        .expect("writing to a String cannot fail");
    text
}

/// The lowest id in 1..=l held neither by D nor by an obstacle added in this scan.
fn lowest_free_id(l: usize, tracks: &[Track], added: &[Track]) -> Option<usize> {
    (1..=l).find(|id| !tracks.iter().chain(added).any(|t| t.id == *id))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::belief::Belief;
    use crate::grid::Grid;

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

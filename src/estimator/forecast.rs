//! Predicted maps (docs/MODEL.md "Predicted maps"): Map at T + h for each horizon h, as the
//! estimator would compute it with no further scan.
//!
//! With no scan, the beliefs of D only move by eq. 2 and D^c stays uniform, so the map at T + h
//! is eq. 3 of the beliefs predicted from T to T + h. The estimator reaches T + h tick by tick,
//! one timer period of dt a tick, each tick one `predict_to`; the forecast takes the same steps:
//! it copies the beliefs once, predicts the copy to T + dt, T + 2 dt, ... as the ticks would
//! (to each horizon itself last), and fuses the map at each horizon in ascending order, so the
//! copy is carried through the horizons once. The copy is an [`Estimator`], predicted by the
//! estimator's own code: the map it gives at T + h is the estimator's at T + h, float for float,
//! whenever its ticks fall at those times (`forecast_maps_are_the_ticked_maps` below).
//!
//! A forecast runs whole ([`Estimator::forecast`]) or a stop at a time
//! ([`Estimator::start_forecast_at`], then [`Forecast::advance`]), so that a caller with other
//! work waiting (a node's scans) can do it between the stops.

use super::predict::MIN_STEP;
use super::{Estimator, Track};
use crate::error::ConfigError;
use crate::map;

/// The predicted maps of one belief time T and every buffer that computes them, reused from
/// call to call: a steady forecast allocates nothing.
///
/// What it owns, in plain sight:
/// - `copy`: an [`Estimator`] holding a copy of the beliefs, carried from T through every
///   horizon; with it come its prediction buffers, one motion workspace per worker of the
///   prediction step (as the estimator's own predict uses). Built by cloning on the first
///   forecast, after which each one copies the beliefs into its buffers (`Belief::clone_from`);
/// - `spare`: tracks of the copy that D no longer holds, with their buffers, for the ids that
///   enter D later;
/// - `stops`: the times the copy is predicted to, in order;
/// - `map_work` and `maps`: eq. 3's workspace and one map per horizon.
///
/// Allocation: none once the buffers have grown, as in a steady tick of the estimator, except
/// where the estimator's own prediction allocates (a window that grows past its buffer, a fine
/// belief moved to the coarse level).
#[derive(Debug, Clone)]
pub struct Forecast {
    /// The horizons h (s), ascending.
    horizons: Vec<f64>,
    /// The beliefs carried through the horizons, `None` before the first forecast.
    copy: Option<Estimator>,
    /// Tracks kept with their buffers for ids that enter D.
    spare: Vec<Track>,
    /// The stops of the current forecast, in order: T + k dt below each horizon, then T + h.
    stops: Vec<Stop>,
    /// The next stop to predict the copy to (`stops.len()`: done).
    next: usize,
    /// The fusion's workspace.
    map_work: map::Workspace,
    /// Map at T + h, `[iy][ix]`, by horizon (empty before the first forecast).
    maps: Vec<Vec<f64>>,
    /// T + h (s) as the forecast's clock gave it, by horizon.
    times: Vec<f64>,
}

/// A time the copy is predicted to, one tick's `predict_to`.
#[derive(Debug, Clone, Copy)]
struct Stop {
    /// Estimator time (s).
    time: f64,
    /// The horizon whose map is fused there, if any.
    horizon: Option<usize>,
}

/// What one [`Forecast::advance`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Advance {
    /// Predicted the copy to a tick below the next horizon.
    Predicted,
    /// Predicted the copy to horizon `i` and fused its map ([`Forecast::map`]).
    Map(usize),
    /// Nothing left to do: every map of the forecast is in.
    Done,
}

impl Forecast {
    /// A forecast for `horizons` (s): each finite and positive, strictly ascending.
    pub fn new(horizons: &[f64]) -> Result<Self, ConfigError> {
        for &h in horizons {
            if !h.is_finite() {
                return Err(ConfigError::NotFinite {
                    name: "horizons",
                    value: h,
                });
            }
            if h <= 0.0 {
                return Err(ConfigError::NotPositive {
                    name: "horizons",
                    value: h,
                });
            }
        }
        if let Some(w) = horizons.windows(2).find(|w| w[0] >= w[1]) {
            return Err(ConfigError::Invalid {
                name: "horizons",
                reason: format!("{} s does not come after {} s", w[1], w[0]),
            });
        }
        let n = horizons.len();
        Ok(Self {
            horizons: horizons.to_vec(),
            copy: None,
            spare: Vec::new(),
            stops: Vec::new(),
            next: 0,
            map_work: map::Workspace::new(),
            maps: vec![Vec::new(); n],
            times: vec![f64::NAN; n],
        })
    }

    /// The horizons (s), ascending.
    pub fn horizons(&self) -> &[f64] {
        &self.horizons
    }

    /// Map at T + h of horizon `i` (by position in [`Forecast::horizons`]), `[iy][ix]` over the
    /// field, once the forecast has reached it; empty before.
    pub fn map(&self, i: usize) -> &[f64] {
        &self.maps[i]
    }

    /// The time (s, estimator clock) map `i` holds for: T + h as the forecast's clock gave it;
    /// NaN before the first forecast.
    pub fn time(&self, i: usize) -> f64 {
        self.times[i]
    }

    /// Whether stops are left: [`Forecast::advance`] has work to do.
    pub fn is_pending(&self) -> bool {
        self.next < self.stops.len()
    }

    /// The stops of the current forecast already taken (0 right after it starts).
    pub fn progress(&self) -> usize {
        self.next
    }

    /// Drops the stops left: the forecast is no longer pending (its maps so far stay).
    pub fn cancel(&mut self) {
        self.next = self.stops.len();
    }

    /// Predicts the copy to the next stop (one tick's `predict_to`) and, at a horizon, fuses its
    /// map (eq. 3).
    pub fn advance(&mut self) -> Advance {
        let (Some(stop), Some(copy)) = (self.stops.get(self.next), self.copy.as_mut()) else {
            return Advance::Done;
        };
        self.next += 1;
        copy.predict_to(stop.time);
        match stop.horizon {
            Some(i) => {
                copy.fused_map(&mut self.map_work, &mut self.maps[i]);
                Advance::Map(i)
            }
            None => Advance::Predicted,
        }
    }

    /// The stops from T for `dt`, on the clock `at` (see [`Estimator::forecast_at`]): the ticks
    /// T + k dt below each horizon, then the horizon itself; a tick within 1 ns of a horizon
    /// (the step `predict_to` would not take) is that horizon's stop. A horizon between two
    /// ticks splits the copy's next step in two there, so the maps of the horizons after it are
    /// those of an estimator that also ticked at it.
    fn plan_stops(&mut self, dt: f64, at: impl Fn(f64) -> f64) {
        self.stops.clear();
        self.next = 0;
        // The next tick of the copy: T + ticks dt.
        let mut ticks = 1u64;
        let tick = |ticks: u64| at(ticks as f64 * dt);
        for (i, &h) in self.horizons.iter().enumerate() {
            let end = at(h);
            while tick(ticks) < end - MIN_STEP {
                self.stops.push(Stop {
                    time: tick(ticks),
                    horizon: None,
                });
                ticks += 1;
            }
            self.times[i] = end;
            self.stops.push(Stop {
                time: end,
                horizon: Some(i),
            });
            if tick(ticks) <= end + MIN_STEP {
                ticks += 1;
            }
        }
    }
}

impl Estimator {
    /// The maps at T + h for every horizon of `forecast`, T this estimator's time, into
    /// `forecast` ([`Forecast::map`]); the estimator itself is not changed. The times are T + h
    /// in f64; [`Estimator::forecast_at`] takes them from the caller's clock.
    pub fn forecast(&self, forecast: &mut Forecast) {
        let start = self.time;
        self.forecast_at(forecast, |offset| start + offset);
    }

    /// [`Estimator::forecast`] with the times of the caller's clock: `at(offset)` is the time
    /// (s, estimator clock) `offset` seconds after T. A caller whose timer ticks on a clock of
    /// its own (a node counting nanoseconds) passes that clock's times, so that the forecast
    /// steps through the very times at which its ticks would predict: T + dt, T + 2 dt, ... below
    /// each horizon h, then T + h; each stop is one `predict_to`, as one tick is.
    pub fn forecast_at(&self, forecast: &mut Forecast, at: impl Fn(f64) -> f64) {
        self.start_forecast_at(forecast, at);
        while forecast.advance() != Advance::Done {}
    }

    /// Starts a forecast from this estimator's beliefs at T, as [`Estimator::forecast_at`], and
    /// leaves the stops to [`Forecast::advance`]: the beliefs are copied now, so the estimator
    /// may change meanwhile (a scan applied) without changing the forecast. A forecast still
    /// pending is dropped.
    pub fn start_forecast_at(&self, forecast: &mut Forecast, at: impl Fn(f64) -> f64) {
        match &mut forecast.copy {
            Some(copy) => self.copy_beliefs_into(copy, &mut forecast.spare),
            None => forecast.copy = Some(self.clone()),
        }
        forecast.plan_stops(self.config.dt, at);
    }

    /// Makes `copy`'s beliefs and clock this estimator's, in `copy`'s own buffers: a track
    /// copied onto one of the copy's reuses its mass buffer, the copy's tracks beyond D go to
    /// `spare` and tracks D has beyond the copy's come from it. D^c follows: it is l - |D|.
    fn copy_beliefs_into(&self, copy: &mut Estimator, spare: &mut Vec<Track>) {
        let n = self.tracks.len();
        while copy.tracks.len() > n {
            spare.extend(copy.tracks.pop());
        }
        for (kept, track) in copy.tracks.iter_mut().zip(&self.tracks) {
            kept.clone_from(track);
        }
        for track in &self.tracks[copy.tracks.len()..] {
            let taken = match spare.pop() {
                Some(mut kept) => {
                    kept.clone_from(track);
                    kept
                }
                None => track.clone(),
            };
            copy.tracks.push(taken);
        }
        copy.time = self.time;
        copy.config.tuning = self.config.tuning;
    }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::TAU;

    use super::*;
    use crate::estimator::EstimatorConfig;
    use crate::grid::Pose2;
    use crate::motion::MotionParams;
    use crate::sensor::{coverage, posterior_from_uniform, Detection, SensorParams};

    /// `ids` detected at t = 0 by a sensor that sees the whole field, each at its own place and
    /// heading, then predicted tick by tick to `age`: beliefs that are still spreading.
    fn detected(config: EstimatorConfig, ids: &[usize], age: f64) -> Estimator {
        let grid = config.grid.clone();
        let everywhere = SensorParams {
            range: 200.0,
            angle: TAU,
            ..SensorParams::default()
        };
        let seen = coverage(&grid, &everywhere.cone(Pose2::default()));
        let tracks = ids
            .iter()
            .map(|&id| {
                let i = id as f64;
                let d = Detection {
                    x: -20.0 + 6.0 * i,
                    y: -12.0 + 3.0 * i,
                    yaw: 0.7 * i,
                };
                let likelihood = everywhere.likelihood(&grid, &seen, &d).unwrap();
                Track {
                    id,
                    belief: posterior_from_uniform(&grid, &likelihood, 0.0),
                    confirmed: true,
                }
            })
            .collect();
        let mut est = Estimator::with_tracks(config, 0.0, tracks).unwrap();
        tick_to(&mut est, 0.0, age);
        est
    }

    /// Predicts `est` one tick of dt at a time to `t`, as the node's timer does: ticks at
    /// `origin` + k dt, the ones after the estimator's time and up to `t`.
    fn tick_to(est: &mut Estimator, origin: f64, t: f64) {
        let dt = est.config().dt;
        for k in 1u64.. {
            let tick = origin + k as f64 * dt;
            if tick > t + 1e-9 {
                break;
            }
            est.predict_to(tick);
        }
    }

    fn map_of(est: &Estimator) -> Vec<f64> {
        let mut out = Vec::new();
        est.fused_map(&mut map::Workspace::new(), &mut out);
        out
    }

    fn constant_velocity() -> EstimatorConfig {
        EstimatorConfig {
            motion: MotionParams {
                model: crate::motion::MotionKind::ConstantVelocity,
                ..MotionParams::default()
            },
            ..EstimatorConfig::paper()
        }
    }

    /// With no scan between, the map forecast at T for h (a multiple of dt) is float for float
    /// the map the estimator holds once ticked to T + h, for several horizons at once, under
    /// both motion models, at two dt and with D^c not empty; the estimator's beliefs, clock and counts are
    /// the same before and after. A second forecast from a later T, into the same buffers (the
    /// copy then holds beliefs predicted further than the new ones), is right too.
    #[test]
    fn forecast_maps_are_the_ticked_maps() {
        // dt 0.1 makes T + k dt inexact in binary, so a tick's step is dt give or take a few
        // units in the last place: the stops must be the ticks' own times.
        let tenth = |config| EstimatorConfig { dt: 0.1, ..config };
        for (name, config) in [
            ("roboflag", EstimatorConfig::paper()),
            ("roboflag, dt 0.1", tenth(EstimatorConfig::paper())),
            ("constant velocity, dt 0.1", tenth(constant_velocity())),
        ] {
            let dt = config.dt;
            let est = detected(config, &[1, 3, 4], 1.0);
            let horizons = [dt, 2.0 * dt, 3.0 * dt, 6.0 * dt];
            let mut forecast = Forecast::new(&horizons).unwrap();
            let mut est = est;
            for round in 0..2 {
                let before = (est.tracks().to_vec(), est.time(), est.stats());
                est.forecast(&mut forecast);
                assert_eq!(
                    (est.tracks().to_vec(), est.time(), est.stats()),
                    before,
                    "{name}: the forecast changed the estimator"
                );
                let t = est.time();
                let mut ticked = est.clone();
                for (i, &h) in horizons.iter().enumerate() {
                    tick_to(&mut ticked, t, t + h);
                    assert_eq!(forecast.time(i), t + h);
                    let truth = map_of(&ticked);
                    let predicted = forecast.map(i);
                    assert_eq!(predicted.len(), truth.len());
                    let differ = predicted.iter().zip(&truth).filter(|(a, b)| a != b).count();
                    assert_eq!(differ, 0, "{name}, round {round}, h = {h}: {differ} cells");
                    // The horizons show different maps: the beliefs move.
                    if i > 0 {
                        assert_ne!(forecast.map(i - 1), predicted, "{name}: h = {h}");
                    }
                }
                tick_to(&mut est, t, t + dt);
            }
        }
    }

    /// A forecast follows D as it changes between calls: ids leaving it (their tracks kept as
    /// spares) and entering it again, and the empty D, whose map at T + h is the uniform map
    /// the estimator holds then.
    #[test]
    fn forecast_follows_the_detected_set() {
        let config = EstimatorConfig::paper();
        let dt = config.dt;
        let horizons = [dt, 4.0 * dt];
        let mut forecast = Forecast::new(&horizons).unwrap();
        for ids in [vec![1, 2, 5], vec![2], vec![], vec![3, 6, 7, 8]] {
            let est = detected(config.clone(), &ids, 0.5);
            est.forecast(&mut forecast);
            for (i, &h) in horizons.iter().enumerate() {
                let mut ticked = est.clone();
                tick_to(&mut ticked, est.time(), est.time() + h);
                assert_eq!(forecast.map(i), map_of(&ticked).as_slice(), "{ids:?}, {h}");
            }
        }
    }

    /// The caller's clock sets the stops: with a clock of whole nanoseconds (as the node's),
    /// the forecast equals ticks taken at the times that clock gives, T + k dt rounded to the
    /// nanosecond, which are not T + k dt in f64.
    #[test]
    fn the_callers_clock_gives_the_stops() {
        let config = EstimatorConfig {
            dt: 0.1,
            ..EstimatorConfig::paper()
        };
        let secs = |ns: i64| ns as f64 / 1e9;
        let mut est = detected(config, &[2, 6], 0.0);
        let t_ns = 300_000_000;
        est.predict_to(secs(t_ns));
        let clock = |offset: f64| secs(t_ns + (offset * 1e9).round() as i64);
        let mut forecast = Forecast::new(&[0.3, 0.5]).unwrap();
        est.forecast_at(&mut forecast, clock);
        for (i, ticks) in [3, 5].into_iter().enumerate() {
            let mut ticked = est.clone();
            for k in 1..=ticks {
                ticked.predict_to(secs(t_ns + k * 100_000_000));
            }
            assert_eq!(forecast.time(i), secs(t_ns + ticks * 100_000_000));
            assert_eq!(forecast.map(i), map_of(&ticked).as_slice(), "{ticks} ticks");
        }
    }

    /// A forecast taken a stop at a time gives the whole forecast's maps, though the estimator
    /// takes a scan and ticks on between the stops: the beliefs were copied at the start.
    #[test]
    fn a_forecast_a_stop_at_a_time_ignores_what_follows_its_start() {
        let config = EstimatorConfig::paper();
        let dt = config.dt;
        let mut est = detected(config, &[1, 2], 1.0);
        let horizons = [dt, 3.0 * dt];
        let mut whole = Forecast::new(&horizons).unwrap();
        est.forecast(&mut whole);
        let mut stepped = Forecast::new(&horizons).unwrap();
        let start = est.time();
        est.start_forecast_at(&mut stepped, |offset| start + offset);
        let mut seen = Vec::new();
        loop {
            match stepped.advance() {
                Advance::Done => break,
                Advance::Map(i) => seen.push(i),
                Advance::Predicted => {}
            }
            let t = est.time() + dt;
            let vehicle = Pose2::default();
            let scan = crate::estimator::Scan {
                stamp: t,
                vehicle,
                detections: vec![Detection {
                    x: 5.0,
                    y: 0.0,
                    yaw: 0.0,
                }],
            };
            est.apply_scan(&scan).unwrap();
        }
        assert_eq!(seen, [0, 1]);
        assert!(!stepped.is_pending());
        for i in 0..2 {
            assert_eq!(stepped.map(i), whole.map(i));
            assert_eq!(stepped.time(i), whole.time(i));
        }
    }

    #[test]
    fn bad_horizons_are_refused() {
        assert!(Forecast::new(&[]).is_ok());
        for bad in [
            &[0.0][..],
            &[-1.0],
            &[f64::NAN],
            &[f64::INFINITY],
            &[1.0, 1.0],
            &[2.0, 1.0],
        ] {
            let e = Forecast::new(bad).unwrap_err();
            assert!(e.to_string().contains("horizons"), "{bad:?}: {e}");
        }
    }
}

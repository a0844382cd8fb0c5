//! The estimator: the detected set D and its beliefs, their time, prediction to a stamp, and
//! scans applied through association and the measurement update.
//!
//! One scan, in order (docs/MODEL.md "Association", "Time"):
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
//! Prediction, one step of at most dt (docs/MODEL.md "Time"), for every belief of D: the motion
//! model's step (eq. 2), then the belief's support is trimmed: edge rows and columns of its
//! window are dropped, lightest first, while the mass dropped in the step stays at most
//! [`EstimatorTuning::support_epsilon`] (1e-12 by default); the belief is renormalised and the
//! mass dropped is added to [`ScanStats::trimmed_mass`] and to the obstacle's
//! [`Estimator::trimmed_mass`], so none is lost silently. The motion model grows a window by
//! the step's whole margin (reach rounded up, plus a cell per leg); trimming takes back what the
//! mass did not fill, so a window follows the support rather than its bounding growth.
//!
//! A jump longer than [`EstimatorTuning::max_prediction_horizon`] (60 s by default) is not
//! predicted step by step: every belief of D becomes the model's long-run belief
//! ([`Estimator::long_run_belief`]). Prediction is a Markov kernel P and the long-run belief pi
//! is its fixed point, pi P = pi, so total variation to pi never grows under P:
//! ||b P - pi|| = ||(b - pi) P|| <= ||b - pi||. After the horizon H, every belief is therefore at
//! most TV(b P^(H/dt), pi) from pi for the rest of the jump. On the paper's field the slowest of
//! the starts we tried (corners, wall middles and the centre, headings in and out) is a point
//! mass in a corner heading out of the field: 0.45 from pi after 10 s, 1.2e-2 after 30 s,
//! 6.7e-5 after 60 s, 3.9e-7 after 90 s, 2.3e-9 after 120 s (an e-folding time of about 5.8 s;
//! `tests/estimator_tick.rs` holds it below 2e-4 at 60 s), far below the motion model's own
//! distance from the true dynamics (0.04 in total variation at 3 s and beyond, see
//! [`crate::motion`]). A jump thus costs at most H/dt steps of every belief, or, beyond H, the
//! one-off steps of one belief that compute pi; an absurd stamp (hours ahead) cannot hang the
//! caller, though a jump just under H costs H/dt whole steps (with 8 beliefs on the paper's
//! field about 6 s here, 12 s for H = 120 s). A smaller H bounds that stall more tightly at the
//! price of a looser TV(b P^(H/dt), pi). pi is not the uniform belief the paper gives D^c: the
//! RoboFlag obstacle heads for uniform targets, so pi holds up to 8.7 times the uniform density
//! near the field's centre and 0.003 times it in the corners (0.62 from uniform in total
//! variation on the paper's field).
//!
//! The coarse level. A belief that has spread over metres is massively oversampled on a fine
//! grid (the large benchmark, 32 beliefs at 0.25 m and 72 bins, held 919 MB of mass). Once a
//! fine belief's position deviation along its narrower principal axis reaches
//! [`EstimatorTuning::coarsen_spread`] coarse cells after a prediction step, it is held at the
//! coarse level instead ([`Grid::coarse_level`]: cells of about [`EstimatorTuning::coarse_cell`],
//! 1 m by default, and [`EstimatorTuning::coarse_heading_bins`], 36), block-summed
//! ([`Belief::coarsened`]), and from then on predicted on the coarse grid by a second motion
//! model (the same parameters and dt), trimmed there, and scored and negatively updated there.
//! Everything is exact for the piecewise-constant density a coarse belief stands for:
//! - p_i (eq. 7) uses the likelihood summed into the coarse cells
//!   ([`crate::sensor::Likelihood::coarsened`]), which is eq. 7 against the refined belief, and a
//!   uniform prior still scores the threshold ([`crate::association::score`]);
//! - negative information reads the fine coverage averaged over each block
//!   ([`crate::sensor::Coverage::coarsened`]): the fine update of the refined belief, coarsened
//!   (the cone measured on the coarse cells would resolve its edge f times worse);
//! - a matched or forced detection refines the belief over the likelihood's window first
//!   ([`measurement_update`]); the posterior is a fine belief again;
//! - the map shares each coarse cell's mass evenly among its field cells
//!   ([`crate::map`]), and every belief method taking the field's grid reads it at the belief's
//!   own level ([`Belief::level`]), so callers never pick a grid.
//!
//! The long-run belief is computed at the coarse level when there is one. At the paper's 1 m
//! cells there is no coarse level (f < 2), so nothing changes there. What it costs, against the
//! level off on the paper's field at 0.25 m (`tests/coarse_level.rs`, a detection with sigma_xy
//! 0.5 m coarsened between 1 and 2 s): total variation of the (x, y) marginal on 1 m cells
//! 0.021 at 2 s, 0.016 at 3 s, 0.003 at 5 s, 0.0006 at 10 s (the motion model is 0.04 from the
//! true dynamics there); p_i of a later detection within 12 % just after coarsening, 3 % at
//! 4-5 s, 1 % at 10 s; a seeded RoboFlag run at 0.5 m makes the same matched/new decisions. A
//! spread of 3 cells halves the p_i difference (7 %, TV 0.014 at most) but keeps the beliefs
//! of 2-3 s fine: at the large benchmark scale prediction of all beliefs then costs 2.5 times as
//! much; 2 is the default for that.
//!
//! The phases that touch every belief (prediction, negative information) and the p_i of every
//! obstacle for one detection run across the cores with rayon when the state cells they touch
//! reach [`EstimatorTuning::parallel_min_cells`]; below that the thread hand-off costs more than
//! it saves, and they run on the caller's thread. Each belief is computed the same way on any
//! thread, so the results are bit for bit those of the serial path (`tests/estimator_tick.rs`).
//!
//! Deferred confirmation (`confirm_new_after` = N > 1, the paper's remedy for false alarms,
//! section 4.2), as we read it: a detection declared new starts a *tentative* obstacle (decision
//! [`DecisionKind::Tentative`]). A tentative obstacle is in D like any other (it is scored, can be
//! matched, counts in m and in the map) and becomes confirmed on its N-th detection. If N scans in
//! a row pass without a detection of it, whatever the cone looked at, it is dropped back to D^c:
//! its id is freed and its belief forgotten. Every applied scan counts, so that a false alarm is
//! dropped after N scans however the vehicle moves. N = 1 is the paper: new obstacles are
//! confirmed at once and the decision is [`DecisionKind::New`].

mod forecast;

pub use forecast::{Advance, Forecast};

use std::sync::{Arc, OnceLock};

use rayon::prelude::*;

use crate::association::{
    associate, p_error_matched, p_error_new, score, AssociationSpace, Choice, ErrorProbability,
};
use crate::belief::Belief;
use crate::error::{ConfigError, ScanError};
use crate::grid::{Grid, Level, Pose2, Window};
use crate::map::{self, Footprint, Occupancies};
use crate::motion::{self, MotionModel, MotionParams};
use crate::sensor::{
    coverage, measurement_update, negative_update, posterior_from_uniform, Detection, SensorParams,
};

/// Prediction steps shorter than this (s) only advance the clock: they would move no mass.
const MIN_STEP: f64 = 1e-9;

/// A cell of a p_i or of negative information (a product, a sum, the renormalisation) costs
/// about a fifteenth to a twentieth of a cell of prediction (2.7 ns against 40 to 60 ns with
/// main's motion model, on this machine), so those phases go parallel at this many times
/// `parallel_min_cells`.
const CHEAP_PHASE_FACTOR: usize = 20;

/// The long-run belief is taken as reached when one step of dt changes it by less than this in
/// total variation (at the paper's scale the change then shrinks by about a fifth a step, so
/// what is left to pi is a few times this).
const LONG_RUN_TOLERANCE: f64 = 1e-12;

/// How the estimator spends its work. None of it changes the paper's math beyond the stated
/// epsilon; the defaults suit both the paper's field and a 400 x 400 one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorTuning {
    /// Beliefs' cells a prediction step must touch before it is split across the cores
    /// (default 50 000; `usize::MAX`: never, 0: always, for every phase). The p_i of a detection
    /// (likelihood cells times obstacles), negative information (beliefs' cells) and the fusion
    /// of Map_T with every P_i(c) (field cells times obstacles) go parallel at 20 times as many
    /// cells, for a cell of them costs a twentieth of a predicted one.
    /// 50 000 cells are 2 to 3 ms of prediction with main's motion model, against a hand-off
    /// of some microseconds and the pool's spinning afterwards (up to a millisecond of CPU);
    /// with the second core free, 8 beliefs of 1 000 cells each predict 1.9 times faster on two
    /// threads (`examples/estimator_scale.rs`).
    pub parallel_min_cells: usize,
    /// Most probability mass a belief's support trimming may drop per prediction step
    /// (default 1e-12; 0 disables trimming). At most 1e-6.
    pub support_epsilon: f64,
    /// Longest jump (s) predicted step by step (default 60 s); a longer one makes every belief
    /// the model's long-run belief. See the module docs for why that is sound.
    pub max_prediction_horizon: f64,
    /// Side (m) of the coarse level's cells (default 1.0, the paper's cell; 0 turns the level
    /// off). The cells are f x f of the field's, f the largest integer up to
    /// `coarse_cell / resolution` dividing both cell counts; with f < 2 there is no coarse level,
    /// so a field of 1 m cells (the paper's) is untouched. See the module docs.
    pub coarse_cell: f64,
    /// Fewest heading bins of the coarse level (default 36, at least 4): the field's bins are
    /// pooled h at a time, h the largest divisor of `heading_bins` leaving at least this many.
    pub coarse_heading_bins: usize,
    /// Position spread (in coarse cells) from which a belief is held at the coarse level: the
    /// standard deviation along its narrower principal axis (default 2, chosen by measurement,
    /// see the module docs; at least 0.5).
    pub coarsen_spread: f64,
}

impl Default for EstimatorTuning {
    fn default() -> Self {
        Self {
            parallel_min_cells: 50_000,
            support_epsilon: 1e-12,
            max_prediction_horizon: 60.0,
            coarse_cell: 1.0,
            coarse_heading_bins: 36,
            coarsen_spread: 2.0,
        }
    }
}

impl EstimatorTuning {
    /// Checks the numbers: the epsilon finite in [0, 1e-6], the horizon finite and positive, the
    /// coarse cell finite and not negative, at least 4 coarse heading bins, the coarsening
    /// spread finite and at least 0.5 coarse cells.
    pub fn validate(&self) -> Result<(), ConfigError> {
        ConfigError::require_in("support_epsilon", self.support_epsilon, 0.0, 1e-6)?;
        ConfigError::require_in("coarse_cell", self.coarse_cell, 0.0, f64::INFINITY)?;
        ConfigError::require_in(
            "coarse_heading_bins",
            self.coarse_heading_bins as f64,
            4.0,
            f64::INFINITY,
        )?;
        ConfigError::require_in("coarsen_spread", self.coarsen_spread, 0.5, f64::INFINITY)?;
        let horizon = self.max_prediction_horizon;
        if !horizon.is_finite() {
            return Err(ConfigError::NotFinite {
                name: "max_prediction_horizon",
                value: horizon,
            });
        }
        if horizon <= 0.0 {
            return Err(ConfigError::NotPositive {
                name: "max_prediction_horizon",
                value: horizon,
            });
        }
        Ok(())
    }
}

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

    /// Checks every number, naming the parameter of docs/INTERFACE.md that is wrong. The grid is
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
            ConfigError::require_in(name, value, 0.0, f64::INFINITY)?;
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

/// What the estimator has done: the scans it applied (refused scans are the caller's to count:
/// refusing leaves the state untouched) and its predictions.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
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
    /// Prediction steps taken, one belief one step (those computing the long-run belief
    /// included).
    pub prediction_steps: u64,
    /// Prediction steps after which a belief's window was trimmed.
    pub support_trims: u64,
    /// Probability mass dropped by support trimming, summed over every belief and step (each
    /// step's share taken of a belief of mass 1, before it was renormalised).
    pub trimmed_mass: f64,
    /// Jumps longer than `max_prediction_horizon` that made every belief the long-run belief.
    pub long_run_jumps: u64,
    /// Beliefs moved to the coarse level after a prediction step.
    pub coarsened: u64,
    /// Coarse beliefs refined to the field's level by a detection (matched or forced).
    pub refined: u64,
}

/// The estimator state: D with its beliefs, D^c implicit and uniform.
///
/// Cloning copies every belief (the motion model is shared): a snapshot to replay from.
#[derive(Clone)]
pub struct Estimator {
    config: EstimatorConfig,
    motion: Arc<dyn MotionModel>,
    /// The coarse level, when the tuning and the grid give one.
    coarse: Option<CoarseLevel>,
    footprint: Option<Footprint>,
    time: f64,
    /// D, sorted by id.
    tracks: Vec<Track>,
    /// Sightings of obstacle id at index id - 1 (meaningful while id is in D).
    sightings: Vec<Sightings>,
    /// Mass trimmed from obstacle id's support since it entered D, at index id - 1.
    trimmed: Vec<f64>,
    stats: ScanStats,
    tuning: EstimatorTuning,
    /// The model's long-run belief, computed on first need.
    long_run: Option<Arc<Belief>>,
    /// Buffers reused from tick to tick, so that a tick allocates as little as it can.
    work: Work,
    /// One motion workspace per worker of the prediction step: the tracks are split into as
    /// many chunks, each predicted with its own (serially too, so each serves the same beliefs
    /// either way).
    prediction_work: Vec<motion::Workspace>,
    /// P_u(c) of an undetected obstacle (it depends only on the grid and the footprint),
    /// computed on first need and shared by every undetected id's field.
    undetected_occupancy: OnceLock<Arc<[f64]>>,
}

/// The coarse level of the field's grid and the motion model built for it (same parameters and
/// dt as the field's).
#[derive(Clone)]
struct CoarseLevel {
    level: Level,
    grid: Grid,
    motion: Arc<dyn MotionModel>,
}

/// The estimator's reusable buffers; their contents never outlive a call.
#[derive(Debug, Default)]
struct Work {
    /// Mass trimmed from each track in the current step (`None`: window kept), by position in
    /// `tracks`.
    trimmed: Vec<Option<f64>>,
    /// The scan's usable detections, by index in the scan.
    usable: Vec<usize>,
    /// p_i rows, one per usable detection (only the first `usable.len()` are meaningful).
    rows: Vec<Vec<f64>>,
    /// Score vectors of decisions no longer in use, for the next scan's decisions.
    spare_scores: Vec<Vec<(usize, f64)>>,
    /// Reason strings of decisions no longer in use, likewise.
    spare_reasons: Vec<String>,
    /// Whether each track was detected in the scan, by position in `tracks`.
    detected: Vec<bool>,
    /// New obstacles of the scan.
    new_tracks: Vec<Track>,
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
        let motion = Arc::from(motion::build(&config.grid, &config.motion, config.dt)?);
        let footprint = Footprint::disc(&config.grid, config.obstacle_radius);
        let tuning = EstimatorTuning::default();
        let coarse = coarse_level(&config, &tuning)?;
        let l = config.obstacle_count;
        Ok(Self {
            sightings: vec![Sightings::default(); l],
            trimmed: vec![0.0; l],
            config,
            motion,
            coarse,
            footprint,
            time: start,
            tracks: Vec::with_capacity(l),
            stats: ScanStats::default(),
            tuning,
            long_run: None,
            work: Work {
                trimmed: Vec::with_capacity(l),
                detected: Vec::with_capacity(l),
                new_tracks: Vec::with_capacity(l),
                ..Work::default()
            },
            prediction_work: Vec::new(),
            undetected_occupancy: OnceLock::new(),
        })
    }

    /// An estimator whose detected set D is `tracks` at time `time` (s), every other obstacle
    /// undetected: a state saved or built elsewhere (benchmarks, replays), loaded as it is.
    ///
    /// Each track counts as detected (a confirmed one as often as confirmation needs, a
    /// tentative one once) and missed in no scan since; every belief is taken to hold for
    /// `time`. Refused (`Invalid`, naming `tracks`) when an id is outside 1..=l or held
    /// twice, or a belief does not fit the grid (heading bins, window) or has no mass.
    pub fn with_tracks(
        config: EstimatorConfig,
        time: f64,
        mut tracks: Vec<Track>,
    ) -> Result<Self, ConfigError> {
        let mut estimator = Self::new(config, time)?;
        let grid = &estimator.config.grid;
        let invalid = |reason: String| ConfigError::Invalid {
            name: "tracks",
            reason,
        };
        tracks.sort_unstable_by_key(|t| t.id);
        for (i, track) in tracks.iter().enumerate() {
            let (id, b) = (track.id, &track.belief);
            if !(1..=estimator.config.obstacle_count).contains(&id) {
                return Err(invalid(format!(
                    "Obstacle id {id} is not in 1..={}",
                    estimator.config.obstacle_count
                )));
            }
            if i > 0 && tracks[i - 1].id == id {
                return Err(invalid(format!("Obstacle id {id} is given twice")));
            }
            let w = b.window();
            let level_known = b.level().is_fine() || Some(b.level()) == estimator.coarse_level();
            let own = if level_known {
                b.own_grid(grid)
            } else {
                grid.clone()
            };
            if !level_known
                || b.heading_bins() != own.heading_bins
                || w.nx == 0
                || w.ny == 0
                || w.x1() > own.nx
                || w.y1() > own.ny
            {
                return Err(invalid(format!(
                    "Obstacle {id}'s belief ({w:?}, {} heading bins, {:?}) does not fit the grid",
                    b.heading_bins(),
                    b.level()
                )));
            }
            let total = b.total();
            if !(total.is_finite() && total > 0.0) {
                return Err(invalid(format!(
                    "Obstacle {id}'s belief has no mass (total {total})"
                )));
            }
        }
        let confirm_after = estimator.config.confirm_new_after;
        for track in &mut tracks {
            track.belief.time = time;
            estimator.sightings[track.id - 1] = Sightings {
                detections: if track.confirmed { confirm_after } else { 1 },
                missed: 0,
            };
        }
        estimator.tracks.extend(tracks);
        Ok(estimator)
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

    /// Counts of what the estimator has done (scans, prediction, support trimming).
    pub fn stats(&self) -> ScanStats {
        self.stats
    }

    /// Mass trimmed from obstacle `id`'s support since it entered D (see the module docs),
    /// while it is in D.
    pub fn trimmed_mass(&self, id: usize) -> Option<f64> {
        self.track(id).map(|t| self.trimmed[t.id - 1])
    }

    /// How the work is spent.
    pub fn tuning(&self) -> EstimatorTuning {
        self.tuning
    }

    /// Sets how the work is spent, checked first ([`EstimatorTuning::validate`]); a cached
    /// long-run belief is kept (it does not depend on the tuning but for its step count) unless
    /// the coarse level changes. Then every coarse belief is refined to the field's level over
    /// its whole support (mass conserved to rounding; the next prediction steps coarsen it again
    /// at the new level if it is spread enough), and the long-run belief is computed afresh.
    pub fn set_tuning(&mut self, tuning: EstimatorTuning) -> Result<(), ConfigError> {
        tuning.validate()?;
        let coarse = coarse_level(&self.config, &tuning)?;
        let level = |c: &Option<CoarseLevel>| c.as_ref().map(|c| c.level);
        if level(&coarse) != level(&self.coarse) {
            for track in &mut self.tracks {
                let b = &track.belief;
                if !b.level().is_fine() {
                    track.belief = b
                        .refined(b.window().refined(b.level()))
                        .expect("a belief's support overlaps itself");
                }
            }
            self.long_run = None;
            self.coarse = coarse;
        }
        self.tuning = tuning;
        Ok(())
    }

    /// The coarse level beliefs are moved to once spread (see the module docs), or `None` when
    /// the tuning or the grid gives none. Each belief says which level it is held at
    /// ([`Belief::level`]) and reads the field's grid at it, so a caller passes
    /// [`Estimator::grid`] to every belief method whatever its level.
    pub fn coarse_level(&self) -> Option<Level> {
        self.coarse.as_ref().map(|c| c.level)
    }

    /// The grid of the coarse level, when there is one ([`Grid::coarsened`]).
    pub fn coarse_grid(&self) -> Option<&Grid> {
        self.coarse.as_ref().map(|c| &c.grid)
    }

    /// The motion model in use.
    pub fn motion(&self) -> &dyn MotionModel {
        self.motion.as_ref()
    }

    /// The model's long-run belief pi over the whole field: where an obstacle of D is believed
    /// to be after a jump longer than `max_prediction_horizon` (see the module docs).
    ///
    /// Computed once, on first need, by predicting the uniform belief in steps of dt until one
    /// step changes it by less than 1e-12 in total variation, or for at most twice
    /// `max_prediction_horizon`: at the paper's scale 134 steps, 0.6 s on this machine. It is
    /// held at the coarse level when there is one: on a 400 x 400 field of 0.25 m, 72 bins, the
    /// 240 steps of the default cap (120 s) on 1 m cells and 36 bins take 0.9 s here (160 s at
    /// the field's level, the last step changing it by 2.8e-11). Call it at start to take that
    /// cost before the first tick.
    pub fn long_run_belief(&mut self) -> &Belief {
        if self.long_run.is_none() {
            let (grid, motion, level) = match &self.coarse {
                Some(c) => (&c.grid, &c.motion, c.level),
                None => (&self.config.grid, &self.motion, Level::FINE),
            };
            let dt = self.config.dt;
            let max_steps = (2.0 * self.tuning.max_prediction_horizon / dt)
                .ceil()
                .max(1.0) as usize;
            let mut belief = Belief::uniform_at(&self.config.grid, level, 0.0);
            let mut previous = Vec::with_capacity(belief.mass().len());
            let mut work = motion::Workspace::new();
            for _ in 0..max_steps {
                previous.clear();
                previous.extend_from_slice(belief.mass());
                motion.predict(grid, &mut belief, dt, &mut work);
                self.stats.prediction_steps += 1;
                // The uniform belief's window is the field, and stays it: cell by cell.
                let change: f64 = belief
                    .mass()
                    .iter()
                    .zip(&previous)
                    .map(|(b, p)| (b - p).abs())
                    .sum();
                if 0.5 * change < LONG_RUN_TOLERANCE {
                    break;
                }
            }
            self.long_run = Some(Arc::new(belief));
        }
        self.long_run.as_deref().expect("computed above")
    }

    /// Predicts every belief to `t` in steps of at most dt; earlier `t` does nothing.
    ///
    /// The steps are dt long but the last, which is what remains (a step under 1 ns only moves
    /// the clock); each is followed by the support trimming of the module docs. A jump longer
    /// than `max_prediction_horizon` makes every belief the long-run belief instead. D^c needs
    /// no prediction: its obstacles stay uniform. A non-finite `t` does nothing.
    pub fn predict_to(&mut self, t: f64) {
        if !t.is_finite() || t <= self.time {
            return;
        }
        let jump = t - self.time;
        if jump > self.tuning.max_prediction_horizon {
            if !self.tracks.is_empty() {
                self.long_run_belief();
                let long_run = self.long_run.clone().expect("computed above");
                for track in &mut self.tracks {
                    track.belief.clone_from(&long_run);
                }
                self.stats.long_run_jumps += 1;
            }
        } else {
            let dt = self.config.dt;
            let mut remaining = jump;
            while remaining >= MIN_STEP {
                let tau = remaining.min(dt);
                self.predict_step(tau);
                remaining -= tau;
            }
        }
        // Set the clock exactly, not as a sum of steps that rounds.
        self.time = t;
        for track in &mut self.tracks {
            track.belief.time = t;
        }
    }

    /// One prediction step of `tau` (s) of every belief, each followed by its support trimming
    /// and, for a fine belief spread enough, its coarsening. Each belief is predicted by the
    /// model of its own level.
    fn predict_step(&mut self, tau: f64) {
        let cells: usize = self.tracks.iter().map(|t| t.belief.mass().len()).sum();
        let parallel = worth_splitting(cells, self.tuning.parallel_min_cells);
        let (grid, motion, epsilon) = (
            &self.config.grid,
            self.motion.as_ref(),
            self.tuning.support_epsilon,
        );
        let coarse = self.coarse.as_ref();
        let spread = coarse.map(|c| self.tuning.coarsen_spread * c.grid.resolution);
        let trimmed = &mut self.work.trimmed;
        trimmed.clear();
        trimmed.resize(self.tracks.len(), None);
        // One chunk of tracks per worker, each with a motion workspace of its own.
        let workers = rayon::current_num_threads().max(1);
        if self.prediction_work.len() < workers {
            self.prediction_work
                .resize_with(workers, motion::Workspace::new);
        }
        let chunk = self.tracks.len().div_ceil(workers).max(1);
        let step = |(track, trimmed): (&mut Track, &mut Option<f64>),
                    work: &mut motion::Workspace|
         -> bool {
            let belief = &mut track.belief;
            let fine = belief.level().is_fine();
            let (own_grid, own_motion) = match coarse {
                Some(c) if !fine => (&c.grid, c.motion.as_ref()),
                _ => (grid, motion),
            };
            own_motion.predict(own_grid, belief, tau, work);
            *trimmed = trim_support(belief, epsilon);
            match (coarse, spread) {
                (Some(c), Some(spread)) if fine && spread_at_least(belief, grid, spread) => {
                    *belief = belief.coarsened(c.level);
                    true
                }
                _ => false,
            }
        };
        type Chunk<'a> = (
            (&'a mut [Track], &'a mut [Option<f64>]),
            &'a mut motion::Workspace,
        );
        let step_chunk = |((tracks, trimmed), work): Chunk<'_>| -> usize {
            let each = tracks.iter_mut().zip(trimmed.iter_mut());
            each.map(|t| step(t, work)).filter(|&c| c).count()
        };
        let work = &mut self.prediction_work[..workers];
        let coarsened: usize = if parallel {
            self.tracks
                .par_chunks_mut(chunk)
                .zip(trimmed.par_chunks_mut(chunk))
                .zip(work.par_iter_mut())
                .map(step_chunk)
                .sum()
        } else {
            self.tracks
                .chunks_mut(chunk)
                .zip(trimmed.chunks_mut(chunk))
                .zip(work.iter_mut())
                .map(step_chunk)
                .sum()
        };
        self.stats.coarsened += coarsened as u64;
        // In track order, whatever thread trimmed what: the sums are the serial ones.
        for (track, &mass) in self.tracks.iter().zip(trimmed.iter()) {
            if let Some(mass) = mass {
                self.trimmed[track.id - 1] += mass;
                self.stats.trimmed_mass += mass;
                self.stats.support_trims += 1;
            }
        }
        self.stats.prediction_steps += self.tracks.len() as u64;
    }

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

    /// Map_T (eq. 3) over the field, `[iy][ix]`, into `out`, in the caller's workspace
    /// ([`map::fused_map_with`]): no allocation once `work` and `out` have grown.
    pub fn fused_map(&self, work: &mut map::Workspace, out: &mut Vec<f64>) {
        let beliefs = self.tracks.iter().map(|t| &t.belief);
        let (grid, undetected, footprint) = (
            &self.config.grid,
            self.undetected(),
            self.footprint.as_ref(),
        );
        map::fused_map_with(grid, beliefs, undetected, footprint, work, out)
    }

    /// Map_T into `out` (as [`Estimator::fused_map`], in the caller's workspace `work`) and, in
    /// the same pass over the beliefs, P_i(c) of every obstacle id into `occupancy` (as
    /// [`Estimator::occupancy`] gives them; the undetected ids share one P_u(c)): what a node
    /// that publishes the map and every obstacle's occupancy needs, reading each belief once.
    /// Split across the cores (the same values) when the detected obstacles' fields hold at
    /// least 20 times [`EstimatorTuning::parallel_min_cells`] cells, a cheap phase's threshold.
    pub fn fused_map_and_occupancy(
        &self,
        work: &mut map::Workspace,
        out: &mut Vec<f64>,
        occupancy: &mut Occupancies,
    ) {
        let grid = &self.config.grid;
        // A fused cell costs about what a cheap phase's does: a sum over its heading layers and
        // a write of each obstacle's field.
        let parallel = worth_splitting(
            self.tracks.len() * grid.cells_xy(),
            self.tuning
                .parallel_min_cells
                .saturating_mul(CHEAP_PHASE_FACTOR),
        );
        map::fused_map_and_occupancy(
            grid,
            self.tracks.iter().map(|t| &t.belief),
            self.undetected(),
            self.footprint.as_ref(),
            work,
            out,
            &mut occupancy.by_track,
            parallel,
        );
        let slot = &mut occupancy.slot;
        slot.clear();
        slot.resize(self.config.obstacle_count, None);
        for (j, track) in self.tracks.iter().enumerate() {
            slot[track.id - 1] = Some(j);
        }
        occupancy.undetected = Arc::clone(self.undetected_occupancy());
    }

    /// P_u(c) of an undetected obstacle, computed on first need.
    fn undetected_occupancy(&self) -> &Arc<[f64]> {
        self.undetected_occupancy.get_or_init(|| {
            map::undetected_occupancy(&self.config.grid, self.footprint.as_ref()).into()
        })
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
            None => self.undetected_occupancy().to_vec(),
        }
    }
}

impl Clone for Work {
    /// Empty buffers of the same capacities: a clone allocates its buffers once, here, not in
    /// its first ticks.
    fn clone(&self) -> Self {
        let rows = |rows: &[Vec<f64>]| {
            rows.iter()
                .map(|r| Vec::with_capacity(r.capacity()))
                .collect()
        };
        Self {
            trimmed: Vec::with_capacity(self.trimmed.capacity()),
            usable: Vec::with_capacity(self.usable.capacity()),
            rows: rows(&self.rows),
            spare_scores: self
                .spare_scores
                .iter()
                .map(|s| Vec::with_capacity(s.capacity()))
                .collect(),
            spare_reasons: self
                .spare_reasons
                .iter()
                .map(|s| String::with_capacity(s.capacity()))
                .collect(),
            detected: Vec::with_capacity(self.detected.capacity()),
            new_tracks: Vec::with_capacity(self.new_tracks.capacity()),
        }
    }
}

/// Whether a phase touching `cells` cells is worth splitting across the cores, at `threshold`
/// (and there is more than one).
pub fn worth_splitting(cells: usize, threshold: usize) -> bool {
    cells >= threshold && rayon::current_num_threads() > 1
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

/// Which edge line of a window.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Edge {
    Bottom,
    Top,
    Left,
    Right,
}

/// Support trimming (see the module docs): drops edge rows and columns of `belief`'s window,
/// lightest first, while the mass dropped stays at most `budget`, and renormalises. Returns the
/// mass dropped (a share of the belief's mass before), or `None` when the window is kept.
///
/// Each candidate line's mass is summed only until it exceeds what is left of the budget, so a
/// belief with mass on its edges (every belief that has spread to the walls) costs a few reads
/// per heading layer.
fn trim_support(belief: &mut Belief, budget: f64) -> Option<f64> {
    if budget <= 0.0 {
        return None;
    }
    let window = belief.window();
    let (nx, layer) = (window.nx, window.cells());
    let bins = belief.heading_bins();
    let mass = belief.mass();
    // Mass of the line at `edge` of the extent [x0, x1) x [y0, y1) (window-local), or `None`
    // once it exceeds `limit`.
    let line = |edge: Edge, (x0, x1, y0, y1): (usize, usize, usize, usize), limit: f64| {
        let mut sum = 0.0;
        for k in 0..bins {
            let layer = &mass[k * layer..(k + 1) * layer];
            sum += match edge {
                Edge::Bottom | Edge::Top => {
                    let iy = if edge == Edge::Bottom { y0 } else { y1 - 1 };
                    layer[iy * nx + x0..iy * nx + x1].iter().sum::<f64>()
                }
                Edge::Left | Edge::Right => {
                    let ix = if edge == Edge::Left { x0 } else { x1 - 1 };
                    (y0..y1).map(|iy| layer[iy * nx + ix]).sum::<f64>()
                }
            };
            if sum > limit {
                return None;
            }
        }
        Some(sum)
    };
    let mut extent = (0, nx, 0, window.ny);
    let mut dropped = 0.0;
    loop {
        let left = budget - dropped;
        let (x0, x1, y0, y1) = extent;
        let mut edges = [None; 4];
        if y1 - y0 > 1 {
            edges[0] = line(Edge::Bottom, extent, left).map(|m| (Edge::Bottom, m));
            edges[1] = line(Edge::Top, extent, left).map(|m| (Edge::Top, m));
        }
        if x1 - x0 > 1 {
            edges[2] = line(Edge::Left, extent, left).map(|m| (Edge::Left, m));
            edges[3] = line(Edge::Right, extent, left).map(|m| (Edge::Right, m));
        }
        // The lightest; the first in the order above on a tie.
        let Some((edge, m)) =
            edges
                .into_iter()
                .flatten()
                .fold(None, |best: Option<(Edge, f64)>, e| match best {
                    Some(b) if b.1 <= e.1 => Some(b),
                    _ => Some(e),
                })
        else {
            break;
        };
        dropped += m;
        match edge {
            Edge::Bottom => extent.2 += 1,
            Edge::Top => extent.3 -= 1,
            Edge::Left => extent.0 += 1,
            Edge::Right => extent.1 -= 1,
        }
    }
    let (x0, x1, y0, y1) = extent;
    if (x0, x1, y0, y1) == (0, nx, 0, window.ny) {
        return None;
    }
    let kept = Window {
        x0: window.x0 + x0,
        y0: window.y0 + y0,
        nx: x1 - x0,
        ny: y1 - y0,
    };
    // Refused (belief untouched) only if nothing would be left, which a budget below the
    // belief's mass rules out; then nothing was dropped.
    belief.restrict_to(kept).ok().map(|()| dropped)
}

/// The coarse level `tuning` gives `config`'s grid, with its motion model, or `None`.
fn coarse_level(
    config: &EstimatorConfig,
    tuning: &EstimatorTuning,
) -> Result<Option<CoarseLevel>, ConfigError> {
    let level = config
        .grid
        .coarse_level(tuning.coarse_cell, tuning.coarse_heading_bins);
    if level.is_fine() {
        return Ok(None);
    }
    let grid = config.grid.coarsened(level);
    let motion = Arc::from(motion::build(&grid, &config.motion, config.dt)?);
    Ok(Some(CoarseLevel {
        level,
        grid,
        motion,
    }))
}

/// Whether `belief`'s position spreads at least `spread` (m, a standard deviation) along its
/// narrower principal axis. A window narrower than twice that cannot (no distribution on an
/// interval of length a has a deviation above a/2), so most fresh beliefs cost no moments.
fn spread_at_least(belief: &Belief, grid: &Grid, spread: f64) -> bool {
    let w = belief.window();
    let res = belief.own_grid(grid).resolution;
    if (w.nx.min(w.ny) as f64) * res < 2.0 * spread {
        return false;
    }
    let (_, [[xx, xy], [_, yy]]) = belief.position_moments(grid);
    let half = 0.5 * (xx - yy);
    let smaller = 0.5 * (xx + yy) - half.hypot(xy);
    smaller >= spread * spread
}

/// The lowest id in 1..=l held neither by D nor by an obstacle added in this scan.
fn lowest_free_id(l: usize, tracks: &[Track], added: &[Track]) -> Option<usize> {
    (1..=l).find(|id| !tracks.iter().chain(added).any(|t| t.id == *id))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Cell;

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

    #[test]
    fn bad_tuning_is_refused_naming_the_number() {
        let mut est = Estimator::new(EstimatorConfig::paper(), 0.0).unwrap();
        let bad = |change: fn(&mut EstimatorTuning)| {
            let mut t = EstimatorTuning::default();
            change(&mut t);
            t.validate().unwrap_err()
        };
        assert!(matches!(
            bad(|t| t.support_epsilon = 1e-3),
            ConfigError::OutOfRange {
                name: "support_epsilon",
                ..
            }
        ));
        assert!(matches!(
            bad(|t| t.support_epsilon = f64::NAN),
            ConfigError::NotFinite { .. }
        ));
        assert!(matches!(
            bad(|t| t.max_prediction_horizon = 0.0),
            ConfigError::NotPositive {
                name: "max_prediction_horizon",
                ..
            }
        ));
        let wrong = EstimatorTuning {
            max_prediction_horizon: f64::INFINITY,
            ..EstimatorTuning::default()
        };
        assert!(est.set_tuning(wrong).is_err());
        assert_eq!(est.tuning(), EstimatorTuning::default());
    }

    /// The map pass gives each detected id its own field and every undetected id the one
    /// shared P_u(c), each equal to `occupancy(id)`; a buffer reused from a call with other
    /// tracks holds nothing stale.
    #[test]
    fn occupancies_hold_every_id_and_share_the_undetected_field() {
        // A belief uniform over a 4 x 4 corner of the field: P_i(c) unlike P_u(c).
        let corner = Grid::new(4.0, 4.0, 0.0, 0.0, 1.0, 36).unwrap();
        let fresh = |id| Track {
            id,
            belief: Belief::uniform(&corner, 2.0),
            confirmed: true,
        };
        let mut occupancy = Occupancies::new();
        let (mut work, mut map) = (map::Workspace::new(), Vec::new());
        for ids in [vec![2, 5], vec![1, 5, 8], vec![]] {
            let tracks = ids.iter().map(|&id| fresh(id)).collect();
            let est = Estimator::with_tracks(EstimatorConfig::paper(), 2.0, tracks).unwrap();
            est.fused_map_and_occupancy(&mut work, &mut map, &mut occupancy);
            assert_eq!(occupancy.len(), 8);
            for id in 1..=8 {
                assert_eq!(
                    occupancy.of(id),
                    est.occupancy(id),
                    "obstacle {id} of {ids:?}"
                );
                assert_eq!(occupancy.is_undetected(id), !ids.contains(&id));
            }
            let shared: Vec<*const f64> = (1..=8)
                .filter(|&id| occupancy.is_undetected(id))
                .map(|id| occupancy.of(id).as_ptr())
                .collect();
            assert!(
                shared.windows(2).all(|w| w[0] == w[1]),
                "one P_u(c) for all"
            );
            assert_eq!(occupancy.iter().count(), 8);
        }
    }

    #[test]
    fn tracks_that_do_not_fit_are_refused() {
        let g = Grid::paper();
        let track = |id| Track {
            id,
            belief: Belief::uniform(&g, 0.0),
            confirmed: true,
        };
        let load = |tracks| Estimator::with_tracks(EstimatorConfig::paper(), 2.0, tracks);
        let est = load(vec![track(3), track(1)]).unwrap();
        assert_eq!(
            est.tracks().iter().map(|t| t.id).collect::<Vec<_>>(),
            [1, 3]
        );
        assert_eq!((est.undetected(), est.tracks()[0].belief.time), (6, 2.0));
        assert!(load(vec![track(2), track(2)]).is_err());
        assert!(load(vec![track(9)]).is_err());
        let small = Grid::new(4.0, 4.0, 0.0, 0.0, 1.0, 36).unwrap();
        let foreign = Track {
            id: 1,
            belief: Belief::uniform(&small, 0.0),
            confirmed: true,
        };
        // A 4 x 4 window fits the paper's grid; 8 heading bins do not.
        assert!(load(vec![foreign]).is_ok());
        let coarse = Grid::new(4.0, 4.0, 0.0, 0.0, 1.0, 8).unwrap();
        let foreign = Track {
            id: 1,
            belief: Belief::uniform(&coarse, 0.0),
            confirmed: true,
        };
        assert!(matches!(
            load(vec![foreign]),
            Err(ConfigError::Invalid { name: "tracks", .. })
        ));
    }

    /// A 4 x 3 window, 4 heading bins; mass (per cell, all in bin 1) by hand:
    /// top row 1e-13 each (4e-13 in all), left column below it 3e-13 each (6e-13), the rest
    /// shares what is left. With a budget of 1e-12 the top row goes first (4e-13), then the
    /// left column's two remaining cells (6e-13): 1e-12 in all, exactly the budget; the next
    /// lightest line holds far more.
    #[test]
    fn trimming_drops_the_lightest_edges_within_the_budget() {
        let w = Window {
            x0: 5,
            y0: 7,
            nx: 4,
            ny: 3,
        };
        let mut layer = vec![0.0; 12];
        for ix in 0..4 {
            layer[2 * 4 + ix] = 1e-13;
        }
        layer[0] = 3e-13;
        layer[4] = 3e-13;
        let rest = (1.0 - 1e-12) / 6.0;
        for i in [1, 2, 3, 5, 6, 7] {
            layer[i] = rest;
        }
        let mut mass = vec![0.0; 48];
        mass[12..24].copy_from_slice(&layer);
        // from_mass normalises, which moves no cell's value by more than rounding here.
        let mut b = Belief::from_mass(w, 4, mass, 0.0).unwrap();
        let before = b.clone();
        let dropped = trim_support(&mut b, 1e-12).expect("trimmed");
        assert!((dropped - 1e-12).abs() < 1e-27, "{dropped:e}");
        assert_eq!(
            b.window(),
            Window {
                x0: 6,
                y0: 7,
                nx: 3,
                ny: 2
            }
        );
        assert!((b.total() - 1.0).abs() < 1e-15);
        let kept = 1.0 - dropped;
        assert!((b.get(1, Cell::new(6, 7)) - before.get(1, Cell::new(6, 7)) / kept).abs() < 1e-16);
        // A smaller budget keeps the left column (6e-13 does not fit after the top row).
        let mut c = before.clone();
        let dropped = trim_support(&mut c, 9e-13).expect("trimmed");
        assert!((dropped - 4e-13).abs() < 1e-27);
        assert_eq!(c.window(), Window { ny: 2, ..w });
        // No budget, or mass on every edge: untouched.
        let mut d = before.clone();
        assert_eq!(trim_support(&mut d, 0.0), None);
        assert_eq!(trim_support(&mut d, 1e-14), None);
        assert_eq!(d, before);
    }
}

//! The estimator: the detected set D and its beliefs, their time, prediction to a stamp, and
//! scans applied through association and the measurement update.
//!
//! STUB: the API is fixed; the bodies are being written.

use crate::association::AssociationSpace;
use crate::belief::Belief;
use crate::error::{ConfigError, ScanError};
use crate::grid::{Grid, Pose2};
use crate::motion::MotionParams;
use crate::sensor::{Detection, SensorParams};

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
    /// default 1 = the paper: at once).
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
    /// k = argmax over D of p_i; `None` when D was empty.
    pub best: Option<usize>,
    /// p_k (0 when D was empty).
    pub p_best: f64,
    /// (id, p_i) for every i in D before the scan, by id.
    pub scores: Vec<(usize, f64)>,
    /// m = |D| before the scan.
    pub detected_before: usize,
    /// P(error): eq. 10 (matched, forced) or eq. 11 (new, tentative); NaN when rejected.
    pub p_error: f64,
    /// Eq. 9's bounds, for matched and forced.
    pub p_error_bounds: Option<(f64, f64)>,
    /// Why a detection was rejected.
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

/// The estimator state: D with its beliefs, D^c implicit and uniform.
pub struct Estimator {
    _private: (),
}

impl Estimator {
    /// An estimator with every obstacle undetected at time `start` (s).
    pub fn new(config: EstimatorConfig, start: f64) -> Result<Self, ConfigError> {
        let _ = (config, start);
        todo!("Estimator::new")
    }

    /// The configuration it was built from.
    pub fn config(&self) -> &EstimatorConfig {
        todo!("Estimator::config")
    }

    /// The grid.
    pub fn grid(&self) -> &Grid {
        &self.config().grid
    }

    /// The time the beliefs hold for (s).
    pub fn time(&self) -> f64 {
        todo!("Estimator::time")
    }

    /// The detected obstacles D (confirmed and tentative), by id.
    pub fn tracks(&self) -> &[Track] {
        todo!("Estimator::tracks")
    }

    /// Predicts every belief to `t` in steps of at most dt; earlier `t` does nothing.
    pub fn predict_to(&mut self, t: f64) {
        let _ = t;
        todo!("Estimator::predict_to")
    }

    /// Predicts to the scan's stamp, associates its detections and applies them, then the
    /// negative information. Refused whole (state untouched) when not finite or too old.
    pub fn apply_scan(&mut self, scan: &Scan) -> Result<Vec<Decision>, ScanError> {
        let _ = scan;
        todo!("Estimator::apply_scan")
    }

    /// Map_T (eq. 3) over the field, `[iy][ix]`, into `out`.
    pub fn fused_map(&self, out: &mut Vec<f64>) {
        let _ = out;
        todo!("Estimator::fused_map")
    }

    /// P_i(c) of obstacle `id` (1..=l) over the field; uniform for an undetected id.
    pub fn occupancy(&self, id: usize) -> Vec<f64> {
        let _ = id;
        todo!("Estimator::occupancy")
    }
}

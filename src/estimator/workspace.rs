//! [`Workspace`]: every buffer the estimator reuses from call to call, in plain sight.

use super::predict::Assignment;
use super::scan::PendingScan;
use super::Track;
use crate::motion;

/// The buffers of prediction and of the scan update, owned by the estimator; their contents
/// never outlive a call, so that a steady tick allocates nothing.
#[derive(Debug, Default)]
pub(crate) struct Workspace {
    /// What a prediction step reuses.
    pub(super) predict: PredictBuffers,
    /// What a scan update reuses.
    pub(super) scan: ScanBuffers,
}

/// The buffers of a prediction step.
#[derive(Debug, Default)]
pub(super) struct PredictBuffers {
    /// Mass trimmed from each track in the current step (`None`: window kept), by position in
    /// `tracks`.
    pub(super) trimmed: Vec<Option<f64>>,
    /// One motion workspace per worker of the prediction step: the tracks are shared out
    /// between as many workers, each worker's predicted with its own (serially too, so each
    /// serves the same beliefs either way).
    pub(super) motion: Vec<motion::Workspace>,
    /// How the step shares the tracks out between the workers.
    pub(super) assignment: Assignment,
}

/// The buffers of a scan update.
#[derive(Debug, Default)]
pub(super) struct ScanBuffers {
    /// The scan's usable detections, by index in the scan.
    pub(super) usable: Vec<usize>,
    /// p_i rows, one per usable detection (only the first `usable.len()` are meaningful).
    pub(super) rows: Vec<Vec<f64>>,
    /// Score buffers of decisions no longer in use, for the next scans' decisions.
    pub(super) spare_scores: Vec<Vec<(usize, f64)>>,
    /// Whether each track was detected in the scan, by position in `tracks`.
    pub(super) detected: Vec<bool>,
    /// New obstacles of the scan.
    pub(super) new_tracks: Vec<Track>,
    /// The scan decided and not finished yet, if any (`Estimator::decide_scan_into`): state,
    /// not scratch, until `Estimator::finish_scan` takes it.
    pub(super) pending: Option<PendingScan>,
}

impl Workspace {
    /// Room for `l` obstacles.
    pub(super) fn new(l: usize) -> Self {
        Self {
            predict: PredictBuffers {
                trimmed: Vec::with_capacity(l),
                motion: Vec::new(),
                assignment: Assignment::default(),
            },
            scan: ScanBuffers {
                detected: Vec::with_capacity(l),
                new_tracks: Vec::with_capacity(l),
                ..ScanBuffers::default()
            },
        }
    }
}

impl Clone for Workspace {
    /// Empty buffers of the same capacities: a clone allocates its buffers once, here, not in
    /// its first ticks. The motion workspaces are copied, as warm as the original's, and so is
    /// a scan decided and not finished, with what its finish reads (the detected flags and the
    /// new obstacles).
    fn clone(&self) -> Self {
        fn empty<T>(v: &[Vec<T>]) -> Vec<Vec<T>> {
            v.iter().map(|r| Vec::with_capacity(r.capacity())).collect()
        }
        let scan = &self.scan;
        Self {
            predict: PredictBuffers {
                trimmed: Vec::with_capacity(self.predict.trimmed.capacity()),
                motion: self.predict.motion.clone(),
                assignment: self.predict.assignment.clone(),
            },
            scan: ScanBuffers {
                usable: Vec::with_capacity(scan.usable.capacity()),
                rows: empty(&scan.rows),
                spare_scores: empty(&scan.spare_scores),
                detected: copy_or_empty(&scan.detected, scan.pending.is_some()),
                new_tracks: copy_or_empty(&scan.new_tracks, scan.pending.is_some()),
                pending: scan.pending.clone(),
            },
        }
    }

    /// Keeps this workspace's buffers as they are, warm (their contents never outlive a call),
    /// and copies what is state, not scratch: a scan decided and not finished, with what its
    /// finish reads.
    fn clone_from(&mut self, source: &Self) {
        let (scan, from) = (&mut self.scan, &source.scan);
        scan.pending.clone_from(&from.pending);
        let keep = from.pending.is_some();
        copy_or_clear(&mut scan.detected, &from.detected, keep);
        copy_or_clear(&mut scan.new_tracks, &from.new_tracks, keep);
    }
}

/// `v` made a copy of `from` when `keep` (in its own buffers), else emptied.
fn copy_or_clear<T: Clone>(v: &mut Vec<T>, from: &[T], keep: bool) {
    v.clear();
    if keep {
        v.extend_from_slice(from);
    }
}

/// A copy of `v` when `keep`, else an empty buffer of its capacity.
fn copy_or_empty<T: Clone>(v: &Vec<T>, keep: bool) -> Vec<T> {
    let mut out = Vec::with_capacity(v.capacity());
    copy_or_clear(&mut out, v, keep);
    out
}

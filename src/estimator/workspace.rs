//! The estimator's buffers, reused from call to call.

use super::Track;

/// The estimator's reusable buffers; their contents never outlive a call.
#[derive(Debug, Default)]
pub(super) struct Work {
    /// Mass trimmed from each track in the current step (`None`: window kept), by position in
    /// `tracks`.
    pub(super) trimmed: Vec<Option<f64>>,
    /// The scan's usable detections, by index in the scan.
    pub(super) usable: Vec<usize>,
    /// p_i rows, one per usable detection (only the first `usable.len()` are meaningful).
    pub(super) rows: Vec<Vec<f64>>,
    /// Score vectors of decisions no longer in use, for the next scan's decisions.
    pub(super) spare_scores: Vec<Vec<(usize, f64)>>,
    /// Reason strings of decisions no longer in use, likewise.
    pub(super) spare_reasons: Vec<String>,
    /// Whether each track was detected in the scan, by position in `tracks`.
    pub(super) detected: Vec<bool>,
    /// New obstacles of the scan.
    pub(super) new_tracks: Vec<Track>,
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

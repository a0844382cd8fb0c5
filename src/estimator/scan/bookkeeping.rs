//! Phase 6: the bookkeeping of D after a scan (docs/MODEL.md "Deferred confirmation"): who was
//! seen, which unconfirmed obstacles go back to D^c, the new ones added under their ids.

use super::{Detected, ScanContext};
use crate::estimator::workspace::ScanBuffers;
use crate::estimator::{Sightings, Track};

/// Counts the sightings of every obstacle of D (`work.detected`), confirming one on its
/// `confirm_new_after`-th detection; drops the unconfirmed ones missed that many applied scans
/// in a row (their ids are freed, their beliefs forgotten); then adds the scan's new obstacles,
/// seen once, to D, which stays sorted by id. Returns how many were dropped.
pub(super) fn finish(ctx: &ScanContext, d: &mut Detected, work: &mut ScanBuffers) -> u64 {
    for (track, &seen) in d.tracks.iter_mut().zip(work.detected.iter()) {
        let sightings = &mut d.sightings[track.id - 1];
        if seen {
            sightings.detections += 1;
            sightings.missed = 0;
            if sightings.detections >= ctx.confirm_after {
                track.confirmed = true;
            }
        } else {
            sightings.missed += 1;
        }
    }
    let before = d.tracks.len();
    let sightings = &*d.sightings;
    d.tracks
        .retain(|t| t.confirmed || sightings[t.id - 1].missed < ctx.confirm_after);
    let dropped = (before - d.tracks.len()) as u64;

    for track in &work.new_tracks {
        d.sightings[track.id - 1] = Sightings {
            detections: 1,
            missed: 0,
        };
        d.trimmed[track.id - 1] = 0.0;
    }
    d.tracks.append(&mut work.new_tracks);
    // Ids are distinct: an unstable sort orders them the same, without a buffer.
    d.tracks.sort_unstable_by_key(|t| t.id);
    dropped
}

/// The lowest id in 1..=l held neither by D nor by an obstacle added in this scan.
pub(super) fn lowest_free_id(l: usize, tracks: &[Track], added: &[Track]) -> Option<usize> {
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

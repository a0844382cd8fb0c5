//! The scans of several vehicles put back in stamp order (`scan_reorder_window`).
//!
//! The estimator keeps no history to rewind (docs/MODEL.md "Time"): a scan applied after a
//! newer one is applied to the beliefs as they stand, late. Scans of one vehicle come in stamp
//! order (one sensor); those of different vehicles cross on the network. So a scan waits until
//! no other vehicle can still send an older one, each having sent one at least as new, or for
//! at most the window (ROS time from its arrival), whichever comes first; the waiting scans
//! leave oldest first. A scan that still comes after a newer one was applied is applied late.

use crate::ros::clock::Nanos;
use crate::ros::msg::PoseArray;

/// A scan waiting for the scans of the other vehicles.
#[derive(Debug, Clone)]
pub(super) struct WaitingScan {
    /// Index of the vehicle that sent it.
    pub(super) vehicle: usize,
    /// The scan as received.
    pub(super) msg: PoseArray,
    /// ROS time by which it is applied whatever else comes.
    deadline: Nanos,
}

impl WaitingScan {
    fn stamp(&self) -> Nanos {
        self.msg.header.stamp.to_nanos()
    }
}

/// The waiting scans, oldest stamp first (ties in arrival order), and each vehicle's newest
/// stamp received.
#[derive(Debug, Clone)]
pub(super) struct ScanQueue {
    waiting: Vec<WaitingScan>,
    /// By vehicle: the newest stamp of a scan it sent, `None` before its first.
    newest: Vec<Option<Nanos>>,
    /// How long a scan waits at most (ns of ROS time).
    window: Nanos,
}

impl ScanQueue {
    /// An empty queue for `vehicles` vehicles whose scans wait at most `window` ns.
    pub(super) fn new(vehicles: usize, window: Nanos) -> Self {
        ScanQueue {
            waiting: Vec::new(),
            newest: vec![None; vehicles],
            window,
        }
    }

    /// Scans waiting.
    pub(super) fn len(&self) -> usize {
        self.waiting.len()
    }

    /// Takes the scan `msg` of `vehicle`, received at ROS time `now`, to wait.
    pub(super) fn push(&mut self, vehicle: usize, msg: PoseArray, now: Nanos) {
        let scan = WaitingScan {
            vehicle,
            msg,
            deadline: now.saturating_add(self.window),
        };
        let stamp = scan.stamp();
        let newest = &mut self.newest[vehicle];
        *newest = Some(newest.map_or(stamp, |n| n.max(stamp)));
        // After every scan of its stamp or older: ties stay in arrival order.
        let at = self.waiting.partition_point(|w| w.stamp() <= stamp);
        self.waiting.insert(at, scan);
    }

    /// The oldest waiting scan if it is due at ROS time `now`: every other vehicle has sent a
    /// scan at least as new (none older can come), or a waiting scan at least as new has
    /// waited its window (it must go now, and the older ones before it).
    pub(super) fn pop_due(&mut self, now: Nanos) -> Option<WaitingScan> {
        let first = self.waiting.first()?;
        let (stamp, vehicle) = (first.stamp(), first.vehicle);
        let others_past = self
            .newest
            .iter()
            .enumerate()
            .all(|(v, newest)| v == vehicle || newest.is_some_and(|n| n >= stamp));
        let expired = self.waiting.iter().any(|w| w.deadline <= now);
        (others_past || expired).then(|| self.waiting.remove(0))
    }

    /// The oldest waiting scan if it is stamped at or before `t`: a tick predicting to `t`
    /// takes those first, as applied after it they would be late.
    pub(super) fn pop_until(&mut self, t: Nanos) -> Option<WaitingScan> {
        let due = self.waiting.first().is_some_and(|w| w.stamp() <= t);
        due.then(|| self.waiting.remove(0))
    }

    /// ROS time at which the next scan must leave, if any waits.
    pub(super) fn next_deadline(&self) -> Option<Nanos> {
        self.waiting.iter().map(|w| w.deadline).min()
    }

    /// Forgets every waiting scan and stamp (ROS time jumped back), returning the scans.
    pub(super) fn clear(&mut self) -> Vec<WaitingScan> {
        self.newest.iter_mut().for_each(|n| *n = None);
        std::mem::take(&mut self.waiting)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros::msg::{Header, Time};

    const MS: Nanos = 1_000_000;

    fn scan(ms: i64) -> PoseArray {
        PoseArray {
            header: Header {
                stamp: Time::from_nanos(ms * MS),
                frame_id: "map".into(),
            },
            poses: Vec::new(),
        }
    }

    fn drain(q: &mut ScanQueue, now_ms: i64) -> Vec<(usize, i64)> {
        std::iter::from_fn(|| q.pop_due(now_ms * MS))
            .map(|w| (w.vehicle, w.stamp() / MS))
            .collect()
    }

    /// Vehicle 1's scan at 900 ms comes after vehicle 0's at 1000 ms, within the window: 0's
    /// waits for it (1 has sent nothing as new), then both leave oldest first once 1 has sent
    /// one as new as 0's.
    #[test]
    fn a_scan_waits_for_an_older_one_of_another_vehicle() {
        let mut q = ScanQueue::new(2, 100 * MS);
        q.push(0, scan(1000), 1000 * MS);
        assert!(drain(&mut q, 1010).is_empty());
        q.push(1, scan(900), 1020 * MS);
        // 0 has sent 1000 >= 900, so 1's scan goes at once; 0's still waits for 1 (whose
        // newest, 900, is older than 1000).
        assert_eq!(drain(&mut q, 1020), [(1, 900)]);
        q.push(1, scan(1000), 1030 * MS);
        assert_eq!(drain(&mut q, 1030), [(0, 1000), (1, 1000)]);
        assert_eq!(q.len(), 0);
    }

    /// Beyond the window a scan leaves whatever the others sent, and takes the older waiting
    /// scans with it; a scan older than one that left is the caller's to apply late.
    #[test]
    fn the_window_bounds_the_wait_and_the_oldest_leave_first() {
        let mut q = ScanQueue::new(3, 100 * MS);
        q.push(0, scan(1000), 1000 * MS);
        q.push(1, scan(980), 1050 * MS);
        assert_eq!(q.next_deadline(), Some(1100 * MS));
        assert!(drain(&mut q, 1099).is_empty());
        assert_eq!(drain(&mut q, 1100), [(1, 980), (0, 1000)]);
        q.push(2, scan(950), 1200 * MS);
        // Vehicles 0 and 1 sent newer scans: nothing older can come, it goes at once.
        assert_eq!(drain(&mut q, 1200), [(2, 950)]);
    }

    /// A later arrival's deadline passing takes an earlier-stamped scan that came later.
    #[test]
    fn an_expired_newer_scan_takes_the_older_ones_before_it() {
        let mut q = ScanQueue::new(3, 100 * MS);
        q.push(0, scan(1000), 1000 * MS);
        q.push(1, scan(990), 1090 * MS);
        assert_eq!(drain(&mut q, 1100), [(1, 990), (0, 1000)]);
    }

    #[test]
    fn a_tick_takes_the_scans_stamped_at_or_before_it() {
        let mut q = ScanQueue::new(2, 100 * MS);
        q.push(0, scan(1000), 990 * MS);
        q.push(0, scan(1200), 1000 * MS);
        let t = 1000 * MS;
        let taken: Vec<i64> = std::iter::from_fn(|| q.pop_until(t))
            .map(|w| w.stamp() / MS)
            .collect();
        assert_eq!(taken, [1000]);
        assert_eq!(q.len(), 1);
        assert_eq!(q.clear().len(), 1);
        assert_eq!(q.next_deadline(), None);
    }
}

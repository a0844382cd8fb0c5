//! ROS time for the node: the system clock, or `/clock` with `use_sim_time`; the estimator's
//! time base; and the timer that fires every dt of ROS time.
//!
//! All node-side times are integer nanoseconds since the ROS clock's epoch ([`Nanos`]), as in
//! `builtin_interfaces/Time`. The estimator works in `f64` seconds; [`TimeBase`] converts,
//! counting from an epoch chosen when the estimator starts, so that its times stay small and
//! keep nanosecond resolution (seconds since 1970 in an `f64` resolve only ~0.2 us).

use crate::ros::msg::Time;

/// Nanoseconds since the epoch of the ROS clock (system: 1970; simulation: whatever `/clock` says).
pub type Nanos = i64;

/// One second in [`Nanos`].
pub const NANOS_PER_SEC: Nanos = 1_000_000_000;

/// Seconds (s) as [`Nanos`], rounded to the nanosecond.
pub fn nanos_from_secs(secs: f64) -> Nanos {
    (secs * NANOS_PER_SEC as f64).round() as Nanos
}

/// [`Nanos`] as seconds (s).
pub fn secs_from_nanos(nanos: Nanos) -> f64 {
    nanos as f64 / NANOS_PER_SEC as f64
}

/// A stamp as [`Nanos`].
pub fn stamp_nanos(stamp: &Time) -> Nanos {
    stamp.to_nanos()
}

/// What a `/clock` message did to the simulated time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ClockUpdate {
    /// The first `/clock`: ROS time starts here.
    Started,
    /// Time moved forward (or stood still).
    Advanced,
    /// Time went backwards (a bag replayed from its start, a simulator reset), from the given
    /// previous time. The node starts over: beliefs and pose history describe a future that
    /// did not happen.
    JumpedBack {
        /// The time before the jump.
        from: Nanos,
    },
}

/// The node's clock: the system clock, or the latest `/clock` when `use_sim_time` is true.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RosClock {
    /// ROS time is the system clock (`use_sim_time: false`).
    System,
    /// ROS time is the latest `/clock` message; unknown until the first one.
    Sim {
        /// The latest `/clock` time, `None` before the first.
        now: Option<Nanos>,
    },
}

impl RosClock {
    /// The clock `use_sim_time` asks for.
    pub fn new(use_sim_time: bool) -> Self {
        if use_sim_time {
            RosClock::Sim { now: None }
        } else {
            RosClock::System
        }
    }

    /// Whether ROS time comes from `/clock`.
    pub fn is_sim(&self) -> bool {
        matches!(self, RosClock::Sim { .. })
    }

    /// The current ROS time; `None` on simulated time before the first `/clock`.
    pub fn now(&self) -> Option<Nanos> {
        match self {
            RosClock::System => Some(system_now()),
            RosClock::Sim { now } => *now,
        }
    }

    /// Takes a `/clock` message. Ignored (returns `None`) on the system clock.
    pub fn on_clock(&mut self, t: Nanos) -> Option<ClockUpdate> {
        match self {
            RosClock::System => None,
            RosClock::Sim { now } => {
                let update = match *now {
                    None => ClockUpdate::Started,
                    Some(prev) if t < prev => ClockUpdate::JumpedBack { from: prev },
                    Some(_) => ClockUpdate::Advanced,
                };
                *now = Some(t);
                Some(update)
            }
        }
    }
}

/// The system clock as [`Nanos`] since 1970 (0 if the system clock is before 1970).
pub fn system_now() -> Nanos {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as Nanos)
        .unwrap_or(0)
}

/// The estimator's clock: seconds since `epoch`, a ROS time chosen when the estimator starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TimeBase {
    /// ROS time of estimator time 0.
    pub epoch: Nanos,
}

impl TimeBase {
    /// Estimator time (s) of ROS time `t`.
    pub fn to_secs(&self, t: Nanos) -> f64 {
        secs_from_nanos(t - self.epoch)
    }

    /// ROS time of estimator time `secs` (s), to the nearest nanosecond.
    pub fn to_nanos(&self, secs: f64) -> Nanos {
        self.epoch + nanos_from_secs(secs)
    }

    /// ROS time of estimator time `secs` as a stamp.
    pub fn to_stamp(&self, secs: f64) -> Time {
        Time::from_nanos(self.to_nanos(secs))
    }
}

/// The prediction timer: fires at `start + k * period` of ROS time, k = 0, 1, 2, ...
///
/// Two ways to fire (docs/INTERFACE.md "Time"): [`Ticker::fire`] for the system clock, where
/// the ticks missed while a slow step held the loop are not replayed (one tick predicts to
/// "now", in steps of at most dt inside the estimator); [`Ticker::next_due`] for simulated
/// time, where every tick of the grid runs in turn, each at its own instant, so that the ticks
/// do not depend on how finely `/clock` arrives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ticker {
    period: Nanos,
    next: Nanos,
}

impl Ticker {
    /// A timer whose first tick is due at `start`, then every `period` (ns, > 0).
    pub fn new(start: Nanos, period: Nanos) -> Self {
        assert!(period > 0, "Ticker period must be positive");
        Ticker {
            period,
            next: start,
        }
    }

    /// A timer on the grid of ROS time itself, t_k = k * `period`: its first tick is due at the
    /// last grid instant at or before `t`, so that any ROS time in [t_k, t_k+1) starts the
    /// same ticks.
    pub fn on_grid(t: Nanos, period: Nanos) -> Self {
        assert!(period > 0, "Ticker period must be positive");
        Ticker::new(t.div_euclid(period) * period, period)
    }

    /// When the next tick is due.
    pub fn next(&self) -> Nanos {
        self.next
    }

    /// Whether a tick is due at `now` (without scheduling the next one).
    pub fn is_due(&self, now: Nanos) -> bool {
        now >= self.next
    }

    /// How many ticks are due at `now`: those of the grid in [next, now].
    pub fn due_count(&self, now: Nanos) -> i64 {
        if self.is_due(now) {
            (now - self.next) / self.period + 1
        } else {
            0
        }
    }

    /// Whether a tick is due at `now`; if so, schedules the next one on the grid
    /// `start + k * period` strictly after `now` (the missed ones are skipped).
    pub fn fire(&mut self, now: Nanos) -> bool {
        if !self.is_due(now) {
            return false;
        }
        let behind = (now - self.next) / self.period;
        self.next += (behind + 1) * self.period;
        true
    }

    /// The instant of the next tick if it is due by `until`, the next one then scheduled one
    /// period later: called until `None`, every due tick in turn.
    pub fn next_due(&mut self, until: Nanos) -> Option<Nanos> {
        let due = self.next;
        if until < due {
            return None;
        }
        self.next += self.period;
        Some(due)
    }

    /// Skips the due ticks but the last: the next tick is the last grid instant at or before
    /// `now` (no change when none is due).
    pub fn skip_to(&mut self, now: Nanos) {
        if self.is_due(now) {
            self.next += (now - self.next) / self.period * self.period;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sim_clock_starts_at_the_first_clock_and_detects_jumps_back() {
        let mut c = RosClock::new(true);
        assert!(c.is_sim());
        assert_eq!(c.now(), None);
        assert_eq!(c.on_clock(5 * NANOS_PER_SEC), Some(ClockUpdate::Started));
        assert_eq!(c.now(), Some(5 * NANOS_PER_SEC));
        assert_eq!(c.on_clock(6 * NANOS_PER_SEC), Some(ClockUpdate::Advanced));
        assert_eq!(c.on_clock(6 * NANOS_PER_SEC), Some(ClockUpdate::Advanced));
        assert_eq!(
            c.on_clock(NANOS_PER_SEC),
            Some(ClockUpdate::JumpedBack {
                from: 6 * NANOS_PER_SEC
            })
        );
        assert_eq!(c.now(), Some(NANOS_PER_SEC));
    }

    #[test]
    fn system_clock_ignores_clock_messages_and_reads_the_system_time() {
        let mut c = RosClock::new(false);
        assert_eq!(c.on_clock(1), None);
        let before = system_now();
        let now = c.now().unwrap();
        // 2020-01-01 as a sanity floor: the system clock is a real date.
        assert!(now >= before && now > 1_577_836_800 * NANOS_PER_SEC);
    }

    #[test]
    fn time_base_round_trips_to_the_nanosecond_far_from_1970() {
        // 2024-04-05 12:34:56.123456789 UTC: an f64 of seconds since 1970 cannot hold this to
        // the nanosecond, an epoch-relative one can.
        let epoch = 1_712_320_496 * NANOS_PER_SEC + 123_456_789;
        let tb = TimeBase { epoch };
        let t = epoch + 7_500_000_001;
        assert_eq!(tb.to_secs(t), 7.500000001);
        assert_eq!(tb.to_nanos(tb.to_secs(t)), t);
        assert_eq!(tb.to_stamp(0.0).sec, 1_712_320_496);
        assert_eq!(tb.to_stamp(0.0).nanosec, 123_456_789);
        assert_eq!(tb.to_secs(epoch - NANOS_PER_SEC), -1.0);
    }

    #[test]
    fn ticker_fires_on_its_grid_and_skips_missed_ticks() {
        let mut t = Ticker::new(10, 5);
        assert!(!t.is_due(9) && !t.fire(9));
        assert!(t.is_due(10) && t.fire(10));
        assert!(!t.is_due(10));
        assert_eq!(t.next(), 15);
        assert!(!t.fire(14));
        assert!(t.fire(15));
        // Far behind: one tick, the next one on the grid after now.
        assert!(t.fire(33));
        assert_eq!(t.next(), 35);
        assert!(!t.fire(34));
    }

    /// The grid is ROS time's own, k * period: any start in [t_k, t_k+1) gives the same ticks,
    /// negative times included (floor, not truncation toward 0).
    #[test]
    fn a_ticker_on_the_grid_starts_at_the_last_grid_instant() {
        assert_eq!(Ticker::on_grid(100, 10).next(), 100);
        assert_eq!(Ticker::on_grid(109, 10).next(), 100);
        assert_eq!(Ticker::on_grid(110, 10).next(), 110);
        assert_eq!(Ticker::on_grid(-1, 10).next(), -10);
        assert_eq!(Ticker::on_grid(-10, 10), Ticker::on_grid(-3, 10));
    }

    /// A clock that jumps three periods gets the three ticks in turn, each at its instant,
    /// and `until` stops them short (a scan stamped between them).
    #[test]
    fn next_due_gives_every_missed_tick_in_turn() {
        let mut t = Ticker::on_grid(0, 10);
        assert_eq!(t.due_count(35), 4);
        assert_eq!(t.next_due(12), Some(0));
        assert_eq!(t.next_due(12), Some(10));
        assert_eq!(t.next_due(12), None);
        assert_eq!(t.due_count(35), 2);
        assert_eq!(t.next_due(35), Some(20));
        assert_eq!(t.next_due(35), Some(30));
        assert_eq!(t.next_due(35), None);
        assert_eq!((t.next(), t.due_count(35)), (40, 0));
    }

    #[test]
    fn skip_to_keeps_only_the_last_due_tick() {
        let mut t = Ticker::on_grid(0, 10);
        t.skip_to(1234);
        assert_eq!((t.next(), t.due_count(1234)), (1230, 1));
        t.skip_to(1234);
        assert_eq!(t.next(), 1230);
        assert_eq!(t.next_due(1234), Some(1230));
        t.skip_to(1235);
        assert_eq!(t.next(), 1240);
    }
}

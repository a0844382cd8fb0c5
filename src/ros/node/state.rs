//! `Probmap`: the estimator and everything around it that the loop feeds, one owner, no
//! locks, no DDS. Every message goes out through a [`Sink`].

use std::sync::Arc;
use std::time::Instant;

use super::health::{Counters, Health};
use super::inputs::ReadyInputs;
use super::log::Logger;
use super::outputs::Outputs;
use super::reorder::ScanQueue;
use super::sink::Sink;
use super::vehicles::Vehicle;
use super::{pose_hold, INPUT_DEPTH, MAX_CATCH_UP_TICKS, POSE_HISTORY_CAPACITY};
use crate::error::ConfigError;
use crate::estimator::{Estimator, Forecast, ScanOutcome};
use crate::map::{self, Occupancies};
use crate::ros::clock::{secs_from_nanos, ClockUpdate, Nanos, RosClock, Ticker, TimeBase};
use crate::ros::msg::{Clock, Odometry, PoseArray, PoseStamped, TFMessage, Time};
use crate::ros::params::{LogLevel, NodeParams};
use crate::ros::tf::{Kind, TfBuffer};

/// The estimator and everything around it that the loop feeds: one owner, no locks.
pub(super) struct Probmap<S: Sink> {
    pub(super) settings: NodeParams,
    pub(super) estimator: Estimator,
    pub(super) timebase: TimeBase,
    pub(super) clock: RosClock,
    pub(super) ticker: Option<Ticker>,
    /// The vehicles feeding the map, each with its pose history: the one default vehicle, or
    /// those of `vehicles` in their order.
    pub(super) vehicles: Vec<Vehicle>,
    /// The scans of several vehicles waiting to be applied in stamp order (`reorder.rs`).
    pub(super) scans: ScanQueue,
    /// The newest stamp of a scan applied: one older is applied late.
    pub(super) newest_applied: Option<Nanos>,
    /// `/tf` and `/tf_static` (`pose_source: tf`; empty otherwise).
    pub(super) tf: TfBuffer,
    pub(super) outputs: Outputs,
    pub(super) sink: S,
    pub(super) log: Logger,
    pub(super) counters: Counters,
    pub(super) health: Health,
    pub(super) map_buf: Vec<f64>,
    /// The last applied scan's decisions, their buffers reused from scan to scan.
    pub(super) outcome: ScanOutcome,
    /// The map pass's workspace, reused from step to step.
    pub(super) map_work: map::Workspace,
    /// P_i(c) of every obstacle id, at id - 1, reused from step to step.
    pub(super) occupancy_buf: Occupancies,
    /// By id - 1: whether the obstacle's belief grid already holds the undetected obstacles'
    /// P_u(c), which does not change, so that while it stays undetected only its stamp is new.
    pub(super) grid_holds_undetected: Vec<bool>,
    pub(super) threshold: f64,
    pub(super) health_name: String,
    /// The predicted maps of the last tick and their buffers (`prediction.rs`).
    pub(super) forecast: Forecast,
    /// Where the work after a scan's statuses runs (its negative information and maps): the
    /// live node's pool one core short of the machine ([`Self::leave_a_core_after_statuses`]);
    /// `None`, on the caller's thread and the global pool.
    pub(super) after_statuses: Option<Arc<rayon::ThreadPool>>,
    /// The stamp of a tick's maps fused but not sent yet, while a scan that came during its
    /// prediction goes first ([`Self::tick_then_a_waiting_scan`]).
    pub(super) unsent_tick_maps: Option<Time>,
}

impl<S: Sink> Probmap<S> {
    /// The node's state before time starts: no tick yet, empty pose history and buffers.
    pub(super) fn new(
        settings: NodeParams,
        estimator: Estimator,
        sink: S,
        log: Logger,
        health_name: String,
    ) -> Self {
        let grid = &settings.estimator.grid;
        let vehicles = Vehicle::all(&settings);
        let window = crate::ros::clock::nanos_from_secs(settings.scan_reorder_window.max(0.0));
        Probmap {
            scans: ScanQueue::new(vehicles.len(), window),
            vehicles,
            newest_applied: None,
            map_buf: Vec::with_capacity(grid.cells_xy()),
            outcome: ScanOutcome::default(),
            map_work: map::Workspace::new(),
            occupancy_buf: Occupancies::new(),
            grid_holds_undetected: Vec::new(),
            threshold: settings.estimator.association_space.threshold(grid),
            estimator,
            timebase: TimeBase { epoch: 0 },
            clock: RosClock::new(settings.use_sim_time),
            ticker: None,
            tf: TfBuffer::new(
                crate::ros::clock::nanos_from_secs(settings.tf_buffer_duration),
                pose_hold(settings.pose_timeout).unwrap_or(Nanos::MAX),
                POSE_HISTORY_CAPACITY,
            ),
            outputs: Outputs::new(&settings),
            sink,
            log,
            counters: Counters::default(),
            health: Health::default(),
            health_name,
            forecast: Forecast::new(&settings.prediction_horizons)
                .expect("prediction.horizons are checked positive and distinct, and sorted"),
            after_statuses: None,
            unsent_tick_maps: None,
            settings,
        }
    }

    /// From now on the work after a scan's statuses runs on a pool of one thread fewer than
    /// the machine has cores (at least one), instead of on every core: the statuses have just
    /// been written and the DDS thread that sends them, and the process that waits for them,
    /// must find a core free, or the statuses wait behind the negative information and the maps
    /// (docs/PERFORMANCE.md, "The work after a scan's statuses"). The same numbers come out
    /// either way: the estimator's and the maps' splits across workers give their serial
    /// results.
    pub(super) fn leave_a_core_after_statuses(
        &mut self,
    ) -> Result<(), rayon::ThreadPoolBuildError> {
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(cores.saturating_sub(1).max(1))
            .thread_name(|i| format!("probmap after statuses {i}"))
            .build()?;
        self.after_statuses = Some(Arc::new(pool));
        Ok(())
    }

    /// Runs `work`, the part of a scan that comes after its statuses, where
    /// [`Self::after_statuses`] says.
    pub(super) fn after_statuses(&mut self, work: impl FnOnce(&mut Self) + Send) {
        match self.after_statuses.clone() {
            Some(pool) => pool.install(|| work(self)),
            None => work(self),
        }
    }

    /// Starts the estimator if ROS time has started (the system clock; `/clock` starts it at
    /// its first message), then logs `startup` and the parameters' warnings.
    pub(super) fn start(&mut self, startup: &str) -> Result<(), ConfigError> {
        if let Some(now) = self.clock.now() {
            self.start_at(now)?;
        }
        self.log_info(startup);
        for warning in self.settings.warnings.clone() {
            let stamp = self.now_stamp();
            self.log
                .log(&mut self.sink, LogLevel::Warn, stamp, &warning);
        }
        Ok(())
    }

    /// Logs `msg` at INFO, stamped with ROS time now.
    pub(super) fn log_info(&mut self, msg: &str) {
        let stamp = self.now_stamp();
        self.log.log(&mut self.sink, LogLevel::Info, stamp, msg);
    }

    /// ROS time now as a stamp (zero before the first `/clock`).
    pub(super) fn now_stamp(&self) -> Time {
        Time::from_nanos(self.clock.now().unwrap_or(0))
    }

    /// (Re)starts the estimator at ROS time `t`: everything undetected, the timer due at once.
    /// On simulated time the timer is on ROS time's grid k dt and the estimator starts at its
    /// first tick, the grid instant at or before `t`; on the system clock both start at `t`.
    ///
    /// The pose history is kept: at the first `/clock` it holds the poses that came before it,
    /// which are the vehicle's. Only a jump back clears it ([`Self::on_clock`]).
    pub(super) fn start_at(&mut self, t: Nanos) -> Result<(), ConfigError> {
        self.estimator = new_estimator(&self.settings)?;
        // A forecast of the old beliefs is no forecast of the new ones.
        self.forecast.cancel();
        let period = period_of_dt(self.settings.estimator.dt);
        let ticker = if self.clock.is_sim() {
            Ticker::on_grid(t, period)
        } else {
            Ticker::new(t, period)
        };
        self.timebase = TimeBase {
            epoch: ticker.next(),
        };
        self.ticker = Some(ticker);
        Ok(())
    }

    pub(super) fn note_refusal(&mut self, kind: &'static str, reason: &str) {
        self.health.last_refusal = Some((Instant::now(), reason.to_string()));
        let stamp = self.now_stamp();
        self.log
            .log_throttled(&mut self.sink, kind, LogLevel::Warn, stamp, reason);
    }

    // --- inputs ---

    pub(super) fn on_clock(&mut self, msg: Clock, inputs: &mut impl ReadyInputs) {
        self.counters.clock_messages += 1;
        let t = msg.clock.to_nanos();
        match self.clock.on_clock(t) {
            None => {}
            Some(ClockUpdate::Started) => {
                self.restart(t);
                let why = "ROS time started from /clock";
                self.log
                    .log(&mut self.sink, LogLevel::Info, Time::from_nanos(t), why);
            }
            Some(ClockUpdate::JumpedBack { from }) => {
                self.counters.clock_jumps_back += 1;
                let why = format!(
                    "ROS time jumped back {:.3} s: beliefs and pose history reset",
                    secs_from_nanos(from - t)
                );
                // The poses and the waiting scans describe a future that did not happen.
                self.forget_inputs();
                self.tf.clear();
                self.restart(t);
                // Everything the node knew is gone: a WARN, and /diagnostics WARN for
                // REFUSAL_WARN_WINDOW, as for refused input.
                self.note_refusal("clock_jump", &why);
            }
            Some(ClockUpdate::Advanced) => {}
        }
        self.maybe_tick(inputs);
    }

    pub(super) fn restart(&mut self, t: Nanos) {
        if let Err(e) = self.start_at(t) {
            // The configuration was accepted at start; it cannot fail now.
            unreachable!("estimator refused a configuration it accepted at start: {e}");
        }
    }

    // --- the timer ---

    /// Runs the ticks due at ROS time now, taking the inputs already waiting first.
    ///
    /// On simulated time every tick of the grid up to now runs in turn, each predicting to its
    /// own t_k ([`Self::run_ticks`]), at most [`MAX_CATCH_UP_TICKS`] of them; on the system
    /// clock one tick predicts to now.
    pub(super) fn maybe_tick(&mut self, inputs: &mut impl ReadyInputs) {
        let Some(now) = self.clock.now() else { return };
        self.release_due_scans(now);
        if !self.ticker.is_some_and(|t| t.is_due(now)) {
            return;
        }
        if self.clock.is_sim() {
            self.bound_catch_up(now);
        }
        self.take_ready(inputs, now);
        if self.clock.is_sim() {
            self.run_ticks(now);
        } else if self.ticker.as_mut().is_some_and(|t| t.fire(now)) {
            self.tick_then_a_waiting_scan(now, inputs);
        }
    }

    /// Simulated time: runs every due tick up to `until` in turn, each predicting to its t_k.
    pub(super) fn run_ticks(&mut self, until: Nanos) {
        while let Some(t_k) = self.ticker.as_mut().and_then(|t| t.next_due(until)) {
            self.tick(t_k);
        }
    }

    /// Simulated time: when more than [`MAX_CATCH_UP_TICKS`] ticks are due at `now`, skips all
    /// but the last (a WARN, and `/diagnostics` WARN as for a refusal).
    fn bound_catch_up(&mut self, now: Nanos) {
        let Some(ticker) = self.ticker.as_mut() else {
            return;
        };
        let due = ticker.due_count(now);
        if due <= MAX_CATCH_UP_TICKS {
            return;
        }
        let from = ticker.next();
        ticker.skip_to(now);
        let why = format!(
            "ROS time jumped {:.3} s ahead, {due} ticks, more than the {MAX_CATCH_UP_TICKS} run in turn: predicted in one step",
            secs_from_nanos(now - from)
        );
        self.note_refusal("clock_jump_ahead", &why);
    }

    /// Handles the poses, then the scans, that were received before a tick predicts to "now"
    /// (at most [`INPUT_DEPTH`] of each, the most the readers hold, so that a flood cannot
    /// hold the timer back for ever).
    ///
    /// A busy node, or `/clock` faster than real time, can find a scan waiting behind a clock
    /// seconds ahead of it; predicting to now first would leave the scan older than the beliefs
    /// by more than `max_scan_age`, and it would be dropped as stale though it came in time.
    /// Poses go first, as a waiting scan may need the pose of its own instant. On simulated
    /// time, the due ticks up to a scan's stamp run before it, as they would have had `/clock`
    /// come in finer steps.
    pub(super) fn take_ready(&mut self, inputs: &mut impl ReadyInputs, now: Nanos) {
        self.take_ready_poses(inputs);
        for v in 0..self.vehicles.len() {
            for _ in 0..INPUT_DEPTH {
                let Some(taken) = inputs.ready_scan_of(v) else {
                    break;
                };
                if let (true, Ok(scan)) = (self.clock.is_sim(), &taken) {
                    self.run_ticks(scan.header.stamp.to_nanos().min(now));
                }
                self.on_vehicle_scan_taken(v, taken);
            }
        }
    }

    /// Handles the poses (each vehicle's, then `/tf`) received so far, at most [`INPUT_DEPTH`]
    /// of each.
    fn take_ready_poses(&mut self, inputs: &mut impl ReadyInputs) {
        for v in 0..self.vehicles.len() {
            for _ in 0..INPUT_DEPTH {
                let Some(taken) = inputs.ready_pose_of(v) else {
                    break;
                };
                self.on_vehicle_pose_taken(v, taken);
            }
            for _ in 0..INPUT_DEPTH {
                let Some(taken) = inputs.ready_odometry_of(v) else {
                    break;
                };
                self.on_vehicle_odometry_taken(v, taken);
            }
        }
        for _ in 0..INPUT_DEPTH {
            let Some((taken, kind)) = inputs.ready_tf() else {
                break;
            };
            self.on_tf_taken(taken, kind);
        }
    }

    /// A pose of `vehicle` as its reader gave it: handled, or counted as unreadable.
    pub(super) fn on_vehicle_pose_taken(
        &mut self,
        vehicle: usize,
        taken: Result<PoseStamped, impl std::fmt::Display>,
    ) {
        match taken {
            Ok(msg) => self.on_vehicle_pose(vehicle, msg),
            Err(e) => self.on_malformed("pose", e),
        }
    }

    /// An odometry of `vehicle` as its reader gave it: handled, or counted as unreadable.
    pub(super) fn on_vehicle_odometry_taken(
        &mut self,
        vehicle: usize,
        taken: Result<Odometry, impl std::fmt::Display>,
    ) {
        match taken {
            Ok(msg) => self.on_vehicle_odometry(vehicle, msg),
            Err(e) => self.on_malformed("odom", e),
        }
    }

    /// A `/tf` or `/tf_static` message as its reader gave it: handled, or counted as unreadable.
    pub(super) fn on_tf_taken(
        &mut self,
        taken: Result<TFMessage, impl std::fmt::Display>,
        kind: Kind,
    ) {
        match taken {
            Ok(msg) => self.on_tf(&msg, kind),
            Err(e) => self.on_malformed(kind.topic(), e),
        }
    }

    /// A scan of `vehicle` as its reader gave it: handled, or counted as unreadable.
    pub(super) fn on_vehicle_scan_taken(
        &mut self,
        vehicle: usize,
        taken: Result<PoseArray, impl std::fmt::Display>,
    ) {
        match taken {
            Ok(msg) => self.on_vehicle_scan(vehicle, msg),
            Err(e) => self.on_malformed("detections", e),
        }
    }

    /// Predicts to ROS time `t` and publishes the maps, then starts the forecast of the
    /// predicted maps, which the loop advances when idle ([`Self::advance_forecast`]).
    pub(super) fn tick(&mut self, t: Nanos) {
        self.predict_tick(t);
        self.publish_maps();
        self.start_forecast(t);
    }

    /// [`Self::tick`] on the system clock, where a scan that came during the tick's prediction
    /// need not wait for the tick's maps to be sent: the maps are fused from the beliefs at `t`
    /// and the forecast started, then the poses received meanwhile and one scan are taken (as
    /// the loop would take them next, poses first), and the scan's statuses go out before the
    /// tick's maps are sent ([`Self::send_tick_maps`]), its own maps after them. Every message
    /// is the one [`Self::tick`] then the loop would publish, bit for bit; only the scan's
    /// statuses come earlier, and each topic's stamps still never go back.
    ///
    /// On simulated time a `/clock` waiting in its reader would go before the scan, and may
    /// run ticks before it; the ticks there publish at once ([`Self::run_ticks`]).
    pub(super) fn tick_then_a_waiting_scan(&mut self, t: Nanos, inputs: &mut impl ReadyInputs) {
        self.predict_tick(t);
        self.unsent_tick_maps = Some(self.fuse_maps());
        self.start_forecast(t);
        self.take_ready_poses(inputs);
        if let Some((v, taken)) =
            (0..self.vehicles.len()).find_map(|v| Some((v, inputs.ready_scan_of(v)?)))
        {
            self.on_vehicle_scan_taken(v, taken);
        }
        self.send_tick_maps();
    }

    /// Sends the tick's maps [`Self::tick_then_a_waiting_scan`] fused, if they are not sent
    /// yet: before anything else fuses maps (an applied scan, after its statuses).
    pub(super) fn send_tick_maps(&mut self) {
        if let Some(stamp) = self.unsent_tick_maps.take() {
            self.send_maps(stamp);
        }
    }

    /// A tick's prediction to ROS time `t` (the scans of several vehicles waiting for it
    /// applied first), its time recorded for `/diagnostics`.
    fn predict_tick(&mut self, t: Nanos) {
        self.release_scans_until(t);
        let started = Instant::now();
        self.estimator.predict_to(self.timebase.to_secs(t));
        let step = started.elapsed().as_secs_f64();
        self.health.record_step(step);
    }

    /// When the system-clock timer is due (ns of system time); `None` on simulated time, where
    /// `/clock` drives the timer, and before time starts.
    pub(super) fn next_system_tick(&self) -> Option<Nanos> {
        if self.clock.is_sim() {
            return None;
        }
        Some(self.ticker.as_ref()?.next())
    }

    pub(super) fn on_malformed(&mut self, topic: &'static str, e: impl std::fmt::Display) {
        self.counters.malformed_messages += 1;
        self.note_refusal("malformed", &format!("Unreadable message on {topic}: {e}"));
    }
}

/// dt (s) as the timer period (ns), at least 1 ns.
pub(super) fn period_of_dt(dt: f64) -> Nanos {
    crate::ros::clock::nanos_from_secs(dt).max(1)
}

/// The estimator `settings` describe, every obstacle undetected at time 0.
pub(super) fn new_estimator(settings: &NodeParams) -> Result<Estimator, ConfigError> {
    Estimator::new(settings.estimator.clone(), 0.0)
}

//! The predicted maps (`prediction.horizons`, docs/INTERFACE.md "Predicted maps"): after a
//! timer step at belief time T, Map at T + h for each horizon h, published on
//! `predicted/map_<ms>ms` (and `_raw`) stamped T + h.
//!
//! A tick publishes the present map first, then starts a forecast (the beliefs copied,
//! [`Estimator::start_forecast_at`](crate::estimator::Estimator::start_forecast_at)); the loop
//! advances it one stop at a time (one prediction step of the copy) whenever no input, tick or
//! report is waiting, and each horizon's map is published as soon as the copy reaches it. So
//! neither the present map nor a scan's association status waits for the forecast: a scan that
//! comes meanwhile waits at most one stop, and is applied to the estimator, not to the copy,
//! whose maps stay those of T. A tick that finds a forecast under way (one longer than dt) lets
//! it finish, so every T whose forecast starts gets all its horizons; the next starts at the
//! first tick after it. Ticks run in turn (simulated time catching up) leave the forecast to the
//! last of them.
//!
//! The stops are the times at which the timer would tick, on the node's clock: T + k dt in whole
//! nanoseconds of ROS time, so that with no scan between, the map predicted at T for a multiple
//! h of dt is float for float the map the tick at T + h publishes (on `/clock` ticking every dt).

use super::outputs::{buffer, send};
use super::sink::{Message, Sink, Topic};
use super::state::Probmap;
use crate::estimator::Advance;
use crate::ros::clock::{nanos_from_secs, Nanos};
use crate::ros::convert;

impl<S: Sink> Probmap<S> {
    /// Starts the forecast from the beliefs at the tick at ROS time `now`, unless there are no
    /// horizons or the last one is pending and under way. One pending but not begun (ticks
    /// run in turn, catching up with `/clock`) gives way: the newest tick's is the one to make.
    pub(super) fn start_forecast(&mut self, now: Nanos) {
        let f = &self.forecast;
        if f.horizons().is_empty() || (f.is_pending() && f.progress() > 0) {
            return;
        }
        let timebase = self.timebase;
        self.estimator
            .start_forecast_at(&mut self.forecast, |offset| {
                timebase.to_secs(now + nanos_from_secs(offset))
            });
    }

    /// Whether a forecast has stops left ([`Self::advance_forecast`] has work).
    pub(super) fn forecast_pending(&self) -> bool {
        self.forecast.is_pending()
    }

    /// One stop of the pending forecast; at a horizon, its map is published.
    pub(super) fn advance_forecast(&mut self) {
        if let Advance::Map(i) = self.forecast.advance() {
            self.publish_predicted(i);
        }
    }

    /// The map of horizon `i` on `predicted/map_<ms>ms` and, with `publish.raw`, `_raw`,
    /// stamped T + h, encoded as `probability_map`.
    fn publish_predicted(&mut self, i: usize) {
        let (grid, frame) = (&self.settings.estimator.grid, &self.settings.frame_id);
        let (map, stamp) = (
            self.forecast.map(i),
            self.timebase.to_stamp(self.forecast.time(i)),
        );
        let now = self.now_stamp();
        let out = &mut self.outputs;
        convert::fill_occupancy_grid(grid, map, stamp, frame, buffer(&mut out.predicted[i]));
        let (sink, counters) = (&mut self.sink, &mut self.counters);
        let msg = Message::Grid(&out.predicted[i]);
        let mut failed = send(sink, counters, Topic::Predicted(i), msg, now).err();
        if let Some(raw) = out.predicted_raw.get_mut(i) {
            convert::fill_map_raw(grid, map, buffer(raw));
            let msg = Message::Array(raw);
            failed = failed.or(send(sink, counters, Topic::PredictedRaw(i), msg, now).err());
        }
        if let Some(e) = failed {
            self.note_refusal("publish", &format!("Publishing predicted maps failed: {e}"));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::{
        clock, pose, recording_probmap_with, scan, stamp_of, Recorded, Recorder, Waiting,
    };
    use super::*;
    use crate::ros::msg::{Clock, Time};
    use crate::ros::params::NodeParams;

    /// `/clock` at `ns` nanoseconds of ROS time.
    fn clock_ns(ns: i64) -> Clock {
        Clock {
            clock: Time::from_nanos(ns),
        }
    }

    /// Test idea: on `/clock` ticking every dt (0.1 s, whose multiples are not exact in binary,
    /// so the forecast must stop where the ticks do), a tick at T publishes the present map
    /// first and nothing predicted; the forecast, advanced stop by stop as the idle loop does,
    /// then publishes `predicted/map_300ms` and `predicted/map_500ms` (grid, then raw), stamped
    /// T + h to the nanosecond. With no scan between, each is float for float (raw) and cell for
    /// cell (grid) what the ticks at T + 0.3 and T + 0.5 publish on `probability_map`; an
    /// obstacle detected before T makes the maps of the horizons differ from the present one.
    #[test]
    fn predicted_maps_are_the_maps_the_later_ticks_publish() {
        const START: i64 = 100_000_000_000;
        const DT: i64 = 100_000_000;
        let mut settings = NodeParams::defaults();
        settings.estimator.dt = 0.1;
        settings.prediction_horizons = vec![0.3, 0.5];
        settings.publish_belief_grids = false;
        let mut node = recording_probmap_with(settings);
        let mut waiting = Waiting::default();
        node.on_pose(pose(99.9));
        node.on_clock(clock(100.0), &mut waiting);
        node.on_scan(scan(100.0));
        assert_eq!(node.estimator.tracks().len(), 1);
        // The forecast of the tick at 100 s (no obstacle yet) is of no interest: finish it.
        while node.forecast_pending() {
            node.advance_forecast();
        }
        node.sink.published.clear();

        let t = START + DT;
        node.on_clock(clock_ns(t), &mut waiting);
        let present = [Topic::Map, Topic::MapRaw, Topic::BeliefsRaw, Topic::Markers];
        assert_eq!(node.sink.topics(), present);
        assert!(node.forecast_pending());
        let mut stops = 0;
        while node.forecast_pending() {
            node.advance_forecast();
            stops += 1;
        }
        // T + 0.1, ..., T + 0.5.
        assert_eq!(stops, 5);
        let published = node.sink.published.split_off(present.len());
        let topics: Vec<Topic> = published.iter().map(|(t, _, _)| *t).collect();
        assert_eq!(
            topics,
            [
                Topic::Predicted(0),
                Topic::PredictedRaw(0),
                Topic::Predicted(1),
                Topic::PredictedRaw(1)
            ]
        );
        let present_raw = raw_of(&node.sink.published, Topic::MapRaw);
        let predicted: Vec<(Time, &Recorded, &Vec<f32>)> = [(0, 3), (1, 5)]
            .into_iter()
            .map(|(i, ticks)| {
                let grid = &published[2 * i].1;
                assert_eq!(
                    stamp_of(grid),
                    Time::from_nanos(t + ticks * DT),
                    "horizon {i}"
                );
                (
                    stamp_of(grid),
                    grid,
                    raw_of(&published, Topic::PredictedRaw(i)),
                )
            })
            .collect();
        assert_ne!(predicted[0].2, present_raw);
        assert_ne!(predicted[0].2, predicted[1].2);

        // The ticks at T + 0.1, ..., T + 0.5 with no scan: their maps are the predicted ones.
        let mut ticked = Vec::new();
        for k in 1..=5 {
            node.sink.published.clear();
            node.on_clock(clock_ns(t + k * DT), &mut waiting);
            while node.forecast_pending() {
                node.advance_forecast();
            }
            let map = node.sink.published[0].1.clone();
            ticked.push((map, raw_of(&node.sink.published, Topic::MapRaw).clone()));
        }
        for ((stamp, grid, raw), (map, map_raw)) in predicted.iter().zip([&ticked[2], &ticked[4]]) {
            assert_eq!(stamp_of(map), *stamp);
            assert_eq!(*raw, map_raw, "raw at {stamp:?}");
            let (Recorded::Grid(p), Recorded::Grid(m)) = (grid, map) else {
                panic!("grids expected")
            };
            assert_eq!(p.data, m.data, "grid at {stamp:?}");
            assert_eq!((&p.info, &p.header.frame_id), (&m.info, &m.header.frame_id));
        }
    }

    /// Ticks run in turn to catch up with a `/clock` three periods ahead: the forecast is the
    /// last tick's, its maps stamped from it; one under way is not replaced by the next tick.
    #[test]
    fn catching_up_forecasts_from_the_last_tick_and_a_forecast_under_way_finishes() {
        let mut settings = NodeParams::defaults();
        settings.prediction_horizons = vec![1.0];
        settings.publish_belief_grids = false;
        let mut node = recording_probmap_with(settings);
        let mut waiting = Waiting::default();
        node.on_clock(clock(100.0), &mut waiting);
        node.on_clock(clock(101.5), &mut waiting);
        let maps = |node: &Probmap<Recorder>| -> Vec<Time> {
            node.sink
                .published
                .iter()
                .filter(|(t, _, _)| *t == Topic::Predicted(0))
                .map(|(_, m, _)| stamp_of(m))
                .collect()
        };
        node.advance_forecast();
        // Under way: the tick at 102 s lets it finish.
        node.on_clock(clock(102.0), &mut waiting);
        while node.forecast_pending() {
            node.advance_forecast();
        }
        assert_eq!(maps(&node), [Time::from_secs_f64(102.5)]);
    }

    /// The raw array published on `topic` in `published`.
    fn raw_of(published: &[(Topic, Recorded, Time)], topic: Topic) -> &Vec<f32> {
        published
            .iter()
            .find_map(|(t, m, _)| match m {
                Recorded::Array(a) if *t == topic => Some(&a.data),
                _ => None,
            })
            .unwrap_or_else(|| panic!("no {topic:?}"))
    }
}

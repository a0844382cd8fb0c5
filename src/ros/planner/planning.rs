//! The planner's state apart from DDS: the maps waiting by base time, the newest vehicle pose and
//! goal, and the plan each complete set of them gives, as a `nav_msgs/Path`.
//!
//! A plan is made when the maps of a new base time are complete (the present map and one per
//! horizon), or `map_timeout` after the first of them if some never come, and when a new goal
//! arrives (on the newest maps planned on). Every input is checked first; a refusal or a plan
//! that cannot be made is an [`Outcome::Refused`] the loop logs, never a panic.

use crate::planner::{self, Endpoint, MapSeries, Point, Workspace};
use crate::ros::clock::{nanos_from_secs, Nanos};
use crate::ros::convert;
use crate::ros::msg::{Header, OccupancyGrid, Path, Pose, PoseStamped, Quaternion, Time};
use crate::ros::params::PlannerParams;
use crate::ros::planner::maps::{read_grid, MapGroups};

/// What an input led to.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Nothing to do yet (a map waiting for the others of its base time, a pose).
    Waiting,
    /// A plan to publish.
    Plan(Path),
    /// Refused input or no plan, in words for the log (WARN).
    Refused(String),
}

/// The maps, pose and goal the planner holds, and its search workspace.
pub struct PlannerState {
    settings: PlannerParams,
    groups: MapGroups,
    /// The base time (ns) whose maps are being gathered, and when (wall, ns of the loop's own
    /// clock) the first of them came.
    pending: Option<(Nanos, Nanos)>,
    /// The newest series planned on, with its base time (ns), for a new goal.
    series: Option<(Nanos, MapSeries)>,
    pose: Option<Point>,
    goal: Option<Pose>,
    work: Workspace,
}

impl PlannerState {
    /// No maps, pose or goal yet.
    pub fn new(settings: PlannerParams) -> Self {
        PlannerState {
            groups: MapGroups::new(settings.horizons.clone()),
            settings,
            pending: None,
            series: None,
            pose: None,
            goal: None,
            work: Workspace::default(),
        }
    }

    /// When (wall, ns) the maps being gathered stop being waited for, if some are.
    pub fn deadline(&self) -> Option<Nanos> {
        self.pending
            .map(|(_, first)| first + nanos_from_secs(self.settings.map_timeout))
    }

    /// A map of slot `slot` (0 `probability_map`, i the map of horizon i - 1) received at wall
    /// time `now` (ns).
    pub fn on_map(&mut self, slot: usize, grid: &OccupancyGrid, now: Nanos) -> Outcome {
        let s = &self.settings;
        let map = match read_grid(grid, &s.frame_id, s.unknown_probability) {
            Ok(map) => map,
            Err(e) => return Outcome::Refused(format!("{} refused: {e}", topic_of(s, slot))),
        };
        let base = self.groups.insert(slot, map);
        if self.series.as_ref().is_some_and(|(b, _)| base <= *b) {
            // A late map of a base time already planned on.
            return Outcome::Waiting;
        }
        if self.pending.is_none_or(|(b, _)| base > b) {
            self.pending = Some((base, now));
        }
        if self.pending.is_some_and(|(b, _)| b == base) && self.groups.complete(base) {
            return self.plan_pending();
        }
        Outcome::Waiting
    }

    /// The maps being gathered, taken at their deadline whatever arrived.
    pub fn on_deadline(&mut self) -> Outcome {
        self.plan_pending()
    }

    /// The vehicle's pose; its position is the plan's start.
    pub fn on_pose(&mut self, msg: &PoseStamped) -> Outcome {
        if let Err(e) = self.check_frame("Pose", &msg.header) {
            return e;
        }
        match convert::pose2_of(&msg.pose) {
            Ok(p) => {
                self.pose = Some(Point::new(p.x, p.y));
                Outcome::Waiting
            }
            Err(e) => Outcome::Refused(format!("Pose refused: {e}")),
        }
    }

    /// A new goal: planned on the newest maps at once.
    pub fn on_goal(&mut self, msg: &PoseStamped) -> Outcome {
        if let Err(e) = self.check_frame("Goal", &msg.header) {
            return e;
        }
        let p = match convert::pose2_of(&msg.pose) {
            Ok(p) => Point::new(p.x, p.y),
            Err(e) => return Outcome::Refused(format!("Goal refused: {e}")),
        };
        // A goal outside the newest maps' field is refused and the goal before it stays.
        if let Some((_, series)) = &self.series {
            if let Err(e) = series.endpoint_cell(Endpoint::Goal, p) {
                return Outcome::Refused(format!("Goal refused: {e}"));
            }
        }
        self.goal = Some(msg.pose);
        match self.series.take() {
            Some((base, series)) => {
                let outcome = self.plan(base, &series);
                self.series = Some((base, series));
                outcome
            }
            None => Outcome::Refused("No plan yet: no map has arrived".into()),
        }
    }

    fn check_frame(&self, what: &str, header: &Header) -> Result<(), Outcome> {
        if header.frame_id == self.settings.frame_id {
            return Ok(());
        }
        Err(Outcome::Refused(format!(
            "{what} refused: frame {:?} is not the planner's frame {:?}",
            header.frame_id, self.settings.frame_id
        )))
    }

    fn plan_pending(&mut self) -> Outcome {
        let Some((base, _)) = self.pending.take() else {
            return Outcome::Waiting;
        };
        let Some(series) = self.groups.take_series(base) else {
            return Outcome::Refused(format!(
                "No plan for the maps of {:.3} s: probability_map of that time never came",
                base as f64 * 1e-9
            ));
        };
        let outcome = match self.goal {
            Some(_) => self.plan(base, &series),
            None => Outcome::Waiting,
        };
        self.series = Some((base, series));
        outcome
    }

    /// The plan from the newest pose to the goal over `series` (times in s after `base`).
    fn plan(&mut self, base: Nanos, series: &MapSeries) -> Outcome {
        let Some(goal) = self.goal else {
            return Outcome::Waiting;
        };
        let Some(start) = self.pose else {
            return Outcome::Refused("No plan: no vehicle pose has arrived".into());
        };
        let end = Point::new(goal.position.x, goal.position.y);
        match planner::plan(series, start, end, &self.settings.planner, &mut self.work) {
            Ok(plan) => Outcome::Plan(path_of(
                &plan,
                base,
                &self.settings.frame_id,
                &goal.orientation,
            )),
            Err(e) => Outcome::Refused(format!("No plan: {e}")),
        }
    }
}

/// The topic a map slot comes on, as the log names it.
fn topic_of(settings: &PlannerParams, slot: usize) -> String {
    match slot.checked_sub(1) {
        None => "probability_map".into(),
        Some(i) => format!(
            "predicted/map_{}ms",
            crate::ros::params::planner::horizon_ms(settings.horizons[i])
        ),
    }
}

/// `plan` as a Path in `frame`: stamped `base`, each pose stamped `base` + its time, facing the
/// way it moves on (a wait keeps the heading it had), the last one facing as the goal does.
pub fn path_of(plan: &planner::Plan, base: Nanos, frame: &str, goal: &Quaternion) -> Path {
    let header = |stamp: Nanos| Header {
        stamp: Time::from_nanos(stamp),
        frame_id: frame.into(),
    };
    let n = plan.path.len();
    let mut heading = Quaternion::IDENTITY;
    let poses = (0..n)
        .map(|i| {
            let w = plan.path[i];
            if let Some(next) = plan.path.get(i + 1) {
                let (dx, dy) = (next.x - w.x, next.y - w.y);
                if dx != 0.0 || dy != 0.0 {
                    heading = Quaternion::from_yaw(dy.atan2(dx));
                }
            } else {
                heading = *goal;
            }
            let mut pose = Pose::default();
            pose.position.x = w.x;
            pose.position.y = w.y;
            pose.orientation = heading;
            PoseStamped {
                header: header(base + nanos_from_secs(w.t)),
                pose,
            }
        })
        .collect();
    Path {
        header: header(base),
        poses,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros::msg::MapMetaData;

    const T: Nanos = 100_000_000_000;

    fn state() -> PlannerState {
        PlannerState::new(PlannerParams::defaults())
    }

    /// A 10 x 10 m map of 1 m cells from the origin, every cell `p` percent.
    fn grid(stamp: Nanos, p: i8) -> OccupancyGrid {
        let mut g = OccupancyGrid {
            header: Header {
                stamp: Time::from_nanos(stamp),
                frame_id: "map".into(),
            },
            info: MapMetaData {
                resolution: 1.0,
                width: 10,
                height: 10,
                ..Default::default()
            },
            data: vec![p; 100],
        };
        g.info.origin.orientation.w = 1.0;
        g
    }

    fn pose(x: f64, y: f64, frame: &str) -> PoseStamped {
        let mut p = PoseStamped::default();
        p.header.frame_id = frame.into();
        p.pose.position.x = x;
        p.pose.position.y = y;
        p.pose.orientation.w = 1.0;
        p
    }

    fn refused(outcome: Outcome, what: &str) {
        match outcome {
            Outcome::Refused(text) => assert!(text.contains(what), "{what:?} not in {text:?}"),
            other => panic!("expected a refusal about {what}, got {other:?}"),
        }
    }

    #[test]
    fn a_goal_before_any_map_is_refused_then_planned_on_the_first_map() {
        let mut s = state();
        assert_eq!(s.on_pose(&pose(0.5, 0.5, "map")), Outcome::Waiting);
        refused(s.on_goal(&pose(8.5, 8.5, "map")), "no map has arrived");
        let Outcome::Plan(path) = s.on_map(0, &grid(T, 0), 0) else {
            panic!("the first map gives a plan")
        };
        assert_eq!(path.header.stamp, Time::from_nanos(T));
        assert_eq!(path.header.frame_id, "map");
        let first = &path.poses[0];
        let last = path.poses.last().unwrap();
        assert_eq!((first.pose.position.x, first.pose.position.y), (0.5, 0.5));
        assert_eq!((last.pose.position.x, last.pose.position.y), (8.5, 8.5));
        assert_eq!(first.header.stamp, Time::from_nanos(T));
        // 8 diagonal cells at 8 m/s.
        let travel = last.header.stamp.to_nanos() - T;
        assert!((travel as f64 * 1e-9 - 8.0 * 2f64.sqrt() / 8.0).abs() < 1e-6);
    }

    #[test]
    fn bad_inputs_are_refused_and_change_nothing() {
        let mut s = state();
        assert_eq!(s.on_pose(&pose(0.5, 0.5, "map")), Outcome::Waiting);
        assert_eq!(s.on_map(0, &grid(T, 0), 0), Outcome::Waiting);
        refused(s.on_goal(&pose(50.0, 0.5, "map")), "Goal");
        refused(s.on_goal(&pose(f64::NAN, 0.5, "map")), "not finite");
        refused(s.on_goal(&pose(1.0, 1.0, "odom")), "frame \"odom\"");
        refused(s.on_pose(&pose(f64::INFINITY, 0.5, "map")), "Pose refused");
        let mut bad = grid(T + 1, 0);
        bad.data.pop();
        refused(s.on_map(0, &bad, 0), "probability_map refused");
        assert!(matches!(
            s.on_goal(&pose(3.5, 0.5, "map")),
            Outcome::Plan(_)
        ));
    }

    #[test]
    fn a_goal_outside_the_field_keeps_the_goal_before_it() {
        let mut s = state();
        assert_eq!(s.on_pose(&pose(0.5, 0.5, "map")), Outcome::Waiting);
        assert_eq!(s.on_map(0, &grid(T, 0), 0), Outcome::Waiting);
        assert!(matches!(
            s.on_goal(&pose(3.5, 0.5, "map")),
            Outcome::Plan(_)
        ));
        refused(s.on_goal(&pose(50.0, 0.5, "map")), "outside the field");
        assert!(matches!(s.on_map(0, &grid(T + 1, 0), 0), Outcome::Plan(_)));
    }

    #[test]
    fn a_certain_wall_is_gone_around() {
        let mut s = state();
        let mut g = grid(T, 0);
        // A wall at x in [4, 5) from y = 0 to 7: the way lies above it.
        for iy in 0..8 {
            g.data[iy * 10 + 4] = 100;
        }
        s.on_pose(&pose(1.5, 1.5, "map"));
        s.on_map(0, &g, 0);
        let Outcome::Plan(path) = s.on_goal(&pose(8.5, 1.5, "map")) else {
            panic!("a way exists above the wall")
        };
        for p in &path.poses {
            let (x, y) = (p.pose.position.x, p.pose.position.y);
            // The disc of 1 m never covers a wall cell's centre.
            for iy in 0..8 {
                let (cx, cy) = (4.5, iy as f64 + 0.5);
                assert!((x - cx).hypot(y - cy) > 1.0, "({x}, {y}) touches the wall");
            }
        }
    }

    #[test]
    fn predicted_maps_wait_for_each_other_or_the_deadline() {
        let mut settings = PlannerParams::defaults();
        settings.horizons = vec![1.0];
        let mut s = PlannerState::new(settings);
        s.on_pose(&pose(0.5, 0.5, "map"));
        s.goal = Some(pose(5.5, 0.5, "map").pose);
        assert_eq!(s.on_map(0, &grid(T, 0), 7), Outcome::Waiting);
        assert_eq!(s.deadline(), Some(7 + 500_000_000));
        assert!(matches!(
            s.on_map(1, &grid(T + 1_000_000_000, 0), 9),
            Outcome::Plan(_)
        ));
        assert_eq!(s.deadline(), None);
        // The next base time's predicted map never comes: planned at the deadline.
        assert_eq!(s.on_map(0, &grid(T + 500_000_000, 0), 10), Outcome::Waiting);
        assert!(matches!(s.on_deadline(), Outcome::Plan(_)));
        // A map of a base time already planned on is ignored.
        assert_eq!(
            s.on_map(1, &grid(T + 1_500_000_000, 0), 11),
            Outcome::Waiting
        );
        assert_eq!(s.deadline(), None);
    }
}

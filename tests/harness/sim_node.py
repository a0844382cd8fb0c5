"""The RoboFlag simulator as an rclpy node: the world of `harness.roboflag` on ROS topics.

Published (names relative, so they follow namespace and remaps); `<v>/` is the vehicle's name
and a slash with several vehicles (or named ones), nothing with the one default vehicle:

- `/clock` (rosgraph_msgs/Clock): sim time, every `clock_step` s (unless `--no-clock`);
- `<v>/pose` (geometry_msgs/PoseStamped): the vehicle pose at each scan and at each /clock step
  between scans (odometry), frame `map`;
- `<v>/detections` (geometry_msgs/PoseArray): one scan every dt, position + yaw of each
  detection; frame `map`, or the vehicle frame with `--frame base_link` (`base_link`, or
  `<v>/base_link` for a named vehicle); empty = looked, saw nothing;
- `ground_truth` (geometry_msgs/PoseArray): the true obstacles at the scan's stamp, frame
  `map`; `poses[i-1]` is obstacle i (ids 1..l, fixed for the run), position (x, y, 0) and the
  heading as a rotation about z;
- `<v>/detections_truth` (diagnostic_msgs/DiagnosticArray): one status per detection of the
  scan, same stamp and order as `<v>/detections`; `name` harness/detection_truth, values
  `scan_stamp` (%.9e s), `detection_index`, `obstacle` (true id 1..l, 0 = a false alarm);
- `<v>/goal` (geometry_msgs/PoseStamped, frame `map`, reliable, transient local): the mission's
  current goal, at the start (the target) and when the return leg begins (home), yaw along the
  leg;
- `mission` (diagnostic_msgs/DiagnosticArray): each vehicle's mission, collisions and closest
  approach after each scan and at the end (`harness.mission` has the format).

Subscribed, with `--follow-plan`: `<v>/plan` (nav_msgs/Path, frame `map`, reliable): the vehicle
follows the newest plan for its current leg by pure pursuit (`harness.pursuit`), a plan being
for the leg if stamped at or after the leg's goal or if it ends within `goal_tolerance` of it.
With no plan for the leg yet (at the start, and after the goal switches) the vehicle holds its
position. After the mission it holds at home. Without `--follow-plan` each vehicle flies its
fixed route (`roboflag.default_routes`), there and back over and over, as before.

Every message of a scan carries the scan's sim-time stamp: `start_time + n * dt` (the clock
starts at `start_time`, 1 s by default, because ROS reads time 0 as "no clock yet"). The
vehicles all scan at the same stamps.

Pacing: the world runs `rate` sim seconds per wall second (0 = as fast as possible). With
`sync`, it also waits (at most `sync_timeout` wall seconds) after each scan until the probmap
node has answered it (an association status per detection and a map stamped at or after the
scan), so a slow or loaded machine changes the speed of a run, not its content; with
`sync_plan` it waits likewise for a plan stamped at or after each scan for every vehicle
following one (a planner that stamps its plans with the map's time answers that), and, when a
vehicle's goal switches between scans, for a plan for its new leg before the next step (else
how long it holds at the target would hang on how fast the planner answers).
By default /clock reaches a scan's stamp before the scan is published, so the node's timer step
at that time usually publishes the maps stamped with it before the scan is applied, and a
planner that plans on the first maps of each time plans without the scan; with
`scan_before_clock` the scan goes first (and, with `sync`, is answered) and /clock follows, so
every map stamped with the scan's time holds it.

Run `python -m harness.sim_node --help` for the command line.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import threading
import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Pose, PoseArray, PoseStamped
from nav_msgs.msg import OccupancyGrid, Path
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from .mission import (
    COLLISION,
    GOAL_TOLERANCE,
    MISSION,
    OBSTACLE_RADIUS,
    VEHICLE_RADIUS,
    CollisionLog,
    Mission,
    mission_message,
    mission_values,
)
from .pursuit import LOOKAHEAD, Plan, PurePursuit
from .roboflag import Route, Scan, World, WorldConfig, to_vehicle_frame
from .rosutil import (
    EVENTS_QOS,
    INPUT_QOS,
    MAP_QOS_PUB,
    MAP_QOS_SUB,
    stamp_seconds,
    status_values,
    time_msg,
    yaw_quaternion,
)

GOAL_QOS = MAP_QOS_PUB
"""`goal`: reliable, transient local, depth 1, so that a planner started late gets it."""


@dataclass
class SimOptions:
    """How the simulator runs (the world's own settings are in `world`)."""

    world: WorldConfig = field(default_factory=WorldConfig)
    duration: float = 120.0
    """Mission length (sim s); scans at 0, dt, ..., duration."""
    rate: float = 10.0
    """Sim seconds per wall second; 0 = as fast as possible (then use `sync`)."""
    clock: bool = True
    """Publish /clock (the node then runs with use_sim_time)."""
    clock_step: float = 0.05
    """Sim seconds between /clock messages, and the vehicles' integration step."""
    start_time: float = 1.0
    """Sim time of the first scan (s)."""
    frame: str = "map"
    """Frame of `detections`: `map` or `base_link`."""
    sync: bool = False
    """Wait for the node's answer to each scan before going on."""
    sync_timeout: float = 2.0
    """Longest wait for one answer (wall s)."""
    follow_plan: bool = False
    """Fly by the newest `plan` (pure pursuit) instead of the fixed route."""
    lookahead: float = LOOKAHEAD
    """Pure pursuit's lookahead distance (m)."""
    goal_tolerance: float = GOAL_TOLERANCE
    """Distance from a goal at which its leg is done (m)."""
    vehicle_radius: float = VEHICLE_RADIUS
    """m; a collision is an obstacle within vehicle_radius + obstacle_radius."""
    obstacle_radius: float = OBSTACLE_RADIUS
    """m (0: obstacle centres)."""
    until_done: bool = False
    """End the run at the first scan after every vehicle's mission is done."""
    sync_plan: bool = False
    """With `follow_plan`: wait (at most `sync_timeout`) for a plan stamped at or after each scan."""
    scan_before_clock: bool = False
    """Publish each scan (and, with `sync`, wait for its answer) before /clock reaches its stamp:
    the node applies a scan up to 1 s ahead of ROS time, so every map stamped with the scan's
    time, the timer step's too, holds the scan (module doc, "Pacing")."""
    sync_association: bool = True
    """With `sync`: the answer includes an association status per detection (False: a map maker
    without them, as the decay map; then only the map stamped at or after the scan)."""
    node_vehicles: int = 0
    """How many vehicles, the first ones, the probmap node is fed (0 = all): `handshake` waits
    for the node on their topics only and `sync` for its answers to their scans only."""

    @property
    def collision_distance(self) -> float:
        """vehicle_radius + obstacle_radius (m)."""
        return self.vehicle_radius + self.obstacle_radius


def stamp_key(seconds: float) -> int:
    """A stamp rounded to the millisecond, for matching stamps printed as text."""
    return int(round(seconds * 1000.0))


def vehicle_names(config: WorldConfig) -> list[str]:
    """The vehicles' names, "" for the one default vehicle (topics without a prefix)."""
    return list(config.vehicle_names) or [""]


class SimVehicle:
    """One vehicle: its topics, its pose (on its route or by pure pursuit), mission and collisions."""

    def __init__(self, node: Node, index: int, name: str, route: Route, options: SimOptions):
        self.node, self.index, self.name, self.route = node, index, name, route
        prefix = f"{name}/" if name else ""
        self.pose_pub = node.create_publisher(PoseStamped, prefix + "pose", INPUT_QOS)
        self.det_pub = node.create_publisher(PoseArray, prefix + "detections", INPUT_QOS)
        self.det_truth_pub = node.create_publisher(DiagnosticArray, prefix + "detections_truth", INPUT_QOS)
        self.goal_pub = node.create_publisher(PoseStamped, prefix + "goal", GOAL_QOS)
        self.base_frame = f"{name}/base_link" if name else "base_link"
        self.follow = options.follow_plan
        self.mode = "follow_plan" if self.follow else "fixed_route"
        self.pose = route.pose(0.0)
        self.mission = Mission(route.home, route.target, options.start_time, options.goal_tolerance)
        self.log = CollisionLog(name, options.collision_distance)
        self.samples = [(options.start_time, self.pose[0], self.pose[1])]
        self.pursuit = PurePursuit(route.speed, options.lookahead)
        self.plans = 0
        """Plans followed so far."""
        self.plans_refused = 0
        """Plans not in the map frame."""
        self.goal_stamp = options.start_time
        self._lock = threading.Lock()
        self._newest: Plan | None = None
        self._followed: Plan | None = None
        self._newest_stamp = -math.inf
        if self.follow:
            self.plan_sub = node.create_subscription(Path, prefix + "plan", self._on_plan, EVENTS_QOS)

    def _on_plan(self, msg: Path) -> None:
        if msg.header.frame_id not in ("map", ""):
            with self._lock:
                self.plans_refused += 1
            return
        xy = [(p.pose.position.x, p.pose.position.y) for p in msg.poses]
        times = [stamp_seconds(p.header.stamp) for p in msg.poses]
        plan = Plan.from_poses(xy, times, stamp_seconds(msg.header.stamp))
        with self._lock:
            self._newest = plan
            self._newest_stamp = max(self._newest_stamp, plan.stamp)

    def newest_plan_stamp(self) -> float:
        """Header stamp of the newest plan received (s; -inf before any)."""
        with self._lock:
            return self._newest_stamp

    def _for_this_leg(self, plan: Plan) -> bool:
        goal, tolerance = self.mission.goal, self.mission.tolerance
        ends_at_goal = len(plan.points) > 0 and math.dist(plan.points[-1], goal) <= tolerance
        return plan.stamp >= self.goal_stamp - 1e-9 or ends_at_goal

    def has_plan_for_leg(self) -> bool:
        """Whether the newest plan received is for the current leg (or the mission is done)."""
        with self._lock:
            plan = self._newest
        return self.mission.done or (plan is not None and self._for_this_leg(plan))

    def _take_plan(self) -> None:
        with self._lock:
            plan = self._newest
        if plan is not None and plan is not self._followed and self._for_this_leg(plan):
            self._followed = plan
            self.pursuit.follow(plan)
            self.plans += 1

    def publish_goal(self, stamp: float) -> None:
        """Publishes the current goal, stamped `stamp`, yaw along the leg."""
        gx, gy = self.mission.goal
        fx, fy = self.mission.home if self.mission.phase == "outbound" else self.mission.target
        msg = PoseStamped()
        msg.header.stamp, msg.header.frame_id = time_msg(stamp), "map"
        msg.pose = _pose(gx, gy, math.atan2(gy - fy, gx - fx) % (2.0 * math.pi))
        self.node.send(self.goal_pub, msg)
        self.goal_stamp = stamp

    def move(self, stamp: float, world_time: float, h: float) -> None:
        """Flies `h` s to `stamp` (world time `world_time`): on the route, or by pure pursuit
        (holding at home once the mission is done); then checks the mission's legs."""
        if not self.follow:
            self.pose = self.route.pose(world_time)
        elif not self.mission.done:
            self._take_plan()
            self.pose = self.pursuit.step(self.pose, stamp - h, h)
        self.samples.append((stamp, self.pose[0], self.pose[1]))
        phase = self.mission.update(self.pose[:2], stamp)
        if phase == "return":
            self.pursuit.follow(None)  # hold until a plan for the return leg
            self.publish_goal(stamp)
        elif phase == "done":
            self.log.mission_end = stamp
            self.pursuit.follow(None)

    def check_collisions(self, paths: list[np.ndarray]) -> None:
        """The encounters over the poses flown since the last call, with the obstacles' `paths`
        (rows (stamp, x, y))."""
        self.log.observe(np.array(self.samples), paths)
        self.samples = self.samples[-1:]

    def statuses(self, stamp: float, final: bool = False) -> list[DiagnosticStatus]:
        """This vehicle's `mission` statuses at `stamp` (harness.mission)."""
        values = mission_values(self.name, self.mode, self.mission, self.log, stamp, self.plans)
        out = [
            DiagnosticStatus(
                level=DiagnosticStatus.WARN if self.log.mission_collisions else DiagnosticStatus.OK,
                name=MISSION,
                message=mission_message(values),
                hardware_id=self.name,
                values=[KeyValue(key=k, value=v) for k, v in values.items()],
            )
        ]
        for enc in self.log.take_finished(final):
            out.append(
                DiagnosticStatus(
                    level=DiagnosticStatus.WARN,
                    name=COLLISION,
                    message=f"obstacle {enc.obstacle} within {self.log.distance:g} m",
                    hardware_id=self.name,
                    values=[KeyValue(key=k, value=v) for k, v in enc.values().items()],
                )
            )
        return out


class SimNode(Node):
    """Publishes the world's scans, poses and truth; watches the node's answers for progress."""

    def __init__(self, options: SimOptions | None = None, name: str = "roboflag_sim", **kw):
        super().__init__(name, **kw)
        self.options = options or SimOptions()
        self.world = World(self.options.world)
        self.clock_pub = self.create_publisher(Clock, "/clock", INPUT_QOS)
        self.truth_pub = self.create_publisher(PoseArray, "ground_truth", INPUT_QOS)
        self.mission_pub = self.create_publisher(DiagnosticArray, "mission", INPUT_QOS)
        self.vehicles = [
            SimVehicle(self, k, n, r, self.options)
            for k, (n, r) in enumerate(zip(vehicle_names(self.options.world), self.world.routes))
        ]
        first = self.vehicles[0]
        self.pose_pub, self.det_pub, self.det_truth_pub = first.pose_pub, first.det_pub, first.det_truth_pub
        self._lock = threading.Lock()
        self._answered: Counter[int] = Counter()
        self._last_map_stamp = -math.inf
        self.decisions: Counter[str] = Counter()
        """Association decisions seen so far, by kind."""
        self.scans = 0
        """Scan instants so far (each vehicle scans at every one)."""
        self.detections = 0
        self.sim_time = self.options.start_time
        self.sync_timeouts = 0
        self.plan_timeouts = 0
        self.published: Counter[str] = Counter()
        """Messages published so far per topic (resolved name): what a recorder must hold."""
        self.assoc_sub = self.create_subscription(
            DiagnosticArray, "association", self._on_association, EVENTS_QOS
        )
        self.create_subscription(OccupancyGrid, "probability_map", self._on_map, MAP_QOS_SUB)

    # --- answers from the node ---------------------------------------------------------------

    def _on_association(self, msg: DiagnosticArray) -> None:
        with self._lock:
            for status in msg.status:
                values = status_values(status)
                self.decisions[values.get("decision", "?")] += 1
                try:
                    self._answered[stamp_key(float(values["scan_stamp"]))] += 1
                except (KeyError, ValueError):
                    pass

    def _on_map(self, msg: OccupancyGrid) -> None:
        with self._lock:
            self._last_map_stamp = max(self._last_map_stamp, stamp_seconds(msg.header.stamp))

    def answered(self, stamp: float, detections: int) -> bool:
        """Whether the node has answered the scans at `stamp` with `detections` detections in all."""
        with self._lock:
            return self._answered[stamp_key(stamp)] >= detections and self._last_map_stamp >= stamp - 1e-6

    # --- publishing ------------------------------------------------------------------------

    def send(self, publisher, msg) -> None:
        """Publishes `msg` on `publisher`, counted in `published`."""
        publisher.publish(msg)
        with self._lock:
            self.published[publisher.topic_name] += 1

    def publish_clock(self, seconds: float) -> None:
        """Publishes /clock at `seconds` (sim time)."""
        self.send(self.clock_pub, Clock(clock=time_msg(seconds)))

    def publish_pose(self, stamp: float, vehicle, index: int = 0) -> None:
        """Publishes vehicle `index`'s `pose` (x, y, yaw) stamped `stamp`."""
        pose = PoseStamped()
        pose.header.stamp, pose.header.frame_id = time_msg(stamp), "map"
        pose.pose = _pose(*vehicle)
        self.send(self.vehicles[index].pose_pub, pose)

    def publish_scan(self, stamp: float, scan: Scan | list[Scan], truth) -> None:
        """Publishes truth, then each vehicle's pose, detections and their truth for the scans
        (one per vehicle, in order) stamped `stamp`."""
        scans = scan if isinstance(scan, list) else [scan]
        t = time_msg(stamp)
        gt = PoseArray()
        gt.header.stamp, gt.header.frame_id = t, "map"
        gt.poses = [_pose(x, y, th) for x, y, th in truth]
        self.send(self.truth_pub, gt)
        for k, s in enumerate(scans):
            self.publish_pose(stamp, s.vehicle, k)
        # The node needs the pose of the scan's stamp: give it a head start on another writer.
        time.sleep(0.002)
        for v, s in zip(self.vehicles, scans):
            self._publish_detections(v, stamp, s)

    def _publish_detections(self, v: SimVehicle, stamp: float, scan: Scan) -> None:
        t = time_msg(stamp)
        dets, frame = scan.detections, self.options.frame
        if frame == "base_link":
            dets, frame = to_vehicle_frame(dets, scan.vehicle), v.base_frame
        elif frame != "map":
            raise ValueError(f"Unknown detection frame {frame!r} (map or base_link)")
        msg = PoseArray()
        msg.header.stamp, msg.header.frame_id = t, frame
        msg.poses = [_pose(x, y, th) for x, y, th in dets]
        self.send(v.det_pub, msg)
        labels = DiagnosticArray()
        labels.header.stamp = t
        for idx, oid in enumerate(scan.truth):
            labels.status.append(
                DiagnosticStatus(
                    level=DiagnosticStatus.OK,
                    name="harness/detection_truth",
                    message=f"obstacle {oid}" if oid else "false alarm",
                    values=[
                        KeyValue(key="scan_stamp", value=f"{stamp:.9e}"),
                        KeyValue(key="detection_index", value=str(idx)),
                        KeyValue(key="obstacle", value=str(int(oid))),
                    ],
                )
            )
        self.send(v.det_truth_pub, labels)

    def publish_mission(self, stamp: float, final: bool = False) -> None:
        """Publishes `mission`: every vehicle's statuses at `stamp`."""
        msg = DiagnosticArray()
        msg.header.stamp = time_msg(stamp)
        for v in self.vehicles:
            msg.status.extend(v.statuses(stamp, final))
        self.send(self.mission_pub, msg)

    # --- the run ---------------------------------------------------------------------------

    @property
    def node_fed(self) -> list[SimVehicle]:
        """The vehicles the probmap node is fed (`SimOptions.node_vehicles`)."""
        n = self.options.node_vehicles
        return self.vehicles[:n] if n > 0 else self.vehicles

    def _topic_publishers(self, topic: str, vehicles) -> list:
        if topic == "/clock":
            return [self.clock_pub]
        return [getattr(v, {"detections": "det_pub", "pose": "pose_pub"}[topic]) for v in vehicles]

    def wait_for_subscribers(self, timeout: float, topics=("detections", "pose"), vehicles=None) -> bool:
        """Waits (wall s) until every publisher in `topics` of `vehicles` (default: every
        vehicle's) has a subscriber."""
        vehicles = self.vehicles if vehicles is None else vehicles
        pubs = [p for t in topics for p in self._topic_publishers(t, vehicles)]
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if all(p.get_subscription_count() > 0 for p in pubs):
                return True
            time.sleep(0.05)
        return False

    def handshake(self, timeout: float, association: bool = True) -> bool:
        """Waits (wall s) until the node is wired both ways before the first scan: it subscribes
        to the `detections` and `pose` of every vehicle it is fed and to /clock, publishes
        `association` to us (unless `association` is False: a map maker without it, as the decay
        map), and (with /clock) answers sim time running up to `start_time` with a map. Without
        this the first scans can reach a best-effort subscriber that has not matched yet."""
        deadline = time.monotonic() + timeout
        topics = ("detections", "pose", "/clock") if self.options.clock else ("detections", "pose")
        while not (
            self.wait_for_subscribers(0.05, topics, self.node_fed)
            and (not association or self.assoc_sub.get_publisher_count() > 0)
        ):
            if time.monotonic() > deadline:
                return False
        if not self.options.clock:
            return True
        # Sim time starts one step before the first scan and waits there for the node's first
        # map: the node's timer then ticks in phase with the scans (at start_time + n dt), so
        # its beliefs are predicted in whole steps of dt, not a few ms and the rest.
        t0 = max(self.options.start_time - self.options.world.dt, self.options.clock_step)
        while time.monotonic() < deadline:
            with self._lock:
                if self._last_map_stamp > 0.0:
                    return True
            self.publish_clock(t0)
            time.sleep(0.02)
        return False

    def _wait(self, ready, stop: threading.Event) -> bool:
        """Waits until `ready()` (at most sync_timeout wall s); whether it became true."""
        deadline = time.monotonic() + self.options.sync_timeout
        while not ready() and not stop.is_set():
            if time.monotonic() > deadline:
                return False
            time.sleep(0.002)
        return True

    def _scan_instant(self, stamp: float, stop: threading.Event) -> None:
        """Every vehicle scans at `stamp`; publishes it all, then waits for answers if asked."""
        o = self.options
        if o.clock and not o.scan_before_clock:
            self.publish_clock(stamp)
        for v in self.vehicles:
            if not v.follow:
                v.pose = v.route.pose(self.world.time)  # exactly the route's, not summed steps
        scans = [self.world.scan(v.pose, v.index) for v in self.vehicles]
        self.publish_scan(stamp, scans, self.world.truth())
        self.publish_mission(stamp)
        self.scans += 1
        self.detections += sum(len(s.truth) for s in scans)
        count = sum(len(s.truth) for s in scans[: len(self.node_fed)]) if o.sync_association else 0
        if o.sync and not self._wait(lambda: self.answered(stamp, count), stop):
            self.sync_timeouts += 1
        if o.clock and o.scan_before_clock:
            self.publish_clock(stamp)
        following = [v for v in self.vehicles if v.follow and not v.mission.done]
        if o.sync_plan and following:
            if not self._wait(lambda: all(v.newest_plan_stamp() >= stamp - 1e-6 for v in following), stop):
                self.plan_timeouts += 1

    def _wait_for_legs(self, stop: threading.Event) -> None:
        """With `sync_plan`: waits (at most sync_timeout) until every vehicle following plans has
        one for its current leg; a wait only right after a goal switched."""
        following = [v for v in self.vehicles if v.follow]
        if all(v.has_plan_for_leg() for v in following):
            return
        if not self._wait(lambda: all(v.has_plan_for_leg() for v in following), stop):
            self.plan_timeouts += 1

    # The scan loop with its /clock sub-steps, pacing and stopping rules in one place: split, it
    # would hand half a dozen locals between the pieces.
    def run(self, stop: threading.Event | None = None, progress=None) -> None:
        """Runs the mission to `duration` (or until `stop` is set, or with `until_done` until
        every vehicle is home); needs a spinning executor when `sync` is on or plans are
        followed. `progress(sim_node)` is called after each scan."""
        o = self.options
        dt = o.world.dt
        stop = stop or threading.Event()
        steps = int(math.floor(o.duration / dt + 1e-9))
        substeps = max(1, int(round(dt / o.clock_step)))
        h = dt / substeps
        wall0 = time.monotonic()

        def pace(world_time: float) -> None:
            if o.rate > 0:
                delay = wall0 + world_time / o.rate - time.monotonic()
                if delay > 0:
                    stop.wait(delay)

        for v in self.vehicles:
            v.publish_goal(o.start_time)
        for n in range(steps + 1):
            if stop.is_set():
                break
            stamp = o.start_time + self.world.time
            self.sim_time = stamp
            self._scan_instant(stamp, stop)
            if progress:
                progress(self)
            if n == steps or (o.until_done and all(v.mission.done for v in self.vehicles)):
                break
            for k in range(1, substeps + 1):
                if k < substeps:
                    pace(self.world.time + k * h)
                for v in self.vehicles:
                    v.move(stamp + k * h, self.world.time + k * h, h)
                if o.sync_plan:
                    self._wait_for_legs(stop)
                if o.clock and k < substeps:
                    # Odometry between scans, at the clock's rate.
                    self.publish_clock(stamp + k * h)
                    for v in self.vehicles:
                        self.publish_pose(stamp + k * h, v.pose, v.index)
            pace(self.world.time + dt)
            self.world.advance(dt)
            paths = [p + (o.start_time, 0.0, 0.0) for p in self.world.paths]
            for v in self.vehicles:
                v.check_collisions(paths)
        self.publish_mission(self.sim_time, final=True)
        if o.clock and not stop.is_set():
            # One last tick past the final scan, so the node's timer step after it also fires.
            self.publish_clock(self.sim_time + dt)


def _pose(x: float, y: float, yaw: float) -> Pose:
    p = Pose()
    p.position.x, p.position.y, p.position.z = float(x), float(y), 0.0
    qx, qy, qz, qw = yaw_quaternion(float(yaw))
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = qx, qy, qz, qw
    return p


def parse_vehicle_names(count: int, names: str | None) -> tuple[str, ...]:
    """The vehicles' names from `--vehicles N` and `--vehicle-names a,b`: the names given, else
    v1..vN for N > 1, else () (one vehicle, no name)."""
    if names:
        given = tuple(n.strip() for n in names.split(","))
        if any(not n or "/" in n or " " in n for n in given) or len(set(given)) != len(given):
            raise ValueError(f"Bad vehicle names {names!r}: distinct names without '/' or spaces")
        if count not in (1, len(given)):
            raise ValueError(f"--vehicles {count} but {len(given)} names")
        return given
    if count < 1:
        raise ValueError(f"--vehicles must be at least 1, not {count}")
    return tuple(f"v{k}" for k in range(1, count + 1)) if count > 1 else ()


def add_world_arguments(parser: argparse.ArgumentParser) -> None:
    """The world, vehicle and pacing options, shared by this command line and the demo's."""
    d, w = SimOptions(), WorldConfig()
    g = parser.add_argument_group("world (paper section 5.1)")
    g.add_argument("--seed", type=int, default=w.seed, help="seed of every random draw (%(default)s)")
    g.add_argument("--duration", type=float, default=d.duration, help="mission length, sim s (%(default)s)")
    g.add_argument("--obstacles", type=int, default=w.obstacle_count, help="obstacle count l (%(default)s)")
    g.add_argument("--vehicle-speed", type=float, default=w.vehicle_speed, help="m/s (%(default)s)")
    g.add_argument(
        "--detection-probability", type=float, default=w.detection_probability, help="P_d (%(default)s)"
    )
    g.add_argument(
        "--false-alarms",
        type=float,
        default=w.false_alarm_rate,
        help="expected false alarms per scan, uniform in the cone (%(default)s)",
    )
    g.add_argument("--frame", choices=("map", "base_link"), default=d.frame, help="frame of detections")
    v = parser.add_argument_group("vehicles")
    v.add_argument(
        "--vehicles",
        type=int,
        default=1,
        help="number of vehicles N; with N > 1 they are v1..vN, on topics <name>/pose, "
        "<name>/detections, ..., each on its own lane (%(default)s)",
    )
    v.add_argument("--vehicle-names", help="the vehicles' names, comma-separated (instead of v1..vN)")
    v.add_argument(
        "--follow-plan",
        action="store_true",
        help="fly by the newest <name>/plan (pure pursuit) on a mission home -> target -> home "
        "instead of the fixed route",
    )
    v.add_argument(
        "--lookahead", type=float, default=d.lookahead, help="pure pursuit's lookahead, m (%(default)s)"
    )
    v.add_argument(
        "--goal-tolerance",
        type=float,
        default=d.goal_tolerance,
        help="a leg is done this near its goal, m (%(default)s)",
    )
    v.add_argument(
        "--vehicle-radius", type=float, default=d.vehicle_radius, help="for collisions, m (%(default)s)"
    )
    v.add_argument(
        "--obstacle-radius", type=float, default=d.obstacle_radius, help="for collisions, m (%(default)s)"
    )
    v.add_argument(
        "--until-done", action="store_true", help="end the run once every vehicle's mission is done"
    )
    v.add_argument(
        "--scan-before-clock",
        action="store_true",
        help="publish each scan (and with --sync wait for its answer) before /clock reaches its "
        "stamp, so every map stamped with it holds it",
    )
    v.add_argument(
        "--sync-plan",
        action="store_true",
        help="with --follow-plan: wait for a plan stamped at or after each scan (at most --sync-timeout)",
    )
    p = parser.add_argument_group("time")
    p.add_argument(
        "--rate",
        type=float,
        default=d.rate,
        help="sim seconds per wall second, 0 = as fast as possible (%(default)s)",
    )
    p.add_argument("--no-clock", action="store_true", help="don't publish /clock")
    p.add_argument(
        "--clock-step", type=float, default=d.clock_step, help="sim s between /clock (%(default)s)"
    )
    p.add_argument("--sync", action="store_true", help="wait for the node's answer to each scan")
    p.add_argument("--sync-timeout", type=float, default=d.sync_timeout, help="wall s (%(default)s)")


def options_from_arguments(args: argparse.Namespace) -> SimOptions:
    """SimOptions from arguments declared by `add_world_arguments` (ValueError on bad names)."""
    world = WorldConfig(
        seed=args.seed,
        obstacle_count=args.obstacles,
        vehicle_speed=args.vehicle_speed,
        detection_probability=args.detection_probability,
        false_alarm_rate=args.false_alarms,
        vehicle_names=parse_vehicle_names(args.vehicles, args.vehicle_names),
    )
    return SimOptions(
        world=world,
        duration=args.duration,
        rate=args.rate,
        clock=not args.no_clock,
        clock_step=args.clock_step,
        frame=args.frame,
        sync=args.sync,
        sync_timeout=args.sync_timeout,
        follow_plan=args.follow_plan,
        lookahead=args.lookahead,
        goal_tolerance=args.goal_tolerance,
        vehicle_radius=args.vehicle_radius,
        obstacle_radius=args.obstacle_radius,
        until_done=args.until_done,
        sync_plan=args.sync_plan,
        scan_before_clock=args.scan_before_clock,
    )


def main(argv=None) -> int:
    """`python -m harness.sim_node`: run the simulator alone (ROS arguments after --ros-args)."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from .rosutil import spinning

    argv = sys.argv[1:] if argv is None else argv
    ros_args = []
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        argv, ros_args = argv[:i], argv[i:]
    parser = argparse.ArgumentParser(
        prog="python -m harness.sim_node",
        description="RoboFlag simulator (paper section 5.1): publishes pose, detections, "
        "ground_truth, detections_truth, goal, mission and /clock; follows plan with --follow-plan.",
    )
    add_world_arguments(parser)
    parser.add_argument(
        "--wait",
        type=float,
        default=10.0,
        help="wall s to wait for a subscriber to detections before starting, 0 = don't (%(default)s)",
    )
    args = parser.parse_args(argv)
    try:
        options = options_from_arguments(args)
    except ValueError as err:
        parser.error(str(err))
    # Ctrl-C and SIGTERM end the run cleanly (KeyboardInterrupt), even when started with SIGINT
    # ignored, as background jobs of a script are.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    rclpy.init(args=["sim", *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    node = SimNode(options)
    try:
        with spinning(node):
            if args.wait > 0 and not node.wait_for_subscribers(args.wait, ("detections",)):
                print(f"no subscriber to detections after {args.wait} s: starting anyway", file=sys.stderr)
            node.run()
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())

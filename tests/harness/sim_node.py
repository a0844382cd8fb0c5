"""The RoboFlag simulator as an rclpy node: the world of `harness.roboflag` on ROS topics.

Published (names relative, so they follow namespace and remaps):

- `/clock` (rosgraph_msgs/Clock): sim time, every `clock_step` s (unless `--no-clock`);
- `pose` (geometry_msgs/PoseStamped): the vehicle pose at each scan and at each /clock step
  between scans (odometry), frame `map`;
- `detections` (geometry_msgs/PoseArray): one scan every dt, position + yaw of each detection;
  frame `map`, or `base_link` (the vehicle frame) with `--frame base_link`; empty = looked,
  saw nothing;
- `ground_truth` (geometry_msgs/PoseArray): the true obstacles at the scan's stamp, frame
  `map`; `poses[i-1]` is obstacle i (ids 1..l, fixed for the run), position (x, y, 0) and the
  heading as a rotation about z;
- `detections_truth` (diagnostic_msgs/DiagnosticArray): one status per detection of the scan,
  same stamp and order as `detections`; `name` harness/detection_truth, values `scan_stamp`
  (%.9e s), `detection_index`, `obstacle` (true id 1..l, 0 = a false alarm).

Every message of a scan carries the scan's sim-time stamp: `start_time + n * dt` (the clock
starts at `start_time`, 1 s by default, because ROS reads time 0 as "no clock yet").

Pacing: the world runs `rate` sim seconds per wall second (0 = as fast as possible). With
`sync`, it also waits (at most `sync_timeout` wall seconds) after each scan until the probmap
node has answered it (an association status per detection and a map stamped at or after the
scan), so a slow or loaded machine changes the speed of a run, not its content.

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

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Pose, PoseArray, PoseStamped
from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from .roboflag import Scan, World, WorldConfig, to_vehicle_frame
from .rosutil import (
    EVENTS_QOS,
    INPUT_QOS,
    MAP_QOS_SUB,
    stamp_seconds,
    status_values,
    time_msg,
    yaw_quaternion,
)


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
    """Sim seconds between /clock messages."""
    start_time: float = 1.0
    """Sim time of the first scan (s)."""
    frame: str = "map"
    """Frame of `detections`: `map` or `base_link`."""
    sync: bool = False
    """Wait for the node's answer to each scan before going on."""
    sync_timeout: float = 2.0
    """Longest wait for one answer (wall s)."""


def stamp_key(seconds: float) -> int:
    """A stamp rounded to the millisecond, for matching stamps printed as text."""
    return int(round(seconds * 1000.0))


class SimNode(Node):
    """Publishes the world's scans, pose and truth; watches the node's answers for progress."""

    def __init__(self, options: SimOptions | None = None, name: str = "roboflag_sim", **kw):
        super().__init__(name, **kw)
        self.options = options or SimOptions()
        self.world = World(self.options.world)
        self.clock_pub = self.create_publisher(Clock, "/clock", INPUT_QOS)
        self.pose_pub = self.create_publisher(PoseStamped, "pose", INPUT_QOS)
        self.det_pub = self.create_publisher(PoseArray, "detections", INPUT_QOS)
        self.truth_pub = self.create_publisher(PoseArray, "ground_truth", INPUT_QOS)
        self.det_truth_pub = self.create_publisher(DiagnosticArray, "detections_truth", INPUT_QOS)
        self._lock = threading.Lock()
        self._answered: Counter[int] = Counter()
        self._last_map_stamp = -math.inf
        self.decisions: Counter[str] = Counter()
        """Association decisions seen so far, by kind."""
        self.scans = 0
        self.detections = 0
        self.sim_time = self.options.start_time
        self.sync_timeouts = 0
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
        """Whether the node has answered the scan at `stamp` with `detections` detections."""
        with self._lock:
            return self._answered[stamp_key(stamp)] >= detections and self._last_map_stamp >= stamp - 1e-6

    # --- publishing ------------------------------------------------------------------------

    def publish_clock(self, seconds: float) -> None:
        """Publishes /clock at `seconds` (sim time)."""
        self.clock_pub.publish(Clock(clock=time_msg(seconds)))

    def publish_pose(self, stamp: float, vehicle) -> None:
        """Publishes `pose` (x, y, yaw) stamped `stamp`."""
        pose = PoseStamped()
        pose.header.stamp, pose.header.frame_id = time_msg(stamp), "map"
        pose.pose = _pose(*vehicle)
        self.pose_pub.publish(pose)

    def publish_scan(self, stamp: float, scan: Scan, truth) -> None:
        """Publishes truth, pose, detections and their truth for one scan stamped `stamp`."""
        t = time_msg(stamp)
        gt = PoseArray()
        gt.header.stamp, gt.header.frame_id = t, "map"
        gt.poses = [_pose(x, y, th) for x, y, th in truth]
        self.truth_pub.publish(gt)

        self.publish_pose(stamp, scan.vehicle)
        # The node needs the pose of the scan's stamp: give it a head start on another writer.
        time.sleep(0.002)

        dets = scan.detections
        frame = self.options.frame
        if frame == "base_link":
            dets = to_vehicle_frame(dets, scan.vehicle)
        elif frame != "map":
            raise ValueError(f"Unknown detection frame {frame!r} (map or base_link)")
        msg = PoseArray()
        msg.header.stamp, msg.header.frame_id = t, frame
        msg.poses = [_pose(x, y, th) for x, y, th in dets]
        self.det_pub.publish(msg)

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
        self.det_truth_pub.publish(labels)

    # --- the run ---------------------------------------------------------------------------

    def wait_for_subscribers(self, timeout: float, topics=("detections", "pose")) -> bool:
        """Waits (wall s) until every publisher in `topics` has a subscriber."""
        pubs = {"detections": self.det_pub, "pose": self.pose_pub, "/clock": self.clock_pub}
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if all(pubs[t].get_subscription_count() > 0 for t in topics):
                return True
            time.sleep(0.05)
        return False

    def handshake(self, timeout: float) -> bool:
        """Waits (wall s) until the node is wired both ways before the first scan: it subscribes
        to `detections`, `pose` and /clock, publishes `association` to us, and (with /clock)
        answers sim time running up to `start_time` with a map. Without this the first scans
        can reach a best-effort subscriber that has not matched yet."""
        deadline = time.monotonic() + timeout
        topics = ("detections", "pose", "/clock") if self.options.clock else ("detections", "pose")
        while not (self.wait_for_subscribers(0.05, topics) and self.assoc_sub.get_publisher_count() > 0):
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

    def run(self, stop: threading.Event | None = None, progress=None) -> None:
        """Runs the mission to `duration` (or until `stop` is set); needs a spinning executor
        when `sync` is on. `progress(sim_node)` is called after each scan."""
        o = self.options
        dt = o.world.dt
        stop = stop or threading.Event()
        steps = int(math.floor(o.duration / dt + 1e-9))
        substeps = max(1, int(round(dt / o.clock_step))) if o.clock else 1
        wall0 = time.monotonic()

        def pace(world_time: float) -> None:
            if o.rate > 0:
                delay = wall0 + world_time / o.rate - time.monotonic()
                if delay > 0:
                    stop.wait(delay)

        for n in range(steps + 1):
            if stop.is_set():
                return
            stamp = o.start_time + self.world.time
            self.sim_time = stamp
            if o.clock:
                self.publish_clock(stamp)
            scan = self.world.scan()
            self.publish_scan(stamp, scan, self.world.truth())
            self.scans += 1
            self.detections += len(scan.truth)
            if o.sync:
                deadline = time.monotonic() + o.sync_timeout
                while not self.answered(stamp, len(scan.truth)) and not stop.is_set():
                    if time.monotonic() > deadline:
                        self.sync_timeouts += 1
                        break
                    time.sleep(0.002)
            if progress:
                progress(self)
            if n == steps:
                break
            for k in range(1, substeps):
                pace(self.world.time + k * dt / substeps)
                if o.clock:
                    # Odometry between scans, at the clock's rate.
                    self.publish_clock(stamp + k * dt / substeps)
                    self.publish_pose(
                        stamp + k * dt / substeps, self.world.vehicle(self.world.time + k * dt / substeps)
                    )
            pace(self.world.time + dt)
            self.world.advance(dt)
        if o.clock:
            # One last tick past the final scan, so the node's timer step after it also fires.
            self.publish_clock(o.start_time + self.world.time + dt)


def _pose(x: float, y: float, yaw: float) -> Pose:
    p = Pose()
    p.position.x, p.position.y, p.position.z = float(x), float(y), 0.0
    qx, qy, qz, qw = yaw_quaternion(float(yaw))
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = qx, qy, qz, qw
    return p


def add_world_arguments(parser: argparse.ArgumentParser) -> None:
    """The world and pacing options, shared by this command line and the demo's."""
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
    """SimOptions from arguments declared by `add_world_arguments`."""
    world = WorldConfig(
        seed=args.seed,
        obstacle_count=args.obstacles,
        vehicle_speed=args.vehicle_speed,
        detection_probability=args.detection_probability,
        false_alarm_rate=args.false_alarms,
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
        "ground_truth, detections_truth and /clock.",
    )
    add_world_arguments(parser)
    parser.add_argument(
        "--wait",
        type=float,
        default=10.0,
        help="wall s to wait for a subscriber to detections before starting, 0 = don't (%(default)s)",
    )
    args = parser.parse_args(argv)
    # Ctrl-C and SIGTERM end the run cleanly (KeyboardInterrupt), even when started with SIGINT
    # ignored, as background jobs of a script are.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    rclpy.init(args=["sim", *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    node = SimNode(options_from_arguments(args))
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

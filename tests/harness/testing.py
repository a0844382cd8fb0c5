"""Helpers for the harness's pytest files: synthetic bags written straight with rosbags.

`BagBuilder` writes the same topics, types and encodings as the probmap node and the simulator
(docs/INTERFACE.md), serialised by rosbags' own CDR serialiser, without DDS. Two runs are built
with it:
- `write_hand_bag`: three scans, two static obstacles, point-mass beliefs: every scorecard
  number can be worked by hand (the test file does);
- `write_toy_run`: the RoboFlag world of `harness.roboflag` observed by a toy estimator (an
  isotropic Gaussian per track that widens at the obstacle speed, the paper's association rule
  in its (x, y) form), standing in for the node so that pictures and scorecard run on realistic
  data without it. It is not the paper's filter and proves nothing about the node.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Writer

from .bag import GridInfo, fused_map
from .recorder import STORAGES, TYPESTORE
from .roboflag import World, WorldConfig
from .standin_node import ToyEstimator

T = TYPESTORE.types


def _time(seconds: float):
    ns = int(round(seconds * 1e9))
    return T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)


def _header(stamp: float, frame: str = "map"):
    return T["std_msgs/msg/Header"](stamp=_time(stamp), frame_id=frame)


def _pose(x: float, y: float, yaw: float = 0.0):
    return T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0),
        orientation=T["geometry_msgs/msg/Quaternion"](
            x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0)
        ),
    )


def _status(name: str, message: str, values: dict, level: int = 0):
    kv = T["diagnostic_msgs/msg/KeyValue"]
    return T["diagnostic_msgs/msg/DiagnosticStatus"](
        level=level,
        name=name,
        message=message,
        hardware_id="",
        values=[kv(key=k, value=str(v)) for k, v in values.items()],
    )


def _multiarray(a: np.ndarray, labels: list[str]):
    dim = T["std_msgs/msg/MultiArrayDimension"]
    strides = [int(np.prod(a.shape[i:])) for i in range(a.ndim)]
    layout = T["std_msgs/msg/MultiArrayLayout"](
        dim=[dim(label=lab, size=int(n), stride=s) for lab, n, s in zip(labels, a.shape, strides)],
        data_offset=0,
    )
    return T["std_msgs/msg/Float32MultiArray"](layout=layout, data=a.astype(np.float32).ravel())


def _vehicle_topic(name: str, topic: str) -> str:
    """`/<name>/<topic>`, or `/<topic>` for the one vehicle without a name (`harness.sim_node`'s)."""
    return f"/{name}/{topic}" if name else f"/{topic}"


class BagBuilder:
    """A bag of the harness's topics written directly; log time = stamp (+1 ns per message)."""

    def __init__(self, path: Path, grid: GridInfo, storage: str = "mcap", custom: dict | None = None):
        self.grid = grid
        self.writer = Writer(Path(path), version=Writer.VERSION_LATEST, storage_plugin=STORAGES[storage])
        for k, v in (custom or {}).items():
            self.writer.set_custom_data(k, v if isinstance(v, str) else json.dumps(v))
        self.writer.open()
        self._conns: dict[str, object] = {}
        self._last = 0

    def write(self, topic: str, msg, stamp: float) -> None:
        """Serialises `msg` with rosbags and writes it on `topic`."""
        msgtype = msg.__msgtype__
        if topic not in self._conns:
            self._conns[topic] = self.writer.add_connection(topic, msgtype, typestore=TYPESTORE)
        self._last = max(int(round(stamp * 1e9)), self._last + 1)
        self.writer.write(self._conns[topic], self._last, TYPESTORE.serialize_cdr(msg, msgtype))

    def truth(self, stamp: float, truth: np.ndarray) -> None:
        """`ground_truth`: rows (x, y, yaw) of obstacles 1..l."""
        msg = T["geometry_msgs/msg/PoseArray"](
            header=_header(stamp), poses=[_pose(*row) for row in np.asarray(truth).reshape(-1, 3)]
        )
        self.write("/ground_truth", msg, stamp)

    def pose(self, stamp: float, vehicle, name: str = "") -> None:
        """`pose` of the vehicle (x, y, yaw); `<name>/pose` of a named one."""
        msg = T["geometry_msgs/msg/PoseStamped"](header=_header(stamp), pose=_pose(*vehicle))
        self.write(_vehicle_topic(name, "pose"), msg, stamp)

    def detections(self, stamp: float, dets: np.ndarray, truth, name: str = "") -> None:
        """`detections` (map frame) and `detections_truth` (ids, 0 = false alarm); under
        `<name>/` for a named vehicle."""
        dets = np.asarray(dets, dtype=float).reshape(-1, 3)
        msg = T["geometry_msgs/msg/PoseArray"](header=_header(stamp), poses=[_pose(*d) for d in dets])
        self.write(_vehicle_topic(name, "detections"), msg, stamp)
        statuses = [
            _status(
                "harness/detection_truth",
                f"obstacle {oid}",
                {"scan_stamp": f"{stamp:.9e}", "detection_index": i, "obstacle": int(oid)},
            )
            for i, oid in enumerate(truth)
        ]
        self.write(
            _vehicle_topic(name, "detections_truth"),
            T["diagnostic_msgs/msg/DiagnosticArray"](header=_header(stamp), status=statuses),
            stamp,
        )

    def association(self, stamp: float, decisions: list[dict]) -> None:
        """`association`: one status per decision dict (docs/INTERFACE.md keys; floats as %.9e)."""
        statuses = []
        for d in decisions:
            values = {k: (f"{v:.9e}" if isinstance(v, float) else v) for k, v in d.items()}
            statuses.append(
                _status("probmap/association", f"{d['decision']} obstacle {d['obstacle']}", values)
            )
        self.write(
            "/association",
            T["diagnostic_msgs/msg/DiagnosticArray"](header=_header(stamp), status=statuses),
            stamp,
        )

    def maps(self, stamp: float, beliefs: np.ndarray) -> None:
        """Map_T, its raw form, the raw beliefs and one grid per obstacle, as the node does."""
        g = self.grid
        info = T["nav_msgs/msg/MapMetaData"](
            map_load_time=_time(stamp),
            resolution=float(g.resolution),
            width=g.nx,
            height=g.ny,
            origin=_pose(g.origin_x, g.origin_y),
        )

        def grid(a):
            data = np.rint(100.0 * a).astype(np.int8).ravel()
            return T["nav_msgs/msg/OccupancyGrid"](header=_header(stamp), info=info, data=data)

        fused = fused_map(beliefs)
        self.write("/probability_map", grid(fused), stamp)
        self.write("/probability_map_raw", _multiarray(fused, ["row", "col"]), stamp)
        for i, b in enumerate(beliefs, start=1):
            self.write(f"/beliefs/obstacle_{i}", grid(b), stamp)
        self.write("/beliefs_raw", _multiarray(np.asarray(beliefs), ["obstacle", "row", "col"]), stamp)

    def close(self) -> None:
        """Finishes the bag."""
        self.writer.close()


def hand_grid() -> GridInfo:
    """10 x 10 cells of 1 m, lower-left corner at the origin."""
    return GridInfo(origin_x=0.0, origin_y=0.0, resolution=1.0, nx=10, ny=10)


def write_hand_bag(path: Path, storage: str = "mcap") -> None:
    """The hand-checkable run (see test_harness_scorecard.py for the numbers).

    Field 10 x 10 m, l = 2, obstacle 1 at (2.5, 2.5) and obstacle 2 at (7.5, 7.5), still.
    Scans at 1.0, 1.5, 2.0 s, one detection each, exactly on the truth:
    1.0: obstacle 1 seen, declared `new` -> track 1 (right);
    1.5: obstacle 2 seen, `matched` to track 1 (wrong: it was new), track 1 jumps to (7.5, 7.5);
    2.0: obstacle 1 seen, declared `new` -> track 2 (right for the P(error) count: no track
    stands for obstacle 1 any more; wrong for the truth's category: it was seen before).
    Beliefs after each scan are point masses on the tracks' cells, uniform for the undetected.
    """
    grid = hand_grid()
    b = BagBuilder(path, grid, storage, custom={"harness.start_time": "1.0"})
    truth = np.array([[2.5, 2.5, 0.0], [7.5, 7.5, 0.0]])
    uniform = np.full((10, 10), 0.01)

    def point(x, y):
        a = np.zeros((10, 10))
        a[int(y), int(x)] = 1.0
        return a

    steps = [
        (1.0, 1, "new", 1, 0, 0.1, [point(2.5, 2.5), uniform]),
        (1.5, 2, "matched", 1, 1, 0.3, [point(7.5, 7.5), uniform]),
        (2.0, 1, "new", 2, 1, 0.2, [point(7.5, 7.5), point(2.5, 2.5)]),
    ]
    for stamp, true_id, decision, obstacle, before, p_error, beliefs in steps:
        x, y = truth[true_id - 1, :2]
        b.truth(stamp, truth)
        b.pose(stamp, (x - 3.0, y, 0.0))
        b.detections(stamp, [[x, y, 0.0]], [true_id])
        d = {
            "scan_stamp": stamp,
            "detection_index": 0,
            "x": float(x),
            "y": float(y),
            "yaw": 0.0,
            "decision": decision,
            "obstacle": obstacle,
            "threshold": 0.01,
            "p_error": p_error,
            "detected_before": before,
        }
        b.association(stamp, [d])
        b.maps(stamp, np.array(beliefs))
    b.close()


def write_toy_run(
    path: Path, config: WorldConfig | None = None, duration: float = 30.0, storage: str = "mcap"
) -> None:
    """The RoboFlag world observed by the toy estimator (module doc), written as a bag."""
    config = config or WorldConfig()
    grid = GridInfo(config.origin_x, config.origin_y, 1.0, int(config.length), int(config.width))
    start = 1.0
    b = BagBuilder(
        path, grid, storage, custom={"harness.world": config.as_dict(), "harness.start_time": str(start)}
    )
    world = World(config)
    est = ToyEstimator(grid, config.obstacle_count, config.speed, config.sigma_xy)
    for _ in range(int(round(duration / config.dt)) + 1):
        stamp = start + world.time
        scan = world.scan()
        b.truth(stamp, world.truth())
        b.pose(stamp, scan.vehicle)
        b.detections(stamp, scan.detections, scan.truth)
        b.maps(stamp, est.beliefs(stamp))
        b.association(stamp, est.apply(stamp, scan.detections))
        b.maps(stamp, est.beliefs(stamp))
        world.advance()
    b.close()


def record_mission(bag: Path, options, storage: str = "mcap", on_scan=None, wait: float = 20.0):
    """Runs the simulator (`SimOptions`) and a recorder in this process against a node already
    started, and returns the SimNode (its counters) once the bag is closed. rclpy must be
    initialised. `on_scan(sim)` is called after every scan (to kill a node, say)."""
    import threading
    import time

    import rclpy
    from rclpy.parameter import Parameter

    from .recorder import Recorder, default_topics
    from .rosutil import spinning
    from .sim_node import SimNode

    sim = SimNode(options, name=f"sim_{time.monotonic_ns() % 10**9}")
    rec_node = rclpy.create_node(
        f"rec_{time.monotonic_ns() % 10**9}", parameter_overrides=[Parameter("use_sim_time", value=True)]
    )
    custom = {"harness.world": options.world.as_dict(), "harness.start_time": str(options.start_time)}
    topics = default_topics(options.world.obstacle_count, options.world.vehicle_names)
    try:
        with (
            Recorder(rec_node, bag, topics, storage, custom) as rec,
            spinning(sim, rec_node),
        ):
            if not sim.handshake(wait):
                raise TimeoutError(f"The node did not answer on its topics within {wait} s")
            deadline = time.monotonic() + wait
            while rec.publisher_counts().get("/probability_map", 0) == 0:
                if time.monotonic() > deadline:
                    raise TimeoutError("The recorder did not match the node's map publisher")
                time.sleep(0.05)
            sim.run(threading.Event(), on_scan)
            deadline = time.monotonic() + 5.0
            while not sim.answered(sim.sim_time, 0) and time.monotonic() < deadline:
                time.sleep(0.05)
            time.sleep(0.3)
            rec.wait_for_counts(dict(sim.published), 30.0)  # the executor may be behind
    finally:
        sim.destroy_node()
        rec_node.destroy_node()
    sim.recorded = dict(rec.counts)
    return sim


class ScriptedScans:
    """Exact scans sent to the node from an rclpy node spun elsewhere (the `ros_node` fixture):
    /clock, `pose` and `detections` in, `association` and the maps out."""

    def __init__(self, node):
        import threading

        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseArray, PoseStamped
        from nav_msgs.msg import OccupancyGrid
        from rosgraph_msgs.msg import Clock

        from .rosutil import EVENTS_QOS, INPUT_QOS, MAP_QOS_SUB

        self.node = node
        self._lock = threading.Lock()
        self.decisions = []
        self.map_stamps: list[float] = []
        self.clock_pub = node.create_publisher(Clock, "/clock", INPUT_QOS)
        self.pose_pub = node.create_publisher(PoseStamped, "pose", INPUT_QOS)
        self.det_pub = node.create_publisher(PoseArray, "detections", INPUT_QOS)
        self.assoc_sub = node.create_subscription(DiagnosticArray, "association", self._on_assoc, EVENTS_QOS)
        self.map_sub = node.create_subscription(OccupancyGrid, "probability_map", self._on_map, MAP_QOS_SUB)

    def _on_assoc(self, msg) -> None:
        from .bag import Decision

        with self._lock:
            self.decisions += [Decision.parse(s, 0) for s in msg.status]

    def _on_map(self, msg) -> None:
        from .rosutil import stamp_seconds

        with self._lock:
            self.map_stamps.append(stamp_seconds(msg.header.stamp))

    def wait_ready(self, timeout: float = 20.0) -> None:
        """Until the node subscribes to our inputs and publishes `association` to us."""
        import time

        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if (
                self.det_pub.get_subscription_count()
                and self.pose_pub.get_subscription_count()
                and self.clock_pub.get_subscription_count()
                and self.assoc_sub.get_publisher_count()
            ):
                time.sleep(0.5)  # discovery completes on the node's side too
                return
            time.sleep(0.05)
        raise TimeoutError(f"The node did not match the scripted topics within {timeout} s")

    def clock(self, t: float) -> None:
        """Publishes /clock = t (s)."""
        from rosgraph_msgs.msg import Clock

        from .rosutil import time_msg

        self.clock_pub.publish(Clock(clock=time_msg(t)))

    def idle(self, t0: float, t1: float, step: float = 0.1, pause: float = 0.005) -> None:
        """Lets sim time run from t0 to t1 with no scan (the node predicts on its timer)."""
        import time

        n = int(round((t1 - t0) / step))
        for k in range(n + 1):
            self.clock(t0 + k * step)
            time.sleep(pause)

    def scan(self, t: float, vehicle, detections, timeout: float = 15.0):
        """One scan at sim time t: /clock, `pose` (x, y, yaw) then `detections` [(x, y, yaw)]
        in the map frame; returns the node's decisions on it, by detection index."""
        import time

        from geometry_msgs.msg import PoseArray, PoseStamped

        from .rosutil import time_msg
        from .sim_node import _pose

        self.clock(t)
        pose = PoseStamped()
        pose.header.stamp, pose.header.frame_id = time_msg(t), "map"
        pose.pose = _pose(*vehicle)
        self.pose_pub.publish(pose)
        time.sleep(0.002)  # the pose first: the node needs the pose of the scan's stamp
        msg = PoseArray()
        msg.header.stamp, msg.header.frame_id = time_msg(t), "map"
        msg.poses = [_pose(*d) for d in detections]
        self.det_pub.publish(msg)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                got = [d for d in self.decisions if abs(d.stamp - t) < 1e-6]
                mapped = any(abs(s - t) < 1e-6 for s in self.map_stamps)
            if len(got) >= len(detections) and mapped:
                return sorted(got, key=lambda d: d.index)
            time.sleep(0.01)
        raise TimeoutError(
            f"No answer from the node to the scan at {t} s within {timeout} s (got {len(got)})"
        )

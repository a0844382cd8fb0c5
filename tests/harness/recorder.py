"""Records the simulator's and the probmap node's topics into a rosbag2 bag with `rosbags`.

Subscriptions are rclpy's, with `raw=True`: each callback gets the message's serialised CDR
bytes exactly as they came over the wire, and those bytes go into the bag unchanged (what
`ros2 bag record` does). Why not rosbags' serialiser: re-encoding would record our reading of
the message, not the node's; with the wire bytes, reading the bag back with rosbags' own
deserialiser (`harness.bag`) independently checks the node's (ros2-client's) encoding.
Message definitions and RIHS01 type hashes come from rosbags' ROS 2 Kilted typestore (they equal
the hashes of the Kilted packages rclpy uses), so the bag is self-describing: any rosbag2 tool
reads it without our message packages.

Storage: MCAP (default) or sqlite3, rosbag2 format version 9. Log time is the recorder node's
clock (sim time when `use_sim_time`), made strictly increasing so receive order survives.

QoS per topic (subscriber side, matching docs/INTERFACE.md's publishers): maps, beliefs and the
simulator's `goal` reliable + transient local (so the latched last one is recorded too); every
other topic (`association`, `obstacles`, `/diagnostics`, `plan`, the simulator's inputs, truth,
`mission` and `/clock`) reliable + volatile with `harness.rosutil.EVENTS_QOS`'s deep history: the
executor that takes the messages may fall far behind on a loaded machine (poses and /clock come
20 per sim second each, the run faster than real time), and whatever a subscription's history
cannot hold until then is lost. The offered QoS written into the bag is the publisher's, so `ros2 bag play`
re-offers transient local on the maps. `/clock` is recorded (the sim time of the run) so that a
run can be replayed with its clock.

Run `python -m harness.recorder --help` for the command line.
"""

from __future__ import annotations

import argparse
import json
import queue
import signal
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from .rosutil import EVENTS_QOS, INPUT_QOS, MAP_QOS_PUB, MAP_QOS_SUB

TYPESTORE = get_typestore(Stores.ROS2_KILTED)
"""rosbags' typestore for ROS 2 Kilted (the distribution of the rclpy wheels we use)."""

STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
"""Storage plugins by their rosbag2 names."""

@dataclass(frozen=True)
class TopicSpec:
    """One recorded topic: name (relative ones follow the recorder's namespace), type, QoS."""

    name: str
    msgtype: str
    """Type in rosbags' form, e.g. `nav_msgs/msg/OccupancyGrid`."""
    latched: bool = False
    """Transient local (the maps and beliefs)."""
    inputs: bool = False
    """One of the simulator's own volatile publishers (`harness.rosutil.INPUT_QOS`)."""


def default_topics(obstacle_count: int = 8, vehicles=()) -> list[TopicSpec]:
    """/clock, the simulator's topics for `vehicles` (names; empty = the one vehicle without a
    prefix), the truth, and every node output of docs/INTERFACE.md for `obstacle_count`
    obstacles, with a planner's `plan` per vehicle."""
    grid, floats = "nav_msgs/msg/OccupancyGrid", "std_msgs/msg/Float32MultiArray"
    diag, pose = "diagnostic_msgs/msg/DiagnosticArray", "geometry_msgs/msg/PoseStamped"
    topics = [TopicSpec("/clock", "rosgraph_msgs/msg/Clock", inputs=True)]
    for name in vehicles or [""]:
        prefix = f"{name}/" if name else ""
        topics += [
            TopicSpec(prefix + "pose", pose, inputs=True),
            TopicSpec(prefix + "detections", "geometry_msgs/msg/PoseArray", inputs=True),
            TopicSpec(prefix + "detections_truth", diag, inputs=True),
            TopicSpec(prefix + "goal", pose, latched=True),
            TopicSpec(prefix + "plan", "nav_msgs/msg/Path"),
        ]
    topics += [
        TopicSpec("ground_truth", "geometry_msgs/msg/PoseArray", inputs=True),
        TopicSpec("mission", diag, inputs=True),
        TopicSpec("probability_map", grid, latched=True),
        TopicSpec("probability_map_raw", floats, latched=True),
        TopicSpec("beliefs_raw", floats, latched=True),
        TopicSpec("association", diag),
        TopicSpec("obstacles", "visualization_msgs/msg/MarkerArray"),
        TopicSpec("/diagnostics", diag),
    ]
    topics += [TopicSpec(f"beliefs/obstacle_{i}", grid, latched=True) for i in range(1, obstacle_count + 1)]
    return topics


def _rclpy_type(msgtype: str):
    pkg, _, name = msgtype.split("/")
    module = __import__(f"{pkg}.msg", fromlist=[name])
    return getattr(module, name)


def _bag_qos(profile: QoSProfile) -> Qos:
    zero = QosTime(sec=0, nsec=0)
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=profile.depth,
        reliability=QosReliability(int(profile.reliability)),
        durability=QosDurability(int(profile.durability)),
        deadline=zero,
        lifespan=zero,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=zero,
        avoid_ros_namespace_conventions=False,
    )


class Recorder:
    """Raw rclpy subscriptions on `node` written into a new bag at `path`.

    Use as a context manager (or `open()` / `close()`); the bag is valid only after `close()`.
    `counts[topic]` is the number of messages written per (resolved) topic name.
    """

    def __init__(
        self,
        node: Node,
        path: Path | str,
        topics: list[TopicSpec] | None = None,
        storage: str = "mcap",
        custom_data: dict[str, object] | None = None,
    ):
        if storage not in STORAGES:
            raise ValueError(f"Unknown storage {storage!r} (mcap or sqlite3)")
        self.node = node
        self.path = Path(path)
        self.topics = topics if topics is not None else default_topics()
        self.storage = storage
        self.custom_data = custom_data or {}
        self.counts: dict[str, int] = {}
        self._conns = []
        self._subs = []
        self._lock = threading.Lock()
        self._queue: queue.Queue = queue.Queue()
        self._thread: threading.Thread | None = None
        self._closed = False
        self._last_ns = 0
        self.error: BaseException | None = None
        """What stopped the writer thread, if anything did."""

    def open(self) -> Recorder:
        """Creates the bag and starts the subscriptions.

        One thread owns the rosbags Writer (sqlite3 objects must stay in the thread that made
        them); callbacks only queue the bytes, so a slow disk never stalls the executor."""
        ready = threading.Event()
        failure: list[BaseException] = []
        self._thread = threading.Thread(
            target=self._write_loop, args=(ready, failure), name="recorder", daemon=True
        )
        self._thread.start()
        ready.wait()
        if failure:
            raise failure[0]
        for spec, conn in zip(self.topics, self._conns):
            name = conn.topic
            self.counts[name] = 0
            qos = MAP_QOS_SUB if spec.latched else EVENTS_QOS
            self._subs.append(
                self.node.create_subscription(
                    _rclpy_type(spec.msgtype), name, self._callback(name, conn), qos, raw=True
                )
            )
        return self

    def _write_loop(self, ready: threading.Event, failure: list) -> None:
        try:
            writer = Writer(self.path, version=Writer.VERSION_LATEST, storage_plugin=STORAGES[self.storage])
            for key, value in self.custom_data.items():
                writer.set_custom_data(key, value if isinstance(value, str) else json.dumps(value))
            writer.open()
            for spec in self.topics:
                offered = MAP_QOS_PUB if spec.latched else (INPUT_QOS if spec.inputs else EVENTS_QOS)
                self._conns.append(
                    writer.add_connection(
                        self.node.resolve_topic_name(spec.name),
                        spec.msgtype,
                        typestore=TYPESTORE,
                        offered_qos_profiles=[_bag_qos(offered)],
                    )
                )
        except BaseException as err:  # handed to open()
            failure.append(err)
            ready.set()
            return
        ready.set()
        try:
            while True:
                item = self._queue.get()
                if item is None:
                    break
                writer.write(*item)
        except BaseException as err:  # handed to close()
            self.error = err
            writer.abort()
            return
        writer.close()

    def _callback(self, name, conn):
        def write(data: bytes) -> None:
            with self._lock:
                if self._closed:
                    return
                now = self.node.get_clock().now().nanoseconds
                self._last_ns = max(now, self._last_ns + 1)
                self._queue.put((conn, self._last_ns, data))
                self.counts[name] += 1

        return write

    def publisher_counts(self) -> dict[str, int]:
        """Matched publishers per recorded topic."""
        return {s.topic_name: s.get_publisher_count() for s in self._subs}

    def wait_for_counts(self, expected: dict[str, int], timeout: float) -> bool:
        """Waits (wall s, bounded) until at least `expected[topic]` messages are written for each
        topic (resolved names); whether they were. The executor may still be taking messages
        a publisher sent long ago: wait for what the bag must hold before closing it."""
        import time

        deadline = time.monotonic() + timeout
        while True:
            with self._lock:
                if all(self.counts.get(t, 0) >= n for t, n in expected.items()):
                    return True
            if time.monotonic() > deadline:
                return False
            time.sleep(0.02)

    def close(self) -> None:
        """Stops recording and finishes the bag (metadata.yaml written)."""
        for sub in self._subs:
            self.node.destroy_subscription(sub)
        self._subs.clear()
        with self._lock:
            if self._closed:
                return
            self._closed = True
        if self._thread is not None:
            self._queue.put(None)
            self._thread.join()
        if self.error is not None:
            raise RuntimeError(f"Writing the bag {self.path} failed") from self.error

    def __enter__(self) -> Recorder:
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()


def main(argv=None) -> int:
    """`python -m harness.recorder OUT`: record until Ctrl-C (ROS arguments after --ros-args)."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from .rosutil import spinning

    argv = sys.argv[1:] if argv is None else argv
    ros_args = []
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        argv, ros_args = argv[:i], argv[i:]
    parser = argparse.ArgumentParser(
        prog="python -m harness.recorder",
        description="Record the RoboFlag inputs, truth and every probmap output into a rosbag2 bag.",
    )
    parser.add_argument("out", type=Path, help="bag directory to create (must not exist)")
    parser.add_argument("--storage", choices=sorted(STORAGES), default="mcap")
    parser.add_argument("--obstacles", type=int, default=8, help="l, for beliefs/obstacle_<i> (%(default)s)")
    parser.add_argument(
        "--vehicles", type=int, default=1, help="N, for <name>/pose etc. of v1..vN when N > 1 (%(default)s)"
    )
    parser.add_argument("--vehicle-names", help="the vehicles' names, comma-separated (instead of v1..vN)")
    parser.add_argument("--use-sim-time", action="store_true", help="log time from /clock")
    args = parser.parse_args(argv)
    from .sim_node import parse_vehicle_names

    try:
        vehicles = parse_vehicle_names(args.vehicles, args.vehicle_names)
    except ValueError as err:
        parser.error(str(err))
    # Ctrl-C and SIGTERM end the run cleanly (KeyboardInterrupt), even when started with SIGINT
    # ignored, as background jobs of a script are.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    rclpy.init(args=["recorder", *ros_args], signal_handler_options=SignalHandlerOptions.NO)
    from rclpy.parameter import Parameter

    node = rclpy.create_node(
        "probmap_recorder",
        parameter_overrides=[Parameter("use_sim_time", value=args.use_sim_time)],
    )
    recorder = Recorder(node, args.out, default_topics(args.obstacles, vehicles), storage=args.storage)
    try:
        with recorder, spinning(node):
            threading.Event().wait()
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    print(json.dumps(recorder.counts, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

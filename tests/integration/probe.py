"""The rclpy side of the node's integration tests: a `Probe` drives one running node and watches it.

A `Probe` holds rclpy publishers of the node's inputs (`pose`, `detections`, `/clock`),
collectors of its outputs, and waits on them, every wait bounded by a timeout. Times are floats
in seconds; with simulated time the test publishes `/clock`, so stamps and ticks are
deterministic.
"""

import math
import threading

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Pose, PoseArray, PoseStamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from visualization_msgs.msg import MarkerArray

from conftest import wait_for

# The paper's defaults (docs/INTERFACE.md): l obstacles on a 60 x 40 m field of 1 m cells.
OBSTACLES = 8
FIELD_AREA = 60.0 * 40.0
CELL_AREA = 1.0
THRESHOLD = 1.0 / (2.0 * math.pi * FIELD_AREA)  # 1/(4800*pi): a uniform prior's p

READY_TIMEOUT = 30.0
MESSAGE_TIMEOUT = 10.0


def latched_qos(depth: int = 1) -> QoSProfile:
    """Reliable, transient local: what the node's map topics offer."""
    return QoSProfile(
        depth=depth,
        history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


def reliable_qos(depth: int = 50) -> QoSProfile:
    return QoSProfile(
        depth=depth,
        history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )


def stamp(t: float) -> Time:
    nanos = round(t * 1e9)
    return Time(sec=nanos // 1_000_000_000, nanosec=nanos % 1_000_000_000)


def seconds(s: Time) -> float:
    return s.sec + s.nanosec * 1e-9


def yaw_quaternion(yaw: float):
    return (0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))


def make_pose(x: float, y: float, yaw: float = 0.0, q=None) -> Pose:
    p = Pose()
    p.position.x, p.position.y = float(x), float(y)
    qx, qy, qz, qw = q if q is not None else yaw_quaternion(yaw)
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = qx, qy, qz, qw
    return p


def status_dict(status) -> dict:
    """A DiagnosticStatus as {'level', 'name', 'message', 'values': {key: value}}, keys in order."""
    level = status.level if isinstance(status.level, int) else int.from_bytes(status.level, "little")
    return {
        "level": level,
        "name": status.name,
        "message": status.message,
        "keys": [kv.key for kv in status.values],
        "values": {kv.key: kv.value for kv in status.values},
    }


class Collector:
    """Keeps every message of one subscription; the callbacks run on the spinning thread."""

    def __init__(self, node, msg_type, topic: str, qos):
        self.topic = topic
        self._lock = threading.Lock()
        self._messages = []
        self.subscription = node.create_subscription(msg_type, topic, self._take, qos)

    def _take(self, msg):
        with self._lock:
            self._messages.append(msg)

    def messages(self) -> list:
        with self._lock:
            return list(self._messages)

    def wait(self, predicate, timeout: float = MESSAGE_TIMEOUT, what: str = ""):
        """The first message satisfying `predicate`, waiting at most `timeout` seconds."""
        found = []

        def check():
            for m in self.messages():
                if predicate(m):
                    found.append(m)
                    return True
            return False

        wait_for(check, timeout, what or f"a matching message on {self.topic}")
        return found[0]

    def wait_matched(self, timeout: float = READY_TIMEOUT):
        wait_for(
            lambda: self.subscription.get_publisher_count() >= 1,
            timeout,
            f"a publisher of {self.topic} to match",
        )


class Probe:
    """One running probmap node and the rclpy ends of its topics."""

    def __init__(self, ros_node, proc, namespace: str, node_name: str):
        self.ros_node = ros_node
        self.proc = proc
        self.namespace = namespace
        self.fqn = f"{namespace.rstrip('/')}/{node_name}"
        self.health_name = f"{self.fqn.lstrip('/')}: health"
        n = ros_node
        self.pose_pub = n.create_publisher(PoseStamped, self.topic("pose"), 10)
        self.scan_pub = n.create_publisher(PoseArray, self.topic("detections"), 10)
        self.clock_pub = n.create_publisher(Clock, "/clock", 10)
        self.association = Collector(n, DiagnosticArray, self.topic("association"), reliable_qos(100))
        self.markers = Collector(n, MarkerArray, self.topic("obstacles"), reliable_qos(20))
        self.diagnostics = Collector(n, DiagnosticArray, "/diagnostics", reliable_qos(50))

    def topic(self, name: str) -> str:
        return name if name.startswith("/") else f"{self.namespace.rstrip('/')}/{name}"

    def alive(self) -> bool:
        return self.proc.alive()

    # --- readiness ---

    def wait_ready(self, sim: bool = False, timeout: float = READY_TIMEOUT, pose_pub=None):
        """Until the node reports its health and every input and volatile output is matched;
        `pose_pub` is the vehicle pose's publisher when it is not `pose` (another pose_source)."""
        self.wait_health(lambda h: True, timeout, "the node's first /diagnostics")
        pubs = [pose_pub or self.pose_pub, self.scan_pub] + ([self.clock_pub] if sim else [])
        for pub in pubs:
            wait_for(
                lambda pub=pub: pub.get_subscription_count() >= 1,
                timeout,
                f"the node to subscribe {pub.topic_name}",
            )
        self.association.wait_matched(timeout)
        self.markers.wait_matched(timeout)

    # --- health ---

    def healths(self) -> list:
        out = []
        for arr in self.diagnostics.messages():
            for s in arr.status:
                if s.name == self.health_name:
                    out.append(status_dict(s))
        return out

    def wait_health(self, predicate, timeout: float = MESSAGE_TIMEOUT, what: str = ""):
        """The first health report (after now) satisfying `predicate(status_dict)`."""
        seen = len(self.healths())
        found = []

        def check():
            for h in self.healths()[max(seen - 1, 0):]:
                if predicate(h):
                    found.append(h)
                    return True
            return False

        wait_for(check, timeout, what or "a matching health report on /diagnostics")
        return found[0]

    def counter(self, key: str) -> int:
        hs = self.healths()
        return int(hs[-1]["values"][key]) if hs else 0

    def wait_counter(self, key: str, at_least: int, timeout: float = MESSAGE_TIMEOUT):
        return self.wait_health(
            lambda h: int(h["values"][key]) >= at_least,
            timeout,
            f"/diagnostics {key} >= {at_least}",
        )

    # --- inputs ---

    def set_clock(self, t: float):
        self.clock_pub.publish(Clock(clock=stamp(t)))

    def send_pose(self, t: float, x: float, y: float, yaw: float = 0.0, frame: str = "map", q=None):
        msg = PoseStamped()
        msg.header.stamp = stamp(t)
        msg.header.frame_id = frame
        msg.pose = make_pose(x, y, yaw, q)
        self.pose_pub.publish(msg)

    def send_scan(self, t: float, detections, frame: str = "map"):
        """detections: (x, y, yaw) tuples, or Pose messages as they are."""
        msg = PoseArray()
        msg.header.stamp = stamp(t)
        msg.header.frame_id = frame
        msg.poses = [d if isinstance(d, Pose) else make_pose(*d) for d in detections]
        # Statuses of this scan arrive after this point (a repeated stamp must not find old ones).
        self._association_mark = len(self.association.messages())
        self.scan_pub.publish(msg)

    # --- outputs ---

    def wait_association(self, t: float, timeout: float = MESSAGE_TIMEOUT) -> list:
        """The statuses (as dicts) of the scan stamped `t` sent last."""
        want = stamp(t)
        mark = getattr(self, "_association_mark", 0)
        found = []

        def check():
            for a in self.association.messages()[mark:]:
                if a.header.stamp.sec == want.sec and a.header.stamp.nanosec == want.nanosec:
                    found.append(a)
                    return True
            return False

        wait_for(check, timeout, f"association statuses of the scan stamped {t}")
        return [status_dict(s) for s in found[0].status]

    def latched(self, msg_type, name: str):
        """A late-joining transient-local subscriber of output `name`."""
        return Collector(self.ros_node, msg_type, self.topic(name), latched_qos())



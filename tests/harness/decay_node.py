"""The decay map (`harness.decay_map`) on ROS topics, as probmap_node's topics and encodings.

Subscribes `pose` (geometry_msgs/PoseStamped) and `detections` (geometry_msgs/PoseArray), best
effort, volatile, keep last 10; publishes `probability_map` (nav_msgs/OccupancyGrid) and, with
`publish.raw`, `probability_map_raw` (std_msgs/Float32MultiArray), reliable, transient local,
keep last 1 (docs/INTERFACE.md "Outputs" and "Encodings"). A scan in `base_frame` is
transformed by the pose at its stamp; a scan in another frame, or with no pose at its stamp, is
skipped with a warning. With `publish.after_scans_only` the timer publishes only until the
first scan, then the maps come after scans only: a planner that plans on each new map plans
once per scan, on the scan's map (the closed loop's setting, `harness.closed_loop`). Run it
with `python -m harness.decay_map` (its module doc lists the parameters).
"""

from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import PoseArray, PoseStamped
from nav_msgs.msg import OccupancyGrid
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float32MultiArray, MultiArrayDimension

from .bag import GridInfo
from .decay_map import DEFAULT_HIT, DEFAULT_TAU_S, DecayMap, PoseHistory, encode_percent
from .metrics import uniform_prior
from .roboflag import to_map_frame
from .rosutil import MAP_QOS_PUB, quaternion_yaw, stamp_seconds, time_msg

INPUT_QOS_SUB = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
"""probmap_node's input QoS: best effort (matches reliable and best-effort publishers)."""

PARAMETERS = {
    "frame_id": "map",
    "base_frame": "base_link",
    "dt": 0.5,
    "field.length": 60.0,
    "field.width": 40.0,
    "field.origin_x": -30.0,
    "field.origin_y": -20.0,
    "resolution": 1.0,
    "obstacle_count": 8,
    "sensor.range": 10.0,
    "sensor.angle": math.pi / 3.0,
    "decay.tau": DEFAULT_TAU_S,
    "decay.hit": DEFAULT_HIT,
    "decay.free": 0.0,
    "decay.prior": -1.0,
    "publish.raw": True,
    "publish.after_scans_only": False,
}
"""Declared parameters and defaults (probmap_node's names and defaults where it has them)."""


class DecayNode(Node):
    """The live decay map (module doc)."""

    def __init__(self, name: str = "probmap_decay", **kw):
        super().__init__(name, **kw)
        p = {k: self.declare_parameter(k, v).value for k, v in PARAMETERS.items()}
        res = float(p["resolution"])
        self.grid = GridInfo(
            origin_x=float(p["field.origin_x"]),
            origin_y=float(p["field.origin_y"]),
            resolution=res,
            nx=int(round(float(p["field.length"]) / res)),
            ny=int(round(float(p["field.width"]) / res)),
        )
        prior = float(p["decay.prior"])
        if prior < 0:
            prior = uniform_prior(res * res, self.grid.area, int(p["obstacle_count"]))
        self.map = DecayMap(
            self.grid,
            float(p["decay.tau"]),
            prior,
            float(p["sensor.range"]),
            float(p["sensor.angle"]),
            float(p["decay.hit"]),
            float(p["decay.free"]),
        )
        self.frame_id, self.base_frame = str(p["frame_id"]), str(p["base_frame"])
        self.after_scans_only = bool(p["publish.after_scans_only"])
        self.poses = PoseHistory()
        self.map_pub = self.create_publisher(OccupancyGrid, "probability_map", MAP_QOS_PUB)
        self.raw_pub = (
            self.create_publisher(Float32MultiArray, "probability_map_raw", MAP_QOS_PUB)
            if p["publish.raw"]
            else None
        )
        self.create_subscription(PoseStamped, "pose", self._on_pose, INPUT_QOS_SUB)
        self.create_subscription(PoseArray, "detections", self._on_detections, INPUT_QOS_SUB)
        self.create_timer(float(p["dt"]), self._on_tick)
        self.get_logger().info(
            f"decay map: {self.grid.nx} x {self.grid.ny} cells of {res} m, tau {self.map.tau} s, "
            f"prior {prior:.6g}"
        )

    def _on_pose(self, msg: PoseStamped) -> None:
        if msg.header.frame_id not in ("", self.frame_id):
            frame = msg.header.frame_id
            self.get_logger().warn(f"Pose in frame {frame!r} ignored (map frame {self.frame_id!r})")
            return
        q = msg.pose.orientation
        self.poses.add(
            stamp_seconds(msg.header.stamp), (msg.pose.position.x, msg.pose.position.y, quaternion_yaw(q))
        )

    def _on_detections(self, msg: PoseArray) -> None:
        stamp = stamp_seconds(msg.header.stamp)
        pose = self.poses.at(stamp)
        if pose is None:
            self.get_logger().warn(f"Scan at {stamp:.9f} s skipped: no vehicle pose at its stamp")
            return
        dets = np.array(
            [(p.position.x, p.position.y, quaternion_yaw(p.orientation)) for p in msg.poses], dtype=float
        ).reshape(-1, 3)
        if msg.header.frame_id == self.base_frame:
            dets = to_map_frame(dets, pose)
        elif msg.header.frame_id not in ("", self.frame_id):
            self.get_logger().warn(f"Scan in frame {msg.header.frame_id!r} skipped")
            return
        self.map.update(stamp, pose, dets)
        self._publish(self.map.time)

    def _on_tick(self) -> None:
        now = self.get_clock().now().nanoseconds * 1e-9
        if now <= 0.0:  # sim time before the first /clock
            return
        if self.after_scans_only and self.map.time is not None:
            return
        self._publish(now if self.map.time is None else max(now, self.map.time))

    def _publish(self, t: float) -> None:
        value = self.map.map_at(t)
        g = self.grid
        msg = OccupancyGrid()
        msg.header.stamp, msg.header.frame_id = time_msg(t), self.frame_id
        msg.info.map_load_time = msg.header.stamp
        msg.info.resolution = float(g.resolution)
        msg.info.width, msg.info.height = g.nx, g.ny
        msg.info.origin.position.x, msg.info.origin.position.y = g.origin_x, g.origin_y
        msg.info.origin.orientation.w = 1.0
        msg.data = encode_percent(value).ravel().tolist()
        self.map_pub.publish(msg)
        if self.raw_pub is not None:
            raw = Float32MultiArray()
            raw.layout.dim = [
                MultiArrayDimension(label="row", size=g.ny, stride=g.ny * g.nx),
                MultiArrayDimension(label="col", size=g.nx, stride=g.nx),
            ]
            raw.data = value.astype(np.float32).ravel().tolist()
            self.raw_pub.publish(raw)

"""A stand-in for probmap_node in Python, for testing the harness itself (NOT the paper's filter).

It speaks the outputs of docs/INTERFACE.md (`probability_map`, `probability_map_raw`,
`beliefs/obstacle_<i>`, `beliefs_raw`, `association`) from a toy estimator: each track is an
isotropic Gaussian in (x, y) centred on its last detection, widening at 0.6 v_m per second; a
detection is scored with the paper's rule in its (x, y) form (p_i = sum_c g(c) h_i(c) / cell
area against the threshold 1 / |R|), with the eq. 9-11 P(error) on that scale. No headings, no
motion model, no negative information, greedy (not joint) assignment within a scan.

Its only job: let the demo, the recorder, the bag reader, the pictures and the scorecard be
exercised over real DDS while the Rust node is being written, and let synthetic bags
(`harness.testing.write_toy_run`) look like real runs. `python -m harness.standin_node
--ros-args -p use_sim_time:=true ...` (parameters it does not use are accepted and ignored).
"""

from __future__ import annotations

import math
import sys
from math import erf, sqrt

import numpy as np

from .bag import GridInfo, fused_map
from .roboflag import to_map_frame

_CDF = np.vectorize(lambda z: 0.5 * (1.0 + erf(z / sqrt(2.0))))


def gaussian_mass(grid: GridInfo, mean, sigma: float) -> np.ndarray:
    """Mass per cell of an isotropic Gaussian integrated over each cell (erf), renormalised."""
    edges_x = grid.origin_x + np.arange(grid.nx + 1) * grid.resolution
    edges_y = grid.origin_y + np.arange(grid.ny + 1) * grid.resolution
    px = np.diff(_CDF((edges_x - mean[0]) / sigma))
    py = np.diff(_CDF((edges_y - mean[1]) / sigma))
    m = np.outer(py, px)
    s = m.sum()
    return m / s if s > 0 else np.full_like(m, 1.0 / m.size)


class ToyEstimator:
    """The toy estimator of the module doc."""

    def __init__(self, grid: GridInfo, obstacle_count: int, speed: float = 5.0, sigma_xy: float = 0.5):
        self.grid, self.l, self.speed, self.sigma_xy = grid, obstacle_count, speed, sigma_xy
        self.tracks: dict[int, tuple[np.ndarray, float]] = {}

    def beliefs(self, t: float) -> np.ndarray:
        """(l, ny, nx) P_i(c) at time t (s)."""
        g = self.grid
        out = np.full((self.l, g.ny, g.nx), g.resolution**2 / g.area)
        for i, (mean, t_last) in self.tracks.items():
            sigma = math.hypot(self.sigma_xy, 0.6 * self.speed * max(t - t_last, 0.0))
            out[i - 1] = gaussian_mass(g, mean, sigma)
        return out

    def apply(self, stamp: float, detections: np.ndarray) -> list[dict]:
        """Associates and applies one scan (map frame); returns docs/INTERFACE.md status values."""
        g, l = self.grid, self.l
        area, cell = g.area, g.resolution**2
        prior = self.beliefs(stamp)
        detected = sorted(self.tracks)
        decisions, used = [], set()
        for idx, det in enumerate(np.asarray(detections, dtype=float).reshape(-1, 3)):
            gm = gaussian_mass(g, det[:2], self.sigma_xy)
            m = len(self.tracks)
            p = {i: float((gm * prior[i - 1]).sum() / cell) for i in detected}
            free = {i: v for i, v in p.items() if i not in used}
            threshold = 1.0 / area
            k = max(free, key=free.get) if free else None
            s = area * sum(p.values())
            d = {
                "scan_stamp": stamp,
                "detection_index": idx,
                "x": float(det[0]),
                "y": float(det[1]),
                "yaw": float(det[2]),
                "threshold": threshold,
                "detected_before": m,
            }
            if k is not None and (free[k] > threshold or m == l):
                d.update(
                    decision="matched" if free[k] > threshold else "forced",
                    obstacle=k,
                    best=k,
                    p_best=free[k],
                    p_error=1.0 - area * free[k] / (s + (l - m)),
                    p_error_lower=(l - 1) / (area * free[k] + l - 1),
                    p_error_upper=(l - 1) / l,
                )
            else:
                d.update(decision="new", obstacle=m + 1, p_error=s / (s + (l - m)))
                if k is not None:
                    d.update(best=k, p_best=free[k])
                k = m + 1
            d.update({f"p_{i}": v for i, v in p.items()})
            decisions.append(d)
            used.add(k)
            self.tracks[k] = (det[:2].copy(), stamp)
        return decisions


def without_empty_lists(argv: list[str]) -> list[str]:
    """`argv` with each `--params-file F` replaced by a copy of F without its empty lists: rclpy
    cannot declare a parameter from `[]` (no element type; "Cannot declare a statically typed
    parameter with default value of type PARAMETER_NOT_SET"), and config/roboflag.yaml lists
    `prediction.horizons: []`, which the stand-in does not use."""
    import tempfile

    import yaml

    def prune(tree):
        """Drops every empty list, then every mapping left empty (rcl refuses `key: {}`)."""
        if not isinstance(tree, dict):
            return tree
        pruned = {k: prune(v) for k, v in tree.items() if v != []}
        return {k: v for k, v in pruned.items() if v != {}}

    out = list(argv)
    for i, arg in enumerate(out[:-1]):
        if arg == "--params-file":
            with open(out[i + 1]) as f:
                doc = prune(yaml.safe_load(f))
            copy = tempfile.NamedTemporaryFile("w", suffix=".yaml", prefix="standin_", delete=False)
            with copy:
                yaml.safe_dump(doc, copy)
            out[i + 1] = copy.name
    return out


def main(argv=None) -> int:
    """Runs the stand-in node (rclpy parses --ros-args, --params-file, -p and remaps)."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import PoseArray, PoseStamped
    from nav_msgs.msg import OccupancyGrid
    from std_msgs.msg import Float32MultiArray, MultiArrayDimension

    from .rosutil import (
        EVENTS_QOS,
        MAP_QOS_PUB,
        quaternion_yaw,
        stamp_seconds,
        time_msg,
    )

    argv = without_empty_lists(sys.argv if argv is None else argv)
    rclpy.init(args=argv)
    node = rclpy.create_node("probmap", automatically_declare_parameters_from_overrides=True)

    def param(name, default):
        return node.get_parameter(name).value if node.has_parameter(name) else default

    grid = GridInfo(
        origin_x=float(param("field.origin_x", -30.0)),
        origin_y=float(param("field.origin_y", -20.0)),
        resolution=float(param("resolution", 1.0)),
        nx=int(round(float(param("field.length", 60.0)) / float(param("resolution", 1.0)))),
        ny=int(round(float(param("field.width", 40.0)) / float(param("resolution", 1.0)))),
    )
    l = int(param("obstacle_count", 8))
    dt = float(param("dt", 0.5))
    est = ToyEstimator(grid, l, float(param("motion.speed", 5.0)), float(param("sensor.sigma_xy", 0.5)))
    pub_map = node.create_publisher(OccupancyGrid, "probability_map", MAP_QOS_PUB)
    pub_raw = node.create_publisher(Float32MultiArray, "probability_map_raw", MAP_QOS_PUB)
    pub_braw = node.create_publisher(Float32MultiArray, "beliefs_raw", MAP_QOS_PUB)
    pub_b = [
        node.create_publisher(OccupancyGrid, f"beliefs/obstacle_{i}", MAP_QOS_PUB) for i in range(1, l + 1)
    ]
    pub_assoc = node.create_publisher(DiagnosticArray, "association", EVENTS_QOS)
    # `vehicles` as the node has it: each name on `<name>/pose`, `<name>/detections`, in frame
    # `<name>/<base_frame>`; "" is the one vehicle on `pose` and `detections`.
    vehicles = [str(v) for v in param("vehicles", [])] or [""]
    poses: dict[str, dict[int, tuple[float, float, float]]] = {v: {} for v in vehicles}

    def prefixed(vehicle: str, name: str) -> str:
        return f"{vehicle}/{name}" if vehicle else name

    def grid_msg(a, stamp):
        msg = OccupancyGrid()
        msg.header.stamp, msg.header.frame_id = time_msg(stamp), "map"
        msg.info.resolution = float(grid.resolution)
        msg.info.width, msg.info.height = grid.nx, grid.ny
        msg.info.origin.position.x, msg.info.origin.position.y = grid.origin_x, grid.origin_y
        msg.info.origin.orientation.w = 1.0
        msg.data = np.rint(100.0 * a).astype(np.int8).ravel().tolist()
        return msg

    def multi(a, labels):
        msg = Float32MultiArray()
        stride = [int(np.prod(a.shape[i:])) for i in range(a.ndim)]
        msg.layout.dim = [
            MultiArrayDimension(label=s, size=int(n), stride=st) for s, n, st in zip(labels, a.shape, stride)
        ]
        msg.data = a.astype(np.float32).ravel().tolist()
        return msg

    def publish_maps(stamp):
        b = est.beliefs(stamp)
        fused = fused_map(b)
        pub_map.publish(grid_msg(fused, stamp))
        pub_raw.publish(multi(fused, ["row", "col"]))
        for i, pub in enumerate(pub_b):
            pub.publish(grid_msg(b[i], stamp))
        pub_braw.publish(multi(b, ["obstacle", "row", "col"]))

    def on_pose(vehicle: str, msg: PoseStamped):
        t = stamp_seconds(msg.header.stamp)
        poses[vehicle][int(round(t * 1000))] = (
            msg.pose.position.x,
            msg.pose.position.y,
            quaternion_yaw(msg.pose.orientation),
        )

    def on_detections(vehicle: str, msg: PoseArray):
        stamp = stamp_seconds(msg.header.stamp)
        dets = np.array(
            [(p.position.x, p.position.y, quaternion_yaw(p.orientation)) for p in msg.poses]
        ).reshape(-1, 3)
        if msg.header.frame_id == prefixed(vehicle, param("base_frame", "base_link")):
            pose = poses[vehicle].get(int(round(stamp * 1000)))
            if pose is None:
                return
            dets = to_map_frame(dets, pose)
        out = DiagnosticArray()
        out.header.stamp = time_msg(stamp)
        for d in est.apply(stamp, dets):
            if vehicle:
                d = {"scan_stamp": d.pop("scan_stamp"), "vehicle": vehicle, **d}
            values = [
                KeyValue(key=k, value=(f"{v:.9e}" if isinstance(v, float) else str(v))) for k, v in d.items()
            ]
            out.status.append(
                DiagnosticStatus(
                    level=DiagnosticStatus.OK,
                    name="probmap/association",
                    message=f"{d['decision']} obstacle {d['obstacle']}",
                    values=values,
                )
            )
        pub_assoc.publish(out)
        publish_maps(stamp)

    best_effort = rclpy.qos.qos_profile_sensor_data
    for v in vehicles:
        node.create_subscription(PoseStamped, prefixed(v, "pose"), lambda m, v=v: on_pose(v, m), best_effort)
        node.create_subscription(
            PoseArray, prefixed(v, "detections"), lambda m, v=v: on_detections(v, m), best_effort
        )

    def tick():
        now = node.get_clock().now().nanoseconds * 1e-9
        if now > 0:
            publish_maps(now)

    node.create_timer(dt, tick)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())

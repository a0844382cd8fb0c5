"""Reads a recorded bag back with rosbags' AnyReader into numpy arrays (`load_run`).

Any rosbag2 bag (MCAP or sqlite3) of the harness's topics works, also one written by
`ros2 bag record`: types come from the definitions stored in the bag, else from rosbags'
ROS 2 Kilted typestore (rosbags 0.11.9 has `Stores.ROS2_KILTED`, the distribution of our rclpy).

Two things the topics don't say and this module works out:
- The Float32MultiArray topics (`probability_map_raw`, `beliefs_raw`) have no header. Each is
  given the stamp of the OccupancyGrid published with it (`probability_map`), found by value:
  among the grids received within `PAIR_WINDOW_S` of it, the one whose `data` equals
  round(100 * Map_T) in the most cells (for beliefs, Map_T = 1 - prod_i (1 - P_i), eq. 3), ties
  broken by receive time. This also checks that the two encodings agree (`Frame.mismatch`).
- Detections in the vehicle frame (`base_link`) are put into the map frame with the recorded
  pose of the same stamp, as the node does.

Several vehicles (the simulator's `--vehicles`, named in the bag's `harness.world`): a topic
`<name>/pose`, `<name>/detections`, ... whose parent segment is a vehicle's name is that
vehicle's (`Run.vehicles`, `Run.vehicle_poses`, `ScanRecord.vehicle`); detection labels are
matched per vehicle, and to a decision by its status's `vehicle` key. `pose_t` / `poses` then
hold the first vehicle's poses. The simulator's `/clock`, `mission` (`harness.mission`),
`goal` and a planner's `plan` are read too (`Run.clock`, `missions`, `encounters`, `goals`,
`plans`).
"""

from __future__ import annotations

import bisect
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

import numpy as np
import yaml
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from .mission import COLLISION, MISSION, Encounter, MissionStatus
from .roboflag import WorldConfig, to_map_frame
from .rosutil import quaternion_yaw, stamp_seconds, status_values

TYPESTORE = get_typestore(Stores.ROS2_KILTED)
"""Fallback types for bags without stored definitions."""

PAIR_WINDOW_S = 2.0
"""How far apart (receive time, s) a raw array and its OccupancyGrid may be."""

_P_KEY = re.compile(r"^p_(\d+)$")


def messages(
    path: Path | str | list[Path | str], topics: list[str] | None = None
) -> Iterator[tuple[str, int, object]]:
    """(topic, log time ns, deserialised message) of every message in log-time order; `path` one
    bag or a list of bags read as one (merged in log time)."""
    paths = [Path(p) for p in path] if isinstance(path, list) else [Path(path)]
    with AnyReader(paths, default_typestore=TYPESTORE) as reader:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        for conn, t, raw in reader.messages(connections=conns):
            yield conn.topic, t, reader.deserialize(raw, conn.msgtype)


def custom_data(path: Path | str) -> dict[str, str]:
    """The bag's metadata `custom_data` (the demo stores its settings there)."""
    meta = Path(path) / "metadata.yaml"
    if not meta.exists():
        return {}
    info = yaml.safe_load(meta.read_text()).get("rosbag2_bagfile_information", {})
    return {str(k): str(v) for k, v in (info.get("custom_data") or {}).items()}


@dataclass
class GridInfo:
    """The map's geometry, from an OccupancyGrid's info."""

    origin_x: float
    origin_y: float
    resolution: float
    nx: int
    ny: int

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) (m), for matplotlib's imshow."""
        return (
            self.origin_x,
            self.origin_x + self.nx * self.resolution,
            self.origin_y,
            self.origin_y + self.ny * self.resolution,
        )

    @property
    def area(self) -> float:
        """|R| (m^2)."""
        return self.nx * self.ny * self.resolution**2

    def cell_of(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(row, col, inside) of the (n, 2) points."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        col = np.floor((xy[:, 0] - self.origin_x) / self.resolution).astype(int)
        row = np.floor((xy[:, 1] - self.origin_y) / self.resolution).astype(int)
        inside = (col >= 0) & (col < self.nx) & (row >= 0) & (row < self.ny)
        return row, col, inside

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """x (nx,) and y (ny,) of the cell centres (m)."""
        r = self.resolution
        return (
            self.origin_x + (np.arange(self.nx) + 0.5) * r,
            self.origin_y + (np.arange(self.ny) + 0.5) * r,
        )


@dataclass
class Frame:
    """One published array with the stamp it holds for."""

    stamp: float
    """Sim/ROS time the array is for (s)."""
    log_ns: int
    """When the recorder received it (ns, recorder clock)."""
    value: np.ndarray
    """The array: a map (ny, nx), or beliefs (l, ny, nx)."""
    mismatch: float = 0.0
    """For raw arrays: fraction of cells disagreeing with the paired OccupancyGrid (0 = agree)."""
    paired: bool = True
    """Whether the stamp came from a paired OccupancyGrid (else it is the receive time)."""


@dataclass
class ScanRecord:
    """One `detections` message."""

    stamp: float
    frame: str
    detections: np.ndarray
    """(n, 3) x, y, yaw in the map frame."""
    truth: np.ndarray | None
    """(n,) true ids (0 = false alarm) from `detections_truth`, if recorded."""
    vehicle: str = ""
    """The vehicle that scanned ("" for the one vehicle without a name)."""


@dataclass
class Decision:
    """One association status (docs/INTERFACE.md), values parsed."""

    stamp: float
    index: int
    x: float
    y: float
    yaw: float
    decision: str
    obstacle: int
    threshold: float
    best: int | None
    p_best: float
    p: dict[int, float]
    """p_i for every i in D before the decision."""
    detected_before: int
    p_error: float
    p_error_lower: float | None
    p_error_upper: float | None
    level: int
    message: str
    log_ns: int
    truth: int | None = None
    """True id of the detection (0 = false alarm), when `detections_truth` was recorded."""
    vehicle: str = ""
    """The status's `vehicle` (the node's `vehicles`); without one, the run's first vehicle (a
    node fed one vehicle; "" for the one vehicle without a name)."""

    @classmethod
    def parse(cls, status, log_ns: int) -> Decision:
        """From a diagnostic_msgs/DiagnosticStatus named probmap/association."""
        v = status_values(status)

        def f(key, default=float("nan")):
            try:
                return float(v[key])
            except (KeyError, ValueError):  # absent, or "none" where docs/INTERFACE.md has no value
                return default

        def i(key, default=None):
            value = f(key)
            return default if math.isnan(value) else int(value)

        return cls(
            stamp=f("scan_stamp"),
            index=i("detection_index", -1),
            x=f("x"),
            y=f("y"),
            yaw=f("yaw"),
            decision=v.get("decision", ""),
            obstacle=i("obstacle", 0),
            threshold=f("threshold"),
            best=i("best"),
            p_best=f("p_best"),
            p={int(m.group(1)): float(val) for k, val in v.items() if (m := _P_KEY.match(k))},
            detected_before=i("detected_before", 0),
            p_error=f("p_error"),
            p_error_lower=f("p_error_lower", None),
            p_error_upper=f("p_error_upper", None),
            level=int.from_bytes(status.level, "little")
            if isinstance(status.level, bytes)
            else int(status.level),
            message=status.message,
            log_ns=log_ns,
            vehicle=v.get("vehicle", ""),
        )


@dataclass
class PlanRecord:
    """One `plan` (nav_msgs/Path) received."""

    stamp: float
    """header.stamp (s)."""
    log_ns: int
    points: np.ndarray
    """(n, 2) x, y of the poses (m, map frame)."""
    times: np.ndarray
    """(n,) the poses' stamps: planned times (s)."""


@dataclass
class Run:
    """Everything in one bag, as arrays."""

    path: Path
    config: WorldConfig
    """The simulator's settings (from the bag's custom data; the paper's defaults if absent)."""
    start_time: float
    """Sim time of the mission's first scan (s)."""
    grid: GridInfo | None = None
    truth_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    truth: np.ndarray = field(default_factory=lambda: np.zeros((0, 0, 3)))
    """(T, l, 3) true x, y, yaw of obstacles 1..l at `truth_t`."""
    pose_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    poses: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    scans: list[ScanRecord] = field(default_factory=list)
    decisions: list[Decision] = field(default_factory=list)
    maps: list[Frame] = field(default_factory=list)
    """`probability_map_raw`, in receive order."""
    beliefs: list[Frame] = field(default_factory=list)
    """`beliefs_raw`, in receive order."""
    grids: list[Frame] = field(default_factory=list)
    """`probability_map` as data / 100, in receive order."""
    counts: dict[str, int] = field(default_factory=dict)
    """Messages per topic."""
    custom: dict[str, str] = field(default_factory=dict)
    vehicles: list[str] = field(default_factory=lambda: [""])
    """The vehicles' names (module doc); [""] for the one vehicle without a name."""
    vehicle_poses: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    """Per vehicle: (T,) stamps and (T, 3) x, y, yaw of its `pose`."""
    clock: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Every /clock recorded (s), in receive order."""
    missions: list[MissionStatus] = field(default_factory=list)
    """Every `harness/mission` status, in receive order."""
    encounters: list[Encounter] = field(default_factory=list)
    """Every `harness/collision` status (one per encounter), in receive order."""
    goals: dict[str, list[tuple[float, float, float]]] = field(default_factory=dict)
    """Per vehicle: (stamp s, x, y) of each `goal`."""
    plans: dict[str, list[PlanRecord]] = field(default_factory=dict)
    """Per vehicle: each `plan`, in receive order."""

    def _nearest(self, times: np.ndarray, stamp: float, tol: float) -> int | None:
        if times.size == 0:
            return None
        k = int(np.argmin(np.abs(times - stamp)))
        return k if abs(times[k] - stamp) <= tol else None

    def truth_at(self, stamp: float, tol: float = 1e-3) -> np.ndarray | None:
        """(l, 3) truth at `stamp` (nearest within `tol` s), or None."""
        k = self._nearest(self.truth_t, stamp, tol)
        return None if k is None else self.truth[k]

    def pose_at(self, stamp: float, tol: float = 1e-3) -> np.ndarray | None:
        """(3,) vehicle pose at `stamp` (nearest within `tol` s), or None."""
        k = self._nearest(self.pose_t, stamp, tol)
        return None if k is None else self.poses[k]

    def vehicle_pose_at(self, vehicle: str, stamp: float, tol: float = 1e-3) -> np.ndarray | None:
        """(3,) pose of `vehicle` at `stamp` (nearest within `tol` s), or None."""
        t, poses = self.vehicle_poses.get(vehicle, (np.zeros(0), np.zeros((0, 3))))
        k = self._nearest(t, stamp, tol)
        return None if k is None else poses[k]

    def mission_summary(self) -> dict[str, MissionStatus]:
        """Each vehicle's last mission status (the run's outcome), by name."""
        return {m.vehicle: m for m in self.missions}

    def plan_before(self, vehicle: str, stamp: float) -> PlanRecord | None:
        """The newest plan of `vehicle` stamped at or before `stamp`, or None."""
        older = [p for p in self.plans.get(vehicle, []) if p.stamp <= stamp + 1e-6]
        return older[-1] if older else None

    def maps_at(self, stamp: float, tol: float = 1e-3) -> list[Frame]:
        """The raw maps stamped `stamp`, in receive order (after a timer step, after the scan)."""
        return [m for m in self.maps if abs(m.stamp - stamp) <= tol]

    def map_before(self, stamp: float, tol: float = 1e-3) -> Frame | None:
        """The prior map of the scan at `stamp`, the one its decisions were taken on: the last
        map stamped `stamp` that differs from the map after the scan (the timer step's
        prediction to `stamp`, whichever order the node published them in), else the last map
        stamped before `stamp` (then the prior is shown as it was one step earlier)."""
        same = self.maps_at(stamp, tol)
        if same:
            post = same[-1].value
            predicted = [
                m for m in same[:-1] if m.value.shape != post.shape or np.abs(m.value - post).max() > 1e-7
            ]
            if predicted:
                return predicted[-1]
        earlier = [m for m in self.maps if m.stamp < stamp - tol]
        return earlier[-1] if earlier else None

    def map_after(self, stamp: float, tol: float = 1e-3) -> Frame | None:
        """The map after the update by the scan at `stamp` (the last one stamped `stamp`)."""
        same = self.maps_at(stamp, tol)
        return same[-1] if same else None

    def beliefs_after(self, stamp: float, tol: float = 1e-3) -> Frame | None:
        """The beliefs after the scan at `stamp` (the last ones stamped `stamp`)."""
        same = [b for b in self.beliefs if abs(b.stamp - stamp) <= tol]
        return same[-1] if same else None

    @property
    def obstacle_count(self) -> int:
        """l: from the beliefs if recorded, else the truth, else the settings."""
        if self.beliefs:
            return self.beliefs[0].value.shape[0]
        if self.truth.size:
            return self.truth.shape[1]
        return self.config.obstacle_count


def _grid_info(msg) -> GridInfo:
    info = msg.info
    return GridInfo(
        origin_x=float(info.origin.position.x),
        origin_y=float(info.origin.position.y),
        resolution=float(info.resolution),
        nx=int(info.width),
        ny=int(info.height),
    )


def _array(msg) -> np.ndarray:
    """A MultiArray's data shaped by its layout's dims (row-major, data_offset honoured)."""
    dims = [int(d.size) for d in msg.layout.dim]
    data = np.asarray(msg.data, dtype=np.float64)[int(msg.layout.data_offset) :]
    if dims and int(np.prod(dims)) == data.size:
        return data.reshape(dims)
    return data


def _pair(raws: list[Frame], grids: list[Frame], to_map) -> None:
    """Gives each raw frame the stamp of its OccupancyGrid, found by value (module doc)."""
    if not grids:
        for r in raws:
            r.paired = False
        return

    def bad(r_pct, g) -> float:
        if g.value.shape != r_pct.shape:
            return 1.0
        return float(np.mean(np.abs(r_pct - np.rint(100.0 * g.value)) > 1.0))

    pcts = [np.rint(100.0 * to_map(r.value)) for r in raws]
    # The node publishes each raw array right after its grid: when every grid arrived, the k-th
    # raw array belongs to the k-th grid. Checked by value, else searched for.
    if len(raws) == len(grids) and all(bad(p, g) == 0.0 for p, g in zip(pcts, grids)):
        for r, g in zip(raws, grids):
            r.stamp, r.mismatch = g.stamp, 0.0
        return
    logs = [g.log_ns for g in grids]
    window = int(PAIR_WINDOW_S * 1e9)
    scale = len(grids) / max(len(raws), 1)
    for k, (r, pct) in enumerate(zip(raws, pcts)):
        lo = bisect.bisect_left(logs, r.log_ns - window)
        hi = bisect.bisect_right(logs, r.log_ns + window)
        # Fewest disagreeing cells, then nearest in publishing order.
        best = min(((bad(pct, grids[j]), abs(j - k * scale), j) for j in range(lo, hi)), default=None)
        if best is None or best[0] == 1.0:
            r.paired, r.stamp = False, r.log_ns * 1e-9
        else:
            r.stamp, r.mismatch = grids[best[2]].stamp, best[0]


def fused_map(beliefs: np.ndarray) -> np.ndarray:
    """Map_T = 1 - prod_i (1 - P_i) (eq. 3) of beliefs (l, ny, nx)."""
    return 1.0 - np.prod(1.0 - np.asarray(beliefs, dtype=np.float64), axis=0)


def load_run(path: Path | str, *more: Path | str) -> Run:
    """Reads the whole bag at `path` (module doc for how raw arrays get their stamps), with the
    bags `more` of the same run merged in log time (`probmap_replay`'s outputs beside the inputs'
    bag); the custom data is `path`'s."""
    path = Path(path)
    custom = custom_data(path)
    config = (
        WorldConfig.from_dict(json.loads(custom["harness.world"]))
        if "harness.world" in custom
        else WorldConfig()
    )
    start_time = float(custom.get("harness.start_time", "1.0"))
    run = Run(path=path, config=config, start_time=start_time, custom=custom)
    run.vehicles = list(config.vehicle_names) or [""]
    truth_t, truth = [], []
    vposes: dict[str, list] = {v: [] for v in run.vehicles}
    labels: dict[tuple[str, int], dict[int, int]] = {}
    raw_scans, clock = [], []

    def vehicle_of(topic: str) -> str:
        parts = topic.rsplit("/", 2)
        return parts[-2] if len(parts) == 3 and parts[-2] in config.vehicle_names else ""

    for topic, log_ns, msg in messages([path, *more]):
        run.counts[topic] = run.counts.get(topic, 0) + 1
        name, vehicle = topic.rsplit("/", 1)[-1], vehicle_of(topic)
        if name == "ground_truth":
            truth_t.append(stamp_seconds(msg.header.stamp))
            truth.append([(p.position.x, p.position.y, quaternion_yaw(p.orientation)) for p in msg.poses])
        elif name == "pose":
            pose = (msg.pose.position.x, msg.pose.position.y, quaternion_yaw(msg.pose.orientation))
            vposes.setdefault(vehicle, []).append((stamp_seconds(msg.header.stamp), *pose))
        elif name == "detections":
            dets = np.array(
                [(p.position.x, p.position.y, quaternion_yaw(p.orientation)) for p in msg.poses], dtype=float
            ).reshape(-1, 3)
            raw_scans.append((stamp_seconds(msg.header.stamp), msg.header.frame_id, dets, vehicle))
        elif name == "detections_truth":
            labels.setdefault((vehicle, int(round(stamp_seconds(msg.header.stamp) * 1000))), {})
            for status in msg.status:
                v = status_values(status)
                key = (vehicle, int(round(float(v["scan_stamp"]) * 1000)))
                labels.setdefault(key, {})[int(v["detection_index"])] = int(v["obstacle"])
        elif name == "association":
            for status in msg.status:
                run.decisions.append(Decision.parse(status, log_ns))
        elif name == "probability_map":
            if run.grid is None:
                run.grid = _grid_info(msg)
            data = np.asarray(msg.data, dtype=np.float64).reshape(int(msg.info.height), int(msg.info.width))
            run.grids.append(Frame(stamp_seconds(msg.header.stamp), log_ns, data / 100.0))
        elif name == "probability_map_raw":
            run.maps.append(Frame(float("nan"), log_ns, _array(msg)))
        elif name == "beliefs_raw":
            run.beliefs.append(Frame(float("nan"), log_ns, _array(msg)))
        else:
            _read_closed_loop(run, topic, name, vehicle, log_ns, msg, clock)
    run.truth_t = np.asarray(truth_t, dtype=float)
    run.truth = np.asarray(truth, dtype=float).reshape(len(truth_t), -1, 3) if truth else np.zeros((0, 0, 3))
    for v, rows in vposes.items():
        a = np.asarray(rows, dtype=float).reshape(-1, 4)
        run.vehicle_poses[v] = (a[:, 0], a[:, 1:])
    run.pose_t, run.poses = run.vehicle_poses.get(run.vehicles[0], (np.zeros(0), np.zeros((0, 3))))
    run.clock = np.asarray(clock, dtype=float)
    for stamp, frame, dets, vehicle in raw_scans:
        if frame not in ("", "map"):
            pose = run.vehicle_pose_at(vehicle, stamp)
            if pose is not None:
                dets = to_map_frame(dets, pose)
        lab = labels.get((vehicle, int(round(stamp * 1000))))
        truth_ids = None if lab is None else np.array([lab.get(k, -1) for k in range(len(dets))], dtype=int)
        run.scans.append(ScanRecord(stamp, frame, dets, truth_ids, vehicle))
    for d in run.decisions:
        d.vehicle = d.vehicle or run.vehicles[0]  # a node fed one vehicle: the first
        lab = labels.get((d.vehicle, int(round(d.stamp * 1000))))
        if lab is not None:
            d.truth = lab.get(d.index)
    _pair(run.maps, run.grids, lambda a: a)
    _pair(run.beliefs, run.grids, fused_map)
    return run


def _read_closed_loop(run: Run, topic: str, name: str, vehicle: str, log_ns: int, msg, clock: list) -> None:
    """/clock, `mission`, `goal` and `plan` into `run` (and `clock`), each only of its type;
    other topics are counted only."""
    msgtype = getattr(msg, "__msgtype__", "")
    if topic == "/clock" and msgtype == "rosgraph_msgs/msg/Clock":
        clock.append(stamp_seconds(msg.clock))
    elif name == "mission" and msgtype == "diagnostic_msgs/msg/DiagnosticArray":
        stamp = stamp_seconds(msg.header.stamp)
        for status in msg.status:
            if status.name == MISSION:
                run.missions.append(MissionStatus.parse(stamp, status_values(status)))
            elif status.name == COLLISION:
                run.encounters.append(Encounter.parse(status_values(status)))
    elif name == "goal" and msgtype == "geometry_msgs/msg/PoseStamped":
        run.goals.setdefault(vehicle, []).append(
            (stamp_seconds(msg.header.stamp), msg.pose.position.x, msg.pose.position.y)
        )
    elif name == "plan" and msgtype == "nav_msgs/msg/Path":
        points = np.array([(p.pose.position.x, p.pose.position.y) for p in msg.poses], dtype=float)
        times = np.array([stamp_seconds(p.header.stamp) for p in msg.poses], dtype=float)
        run.plans.setdefault(vehicle, []).append(
            PlanRecord(stamp_seconds(msg.header.stamp), log_ns, points.reshape(-1, 2), times)
        )

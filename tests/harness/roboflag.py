"""The RoboFlag world of the paper's section 5.1, in numpy, seeded: obstacles, vehicles, sensors.

Written from the paper (and docs/MODEL.md's readings), independently of the Rust
`probmap::sim`, so that the two can check each other.

Dynamics (section 5.1, values of 5.2):
- l obstacles (default 8) start uniform over the field R (60 x 40 m centred on the origin), each
  with a target drawn uniformly over R. An obstacle moves straight at v_m (5 m/s) toward its
  target and stops there (keeping its last heading) until its next switch.
- Switch times are a Poisson process of rate lambda per second (1.6; docs/MODEL.md's reading of the
  paper's "parameter lambda*dt"), independent per obstacle. At a switch a new target is drawn
  uniformly over R and the obstacle turns toward it at once. Motion is integrated exactly
  between events (no sub-stepping), so an obstacle covers at most v_m * dt per step.
- Heading theta in [0, 2*pi), counter-clockwise from +x: the direction of travel.

Vehicles: N (default 1) vehicles, each on a `Route` flown there and back at `vehicle_speed`
(8 m/s), repeated (home -> target -> home -> target ...), heading along the leg, so that each
revisits obstacles it saw on the way out (the paper's reason to remember them). The routes
(`default_routes`), unless `routes` gives them:
- one vehicle: `home` (-25, 0) -> `target` (25, 0), across the field through its centre;
- N > 1: vehicle v (1..N) flies the lane y_v = origin_y + width * (v - 1/2) / N, between
  LANE_MARGIN (5 m) from the field's west and east ends, the odd vehicles from west to east, the
  even ones from east to west (two vehicles: (-25, -10) -> (25, -10) and (25, 10) -> (-25, 10)).
  For N = 1 the same rule gives the one-vehicle route.
A vehicle may instead be flown by a caller (the simulator's closed loop): `scan` takes any pose.

Sensor: each vehicle's, a cone at its pose, radius `sensor_range` (10 m), full aperture
`sensor_angle` (60 deg) centred on the vehicle heading. Each obstacle inside the cone is detected
with probability `detection_probability` (0.9); its detection is the true (x, y) plus
N(0, sigma_xy^2) per axis (0.5 m) and the true heading plus N(0, sigma_theta^2) (0.2 rad),
wrapped to [0, 2*pi). False alarms (optional): a Poisson number with mean `false_alarm_rate` per
scan, uniform over the cone's area, heading uniform. The detections of a scan are shuffled, so
their order says nothing about identity. Noisy positions are not clipped to the field or the
cone (a real sensor's aren't).

Randomness: one seed, and one numpy Generator per thing that draws, each seeded by
`SeedSequence(seed, spawn_key=key)` (`stream`), so that no draw of one shifts the draws of another:

| spawn key | stream | draws |
|---|---|---|
| (0, i, 0) | obstacle i's start | its initial (x, y), uniform over R |
| (0, i, 1) | obstacle i's targets | its first target, then one per switch |
| (0, i, 2) | obstacle i's switches | the intervals between its switches, Exp(lambda) |
| (1, v, 0) | vehicle v's detections | per scan: which obstacles in its cone it detects, their noise |
| (1, v, 1) | vehicle v's false alarms | per scan: their number, range, bearing, heading |
| (1, v, 2) | vehicle v's shuffle | per scan: the order of its detections |

(i = 1..l the obstacle ids, v = 1..N the vehicles.) So the same seed gives the same obstacle
trajectories whatever the vehicles do (how many, on which routes, following which plans) and
whatever the sensor settings; obstacle i's trajectory does not depend on l either, nor on how
`advance` is cut into steps (up to rounding); a vehicle's detections do not depend on the other
vehicles. (Before the streams were split, one stream drew every obstacle's motion and one every
detection, so a run's numbers differ from those of the same seed then.)
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

TAU = 2.0 * math.pi

LANE_MARGIN = 5.0
"""Distance (m) of the default routes' ends from the field's west and east edges."""


def wrap_2pi(angle):
    """Angle(s) wrapped to [0, 2*pi) (rad)."""
    return np.mod(angle, TAU)


def wrap_pi(angle):
    """Angle(s) wrapped to [-pi, pi) (rad)."""
    return np.mod(np.asarray(angle) + math.pi, TAU) - math.pi


def stream(seed: int, *key: int) -> np.random.Generator:
    """The Generator of spawn key `key` under `seed` (the module doc's table)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key))


@dataclass
class WorldConfig:
    """Settings of the world; defaults are the paper's section 5.2 values."""

    length: float = 60.0
    """Field extent along x (m)."""
    width: float = 40.0
    """Field extent along y (m)."""
    origin_x: float = -30.0
    """x of the field's lower-left corner (m); the default centres the field on the origin."""
    origin_y: float = -20.0
    """y of the field's lower-left corner (m)."""
    obstacle_count: int = 8
    """Number of obstacles l."""
    speed: float = 5.0
    """Obstacle speed v_m (m/s)."""
    switch_rate: float = 1.6
    """Retargeting rate lambda (1/s)."""
    dt: float = 0.5
    """Time between scans (s)."""
    vehicle_speed: float = 8.0
    """Vehicle speed along the mission (m/s)."""
    home: tuple[float, float] = (-25.0, 0.0)
    """Where the one vehicle's mission starts and returns to (m); see `default_routes`."""
    target: tuple[float, float] = (25.0, 0.0)
    """The far end of the one vehicle's mission (m)."""
    vehicle_names: tuple[str, ...] = ()
    """Names of the vehicles; empty = one vehicle with no name (topics without a prefix)."""
    routes: tuple = ()
    """((home x, y), (target x, y)) per vehicle (m); empty = `default_routes`."""
    sensor_range: float = 10.0
    """Cone radius R_s (m)."""
    sensor_angle: float = math.radians(60.0)
    """Cone full aperture Omega_r (rad)."""
    sigma_xy: float = 0.5
    """Detection position noise, per axis (m)."""
    sigma_theta: float = 0.2
    """Detection heading noise (rad)."""
    detection_probability: float = 0.9
    """P_d: probability that an obstacle inside the cone is detected."""
    false_alarm_rate: float = 0.0
    """Expected false alarms per scan (Poisson), uniform in the cone."""
    seed: int = 0
    """Seed of every random draw."""

    @property
    def area(self) -> float:
        """|R| (m^2)."""
        return self.length * self.width

    @property
    def vehicle_count(self) -> int:
        """N: the named vehicles, or the one unnamed vehicle."""
        return max(1, len(self.vehicle_names))

    def as_dict(self) -> dict:
        """The settings as plain JSON-able values."""
        d = asdict(self)
        d["home"] = list(self.home)
        d["target"] = list(self.target)
        d["vehicle_names"] = list(self.vehicle_names)
        d["routes"] = [[list(home), list(target)] for home, target in self.routes]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> WorldConfig:
        """Inverse of `as_dict`; unknown keys are ignored."""
        known = {k: v for k, v in d.items() if k in cls.__dataclass_fields__}
        for k in ("home", "target", "vehicle_names"):
            if k in known:
                known[k] = tuple(known[k])
        if "routes" in known:
            known["routes"] = tuple((tuple(home), tuple(target)) for home, target in known["routes"])
        return cls(**known)


@dataclass(frozen=True)
class Route:
    """A there-and-back route between `home` and `target` at `speed`, repeated."""

    home: tuple[float, float]
    """Where the route starts and returns to (m)."""
    target: tuple[float, float]
    """The far end (m)."""
    speed: float
    """m/s along the route."""

    @property
    def leg_time(self) -> float:
        """Time of one leg, home to target (s); inf at speed 0."""
        length = math.dist(self.home, self.target)
        return length / self.speed if self.speed > 0 else math.inf

    def pose(self, time: float) -> tuple[float, float, float]:
        """Pose (x, y, yaw) at `time` s after leaving home, yaw along the leg flown."""
        home = np.asarray(self.home, dtype=float)
        leg = np.asarray(self.target, dtype=float) - home
        length = float(np.hypot(*leg))
        if length == 0.0 or self.speed == 0.0:
            return (float(home[0]), float(home[1]), 0.0)
        unit = leg / length
        s = math.fmod(self.speed * time, 2.0 * length)
        if s < length:
            p, yaw = home + unit * s, math.atan2(unit[1], unit[0])
        else:
            p, yaw = home + unit * (2.0 * length - s), math.atan2(-unit[1], -unit[0])
        return (float(p[0]), float(p[1]), float(wrap_2pi(yaw)))


def default_routes(c: WorldConfig) -> list[Route]:
    """The routes of the module doc: `c.routes` if given, else one per vehicle."""
    n = c.vehicle_count
    if c.routes:
        if len(c.routes) != n:
            raise ValueError(f"{len(c.routes)} routes for {n} vehicles")
        return [Route(tuple(h), tuple(t), c.vehicle_speed) for h, t in c.routes]
    if n == 1:
        return [Route(tuple(c.home), tuple(c.target), c.vehicle_speed)]
    west, east = c.origin_x + LANE_MARGIN, c.origin_x + c.length - LANE_MARGIN
    routes = []
    for v in range(1, n + 1):
        y = c.origin_y + c.width * (v - 0.5) / n
        ends = ((west, y), (east, y)) if v % 2 else ((east, y), (west, y))
        routes.append(Route(*ends, c.vehicle_speed))
    return routes


@dataclass
class Scan:
    """One sensor scan at `time`, in the map frame, with the truth behind each detection."""

    time: float
    """Time of the scan (s, world time)."""
    vehicle: tuple[float, float, float]
    """Vehicle pose (x m, y m, yaw rad) at the scan."""
    detections: np.ndarray
    """(n, 3): x (m), y (m), heading in [0, 2*pi) (rad) of each detection."""
    truth: np.ndarray
    """(n,): true obstacle id 1..l of each detection, 0 for a false alarm."""
    in_cone: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    """Ids of the obstacles that were inside the cone (seen or missed)."""


class World:
    """The seeded RoboFlag world: obstacle truth, the vehicles' routes and their cone sensors."""

    def __init__(self, config: WorldConfig | None = None):
        self.config = config or WorldConfig()
        c = self.config
        n = c.obstacle_count
        ids = range(1, n + 1)
        self._target_rngs = [stream(c.seed, 0, i, 1) for i in ids]
        self._switch_rngs = [stream(c.seed, 0, i, 2) for i in ids]
        self.routes = default_routes(c)
        """One route per vehicle (module doc)."""
        self._sensor_rngs = [
            tuple(stream(c.seed, 1, v, k) for k in range(3)) for v in range(1, c.vehicle_count + 1)
        ]
        self.time = 0.0
        self.positions = np.array([self._uniform_point(stream(c.seed, 0, i, 0)) for i in ids]).reshape(-1, 2)
        self.targets = np.array([self._uniform_point(rng) for rng in self._target_rngs]).reshape(-1, 2)
        delta = self.targets - self.positions
        self.headings = wrap_2pi(np.arctan2(delta[:, 1], delta[:, 0]))
        self._next_switch = np.array([rng.exponential(1.0 / c.switch_rate) for rng in self._switch_rngs])
        self.switch_log: list[tuple[float, int]] = []
        """(time s, obstacle id) of every switch so far, for statistics."""
        self.target_log: list[tuple[float, float]] = [tuple(t) for t in self.targets]
        """Every target drawn so far (initial ones included), for statistics."""
        self.paths: list[np.ndarray] = [np.array([[0.0, *p]]) for p in self.positions]
        """Per obstacle (row i-1 = obstacle i), its path over the last `advance`: rows (t s, x, y)
        at the step's start, at each switch and arrival within it, and at its end. The motion is
        straight at constant speed between two rows, so the path holds exactly (for collisions)."""

    # --- obstacles -------------------------------------------------------------------------

    def _uniform_point(self, rng: np.random.Generator) -> np.ndarray:
        c = self.config
        u = rng.random(2)
        return np.array((c.origin_x + u[0] * c.length, c.origin_y + u[1] * c.width))

    def _move(self, i: int, t: float, duration: float, path: list) -> None:
        """Obstacle i heads toward its target from time t for `duration` s, stops on arrival;
        the arrival, if any, is added to `path`."""
        delta = self.targets[i] - self.positions[i]
        dist = float(np.hypot(*delta))
        step = self.config.speed * duration
        if dist <= step:
            if dist > 0.0:
                path.append((t + dist / self.config.speed, *self.targets[i]))
            self.positions[i] = self.targets[i]
        else:
            self.positions[i] = self.positions[i] + delta * (step / dist)

    def advance(self, duration: float | None = None) -> None:
        """Advances the obstacles by `duration` s (default dt), exactly between switches."""
        c = self.config
        duration = c.dt if duration is None else duration
        end = self.time + duration
        for i in range(c.obstacle_count):
            t = self.time
            path = [(t, *self.positions[i])]
            while self._next_switch[i] <= end:
                ts = self._next_switch[i]
                self._move(i, t, ts - t, path)
                t = ts
                path.append((t, *self.positions[i]))
                self.targets[i] = self._uniform_point(self._target_rngs[i])
                self.target_log.append(tuple(self.targets[i]))
                delta = self.targets[i] - self.positions[i]
                if np.hypot(*delta) > 0.0:
                    self.headings[i] = wrap_2pi(math.atan2(delta[1], delta[0]))
                self.switch_log.append((ts, i + 1))
                self._next_switch[i] = ts + self._switch_rngs[i].exponential(1.0 / c.switch_rate)
            self._move(i, t, end - t, path)
            path.append((end, *self.positions[i]))
            self.paths[i] = np.array(path, dtype=float)
        self.time = end

    def truth(self) -> np.ndarray:
        """(l, 3): x, y, heading of obstacles 1..l now (row i-1 is obstacle i)."""
        return np.column_stack((self.positions, self.headings))

    # --- vehicles --------------------------------------------------------------------------

    def vehicle(self, time: float | None = None, index: int = 0) -> tuple[float, float, float]:
        """Pose (x, y, yaw) of vehicle `index` (0 = the first) on its route at `time` (default now)."""
        return self.routes[index].pose(self.time if time is None else time)

    # --- sensor ----------------------------------------------------------------------------

    def in_cone(self, points: np.ndarray, vehicle=None) -> np.ndarray:
        """Boolean mask of the (n, 2) points inside the sensor cone of `vehicle` (default: the
        first vehicle on its route now)."""
        c = self.config
        return in_cone(points, self.vehicle() if vehicle is None else vehicle, c.sensor_range, c.sensor_angle)

    def scan(self, vehicle=None, index: int = 0) -> Scan:
        """Takes one scan now with vehicle `index`'s sensor from the pose `vehicle` (default: its
        route's pose now): noisy detections of the obstacles in the cone, plus false alarms."""
        c = self.config
        detect, alarms, shuffle = self._sensor_rngs[index]
        vehicle = self.vehicle(index=index) if vehicle is None else tuple(float(v) for v in vehicle)
        inside = np.flatnonzero(self.in_cone(self.positions, vehicle))
        seen = inside[detect.random(inside.size) < c.detection_probability]
        xy = self.positions[seen] + detect.normal(0.0, c.sigma_xy, (seen.size, 2))
        th = wrap_2pi(self.headings[seen] + detect.normal(0.0, c.sigma_theta, seen.size))
        dets = [np.column_stack((xy, th))]
        truth = [seen + 1]
        n_false = alarms.poisson(c.false_alarm_rate) if c.false_alarm_rate > 0 else 0
        if n_false:
            r = c.sensor_range * np.sqrt(alarms.random(n_false))
            b = vehicle[2] + (alarms.random(n_false) - 0.5) * c.sensor_angle
            fa = np.column_stack(
                (vehicle[0] + r * np.cos(b), vehicle[1] + r * np.sin(b), alarms.random(n_false) * TAU)
            )
            dets.append(fa)
            truth.append(np.zeros(n_false, dtype=int))
        dets_a = np.concatenate(dets).reshape(-1, 3)
        truth_a = np.concatenate(truth).astype(int)
        order = shuffle.permutation(truth_a.size)
        return Scan(self.time, vehicle, dets_a[order], truth_a[order], inside + 1)


def in_cone(points: np.ndarray, vehicle, sensor_range: float, sensor_angle: float) -> np.ndarray:
    """Boolean mask of the (n, 2) points inside the cone of radius `sensor_range` (m) and full
    aperture `sensor_angle` (rad) at `vehicle` (x, y, yaw)."""
    vx, vy, yaw = vehicle
    rel = np.asarray(points, dtype=float).reshape(-1, 2) - (vx, vy)
    r = np.hypot(rel[:, 0], rel[:, 1])
    bearing = wrap_pi(np.arctan2(rel[:, 1], rel[:, 0]) - yaw)
    return (r <= sensor_range) & (np.abs(bearing) <= sensor_angle / 2.0)


def to_vehicle_frame(detections: np.ndarray, vehicle) -> np.ndarray:
    """Map-frame detections (n, 3) expressed in the vehicle frame (base_link) of `vehicle`."""
    vx, vy, yaw = vehicle
    d = np.asarray(detections, dtype=float).reshape(-1, 3)
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = d[:, 0] - vx, d[:, 1] - vy
    return np.column_stack((c * dx + s * dy, -s * dx + c * dy, wrap_2pi(d[:, 2] - yaw)))


def to_map_frame(detections: np.ndarray, vehicle) -> np.ndarray:
    """Inverse of `to_vehicle_frame`."""
    vx, vy, yaw = vehicle
    d = np.asarray(detections, dtype=float).reshape(-1, 3)
    c, s = math.cos(yaw), math.sin(yaw)
    return np.column_stack(
        (vx + c * d[:, 0] - s * d[:, 1], vy + s * d[:, 0] + c * d[:, 1], wrap_2pi(d[:, 2] + yaw))
    )

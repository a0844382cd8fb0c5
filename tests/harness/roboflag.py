"""The RoboFlag world of the paper's section 5.1, in numpy, seeded: obstacles, vehicle, sensor.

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

Vehicle: flies a there-and-back mission between `home` (-25, 0) and `target` (25, 0) at
`vehicle_speed` (8 m/s), repeating it (home -> target -> home -> target ...), heading along the
leg, so that it revisits obstacles it saw on the way out (the paper's reason to remember them).

Sensor: a cone at the vehicle pose, radius `sensor_range` (10 m), full aperture `sensor_angle`
(60 deg) centred on the vehicle heading. Each obstacle inside the cone is detected with
probability `detection_probability` (0.9); its detection is the true (x, y) plus N(0, sigma_xy^2)
per axis (0.5 m) and the true heading plus N(0, sigma_theta^2) (0.2 rad), wrapped to [0, 2*pi).
False alarms (optional): a Poisson number with mean `false_alarm_rate` per scan, uniform over the
cone's area, heading uniform. The detections of a scan are shuffled, so their order says nothing
about identity. Noisy positions are not clipped to the field or the cone (a real sensor's aren't).

Randomness: one seed; the obstacle dynamics and the sensor draw from two independent streams
(numpy SeedSequence.spawn), so sensor settings (noise, false alarms) never change the truth.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

TAU = 2.0 * math.pi


def wrap_2pi(angle):
    """Angle(s) wrapped to [0, 2*pi) (rad)."""
    return np.mod(angle, TAU)


def wrap_pi(angle):
    """Angle(s) wrapped to [-pi, pi) (rad)."""
    return np.mod(np.asarray(angle) + math.pi, TAU) - math.pi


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
    """Where the mission starts and returns to (m)."""
    target: tuple[float, float] = (25.0, 0.0)
    """The far end of the mission (m)."""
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

    def as_dict(self) -> dict:
        """The settings as plain JSON-able values."""
        d = asdict(self)
        d["home"] = list(self.home)
        d["target"] = list(self.target)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> WorldConfig:
        """Inverse of `as_dict`; unknown keys are ignored."""
        known = {k: v for k, v in d.items() if k in cls.__dataclass_fields__}
        for k in ("home", "target"):
            if k in known:
                known[k] = tuple(known[k])
        return cls(**known)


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
    """The seeded RoboFlag world: obstacle truth, the vehicle's mission and its cone sensor."""

    def __init__(self, config: WorldConfig | None = None):
        self.config = config or WorldConfig()
        c = self.config
        dyn_seq, sensor_seq = np.random.SeedSequence(c.seed).spawn(2)
        self._rng = np.random.default_rng(dyn_seq)
        self._sensor_rng = np.random.default_rng(sensor_seq)
        self.time = 0.0
        n = c.obstacle_count
        self.positions = self._uniform_points(n)
        self.targets = self._uniform_points(n)
        delta = self.targets - self.positions
        self.headings = wrap_2pi(np.arctan2(delta[:, 1], delta[:, 0]))
        self._next_switch = self._rng.exponential(1.0 / c.switch_rate, size=n)
        self.switch_log: list[tuple[float, int]] = []
        """(time s, obstacle id) of every switch so far, for statistics."""
        self.target_log: list[tuple[float, float]] = [tuple(t) for t in self.targets]
        """Every target drawn so far (initial ones included), for statistics."""

    # --- obstacles -------------------------------------------------------------------------

    def _uniform_points(self, n: int) -> np.ndarray:
        c = self.config
        u = self._rng.random((n, 2))
        return np.column_stack((c.origin_x + u[:, 0] * c.length, c.origin_y + u[:, 1] * c.width))

    def _move(self, i: int, duration: float) -> None:
        """Obstacle i heads toward its target for `duration` s and stops on arrival."""
        delta = self.targets[i] - self.positions[i]
        dist = float(np.hypot(*delta))
        step = self.config.speed * duration
        if dist <= step:
            self.positions[i] = self.targets[i]
        else:
            self.positions[i] = self.positions[i] + delta * (step / dist)

    def advance(self, duration: float | None = None) -> None:
        """Advances obstacles and vehicle by `duration` s (default dt), exactly between switches."""
        duration = self.config.dt if duration is None else duration
        end = self.time + duration
        for i in range(self.config.obstacle_count):
            t = self.time
            while self._next_switch[i] <= end:
                ts = self._next_switch[i]
                self._move(i, ts - t)
                t = ts
                (self.targets[i],) = self._uniform_points(1)
                self.target_log.append(tuple(self.targets[i]))
                delta = self.targets[i] - self.positions[i]
                if np.hypot(*delta) > 0.0:
                    self.headings[i] = wrap_2pi(math.atan2(delta[1], delta[0]))
                self.switch_log.append((ts, i + 1))
                self._next_switch[i] = ts + self._rng.exponential(1.0 / self.config.switch_rate)
            self._move(i, end - t)
        self.time = end

    def truth(self) -> np.ndarray:
        """(l, 3): x, y, heading of obstacles 1..l now (row i-1 is obstacle i)."""
        return np.column_stack((self.positions, self.headings))

    # --- vehicle ---------------------------------------------------------------------------

    def vehicle(self, time: float | None = None) -> tuple[float, float, float]:
        """Vehicle pose (x, y, yaw) at `time` (default now) on the repeated there-and-back path."""
        c = self.config
        time = self.time if time is None else time
        home = np.asarray(c.home, dtype=float)
        leg = np.asarray(c.target, dtype=float) - home
        length = float(np.hypot(*leg))
        if length == 0.0 or c.vehicle_speed == 0.0:
            return (float(home[0]), float(home[1]), 0.0)
        unit = leg / length
        s = math.fmod(c.vehicle_speed * time, 2.0 * length)
        if s < length:
            p, yaw = home + unit * s, math.atan2(unit[1], unit[0])
        else:
            p, yaw = home + unit * (2.0 * length - s), math.atan2(-unit[1], -unit[0])
        return (float(p[0]), float(p[1]), float(wrap_2pi(yaw)))

    # --- sensor ----------------------------------------------------------------------------

    def in_cone(self, points: np.ndarray, vehicle=None) -> np.ndarray:
        """Boolean mask of the (n, 2) points inside the sensor cone of `vehicle` (default now)."""
        c = self.config
        return in_cone(points, self.vehicle() if vehicle is None else vehicle, c.sensor_range, c.sensor_angle)

    def scan(self) -> Scan:
        """Takes one scan now: noisy detections of the obstacles in the cone, plus false alarms."""
        c, rng = self.config, self._sensor_rng
        vehicle = self.vehicle()
        inside = np.flatnonzero(self.in_cone(self.positions, vehicle))
        seen = inside[rng.random(inside.size) < c.detection_probability]
        xy = self.positions[seen] + rng.normal(0.0, c.sigma_xy, (seen.size, 2))
        th = wrap_2pi(self.headings[seen] + rng.normal(0.0, c.sigma_theta, seen.size))
        dets = [np.column_stack((xy, th))]
        truth = [seen + 1]
        n_false = rng.poisson(c.false_alarm_rate) if c.false_alarm_rate > 0 else 0
        if n_false:
            r = c.sensor_range * np.sqrt(rng.random(n_false))
            b = vehicle[2] + (rng.random(n_false) - 0.5) * c.sensor_angle
            fa = np.column_stack(
                (vehicle[0] + r * np.cos(b), vehicle[1] + r * np.sin(b), rng.random(n_false) * TAU)
            )
            dets.append(fa)
            truth.append(np.zeros(n_false, dtype=int))
        dets_a = np.concatenate(dets).reshape(-1, 3)
        truth_a = np.concatenate(truth).astype(int)
        order = rng.permutation(truth_a.size)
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

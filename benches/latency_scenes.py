"""The scan sources of benches/latency.py: what each phase feeds the node, one scan at a time.

Each scene's `next(elapsed)` returns (vehicle pose (x, y, yaw), detections [(x, y, heading)])
of the scan taken `elapsed` s after the previous one, in the map frame, seeded.
"""

from __future__ import annotations

import math

import numpy as np

from harness.roboflag import World, WorldConfig


class RingScene:
    """`count` obstacles in a convoy on a circle of radius 15 m about the field's centre, 2 m
    apart along it (closer when there are more than four), at the model's speed v_m = 5 m/s; the
    vehicle on a circle of radius 9 m at the same angle, facing out, so every obstacle stays 6 to
    6.3 m away and within 19 degrees of the cone's axis. Turning at 1/3 rad/s is 0.017 rad a
    scan at 20 Hz, well inside the heading noise, so the scene is what the model expects and
    the estimator keeps one track per obstacle. Each detected every scan with the sensor's
    default noise (0.5 m, 0.2 rad), seeded."""

    RADIUS = 15.0
    VEHICLE_RADIUS = 9.0
    SPEED = 5.0

    def __init__(self, count: int, seed: int):
        self.rng = np.random.default_rng(seed)
        spacing = min(2.0, 6.0 / max(count - 1, 1))
        self.offsets = [spacing * (i - (count - 1) / 2) / self.RADIUS for i in range(count)]
        self.angle = 0.0

    def next(self, elapsed: float):
        """(vehicle, detections) of the scan taken `elapsed` s after the previous one."""
        self.angle += self.SPEED / self.RADIUS * elapsed
        a = self.angle
        vehicle = (self.VEHICLE_RADIUS * math.cos(a), self.VEHICLE_RADIUS * math.sin(a), a)
        dets = []
        for offset in self.offsets:
            b = a + offset
            dets.append(
                (
                    self.RADIUS * math.cos(b) + self.rng.normal(0.0, 0.5),
                    self.RADIUS * math.sin(b) + self.rng.normal(0.0, 0.5),
                    math.remainder(b + math.pi / 2 + self.rng.normal(0.0, 0.2), 2 * math.pi),
                )
            )
        return vehicle, dets


class CrossingScene:
    """Issue 15's scene: the vehicle crossing the field on the paper's route (harness.roboflag:
    (-25, 0) -> (25, 0) and back at 8 m/s) and one detection a scan at a random place ahead of
    it, uniform over the sensor cone's area (10 m, 60 degrees) within the field, its heading
    uniform, seeded. The first detections start the 8 obstacles; every later one is forced or
    matched onto one of them far from where the others were seen, so that all 8 stay in D while
    their beliefs spread over the field: the paper scale at its most costly."""

    def __init__(self, seed: int):
        self.world = World(WorldConfig(seed=seed))
        self.rng = np.random.default_rng(seed)

    def next(self, elapsed: float):
        self.world.advance(elapsed)
        c = self.world.config
        vehicle = self.world.vehicle()
        x0, y0, yaw = vehicle
        while True:
            r = c.sensor_range * math.sqrt(self.rng.random())
            bearing = yaw + c.sensor_angle * (self.rng.random() - 0.5)
            x, y = x0 + r * math.cos(bearing), y0 + r * math.sin(bearing)
            inside = (
                c.origin_x < x < c.origin_x + c.length and c.origin_y < y < c.origin_y + c.width
            )
            if inside:
                return vehicle, [(x, y, self.rng.uniform(0.0, 2 * math.pi))]


class PaperScene:
    """The paper's RoboFlag world (harness.roboflag, defaults of section 5.2) in real time."""

    def __init__(self, seed: int):
        self.world = World(WorldConfig(seed=seed))

    def next(self, elapsed: float):
        self.world.advance(elapsed)
        scan = self.world.scan()
        return scan.vehicle, [tuple(map(float, d)) for d in scan.detections]

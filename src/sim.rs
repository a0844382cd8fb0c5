//! A seeded RoboFlag world (paper section 5.1) with a vehicle and its cone sensor, giving scans
//! with ground-truth identities for tests and benchmarks.
//!
//! The world, as the paper describes it and as docs/MODEL.md reads it:
//! - l obstacles start uniformly over R, each with a target drawn uniformly over R;
//! - each heads straight for its target at `speed` and stops on reaching it;
//! - each obstacle has its own Poisson process of rate `switch_rate` per second; at its jumps a
//!   new target is drawn uniformly over R. The jumps are simulated exactly inside every step
//!   (exponential waiting times, so several switches within one dt are possible), not rounded to
//!   the step;
//! - the vehicle flies a there-and-back mission, home -> target -> home, repeated, at
//!   `vehicle_speed`, its yaw along its motion (the paper's reason to remember obstacles);
//! - after each step the vehicle scans: each obstacle inside the cone is detected with
//!   probability P_d, its position blurred by a Gaussian of `sigma_xy` per axis and its heading
//!   by a wrapped normal of `sigma_theta`; Poisson(`false_alarm_rate`) false alarms fall
//!   uniformly (by area) in the cone with a uniform heading. A noisy detection may fall outside
//!   the cone or the field: the sim reports what the sensor would, the estimator judges it.
//!
//! The detections of a scan are shuffled, so that their order says nothing about identity.
//! Every random draw comes from one `StdRng` seeded with `seed`: the same config gives the same
//! world, scan for scan.

use std::f64::consts::TAU;

use rand::rngs::StdRng;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Exp, Normal, Poisson};

use crate::estimator::Scan;
use crate::grid::{wrap_angle, Grid, Pose2};
use crate::sensor::{Detection, SensorParams};

/// The world's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// The field.
    pub grid: Grid,
    /// Number of obstacles l.
    pub obstacle_count: usize,
    /// Obstacle speed v_m (m/s).
    pub speed: f64,
    /// Retargeting rate lambda (1/s).
    pub switch_rate: f64,
    /// Time between scans (s).
    pub dt: f64,
    /// The vehicle's sensor (its noise is applied to the true states).
    pub sensor: SensorParams,
    /// Vehicle speed (m/s).
    pub vehicle_speed: f64,
    /// Where the vehicle starts and returns to (m).
    pub home: (f64, f64),
    /// Where it flies to before returning (m).
    pub target: (f64, f64),
    /// Expected false alarms per scan, uniform in the cone (Poisson).
    pub false_alarm_rate: f64,
    /// Seed of every random draw.
    pub seed: u64,
}

impl SimConfig {
    /// The paper's simulation (section 5.2): dt 0.5 s, lambda 1.6 /s, a 60 x 40 m field, v_m 5 m/s,
    /// 8 obstacles. The paper gives no sensor or vehicle; ours: the sensor of
    /// [`SensorParams::default`] (range 10 m, 60 deg full aperture, sigma_xy 0.5 m, sigma_theta
    /// 0.2 rad, P_d 0.9), no false alarms, a vehicle at 8 m/s (faster than the obstacles, as the
    /// paper assumes) flying between home (-25, 0) and target (25, 0).
    pub fn paper(seed: u64) -> Self {
        Self {
            grid: Grid::paper(),
            obstacle_count: 8,
            speed: 5.0,
            switch_rate: 1.6,
            dt: 0.5,
            sensor: SensorParams::default(),
            vehicle_speed: 8.0,
            home: (-25.0, 0.0),
            target: (25.0, 0.0),
            false_alarm_rate: 0.0,
            seed,
        }
    }
}

/// A true obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrueObstacle {
    /// Identity (1..=l), fixed for the run.
    pub id: usize,
    /// Position and heading.
    pub pose: Pose2,
    /// Where it is heading.
    pub target: (f64, f64),
}

/// A scan with the truth behind each detection.
#[derive(Debug, Clone, PartialEq)]
pub struct SimScan {
    /// What the sensor reported.
    pub scan: Scan,
    /// True identity of each detection; `None` for a false alarm.
    pub truth: Vec<Option<usize>>,
}

/// The world.
pub struct Sim {
    config: SimConfig,
    rng: StdRng,
    time: f64,
    obstacles: Vec<TrueObstacle>,
}

impl Sim {
    /// A world with obstacles and targets drawn uniformly, the vehicle at home, time 0.
    ///
    /// Panics when a number of `config` is unusable (non-finite, a negative speed, rate or
    /// false-alarm rate, dt not positive, P_d outside [0, 1]): the sim is test code, and a bad
    /// config is a bug in the test.
    pub fn new(config: SimConfig) -> Self {
        let finite_non_negative = |name: &str, v: f64| {
            assert!(
                v.is_finite() && v >= 0.0,
                "SimConfig {name} must be finite and >= 0, got {v}"
            );
        };
        finite_non_negative("speed", config.speed);
        finite_non_negative("switch_rate", config.switch_rate);
        finite_non_negative("vehicle_speed", config.vehicle_speed);
        finite_non_negative("false_alarm_rate", config.false_alarm_rate);
        finite_non_negative("sensor.sigma_xy", config.sensor.sigma_xy);
        finite_non_negative("sensor.sigma_theta", config.sensor.sigma_theta);
        assert!(
            config.dt.is_finite() && config.dt > 0.0,
            "SimConfig dt must be positive, got {}",
            config.dt
        );
        assert!(
            (0.0..=1.0).contains(&config.sensor.detection_probability),
            "SimConfig sensor.detection_probability must be in [0, 1]"
        );
        let mut rng = StdRng::seed_from_u64(config.seed);
        let obstacles = (1..=config.obstacle_count)
            .map(|id| {
                let (x, y) = uniform_point(&config.grid, &mut rng);
                let target = uniform_point(&config.grid, &mut rng);
                TrueObstacle {
                    id,
                    pose: Pose2::new(x, y, heading_to((x, y), target).unwrap_or(0.0)),
                    target,
                }
            })
            .collect();
        Self {
            config,
            rng,
            time: 0.0,
            obstacles,
        }
    }

    /// The settings it was built from.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// Advances the world by dt and returns the scan taken at the new time.
    pub fn step(&mut self) -> SimScan {
        let dt = self.config.dt;
        for i in 0..self.obstacles.len() {
            // The Poisson process is memoryless, so drawing fresh waiting times from the start of
            // every step is exact: switches at w1, w1 + w2, ... while they fall inside the step.
            let mut left = dt;
            loop {
                let wait = self.waiting_time();
                if wait >= left {
                    self.advance(i, left);
                    break;
                }
                self.advance(i, wait);
                left -= wait;
                self.obstacles[i].target = uniform_point(&self.config.grid, &mut self.rng);
                let o = &mut self.obstacles[i];
                if let Some(h) = heading_to((o.pose.x, o.pose.y), o.target) {
                    o.pose.yaw = h;
                }
            }
        }
        self.time += dt;
        self.scan()
    }

    /// Current time (s).
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The true obstacles now.
    pub fn obstacles(&self) -> &[TrueObstacle] {
        &self.obstacles
    }

    /// The vehicle pose now.
    pub fn vehicle(&self) -> Pose2 {
        self.vehicle_at(self.time)
    }

    /// The vehicle pose at time `t` (s): the mission is a closed-form function of time. The
    /// vehicle covers home -> target in L / v seconds (L the leg's length), turns at once and
    /// flies back, and so on; at a turn it already faces the next leg. With home = target it
    /// stays at home facing +x; with speed 0 it stays at home facing the target.
    pub fn vehicle_at(&self, t: f64) -> Pose2 {
        let (hx, hy) = self.config.home;
        let (tx, ty) = self.config.target;
        let (dx, dy) = (tx - hx, ty - hy);
        let leg = dx.hypot(dy);
        if leg == 0.0 {
            return Pose2::new(hx, hy, 0.0);
        }
        let (ux, uy) = (dx / leg, dy / leg);
        let s = (self.config.vehicle_speed * t).rem_euclid(2.0 * leg);
        if s < leg {
            Pose2::new(hx + s * ux, hy + s * uy, wrap_angle(uy.atan2(ux)))
        } else {
            let back = s - leg;
            Pose2::new(tx - back * ux, ty - back * uy, wrap_angle((-uy).atan2(-ux)))
        }
    }

    /// Time to the next retargeting of one obstacle (s); infinite when switch_rate is 0.
    fn waiting_time(&mut self) -> f64 {
        if self.config.switch_rate > 0.0 {
            Exp::new(self.config.switch_rate)
                .expect("switch_rate > 0")
                .sample(&mut self.rng)
        } else {
            f64::INFINITY
        }
    }

    /// Moves obstacle `i` toward its target for `tau` seconds, stopping on it.
    fn advance(&mut self, i: usize, tau: f64) {
        let o = &mut self.obstacles[i];
        let (dx, dy) = (o.target.0 - o.pose.x, o.target.1 - o.pose.y);
        let dist = dx.hypot(dy);
        let step = self.config.speed * tau;
        if dist <= step {
            o.pose.x = o.target.0;
            o.pose.y = o.target.1;
        } else {
            o.pose.x += step * dx / dist;
            o.pose.y += step * dy / dist;
        }
    }

    /// The scan at the current time: detections of the obstacles in the cone, false alarms,
    /// shuffled together with their truth.
    fn scan(&mut self) -> SimScan {
        let vehicle = self.vehicle();
        let sensor = &self.config.sensor;
        let cone = sensor.cone(vehicle);
        let xy_noise = Normal::new(0.0, sensor.sigma_xy).expect("sigma_xy >= 0");
        let heading_noise = Normal::new(0.0, sensor.sigma_theta).expect("sigma_theta >= 0");
        let mut seen: Vec<(Detection, Option<usize>)> = Vec::new();
        for o in &self.obstacles {
            if !cone.contains(o.pose.x, o.pose.y) {
                continue;
            }
            if self.rng.gen::<f64>() >= sensor.detection_probability {
                continue;
            }
            let detection = Detection {
                x: o.pose.x + xy_noise.sample(&mut self.rng),
                y: o.pose.y + xy_noise.sample(&mut self.rng),
                // A normal added to the heading and wrapped is a wrapped-normal draw.
                yaw: wrap_angle(o.pose.yaw + heading_noise.sample(&mut self.rng)),
            };
            seen.push((detection, Some(o.id)));
        }
        if self.config.false_alarm_rate > 0.0 {
            let count = Poisson::new(self.config.false_alarm_rate)
                .expect("false_alarm_rate > 0")
                .sample(&mut self.rng) as usize;
            for _ in 0..count {
                // Uniform by area in a sector: r = R sqrt(u), bearing uniform over the aperture.
                let r = cone.range * self.rng.gen::<f64>().sqrt();
                let bearing = vehicle.yaw + cone.half_angle * (2.0 * self.rng.gen::<f64>() - 1.0);
                let detection = Detection {
                    x: vehicle.x + r * bearing.cos(),
                    y: vehicle.y + r * bearing.sin(),
                    yaw: self.rng.gen::<f64>() * TAU,
                };
                seen.push((detection, None));
            }
        }
        seen.shuffle(&mut self.rng);
        let (detections, truth) = seen.into_iter().unzip();
        SimScan {
            scan: Scan {
                stamp: self.time,
                vehicle,
                detections,
            },
            truth,
        }
    }
}

/// A point drawn uniformly over the field.
fn uniform_point(grid: &Grid, rng: &mut StdRng) -> (f64, f64) {
    (
        grid.origin_x + grid.length() * rng.gen::<f64>(),
        grid.origin_y + grid.width() * rng.gen::<f64>(),
    )
}

/// Direction from `from` to `to` (rad, in [0, 2*pi)), `None` when they coincide.
fn heading_to(from: (f64, f64), to: (f64, f64)) -> Option<f64> {
    let (dx, dy) = (to.0 - from.0, to.1 - from.1);
    (dx != 0.0 || dy != 0.0).then(|| wrap_angle(dy.atan2(dx)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quiet(seed: u64) -> SimConfig {
        SimConfig {
            switch_rate: 0.0,
            ..SimConfig::paper(seed)
        }
    }

    #[test]
    fn the_same_seed_gives_the_same_world_and_another_seed_another() {
        let mut a = Sim::new(SimConfig::paper(7));
        let mut b = Sim::new(SimConfig::paper(7));
        let mut c = Sim::new(SimConfig::paper(8));
        assert_ne!(a.obstacles(), c.obstacles());
        for _ in 0..50 {
            assert_eq!(a.step(), b.step());
            c.step();
        }
        assert_eq!(a.obstacles(), b.obstacles());
    }

    #[test]
    fn obstacles_start_inside_the_field_and_stay_there() {
        let mut sim = Sim::new(SimConfig::paper(3));
        let g = sim.config().grid.clone();
        for _ in 0..400 {
            sim.step();
            for o in sim.obstacles() {
                assert!(g.contains(o.pose.x, o.pose.y), "{o:?} left the field");
                assert!(g.contains(o.target.0, o.target.1));
            }
        }
    }

    #[test]
    fn without_switching_an_obstacle_heads_straight_to_its_target_and_stops() {
        let mut sim = Sim::new(quiet(11));
        let start = sim.obstacles().to_vec();
        for _ in 0..4 {
            sim.step();
        }
        for (o, s) in sim.obstacles().iter().zip(&start) {
            let (d0, d) = (
                (s.target.0 - s.pose.x).hypot(s.target.1 - s.pose.y),
                (o.target.0 - o.pose.x).hypot(o.target.1 - o.pose.y),
            );
            // 2 s at 5 m/s: 10 m closer, or on the target.
            let expected = (d0 - 10.0).max(0.0);
            assert!((d - expected).abs() < 1e-9, "{d} vs {expected}");
            assert_eq!(o.target, s.target);
        }
        // 72 m is the field's diagonal: after 15 s every obstacle sits on its target.
        for _ in 0..26 {
            sim.step();
        }
        for o in sim.obstacles() {
            assert_eq!((o.pose.x, o.pose.y), o.target);
        }
    }

    #[test]
    fn retargeting_happens_at_the_poisson_rate() {
        // Count target changes over 8 obstacles x 500 steps x 0.5 s = 2000 obstacle-seconds:
        // expected 1.6 * 2000 = 3200 switches, sd sqrt(3200) = 57. Several switches inside one
        // step show up as one change, so count with a fine dt (0.01 s: P(two in a step) ~ 1e-4).
        let mut sim = Sim::new(SimConfig {
            dt: 0.01,
            ..SimConfig::paper(5)
        });
        let mut changes = 0;
        let mut before: Vec<_> = sim.obstacles().iter().map(|o| o.target).collect();
        for _ in 0..25_000 {
            sim.step();
            for (o, b) in sim.obstacles().iter().zip(before.iter_mut()) {
                if o.target != *b {
                    changes += 1;
                    *b = o.target;
                }
            }
        }
        assert!((changes as f64 - 3200.0).abs() < 4.0 * 57.0, "{changes}");
    }

    #[test]
    fn the_vehicle_flies_there_and_back_facing_its_motion() {
        let sim = Sim::new(SimConfig::paper(1));
        // The leg is 50 m at 8 m/s: 6.25 s out, 6.25 s back.
        let p = sim.vehicle_at(0.0);
        assert_eq!((p.x, p.y, p.yaw), (-25.0, 0.0, 0.0));
        let p = sim.vehicle_at(5.0);
        assert!((p.x - 15.0).abs() < 1e-12 && p.yaw == 0.0);
        let p = sim.vehicle_at(6.25 + 2.0);
        assert!((p.x - 9.0).abs() < 1e-12 && (p.yaw - std::f64::consts::PI).abs() < 1e-12);
        let p = sim.vehicle_at(12.5 + 1.0);
        assert!((p.x + 17.0).abs() < 1e-12 && p.yaw == 0.0);
    }

    #[test]
    fn detections_are_near_the_truth_and_false_alarms_in_the_cone() {
        let mut sim = Sim::new(SimConfig {
            false_alarm_rate: 2.0,
            obstacle_count: 30,
            ..SimConfig::paper(9)
        });
        let (mut true_hits, mut false_alarms) = (0, 0);
        for _ in 0..200 {
            let s = sim.step();
            let cone = sim.config().sensor.cone(s.scan.vehicle);
            assert_eq!(s.scan.detections.len(), s.truth.len());
            assert_eq!(s.scan.stamp, sim.time());
            for (d, t) in s.scan.detections.iter().zip(&s.truth) {
                match t {
                    Some(id) => {
                        let o = sim.obstacles()[id - 1];
                        assert!(cone.contains(o.pose.x, o.pose.y));
                        // 6 sigma of 0.5 m.
                        assert!((d.x - o.pose.x).hypot(d.y - o.pose.y) < 3.0);
                        true_hits += 1;
                    }
                    None => {
                        assert!(cone.contains(d.x, d.y));
                        false_alarms += 1;
                    }
                }
            }
        }
        // 200 scans at 2 per scan: 400 +- 20 (sd); and the cone does see obstacles.
        assert!((false_alarms as f64 - 400.0).abs() < 80.0, "{false_alarms}");
        assert!(true_hits > 50, "{true_hits}");
    }
}

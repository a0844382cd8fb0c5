//! A seeded RoboFlag world (paper section 5.1) with a vehicle and its cone sensor, giving scans
//! with ground-truth identities for tests and benchmarks.
//!
//! STUB: the API is fixed; the bodies are being written.

use crate::estimator::Scan;
use crate::grid::{Grid, Pose2};
use crate::sensor::SensorParams;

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
    _private: (),
}

impl Sim {
    /// A world with obstacles and targets drawn uniformly, the vehicle at home, time 0.
    pub fn new(config: SimConfig) -> Self {
        let _ = config;
        todo!("Sim::new")
    }

    /// Advances the world by dt and returns the scan taken at the new time.
    pub fn step(&mut self) -> SimScan {
        todo!("Sim::step")
    }

    /// Current time (s).
    pub fn time(&self) -> f64 {
        todo!("Sim::time")
    }

    /// The true obstacles now.
    pub fn obstacles(&self) -> &[TrueObstacle] {
        todo!("Sim::obstacles")
    }

    /// The vehicle pose now.
    pub fn vehicle(&self) -> Pose2 {
        todo!("Sim::vehicle")
    }
}

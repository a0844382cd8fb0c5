//! Prediction (eq. 2): the a-priori motion model and the Chapman-Kolmogorov step on the grid.
//!
//! STUB: the API is fixed; the bodies are being written.

use crate::belief::Belief;
use crate::error::ConfigError;
use crate::grid::Grid;

/// A-priori statistics of obstacle motion, applied to one belief at a time.
pub trait MotionModel: Send + Sync {
    /// Advances `belief` by `tau` seconds (0 < tau <= dt), conserving its mass; grows its window
    /// as the mass spreads and sets `belief.time += tau`.
    fn predict(&self, grid: &Grid, belief: &mut Belief, tau: f64);

    /// The farthest (m) any mass can travel in `tau` seconds (for support windows and tests).
    fn reach(&self, tau: f64) -> f64;
}

/// Which model `motion.model` names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MotionKind {
    /// The paper's RoboFlag dynamics (section 5.1): head for a uniform target, retarget at Poisson times.
    RoboFlag,
    /// Constant speed along a heading that random-walks.
    ConstantVelocity,
}

/// The `motion.*` parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionParams {
    /// The model (`motion.model`, default RoboFlag).
    pub model: MotionKind,
    /// Obstacle speed v_m (m/s, default 5).
    pub speed: f64,
    /// Retargeting rate lambda of the Poisson process (1/s, default 1.6).
    pub switch_rate: f64,
    /// Extra position diffusion: standard deviation after one second (m/sqrt(s), default 0).
    pub position_noise: f64,
    /// Extra heading diffusion: standard deviation after one second (rad/sqrt(s), default 0).
    /// For the constant-velocity model this is its random walk.
    pub heading_noise: f64,
}

impl Default for MotionParams {
    fn default() -> Self {
        Self {
            model: MotionKind::RoboFlag,
            speed: 5.0,
            switch_rate: 1.6,
            position_noise: 0.0,
            heading_noise: 0.0,
        }
    }
}

/// Builds the model `params` names for `grid`, stepping at most `dt` seconds at a time.
pub fn build(
    grid: &Grid,
    params: &MotionParams,
    dt: f64,
) -> Result<Box<dyn MotionModel>, ConfigError> {
    let _ = (grid, params, dt);
    todo!("motion::build")
}

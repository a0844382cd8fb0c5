//! Prediction (eq. 2): the a-priori motion model and the Chapman-Kolmogorov step on the grid.
//!
//! Two models implement [`MotionModel`]:
//! - [`RoboFlagModel`], the paper's obstacles (section 5.1) as docs/MODEL.md reads them: keep the
//!   heading with probability exp(-lambda*tau), else switch at a time inside the step
//!   ([`SwitchTiming`]) and take a new heading from h(theta | x, y), the direction to a target
//!   uniform over R ([`heading_distribution`]);
//! - [`ConstantVelocityModel`], constant speed along a heading that random-walks.
//!
//! Both move mass with one conservative remap per leg of motion ([`ShiftScheme`]): the shift
//! of a heading layer by a displacement of n + c cells along x, then along y, sends every cell's
//! mass to the two cells its shifted image overlaps, split by integrating a sub-cell
//! reconstruction of the mass over each overlap. Every cell gives away exactly its own mass, so
//! the remap conserves mass to rounding; a piece that would leave the field is kept in the wall
//! cell it would cross, so no mass is lost at walls or corners. Moves are never cut into
//! sub-steps: every remap adds some numerical diffusion, so each leg is one remap. How close the
//! result is to the true RoboFlag dynamics, per scheme and timing, is in docs/MODEL.md "How good
//! the prediction is".
//!
//! The belief is windowed (see [`crate::belief`]): a step first grows the window by the step's
//! reach, one cell for the fractional split, and the blur radius, clipped to the field; then it
//! works on the window only.
//!
//! Models are `Sync` and [`MotionModel::predict`] takes `&self` and a caller-owned
//! [`Workspace`] holding every buffer a step needs, the second half of the step's double buffer
//! included: different beliefs can be predicted on different threads at once, each thread with
//! a workspace of its own, and a step allocates nothing once its workspace has served a window
//! that large and the belief's window has stopped growing. The engine gives the answer of the
//! straightforward implementation it replaced to rounding (`tests/prediction_answers/`).
//!
//! The files: `roboflag.rs` and `constant_velocity.rs` the models and their steps,
//! `switching.rs` the switch times inside a step, `heading.rs` the h(theta | x, y) table,
//! `kinematics.rs` the steps, windows and moves both models share, `blur.rs` the process noise,
//! `remap/` the conservative shift, `workspace.rs` the buffers.

mod blur;
mod constant_velocity;
mod heading;
mod kinematics;
mod remap;
mod roboflag;
mod switching;
mod workspace;

pub use constant_velocity::ConstantVelocityModel;
pub use heading::heading_distribution;
pub use remap::ShiftScheme;
pub use roboflag::RoboFlagModel;
pub use switching::{mean_first_of_several, mean_switch_time, switch_probability, SwitchTiming};
pub use workspace::Workspace;

use crate::belief::Belief;
use crate::error::ConfigError;
use crate::grid::Grid;

/// A-priori statistics of obstacle motion, applied to one belief at a time.
pub trait MotionModel: Send + Sync {
    /// Advances `belief` by `tau` seconds (0 < tau <= dt), conserving its mass; grows its window
    /// as the mass spreads and sets `belief.time += tau`. `work` holds the step's buffers
    /// (a model of the caller's own may ignore it); its contents never change the result.
    fn predict(&self, grid: &Grid, belief: &mut Belief, tau: f64, work: &mut Workspace);

    /// The farthest (m) any mass can travel in `tau` seconds (for support windows and tests),
    /// not counting the Gaussian tails of an optional position blur.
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
    /// How a leg's shift splits each cell's mass (`motion.shift`, default PPM): the bilinear
    /// split is the baseline the evaluation compares PPM against (docs/EVALUATION.md).
    pub shift: ShiftScheme,
}

impl Default for MotionParams {
    fn default() -> Self {
        Self {
            model: MotionKind::RoboFlag,
            speed: 5.0,
            switch_rate: 1.6,
            position_noise: 0.0,
            heading_noise: 0.0,
            shift: ShiftScheme::Parabolic,
        }
    }
}

impl MotionParams {
    /// Checks every number: finite and not negative (a speed or rate of zero is allowed: the
    /// obstacles then stand still, or never retarget).
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (name, value) in [
            ("motion.speed", self.speed),
            ("motion.switch_rate", self.switch_rate),
            ("motion.position_noise", self.position_noise),
            ("motion.heading_noise", self.heading_noise),
        ] {
            ConfigError::require_in(name, value, 0.0, f64::INFINITY)?;
        }
        Ok(())
    }
}

/// Builds the model `params` names for `grid`, stepping at most `dt` seconds.
pub fn build(
    grid: &Grid,
    params: &MotionParams,
    dt: f64,
) -> Result<Box<dyn MotionModel>, ConfigError> {
    Ok(match params.model {
        MotionKind::RoboFlag => Box::new(RoboFlagModel::new(grid, params, dt)?),
        MotionKind::ConstantVelocity => Box::new(ConstantVelocityModel::new(grid, params, dt)?),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_parameters_are_refused_with_their_name() {
        let grid = Grid::paper();
        let bad = MotionParams {
            speed: -1.0,
            ..MotionParams::default()
        };
        assert!(matches!(
            build(&grid, &bad, 0.5),
            Err(ConfigError::OutOfRange {
                name: "motion.speed",
                ..
            })
        ));
        let bad = MotionParams {
            heading_noise: f64::NAN,
            ..MotionParams::default()
        };
        assert!(matches!(
            bad.validate(),
            Err(ConfigError::NotFinite {
                name: "motion.heading_noise",
                ..
            })
        ));
        assert!(matches!(
            build(&grid, &MotionParams::default(), 0.0),
            Err(ConfigError::NotPositive { name: "dt", .. })
        ));
        assert!(build(&grid, &MotionParams::default(), 0.5).is_ok());
    }

    /// `motion.shift` reaches the built model: bilinear from the parameters predicts exactly
    /// what the model given the bilinear scheme by hand does, and not what PPM does (bilinear
    /// spreads a one-cell belief over the cells its fractional shift touches).
    #[test]
    fn the_shift_parameter_chooses_the_models_scheme() {
        use crate::belief::Belief;
        use crate::grid::Window;
        let grid = Grid::paper();
        let start = || {
            let window = Window {
                x0: 20,
                y0: 15,
                nx: 1,
                ny: 1,
            };
            let mut mass = vec![0.0; grid.heading_bins];
            mass[3] = 1.0;
            Belief::from_mass(window, grid.heading_bins, mass, 0.0).unwrap()
        };
        let after = |model: &dyn MotionModel| {
            let mut belief = start();
            let mut work = Workspace::new();
            for _ in 0..3 {
                model.predict(&grid, &mut belief, 0.5, &mut work);
            }
            belief
        };
        for kind in [MotionKind::RoboFlag, MotionKind::ConstantVelocity] {
            let params = |shift| MotionParams {
                model: kind,
                shift,
                ..MotionParams::default()
            };
            let bilinear = after(&*build(&grid, &params(ShiftScheme::Bilinear), 0.5).unwrap());
            let ppm = after(&*build(&grid, &params(ShiftScheme::Parabolic), 0.5).unwrap());
            let by_hand: Box<dyn MotionModel> = match kind {
                MotionKind::RoboFlag => Box::new(
                    RoboFlagModel::new(&grid, &MotionParams::default(), 0.5)
                        .unwrap()
                        .with_shift(ShiftScheme::Bilinear),
                ),
                MotionKind::ConstantVelocity => Box::new(
                    ConstantVelocityModel::new(&grid, &params(ShiftScheme::Parabolic), 0.5)
                        .unwrap()
                        .with_shift(ShiftScheme::Bilinear),
                ),
            };
            let reference = after(&*by_hand);
            assert_eq!(bilinear.window(), reference.window(), "{kind:?}");
            assert_eq!(bilinear.mass(), reference.mass(), "{kind:?}");
            assert_ne!(bilinear.mass(), ppm.mass(), "{kind:?}");
        }
    }

    /// Beliefs of seeded random mass on the paper's field over `windows` (x0, y0, nx, ny).
    fn seeded_beliefs(grid: &Grid, windows: &[(usize, usize, usize, usize)]) -> Vec<Belief> {
        let mut state = 2026u64;
        let mut random = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut beliefs = Vec::new();
        for &(x0, y0, nx, ny) in windows {
            let window = crate::grid::Window { x0, y0, nx, ny };
            let mass = (0..window.cells() * grid.heading_bins)
                .map(|_| random())
                .collect();
            beliefs.push(Belief::from_mass(window, grid.heading_bins, mass, 0.0).unwrap());
        }
        beliefs
    }

    /// The bits of a belief's mass.
    fn bits(belief: &Belief) -> Vec<u64> {
        belief.mass().iter().map(|m| m.to_bits()).collect()
    }

    /// Windows of the paper's field in its middle and at its walls.
    const WINDOWS: [(usize, usize, usize, usize); 4] = [
        (25, 15, 7, 5),
        (0, 0, 9, 6),
        (50, 33, 10, 7),
        (3, 30, 12, 10),
    ];

    /// A step moves the mass in place (`workspace::Layers`) and gives, to the bit, what moving
    /// it from one buffer into another gives, that other buffer filled with NaN first (so a cell
    /// a move did not write, or a layer read after it was written, would show). Seeded random
    /// beliefs of both models, with and without each blur, RoboFlag's three-leg paths included
    /// (refined timing), windows in the middle of the field and at its walls, over steps that
    /// grow them.
    #[test]
    fn a_step_in_place_is_the_step_into_another_buffer_to_the_bit() {
        let grid = Grid::paper();
        let beliefs = seeded_beliefs(&grid, &WINDOWS);
        let mut models: Vec<(String, Box<dyn MotionModel>)> = Vec::new();
        for (position_noise, heading_noise) in [(0.0, 0.0), (0.3, 0.0), (0.0, 0.4), (0.3, 0.4)] {
            let params = |model| MotionParams {
                model,
                position_noise,
                heading_noise,
                ..MotionParams::default()
            };
            let noise = format!("noise {position_noise} {heading_noise}");
            let roboflag = RoboFlagModel::new(&grid, &params(MotionKind::RoboFlag), 0.5).unwrap();
            let refined = roboflag
                .clone()
                .with_timing(SwitchTiming::Refined { nodes: 3 });
            let cv = ConstantVelocityModel::new(&grid, &params(MotionKind::ConstantVelocity), 0.5);
            models.push((format!("roboflag, {noise}"), Box::new(roboflag)));
            models.push((format!("refined, {noise}"), Box::new(refined)));
            models.push((format!("cv, {noise}"), Box::new(cv.unwrap())));
        }
        for (name, model) in &models {
            let (mut in_place, mut apart) = (Workspace::new(), Workspace::new());
            apart.moves_apart = true;
            for start in &beliefs {
                let (mut a, mut b) = (start.clone(), start.clone());
                for step in 0..3 {
                    apart.next.clear();
                    apart.next.resize(grid.cells(), f64::NAN);
                    model.predict(&grid, &mut a, 0.5, &mut in_place);
                    model.predict(&grid, &mut b, 0.5, &mut apart);
                    assert_eq!(a.window(), b.window(), "{name}, step {step}");
                    assert_eq!(
                        bits(&a),
                        bits(&b),
                        "{name}, {:?}, step {step}",
                        start.window()
                    );
                    assert!((a.total() - 1.0).abs() < 1e-12, "{name}");
                }
            }
        }
    }

    /// A RoboFlag step reads each heading layer where the belief's old window laid it
    /// (`Belief::grow_unlaid`, `remap::Source::within`) and gives, to the bit, the same step
    /// whose first x pass reads the layer re-laid over the grown window (`Belief::grow_to`
    /// first): seeded beliefs in the middle of the field, at its walls and over all of it (a
    /// window that grows on every side, on some, on none), with and without each blur, mean and
    /// refined timing (three-leg paths), over steps that grow them.
    #[test]
    fn a_roboflag_step_from_the_old_layout_is_the_step_after_grow_to_to_the_bit() {
        let grid = Grid::paper();
        let mut windows = WINDOWS.to_vec();
        windows.push((0, 0, grid.nx, grid.ny));
        let beliefs = seeded_beliefs(&grid, &windows);
        for (position_noise, heading_noise) in [(0.0, 0.0), (0.3, 0.4)] {
            let params = MotionParams {
                position_noise,
                heading_noise,
                ..MotionParams::default()
            };
            let mean = RoboFlagModel::new(&grid, &params, 0.5).unwrap();
            let refined = mean.clone().with_timing(SwitchTiming::Refined { nodes: 3 });
            for (timing, model) in [("mean", mean), ("refined", refined)] {
                let (mut laid, mut relaid) = (Workspace::new(), Workspace::new());
                relaid.relay_first = true;
                for start in &beliefs {
                    let (mut a, mut b) = (start.clone(), start.clone());
                    for step in 0..3 {
                        model.predict(&grid, &mut a, 0.5, &mut laid);
                        model.predict(&grid, &mut b, 0.5, &mut relaid);
                        let what = format!(
                            "{timing}, noise {position_noise} {heading_noise}, {:?}, step {step}",
                            start.window()
                        );
                        assert_eq!(a.window(), b.window(), "{what}");
                        assert_eq!(bits(&a), bits(&b), "{what}");
                        assert!((a.total() - 1.0).abs() < 1e-12, "{what}");
                    }
                }
            }
        }
    }
}

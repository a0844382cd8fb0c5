//! [`ConstantVelocityModel`]: constant speed along a heading that random-walks.

use crate::belief::Belief;
use crate::error::ConfigError;
use crate::grid::{Grid, Window};

use super::blur::heading_blur;
use super::kinematics::{Kinematics, Walls};
use super::remap::{ShiftScheme, Source, Write};
use super::workspace::{DoubleBuffer, Layers, Passes, Workspace};
use super::{MotionModel, MotionParams};

/// Constant speed along a heading that random-walks: heading noise sigma_h rad/sqrt(s) as a
/// wrapped-normal blur across heading bins, half before and half after the move (so the
/// position spread it causes is neither a step early nor a step late), then the optional
/// position blur.
#[derive(Debug, Clone)]
pub struct ConstantVelocityModel {
    kin: Kinematics,
}

impl ConstantVelocityModel {
    /// The model for `grid` with `params` (whose `model` and `switch_rate` are not consulted),
    /// stepping at most `dt` seconds.
    pub fn new(grid: &Grid, params: &MotionParams, dt: f64) -> Result<Self, ConfigError> {
        Ok(Self {
            kin: Kinematics::new(grid, params, dt)?,
        })
    }

    /// The same model with another shift scheme than `params.shift` (default
    /// [`ShiftScheme::Parabolic`]).
    pub fn with_shift(mut self, scheme: ShiftScheme) -> Self {
        self.kin.scheme = scheme;
        self
    }

    /// One step of `tau` (at most dt): the window grown, half the heading blur, the move, the
    /// other half, the position blur.
    fn step(&self, grid: &Grid, belief: &mut Belief, tau: f64, work: &mut Workspace) {
        let kin = &self.kin;
        let window = kin.grow_window(grid, belief, tau, 1);
        let walls = kin.walls(window);
        work.fit(kin.field(), 1, 0);
        let Workspace {
            next, passes, blur, ..
        } = work;
        let mut buffer = DoubleBuffer::new(belief.mass_mut(), next);
        #[cfg(test)]
        buffer.set_apart(work.moves_apart);
        let half = kin.blur.heading_kernel(0.5 * tau, &mut blur.heading_kernel);
        let (bins, kernel) = (kin.bins, &blur.heading_kernel);
        if half {
            buffer.pass(|src, dst| heading_blur(src, dst, bins, kernel));
        }
        buffer.moves(|mut layers| self.move_layers(&mut layers, window, walls, tau, passes));
        if half {
            buffer.pass(|src, dst| heading_blur(src, dst, bins, kernel));
        }
        kin.blur.position(buffer.current(), window, tau, blur);
        let in_next = buffer.in_next();
        work.settle(belief, in_next);
    }

    /// Every heading layer of the mass `layers` reads moved speed*tau along its heading into
    /// what it writes (in place: the x pass has read all of layer k before its y pass writes it).
    fn move_layers(
        &self,
        layers: &mut Layers<'_>,
        window: Window,
        walls: Walls,
        tau: f64,
        passes: &mut Passes,
    ) {
        let kin = &self.kin;
        let n = window.cells();
        let Passes {
            moved,
            extents,
            remap,
            ..
        } = passes;
        for k in 0..kin.bins {
            let mv = kin.movement(k, kin.speed * tau, 1.0);
            let one = std::slice::from_ref(&mv);
            remap.rows(
                Source::whole(layers.source(k, n), window),
                None,
                window,
                walls.x,
                one,
                moved,
                extents,
            );
            let dst = layers.target(k, n);
            let (moved, set) = (&moved[0], Write::Set);
            remap.columns(moved, window, extents[0], mv.y, dst, walls.y, set);
        }
    }
}

impl MotionModel for ConstantVelocityModel {
    fn predict(&self, grid: &Grid, belief: &mut Belief, tau: f64, work: &mut Workspace) {
        self.kin
            .in_steps(grid, belief, tau, |b, t| self.step(grid, b, t, work));
    }

    fn reach(&self, tau: f64) -> f64 {
        self.kin.speed * tau.max(0.0)
    }
}

//! What both models share: the grid's shape, the speed, the shift scheme and the noise; how a
//! prediction is cut into steps, how far a step moves mass (the window's growth), and the move
//! of a heading layer for a leg.

use crate::belief::Belief;
use crate::error::ConfigError;
use crate::grid::{Grid, Window};

use super::blur::Blur;
use super::remap::{Move, ShiftScheme};
use super::MotionParams;

/// The grid's shape, the speed, the shift scheme and the noise of a model.
#[derive(Debug, Clone)]
pub(super) struct Kinematics {
    nx: usize,
    ny: usize,
    pub(super) bins: usize,
    resolution: f64,
    dt: f64,
    /// v_m (m/s).
    pub(super) speed: f64,
    pub(super) scheme: ShiftScheme,
    pub(super) blur: Blur,
    /// (cos, sin) of each bin's centre heading.
    directions: Vec<(f64, f64)>,
}

impl Kinematics {
    /// Checks `params` and `dt` (finite, positive) for `grid`.
    pub(super) fn new(grid: &Grid, params: &MotionParams, dt: f64) -> Result<Self, ConfigError> {
        params.validate()?;
        if !dt.is_finite() {
            return Err(ConfigError::NotFinite {
                name: "dt",
                value: dt,
            });
        }
        if dt <= 0.0 {
            return Err(ConfigError::NotPositive {
                name: "dt",
                value: dt,
            });
        }
        Ok(Self {
            nx: grid.nx,
            ny: grid.ny,
            bins: grid.heading_bins,
            resolution: grid.resolution,
            dt,
            speed: params.speed,
            scheme: params.shift,
            blur: Blur::new(grid, params),
            directions: (0..grid.heading_bins)
                .map(|k| {
                    // sin(pi - theta) = sin(theta): a heading and its mirror take the sin of
                    // the lower of their two bins, the same f64, so that their moves have the
                    // same y shift (their switching shares share one y pass, `roboflag.rs`).
                    let lower = k.min(mirror_bin(grid.heading_bins, k));
                    (grid.bin_heading(k).cos(), grid.bin_heading(lower).sin())
                })
                .collect(),
        })
    }

    /// The field's size in cells, (nx, ny).
    pub(super) fn field(&self) -> (usize, usize) {
        (self.nx, self.ny)
    }

    /// Runs `step` over `tau` seconds in equal steps of at most dt; tau <= 0 does nothing.
    pub(super) fn in_steps(
        &self,
        grid: &Grid,
        belief: &mut Belief,
        tau: f64,
        mut step: impl FnMut(&mut Belief, f64),
    ) {
        assert!(
            grid.nx == self.nx
                && grid.ny == self.ny
                && grid.heading_bins == self.bins
                && grid.resolution == self.resolution,
            "motion model built for another grid"
        );
        assert_eq!(belief.heading_bins(), self.bins, "belief of another grid");
        if tau.is_nan() || tau <= 0.0 || tau.is_infinite() {
            debug_assert!(tau == 0.0, "predict by tau = {tau}");
            return;
        }
        let steps = (tau / self.dt * (1.0 - 1e-12)).ceil().max(1.0) as usize;
        let sub = tau / steps as f64;
        let start = belief.time;
        for _ in 0..steps {
            step(belief, sub);
        }
        belief.time = start + tau;
    }

    /// Grows the belief's window by the step's margin ([`Kinematics::grown_window`]) and
    /// re-lays its mass there; returns it.
    pub(super) fn grow_window(
        &self,
        grid: &Grid,
        belief: &mut Belief,
        tau: f64,
        legs: usize,
    ) -> Window {
        let window = self.grown_window(grid, belief, tau, legs);
        belief.grow_to(window);
        window
    }

    /// The belief's window grown by the margin of a step of `tau` whose paths have at most
    /// `legs` legs ([`Kinematics::margin`]), clipped to the field.
    pub(super) fn grown_window(
        &self,
        grid: &Grid,
        belief: &Belief,
        tau: f64,
        legs: usize,
    ) -> Window {
        belief.window().grown(self.margin(tau, legs), grid)
    }

    /// Cells a window grows by per step of `tau` whose paths have at most `legs` legs: the
    /// reach speed*tau rounded up, plus one cell for the fractional split (each leg after the
    /// first can overshoot its share of the reach by up to one more), plus the blur radius.
    fn margin(&self, tau: f64, legs: usize) -> usize {
        (self.speed * tau / self.resolution - 1e-9).ceil().max(0.0) as usize
            + legs.saturating_sub(1).max(1)
            + self.blur.radius(tau)
    }

    /// The bin of heading pi - theta_k ([`mirror_bin`]): its moves have bin k's y shifts.
    pub(super) fn mirror(&self, k: usize) -> usize {
        mirror_bin(self.bins, k)
    }

    /// The move of `distance` metres along bin k's heading, scaling mass by `scale`.
    pub(super) fn movement(&self, k: usize, distance: f64, scale: f64) -> Move {
        Move::new(self.scheme, self.displacement(k, distance), scale)
    }

    /// Displacement (cells, x and y) of a move of `distance` metres along bin k's heading.
    fn displacement(&self, k: usize, distance: f64) -> (f64, f64) {
        let (c, s) = self.directions[k];
        let scale = distance / self.resolution;
        (c * scale, s * scale)
    }

    /// Which ends of the window's rows (x) and columns (y) are field walls; elsewhere the
    /// window's margin keeps every piece inside.
    pub(super) fn walls(&self, window: Window) -> Walls {
        Walls {
            x: (window.x0 == 0, window.x1() == self.nx),
            y: (window.y0 == 0, window.y1() == self.ny),
        }
    }
}

/// The bin of heading pi - theta_k among `bins` (theta_k = k 2 pi / bins): (bins/2 - k) mod
/// bins when `bins` is even (k itself for pi/2 and 3 pi/2, bins k = bins/4 and 3 bins/4 when
/// `bins` is a multiple of four); k itself when `bins` is odd (then pi - theta_k falls between
/// two bins).
pub(super) fn mirror_bin(bins: usize, k: usize) -> usize {
    if bins % 2 == 1 {
        return k;
    }
    (bins + bins / 2 - k) % bins
}

/// Which ends of a window's rows (`x`: left, right) and columns (`y`: bottom, top) are field
/// walls.
#[derive(Debug, Clone, Copy)]
pub(super) struct Walls {
    pub(super) x: (bool, bool),
    pub(super) y: (bool, bool),
}

//! One obstacle's belief: probability mass per (x, y, heading) cell over its support window.
//!
//! The mass is stored only on a window of (x, y) cells (all headings), `[k][iy - y0][ix - x0]`,
//! x fastest; cells outside the window hold exactly zero mass. A fresh detection is a few cells
//! wide and spreads by the obstacle's reach each prediction step, so the window starts small and
//! becomes the whole field only once the mass has spread there.

use crate::error::EstimateError;
use crate::grid::{Grid, Window};

/// Probability mass of one obstacle over its window, summing to 1, and the time it holds for.
#[derive(Debug, Clone, PartialEq)]
pub struct Belief {
    window: Window,
    heading_bins: usize,
    mass: Vec<f64>,
    scratch: Vec<f64>,
    /// Time the belief holds for (s, on the estimator's clock).
    pub time: f64,
}

impl Belief {
    /// The uniform belief of an undetected obstacle over the whole field.
    pub fn uniform(grid: &Grid, time: f64) -> Self {
        // Filled, not normalised: a sum of many equal terms is off by ~1e-11, and the uniform
        // prior must score the threshold exactly.
        let n = grid.cells();
        Self {
            window: grid.full_window(),
            heading_bins: grid.heading_bins,
            mass: vec![1.0 / n as f64; n],
            scratch: Vec::new(),
            time,
        }
    }

    /// A belief from mass laid out `[k][iy - y0][ix - x0]` over `window`, normalised here.
    pub fn from_mass(
        window: Window,
        heading_bins: usize,
        mass: Vec<f64>,
        time: f64,
    ) -> Result<Self, EstimateError> {
        assert_eq!(
            mass.len(),
            window.cells() * heading_bins,
            "mass does not fit the window"
        );
        let mut belief = Self {
            window,
            heading_bins,
            mass,
            scratch: Vec::new(),
            time,
        };
        belief.normalize()?;
        Ok(belief)
    }

    /// The support window.
    pub fn window(&self) -> Window {
        self.window
    }

    /// Number of heading bins.
    pub fn heading_bins(&self) -> usize {
        self.heading_bins
    }

    /// Mass over the window, `[k][iy - y0][ix - x0]`.
    pub fn mass(&self) -> &[f64] {
        &self.mass
    }

    /// Mutable mass over the window. Callers keep it non-negative and normalise afterwards.
    pub fn mass_mut(&mut self) -> &mut [f64] {
        &mut self.mass
    }

    /// The mass and a scratch buffer of the same length, for double-buffered updates that
    /// allocate nothing once the window has stopped growing; see [`Belief::swap_scratch`].
    pub fn mass_and_scratch(&mut self) -> (&mut [f64], &mut [f64]) {
        if self.scratch.len() != self.mass.len() {
            self.scratch.resize(self.mass.len(), 0.0);
        }
        (&mut self.mass, &mut self.scratch)
    }

    /// Makes the scratch buffer (filled by the caller) the mass.
    pub fn swap_scratch(&mut self) {
        debug_assert_eq!(self.scratch.len(), self.mass.len());
        std::mem::swap(&mut self.mass, &mut self.scratch);
    }

    /// Mass of state cell (k, iy, ix) in grid indices; zero outside the window.
    pub fn get(&self, k: usize, iy: usize, ix: usize) -> f64 {
        if self.window.contains(ix, iy) {
            self.mass[k * self.window.cells() + self.window.offset(ix, iy)]
        } else {
            0.0
        }
    }

    /// Total mass (1 after every operation of the estimator, up to rounding).
    pub fn total(&self) -> f64 {
        compensated_sum(&self.mass)
    }

    /// Scales the mass to sum to 1. Refuses (state untouched) when the mass is zero or not finite.
    pub fn normalize(&mut self) -> Result<(), EstimateError> {
        let total = self.total();
        if !(total.is_finite() && total > 0.0) {
            return Err(EstimateError::NoMass { total });
        }
        let scale = 1.0 / total;
        self.mass.iter_mut().for_each(|m| *m *= scale);
        Ok(())
    }

    /// Re-lays the mass over `window`, which must contain the current window; new cells are zero.
    pub fn grow_to(&mut self, window: Window) {
        assert!(
            window.union(&self.window) == window,
            "grow_to: {window:?} does not contain {:?}",
            self.window
        );
        if window == self.window {
            return;
        }
        let old = self.window;
        let mut mass = vec![0.0; window.cells() * self.heading_bins];
        for k in 0..self.heading_bins {
            for iy in old.y0..old.y1() {
                let src = k * old.cells() + old.offset(old.x0, iy);
                let dst = k * window.cells() + window.offset(old.x0, iy);
                mass[dst..dst + old.nx].copy_from_slice(&self.mass[src..src + old.nx]);
            }
        }
        self.mass = mass;
        self.window = window;
    }

    /// Drops the cells outside `window` (which must lie inside the current one) and renormalises.
    /// Used after an update has set everything outside `window` to zero; any mass that was
    /// there is removed, and the renormalisation accounts for it.
    pub fn restrict_to(&mut self, window: Window) -> Result<(), EstimateError> {
        assert!(
            self.window.union(&window) == self.window,
            "restrict_to: {window:?} is not inside {:?}",
            self.window
        );
        if window == self.window {
            return Ok(());
        }
        let old = self.window;
        let mut mass = vec![0.0; window.cells() * self.heading_bins];
        for k in 0..self.heading_bins {
            for iy in window.y0..window.y1() {
                let src = k * old.cells() + old.offset(window.x0, iy);
                let dst = k * window.cells() + window.offset(window.x0, iy);
                mass[dst..dst + window.nx].copy_from_slice(&self.mass[src..src + window.nx]);
            }
        }
        let total: f64 = mass.iter().sum();
        if !(total.is_finite() && total > 0.0) {
            return Err(EstimateError::NoMass { total });
        }
        self.mass = mass;
        self.window = window;
        self.normalize()
    }

    /// The (x, y) marginal over the window, `[iy - y0][ix - x0]`: P_i(c) of eq. 3.
    pub fn xy_marginal(&self) -> Vec<f64> {
        let mut out = vec![0.0; self.window.cells()];
        for layer in self.mass.chunks_exact(self.window.cells()) {
            out.iter_mut().zip(layer).for_each(|(o, m)| *o += m);
        }
        out
    }

    /// The (x, y) marginal over the whole field, `[iy][ix]`, zero outside the window.
    pub fn field_marginal(&self, grid: &Grid) -> Vec<f64> {
        let mut out = vec![0.0; grid.cells_xy()];
        let w = self.window;
        let local = self.xy_marginal();
        for iy in w.y0..w.y1() {
            let row = &local[(iy - w.y0) * w.nx..(iy - w.y0 + 1) * w.nx];
            out[iy * grid.nx + w.x0..iy * grid.nx + w.x1()].copy_from_slice(row);
        }
        out
    }

    /// Mean position and its 2x2 covariance `[[xx, xy], [xy, yy]]` (m, m^2), from cell centres.
    pub fn position_moments(&self, grid: &Grid) -> ((f64, f64), [[f64; 2]; 2]) {
        let w = self.window;
        let marginal = self.xy_marginal();
        let (mut sx, mut sy, mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for iy in w.y0..w.y1() {
            for ix in w.x0..w.x1() {
                let p = marginal[w.offset(ix, iy)];
                let (x, y) = grid.cell_centre(ix, iy);
                sx += p * x;
                sy += p * y;
                sxx += p * x * x;
                sxy += p * x * y;
                syy += p * y * y;
            }
        }
        let cov = [
            [sxx - sx * sx, sxy - sx * sy],
            [sxy - sx * sy, syy - sy * sy],
        ];
        ((sx, sy), cov)
    }

    /// Circular mean heading (rad, in [0, 2*pi)) and its mean resultant length in [0, 1].
    pub fn mean_heading(&self, grid: &Grid) -> (f64, f64) {
        let (mut c, mut s) = (0.0, 0.0);
        for (k, layer) in self.mass.chunks_exact(self.window.cells()).enumerate() {
            let p: f64 = layer.iter().sum();
            let theta = grid.bin_heading(k);
            c += p * theta.cos();
            s += p * theta.sin();
        }
        (crate::grid::wrap_angle(s.atan2(c)), c.hypot(s))
    }
}

/// Neumaier's compensated sum: normalisation to 1 must hold to rounding over millions of cells.
pub fn compensated_sum(values: &[f64]) -> f64 {
    let (mut sum, mut compensation) = (0.0f64, 0.0f64);
    for &v in values {
        let t = sum + v;
        compensation += if sum.abs() >= v.abs() {
            (sum - t) + v
        } else {
            (v - t) + sum
        };
        sum = t;
    }
    sum + compensation
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small_grid() -> Grid {
        Grid::new(6.0, 4.0, 0.0, 0.0, 1.0, 4).unwrap()
    }

    #[test]
    fn uniform_belief_sums_to_one_and_spreads_evenly() {
        let g = small_grid();
        let b = Belief::uniform(&g, 0.0);
        assert!((b.total() - 1.0).abs() < 1e-12);
        let m = b.field_marginal(&g);
        assert!(m.iter().all(|p| (p - 1.0 / 24.0).abs() < 1e-15));
    }

    #[test]
    fn growing_keeps_every_cell_in_place() {
        let g = small_grid();
        let w = Window {
            x0: 2,
            y0: 1,
            nx: 2,
            ny: 2,
        };
        let mass: Vec<f64> = (1..=16).map(f64::from).collect();
        let mut b = Belief::from_mass(w, 4, mass, 0.0).unwrap();
        let before: Vec<f64> = (0..4)
            .flat_map(|k| (0..4).flat_map(move |iy| (0..6).map(move |ix| (k, iy, ix))))
            .map(|(k, iy, ix)| b.get(k, iy, ix))
            .collect();
        b.grow_to(w.grown(2, &g));
        assert_eq!(b.window(), g.full_window());
        let after: Vec<f64> = (0..4)
            .flat_map(|k| (0..4).flat_map(move |iy| (0..6).map(move |ix| (k, iy, ix))))
            .map(|(k, iy, ix)| b.get(k, iy, ix))
            .collect();
        assert_eq!(before, after);
        assert!((b.total() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn zero_mass_is_refused_and_leaves_the_belief_as_it_was() {
        let g = small_grid();
        let mut b = Belief::uniform(&g, 0.0);
        b.mass_mut().iter_mut().for_each(|m| *m = 0.0);
        assert!(matches!(b.normalize(), Err(EstimateError::NoMass { .. })));
        assert_eq!(b.total(), 0.0);
    }

    #[test]
    fn moments_of_a_point_mass_are_its_cell_centre() {
        let g = small_grid();
        let w = Window {
            x0: 3,
            y0: 2,
            nx: 1,
            ny: 1,
        };
        let b = Belief::from_mass(w, 4, vec![0.0, 1.0, 0.0, 0.0], 0.0).unwrap();
        let ((x, y), cov) = b.position_moments(&g);
        assert_eq!((x, y), (3.5, 2.5));
        assert!(cov.iter().flatten().all(|c| c.abs() < 1e-12));
        let (theta, r) = b.mean_heading(&g);
        assert!((theta - std::f64::consts::FRAC_PI_2).abs() < 1e-12 && (r - 1.0).abs() < 1e-12);
    }
}

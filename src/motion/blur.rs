//! The optional process noise of both models (docs/MODEL.md, "Process noise"): a position blur
//! of each heading layer and a wrapped-normal blur across heading bins, both specified per
//! sqrt(s), with the normal's mass over each cell or bin offset as weights.

use crate::grid::{Grid, Window};

use super::remap::add_shifted;
use super::MotionParams;

/// The noise of a model and the grid it blurs on.
#[derive(Debug, Clone)]
pub(super) struct Blur {
    /// sigma_p (m/sqrt(s)).
    position_noise: f64,
    /// sigma_h (rad/sqrt(s)).
    heading_noise: f64,
    resolution: f64,
    d_theta: f64,
    bins: usize,
}

/// The buffers of the blurs, in [`Workspace`](super::Workspace).
#[derive(Debug, Default, Clone)]
pub(super) struct BlurBuffers {
    /// One layer: the position blur's intermediate.
    layer: Vec<f64>,
    position_kernel: Vec<f64>,
    /// The heading blur's kernel of the current step (see [`Blur::heading_kernel`]).
    pub(super) heading_kernel: Vec<f64>,
}

impl BlurBuffers {
    /// Sizes the layer for `cells` cells; it only grows.
    pub(super) fn fit(&mut self, cells: usize) {
        if self.layer.len() < cells {
            self.layer.resize(cells, 0.0);
        }
    }
}

impl Blur {
    pub(super) fn new(grid: &Grid, params: &MotionParams) -> Self {
        Self {
            position_noise: params.position_noise,
            heading_noise: params.heading_noise,
            resolution: grid.resolution,
            d_theta: grid.d_theta(),
            bins: grid.heading_bins,
        }
    }

    /// Kernel radius (cells) of the position blur for a step of `tau`, 0 without one: 4 sigma,
    /// sigma = sigma_p sqrt(tau) / res, rounded up.
    pub(super) fn radius(&self, tau: f64) -> usize {
        let sigma = self.position_noise * tau.sqrt() / self.resolution;
        if sigma < 1e-6 {
            0
        } else {
            (4.0 * sigma).ceil() as usize
        }
    }

    /// Builds the heading blur's kernel for `tau` seconds into `kernel`; false if there is none.
    pub(super) fn heading_kernel(&self, tau: f64, kernel: &mut Vec<f64>) -> bool {
        let sigma = self.heading_noise * tau.sqrt() / self.d_theta;
        if sigma < 1e-6 {
            return false;
        }
        // Wrapped normal: each offset's bin-integrated weight folded modulo the bin count.
        kernel.clear();
        kernel.resize(self.bins, 0.0);
        let r = (6.0 * sigma).ceil() as isize;
        for j in -r..=r {
            let w = normal_interval(j as f64 - 0.5, j as f64 + 0.5, sigma);
            kernel[j.rem_euclid(self.bins as isize) as usize] += w;
        }
        let total: f64 = kernel.iter().sum();
        kernel.iter_mut().for_each(|w| *w /= total);
        true
    }

    /// The position blur of `tau` seconds, in place, each layer separably; pieces that would
    /// leave the field stay in the wall cell.
    pub(super) fn position(
        &self,
        mass: &mut [f64],
        window: Window,
        tau: f64,
        buffers: &mut BlurBuffers,
    ) {
        let r = self.radius(tau);
        if r == 0 {
            return;
        }
        let sigma = self.position_noise * tau.sqrt() / self.resolution;
        let kernel = &mut buffers.position_kernel;
        kernel.clear();
        kernel.extend(
            (-(r as isize)..=r as isize)
                .map(|j| normal_interval(j as f64 - 0.5, j as f64 + 0.5, sigma)),
        );
        let total: f64 = kernel.iter().sum();
        kernel.iter_mut().for_each(|w| *w /= total);
        let (nx, ny) = (window.nx, window.ny);
        let layer = &mut buffers.layer[..window.cells()];
        for m in mass.chunks_exact_mut(window.cells()) {
            layer.fill(0.0);
            for (src, dst) in m.chunks_exact(nx).zip(layer.chunks_exact_mut(nx)) {
                for (j, &w) in kernel.iter().enumerate() {
                    add_shifted(dst, src, j as isize - r as isize, w);
                }
            }
            m.fill(0.0);
            for iy in 0..ny {
                let src = &layer[iy * nx..(iy + 1) * nx];
                for (j, &w) in kernel.iter().enumerate() {
                    let t = (iy as isize + j as isize - r as isize).clamp(0, ny as isize - 1);
                    let dst = &mut m[t as usize * nx..(t as usize + 1) * nx];
                    dst.iter_mut().zip(src).for_each(|(d, s)| *d += w * s);
                }
            }
        }
    }
}

/// dst_k = sum_j kernel[j] src_{(k - j) mod K}, layer by layer (circular in heading).
pub(super) fn heading_blur(src: &[f64], dst: &mut [f64], bins: usize, kernel: &[f64]) {
    let n = src.len() / bins;
    dst.fill(0.0);
    for k in 0..bins {
        let out = &mut dst[k * n..(k + 1) * n];
        for (j, w) in kernel.iter().enumerate() {
            if *w < 1e-300 {
                continue;
            }
            let from = (k + bins - j) % bins;
            let layer = &src[from * n..(from + 1) * n];
            for (o, m) in out.iter_mut().zip(layer) {
                *o += w * m;
            }
        }
    }
}

/// P(a < Z < b) for Z ~ N(0, sigma^2).
fn normal_interval(a: f64, b: f64, sigma: f64) -> f64 {
    crate::sensor::normal_mass(a / sigma, b / sigma)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blur_kernels_sum_to_one() {
        let grid = Grid::paper();
        let params = MotionParams {
            heading_noise: 0.7,
            position_noise: 0.4,
            ..MotionParams::default()
        };
        let blur = Blur::new(&grid, &params);
        let mut kernel = Vec::new();
        assert!(blur.heading_kernel(0.5, &mut kernel));
        assert_eq!(kernel.len(), 36);
        assert!((kernel.iter().sum::<f64>() - 1.0).abs() < 1e-15);
        // sigma 0.7 sqrt(0.5) = 0.495 rad = 2.84 bins: the centre bin holds
        // P(|Z| < 0.5/2.84) = 0.140.
        assert!((kernel[0] - 0.1397).abs() < 1e-3, "{}", kernel[0]);
        assert_eq!(
            blur.radius(0.5),
            (4.0f64 * 0.4 * 0.5f64.sqrt()).ceil() as usize
        );
        let quiet = Blur::new(&grid, &MotionParams::default());
        assert!(!quiet.heading_kernel(0.5, &mut kernel));
        assert_eq!(quiet.radius(0.5), 0);
    }
}

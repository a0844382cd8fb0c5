//! The likelihood f(m | x) of a detection, integrated over each state cell and weighed by the
//! cone's coverage, on the cells within its 6-sigma cut (docs/MODEL.md "Cell-integrated
//! likelihoods", "The 6-sigma cut", "Detections near the cone's edge").

use std::f64::consts::{PI, TAU};

use super::{cells_meeting, crop, normal_mass, positive_bounds, Coverage, Detection, SensorParams};
use crate::belief::coarsen_mass;
use crate::grid::{angle_diff, Cell, Grid, Level, Window};

/// How far the likelihood window reaches from the detection, in position standard deviations.
///
/// Six: the normal mass beyond 6 sigma on one side is 1e-9, three orders below the 1e-6 the
/// estimator holds mass sums to, so truncating there changes no posterior visibly, and the change
/// it makes to a score p_i is at most 2e-9 times the prior's peak density, far below the
/// threshold 1/(2*pi*|R|) for any grid (a 1 m / 36-bin cell caps the density at 5.7, a 0.1 m one
/// at 573). The window is (12 sigma / resolution + 1)^2 cells, 7 x 7 at the paper's scale.
pub const LIKELIHOOD_CUTOFF_SIGMAS: f64 = 6.0;

/// f(m | x) integrated over each state cell and masked by the cone, on a window around the
/// detection; laid out as a belief, `[k][iy - y0][ix - x0]`. Values are relative (any constant
/// factor cancels in eq. 1 and eq. 4).
///
/// As computed by [`SensorParams::likelihood`], `values[c]` is the integral of f(m | x) over
/// state cell c times the cell's cone coverage (dimensionless); divided by the cell volume it
/// is the cell's mean likelihood density.
#[derive(Debug, Clone, PartialEq)]
pub struct Likelihood {
    /// Cells where the likelihood is not negligible.
    pub window: Window,
    /// Likelihood per state cell of the window.
    pub values: Vec<f64>,
}

impl Likelihood {
    /// The likelihood over the cells of `level` (the field-level one summed by overlap,
    /// [`coarsen_mass`]): cell-integrated likelihoods are additive, so this is the integral of
    /// f(m | x) over each coarse cell, and eq. 7 against a coarse belief with it is eq. 7 at the
    /// field level against the refined belief ([`crate::association::score`]).
    pub fn coarsened(&self, level: Level) -> Likelihood {
        let bins = self.values.len() / self.window.cells();
        let (window, values) = coarsen_mass(self.window, bins, &self.values, level);
        Likelihood { window, values }
    }
}

impl SensorParams {
    /// The likelihood of `detection`, cut to the cone; `None` only when the cut likelihood has
    /// no mass on any cell the cone covers, or the detection is not finite.
    ///
    /// A detection outside the cone is not refused for being outside: f(m | x) is zero where
    /// the obstacle could not have been seen, not where it was measured, and a real obstacle just
    /// inside the cone's edge is often measured just outside it. So the likelihood of the cells
    /// within the cut is weighed by the cone's coverage, and the detection is kept, its
    /// likelihood confined to the covered cells, whenever the square of half-side
    /// [`LIKELIHOOD_CUTOFF_SIGMAS`] * sigma_xy about it meets a cell the cone covers at least in
    /// part (docs/MODEL.md "Detections near the cone's edge"). A detection farther than that
    /// from the cone (or from the field) has no likelihood.
    ///
    /// Position: per axis the normal mass of each cell's extent, an erf difference. Heading: the
    /// wrapped normal's mass over each bin, the sum of the normal masses of the bin shifted by
    /// the multiples of 2*pi that reach within 9 sigma_theta (one term for a narrow sigma, more
    /// as it widens, so the bins always sum to 1). Window: the cells meeting the square of
    /// half-side [`LIKELIHOOD_CUTOFF_SIGMAS`] * sigma_xy about the detection, intersected with
    /// the cone's coverage, then cut to the cells with a positive value.
    pub fn likelihood(
        &self,
        grid: &Grid,
        cone: &Coverage,
        detection: &Detection,
    ) -> Option<Likelihood> {
        if !(detection.x.is_finite() && detection.y.is_finite() && detection.yaw.is_finite()) {
            return None;
        }
        let res = grid.resolution;
        let reach = LIKELIHOOD_CUTOFF_SIGMAS * self.sigma_xy;
        let (x0, x1) = cells_meeting(
            detection.x - reach,
            detection.x + reach,
            grid.origin_x,
            res,
            grid.nx,
        );
        let (y0, y1) = cells_meeting(
            detection.y - reach,
            detection.y + reach,
            grid.origin_y,
            res,
            grid.ny,
        );
        if x0 >= x1 || y0 >= y1 {
            return None;
        }
        let near = Window {
            x0,
            y0,
            nx: x1 - x0,
            ny: y1 - y0,
        };
        let window = near.intersection(&cone.window?)?;

        // Per-axis cell masses: P(cell edge lo <= m <= cell edge hi) over the window.
        let axis = |first: usize, n: usize, origin: f64, m: f64| -> Vec<f64> {
            (first..first + n)
                .map(|i| {
                    let lo = origin + i as f64 * res;
                    normal_mass((lo - m) / self.sigma_xy, (lo + res - m) / self.sigma_xy)
                })
                .collect()
        };
        let px = axis(window.x0, window.nx, grid.origin_x, detection.x);
        let py = axis(window.y0, window.ny, grid.origin_y, detection.y);
        let mut xy = Vec::with_capacity(window.cells());
        for (j, &qy) in py.iter().enumerate() {
            for (i, &qx) in px.iter().enumerate() {
                xy.push(qx * qy * cone.get(Cell::new(window.x0 + i, window.y0 + j)));
            }
        }
        let tight = positive_bounds(&xy, window)?;
        let xy = crop(&xy, window, tight, 1);
        let heading = self.heading_masses(grid, detection.yaw);

        let mut values = Vec::with_capacity(tight.cells() * grid.heading_bins);
        for h in heading {
            values.extend(xy.iter().map(|&q| h * q));
        }
        Some(Likelihood {
            window: tight,
            values,
        })
    }

    /// The wrapped normal's mass over each heading bin, for a detection with heading `yaw`.
    ///
    /// WN(theta_m - theta) = sum_j N(theta_m - theta + 2*pi*j), so its mass over bin k,
    /// [c_k - d/2, c_k + d/2] with d = d_theta, is sum_j P(lo_k + 2*pi*j <= Z' <= hi_k + 2*pi*j)
    /// with lo_k, hi_k the bin's ends relative to theta_m taken in (-pi - d/2, pi + d/2].
    /// Shifts j whose interval lies more than 9 sigma out contribute below 1e-19 and are left out.
    pub fn heading_masses(&self, grid: &Grid, yaw: f64) -> Vec<f64> {
        let d = grid.d_theta();
        let s = self.sigma_theta;
        let wraps = ((9.0 * s + PI + 0.5 * d) / TAU).ceil() as i64;
        (0..grid.heading_bins)
            .map(|k| {
                let centre = angle_diff(grid.bin_heading(k), yaw);
                (-wraps..=wraps)
                    .map(|j| {
                        let shift = centre + TAU * j as f64;
                        normal_mass((shift - 0.5 * d) / s, (shift + 0.5 * d) / s)
                    })
                    .sum()
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Pose2;
    use crate::sensor::tests::everywhere;
    use crate::sensor::{coverage, posterior_from_uniform};

    /// The likelihood of a state cell by brute force: the midpoint rule on 2000 points per axis
    /// of the cell for position and on 400 points of the bin for the wrapped normal (20 wraps).
    fn fine_cell_likelihood(
        grid: &Grid,
        p: &SensorParams,
        m: &Detection,
        k: usize,
        cell: Cell,
    ) -> f64 {
        let normal = |z: f64, s: f64| (-0.5 * (z / s).powi(2)).exp() / (s * TAU.sqrt());
        let axis = |lo: f64, mean: f64| {
            let n = 2000;
            let h = grid.resolution / n as f64;
            (0..n)
                .map(|i| normal(lo + (i as f64 + 0.5) * h - mean, p.sigma_xy) * h)
                .sum::<f64>()
        };
        let qx = axis(grid.origin_x + cell.ix as f64 * grid.resolution, m.x);
        let qy = axis(grid.origin_y + cell.iy as f64 * grid.resolution, m.y);
        let d = grid.d_theta();
        let n = 400;
        let qt: f64 = (0..n)
            .map(|i| {
                let theta = grid.bin_heading(k) - d / 2.0 + (i as f64 + 0.5) * d / n as f64;
                (-20..=20)
                    .map(|j| normal(m.yaw - theta + TAU * j as f64, p.sigma_theta))
                    .sum::<f64>()
                    * d
                    / n as f64
            })
            .sum();
        qx * qy * qt
    }

    #[test]
    fn likelihood_is_the_cell_integral_of_the_density() {
        let g = Grid::new(20.0, 20.0, -10.0, -10.0, 1.0, 12).unwrap();
        let p = SensorParams {
            sigma_xy: 0.7,
            sigma_theta: 0.9,
            ..everywhere()
        };
        let m = Detection {
            x: 0.3,
            y: -1.8,
            yaw: 6.1,
        };
        let cov = coverage(&g, &p.cone(Pose2::default()));
        let lik = p.likelihood(&g, &cov, &m).unwrap();
        let w = lik.window;
        for (k, ix, iy) in [(0, 10, 8), (11, 10, 8), (5, 10, 8), (0, 12, 9), (1, 7, 5)] {
            let got = lik.values[k * w.cells() + w.offset(Cell::new(ix, iy))];
            let want = fine_cell_likelihood(&g, &p, &m, k, Cell::new(ix, iy));
            assert!(
                ((got - want) / want).abs() < 1e-5,
                "cell ({k}, {ix}, {iy}): {got:e} vs {want:e}"
            );
        }
        // The window is the cells meeting [m - 6 sigma, m + 6 sigma] = [-3.9, 4.5] x [-6, 2.4].
        assert_eq!((w.x0, w.x1(), w.y0, w.y1()), (6, 15, 4, 13));
        // Nothing is lost but the tails beyond 6 sigma: the values sum to 1 - 4e-9 or so.
        let total: f64 = lik.values.iter().sum();
        assert!((total - 1.0).abs() < 1e-8, "{total}");
    }

    #[test]
    fn heading_masses_sum_to_one_for_any_spread() {
        let g = Grid::paper();
        for sigma_theta in [0.01, 0.2, 3.0, 50.0] {
            let p = SensorParams {
                sigma_theta,
                ..SensorParams::default()
            };
            for yaw in [0.0, 0.05, PI, -3.1, 100.0] {
                let h = p.heading_masses(&g, yaw);
                let total: f64 = h.iter().sum();
                assert!((total - 1.0).abs() < 1e-14, "{sigma_theta} {yaw}: {total}");
                let best = (0..h.len()).max_by(|&a, &b| h[a].total_cmp(&h[b])).unwrap();
                if sigma_theta < 1.0 {
                    assert_eq!(best, g.bin_of(yaw));
                }
            }
        }
        // A very wide wrapped normal is uniform.
        let wide = SensorParams {
            sigma_theta: 50.0,
            ..SensorParams::default()
        };
        for h in wide.heading_masses(&g, 1.0) {
            assert!((h - 1.0 / 36.0).abs() < 1e-12);
        }
    }

    /// Total variation between the (x, y) marginal of the cell-integrated likelihood and centre
    /// sampling of the same Gaussian, normalised.
    fn centre_sampling_tv(x: f64, y: f64) -> f64 {
        let g = Grid::paper();
        let p = everywhere();
        let cov = coverage(&g, &p.cone(Pose2::default()));
        let m = Detection { x, y, yaw: 0.0 };
        let lik = p.likelihood(&g, &cov, &m).unwrap();
        let b = posterior_from_uniform(&g, &lik, 0.0);
        let integrated = b.field_marginal(&g);
        let mut sampled = vec![0.0; g.cells_xy()];
        for iy in 0..g.ny {
            for ix in 0..g.nx {
                let (cx, cy) = g.cell_centre(Cell::new(ix, iy));
                let z2 = ((cx - x).powi(2) + (cy - y).powi(2)) / p.sigma_xy.powi(2);
                sampled[iy * g.nx + ix] = (-0.5 * z2).exp();
            }
        }
        let s: f64 = sampled.iter().sum();
        0.5 * integrated
            .iter()
            .zip(&sampled)
            .map(|(a, b)| (a - b / s).abs())
            .sum::<f64>()
    }

    #[test]
    fn centre_sampling_is_far_from_the_cell_integral() {
        // Independent numpy computation (Phi differences per axis vs exp(-z^2/2) at centres,
        // sigma 0.5 on 1 m cells): 0.05344 with the detection on a cell corner, 0.15263 at a
        // cell centre, 0.110 averaged over the offset in the cell.
        let corner = centre_sampling_tv(0.0, 0.0);
        let centre = centre_sampling_tv(0.5, 0.5);
        assert!((corner - 0.05344).abs() < 2e-4, "{corner}");
        assert!((centre - 0.15263).abs() < 2e-4, "{centre}");
    }

    #[test]
    fn likelihood_is_masked_by_the_cone() {
        let g = Grid::paper();
        let p = SensorParams {
            sigma_xy: 1.0,
            ..SensorParams::default()
        };
        // The cone looks along +x from (-20, 0); the detection sits on its upper edge.
        let cone = p.cone(Pose2::new(-20.0, 0.0, 0.0));
        let cov = coverage(&g, &cone);
        let (s, c) = (PI / 6.0).sin_cos();
        let m = Detection {
            x: -20.0 + 6.0 * c,
            y: 6.0 * s,
            yaw: 0.3,
        };
        let lik = p.likelihood(&g, &cov, &m).unwrap();
        let unmasked = SensorParams {
            sigma_xy: 1.0,
            ..everywhere()
        }
        .likelihood(&g, &coverage(&g, &everywhere().cone(Pose2::default())), &m)
        .unwrap();
        let (w, u) = (lik.window, unmasked.window);
        let (mut inside, mut outside, mut cut) = (0, 0, 0);
        for k in [0, 2, 35] {
            for iy in u.y0..u.y1() {
                for ix in u.x0..u.x1() {
                    let full = unmasked.values[k * u.cells() + u.offset(Cell::new(ix, iy))];
                    let got = if w.contains(Cell::new(ix, iy)) {
                        lik.values[k * w.cells() + w.offset(Cell::new(ix, iy))]
                    } else {
                        0.0
                    };
                    let f = cov.get(Cell::new(ix, iy));
                    assert!(
                        (got - full * f).abs() <= 1e-15 * full,
                        "cell ({k}, {ix}, {iy})"
                    );
                    match f {
                        0.0 => outside += 1,
                        1.0 => inside += 1,
                        _ => cut += 1,
                    }
                }
            }
        }
        assert!(
            inside > 0 && outside > 0 && cut > 0,
            "{inside} {outside} {cut}"
        );
        // A detection beyond the cone (by more than the cutoff) has no likelihood.
        let far = Detection {
            x: -20.0 - 8.0,
            y: 0.0,
            yaw: 0.0,
        };
        assert_eq!(p.likelihood(&g, &cov, &far), None);
        let nan = Detection { x: f64::NAN, ..far };
        assert_eq!(p.likelihood(&g, &cov, &nan), None);
    }

    /// The cells of `likelihood` with a positive value, each with its value and the coverage.
    fn positive_cells(likelihood: &Likelihood, cov: &Coverage) -> Vec<(f64, f64)> {
        let w = likelihood.window;
        let layers = likelihood.values.chunks_exact(w.cells());
        layers
            .flat_map(|layer| {
                (w.y0..w.y1()).flat_map(move |iy| (w.x0..w.x1()).map(move |ix| (layer, ix, iy)))
            })
            .map(|(layer, ix, iy)| {
                let cell = Cell::new(ix, iy);
                (layer[w.offset(cell)], cov.get(cell))
            })
            .filter(|&(v, _)| v > 0.0)
            .collect()
    }

    /// docs/MODEL.md "Detections near the cone's edge": a detection outside the cone but within
    /// the 6-sigma cut of a covered cell is accepted, with its likelihood confined to the cells
    /// the cone covers; one farther out has none (the estimator rejects it as outside the cone).
    #[test]
    fn a_detection_outside_the_cone_within_6_sigma_is_cut_to_the_cone_and_one_farther_refused() {
        let g = Grid::paper();
        // sigma_xy 0.5 m: the cut reaches 3 m. The cone looks along +x from (-20, 0), range
        // 10 m, half-angle 30 degrees.
        let p = SensorParams::default();
        let cone = p.cone(Pose2::new(-20.0, 0.0, 0.0));
        let cov = coverage(&g, &cone);
        let free = coverage(&g, &everywhere().cone(Pose2::default()));
        // Off the upper radial edge, 6 m from the apex along it, by `d` along its outer normal.
        let (s, c) = (PI / 6.0).sin_cos();
        let off_edge = |d: f64| Detection {
            x: -20.0 + 6.0 * c - d * s,
            y: 6.0 * s + d * c,
            yaw: 0.2,
        };
        // Beyond the arc's tip along the axis by `d`.
        let beyond_arc = |d: f64| Detection {
            x: -10.0 + d,
            y: 0.0,
            yaw: 0.2,
        };
        for (m, sigmas) in [
            (off_edge(0.5), 1.0),
            (off_edge(1.0), 2.0),
            (beyond_arc(1.0), 2.0),
            (beyond_arc(2.5), 5.0),
        ] {
            assert!(!cone.contains(m.x, m.y), "{sigmas} sigma out is outside");
            let lik = p
                .likelihood(&g, &cov, &m)
                .unwrap_or_else(|| panic!("{sigmas} sigma outside the cone is accepted"));
            let cells = positive_cells(&lik, &cov);
            assert!(!cells.is_empty());
            assert!(
                cells.iter().all(|&(_, f)| f > 0.0),
                "{sigmas} sigma out: the likelihood is confined to covered cells"
            );
            // Uncut, the same detection weighs cells the cone does not cover: the cut did work.
            let uncut = p.likelihood(&g, &free, &m).unwrap();
            assert!(positive_cells(&uncut, &cov).iter().any(|&(_, f)| f == 0.0));
            // Eq. 4's posterior holds mass only where the cone could have seen the obstacle.
            let b = posterior_from_uniform(&g, &lik, 0.0);
            let seen: f64 = b
                .field_marginal(&g)
                .iter()
                .enumerate()
                .filter(|&(i, _)| cov.get(Cell::new(i % g.nx, i / g.nx)) > 0.0)
                .map(|(_, q)| q)
                .sum();
            assert!((seen - 1.0).abs() < 1e-12, "{sigmas} sigma out: {seen}");
        }
        // Farther than the cut from every covered cell: no likelihood.
        for (m, sigmas) in [(off_edge(5.0), 10.0), (beyond_arc(4.5), 9.0)] {
            assert!(p.likelihood(&g, &free, &m).is_some(), "inside the field");
            assert_eq!(
                p.likelihood(&g, &cov, &m),
                None,
                "{sigmas} sigma out is refused"
            );
        }
    }
}

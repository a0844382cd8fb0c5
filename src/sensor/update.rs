//! Updates of a belief by a scan: eq. 1 for the obstacle a detection is associated with, eq. 4
//! for a new one, and negative information for every obstacle the scan did not see
//! (docs/MODEL.md "The measurement update (eq. 1) and eq. 4", "Negative information").

use super::{Coverage, Likelihood};
use crate::belief::Belief;
use crate::error::EstimateError;
use crate::grid::{Cell, Grid, Window};
use crate::sum::LaneSum;

/// Eq. 4: the posterior of an obstacle whose prior is uniform, i.e. the normalised likelihood.
///
/// Panics if the likelihood is zero everywhere, which
/// [`SensorParams::likelihood`](crate::sensor::SensorParams::likelihood) never returns.
pub fn posterior_from_uniform(grid: &Grid, likelihood: &Likelihood, time: f64) -> Belief {
    Belief::from_mass(
        likelihood.window,
        grid.heading_bins,
        likelihood.values.clone(),
        time,
    )
    .expect("a likelihood has positive mass")
}

/// The layer size and heading count of a likelihood, checked against a belief.
fn heading_layers(belief: &Belief, likelihood: &Likelihood) -> usize {
    let bins = belief.heading_bins();
    assert_eq!(
        likelihood.values.len(),
        likelihood.window.cells() * bins,
        "likelihood does not fit its window and the belief's heading bins"
    );
    bins
}

/// Eq. 1: b <- b * f(m|x) / sum(b * f(m|x)). Refuses, leaving `belief` untouched, when the
/// belief and the likelihood do not overlap.
///
/// The product is zero outside the likelihood's window, so the result's window is the overlap
/// of the belief's and the likelihood's. Also refused (`NoMass`, belief untouched) when the
/// product is zero on the overlap, e.g. a belief whose mass all lies in cells the likelihood
/// weighs zero.
///
/// `likelihood` is at the field's level. A coarse belief is refined first over the
/// likelihood's window ([`Belief::refined`]), where alone the product can leave mass, and the
/// result is a fine belief: exact for the piecewise-constant prior the coarse belief stands for.
pub fn measurement_update(
    belief: &mut Belief,
    likelihood: &Likelihood,
) -> Result<(), EstimateError> {
    if !belief.level().is_fine() {
        let mut fine = belief.refined(likelihood.window)?;
        measurement_update(&mut fine, likelihood)?;
        *belief = fine;
        return Ok(());
    }
    let bins = heading_layers(belief, likelihood);
    let (bw, lw) = (belief.window(), likelihood.window);
    let overlap = bw
        .intersection(&lw)
        .ok_or(EstimateError::NoMass { total: 0.0 })?;
    let mut product = Vec::with_capacity(overlap.cells() * bins);
    for k in 0..bins {
        let b = &belief.mass()[k * bw.cells()..(k + 1) * bw.cells()];
        let l = &likelihood.values[k * lw.cells()..(k + 1) * lw.cells()];
        for iy in overlap.y0..overlap.y1() {
            let (bs, ls) = (
                bw.offset(Cell::new(overlap.x0, iy)),
                lw.offset(Cell::new(overlap.x0, iy)),
            );
            product.extend(
                b[bs..bs + overlap.nx]
                    .iter()
                    .zip(&l[ls..ls + overlap.nx])
                    .map(|(b, l)| b * l),
            );
        }
    }
    // from_mass normalises and refuses a zero or non-finite total; the belief is replaced only
    // on success.
    *belief = Belief::from_mass(overlap, bins, product, belief.time)?;
    Ok(())
}

/// Negative information: b <- b * (1 - P_d * coverage), renormalised, for an obstacle the scan
/// did not see. `coverage` is at the belief's level ([`Coverage::coarsened`] for a coarse one).
///
/// Cells outside the coverage window keep their mass (factor 1). Untouched (`Ok`) when the
/// belief and the cone do not overlap. Refused (`NoMass`, belief untouched) when nothing would
/// be left, i.e. P_d = 1 and all the mass lies in cells wholly inside the cone: the obstacle is
/// in D, so it is somewhere, and a scan that rules out every cell its belief allows says that
/// the premises (a sensor that never misses, the prior's support) are wrong, not where the
/// obstacle is. There is no posterior to take; the belief is kept as it was and the caller
/// counts the refusal.
///
/// One pass over the window does the update and the renormalisation. With T the belief's total
/// before (1, up to the rounding a prediction leaves) and r = sum over the cone of
/// b * P_d * coverage the mass the scan rules out, the new total is T - r, so every cell is
/// multiplied by its factor and by s = 1 / (1 - r) while the products are summed (compensated)
/// to T' = T - r exactly. If T' s is then further than [`RENORMALISE_TOLERANCE`] from 1 (the
/// belief was not quite normalised, or r was near 1) a second pass scales by 1 / (T' s). So the
/// result sums to 1 within the tolerance and a rounding per cell, and every cell is within the
/// tolerance of b * factor / T'. Nothing is allocated.
pub fn negative_update(
    belief: &mut Belief,
    coverage: &Coverage,
    detection_probability: f64,
) -> Result<(), EstimateError> {
    let Some(seen) = Seen::new(belief, coverage) else {
        return Ok(());
    };
    let p_d = detection_probability;
    let removed = ruled_out(belief.mass(), &seen, p_d)?;
    // The scale the new total calls for if the belief was normalised; when r leaves almost
    // nothing, the guess is poor and the exact total is taken first instead (two passes).
    let guess = 1.0 - removed;
    let scale = if guess > 1e-3 { 1.0 / guess } else { 1.0 };
    let mass = belief.mass_mut();
    // T' s: what the cells now sum to (up to one rounding each).
    let reached = scale_and_sum(mass, &seen, p_d, scale) * scale;
    if !(reached.is_finite() && reached > 0.0) {
        return Err(EstimateError::NoMass { total: reached });
    }
    if (reached - 1.0).abs() > RENORMALISE_TOLERANCE {
        let correction = 1.0 / reached;
        mass.iter_mut().for_each(|m| *m *= correction);
    }
    Ok(())
}

/// Where a belief's window meets the cone's coverage: the runs of mass a scan looked at.
struct Seen<'a> {
    /// The belief's window.
    window: Window,
    /// The belief's window and the coverage's, intersected.
    overlap: Window,
    coverage: &'a Coverage,
    /// The coverage's window.
    coverage_window: Window,
    bins: usize,
}

impl<'a> Seen<'a> {
    /// `None` when the belief and the cone do not overlap.
    fn new(belief: &Belief, coverage: &'a Coverage) -> Option<Self> {
        let window = belief.window();
        let coverage_window = coverage.window?;
        Some(Self {
            window,
            overlap: window.intersection(&coverage_window)?,
            coverage,
            coverage_window,
            bins: belief.heading_bins(),
        })
    }

    /// The coverage row of grid row `iy` over the overlap's columns.
    fn cover_row(&self, iy: usize) -> &'a [f64] {
        let at = self.coverage_window.offset(Cell::new(self.overlap.x0, iy));
        &self.coverage.fraction[at..at + self.overlap.nx]
    }

    /// The overlap's rows in every layer, in the order of the mass: (start in the mass, grid
    /// row). Each is a run of `overlap.nx` cells.
    fn rows(&self) -> impl Iterator<Item = (usize, usize)> {
        let (window, overlap, cells) = (self.window, self.overlap, self.window.cells());
        (0..self.bins).flat_map(move |k| {
            (overlap.y0..overlap.y1())
                .map(move |iy| (k * cells + window.offset(Cell::new(overlap.x0, iy)), iy))
        })
    }
}

/// r, the mass the scan rules out, decided before anything is touched; `NoMass` when nothing
/// would be left. What the overlap keeps is a sum of non-negative terms (no cancellation); only
/// if it is nothing is the window searched for mass outside the overlap (in that rare case
/// alone).
fn ruled_out(mass: &[f64], seen: &Seen, p_d: f64) -> Result<f64, EstimateError> {
    let nx = seen.overlap.nx;
    let (mut kept, mut removed) = (0.0, 0.0);
    for (at, iy) in seen.rows() {
        for (&m, &f) in mass[at..at + nx].iter().zip(seen.cover_row(iy)) {
            kept += m * (1.0 - p_d * f);
            removed += m * (p_d * f);
        }
    }
    if kept.is_nan() {
        return Err(EstimateError::NoMass { total: kept });
    }
    if kept <= 0.0 {
        let (bw, overlap, cells) = (seen.window, seen.overlap, seen.window.cells());
        let outside = (0..seen.bins).any(|k| {
            (bw.y0..bw.y1()).any(|iy| {
                (bw.x0..bw.x1()).any(|ix| {
                    !overlap.contains(Cell::new(ix, iy))
                        && mass[k * cells + bw.offset(Cell::new(ix, iy))] > 0.0
                })
            })
        });
        if !outside {
            return Err(EstimateError::NoMass { total: 0.0 });
        }
    }
    Ok(removed)
}

/// Multiplies every cell of `mass` by its factor 1 - P_d * coverage (1 off the overlap) and by
/// `scale`, and returns the compensated sum of the products before `scale`: T'. The mass is one
/// array: the overlap's rows in every layer are the covered runs, and the cells between two of
/// them (across rows and layers) one plain run.
fn scale_and_sum(mass: &mut [f64], seen: &Seen, p_d: f64, scale: f64) -> f64 {
    let nx = seen.overlap.nx;
    let mut total = LaneSum::default();
    let mut done = 0;
    for (at, iy) in seen.rows() {
        total.scale(&mut mass[done..at], scale);
        let covered = &mut mass[at..at + nx];
        scale_covered(&mut total, covered, seen.cover_row(iy), p_d, scale);
        done = at + nx;
    }
    total.scale(&mut mass[done..], scale);
    total.total()
}

/// How far from 1 (relative) the one-pass renormalisation of [`negative_update`] may leave a
/// belief's total before a second pass corrects it: 4 units in the last place of 1.0, the
/// rounding that a prediction step or a plain normalisation leaves anyway.
pub const RENORMALISE_TOLERANCE: f64 = 4.0 * f64::EPSILON;

/// Multiplies each value by its factor 1 - P_d * coverage, adds the product to `total`, and
/// scales it.
fn scale_covered(total: &mut LaneSum, values: &mut [f64], cover: &[f64], p_d: f64, scale: f64) {
    assert_eq!(values.len(), cover.len());
    total.scale_with(values, scale, |j| 1.0 - p_d * cover[j]);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Pose2;
    use crate::sensor::tests::{blob, everywhere};
    use crate::sensor::{coverage, Detection, SensorParams};
    use crate::sum::compensated_sum;

    #[test]
    fn posterior_from_uniform_is_the_normalised_likelihood() {
        let g = Grid::paper();
        let b = blob(&g, 3.2, -4.1, 0.5);
        assert!((b.total() - 1.0).abs() < 1e-12);
        assert_eq!(b.time, 2.5);
        let ((mx, my), _) = b.position_moments(&g);
        assert!(
            (mx - 3.2).abs() < 0.02 && (my + 4.1).abs() < 0.02,
            "{mx} {my}"
        );
    }

    #[test]
    fn measurement_update_is_the_normalised_product_on_the_overlap() {
        let g = Grid::paper();
        let prior = blob(&g, 0.0, 0.0, 2.0);
        let p = everywhere();
        let cov = coverage(&g, &p.cone(Pose2::default()));
        let m = Detection {
            x: 2.0,
            y: 1.0,
            yaw: 0.5,
        };
        let lik = p.likelihood(&g, &cov, &m).unwrap();
        let mut post = prior.clone();
        measurement_update(&mut post, &lik).unwrap();
        let overlap = prior.window().intersection(&lik.window).unwrap();
        assert_eq!(post.window(), overlap);
        // Brute force over the field: b * L / sum(b * L).
        let lw = lik.window;
        let mut want = Vec::new();
        for k in 0..g.heading_bins {
            for iy in 0..g.ny {
                for ix in 0..g.nx {
                    let l = if lw.contains(Cell::new(ix, iy)) {
                        lik.values[k * lw.cells() + lw.offset(Cell::new(ix, iy))]
                    } else {
                        0.0
                    };
                    want.push((k, iy, ix, prior.get(k, Cell::new(ix, iy)) * l));
                }
            }
        }
        let z: f64 = want.iter().map(|w| w.3).sum();
        for (k, iy, ix, v) in want {
            assert!((post.get(k, Cell::new(ix, iy)) - v / z).abs() < 1e-15);
        }
        assert!((post.total() - 1.0).abs() < 1e-12);
        assert_eq!(post.time, prior.time);
    }

    #[test]
    fn measurement_update_refuses_a_disjoint_likelihood() {
        let g = Grid::paper();
        let prior = blob(&g, -20.0, 0.0, 0.5);
        let p = everywhere();
        let cov = coverage(&g, &p.cone(Pose2::default()));
        let lik = p
            .likelihood(
                &g,
                &cov,
                &Detection {
                    x: 20.0,
                    y: 0.0,
                    yaw: 0.0,
                },
            )
            .unwrap();
        let mut b = prior.clone();
        assert!(matches!(
            measurement_update(&mut b, &lik),
            Err(EstimateError::NoMass { .. })
        ));
        assert_eq!(b, prior);
        // Overlapping windows but the product zero everywhere: refused too.
        let zero = Likelihood {
            window: prior.window(),
            values: vec![0.0; prior.mass().len()],
        };
        assert!(measurement_update(&mut b, &zero).is_err());
        assert_eq!(b, prior);
    }

    #[test]
    fn repeated_empty_scans_shrink_the_mass_in_the_cone() {
        let g = Grid::paper();
        let p = SensorParams {
            detection_probability: 0.7,
            ..SensorParams::default()
        };
        let cov = coverage(&g, &p.cone(Pose2::new(-10.0, 0.0, 0.0)));
        // Mass m on cells (-5..-2, -1..1) wholly inside the cone (checked), 1 - m on cells
        // (-5..-2, 12..14) wholly outside it.
        let m = 0.6;
        let window = Window {
            x0: 25,
            y0: 19,
            nx: 3,
            ny: 15,
        };
        let inside_rows = 19..21;
        let outside_rows = 32..34;
        let mut mass = vec![0.0; window.cells() * g.heading_bins];
        for k in 0..g.heading_bins {
            for iy in window.y0..window.y1() {
                for ix in window.x0..window.x1() {
                    let at = k * window.cells() + window.offset(Cell::new(ix, iy));
                    if inside_rows.contains(&iy) {
                        assert_eq!(cov.get(Cell::new(ix, iy)), 1.0);
                        mass[at] = m / (6.0 * 36.0);
                    } else if outside_rows.contains(&iy) {
                        assert_eq!(cov.get(Cell::new(ix, iy)), 0.0);
                        mass[at] = (1.0 - m) / (6.0 * 36.0);
                    }
                }
            }
        }
        let mut b = Belief::from_mass(window, g.heading_bins, mass, 0.0).unwrap();
        let mass_in = |b: &Belief| -> f64 {
            (0..g.heading_bins)
                .flat_map(|k| inside_rows.clone().map(move |iy| (k, iy)))
                .flat_map(|(k, iy)| (25..28).map(move |ix| (k, iy, ix)))
                .map(|(k, iy, ix)| b.get(k, Cell::new(ix, iy)))
                .sum()
        };
        for n in 1..=10 {
            negative_update(&mut b, &cov, p.detection_probability).unwrap();
            // By hand: each scan multiplies the inside mass by (1 - P_d) and renormalises, so
            // after n scans m_n = m (1 - P_d)^n / (m (1 - P_d)^n + 1 - m).
            let shrunk = m * 0.3_f64.powi(n);
            let want = shrunk / (shrunk + 1.0 - m);
            assert!((mass_in(&b) - want).abs() < 1e-14, "scan {n}");
            assert!((b.total() - 1.0).abs() < 1e-12);
        }
    }

    /// b * (1 - P_d * coverage) / sum, by brute force over the field, cell by cell.
    fn negative_by_hand(g: &Grid, b: &Belief, cov: &Coverage, p_d: f64) -> Vec<f64> {
        let mut out = Vec::new();
        for k in 0..g.heading_bins {
            for iy in 0..g.ny {
                for ix in 0..g.nx {
                    out.push(
                        b.get(k, Cell::new(ix, iy)) * (1.0 - p_d * cov.get(Cell::new(ix, iy))),
                    );
                }
            }
        }
        // Compensated: a plain sum of 86400 terms is off by 1e-14 itself.
        let total = compensated_sum(&out);
        out.iter_mut().for_each(|m| *m /= total);
        out
    }

    fn field_mass(g: &Grid, b: &Belief) -> Vec<f64> {
        (0..g.heading_bins)
            .flat_map(|k| (0..g.ny).flat_map(move |iy| (0..g.nx).map(move |ix| (k, iy, ix))))
            .map(|(k, iy, ix)| b.get(k, Cell::new(ix, iy)))
            .collect()
    }

    #[test]
    fn negative_update_renormalises_unnormalised_and_nearly_emptied_beliefs() {
        let g = Grid::paper();
        let p = SensorParams::default();
        let cov = coverage(&g, &p.cone(Pose2::new(-10.0, 0.0, 0.0)));
        // A belief that sums to 1.3, not 1: the one-pass guess is off and the second pass
        // must bring it to the normalised product.
        let mut b = blob(&g, -4.0, 1.0, 2.0);
        b.mass_mut().iter_mut().for_each(|m| *m *= 1.3);
        let want = negative_by_hand(&g, &b, &cov, 0.9);
        negative_update(&mut b, &cov, 0.9).unwrap();
        for (got, want) in field_mass(&g, &b).iter().zip(&want) {
            assert!((got - want).abs() <= 1e-14 * want, "{got:e} vs {want:e}");
        }
        assert!((b.total() - 1.0).abs() < 2e-15, "{}", b.total());
        // P_d = 1 with all but 5e-4 of the mass in cells wholly inside the cone: r is near 1,
        // and what is left outside is all the mass after.
        let w = Window {
            x0: 25,
            y0: 19,
            nx: 1,
            ny: 15,
        };
        let mut mass = vec![0.0; w.cells() * 36];
        for k in 0..36 {
            mass[k * w.cells()] = 0.9995 / 36.0; // row 19, inside
            mass[k * w.cells() + 14] = 0.0005 / 36.0; // row 33, outside
        }
        assert_eq!(
            (cov.get(Cell::new(25, 19)), cov.get(Cell::new(25, 33))),
            (1.0, 0.0)
        );
        let mut b = Belief::from_mass(w, 36, mass, 0.0).unwrap();
        let want = negative_by_hand(&g, &b, &cov, 1.0);
        negative_update(&mut b, &cov, 1.0).unwrap();
        for (got, want) in field_mass(&g, &b).iter().zip(&want) {
            assert!((got - want).abs() <= 1e-14 * want, "{got:e} vs {want:e}");
        }
        let outside: f64 = (0..36).map(|k| b.get(k, Cell::new(25, 33))).sum();
        assert!((outside - 1.0).abs() < 1e-15, "{outside}");
    }

    #[test]
    fn negative_update_leaves_unseen_and_refuses_emptied_beliefs() {
        let g = Grid::paper();
        let p = SensorParams::default();
        let cov = coverage(&g, &p.cone(Pose2::new(-10.0, 0.0, 0.0)));
        let far = blob(&g, 20.0, 10.0, 0.5);
        let mut b = far.clone();
        negative_update(&mut b, &cov, 0.9).unwrap();
        assert_eq!(b, far);
        // P_d = 1 and all the mass in cells wholly inside: nothing would be left.
        let w = Window {
            x0: 25,
            y0: 19,
            nx: 2,
            ny: 2,
        };
        let inside = Belief::from_mass(w, 36, vec![1.0; w.cells() * 36], 0.0).unwrap();
        let mut b = inside.clone();
        assert!(matches!(
            negative_update(&mut b, &cov, 1.0),
            Err(EstimateError::NoMass { .. })
        ));
        assert_eq!(b.mass(), inside.mass());
        // P_d = 1 with some mass outside the cone: the inside is emptied, the outside keeps all.
        let w = Window {
            x0: 25,
            y0: 19,
            nx: 1,
            ny: 15,
        };
        let mut b = Belief::from_mass(w, 36, vec![1.0; w.cells() * 36], 0.0).unwrap();
        negative_update(&mut b, &cov, 1.0).unwrap();
        let inside: f64 = (0..36)
            .map(|k| b.get(k, Cell::new(25, 19)) + b.get(k, Cell::new(25, 20)))
            .sum();
        assert_eq!(inside, 0.0);
        assert_eq!(cov.get(Cell::new(25, 33)), 0.0);
        assert!((b.total() - 1.0).abs() < 1e-12);
    }
}

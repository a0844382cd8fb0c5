//! h(theta | x, y) of [`RoboFlagModel`](super::RoboFlagModel): the distribution of the direction
//! from a point of a cell to a point uniform over R, per heading bin (docs/MODEL.md, "The
//! RoboFlag model").
//!
//! Per point it is exact: the mass of bin k is the area of R inside the bin's wedge, over |R|,
//! from the area a ray sweeps while it turns ([`swept_areas`]). Per cell it is the mean over a
//! g x g grid of points (g = 8 within three cells of a wall, where h changes fastest, else 2).
//! [`HeadingTable`] holds it for every cell of the field, built from one quarter by the field's
//! two mirror symmetries.

use std::f64::consts::{PI, TAU};

use crate::grid::{Cell, Grid};

/// h(theta | x, y) of [`RoboFlagModel`](super::RoboFlagModel) for `cell`: entry k is the
/// probability that the direction from a point of the cell to a point uniform over R falls in
/// heading bin k, averaged over the cell. Exact per point (the area of R inside the bin's wedge,
/// over |R|), averaged over a g x g midpoint grid of the cell (g = 8 within three cells of a
/// wall, where h changes fastest, else 2).
pub fn heading_distribution(grid: &Grid, cell: Cell) -> Vec<f64> {
    let edges = BinEdges::new(grid);
    let mut out = vec![0.0; grid.heading_bins];
    let g = subdivisions(grid, cell);
    cell_heading_distribution(grid, &edges, cell, g, &mut out);
    out
}

/// h(k | cell) for every cell of the field, `[k][iy][ix]`.
#[derive(Debug, Clone)]
pub(super) struct HeadingTable {
    nx: usize,
    ny: usize,
    values: Vec<f64>,
}

impl HeadingTable {
    /// The table of `grid`. The field is symmetric about its two midlines: mirroring y maps bin
    /// k to bin -k, mirroring x (with an even bin count, so that pi is a bin centre) maps it to
    /// bin K/2 - k; only one quarter is computed.
    pub(super) fn new(grid: &Grid) -> Self {
        let (nx, ny, bins) = (grid.nx, grid.ny, grid.heading_bins);
        let edges = BinEdges::new(grid);
        let mut values = vec![0.0; grid.cells()];
        let mut h = vec![0.0; bins];
        let mirror_x = bins % 2 == 0;
        let x_end = if mirror_x { nx.div_ceil(2) } else { nx };
        for iy in 0..ny.div_ceil(2) {
            for ix in 0..x_end {
                let cell = Cell::new(ix, iy);
                cell_heading_distribution(grid, &edges, cell, subdivisions(grid, cell), &mut h);
                let mut put = |jx: usize, jy: usize, map: &dyn Fn(usize) -> usize| {
                    for (k, p) in h.iter().enumerate() {
                        values[(map(k) * ny + jy) * nx + jx] = *p;
                    }
                };
                let (mx, my) = (nx - 1 - ix, ny - 1 - iy);
                put(ix, iy, &|k| k);
                put(ix, my, &|k| (bins - k) % bins);
                if mirror_x {
                    put(mx, iy, &|k| (bins / 2 + bins - k) % bins);
                    put(mx, my, &|k| (bins / 2 + k) % bins);
                }
            }
        }
        Self { nx, ny, values }
    }

    /// h(k | cell).
    pub(super) fn get(&self, k: usize, cell: Cell) -> f64 {
        self.values[(k * self.ny + cell.iy) * self.nx + cell.ix]
    }

    /// h(k | cell) over the whole field, `[iy][ix]` (rows of [`HeadingTable::stride`] cells).
    pub(super) fn layer(&self, k: usize) -> &[f64] {
        let cells = self.nx * self.ny;
        &self.values[k * cells..(k + 1) * cells]
    }

    /// Cells per row of a layer.
    pub(super) fn stride(&self) -> usize {
        self.nx
    }
}

/// Points per side averaged over in `cell`: 8 within three cells of a wall, where h changes
/// fastest, else 2 (the unit tests bound the error of either against 32).
fn subdivisions(grid: &Grid, cell: Cell) -> usize {
    let Cell { ix, iy } = cell;
    let from_wall = ix.min(iy).min(grid.nx - 1 - ix).min(grid.ny - 1 - iy);
    if from_wall < 3 {
        8
    } else {
        2
    }
}

/// The upper edge of every heading bin, (k + 1/2) d_theta, with its tangent and cotangent.
#[derive(Debug, Clone)]
struct BinEdges {
    angle: Vec<f64>,
    tan: Vec<f64>,
    cot: Vec<f64>,
}

impl BinEdges {
    fn new(grid: &Grid) -> Self {
        let angle: Vec<f64> = (0..grid.heading_bins)
            .map(|k| (k as f64 + 0.5) * grid.d_theta())
            .collect();
        Self::from_angles(&angle)
    }

    fn from_angles(angles: &[f64]) -> Self {
        Self {
            angle: angles.to_vec(),
            tan: angles.iter().map(|a| a.tan()).collect(),
            cot: angles.iter().map(|a| 1.0 / a.tan()).collect(),
        }
    }
}

/// The g x g midpoint average over `cell` of the exact per-point bin probabilities, into `out`.
fn cell_heading_distribution(grid: &Grid, edges: &BinEdges, cell: Cell, g: usize, out: &mut [f64]) {
    let (length, width) = (grid.length(), grid.width());
    let res = grid.resolution;
    let bins = grid.heading_bins;
    let mut swept = vec![0.0; bins];
    out.iter_mut().for_each(|o| *o = 0.0);
    for sy in 0..g {
        for sx in 0..g {
            let px = (cell.ix as f64 + (sx as f64 + 0.5) / g as f64) * res;
            let py = (cell.iy as f64 + (sy as f64 + 0.5) / g as f64) * res;
            swept_areas(px, py, length, width, edges, &mut swept);
            // Bin k covers [(k - 1/2) d_theta, (k + 1/2) d_theta): bin 0 wraps through angle
            // 0, so its lower edge is the last upper edge one turn back.
            let mut lower = swept[bins - 1] - length * width;
            for (o, &upper) in out.iter_mut().zip(&swept) {
                *o += upper - lower;
                lower = upper;
            }
        }
    }
    let total: f64 = out.iter().sum();
    out.iter_mut().for_each(|o| *o /= total);
}

/// The area of the field [0, length] x [0, width] swept by a ray from the inside point
/// (px, py) turning counter-clockwise from angle 0 to each bin edge, into `out`.
///
/// With r, t, l, b the distances to the right, top, left and bottom walls, the ray meets the
/// right wall up to the corner angle a1 = atan2(t, r), the top one up to a2 = pi - atan2(t, l),
/// the left one up to a3 = pi + atan2(b, l), the bottom one up to a4 = 2 pi - atan2(b, r), and
/// the right one again. Between angles a and phi in front of a wall at distance d with normal
/// angle n it sweeps the triangle int_a^phi d^2 / (2 cos^2(u - n)) du
/// = d^2/2 (tan(phi - n) - tan(a - n)); the corner angles' tangents are ratios of the
/// distances, so only the edges' own tan and cot are needed:
///   [0, a1):  r^2/2 tan(phi)                      (r t / 2 at a1)
///   [a1, a2): r t/2 + t (r - t cot(phi)) / 2      (+ t (r + l) / 2 at a2)
///   [a2, a3): ... + l (l tan(phi) + t) / 2        (+ l (t + b) / 2 at a3)
///   [a3, a4): ... + b (l - b cot(phi)) / 2        (+ b (l + r) / 2 at a4)
///   [a4, 2pi): ... + r (r tan(phi) + b) / 2       (+ r b / 2: (r + l)(t + b) in all).
fn swept_areas(px: f64, py: f64, length: f64, width: f64, edges: &BinEdges, out: &mut [f64]) {
    let (r, t, l, b) = (length - px, width - py, px, py);
    let corner = [
        t.atan2(r),
        PI - t.atan2(l),
        PI + b.atan2(l),
        TAU - b.atan2(r),
    ];
    let c1 = 0.5 * r * t;
    let c2 = c1 + 0.5 * t * (r + l);
    let c3 = c2 + 0.5 * l * (t + b);
    let c4 = c3 + 0.5 * b * (l + r);
    let mut piece = 0;
    for (j, o) in out.iter_mut().enumerate() {
        let phi = edges.angle[j];
        while piece < 4 && phi >= corner[piece] {
            piece += 1;
        }
        let (tan, cot) = (edges.tan[j], edges.cot[j]);
        *o = match piece {
            0 => 0.5 * r * r * tan,
            1 => c1 + 0.5 * t * (r - t * cot),
            2 => c2 + 0.5 * l * (l * tan + t),
            3 => c3 + 0.5 * b * (l - b * cot),
            _ => c4 + 0.5 * r * (r * tan + b),
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn swept_areas_are_worked_by_hand() {
        // From the centre of the 60 x 40 field the wedge [-5, 5] degrees ends on the right
        // wall, 30 m away: two triangles of 30^2/2 tan(5 deg), 900 tan(5 deg) = 78.7398 m^2.
        let d = 5f64.to_radians();
        let e = BinEdges::from_angles(&[d, TAU - d]);
        let mut out = [0.0; 2];
        swept_areas(30.0, 20.0, 60.0, 40.0, &e, &mut out);
        assert!((out[0] + 2400.0 - out[1] - 78.7398).abs() < 1e-4);
        // From any point: up to pi/2 the swept part is the rectangle up and right of it, r t;
        // between pi/2 and 3 pi/2 the half-plane left of it, px * width; all of it at 2 pi.
        for (px, py) in [(7.3, 31.1), (0.01, 0.02), (59.5, 20.0), (30.0, 39.99)] {
            let e = BinEdges::from_angles(&[0.5 * PI, 1.5 * PI, TAU]);
            let mut out = [0.0; 3];
            swept_areas(px, py, 60.0, 40.0, &e, &mut out);
            assert!(
                (out[0] - (60.0 - px) * (40.0 - py)).abs() < 1e-9,
                "{px} {py}"
            );
            assert!((out[1] - out[0] - px * 40.0).abs() < 1e-9, "{px} {py}");
            assert!((out[2] - 2400.0).abs() < 1e-9, "{px} {py}");
        }
    }

    #[test]
    fn h_sums_to_one_in_every_cell() {
        let grid = Grid::paper();
        let table = HeadingTable::new(&grid);
        for iy in 0..grid.ny {
            for ix in 0..grid.nx {
                let cell = Cell::new(ix, iy);
                let total: f64 = (0..36).map(|k| table.get(k, cell)).sum();
                assert!((total - 1.0).abs() < 1e-12, "cell ({ix}, {iy}): {total}");
                assert!((0..36).all(|k| table.get(k, cell) >= 0.0));
            }
        }
    }

    #[test]
    fn mirrored_table_entries_equal_direct_computation() {
        // Odd sizes and an odd bin count (no x mirror), and the paper's even ones.
        for grid in [
            Grid::new(7.0, 5.0, 0.0, 0.0, 1.0, 9).unwrap(),
            Grid::new(8.0, 6.0, -4.0, -3.0, 1.0, 12).unwrap(),
            Grid::paper(),
        ] {
            let table = HeadingTable::new(&grid);
            for (ix, iy) in [
                (0, 0),
                (grid.nx - 1, 0),
                (0, grid.ny - 1),
                (grid.nx - 1, grid.ny - 1),
                (grid.nx / 2, 1),
                (1, grid.ny / 2 + 1),
            ] {
                let direct = heading_distribution(&grid, Cell::new(ix, iy));
                for (k, p) in direct.iter().enumerate() {
                    let q = table.get(k, Cell::new(ix, iy));
                    assert!(
                        (p - q).abs() < 1e-12,
                        "{:?} cell ({ix}, {iy}) bin {k}: {p} vs {q}",
                        (grid.nx, grid.ny)
                    );
                }
            }
        }
    }

    #[test]
    fn cell_average_is_accurate_against_a_fine_one() {
        let grid = Grid::paper();
        let e = BinEdges::new(&grid);
        let mut fine = vec![0.0; 36];
        let mut worst: f64 = 0.0;
        for (ix, iy) in [
            (0, 0),
            (0, 20),
            (1, 1),
            (2, 30),
            (3, 3),
            (4, 17),
            (29, 19),
            (45, 35),
        ] {
            let cell = Cell::new(ix, iy);
            cell_heading_distribution(&grid, &e, cell, 32, &mut fine);
            let h = heading_distribution(&grid, cell);
            for (p, q) in h.iter().zip(&fine) {
                worst = worst.max((p - q).abs());
            }
        }
        // Far below any bin's probability (1/36 on average).
        assert!(worst < 2e-4, "worst bin error {worst}");
    }

    /// The mean direction of `p(k)` over the bins: (cos, sin) weighted by it.
    fn mean_direction(grid: &Grid, p: impl Fn(usize) -> f64) -> (f64, f64) {
        let d = grid.d_theta();
        (0..grid.heading_bins).fold((0.0, 0.0), |(c, s), k| {
            let p = p(k);
            (c + p * (k as f64 * d).cos(), s + p * (k as f64 * d).sin())
        })
    }

    #[test]
    fn headings_into_a_wall_are_improbable_and_h_points_away_from_it() {
        let grid = Grid::paper();
        let table = HeadingTable::new(&grid);
        let d = grid.d_theta();
        // Left wall, mid-height: the direction points left (cos < 0) only for targets left of
        // the point, area px * width, so with px uniform over the cell P(cos < 0) = 0.5 / 60.
        // The bins wholly inside the left half-plane hold less than that.
        let into_wall: f64 = (0..36)
            .filter(|&k| (k as f64 - 0.5) * d > 0.5 * PI && (k as f64 + 0.5) * d < 1.5 * PI)
            .map(|k| table.get(k, Cell::new(0, 20)))
            .sum();
        assert!(into_wall > 0.0 && into_wall < 0.5 / 60.0, "{into_wall}");
        // Its mean direction is +x, away from the wall, and far from uniform.
        let (c, s) = mean_direction(&grid, |k| table.get(k, Cell::new(0, 20)));
        assert!(
            s.atan2(c).abs() < 0.02 && c.hypot(s) > 0.5,
            "{} {}",
            s.atan2(c),
            c.hypot(s)
        );
        // The corner cell (0, 0) looks into the field: mean direction inside the first
        // quadrant, toward the field's far corner and centre.
        let (c, s) = mean_direction(&grid, |k| table.get(k, Cell::new(0, 0)));
        let mean = s.atan2(c);
        assert!(mean > 0.2 && mean < 0.7 * FRAC_PI_2, "{mean}");
        // At the centre the four corners balance: no preferred direction.
        let (c, s) = mean_direction(&grid, |k| {
            [(29, 19), (30, 19), (29, 20), (30, 20)]
                .iter()
                .map(|&(ix, iy)| table.get(k, Cell::new(ix, iy)))
                .sum()
        });
        assert!(c.hypot(s) < 1e-12);
    }

    #[test]
    fn h_agrees_with_sampled_targets() {
        // Independent truth: points uniform over the cell, targets uniform over R, binned.
        let grid = Grid::paper();
        let table = HeadingTable::new(&grid);
        let mut rng = StdRng::seed_from_u64(7);
        let n = 200_000;
        for (ix, iy) in [(0, 0), (0, 20), (17, 9)] {
            let mut counts = [0usize; 36];
            for _ in 0..n {
                let x = grid.origin_x + ix as f64 + rng.gen::<f64>();
                let y = grid.origin_y + iy as f64 + rng.gen::<f64>();
                let tx = rng.gen_range(-30.0..30.0);
                let ty = rng.gen_range(-20.0..20.0);
                counts[grid.bin_of((ty - y).atan2(tx - x))] += 1;
            }
            for (k, &c) in counts.iter().enumerate() {
                let p = table.get(k, Cell::new(ix, iy));
                let sigma = (p * (1.0 - p) / n as f64).sqrt().max(1e-6);
                let seen = c as f64 / n as f64;
                assert!(
                    (seen - p).abs() < 5.0 * sigma,
                    "cell ({ix}, {iy}) bin {k}: {seen} vs {p}"
                );
            }
        }
    }
}

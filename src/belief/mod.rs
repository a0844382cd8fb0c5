//! One obstacle's belief: probability mass per (x, y, heading) cell over its support window.
//!
//! The mass is stored only on a window of (x, y) cells (all headings), `[k][iy - y0][ix - x0]`,
//! x fastest; cells outside the window hold exactly zero mass. A fresh detection is a few cells
//! wide and spreads by the obstacle's reach each prediction step, so the window starts small and
//! becomes the whole field only once the mass has spread there.
//!
//! A belief is held at a [`Level`] of the field's grid: the field's own cells, or (once it has
//! spread, see [`crate::estimator`]) a coarse grid of `f x f` cells and `h` heading bins per cell
//! ([`Grid::coarsened`]). Every method taking a `grid` takes the field's grid and reads it at the
//! belief's own level, so a caller never needs to know which level a belief is on.
//!
//! Coarse and fine cells are related by the overlap of their extents: an (x, y) cell lies in
//! one block; a heading bin lies in one coarse bin when h is odd, and straddles two (half in
//! each) when h is even, since bins are centred on multiples of their width. Coarsening
//! ([`Belief::coarsened`]) gives each coarse cell the mass of the fine cells in it, split by that
//! overlap; refining ([`Belief::refined`]) spreads each coarse cell's mass uniformly over its
//! extent. Both conserve mass to rounding, and refining is exact for a prior that is constant
//! over each coarse cell.

use crate::error::EstimateError;
use crate::grid::{Cell, Grid, Level, Window};
use crate::sum::{compensated_sum, sum_in_order};

/// Probability mass of one obstacle over its window, summing to 1, and the time it holds for.
#[derive(Debug)]
pub struct Belief {
    window: Window,
    heading_bins: usize,
    level: Level,
    mass: Vec<f64>,
    /// The (x, y) marginal of `mass` as [`Belief::xy_marginal_into`] computes it, to the bit,
    /// or empty when not known (a window is never empty). Made by the cut of support trimming
    /// ([`Belief::restrict_to`]), which has every kept value in hand as it scales it, so that
    /// Map_T after a prediction step reads 1/bins of the mass instead of all of it again.
    /// Emptied by every method that writes the mass or changes the window (each a method of
    /// this file: the fields are private), so it cannot be read stale; its capacity is kept
    /// for the next cut.
    ///
    /// Kept here rather than in the estimator's or the map's workspace: the map is made from
    /// the beliefs alone (any caller, any time after any update), and only the belief sees
    /// every write of its mass, so only here can validity follow the mass without a protocol
    /// between the callers.
    marginal: Vec<f64>,
    /// Time the belief holds for (s, on the estimator's clock).
    pub time: f64,
}

/// Equal when they hold the same mass over the same window at the same level and time (the
/// spare capacity of the mass buffer is not part of the belief, nor whether the marginal is
/// known: it is a function of the mass).
impl PartialEq for Belief {
    fn eq(&self, other: &Self) -> bool {
        self.window == other.window
            && self.heading_bins == other.heading_bins
            && self.level == other.level
            && self.mass == other.mass
            && self.time == other.time
    }
}

impl Clone for Belief {
    fn clone(&self) -> Self {
        Self {
            window: self.window,
            heading_bins: self.heading_bins,
            level: self.level,
            mass: self.mass.clone(),
            marginal: self.marginal.clone(),
            time: self.time,
        }
    }

    /// Copies `source` into this belief's own buffers (the marginal too, when known): no
    /// allocation while they have room.
    fn clone_from(&mut self, source: &Self) {
        self.window = source.window;
        self.heading_bins = source.heading_bins;
        self.level = source.level;
        self.mass.clone_from(&source.mass);
        self.marginal.clone_from(&source.marginal);
        self.time = source.time;
    }
}

impl Belief {
    /// The uniform belief of an undetected obstacle over the whole field.
    pub fn uniform(grid: &Grid, time: f64) -> Self {
        Self::uniform_at(grid, Level::FINE, time)
    }

    /// The uniform belief over the whole field `grid`, held at `level`.
    pub fn uniform_at(grid: &Grid, level: Level, time: f64) -> Self {
        let own = grid.coarsened(level);
        // Filled, not normalised: a sum of many equal terms is off by ~1e-11, and the uniform
        // prior must score the threshold exactly.
        let n = own.cells();
        Self {
            window: own.full_window(),
            heading_bins: own.heading_bins,
            level,
            mass: vec![1.0 / n as f64; n],
            marginal: Vec::new(),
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
            level: Level::FINE,
            mass,
            marginal: Vec::new(),
            time,
        };
        belief.normalize()?;
        Ok(belief)
    }

    /// The support window.
    pub fn window(&self) -> Window {
        self.window
    }

    /// The level of the field's grid the belief is held at.
    pub fn level(&self) -> Level {
        self.level
    }

    /// The grid whose cells the belief's cells are: `field` itself for a fine belief, its
    /// coarse grid ([`Grid::coarsened`]) for a coarse one.
    pub fn own_grid(&self, field: &Grid) -> Grid {
        if self.level.is_fine() {
            field.clone()
        } else {
            field.coarsened(self.level)
        }
    }

    /// Number of heading bins (of the belief's own level).
    pub fn heading_bins(&self) -> usize {
        self.heading_bins
    }

    /// Mass over the window, `[k][iy - y0][ix - x0]`.
    pub fn mass(&self) -> &[f64] {
        &self.mass
    }

    /// Mutable mass over the window. Callers keep it non-negative and normalise afterwards.
    pub fn mass_mut(&mut self) -> &mut [f64] {
        self.marginal.clear();
        &mut self.mass
    }

    /// How many values the mass buffer holds without growing.
    pub(crate) fn mass_capacity(&self) -> usize {
        self.mass.capacity()
    }

    /// Swaps the mass with `buffer`, which holds as many values: the new mass of a
    /// double-buffered update ([`crate::motion::Workspace`]) taken in without a copy, the old
    /// buffer given back for the next update.
    pub(crate) fn swap_mass(&mut self, buffer: &mut Vec<f64>) {
        assert_eq!(buffer.len(), self.mass.len(), "swap_mass: lengths differ");
        self.marginal.clear();
        std::mem::swap(&mut self.mass, buffer);
    }

    /// Mass of state cell (k, `cell`) in grid indices (of the belief's own level); zero outside
    /// the window.
    pub fn get(&self, k: usize, cell: Cell) -> f64 {
        if self.window.contains(cell) {
            self.mass[k * self.window.cells() + self.window.offset(cell)]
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
        self.marginal.clear();
        self.mass.iter_mut().for_each(|m| *m *= scale);
        Ok(())
    }

    /// Re-lays the mass over `window`, which must contain the current window; new cells are zero.
    pub fn grow_to(&mut self, window: Window) {
        if window == self.window {
            return;
        }
        let old_len = self.mass.len();
        let old = self.grow_unlaid(window);
        let (cells, len, bins) = (window.cells(), self.mass.len(), self.heading_bins);
        let (left, above) = (old.x0 - window.x0, old.y0 - window.y0);
        // In place, in the lengthened buffer ([`Belief::grow_unlaid`]): written back to front,
        // each row moved to its new place, the last first (each lands at or after where it
        // was, so none is overwritten before it has moved), and the cells between the rows
        // zeroed where they lie within the old length. The rows are a few dozen values: moved
        // and zeroed inline, not by a call to memmove or memset each.
        let mass = &mut self.mass[..];
        let zero = |mass: &mut [f64], start: usize, end: usize| {
            fill_zero(&mut mass[start.min(old_len)..end.min(old_len)]);
        };
        // One past the last cell not yet written.
        let mut end = len;
        for k in (0..bins).rev() {
            for r in (0..old.ny).rev() {
                let from = k * old.cells() + r * old.nx;
                let to = k * cells + (above + r) * window.nx + left;
                zero(mass, to + old.nx, end);
                move_row(mass, from, to, old.nx);
                end = to;
            }
            zero(mass, k * cells, end);
            end = k * cells;
        }
    }

    /// Makes `window`, which must contain the current window, the belief's, its mass buffer
    /// lengthened to it (the values beyond the old length zero) but the mass left where it
    /// lies: layer k laid over the old window from k * old.cells() on; returns the old window.
    /// The caller re-lays every layer over `window` before anything reads the belief (as
    /// [`Belief::grow_to`] does; a prediction step's first x pass reads the old layout, see
    /// `motion::remap::Source`, and writes the new one).
    ///
    /// The buffer is reallocated, to exactly the new length, only when it has never held a
    /// window this large, and then by realloc, not replaced by a fresh one: realloc extends a
    /// large buffer where it lies (its pages stay mapped), where a fresh buffer beside the old
    /// one is memory touched for the first time (docs/PERFORMANCE.md, the fresh benchmarks).
    pub(crate) fn grow_unlaid(&mut self, window: Window) -> Window {
        assert!(
            window.union(&self.window) == window,
            "growing: {window:?} does not contain {:?}",
            self.window
        );
        let len = window.cells() * self.heading_bins;
        self.marginal.clear();
        self.mass.reserve_exact(len - self.mass.len());
        self.mass.resize(len, 0.0);
        std::mem::replace(&mut self.window, window)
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
        // The kept cells' total first, in their order in the cut (refused, untouched, when it
        // is not positive); then the cut in place, each kept row moved to its new place and
        // scaled, the first first (each lands at or before where it was), and the buffer
        // shortened (its capacity kept for the next growth). Each scaled row is added into the
        // (x, y) marginal as it is written, layer after layer from zero: the values and the
        // order of [`Belief::xy_marginal_into`], so the same bits, without reading the mass
        // again (the marginal is 1/bins of it and stays in cache).
        let (old, bins) = (self.window, self.heading_bins);
        let rows = || {
            (0..bins).flat_map(move |k| {
                (window.y0..window.y1())
                    .map(move |iy| k * old.cells() + old.offset(Cell::new(window.x0, iy)))
            })
        };
        let total = sum_in_order(rows().map(|from| &self.mass[from..from + window.nx]));
        if !(total.is_finite() && total > 0.0) {
            return Err(EstimateError::NoMass { total });
        }
        // The marginal is given room for the window cut from, doubling when it grows (it is
        // 1/bins of the mass, so the slack is small): a spreading belief's marginal is not
        // reallocated every step as its mass buffer is.
        self.marginal.clear();
        self.marginal.reserve(old.cells());
        self.marginal.resize(window.cells(), 0.0);
        cut_rows(&mut self.mass, &mut self.marginal, old, window, 1.0 / total);
        self.mass.truncate(window.cells() * self.heading_bins);
        self.window = window;
        Ok(())
    }

    /// The (x, y) marginal over the window, `[iy - y0][ix - x0]`: P_i(c) of eq. 3.
    pub fn xy_marginal(&self) -> Vec<f64> {
        let mut out = Vec::new();
        self.xy_marginal_into(&mut out);
        out
    }

    /// [`Belief::xy_marginal`] into `out` (resized), allocating nothing once it has grown.
    /// Copied when the last cut made it ([`Belief::restrict_to`]; the same bits).
    pub fn xy_marginal_into(&self, out: &mut Vec<f64>) {
        out.clear();
        if !self.marginal.is_empty() {
            out.extend_from_slice(&self.marginal);
            return;
        }
        out.resize(self.window.cells(), 0.0);
        for layer in self.mass.chunks_exact(self.window.cells()) {
            out.iter_mut().zip(layer).for_each(|(o, m)| *o += m);
        }
    }

    /// The (x, y) marginal over the whole field `grid` (the field's grid), `[iy][ix]`, zero
    /// outside the window. A coarse belief's cell mass is shared evenly by the field cells in it.
    pub fn field_marginal(&self, grid: &Grid) -> Vec<f64> {
        let mut out = vec![0.0; grid.cells_xy()];
        let w = self.window;
        let f = self.level.xy;
        let rows = &mut out[w.y0 * f * grid.nx..];
        spread_blocks(&self.xy_marginal(), w.nx, f, rows, grid.nx, w.x0 * f);
        out
    }

    /// Mean position and its 2x2 covariance `[[xx, xy], [xy, yy]]` (m, m^2), from the centres
    /// of the belief's own cells (`grid` is the field's grid). Allocates nothing.
    pub fn position_moments(&self, grid: &Grid) -> ((f64, f64), [[f64; 2]; 2]) {
        let grid = &self.own_grid(grid);
        let w = self.window;
        let res = grid.resolution;
        // Moments about the window's corner (no cancellation against a far origin), in cells:
        // row r's centre is at v = r + 1/2, the c-th cell's of a row at u = c + 1/2.
        let (cx, cy) = (
            grid.origin_x + w.x0 as f64 * res,
            grid.origin_y + w.y0 as f64 * res,
        );
        let (mut s, mut sx, mut sy, mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        let layers = || self.mass.chunks_exact(w.cells());
        let mut block = [0.0; COLUMNS];
        for r in 0..w.ny {
            // Row r in blocks of columns: each block's cells summed over the heading layers
            // first (one addition a value, independent across columns, so it vectorises), then
            // the block's moments from those few sums.
            for c0 in (0..w.nx).step_by(COLUMNS) {
                let column = &mut block[..COLUMNS.min(w.nx - c0)];
                column.fill(0.0);
                for layer in layers() {
                    let cells = &layer[r * w.nx + c0..][..column.len()];
                    column.iter_mut().zip(cells).for_each(|(a, p)| *a += p);
                }
                let [rs, rx, rxx] = block_moments(column, c0);
                let v = r as f64 + 0.5;
                s += rs;
                sx += rx;
                sy += rs * v;
                sxx += rxx;
                sxy += rx * v;
                syy += rs * v * v;
            }
        }
        let (mx, my) = (sx / s, sy / s);
        let r2 = res * res;
        let cov = [
            [(sxx / s - mx * mx) * r2, (sxy / s - mx * my) * r2],
            [(sxy / s - mx * my) * r2, (syy / s - my * my) * r2],
        ];
        ((cx + mx * res, cy + my * res), cov)
    }

    /// Circular mean heading (rad, in [0, 2*pi)) and its mean resultant length in [0, 1], from
    /// the belief's own bins (`grid` is the field's grid).
    pub fn mean_heading(&self, grid: &Grid) -> (f64, f64) {
        let grid = &self.own_grid(grid);
        let (mut c, mut s) = (0.0, 0.0);
        for (k, layer) in self.mass.chunks_exact(self.window.cells()).enumerate() {
            // In lanes at the speed of memory (a plain sum waits on one chain of additions).
            let p = compensated_sum(layer);
            let theta = grid.bin_heading(k);
            c += p * theta.cos();
            s += p * theta.sin();
        }
        (crate::grid::wrap_angle(s.atan2(c)), c.hypot(s))
    }

    /// This fine belief held at `level` instead: each coarse cell gets the mass of the fine
    /// cells in it, shared by overlap (see the module docs). Mass is conserved to rounding; the
    /// window becomes the coarse cells that hold the fine window. Panics on a coarse belief.
    pub fn coarsened(&self, level: Level) -> Belief {
        assert!(self.level.is_fine(), "only a fine belief is coarsened");
        let (window, mass) = coarsen_mass(self.window, self.heading_bins, &self.mass, level);
        Belief {
            window,
            heading_bins: self.heading_bins / level.heading,
            level,
            mass,
            marginal: Vec::new(),
            time: self.time,
        }
    }

    /// This belief at the field's level over the field cells `window` (clipped to the belief's
    /// support): each coarse cell's mass spread uniformly over its extent. Not renormalised: it
    /// holds the belief's mass inside `window` (all of it when `window` covers the support). A
    /// fine belief is cut to `window` as it is. Refused (`NoMass`) when they do not overlap.
    pub fn refined(&self, window: Window) -> Result<Belief, EstimateError> {
        let support = self.window.refined(self.level);
        let region = support
            .intersection(&window)
            .ok_or(EstimateError::NoMass { total: 0.0 })?;
        let (f, h) = (self.level.xy, self.level.heading);
        let fine_bins = self.heading_bins * h;
        let (cw, cells) = (self.window, self.window.cells());
        let mut mass = vec![0.0; region.cells() * fine_bins];
        for (k, layer) in mass.chunks_exact_mut(region.cells()).enumerate() {
            for (coarse, share) in heading_sources(k, h, self.heading_bins) {
                let weight = share / (f * f) as f64;
                let src = &self.mass[coarse * cells..(coarse + 1) * cells];
                for (row, iy) in layer
                    .chunks_exact_mut(region.nx)
                    .zip(region.y0..region.y1())
                {
                    let from = &src[cw.offset(Cell::new(region.x0 / f, iy / f))..];
                    for (cell, ix) in row.iter_mut().zip(region.x0..region.x1()) {
                        *cell += weight * from[ix / f - region.x0 / f];
                    }
                }
            }
        }
        Ok(Belief {
            window: region,
            heading_bins: fine_bins,
            level: Level::FINE,
            mass,
            marginal: Vec::new(),
            time: self.time,
        })
    }
}

/// The cut of [`Belief::restrict_to`] in place: each row of `window` in `mass` (laid over `old`,
/// which holds it) moved to its place in `window`'s layout and scaled by `scale`, the first
/// first (each lands at or before where it was), and added into `marginal` (`window`'s cells,
/// zero), layer after layer. On AVX-512 vectors when the CPU has them: the same
/// multiplications and additions in the same order, so the same bits (two passes' worth of
/// arithmetic on one pass's memory: the portable build's two-wide vectors keep up with it less
/// well).
fn cut_rows(mass: &mut [f64], marginal: &mut [f64], old: Window, window: Window, scale: f64) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx512f") {
        // SAFETY: the CPU has AVX-512F, checked just above.
        return unsafe { cut_rows_avx512(mass, marginal, old, window, scale) };
    }
    cut_rows_body(mass, marginal, old, window, scale);
}

/// [`cut_rows`] compiled for AVX-512.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn cut_rows_avx512(
    mass: &mut [f64],
    marginal: &mut [f64],
    old: Window,
    window: Window,
    scale: f64,
) {
    cut_rows_body(mass, marginal, old, window, scale);
}

/// [`cut_rows`]' loops, compiled by each build. Each row in one pass: from a row that lies
/// wholly beyond its new place, else (the two overlap) moved first and scaled there.
#[inline(always)]
fn cut_rows_body(mass: &mut [f64], marginal: &mut [f64], old: Window, window: Window, scale: f64) {
    let nx = window.nx;
    let bins = mass.len() / old.cells();
    let mut to = 0;
    for k in 0..bins {
        for (iy, sum) in (window.y0..window.y1()).zip(marginal.chunks_exact_mut(nx)) {
            let from = k * old.cells() + old.offset(Cell::new(window.x0, iy));
            if from >= to + nx {
                let (kept, rest) = mass.split_at_mut(from);
                let (dst, src) = (&mut kept[to..to + nx], &rest[..nx]);
                for ((d, s), m) in dst.iter_mut().zip(sum).zip(src) {
                    *d = m * scale;
                    *s += *d;
                }
            } else {
                mass.copy_within(from..from + nx, to);
                for (m, s) in mass[to..to + nx].iter_mut().zip(sum) {
                    *m *= scale;
                    *s += *m;
                }
            }
            to += nx;
        }
    }
}

/// Moves the `n` values at `from` to `to` (at or after it) in `mass`: inline, eight values a
/// copy, when the two do not overlap.
#[inline(always)]
fn move_row(mass: &mut [f64], from: usize, to: usize, n: usize) {
    if to >= from + n {
        let (before, after) = mass.split_at_mut(to);
        let (dst, src) = (&mut after[..n], &before[from..from + n]);
        let mut chunks = dst.chunks_exact_mut(8);
        let mut sources = src.chunks_exact(8);
        for (d, s) in (&mut chunks).zip(&mut sources) {
            d.copy_from_slice(s);
        }
        for (d, s) in chunks.into_remainder().iter_mut().zip(sources.remainder()) {
            *d = *s;
        }
    } else if to != from {
        mass.copy_within(from..from + n, to);
    }
}

/// Zeroes `values`, eight a store.
#[inline(always)]
fn fill_zero(values: &mut [f64]) {
    let mut chunks = values.chunks_exact_mut(8);
    for c in &mut chunks {
        c.copy_from_slice(&[0.0; 8]);
    }
    chunks.into_remainder().iter_mut().for_each(|v| *v = 0.0);
}

/// The fine heading bins of coarse bin 0 as (offset from its centre bin, share of that fine
/// bin in it), with `h` fine bins per coarse one: h odd, the h bins around the centre, whole;
/// h even, the h - 1 around it whole and the two at the ends half each.
fn heading_shares(h: usize) -> impl Iterator<Item = (isize, f64)> {
    let half = (h / 2) as isize;
    (-half..=half).map(move |j| {
        if h.is_multiple_of(2) && j.abs() == half {
            (j, 0.5)
        } else {
            (j, 1.0)
        }
    })
}

/// The coarse bins (of `coarse_bins`) that fine bin `k` lies in, with the share of the coarse
/// bin's extent it covers (1/h for a whole fine bin, 1/(2h) for a half).
fn heading_sources(k: usize, h: usize, coarse_bins: usize) -> impl Iterator<Item = (usize, f64)> {
    let fine_bins = (coarse_bins * h) as isize;
    heading_shares(h).filter_map(move |(j, share)| {
        // k = h K + j (mod fine bins) for coarse bin K.
        let base = (k as isize - j).rem_euclid(fine_bins);
        (base % h as isize == 0).then(|| ((base / h as isize) as usize, share / h as f64))
    })
}

/// Writes each value of `coarse` (rows of `coarse_nx`) shared evenly over its `f` x `f` block
/// of `fine` (rows of `fine_nx`; coarse row r is fine rows r f ..= r f + f - 1, starting at
/// column `x0`): the inverse of [`add_blocks`] for a piecewise-constant density.
pub(crate) fn spread_blocks(
    coarse: &[f64],
    coarse_nx: usize,
    f: usize,
    fine: &mut [f64],
    fine_nx: usize,
    x0: usize,
) {
    let share = 1.0 / (f * f) as f64;
    for (r, from) in coarse.chunks_exact(coarse_nx).enumerate() {
        for fy in r * f..(r + 1) * f {
            let to = &mut fine[fy * fine_nx + x0..fy * fine_nx + x0 + coarse_nx * f];
            for (block, &p) in to.chunks_exact_mut(f).zip(from) {
                block.fill(p * share);
            }
        }
    }
}

/// Adds `weight` times each value of `layer` (one layer over `window`) into the cell of `out`
/// (a layer over `coarse`, the window's blocks of `f` x `f` cells) that holds it.
pub(crate) fn add_blocks(
    window: Window,
    layer: &[f64],
    f: usize,
    weight: f64,
    coarse: Window,
    out: &mut [f64],
) {
    for (row, iy) in layer.chunks_exact(window.nx).zip(window.y0..window.y1()) {
        let to = &mut out[(iy / f - coarse.y0) * coarse.nx..];
        for (&m, ix) in row.iter().zip(window.x0..window.x1()) {
            to[ix / f - coarse.x0] += weight * m;
        }
    }
}

/// Mass laid out as a belief over `window` (`[k][iy - y0][ix - x0]`, `bins` heading bins) summed
/// into the cells of `level` by overlap (see the module docs); returns the coarse window and
/// mass. Used for beliefs and for cell-integrated likelihoods alike (both are additive).
pub fn coarsen_mass(
    window: Window,
    bins: usize,
    values: &[f64],
    level: Level,
) -> (Window, Vec<f64>) {
    let (f, h) = (level.xy, level.heading);
    assert!(
        bins.is_multiple_of(h),
        "{level:?} does not divide {bins} heading bins"
    );
    let coarse = window.coarsened(level);
    let coarse_bins = bins / h;
    // Blocks first, per fine heading layer; then the headings.
    let mut blocks = vec![0.0; coarse.cells() * bins];
    for (layer, out) in values
        .chunks_exact(window.cells())
        .zip(blocks.chunks_exact_mut(coarse.cells()))
    {
        add_blocks(window, layer, f, 1.0, coarse, out);
    }
    let mut mass = vec![0.0; coarse.cells() * coarse_bins];
    for (big, out) in mass.chunks_exact_mut(coarse.cells()).enumerate() {
        for (j, share) in heading_shares(h) {
            let k = (big as isize * h as isize + j).rem_euclid(bins as isize) as usize;
            let from = &blocks[k * coarse.cells()..(k + 1) * coarse.cells()];
            out.iter_mut().zip(from).for_each(|(o, &m)| *o += share * m);
        }
    }
    (coarse, mass)
}

/// Columns of a row whose heading layers [`Belief::position_moments`] sums at once: a block on
/// the stack (4 KiB), so that it allocates nothing.
const COLUMNS: usize = 512;

/// The mass, first and second x moments `[sum p, sum p u, sum p u^2]` of the cells `column` of
/// a row, the first the row's `c0`-th: u = c + 1/2 (cells) at the c-th.
fn block_moments(column: &[f64], c0: usize) -> [f64; 3] {
    let (mut s, mut x, mut xx) = (0.0, 0.0, 0.0);
    for (j, &p) in column.iter().enumerate() {
        let u = (c0 + j) as f64 + 0.5;
        s += p;
        x += p * u;
        xx += p * u * u;
    }
    [s, x, xx]
}

#[cfg(test)]
mod tests;

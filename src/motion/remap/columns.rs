//! The y pass: a layer shifted along y, written into (or added onto) a destination layer.
//!
//! Its loops run across the columns of a row, so they vectorise whatever the shift: first the
//! right pieces of every row with, per column, its mass and the pieces' sum; then the
//! first-moment fix-up per column as placement coefficients; then the placement, each row of
//! the result written once. What the shift sends beyond the first or last row of the window is
//! piled there (a field wall keeps all mass).

use super::pieces::{placement, restore_first_moment, row_pieces_in};
use super::{Extent, Remap, Shift, Write};
use crate::grid::Window;

/// The rows of the y pass's source over its extent's columns, zero outside its extent's rows.
#[derive(Clone, Copy)]
struct Rows<'a> {
    src: &'a [f64],
    zeros: &'a [f64],
    nx: usize,
    x0: usize,
    y0: isize,
    y1: isize,
}

impl<'a> Rows<'a> {
    /// Row `i` (window-local), as wide as the extent.
    #[inline(always)]
    fn get(&self, i: isize) -> &'a [f64] {
        if (self.y0..self.y1).contains(&i) {
            let start = i as usize * self.nx + self.x0;
            &self.src[start..start + self.zeros.len()]
        } else {
            self.zeros
        }
    }
}

/// Where the rows of the y pass's result go: in place inside the window, onto a pile beyond it
/// (added to the end row at the end, [`Targets::add_piles`]).
struct Targets<'a> {
    dst: &'a mut [f64],
    below: &'a mut [f64],
    above: &'a mut [f64],
    piled_below: bool,
    piled_above: bool,
    nx: usize,
    x0: usize,
    /// Rows in the window.
    len: isize,
    write: Write,
}

impl Targets<'_> {
    /// Row t of the result over the extent's columns, and whether it is written (else added).
    #[inline(always)]
    fn row(&mut self, t: isize) -> (&mut [f64], bool) {
        let width = self.below.len();
        if t < 0 {
            (
                &mut self.below[..],
                !std::mem::replace(&mut self.piled_below, true),
            )
        } else if t >= self.len {
            (
                &mut self.above[..],
                !std::mem::replace(&mut self.piled_above, true),
            )
        } else {
            let start = t as usize * self.nx + self.x0;
            (
                &mut self.dst[start..start + width],
                self.write == Write::Set,
            )
        }
    }

    /// Adds what was piled beyond the first and the last row to them.
    #[inline(always)]
    fn add_piles(self) {
        let width = self.below.len();
        let last = self.len - 1;
        for (piled, pile, t) in [
            (self.piled_below, &*self.below, 0),
            (self.piled_above, &*self.above, last),
        ] {
            if piled {
                let start = t as usize * self.nx + self.x0;
                let out = &mut self.dst[start..start + width];
                out.iter_mut().zip(pile).for_each(|(o, p)| *o += p);
            }
        }
    }
}

impl Remap {
    /// The body of [`Remap::columns`], compiled into its portable, its AVX2 and (`WIDE`) its
    /// AVX-512 build.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub(super) fn columns_body<const WIDE: bool>(
        &mut self,
        src: &[f64],
        window: Window,
        extent: Extent,
        shift: Shift,
        dst: &mut [f64],
        walls: (bool, bool),
        write: Write,
    ) {
        if extent.is_empty() {
            if write == Write::Set {
                dst.fill(0.0);
            }
            return;
        }
        let (nx, len) = (window.nx, window.ny as isize);
        let (y0, y1) = (extent.y0 as isize, extent.y1 as isize);
        let Shift { n, c, .. } = shift;
        let split = (c > 0.0) as isize;
        // Rows first..=last receive mass; what lands beyond the first or last row piles there.
        let (first, last) = (y0 + n, y1 - 1 + n + split);
        debug_assert!(
            (first >= 0 || walls.0) && (last < len || walls.1),
            "shift leaves the window"
        );
        let (lo, hi) = (first.max(0), last.min(len - 1));
        let write = if write == Write::Set {
            clear_unwritten(dst, nx, extent, lo, hi)
        } else {
            write
        };
        self.fit(nx);
        self.shift_columns::<WIDE>(src, window, extent, shift, dst, write);
    }

    /// The pass proper of [`Remap::columns`], with `dst` prepared for `write`.
    #[inline(always)]
    fn shift_columns<const WIDE: bool>(
        &mut self,
        src: &[f64],
        window: Window,
        extent: Extent,
        shift: Shift,
        dst: &mut [f64],
        write: Write,
    ) {
        let width = extent.x1 - extent.x0;
        #[cfg(target_arch = "x86_64")]
        if let (true, super::pieces::Pieces::Taps(taps)) = (WIDE, shift.pieces) {
            if shift.c > 0.0 {
                let pass = super::wide::ColumnPass {
                    src,
                    nx: window.nx,
                    x0: extent.x0,
                    width,
                    y0: extent.y0,
                    y1: extent.y1,
                    rows: window.ny,
                    n: shift.n,
                    c: shift.c,
                    taps,
                    set: write == Write::Set,
                };
                let scratch = &mut self.pieces;
                let need = 2 * (extent.y1 - extent.y0) * 8;
                if scratch.len() < need {
                    scratch.resize(need, 0.0);
                }
                // SAFETY: `WIDE` is set only in the AVX-512 build of the pass, which runs only
                // on a CPU with AVX-512F and FMA (`Remap::columns`).
                return unsafe { super::wide::tapped_columns(&pass, dst, scratch) };
            }
        }
        let Remap {
            pieces,
            column_mass,
            column_pieces,
            column_b,
            pile_below,
            pile_above,
            zeros,
            ..
        } = self;
        let zeros = &zeros[..width];
        let rows = Rows {
            src,
            zeros,
            nx: window.nx,
            x0: extent.x0,
            y0: extent.y0 as isize,
            y1: extent.y1 as isize,
        };
        let mut targets = Targets {
            dst,
            below: &mut pile_below[..width],
            above: &mut pile_above[..width],
            piled_below: false,
            piled_above: false,
            nx: window.nx,
            x0: extent.x0,
            len: window.ny as isize,
            write,
        };
        if shift.c == 0.0 {
            whole_shift(rows, shift.n, &mut targets);
        } else {
            // Right pieces of every row, and per column the mass and the pieces' sum.
            let count = (rows.y1 - rows.y0) as usize;
            if pieces.len() < count * width {
                pieces.resize(count * width, 0.0);
            }
            let pieces = &mut pieces[..count * width];
            let (mass, sums) = (&mut column_mass[..width], &mut column_pieces[..width]);
            all_pieces::<WIDE>(rows, shift, pieces, mass, sums);
            // Per column, the first-moment fix-up as placement coefficients: a in `mass`,
            // b in `column_b`, c in `sums`.
            let b = &mut column_b[..width];
            for ((m, f), b) in mass.iter_mut().zip(sums.iter_mut()).zip(b.iter_mut()) {
                let (up, down) = restore_first_moment(shift.c, *m, *f);
                (*m, *b, *f) = placement(up, down, 1.0);
            }
            place_rows::<WIDE>(rows, shift.n, pieces, (mass, b, sums), &mut targets);
        }
        targets.add_piles();
    }
}

/// Zeroes what a [`Write::Set`] pass over `extent` leaves unwritten of `dst` (rows lo..=hi
/// receive mass, over the extent's columns); returns how the pass is then to write: `Set`, or
/// `Add` onto zeros when nothing lands inside.
#[inline(always)]
fn clear_unwritten(dst: &mut [f64], nx: usize, extent: Extent, lo: isize, hi: isize) -> Write {
    // Everything the pass does not write is zero.
    if lo > hi {
        dst.fill(0.0);
        return Write::Add;
    }
    let (lo, hi) = (lo as usize, hi as usize);
    dst[..lo * nx].fill(0.0);
    dst[(hi + 1) * nx..].fill(0.0);
    if extent.x1 - extent.x0 < nx {
        for row in dst[lo * nx..(hi + 1) * nx].chunks_exact_mut(nx) {
            row[..extent.x0].fill(0.0);
            row[extent.x1..].fill(0.0);
        }
    }
    Write::Set
}

/// A shift by `n` whole rows: each row copied (or added) n rows on.
#[inline(always)]
fn whole_shift(rows: Rows<'_>, n: isize, targets: &mut Targets<'_>) {
    for iy in rows.y0..rows.y1 {
        let m = rows.get(iy);
        let (out, set) = targets.row(iy + n);
        if set {
            out.copy_from_slice(m);
        } else {
            out.iter_mut().zip(m).for_each(|(o, m)| *o += m);
        }
    }
}

/// The right pieces of every row of `rows` into `pieces` (rows of the extent's width), and per
/// column its mass into `mass` and the pieces' sum into `sums`.
#[inline(always)]
fn all_pieces<const WIDE: bool>(
    rows: Rows<'_>,
    shift: Shift,
    pieces: &mut [f64],
    mass: &mut [f64],
    sums: &mut [f64],
) {
    let width = mass.len();
    mass.fill(0.0);
    sums.fill(0.0);
    // Rows iy - 2 ..= iy + 2, rolled down one row at a time.
    let (y0, zeros) = (rows.y0, rows.zeros);
    let mut around = [
        zeros,
        zeros,
        rows.get(y0),
        rows.get(y0 + 1),
        rows.get(y0 + 2),
    ];
    for (iy, out) in (y0..rows.y1).zip(pieces.chunks_exact_mut(width)) {
        let stencil = around;
        let [_, m1, m, p1, p2] = around;
        around = [m1, m, p1, p2, rows.get(iy + 3)];
        row_pieces_in::<WIDE>(&shift.pieces, stencil, out, mass, sums);
    }
}

/// The placement of the y pass: row t takes the left parts of row t - n and the right parts of
/// row t - n - 1, fixed up per column by the coefficients (a, b, c) of
/// [`placement`]; the row after the last carries only right parts.
#[inline(always)]
fn place_rows<const WIDE: bool>(
    rows: Rows<'_>,
    n: isize,
    pieces: &[f64],
    (a, b, c): (&[f64], &[f64], &[f64]),
    targets: &mut Targets<'_>,
) {
    let zeros = rows.zeros;
    let width = zeros.len();
    let mut before: (&[f64], &[f64]) = (zeros, zeros);
    for (iy, r) in (rows.y0..=rows.y1).zip(pieces.chunks_exact(width).chain([zeros])) {
        let (m, r) = (rows.get(iy), &r[..width]);
        let (m_before, r_before) = before;
        let (out, set) = targets.row(iy + n);
        let out = &mut out[..width];
        let (m_before, r_before) = (&m_before[..width], &r_before[..width]);
        let (a, b, c) = (&a[..width], &b[..width], &c[..width]);
        #[cfg(target_arch = "x86_64")]
        if WIDE {
            // SAFETY: `WIDE` is set only in the AVX-512 build of the pass, which runs only on a
            // CPU with AVX-512F and FMA (`Remap::columns`).
            let (ms, rs, coef) = ((m, m_before), (r, r_before), (a, b, c));
            unsafe { super::wide::place_row(out, ms, rs, coef, !set) };
            before = (m, r);
            continue;
        }
        if set {
            for x in 0..width {
                out[x] = (a[x] * m[x] + b[x] * m_before[x]) + c[x] * (r_before[x] - r[x]);
            }
        } else {
            for x in 0..width {
                out[x] += (a[x] * m[x] + b[x] * m_before[x]) + c[x] * (r_before[x] - r[x]);
            }
        }
        before = (m, r);
    }
}

//! The conservative remap: the shift of a heading layer by a displacement of n + c cells along
//! x, then along y, each cell's mass sent to the two cells its shifted image overlaps
//! (docs/MODEL.md, "The shift: a conservative PPM remap").
//!
//! A shift by n + c cells (0 <= c < 1) sends the left part (length 1 - c) of every cell n cells
//! on and its right part (length c) to the cell after; the right part's mass is the integral of
//! a sub-cell reconstruction of the mass over it ([`ShiftScheme`], `pieces.rs`), clipped to
//! [0, m], and each line's pieces are then fixed up to sum to c times its mass, so that the
//! first moment moves by exactly the shift. Every cell gives away exactly its own mass, so the
//! remap conserves mass to rounding; a piece that would leave the field is kept in the wall
//! cell it would cross (`place.rs`), so no mass is lost at walls or corners.
//!
//! A remap is an x pass ([`Remap::rows`], `rows.rs`) and a y pass ([`Remap::columns`],
//! `columns.rs`), each over the cells that hold mass only (a zero cell gives away nothing): the
//! rows and columns without mass are skipped, and the x pass computes every row of a layer over
//! the same columns, rounded up to whole vectors. Each pass has three builds side by side, chosen
//! at run time: the portable one; one compiled for AVX2, the same operations in the same order
//! (Rust never fuses a multiply and an add on its own), so the same bits, which a test checks;
//! and, on a CPU with AVX-512F and FMA, one whose parabolic x pass runs eight rows at a time
//! (`wide_rows.rs`: the rows as the lanes, their sums, fix-ups and piles as vectors), and whose
//! whole parabolic y pass (strip by strip of eight columns, the stencil and the column sums in
//! registers) and the rows the x pass's blocks do not take run in `wide.rs`'s loops, eight f64
//! a vector with fused multiply-adds. Fused, a value rounds once
//! where the portable build rounds twice, so the AVX-512 build is the portable one within a few
//! units in the last place (a test holds each pass within 1e-15 of it on values up to 1.7), and
//! its placement clips at zero what rounding would leave a few units below it. A faster path
//! still (f32 mass) belongs here too, as another build tested against the portable one.

mod add;
mod columns;
mod pieces;
mod place;
mod rows;
#[cfg(target_arch = "x86_64")]
mod wide;
#[cfg(target_arch = "x86_64")]
mod wide_rows;

pub(super) use add::add_moved;
pub(super) use place::add_shifted;

use crate::grid::Window;
use pieces::Pieces;
use rows::LINE_GROUP;

/// Whether the AVX-512 build of the passes runs: the CPU has AVX2, AVX-512F and FMA.
#[cfg(target_arch = "x86_64")]
fn wide() -> bool {
    std::is_x86_feature_detected!("avx512f")
        && std::is_x86_feature_detected!("fma")
        && std::is_x86_feature_detected!("avx2")
}

/// How a layer's mass is split between the two cells a fractional shift overlaps.
///
/// A shift by n + c cells (0 <= c < 1) sends the left part (length 1 - c) of every cell to the
/// cell n further on and its right part (length c) to the one after. The schemes differ in how
/// the mass is assumed to lie inside a cell; each clips the right part's mass to [0, m] so no
/// piece is negative, each cell gives away exactly its mass, and each line's pieces are fixed up
/// to sum to c times its mass, so that the first moment moves by exactly the shift (the mean of
/// a constant-velocity belief moves speed*tau, however sharp the belief).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShiftScheme {
    /// Mass uniform inside each cell: the pieces are (1 - c) m and c m. Per axis this is the
    /// straightforward bilinear split; it adds a numerical variance of c (1 - c) cell^2 per
    /// shift, which at the paper's 2.5 cells a step doubles a fresh detection's variance.
    Bilinear,
    /// Piecewise-linear mass with the monotonised-central limiter (van Leer): sharp on slopes,
    /// flat at a peak.
    LinearLimited,
    /// Piecewise-parabolic mass (PPM, Colella and Woodward 1984) with fourth-order edge values
    /// and no monotonicity limiter, only the [0, m] clip: the sharpest of the three on smooth
    /// mass, including at its peak, where the limited schemes flatten.
    Parabolic,
}

/// Splits a displacement of `d` cells into n + c with n whole and 0 <= c < 1, snapping c within
/// 1e-9 of a whole cell (cos(pi/2) is 6e-17, not 0).
fn split_shift(d: f64) -> (isize, f64) {
    let n = d.floor();
    let c = d - n;
    if c < 1e-9 {
        (n as isize, 0.0)
    } else if c > 1.0 - 1e-9 {
        (n as isize + 1, 0.0)
    } else {
        (n as isize, c)
    }
}

/// One axis of a move: `n` whole cells and a fraction `c` in [0, 1) ([`split_shift`]), with the
/// pieces' weights for that fraction.
#[derive(Debug, Clone, Copy)]
pub(super) struct Shift {
    n: isize,
    c: f64,
    pieces: Pieces,
}

impl Shift {
    fn new(scheme: ShiftScheme, d: f64) -> Self {
        let (n, c) = split_shift(d);
        Self {
            n,
            c,
            pieces: Pieces::new(scheme, c),
        }
    }
}

/// A move of a layer by a displacement, x then y, and the factor its mass is scaled by.
#[derive(Debug, Clone, Copy)]
pub(super) struct Move {
    x: Shift,
    /// The y pass's shift ([`Remap::columns`]).
    pub(super) y: Shift,
    scale: f64,
}

impl Move {
    /// The move by `d` cells (x, y) under `scheme`, scaling mass by `scale`.
    pub(super) fn new(scheme: ShiftScheme, d: (f64, f64), scale: f64) -> Self {
        Self {
            x: Shift::new(scheme, d.0),
            y: Shift::new(scheme, d.1),
            scale,
        }
    }
}

/// The cells of a layer (window-local, rows y0..y1 and columns x0..x1) outside which it is
/// exactly zero; empty when y0 >= y1.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(super) struct Extent {
    x0: usize,
    x1: usize,
    y0: usize,
    y1: usize,
}

impl Extent {
    pub(super) const EMPTY: Extent = Extent {
        x0: usize::MAX,
        x1: 0,
        y0: usize::MAX,
        y1: 0,
    };

    /// The smallest extent holding both (either when the other is empty).
    pub(super) fn union(self, other: Extent) -> Extent {
        Extent {
            x0: self.x0.min(other.x0),
            x1: self.x1.max(other.x1),
            y0: self.y0.min(other.y0),
            y1: self.y1.max(other.y1),
        }
    }

    fn is_empty(&self) -> bool {
        self.y0 >= self.y1 || self.x0 >= self.x1
    }

    /// Adds columns x0..x1 of row iy.
    fn include(&mut self, iy: usize, x0: usize, x1: usize) {
        self.y0 = self.y0.min(iy);
        self.y1 = self.y1.max(iy + 1);
        self.x0 = self.x0.min(x0);
        self.x1 = self.x1.max(x1);
    }
}

/// A layer as an x pass reads it ([`Remap::rows`]): `values` laid over the part `place` of the
/// pass's window (window-local, rows of `place.nx` cells), exactly zero elsewhere in the window.
/// The first x pass of a prediction step reads each heading layer where the belief's old window
/// laid it inside the step's grown window ([`Source::within`]), so that the mass is not re-laid
/// before the step; every other pass reads a layer laid over its whole window.
#[derive(Debug, Clone, Copy)]
pub(super) struct Source<'a> {
    values: &'a [f64],
    place: Window,
}

impl<'a> Source<'a> {
    /// `values` laid over the whole of `window` (`[iy - y0][ix - x0]`).
    pub(super) fn whole(values: &'a [f64], window: Window) -> Self {
        Self::within(values, window, window)
    }

    /// `values` laid over `laid` (`[iy - laid.y0][ix - laid.x0]`), a window inside `window`,
    /// the pass's; zero in the rest of `window`.
    pub(super) fn within(values: &'a [f64], laid: Window, window: Window) -> Self {
        assert!(
            laid.union(&window) == window && values.len() >= laid.cells(),
            "a source laid over {laid:?} inside {window:?}"
        );
        let place = Window {
            x0: laid.x0 - window.x0,
            y0: laid.y0 - window.y0,
            ..laid
        };
        Self {
            values: &values[..laid.cells()],
            place,
        }
    }

    /// The stored cells of window-local row `iy` (columns place.x0.. of it), if it has any.
    #[inline(always)]
    fn row(&self, iy: usize) -> Option<&'a [f64]> {
        let r = iy
            .checked_sub(self.place.y0)
            .filter(|&r| r < self.place.ny)?;
        let nx = self.place.nx;
        Some(&self.values[r * nx..(r + 1) * nx])
    }
}

/// How the y pass writes its destination layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Write {
    /// dst = the shifted layer (nothing of what was there is kept).
    Set,
    /// dst += the shifted layer.
    Add,
}

/// Line buffers of the remaps: the conservative shift of a layer by a [`Move`], x pass then
/// y pass, over the cells that hold mass only (a zero cell gives away nothing). They only grow.
#[derive(Debug, Default, Clone)]
pub(super) struct Remap {
    /// A row with two zeros each side.
    padded: Vec<f64>,
    /// A row's right pieces (x pass).
    right: Vec<f64>,
    /// The right pieces of a line of `Lines`, after a zero.
    line_right: Vec<f64>,
    /// Each row's span of cells with mass (x pass).
    spans: Vec<Option<(usize, usize)>>,
    /// Right pieces of a layer (y pass), rows of the extent's width.
    pieces: Vec<f64>,
    /// Per column of the y pass: its mass, then the placement coefficient a.
    column_mass: Vec<f64>,
    /// Per column: the sum of its pieces, then the placement coefficient c.
    column_pieces: Vec<f64>,
    /// Per column: the placement coefficient b.
    column_b: Vec<f64>,
    /// What the y pass moves beyond the first and the last row (kept there).
    pile_below: Vec<f64>,
    pile_above: Vec<f64>,
    /// A row of zeros (the mass beyond the extent).
    zeros: Vec<f64>,
    /// The lines of the layer the last x pass read, and its rows' spans in `spans`.
    lines: Option<rows::Lines>,
    /// Set by [`Remap::same_source`]: the next x pass reads that layer again.
    same_source: bool,
    /// The AVX-512 x pass's block of eight rows, column by column (`wide_rows.rs`).
    block_cells: Vec<f64>,
    /// That block's right pieces, column by column.
    block_pieces: Vec<f64>,
    /// Runs the portable build whatever the CPU: for the tests of what calls the passes in
    /// both builds.
    #[cfg(test)]
    pub(in crate::motion) portable: bool,
}

impl Remap {
    /// Sizes the row buffers for rows of `nx` cells.
    fn fit(&mut self, nx: usize) {
        for buffer in [
            &mut self.right,
            &mut self.column_mass,
            &mut self.column_pieces,
            &mut self.column_b,
            &mut self.pile_below,
            &mut self.pile_above,
            &mut self.zeros,
        ] {
            if buffer.len() < nx {
                buffer.resize(nx, 0.0);
            }
        }
        if self.line_right.len() < nx + LINE_GROUP + 1 {
            self.line_right.resize(nx + LINE_GROUP + 1, 0.0);
        }
        // A block's line (at most nx + LINE_GROUP cells) with its stencil's columns, in
        // groups of eight, eight rows each.
        for buffer in [&mut self.block_cells, &mut self.block_pieces] {
            if buffer.len() < (nx + 16) * 8 {
                buffer.resize((nx + 16) * 8, 0.0);
            }
        }
        // The cells beyond either end of a row are zero, whatever row came before: two for the
        // stencils, and past the end enough for a line of `Lines` rounded up.
        self.padded.resize(nx + 4 + LINE_GROUP, 0.0);
        self.padded[..2].fill(0.0);
        self.padded[nx + 2..].fill(0.0);
    }

    /// Makes room for the passes over any window of a field of `field` (nx, ny) cells, so that
    /// none of them allocates.
    pub(super) fn reserve(&mut self, field: (usize, usize)) {
        let (nx, ny) = field;
        self.fit(nx);
        // The portable y pass's pieces of a whole layer, or the AVX-512 one's two strips.
        let pieces = nx.max(16) * ny;
        if self.pieces.len() < pieces {
            self.pieces.resize(pieces, 0.0);
        }
        if self.spans.capacity() < ny {
            self.spans.reserve(ny - self.spans.len());
        }
    }

    /// Tells the next [`Remap::rows`] that its `src` (and window) is the layer the last one
    /// read, unchanged since (its weights may differ): the rows and columns holding mass, found
    /// from `src` alone, are then not searched again. Holds for that one pass.
    pub(super) fn same_source(&mut self) {
        self.same_source = true;
    }

    /// The x pass of every move at once: `outs[j]` = moves[j].scale * (src, times `weights`
    /// cell by cell when given, shifted along x by moves[j].x), row by row over `window`; a piece
    /// that would land beyond a row's end stays in the end cell (`walls` says which ends are
    /// field walls; elsewhere the window's margin keeps every piece inside). `extents[j]` is
    /// set to where `outs[j]` may be non-zero. `weights` is a whole-field layer (rows of
    /// `.1` cells), read over the window. The AVX-512 build when the CPU has it, else the AVX2
    /// build when it has that, else the portable one.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn rows(
        &mut self,
        src: Source<'_>,
        weights: Option<(&[f64], usize)>,
        window: Window,
        walls: (bool, bool),
        moves: &[Move],
        outs: &mut [Vec<f64>],
        extents: &mut [Extent],
    ) {
        #[cfg(test)]
        if self.portable {
            return self.rows_portable(src, weights, window, walls, moves, outs, extents);
        }
        #[cfg(target_arch = "x86_64")]
        if wide() {
            // SAFETY: the CPU has AVX2, AVX-512F and FMA, checked just above.
            return unsafe { self.rows_avx512(src, weights, window, walls, moves, outs, extents) };
        }
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            return unsafe { self.rows_avx2(src, weights, window, walls, moves, outs, extents) };
        }
        self.rows_portable(src, weights, window, walls, moves, outs, extents)
    }

    /// [`Remap::rows`] for any CPU.
    #[inline(never)]
    #[allow(clippy::too_many_arguments)]
    fn rows_portable(
        &mut self,
        src: Source<'_>,
        weights: Option<(&[f64], usize)>,
        window: Window,
        walls: (bool, bool),
        moves: &[Move],
        outs: &mut [Vec<f64>],
        extents: &mut [Extent],
    ) {
        self.rows_body::<false>(src, weights, window, walls, moves, outs, extents)
    }

    /// [`Remap::rows`] compiled for AVX2 (the same operations in the same order, on four
    /// numbers at a time: the same results).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn rows_avx2(
        &mut self,
        src: Source<'_>,
        weights: Option<(&[f64], usize)>,
        window: Window,
        walls: (bool, bool),
        moves: &[Move],
        outs: &mut [Vec<f64>],
        extents: &mut [Extent],
    ) {
        self.rows_body::<false>(src, weights, window, walls, moves, outs, extents)
    }

    /// [`Remap::rows`] compiled for AVX-512 with fused multiply-adds: a parabolic move with a
    /// fraction eight rows at a time (`wide_rows.rs`), the rows it does not take with their
    /// parabolic pieces and placement in `wide.rs`'s loops (eight numbers at a time; both
    /// within a few units in the last place of the portable build), the rest as in the AVX2
    /// build.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma,avx512f")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn rows_avx512(
        &mut self,
        src: Source<'_>,
        weights: Option<(&[f64], usize)>,
        window: Window,
        walls: (bool, bool),
        moves: &[Move],
        outs: &mut [Vec<f64>],
        extents: &mut [Extent],
    ) {
        self.rows_body::<true>(src, weights, window, walls, moves, outs, extents)
    }

    /// The y pass: `dst` (= or +=, per `write`) src (a layer over `window`, zero outside
    /// `extent`) shifted along y by `shift` (whole cells, fraction); pieces beyond the first or
    /// last row stay there. The AVX-512 build when the CPU has it, else the AVX2 build when it
    /// has that, else the portable one.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn columns(
        &mut self,
        src: &[f64],
        window: Window,
        extent: Extent,
        shift: Shift,
        dst: &mut [f64],
        walls: (bool, bool),
        write: Write,
    ) {
        #[cfg(test)]
        if self.portable {
            return self.columns_portable(src, window, extent, shift, dst, walls, write);
        }
        #[cfg(target_arch = "x86_64")]
        if wide() {
            // SAFETY: the CPU has AVX2, AVX-512F and FMA, checked just above.
            return unsafe { self.columns_avx512(src, window, extent, shift, dst, walls, write) };
        }
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            return unsafe { self.columns_avx2(src, window, extent, shift, dst, walls, write) };
        }
        self.columns_portable(src, window, extent, shift, dst, walls, write)
    }

    /// [`Remap::columns`] for any CPU.
    #[inline(never)]
    #[allow(clippy::too_many_arguments)]
    fn columns_portable(
        &mut self,
        src: &[f64],
        window: Window,
        extent: Extent,
        shift: Shift,
        dst: &mut [f64],
        walls: (bool, bool),
        write: Write,
    ) {
        self.columns_body::<false>(src, window, extent, shift, dst, walls, write)
    }

    /// [`Remap::columns`] compiled for AVX2 (same operations, same order, same results).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn columns_avx2(
        &mut self,
        src: &[f64],
        window: Window,
        extent: Extent,
        shift: Shift,
        dst: &mut [f64],
        walls: (bool, bool),
        write: Write,
    ) {
        self.columns_body::<false>(src, window, extent, shift, dst, walls, write)
    }

    /// [`Remap::columns`] compiled for AVX-512 with fused multiply-adds (see
    /// [`Remap::rows_avx512`]).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma,avx512f")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn columns_avx512(
        &mut self,
        src: &[f64],
        window: Window,
        extent: Extent,
        shift: Shift,
        dst: &mut [f64],
        walls: (bool, bool),
        write: Write,
    ) {
        self.columns_body::<true>(src, window, extent, shift, dst, walls, write)
    }
}

#[cfg(test)]
mod tests;

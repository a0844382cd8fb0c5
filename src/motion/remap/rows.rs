//! The x pass: every row of a layer shifted along x by each of several moves at once, over the
//! columns that hold mass only.
//!
//! Each row is read once (times h(theta | x, y) cell by cell when the pass redraws headings),
//! its mass and span found; then for each move the right pieces, the first-moment fix-up and
//! the placement. Every row of a layer is computed as the same line of columns ([`Lines`]), so
//! that the loops have no ends or remainders to mind and the y pass, which reads only those
//! columns, gets widths of whole vectors too.

#[cfg(target_arch = "x86_64")]
use super::pieces::Pieces;
use super::pieces::{line_pieces_in, placement, restore_first_moment};
use super::place::{add_shifted, pile_at_walls, place_line_in, place_pieces};
#[cfg(target_arch = "x86_64")]
use super::wide_rows::{self, read_block, Block, BlockShift, LANES};
use super::{Extent, Move, Remap, Shift, Source};
use crate::grid::Window;

/// Cells a line of [`Lines`] is rounded up to a multiple of: the vector loops then have no
/// remainder (four f64 to an AVX2 register).
pub(super) const LINE_GROUP: usize = 4;

/// The rows and columns of a layer (window-local) outside which it is exactly zero, for the
/// x pass: every row of it is remapped as the same line of columns x0..x1, the union of the
/// rows' spans and one cell after it (for the right part of the last cell), rounded up to
/// whole groups of [`LINE_GROUP`] cells. The extra cells are zero, so their pieces are
/// zero and add nothing, and every value computed for a cell with mass is what the row's own
/// span gives, in the same order.
#[derive(Debug, Clone, Copy)]
pub(super) struct Lines {
    x0: usize,
    x1: usize,
    y0: usize,
    y1: usize,
}

impl Lines {
    /// The lines of `layer` over `window`, `None` when it is all zero; each row's own span
    /// ([`span`], window-local) into `spans`.
    #[inline(always)]
    fn of<const WIDE: bool>(
        layer: Source<'_>,
        window: Window,
        spans: &mut Vec<Option<(usize, usize)>>,
    ) -> Option<Lines> {
        let (mut x0, mut x1, mut y0, mut y1) = (usize::MAX, 0, usize::MAX, 0);
        let left = layer.place.x0;
        spans.clear();
        for iy in 0..window.ny {
            let row_span = layer
                .row(iy)
                .and_then(span_in::<WIDE>)
                .map(|(a, b)| (left + a, left + b));
            if let Some((a, b)) = row_span {
                (x0, x1, y0, y1) = (x0.min(a), x1.max(b), y0.min(iy), iy + 1);
            }
            spans.push(row_span);
        }
        if y0 >= y1 {
            return None;
        }
        let line = (x1 + 1 - x0).div_ceil(LINE_GROUP) * LINE_GROUP;
        Some(Lines {
            x0,
            x1: x0 + line,
            y0,
            y1,
        })
    }

    fn width(&self) -> usize {
        self.x1 - self.x0
    }

    /// The cells t0..t1 of a row of `nx` cells that the line shifted by `shift` lands on, if the
    /// shift has a fraction (a whole shift is a copy) and some of the line lands inside.
    fn target(&self, shift: Shift, nx: usize) -> Option<(usize, usize)> {
        let start = self.x0 as isize + shift.n;
        let (t0, t1) = (
            start.max(0),
            (start + self.width() as isize).min(nx as isize),
        );
        (shift.c > 0.0 && t0 < t1).then_some((t0 as usize, t1 as usize))
    }
}

/// From the first to one past the last non-zero value of `values`, or `None` when all are zero.
/// (Not inlined: in the large loops it is called from, its counters would live in memory.)
#[inline(never)]
fn span(values: &[f64]) -> Option<(usize, usize)> {
    let a = values.iter().position(|&m| m != 0.0)?;
    let b = values.iter().rposition(|&m| m != 0.0)? + 1;
    Some((a, b))
}

/// [`span`], in the AVX-512 build's loop when `WIDE` (the same span).
#[inline(always)]
fn span_in<const WIDE: bool>(values: &[f64]) -> Option<(usize, usize)> {
    #[cfg(target_arch = "x86_64")]
    if WIDE {
        // SAFETY: `WIDE` is set only in the AVX-512 build of the pass, which runs only on a
        // CPU with AVX-512F (`Remap::rows`).
        return unsafe { super::wide::span(values) };
    }
    span(values)
}

/// [`sum`], in the AVX-512 build's loop when `WIDE` (the same eight partial sums, added at the
/// end in another order).
#[inline(always)]
fn sum_in<const WIDE: bool>(values: &[f64]) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if WIDE {
        // SAFETY: `WIDE` is set only in the AVX-512 build of the pass, which runs only on a
        // CPU with AVX-512F (`Remap::rows`).
        return unsafe { super::wide::sum(values) };
    }
    sum(values)
}

/// The sum of `values` in eight running partial sums (so the loop vectorises and does not wait
/// on one chain of additions), added at the end.
#[inline(always)]
fn sum(values: &[f64]) -> f64 {
    let mut lanes = [0.0; 8];
    let chunks = values.chunks_exact(8);
    let rest: f64 = chunks.remainder().iter().sum();
    for chunk in chunks {
        for (lane, v) in lanes.iter_mut().zip(chunk) {
            *lane += v;
        }
    }
    lanes.iter().sum::<f64>() + rest
}

/// One row of the x pass as read: `padded` holds it with two zeros each side (cell i at
/// i + 2, zeros beyond a line of [`Lines`] too), its cells a..b hold all its mass, `mass`.
#[derive(Debug, Clone, Copy)]
struct Row<'a> {
    padded: &'a [f64],
    a: usize,
    b: usize,
    mass: f64,
}

impl Remap {
    /// The body of [`Remap::rows`], compiled into its portable, its AVX2 and (`WIDE`) its
    /// AVX-512 build.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub(super) fn rows_body<const WIDE: bool>(
        &mut self,
        src: Source<'_>,
        weights: Option<(&[f64], usize)>,
        window: Window,
        walls: (bool, bool),
        moves: &[Move],
        outs: &mut [Vec<f64>],
        extents: &mut [Extent],
    ) {
        let nx = window.nx;
        self.fit(nx);
        let extents = &mut extents[..moves.len()];
        extents.iter_mut().for_each(|e| *e = Extent::EMPTY);
        // The rows and columns where `src` holds mass: every line of the pass is computed over
        // the same columns (the union of its rows' spans), so that its loops have no ends to
        // mind and its output rows need no zeros around them (see `Lines`).
        let Remap {
            padded,
            right,
            line_right,
            spans,
            lines,
            same_source,
            block_cells,
            block_pieces,
            ..
        } = self;
        if !std::mem::take(same_source) {
            *lines = Lines::of::<WIDE>(src, window, spans);
        }
        // (Else the layer the last pass read, unchanged: its lines and spans stand.)
        let Some(lines) = *lines else {
            return;
        };
        let pass = Pass {
            src,
            weights,
            window,
            walls,
            moves,
            lines,
            spans,
        };
        let mut buffers = RowBuffers {
            padded,
            right,
            line_right,
        };
        #[cfg(target_arch = "x86_64")]
        if WIDE
            && moves
                .iter()
                .any(|mv| block_target(mv, &lines, nx).is_some())
        {
            for y in (lines.y0..lines.y1).step_by(LANES) {
                let block = (&mut block_cells[..], &mut block_pieces[..]);
                shift_block(&pass, y, &mut buffers, block, outs, extents);
            }
            return;
        }
        for iy in lines.y0..lines.y1 {
            shift_one_row::<WIDE>(&pass, iy, &mut buffers, outs, extents, |_| true);
        }
    }
}

/// What an x pass reads: the layer, its weights, window and walls, the moves, the lines of
/// the layer and its rows' own spans.
struct Pass<'a> {
    src: Source<'a>,
    weights: Option<(&'a [f64], usize)>,
    window: Window,
    walls: (bool, bool),
    moves: &'a [Move],
    lines: Lines,
    spans: &'a [Option<(usize, usize)>],
}

/// The row buffers of the x pass done row by row.
struct RowBuffers<'a> {
    padded: &'a mut [f64],
    right: &'a mut [f64],
    line_right: &'a mut [f64],
}

/// Row `iy` of `pass` read, and shifted by each move `takes` accepts into its output (all of
/// them zero when the row is empty).
#[inline(always)]
fn shift_one_row<const WIDE: bool>(
    pass: &Pass<'_>,
    iy: usize,
    buffers: &mut RowBuffers<'_>,
    outs: &mut [Vec<f64>],
    extents: &mut [Extent],
    takes: impl Fn(&Move) -> bool,
) {
    let nx = pass.window.nx;
    let (window, moves) = (pass.window, pass.moves);
    // (A row of the lines lies among the source's stored rows.)
    let row = (pass.src.row(iy).unwrap_or(&[]), pass.src.place.x0);
    let padded = &mut *buffers.padded;
    let Some(row) = read_row::<WIDE>(row, pass.weights, window, iy, pass.spans[iy], padded) else {
        zero_row(pass, iy, outs);
        return;
    };
    for (j, mv) in moves.iter().enumerate().filter(|(_, mv)| takes(mv)) {
        let out = &mut outs[j][iy * nx..(iy + 1) * nx];
        let (line_right, right) = (&mut *buffers.line_right, &mut *buffers.right);
        let (x0, x1) = shift_row::<WIDE>(row, &pass.lines, mv, pass.walls, out, line_right, right);
        extents[j].include(iy, x0, x1);
    }
}

/// Row `iy` of every move's output zeroed: an empty row between rows with mass, which the y
/// pass reads as zeros.
#[inline(always)]
fn zero_row(pass: &Pass<'_>, iy: usize, outs: &mut [Vec<f64>]) {
    let nx = pass.window.nx;
    for out in outs[..pass.moves.len()].iter_mut() {
        out[iy * nx..(iy + 1) * nx].fill(0.0);
    }
}

/// Where the AVX-512 block pass lands the line of `lines` moved by `mv` (the cells t0..t1 of
/// its rows), when it takes that move: a parabolic shift with a fraction landing some of the
/// line inside (`Lines::target`).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn block_target(mv: &Move, lines: &Lines, nx: usize) -> Option<(usize, usize)> {
    match mv.x.pieces {
        Pieces::Taps(_) => lines.target(mv.x, nx),
        _ => None,
    }
}

/// Whether the block pass takes the row whose cells a..b hold its mass for `mv`: when it
/// lands the line inside ([`block_target`]) and the row's own cells do not all land beyond one
/// end, as [`shift_row`] would take [`shift_line`].
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn block_takes(mv: &Move, lines: &Lines, nx: usize, (a, b): (usize, usize)) -> bool {
    let n = mv.x.n;
    block_target(mv, lines, nx).is_some() && a as isize + n < nx as isize && b as isize + n > 0
}

/// The cells a..b of row `l` of a block as read into `cells` from column `col`
/// ([`read_block`]: cell i of the row is value l of vector i - col, after the weights) from the
/// first to one past the last with mass, given the row's own span `own` before the weights
/// (the span when the pass has none, `weighted` false), `None` when none has mass.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn weighted_span(
    (cells, col): (&[f64], isize),
    l: usize,
    weighted: bool,
    own: Option<(usize, usize)>,
) -> Option<(usize, usize)> {
    let (a, b) = own?;
    if !weighted {
        return Some((a, b));
    }
    let with_mass = |i: &usize| cells[(*i as isize - col) as usize * LANES + l] != 0.0;
    if with_mass(&a) && with_mass(&(b - 1)) {
        return Some((a, b));
    }
    let first = (a..b).find(with_mass)?;
    let last = (a..b).rev().find(with_mass)?;
    Some((first, last + 1))
}

/// Rows y..y + 8 of `pass` (fewer at the end of its lines), eight rows at a time in
/// `wide_rows.rs`'s kernel for every move it takes ([`block_takes`]); the rest row by row as
/// the AVX-512 build does them ([`shift_one_row`]). `block` are the kernel's scratches.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn shift_block(
    pass: &Pass<'_>,
    y: usize,
    buffers: &mut RowBuffers<'_>,
    (cells, pieces): (&mut [f64], &mut [f64]),
    outs: &mut [Vec<f64>],
    extents: &mut [Extent],
) {
    let (window, lines) = (pass.window, pass.lines);
    let nx = window.nx;
    let count = (lines.y1 - y).min(LANES);
    let weights = pass.weights.map(|(h, stride)| {
        let start = (window.y0 + y) * stride + window.x0;
        (&h[start..], stride)
    });
    // (The rows of the lines lie among the source's stored rows.)
    let place = pass.src.place;
    let block = Block {
        rows: &pass.src.values[(y - place.y0) * place.nx..(y + count - place.y0) * place.nx],
        stride: place.nx,
        x0: place.x0,
        weights,
        nx,
        count,
    };
    let (x0, width) = (lines.x0, lines.width());
    // The line's cells with the stencil's two either side, and one more for its roll.
    let groups = (width + 5).div_ceil(LANES);
    let col = x0 as isize - 2;
    // SAFETY: this build runs only on a CPU with AVX-512F and FMA (`Remap::rows`).
    let mass = unsafe { read_block(&block, col, groups, cells) };
    let mut masses = [0.0; LANES];
    // SAFETY: as above; `masses` holds eight values.
    unsafe { std::arch::x86_64::_mm512_storeu_pd(masses.as_mut_ptr(), mass) };
    // Each row's cells with mass after the weights, none when it is empty. (A loop, not
    // `array::from_fn`, whose closure LLVM left out of line: a call per row.)
    let mut spans = [None; LANES];
    for (l, span) in spans[..count].iter_mut().enumerate() {
        let iy = y + l;
        if masses[l] != 0.0 {
            let read = (&cells[..], col);
            *span = weighted_span(read, l, weights.is_some(), pass.spans[iy]);
        }
    }
    // The rows the kernel takes for every move (bit l: row l).
    let mut taken = u8::MAX;
    for (j, mv) in pass.moves.iter().enumerate() {
        let Some(target) = block_target(mv, &lines, nx) else {
            taken = 0;
            continue;
        };
        let mut lanes = 0u8;
        for (l, span) in spans.iter().enumerate() {
            if span.is_some_and(|span| block_takes(mv, &lines, nx, span)) {
                lanes |= 1 << l;
                extents[j].include(y + l, target.0, target.1);
            }
        }
        taken &= lanes;
        let Pieces::Taps(taps) = mv.x.pieces else {
            continue;
        };
        let shift = BlockShift {
            taps,
            c: mv.x.c,
            n: mv.x.n,
            scale: mv.scale,
            x0,
            width,
            nx,
            target,
        };
        let out = &mut outs[j][y * nx..(y + count) * nx];
        if lanes != 0 {
            // SAFETY: as above.
            unsafe { wide_rows::shift_block(&shift, cells, mass, pieces, out, lanes) };
        }
    }
    shift_rows_left_over(pass, y, (&spans[..count], taken), buffers, outs, extents);
}

/// The rows of the block at row `y` (their `spans` after the weights) and the moves that the
/// block kernel did not take, row by row, but for the rows it took for every move (bit l of
/// `taken`: row y + l); an empty row is zeroed in every output (the y pass reads it).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
fn shift_rows_left_over(
    pass: &Pass<'_>,
    y: usize,
    (spans, taken): (&[Option<(usize, usize)>], u8),
    buffers: &mut RowBuffers<'_>,
    outs: &mut [Vec<f64>],
    extents: &mut [Extent],
) {
    let (lines, nx) = (pass.lines, pass.window.nx);
    for (l, span) in spans.iter().enumerate() {
        match *span {
            Some(_) if taken & (1 << l) != 0 => {}
            Some(span) => {
                let takes = |mv: &Move| !block_takes(mv, &lines, nx, span);
                shift_one_row::<true>(pass, y + l, buffers, outs, extents, takes);
            }
            None => zero_row(pass, y + l, outs),
        }
    }
}

/// Reads row `iy` of the layer, its stored cells `row.0` from column `row.1` and zeros around
/// them, into `padded` (times the whole-field `weights`, rows of `.1` cells, when given) and
/// finds its mass and span, `None` when it is empty. `own_span` is the span of the row as it
/// was before the weights.
#[inline(always)]
fn read_row<'a, const WIDE: bool>(
    (row, left): (&[f64], usize),
    weights: Option<(&[f64], usize)>,
    window: Window,
    iy: usize,
    own_span: Option<(usize, usize)>,
    padded: &'a mut [f64],
) -> Option<Row<'a>> {
    let nx = window.nx;
    let inner = &mut padded[2..nx + 2];
    let (before, rest) = inner.split_at_mut(left);
    let (stored, after) = rest.split_at_mut(row.len());
    before.fill(0.0);
    after.fill(0.0);
    match weights {
        None => stored.copy_from_slice(row),
        Some((h, stride)) => {
            let start = (window.y0 + iy) * stride + window.x0 + left;
            let h = &h[start..start + row.len()];
            for ((o, m), p) in stored.iter_mut().zip(row).zip(h) {
                *o = m * p;
            }
        }
    }
    let inner = &padded[2..nx + 2];
    // Only the cells from the first to the last with mass move anything; the two cells
    // either side of them (zero) complete the stencils.
    // (Mass is never negative, so a row whose sum is zero is empty.)
    let mass = sum_in::<WIDE>(inner);
    debug_assert!(inner.iter().all(|&m| m >= 0.0), "negative mass");
    // The row's span unless the weights zero one of its end cells.
    let span = match own_span {
        _ if mass == 0.0 => None,
        Some((a, b)) if inner[a] != 0.0 && inner[b - 1] != 0.0 => Some((a, b)),
        _ => span(inner),
    };
    let (a, b) = span?;
    Some(Row { padded, a, b, mass })
}

/// `out` = `row` moved along x by `mv`, scaled; returns the columns x0..x1 of `out` that may be
/// non-zero. `line_right` and `right` are buffers for the right pieces.
#[inline(always)]
fn shift_row<const WIDE: bool>(
    row: Row<'_>,
    lines: &Lines,
    mv: &Move,
    walls: (bool, bool),
    out: &mut [f64],
    line_right: &mut [f64],
    right: &mut [f64],
) -> (usize, usize) {
    let nx = out.len();
    let Row { padded, a, b, mass } = row;
    let len = b - a;
    let q = &padded[a..b + 4];
    let mid = &q[2..len + 2];
    let Shift { n, c, pieces } = mv.x;
    let offset = a as isize + n;
    let split = (c > 0.0) as isize;
    debug_assert!(walls.0 || offset >= 0, "shift leaves the window");
    debug_assert!(
        walls.1 || b as isize + n + split <= nx as isize,
        "shift leaves the window"
    );
    if let Some((t0, t1)) = lines.target(mv.x, nx).filter(|_| {
        // (Unless the row's own cells all land beyond one end.)
        offset < nx as isize && offset + len as isize > 0
    }) {
        shift_line::<WIDE>(row, lines, mv, (t0, t1), out, line_right);
        return (t0, t1);
    }
    let last = (b as isize - 1 + n + split).clamp(0, nx as isize - 1);
    let landed = (offset.clamp(0, nx as isize - 1) as usize, last as usize + 1);
    if c == 0.0 {
        out.fill(0.0);
        add_shifted(out, mid, offset, mv.scale);
        return landed;
    }
    let right = &mut right[..len];
    let total = line_pieces_in::<WIDE>(&pieces, q, right).unwrap_or_else(|| sum(right));
    let (up, down) = restore_first_moment(c, mass, total);
    place_pieces::<WIDE>(out, mid, right, offset, placement(up, down, mv.scale));
    landed
}

/// [`shift_row`] for a fractional shift that lands the line of `lines` on the cells t0..t1 of
/// `out`: one loop over the line's cells, then what lands beyond the row's ends.
#[inline(always)]
fn shift_line<const WIDE: bool>(
    row: Row<'_>,
    lines: &Lines,
    mv: &Move,
    (t0, t1): (usize, usize),
    out: &mut [f64],
    line_right: &mut [f64],
) {
    let Row { padded, a, b, mass } = row;
    let Shift { n, c, pieces } = mv.x;
    let (x0, line) = (lines.x0, lines.width());
    let r = &mut line_right[..line + 1];
    r[0] = 0.0;
    let cells = &padded[x0..x0 + line + 4];
    let total = line_pieces_in::<WIDE>(&pieces, cells, &mut r[1..]);
    let own = &r[1 + a - x0..1 + b - x0];
    // (The cells of the line beyond the row's own are zero, and so are their pieces.)
    let total = total.unwrap_or_else(|| sum(own));
    let (up, down) = restore_first_moment(c, mass, total);
    let coef = placement(up, down, mv.scale);
    // Cell t of the row takes line cell t - x0 - n.
    let skip = (t0 as isize - x0 as isize - n) as usize;
    let m = &padded[x0 + 1 + skip..x0 + line + 2];
    place_line_in::<WIDE>(&mut out[t0..t1], m, &r[skip..], coef);
    let mid = &padded[a + 2..b + 2];
    pile_at_walls(out, mid, own, a as isize + n, coef);
}

//! The AVX-512 build's inner loops: the parabolic right pieces and the placement of the x pass,
//! and the whole parabolic y pass strip by strip of eight columns ([`tapped_columns`]), on
//! eight f64 a vector, with fused multiply-adds.
//!
//! Each loop computes what its portable counterpart (`pieces.rs`, `place.rs`, `columns.rs`)
//! computes, with the multiply-adds fused: every fused operation rounds once where the
//! portable pair rounds twice, so a value differs from the portable one by a few units in the
//! last place (the remap's tests hold the whole passes within 1e-13 of the largest value). The
//! operations are otherwise the same, so mass stays conserved to rounding and every piece is
//! clipped to [0, m] as before. A line's last cells (fewer than eight) are done under a mask.
//!
//! Every function here needs AVX-512F and FMA: the callers are compiled into
//! [`Remap::rows_avx512`](super::Remap) and [`Remap::columns_avx512`](super::Remap), which run
//! only on a CPU that has them.

use std::arch::x86_64::{
    __m512d, __mmask8, _mm512_add_pd, _mm512_cmp_pd_mask, _mm512_div_pd, _mm512_fmadd_pd,
    _mm512_loadu_pd, _mm512_mask_blend_pd, _mm512_mask_storeu_pd, _mm512_maskz_loadu_pd,
    _mm512_maskz_mov_pd, _mm512_max_pd, _mm512_min_pd, _mm512_mul_pd, _mm512_reduce_add_pd,
    _mm512_set1_pd, _mm512_setzero_pd, _mm512_storeu_pd, _mm512_sub_pd, _CMP_GT_OQ, _CMP_LT_OQ,
    _CMP_NEQ_UQ,
};

/// Values of a vector.
const LANES: usize = 8;

/// The lanes of the first `n` (< 8) values.
#[inline(always)]
fn mask(n: usize) -> __mmask8 {
    ((1u32 << n) - 1) as __mmask8
}

/// Eight values from `p` (`n` of them under a mask when `n` < 8, zeros after).
///
/// # Safety
/// `p` is valid for reading `n.min(8)` values; the CPU has AVX-512F.
#[inline]
#[target_feature(enable = "avx512f")]
unsafe fn load(p: *const f64, n: usize) -> __m512d {
    if n >= LANES {
        _mm512_loadu_pd(p)
    } else {
        _mm512_maskz_loadu_pd(mask(n), p)
    }
}

/// Stores the first `n.min(8)` values of `v` at `p`.
///
/// # Safety
/// `p` is valid for writing `n.min(8)` values; the CPU has AVX-512F.
#[inline]
#[target_feature(enable = "avx512f")]
unsafe fn store(p: *mut f64, v: __m512d, n: usize) {
    if n >= LANES {
        _mm512_storeu_pd(p, v)
    } else {
        _mm512_mask_storeu_pd(p, mask(n), v)
    }
}

/// The parabolic right pieces of eight cells from their taps (see `pieces::Pieces`), clipped to
/// [0, max(m, 0)]: the five products summed as (w0 m-2 + w1 m-1 + w2 m) + (w3 m+1 + w4 m+2),
/// fused.
#[inline]
#[target_feature(enable = "avx512f,fma")]
pub(super) fn tapped(w: &[__m512d; 5], cells: [__m512d; 5]) -> __m512d {
    let [m2, m1, m, p1, p2] = cells;
    let low = _mm512_fmadd_pd(w[2], m, _mm512_fmadd_pd(w[1], m1, _mm512_mul_pd(w[0], m2)));
    let high = _mm512_fmadd_pd(w[4], p2, _mm512_mul_pd(w[3], p1));
    let zero = _mm512_setzero_pd();
    let top = _mm512_max_pd(m, zero);
    _mm512_min_pd(_mm512_max_pd(_mm512_add_pd(low, high), zero), top)
}

/// [`tapped`] with the five products summed in one chain of fused multiply-adds, w0 m-2 first:
/// one operation fewer, a few units in the last place from the portable order (the y pass's
/// pieces, [`strip_pieces`]).
#[inline]
#[target_feature(enable = "avx512f,fma")]
pub(super) fn tapped_chain(w: &[__m512d; 5], cells: [__m512d; 5]) -> __m512d {
    let [m2, m1, m, p1, p2] = cells;
    let s = _mm512_fmadd_pd(w[1], m1, _mm512_mul_pd(w[0], m2));
    let s = _mm512_fmadd_pd(
        w[4],
        p2,
        _mm512_fmadd_pd(w[3], p1, _mm512_fmadd_pd(w[2], m, s)),
    );
    let zero = _mm512_setzero_pd();
    _mm512_min_pd(_mm512_max_pd(s, zero), _mm512_max_pd(m, zero))
}

/// The five taps, each in every lane.
#[inline]
#[target_feature(enable = "avx512f")]
pub(super) fn splat_taps(taps: &[f64; 5]) -> [__m512d; 5] {
    [
        _mm512_set1_pd(taps[0]),
        _mm512_set1_pd(taps[1]),
        _mm512_set1_pd(taps[2]),
        _mm512_set1_pd(taps[3]),
        _mm512_set1_pd(taps[4]),
    ]
}

/// The sum of `values`, in eight lanes added at the end.
#[inline]
#[target_feature(enable = "avx512f")]
pub(super) fn sum(values: &[f64]) -> f64 {
    let (len, v) = (values.len(), values.as_ptr());
    let mut lanes = _mm512_setzero_pd();
    for i in (0..len).step_by(LANES) {
        // SAFETY: values i..i + (len - i).min(8) are in bounds; the CPU has AVX-512F (this
        // function's contract).
        lanes = _mm512_add_pd(lanes, unsafe { load(v.add(i), len - i) });
    }
    _mm512_reduce_add_pd(lanes)
}

/// `rows::span`: from the first to one past the last non-zero value of `values` (eight
/// compared at a time), or `None` when all are zero.
#[inline]
#[target_feature(enable = "avx512f")]
pub(super) fn span(values: &[f64]) -> Option<(usize, usize)> {
    let (len, v) = (values.len(), values.as_ptr());
    let mut found: Option<(usize, usize)> = None;
    for i in (0..len).step_by(LANES) {
        // SAFETY: values i..i + (len - i).min(8) are in bounds; the CPU has AVX-512F (this
        // function's contract). (A masked load leaves zeros beyond the end.)
        let eight = unsafe { load(v.add(i), len - i) };
        // (`!=` as Rust's: true of a NaN too.)
        let with_mass = _mm512_cmp_pd_mask::<_CMP_NEQ_UQ>(eight, _mm512_setzero_pd());
        if with_mass != 0 {
            let first = found.map_or(i + with_mass.trailing_zeros() as usize, |(a, _)| a);
            found = Some((first, i + LANES - with_mass.leading_zeros() as usize));
        }
    }
    found
}

/// `pieces::line_pieces` for the parabolic taps: the right piece of every cell of a line into
/// `out`, the line given with two cells before and after it (`cells[i + 2]` is cell i).
/// Returns the pieces' sum.
#[inline]
#[target_feature(enable = "avx512f,fma")]
pub(super) fn tapped_line(taps: &[f64; 5], cells: &[f64], out: &mut [f64]) -> f64 {
    let len = out.len();
    assert!(cells.len() >= len + 4, "a line needs two cells either side");
    let w = splat_taps(taps);
    let (c, o) = (cells.as_ptr(), out.as_mut_ptr());
    let mut total = _mm512_setzero_pd();
    for i in (0..len).step_by(LANES) {
        let n = len - i;
        // SAFETY: cells i..i + n.min(8) + 4 and out i..i + n.min(8) are in bounds (asserted
        // above), and the CPU has AVX-512F (this function's contract).
        unsafe {
            let around = [
                load(c.add(i), n),
                load(c.add(i + 1), n),
                load(c.add(i + 2), n),
                load(c.add(i + 3), n),
                load(c.add(i + 4), n),
            ];
            let p = tapped(&w, around);
            store(o.add(i), p, n);
            // (A masked load leaves zeros beyond the line, whose pieces are zero.)
            total = _mm512_add_pd(total, p);
        }
    }
    _mm512_reduce_add_pd(total)
}

/// `pieces::row_pieces` for the parabolic taps: row iy's right pieces across its columns from
/// the rows iy - 2 ..= iy + 2 (`rows`, at least as wide as `out`), each column's mass and
/// piece added to `mass` and `sums`.
#[inline]
#[target_feature(enable = "avx512f,fma")]
pub(super) fn tapped_row(
    taps: &[f64; 5],
    rows: [&[f64]; 5],
    out: &mut [f64],
    mass: &mut [f64],
    sums: &mut [f64],
) {
    let width = out.len();
    assert!(
        rows.iter().all(|r| r.len() >= width) && mass.len() >= width && sums.len() >= width,
        "rows narrower than the output"
    );
    let w = splat_taps(taps);
    let (o, ms, ss) = (out.as_mut_ptr(), mass.as_mut_ptr(), sums.as_mut_ptr());
    for x in (0..width).step_by(LANES) {
        let n = width - x;
        // SAFETY: every slice holds at least `width` values (asserted above), so x..x + n.min(8)
        // is in bounds; the CPU has AVX-512F (this function's contract).
        unsafe {
            let [m2, m1, m, p1, p2] = rows;
            let around = [
                load(m2.as_ptr().add(x), n),
                load(m1.as_ptr().add(x), n),
                load(m.as_ptr().add(x), n),
                load(p1.as_ptr().add(x), n),
                load(p2.as_ptr().add(x), n),
            ];
            let p = tapped(&w, around);
            store(o.add(x), p, n);
            store(ms.add(x), _mm512_add_pd(load(ms.add(x), n), around[2]), n);
            store(ss.add(x), _mm512_add_pd(load(ss.add(x), n), p), n);
        }
    }
}

/// The placement of eight cells: a m + b m_before + c (r_before - r), fused as
/// c (r_before - r) + (a m + b m_before), and clipped at zero.
///
/// Why the clip: a cell whose left part is exactly empty (its right piece clipped to its whole
/// mass, a = c) gets a m - c r = 0 exactly from the portable build, both products rounded
/// alike; fused, the difference of the exact product and the rounded one is left, a few units
/// in the last place either side of zero. The clip keeps every cell non-negative at the cost
/// of that much mass (within the remap's stated tolerance).
#[inline]
#[target_feature(enable = "avx512f,fma")]
pub(super) fn placed(
    coef: [__m512d; 3],
    m: __m512d,
    m_before: __m512d,
    r: __m512d,
    r_before: __m512d,
) -> __m512d {
    let [a, b, c] = coef;
    let parts = _mm512_fmadd_pd(a, m, _mm512_mul_pd(b, m_before));
    let v = _mm512_fmadd_pd(c, _mm512_sub_pd(r_before, r), parts);
    _mm512_max_pd(v, _mm512_setzero_pd())
}

/// `place::place_line`: out[i] = the left part of cell i of a line and the right part of cell
/// i - 1, fixed up and scaled by the placement coefficients (a, b, c); `mid` and `right` start
/// one cell before the line.
#[inline]
#[target_feature(enable = "avx512f,fma")]
pub(super) fn place_line(out: &mut [f64], mid: &[f64], right: &[f64], coef: (f64, f64, f64)) {
    let len = out.len();
    assert!(
        mid.len() > len && right.len() > len,
        "a line needs its cell before"
    );
    let coef = [
        _mm512_set1_pd(coef.0),
        _mm512_set1_pd(coef.1),
        _mm512_set1_pd(coef.2),
    ];
    let (o, m, r) = (out.as_mut_ptr(), mid.as_ptr(), right.as_ptr());
    for i in (0..len).step_by(LANES) {
        let n = len - i;
        // SAFETY: out i..i + n.min(8) and mid, right i..i + 1 + n.min(8) are in bounds
        // (asserted above); the CPU has AVX-512F (this function's contract).
        unsafe {
            let (m_before, r_before) = (load(m.add(i), n), load(r.add(i), n));
            let (mi, ri) = (load(m.add(i + 1), n), load(r.add(i + 1), n));
            store(o.add(i), placed(coef, mi, m_before, ri, r_before), n);
        }
    }
}

/// One row of the y pass's placement (`columns::place_rows`): out[x] = (or +=, when `add`)
/// a[x] m[x] + b[x] m_before[x] + c[x] (r_before[x] - r[x]), per column coefficients.
#[inline]
#[target_feature(enable = "avx512f,fma")]
pub(super) fn place_row(
    out: &mut [f64],
    (m, m_before): (&[f64], &[f64]),
    (r, r_before): (&[f64], &[f64]),
    (a, b, c): (&[f64], &[f64], &[f64]),
    add: bool,
) {
    let width = out.len();
    assert!(
        [m, m_before, r, r_before, a, b, c]
            .iter()
            .all(|s| s.len() >= width),
        "rows narrower than the output"
    );
    let o = out.as_mut_ptr();
    for x in (0..width).step_by(LANES) {
        let n = width - x;
        // SAFETY: every slice holds at least `width` values (asserted above); the CPU has
        // AVX-512F (this function's contract).
        unsafe {
            let coef = [
                load(a.as_ptr().add(x), n),
                load(b.as_ptr().add(x), n),
                load(c.as_ptr().add(x), n),
            ];
            let (mi, m_before) = (
                load(m.as_ptr().add(x), n),
                load(m_before.as_ptr().add(x), n),
            );
            let (ri, r_before) = (
                load(r.as_ptr().add(x), n),
                load(r_before.as_ptr().add(x), n),
            );
            let mut v = placed(coef, mi, m_before, ri, r_before);
            if add {
                v = _mm512_add_pd(load(o.add(x), n), v);
            }
            store(o.add(x), v, n);
        }
    }
}

/// A parabolic y pass (`columns.rs`, for `Pieces::Taps`): the source layer's rows y0..y1 over
/// columns x0..x0 + width (zero elsewhere) shifted by n + c rows into a destination of `rows`
/// rows, both `nx` cells wide.
#[derive(Clone, Copy)]
pub(super) struct ColumnPass<'a> {
    pub(super) src: &'a [f64],
    pub(super) nx: usize,
    pub(super) x0: usize,
    pub(super) width: usize,
    pub(super) y0: usize,
    pub(super) y1: usize,
    pub(super) rows: usize,
    pub(super) n: isize,
    pub(super) c: f64,
    pub(super) taps: [f64; 5],
    /// Whether the rows inside the destination are written (else added to).
    pub(super) set: bool,
}

/// The y pass of a parabolic shift (`columns.rs`'s `shift_columns` with its pieces, fix-up and
/// placement, and `Targets`' piles), done strip by strip of eight columns: down a strip the
/// five rows of the stencil, the column sums and the fix-up's coefficients stay in registers,
/// so each row costs one load and one store for its pieces (into `scratch`, eight values a
/// row) and two loads and a store for its placement. Down a strip the rows run in parts (the
/// stencil inside the source or past its end; the placement below the window, inside it,
/// above it), so no row tests where it is; strip s + 1's pieces are found before strip s is
/// placed, while the division of strip s's fix-up completes. Per column the operations of the
/// portable pass, fused: the pieces' five products in one chain ([`tapped_chain`]), and the
/// placement of a row added to the destination's value (or a pile) with that value inside its
/// chain ([`Placing::row`]); what lands beyond the first or the last row is added to it at the
/// end, as the piles are.
#[inline]
#[target_feature(enable = "avx512f,fma")]
pub(super) fn tapped_columns(pass: &ColumnPass<'_>, dst: &mut [f64], scratch: &mut [f64]) {
    let ColumnPass {
        nx,
        x0,
        width,
        y0,
        y1,
        rows,
        ..
    } = *pass;
    assert!(
        y0 < y1 && y1 <= rows && x0 + width <= nx,
        "the extent lies inside the window"
    );
    assert!(
        pass.src.len() >= rows * nx
            && dst.len() >= rows * nx
            && scratch.len() >= 2 * (y1 - y0) * LANES,
        "layers of the window's size"
    );
    let count = y1 - y0;
    let strip = |s: usize| Strip {
        col: x0 + s * LANES,
        lanes: mask((width - s * LANES).min(LANES)),
    };
    // Strip s + 1's pieces go into the other half of `scratch` from strip s's.
    let (even, odd) = scratch[..2 * count * LANES].split_at_mut(count * LANES);
    let halves = [even.as_mut_ptr(), odd.as_mut_ptr()];
    let strips = width.div_ceil(LANES);
    // SAFETY: rows y0..y1 of the source and 0..rows of `dst` hold every strip's lanes, columns
    // col..col + (width - s * 8).min(8) (asserted above: x0 + width <= nx, layers of rows * nx),
    // each half of `scratch` holds y1 - y0 rows of eight; the CPU has AVX-512F and FMA (this
    // function's contract).
    unsafe {
        let mut sums = strip_pieces(pass, strip(0), halves[0]);
        for s in 0..strips {
            let coef = fix_up(pass.c, sums.0, sums.1);
            if s + 1 < strips {
                sums = strip_pieces(pass, strip(s + 1), halves[(s + 1) % 2]);
            }
            place_strip(pass, strip(s), halves[s % 2], coef, dst.as_mut_ptr());
        }
    }
}

/// A strip of [`tapped_columns`]: its first column and which of its eight lanes are in the
/// extent.
#[derive(Clone, Copy)]
struct Strip {
    col: usize,
    lanes: __mmask8,
}

/// The right pieces down a strip into `pieces` (eight values a row), and each column's mass and
/// pieces' sum.
///
/// # Safety
/// As for [`tapped_columns`]'s loop: the strip's lanes are in the source's rows y0..y1, and
/// `pieces` holds y1 - y0 rows of eight; the CPU has AVX-512F and FMA.
#[inline]
#[target_feature(enable = "avx512f,fma")]
unsafe fn strip_pieces(
    pass: &ColumnPass<'_>,
    strip: Strip,
    pieces: *mut f64,
) -> (__m512d, __m512d) {
    let (w, zero) = (splat_taps(&pass.taps), _mm512_setzero_pd());
    let (nx, count, lanes) = (pass.nx, pass.y1 - pass.y0, strip.lanes);
    let src = pass.src.as_ptr().add(pass.y0 * nx + strip.col);
    let row = |i: usize| {
        if i < count {
            _mm512_maskz_loadu_pd(lanes, src.add(i * nx))
        } else {
            zero
        }
    };
    // Rows i - 2 ..= i + 2 of the strip, rolled down one row at a time.
    let mut around = [zero, zero, row(0), row(1), row(2)];
    let mut sums = (zero, zero);
    // The rows whose stencil reaches into the source, then the last (up to) three.
    let inside = count.saturating_sub(3);
    for i in 0..inside {
        let next = _mm512_maskz_loadu_pd(lanes, src.add((i + 3) * nx));
        piece_row(&w, &mut around, &mut sums, pieces.add(i * LANES), next);
    }
    for i in inside..count {
        piece_row(&w, &mut around, &mut sums, pieces.add(i * LANES), zero);
    }
    sums
}

/// One row of [`strip_pieces`]: the right pieces of the middle row of `around` stored at `out`
/// and added, with that row's mass, to `sums` (mass, pieces); then `around` rolled down onto
/// `next`.
///
/// # Safety
/// `out` is valid for writing eight values; the CPU has AVX-512F and FMA.
#[inline]
#[target_feature(enable = "avx512f,fma")]
unsafe fn piece_row(
    w: &[__m512d; 5],
    around: &mut [__m512d; 5],
    sums: &mut (__m512d, __m512d),
    out: *mut f64,
    next: __m512d,
) {
    let p = tapped_chain(w, *around);
    _mm512_storeu_pd(out, p);
    let [_, m1, m, p1, p2] = *around;
    *sums = (_mm512_add_pd(sums.0, m), _mm512_add_pd(sums.1, p));
    *around = [m1, m, p1, p2, next];
}

/// The first-moment fix-up of eight columns (`pieces::restore_first_moment` for the shift's
/// fraction `c`: the deficit over the headroom where it is positive, over the pieces where it
/// is negative, one division of the denominator the sign asks for) as the placement
/// coefficients [a, b, c] (`pieces::placement` with scale 1).
#[inline]
#[target_feature(enable = "avx512f")]
pub(super) fn fix_up(c: f64, mass: __m512d, sums: __m512d) -> [__m512d; 3] {
    let (zero, one) = (_mm512_setzero_pd(), _mm512_set1_pd(1.0));
    let deficit = _mm512_sub_pd(_mm512_mul_pd(_mm512_set1_pd(c), mass), sums);
    let (fills, takes) = (
        _mm512_cmp_pd_mask::<_CMP_GT_OQ>(deficit, zero),
        _mm512_cmp_pd_mask::<_CMP_LT_OQ>(deficit, zero),
    );
    let over = _mm512_mask_blend_pd(fills, sums, _mm512_sub_pd(mass, sums));
    let ratio = _mm512_div_pd(deficit, over);
    let up = _mm512_maskz_mov_pd(fills, ratio);
    let down = _mm512_maskz_mov_pd(takes, ratio);
    let keep = _mm512_sub_pd(one, up);
    [keep, up, _mm512_add_pd(keep, down)]
}

/// The placement down a strip: row t takes the left parts of row t - n and the right parts of
/// row t - n - 1 (`pieces`, eight values a row), the row after the last only right parts; what
/// lands beyond the first or the last row is added to it at the end.
///
/// # Safety
/// As for [`strip_pieces`], and `dst` holds the window's rows; the CPU has AVX-512F and FMA.
#[inline]
#[target_feature(enable = "avx512f,fma")]
unsafe fn place_strip(
    pass: &ColumnPass<'_>,
    strip: Strip,
    pieces: *const f64,
    coef: [__m512d; 3],
    dst: *mut f64,
) {
    let ColumnPass {
        nx, y0, y1, rows, ..
    } = *pass;
    let (count, lanes, zero) = (y1 - y0, strip.lanes, _mm512_setzero_pd());
    let mut placing = Placing {
        coef,
        src: pass.src.as_ptr().add(y0 * nx + strip.col),
        nx,
        pieces,
        lanes,
        before: (zero, zero),
    };
    // Source row i lands on row first + i: below the window for i < inside.0, above it from
    // inside.1 on; row `count` (right parts only) likewise.
    let first = y0 as isize + pass.n;
    let clamp = |t: isize| t.clamp(0, count as isize) as usize;
    let inside = (
        clamp(-first),
        clamp(rows as isize - first).max(clamp(-first)),
    );
    // (A pile starts at +0, to which the first non-negative part adds exactly.)
    let (mut below, mut above) = (zero, zero);
    for i in 0..inside.0 {
        below = placing.row(i, below);
    }
    let out = |i: usize| dst.offset((first + i as isize) * nx as isize + strip.col as isize);
    if pass.set {
        for i in inside.0..inside.1 {
            _mm512_mask_storeu_pd(out(i), lanes, placing.row(i, zero));
        }
    } else {
        for i in inside.0..inside.1 {
            let o = out(i);
            let v = placing.row(i, _mm512_maskz_loadu_pd(lanes, o));
            _mm512_mask_storeu_pd(o, lanes, v);
        }
    }
    for i in inside.1..count {
        above = placing.row(i, above);
    }
    // The row after the last, then the piles.
    let (m_before, r_before) = placing.before;
    let last = placed(coef, zero, m_before, zero, r_before);
    let t = first + count as isize;
    if t < 0 {
        below = _mm512_add_pd(below, last);
    } else if t >= rows as isize {
        above = _mm512_add_pd(above, last);
    } else {
        let o = dst.add(t as usize * nx + strip.col);
        let v = if pass.set {
            last
        } else {
            _mm512_add_pd(_mm512_maskz_loadu_pd(lanes, o), last)
        };
        _mm512_mask_storeu_pd(o, lanes, v);
    }
    let piled = (
        inside.0 > 0 || t < 0,
        inside.1 < count || t >= rows as isize,
    );
    for (pile, piled, t) in [(below, piled.0, 0), (above, piled.1, rows - 1)] {
        if piled {
            let o = dst.add(t * nx + strip.col);
            let v = _mm512_add_pd(_mm512_maskz_loadu_pd(lanes, o), pile);
            _mm512_mask_storeu_pd(o, lanes, v);
        }
    }
}

/// The placement of a strip row by row ([`place_strip`]): the coefficients, where the strip's
/// source rows and pieces are, and the row before's mass and pieces.
struct Placing {
    coef: [__m512d; 3],
    src: *const f64,
    nx: usize,
    pieces: *const f64,
    lanes: __mmask8,
    before: (__m512d, __m512d),
}

impl Placing {
    /// Row i of the placement, the left parts of source row i and the right parts of row i - 1,
    /// added to `onto` inside the fused chain, [`placed`]'s a m + b m_before + c (r_before - r)
    /// as c (r_before - r) + (a m + (b m_before + onto)) clipped at zero (with `onto` +0,
    /// [`placed`]'s bits).
    ///
    /// # Safety
    /// Row i of the strip's source (`src` + i nx, its lanes) and of `pieces` (+ 8 i, eight
    /// values) is in bounds; the CPU has AVX-512F and FMA.
    #[inline]
    #[target_feature(enable = "avx512f,fma")]
    unsafe fn row(&mut self, i: usize, onto: __m512d) -> __m512d {
        let m = _mm512_maskz_loadu_pd(self.lanes, self.src.add(i * self.nx));
        let r = _mm512_loadu_pd(self.pieces.add(i * LANES));
        let (m_before, r_before) = std::mem::replace(&mut self.before, (m, r));
        let [a, b, c] = self.coef;
        let parts = _mm512_fmadd_pd(a, m, _mm512_fmadd_pd(b, m_before, onto));
        let v = _mm512_fmadd_pd(c, _mm512_sub_pd(r_before, r), parts);
        _mm512_max_pd(v, _mm512_setzero_pd())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_span_runs_from_the_first_to_one_past_the_last_value_with_mass() {
        if !std::is_x86_feature_detected!("avx512f") {
            println!("no AVX-512F on this CPU");
            return;
        }
        let mut row = vec![0.0; 21];
        // SAFETY (each call): the CPU has AVX-512F, checked above.
        assert_eq!(unsafe { span(&row) }, None);
        assert_eq!(unsafe { span(&row[..0]) }, None);
        row[20] = 0.5;
        assert_eq!(unsafe { span(&row) }, Some((20, 21)));
        row[7] = 1e-300;
        assert_eq!(unsafe { span(&row) }, Some((7, 21)));
        row[20] = 0.0;
        row[0] = f64::NAN;
        assert_eq!(unsafe { span(&row) }, Some((0, 8)));
        assert_eq!(unsafe { span(&row[1..7]) }, None);
        row[16] = 2.0;
        assert_eq!(unsafe { span(&row[3..]) }, Some((4, 14)));
    }
}

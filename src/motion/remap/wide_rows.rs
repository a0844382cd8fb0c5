//! The AVX-512 build's parabolic x pass eight rows at a time: the eight lanes of a vector are
//! eight rows of the layer, so that a row's sum, its first-moment fix-up and its piles at the
//! walls are lanes of vectors instead of scalar work per row.
//!
//! A block of eight rows is read over the line of columns the whole pass computes (`rows.rs`'s
//! `Lines`) in groups of eight columns, each group transposed (column k of the eight rows into
//! one vector, [`transpose`]) into a column-major scratch; then for each move, as the y pass's
//! strips do down a column (`wide.rs`): the right pieces along the line with the five cells of
//! the stencil as whole vectors, the rows' sums of them, the fix-up's coefficients per row, and
//! the placement, eight output columns at a time transposed back into the eight rows. Per row
//! the same operations as the portable pass, fused as in `wide.rs` and the row's sums added in
//! another order, so within a few units in the last place of it.
//!
//! Every function here needs AVX-512F and FMA: the callers are compiled into
//! [`Remap::rows_avx512`](super::Remap), which runs only on a CPU that has them.

use std::arch::x86_64::{
    __m512d, __mmask8, _mm512_add_pd, _mm512_loadu_pd, _mm512_mask_storeu_pd,
    _mm512_maskz_loadu_pd, _mm512_mul_pd, _mm512_permutex2var_pd, _mm512_set1_pd,
    _mm512_setr_epi64, _mm512_setzero_pd, _mm512_shuffle_f64x2, _mm512_storeu_pd, _mm512_sub_pd,
    _mm512_unpackhi_pd, _mm512_unpacklo_pd,
};

use super::wide::{fix_up, placed, splat_taps, tapped};

/// Values of a vector, rows of a block.
pub(super) const LANES: usize = 8;

/// Transposes eight vectors as the rows of an 8 x 8 matrix: lane l of vector k becomes lane k
/// of vector l. Unpacks pair the rows' even and odd values, a two-source permute gathers four
/// rows' values of one column pair per 256 bits, a 128-bit shuffle joins the two halves.
#[inline]
#[target_feature(enable = "avx512f")]
pub(super) fn transpose(v: [__m512d; 8]) -> [__m512d; 8] {
    // t[2p] = v[2p][0] v[2p+1][0] v[2p][2] v[2p+1][2] ..., t[2p + 1] the same of lanes 1, 3...
    let t = [
        _mm512_unpacklo_pd(v[0], v[1]),
        _mm512_unpackhi_pd(v[0], v[1]),
        _mm512_unpacklo_pd(v[2], v[3]),
        _mm512_unpackhi_pd(v[2], v[3]),
        _mm512_unpacklo_pd(v[4], v[5]),
        _mm512_unpackhi_pd(v[4], v[5]),
        _mm512_unpacklo_pd(v[6], v[7]),
        _mm512_unpackhi_pd(v[6], v[7]),
    ];
    // Columns (k, k + 4) of four rows: k = 0, 2 from the even unpacks, 1, 3 from the odd.
    let low = _mm512_setr_epi64(0, 1, 8, 9, 4, 5, 12, 13);
    let high = _mm512_setr_epi64(2, 3, 10, 11, 6, 7, 14, 15);
    let u = [
        _mm512_permutex2var_pd(t[0], low, t[2]),
        _mm512_permutex2var_pd(t[0], high, t[2]),
        _mm512_permutex2var_pd(t[1], low, t[3]),
        _mm512_permutex2var_pd(t[1], high, t[3]),
        _mm512_permutex2var_pd(t[4], low, t[6]),
        _mm512_permutex2var_pd(t[4], high, t[6]),
        _mm512_permutex2var_pd(t[5], low, t[7]),
        _mm512_permutex2var_pd(t[5], high, t[7]),
    ];
    // u[i] holds columns (k, k + 4) of rows 0..4 and u[i + 4] of rows 4..8, k = 0, 2, 1, 3.
    [
        _mm512_shuffle_f64x2::<0x44>(u[0], u[4]),
        _mm512_shuffle_f64x2::<0x44>(u[2], u[6]),
        _mm512_shuffle_f64x2::<0x44>(u[1], u[5]),
        _mm512_shuffle_f64x2::<0x44>(u[3], u[7]),
        _mm512_shuffle_f64x2::<0xEE>(u[0], u[4]),
        _mm512_shuffle_f64x2::<0xEE>(u[2], u[6]),
        _mm512_shuffle_f64x2::<0xEE>(u[1], u[5]),
        _mm512_shuffle_f64x2::<0xEE>(u[3], u[7]),
    ]
}

/// The lanes i of a group of eight columns from `col` whose column col + i lies in 0..nx.
fn inside(col: isize, nx: usize) -> __mmask8 {
    let lo = (-col).clamp(0, 8) as u32;
    let hi = (nx as isize - col).clamp(0, 8) as u32;
    if lo >= hi {
        return 0;
    }
    (((1u32 << hi) - 1) & !((1u32 << lo) - 1)) as __mmask8
}

/// A block of the x pass as read: up to eight rows of a layer of `nx` cells, from its first
/// row, each stored as its cells x0..x0 + stride (rows of `stride` values in `rows`; the cells
/// around them zero), and the heading weights over the rows' `nx` cells (rows of `.1` values
/// from the block's first row's first cell) when the pass has them.
#[derive(Clone, Copy)]
pub(super) struct Block<'a> {
    pub(super) rows: &'a [f64],
    pub(super) stride: usize,
    pub(super) x0: usize,
    pub(super) weights: Option<(&'a [f64], usize)>,
    pub(super) nx: usize,
    /// Rows in the block (1..=8); the lanes after them read as zero.
    pub(super) count: usize,
}

/// Reads `block` over the columns from `col` (which may start before the row) in `groups`
/// groups of eight, times its weights, transposed into `cells`: vector k (eight values from
/// 8 k) is column col + k of the block's rows, zero outside 0..nx. Returns each row's sum over
/// those columns.
#[inline]
#[target_feature(enable = "avx512f")]
pub(super) fn read_block(
    block: &Block<'_>,
    col: isize,
    groups: usize,
    cells: &mut [f64],
) -> __m512d {
    let Block {
        rows,
        stride,
        x0,
        weights,
        nx,
        count,
    } = *block;
    assert!(
        (1..=LANES).contains(&count) && rows.len() >= count * stride && x0 + stride <= nx,
        "a block of one to eight rows"
    );
    if let Some((h, h_stride)) = weights {
        assert!(
            h.len() >= (count - 1) * h_stride + nx,
            "weights over the block"
        );
    }
    assert!(
        cells.len() >= groups * LANES * LANES,
        "a scratch for the groups"
    );
    let mut mass = _mm512_setzero_pd();
    for g in 0..groups {
        let from = col + (g * LANES) as isize;
        // (Stored column i of a row is column x0 + i of it: the others read as zeros.)
        let stored = from - x0 as isize;
        let k = inside(stored, stride);
        let v: [__m512d; LANES] = std::array::from_fn(|l| {
            // (The rows after the block's read as zeros: nothing of them is loaded.)
            let k = if l < count { k } else { 0 };
            // SAFETY: the lanes under `k` are stored columns 0..stride of rows l < count of
            // `rows`, and so columns x0..x0 + stride (inside 0..nx) of the weights (asserted
            // above); a masked load reads nothing of the others (their addresses, computed by
            // wrapping, are not accessed), and the CPU has AVX-512F (this function's contract).
            unsafe {
                let m = rows
                    .as_ptr()
                    .wrapping_offset((l * stride) as isize + stored);
                let v = _mm512_maskz_loadu_pd(k, m);
                match weights {
                    Some((h, h_stride)) => {
                        let h = h.as_ptr().wrapping_offset((l * h_stride) as isize + from);
                        _mm512_mul_pd(v, _mm512_maskz_loadu_pd(k, h))
                    }
                    None => v,
                }
            }
        });
        let columns = transpose(v);
        for (i, column) in columns.iter().enumerate() {
            // SAFETY: vector 8 g + i of `cells` is in bounds (asserted above).
            unsafe { _mm512_storeu_pd(cells.as_mut_ptr().add((g * LANES + i) * LANES), *column) };
            mass = _mm512_add_pd(mass, *column);
        }
    }
    mass
}

/// A parabolic move of a block along x: the line of `width` cells from column `x0` (the
/// pass's `Lines`) shifted by n + c cells (c > 0) and scaled by `scale`, landing on the cells
/// t0..t1 of rows of `nx` cells.
#[derive(Clone, Copy)]
pub(super) struct BlockShift {
    pub(super) taps: [f64; 5],
    pub(super) c: f64,
    pub(super) n: isize,
    pub(super) scale: f64,
    pub(super) x0: usize,
    pub(super) width: usize,
    pub(super) nx: usize,
    pub(super) target: (usize, usize),
}

/// The rows of a block under `lanes` (bit l: row l) shifted by `mv` into `out` (the block's
/// rows, `nx` cells each): cells t0..t1 of each written, what lands beyond the first or the
/// last cell added to it. `cells` is the block as [`read_block`] laid it from column x0 - 2
/// (at least width + 9 vectors: the placement reads the last group's eight columns whole),
/// `mass` each row's sum, `pieces` a scratch of width + 8 vectors. `rows.rs`'s `shift_line` per row, eight rows at once.
#[inline]
#[target_feature(enable = "avx512f,fma")]
pub(super) fn shift_block(
    mv: &BlockShift,
    cells: &[f64],
    mass: __m512d,
    pieces: &mut [f64],
    out: &mut [f64],
    lanes: u8,
) {
    let BlockShift {
        n, x0, width, nx, ..
    } = *mv;
    let (t0, t1) = mv.target;
    let last = (LANES - lanes.leading_zeros() as usize).max(1);
    let start = x0 as isize + n;
    assert!(
        cells.len() >= (width + 9) * LANES && pieces.len() >= (width + 8) * LANES,
        "scratches for the line"
    );
    assert!(out.len() >= last * nx, "rows for the lanes");
    assert!(
        start <= t0 as isize && t0 < t1 && t1 as isize <= start + width as isize && t1 <= nx,
        "the target lies under the line and inside the row"
    );
    // SAFETY: `cells` holds width + 9 vectors, `pieces` width + 8 (asserted above); the CPU
    // has AVX-512F and FMA (this function's contract).
    let sums = unsafe { line_pieces(mv, cells.as_ptr(), pieces.as_mut_ptr()) };
    let scale = _mm512_set1_pd(mv.scale);
    let coef = fix_up(mv.c, mass, sums).map(|k| _mm512_mul_pd(scale, k));
    // SAFETY: as above, and the target's cells of rows under `lanes` lie in `out` (asserted
    // above: t1 <= nx, rows up to the last lane); cell t takes line cell t - start in
    // 0..width, with the one before it (vector 0 of `pieces`, and the zero column x0 - 1).
    unsafe {
        place_block(
            mv,
            cells.as_ptr(),
            pieces.as_ptr(),
            coef,
            out.as_mut_ptr(),
            lanes,
        );
        pile_block(mv, cells.as_ptr(), pieces.as_ptr(), coef, out, lanes);
    }
}

/// The right pieces of the line's cells into `pieces` (vector i + 1 for cell i, vector 0
/// zero), the stencil's five columns rolled along in registers; returns each row's sum of them.
///
/// # Safety
/// `cells` holds width + 5 vectors and `pieces` width + 1; the CPU has AVX-512F and FMA.
#[inline]
#[target_feature(enable = "avx512f,fma")]
unsafe fn line_pieces(mv: &BlockShift, cells: *const f64, pieces: *mut f64) -> __m512d {
    let w = splat_taps(&mv.taps);
    let column = |k: usize| _mm512_loadu_pd(cells.add(k * LANES));
    let (mut m2, mut m1, mut m, mut p1, mut p2) =
        (column(0), column(1), column(2), column(3), column(4));
    let mut sums = _mm512_setzero_pd();
    _mm512_storeu_pd(pieces, sums);
    for i in 0..mv.width {
        let p = tapped(&w, [m2, m1, m, p1, p2]);
        _mm512_storeu_pd(pieces.add((i + 1) * LANES), p);
        sums = _mm512_add_pd(sums, p);
        (m2, m1, m, p1) = (m1, m, p1, p2);
        p2 = column(i + 5);
    }
    sums
}

/// The placement of the target's cells, eight columns at a time transposed back into the rows
/// under `lanes`: cell t of a row takes the left part of line cell i = t - x0 - n and the
/// right part of cell i - 1, by the per-row coefficients [a, b, c] (`pieces::placement`).
///
/// # Safety
/// As for [`shift_block`]'s asserts; the CPU has AVX-512F and FMA.
#[inline]
#[target_feature(enable = "avx512f,fma")]
unsafe fn place_block(
    mv: &BlockShift,
    cells: *const f64,
    pieces: *const f64,
    coef: [__m512d; 3],
    out: *mut f64,
    lanes: u8,
) {
    let (t0, t1) = mv.target;
    let skip = (t0 as isize - mv.x0 as isize - mv.n) as usize;
    // Line cell i is vector i + 2 of `cells` and its right piece vector i + 1 of `pieces`.
    let column = |k: usize| _mm512_loadu_pd(cells.add(k * LANES));
    let piece = |k: usize| _mm512_loadu_pd(pieces.add(k * LANES));
    for t in (t0..t1).step_by(LANES) {
        let k = (t1 - t).min(LANES);
        // (Past t1 the columns are computed from what the scratches hold there and not
        // stored.)
        let v: [__m512d; LANES] = std::array::from_fn(|j| {
            let i = skip + t - t0 + j;
            // (m_i, m_{i-1}, r_i, r_{i-1}.)
            placed(coef, column(i + 2), column(i + 1), piece(i + 1), piece(i))
        });
        let rows = transpose(v);
        let mask = ((1u32 << k) - 1) as __mmask8;
        for (l, row) in rows.iter().enumerate() {
            if lanes & (1 << l) != 0 {
                _mm512_mask_storeu_pd(out.add(l * mv.nx + t), mask, *row);
            }
        }
    }
}

/// Adds to the first and the last cell of the rows under `lanes` the parts of the line's cells
/// that the move sends beyond them (`place::pile_at_walls` over the whole line, whose cells
/// beyond a row's own are zero and give nothing): left parts of cells i with x0 + n + i < 0 and
/// right parts of those with x0 + n + i + 1 < 0 below, left parts of those landing at nx or
/// beyond and right parts of those whose next cell does above.
///
/// # Safety
/// As for [`shift_block`]'s asserts; the CPU has AVX-512F and FMA.
#[inline]
#[target_feature(enable = "avx512f,fma")]
unsafe fn pile_block(
    mv: &BlockShift,
    cells: *const f64,
    pieces: *const f64,
    coef: [__m512d; 3],
    out: &mut [f64],
    lanes: u8,
) {
    let (nx, width) = (mv.nx as isize, mv.width as isize);
    let start = mv.x0 as isize + mv.n;
    let [a, b, c] = coef;
    let (m, r) = (
        |i: isize| _mm512_loadu_pd(cells.add((i as usize + 2) * LANES)),
        |i: isize| _mm512_loadu_pd(pieces.add((i as usize + 1) * LANES)),
    );
    let left = |i: isize| _mm512_sub_pd(_mm512_mul_pd(a, m(i)), _mm512_mul_pd(c, r(i)));
    let right = |i: isize| _mm512_add_pd(_mm512_mul_pd(b, m(i)), _mm512_mul_pd(c, r(i)));
    let mut piles = [(0, None), (nx as usize - 1, None)];
    if start < 0 {
        let mut below = _mm512_setzero_pd();
        for i in 0..(-start).min(width) {
            below = _mm512_add_pd(below, left(i));
            if start + i + 1 < 0 {
                below = _mm512_add_pd(below, right(i));
            }
        }
        piles[0].1 = Some(below);
    }
    if start + width > nx - 1 {
        let mut above = _mm512_setzero_pd();
        for i in (nx - 1 - start).max(0)..width {
            if start + i >= nx {
                above = _mm512_add_pd(above, left(i));
            }
            above = _mm512_add_pd(above, right(i));
        }
        piles[1].1 = Some(above);
    }
    for (t, pile) in piles {
        let Some(pile) = pile else { continue };
        let mut values = [0.0; LANES];
        _mm512_storeu_pd(values.as_mut_ptr(), pile);
        for (l, v) in values.iter().enumerate() {
            if lanes & (1 << l) != 0 {
                out[l * mv.nx + t] += v;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transpose_swaps_rows_and_columns() {
        if !std::is_x86_feature_detected!("avx512f") {
            println!("no AVX-512F on this CPU");
            return;
        }
        // Row r of the matrix holds 10 r + k in column k.
        let matrix: Vec<f64> = (0..64).map(|i| (10 * (i / 8) + i % 8) as f64).collect();
        // SAFETY: the CPU has AVX-512F, checked above; each row is eight values.
        let transposed = unsafe {
            let rows: [__m512d; 8] =
                std::array::from_fn(|r| _mm512_loadu_pd(matrix[8 * r..].as_ptr()));
            let columns = transpose(rows);
            let mut out = [0.0; 64];
            for (k, column) in columns.iter().enumerate() {
                _mm512_storeu_pd(out[8 * k..].as_mut_ptr(), *column);
            }
            out
        };
        for k in 0..8 {
            for r in 0..8 {
                assert_eq!(
                    transposed[8 * k + r],
                    (10 * r + k) as f64,
                    "column {k} row {r}"
                );
            }
        }
    }

    #[test]
    fn the_lanes_inside_a_row_are_its_columns_from_0_to_nx() {
        assert_eq!(inside(0, 29), 0xff);
        assert_eq!(inside(-2, 29), 0xfc);
        assert_eq!(inside(24, 29), 0x1f);
        assert_eq!(inside(-3, 4), 0x78);
        assert_eq!(inside(30, 29), 0);
        assert_eq!(inside(-9, 29), 0);
    }
}

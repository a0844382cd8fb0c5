//! Placement: every cell's left part (mass minus its fixed-up right piece) goes n cells on, its
//! right part n + 1, each cell of the result written once; what would land beyond an end of the
//! row or column stays in the end cell (the field's walls keep all mass).

/// out[i] = the left part of cell i of a line and the right part of cell i - 1, fixed up and
/// scaled by the [`placement`](super::pieces::placement) coefficients, for a line that lands
/// inside its row: `mid` and `right` (the mass and the right pieces) start one cell before it,
/// with a zero there.
#[inline(always)]
pub(super) fn place_line(out: &mut [f64], mid: &[f64], right: &[f64], coef: (f64, f64, f64)) {
    let (a, b, c) = coef;
    let len = out.len();
    let (m, m_before) = (&mid[1..len + 1], &mid[..len]);
    let (r, r_before) = (&right[1..len + 1], &right[..len]);
    for i in 0..len {
        out[i] = (a * m[i] + b * m_before[i]) + c * (r_before[i] - r[i]);
    }
}

/// [`place_line`], in the AVX-512 build's loop when `WIDE` (`wide.rs`: fused multiply-adds, so
/// within a few units in the last place of it).
#[inline(always)]
pub(super) fn place_line_in<const WIDE: bool>(
    out: &mut [f64],
    mid: &[f64],
    right: &[f64],
    coef: (f64, f64, f64),
) {
    #[cfg(target_arch = "x86_64")]
    if WIDE {
        // SAFETY: `WIDE` is set only in the AVX-512 build of the passes, which runs only on a
        // CPU with AVX-512F and FMA (`Remap::rows`).
        return unsafe { super::wide::place_line(out, mid, right, coef) };
    }
    place_line(out, mid, right, coef)
}

/// out = the left parts of the cells of a line at offset + i and their right parts at
/// offset + i + 1, fixed up and scaled by the [`placement`](super::pieces::placement)
/// coefficients; what would land beyond an end of `out` stays in the end cell.
#[inline(always)]
pub(super) fn place_pieces<const WIDE: bool>(
    out: &mut [f64],
    mid: &[f64],
    right: &[f64],
    offset: isize,
    coef: (f64, f64, f64),
) {
    let (a, b, c) = coef;
    let (len, n) = (mid.len() as isize, out.len() as isize);
    // Cell i's left part (a m_i - c r_i) and right part (b m_i + c r_i), zero beyond the line.
    let left = |i: isize| {
        if (0..len).contains(&i) {
            a * mid[i as usize] - c * right[i as usize]
        } else {
            0.0
        }
    };
    let right_part = |i: isize| {
        if (0..len).contains(&i) {
            b * mid[i as usize] + c * right[i as usize]
        } else {
            0.0
        }
    };
    // Cells lo..=hi receive pieces; cell t takes the left part of cell t - offset and the
    // right part of cell t - offset - 1.
    let (lo, hi) = (offset.max(0), (offset + len).min(n - 1));
    if lo > hi {
        // Everything lands beyond one end.
        let total: f64 = (0..len).map(|i| left(i) + right_part(i)).sum();
        out.fill(0.0);
        out[if offset < 0 { 0 } else { n as usize - 1 }] = total;
        return;
    }
    out[..lo as usize].fill(0.0);
    out[hi as usize + 1..].fill(0.0);
    // Both parts exist for i = t - offset in 1..len.
    let (first, last) = ((offset + 1).max(lo), (offset + len - 1).min(hi));
    if first <= last {
        let (i0, count) = ((first - offset) as usize, (last + 1 - first) as usize);
        let (m, r) = (&mid[i0 - 1..i0 + count], &right[i0 - 1..i0 + count]);
        place_line_in::<WIDE>(&mut out[first as usize..first as usize + count], m, r, coef);
    }
    for t in [lo, hi] {
        let i = t - offset;
        if !(1..len).contains(&i) {
            out[t as usize] = left(i) + right_part(i - 1);
        }
    }
    pile_at_walls(out, mid, right, offset, coef);
}

/// Adds to the end cells of `out` the parts of a line's cells (`mid`, `right` as for
/// [`place_pieces`]) that a shift to `offset` sends beyond them: left parts of cells
/// i < -offset and right parts of cells i < -offset - 1 below; left parts of
/// i > n - 1 - offset and right parts of i > n - 2 - offset above.
#[inline(always)]
pub(super) fn pile_at_walls(
    out: &mut [f64],
    mid: &[f64],
    right: &[f64],
    offset: isize,
    coef: (f64, f64, f64),
) {
    let (a, b, c) = coef;
    let (len, n) = (mid.len() as isize, out.len() as isize);
    let left = |i: isize| a * mid[i as usize] - c * right[i as usize];
    let right_part = |i: isize| b * mid[i as usize] + c * right[i as usize];
    if offset < 0 {
        let below: f64 = (0..(-offset).min(len)).map(left).sum::<f64>()
            + (0..(-offset - 1).min(len)).map(right_part).sum::<f64>();
        out[0] += below;
    }
    if offset + len > n - 1 {
        let above: f64 = ((n - offset).max(0)..len).map(left).sum::<f64>()
            + ((n - 1 - offset).max(0)..len).map(right_part).sum::<f64>();
        out[n as usize - 1] += above;
    }
}

/// dst[clamp(i + offset)] += scale * src[i] for every i: the pieces that would land beyond an
/// end of `dst` stay in its end cell (a whole-cell shift, and the position blur's taps).
#[inline(always)]
pub(in crate::motion) fn add_shifted(dst: &mut [f64], src: &[f64], offset: isize, scale: f64) {
    let (len, src_len) = (dst.len() as isize, src.len() as isize);
    let lo = (-offset).clamp(0, src_len) as usize;
    let hi = (len - offset).clamp(0, src_len) as usize;
    if lo < hi {
        let to = &mut dst[(lo as isize + offset) as usize..(hi as isize + offset) as usize];
        for (d, s) in to.iter_mut().zip(&src[lo..hi]) {
            *d += scale * s;
        }
    }
    // Without overlap lo == hi (0 or src_len): everything is below or above.
    let below: f64 = src[..lo].iter().sum();
    if below != 0.0 {
        dst[0] += scale * below;
    }
    let above: f64 = src[hi..].iter().sum();
    if above != 0.0 {
        dst[len as usize - 1] += scale * above;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shifted_pieces_beyond_the_ends_stay_in_the_end_cells() {
        let src = [1.0, 2.0, 3.0, 4.0];
        let mut dst = [0.0; 4];
        add_shifted(&mut dst, &src, 2, 0.5);
        assert_eq!(dst, [0.0, 0.0, 0.5, 4.5]);
        let mut dst = [0.0; 4];
        add_shifted(&mut dst, &src, -3, 1.0);
        assert_eq!(dst, [10.0, 0.0, 0.0, 0.0]);
        let mut dst = [0.0; 4];
        add_shifted(&mut dst, &src, 9, 1.0);
        assert_eq!(dst, [0.0, 0.0, 0.0, 10.0]);
    }
}

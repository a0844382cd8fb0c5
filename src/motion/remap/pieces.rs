//! The pieces of a fractional shift: how much of each cell's mass goes to the far cell (its
//! right piece), by scheme, and the first-moment fix-up that makes a line's pieces sum to c
//! times its mass.

use super::ShiftScheme;

/// How the right pieces of a fractional shift c are computed, prepared once per shift so that
/// the loops over cells do no division.
///
/// For the parabolic and bilinear schemes the unclipped right piece of cell i is linear in the
/// five nearest cells. PPM's edge values,
///   a_{i-1/2} = 7/12 (m_{i-1} + m_i) - 1/12 (m_{i-2} + m_{i+1}),
/// interpolate the cumulative mass by a cubic through the four nearest cell edges; the parabola
/// p(xi) = aL + xi (da + a6 (1 - xi)) with mean m, da = aR - aL, a6 = 6 m - 3 (aL + aR), has
/// over [1 - c, 1] the integral c (aR - c/2 (da - (1 - 2c/3) a6)). Collecting terms, the piece
/// is P aR + Q aL + S m with k1 = c/2, k2 = 1 - 2c/3, P = c - c k1 - 3 c k1 k2,
/// Q = c k1 - 3 c k1 k2 and S = 6 c k1 k2, that is the taps
///   (-Q, 7Q - P, 7P + 7Q + 12 S, 7P - Q, -P) / 12
/// on m_{i-2} ..= m_{i+2} (they sum to c, so a constant line gives c m). Bilinear is the single
/// tap c on m_i. Each piece is then clipped to [0, max(m, 0)]. The limited linear scheme is not
/// linear (its slope limiter), so it keeps its own formula.
#[derive(Debug, Clone, Copy)]
pub(super) enum Pieces {
    /// c m_i (bilinear).
    Uniform(f64),
    /// Taps on cells i - 2 ..= i + 2 (parabolic).
    Taps([f64; 5]),
    /// Monotonised-central limited linear, with c and k = c (1 - c) / 2.
    Limited { c: f64, k: f64 },
}

impl Pieces {
    pub(super) fn new(scheme: ShiftScheme, c: f64) -> Self {
        match scheme {
            ShiftScheme::Bilinear => Pieces::Uniform(c),
            ShiftScheme::LinearLimited => Pieces::Limited {
                c,
                k: 0.5 * c * (1.0 - c),
            },
            ShiftScheme::Parabolic => {
                let (k1, k2) = (0.5 * c, 1.0 - 2.0 * c / 3.0);
                let p = c - c * k1 - 3.0 * c * k1 * k2;
                let q = c * k1 - 3.0 * c * k1 * k2;
                let s = 6.0 * c * k1 * k2;
                let t = 1.0 / 12.0;
                Pieces::Taps([
                    -q * t,
                    (7.0 * q - p) * t,
                    (7.0 * (p + q)) * t + s,
                    (7.0 * p - q) * t,
                    -p * t,
                ])
            }
        }
    }
}

/// The parabolic or bilinear right piece of a cell of mass `m` from its taps (see [`Pieces`]),
/// clipped to [0, max(m, 0)].
#[inline(always)]
fn tapped_piece(w: &[f64; 5], minus2: f64, minus1: f64, m: f64, plus1: f64, plus2: f64) -> f64 {
    let p = ((w[0] * minus2 + w[1] * minus1) + w[2] * m) + (w[3] * plus1 + w[4] * plus2);
    // clamp(0, max(m, 0)) written as selects, which vectorise.
    let top = if m > 0.0 { m } else { 0.0 };
    let p = if p < 0.0 { 0.0 } else { p };
    if p > top {
        top
    } else {
        p
    }
}

/// The limited linear right piece of a cell of mass `m` between `minus1` and `plus1`, clipped
/// to [0, m].
///
/// Profile m + sigma (xi - 1/2) on xi in [0, 1]: its integral over [1 - c, 1] is
/// c m + c (1 - c) sigma / 2 = c m + k sigma, sigma the monotonised-central slope.
#[inline(always)]
fn limited_piece(c: f64, k: f64, minus1: f64, m: f64, plus1: f64) -> f64 {
    let (dl, dr) = (m - minus1, plus1 - m);
    let slope = if dl * dr <= 0.0 {
        0.0
    } else {
        (2.0 * dl.abs())
            .min(2.0 * dr.abs())
            .min(0.5 * (dl + dr).abs())
            .copysign(dl)
    };
    (c * m + k * slope).clamp(0.0, m)
}

/// Runs `body` with the right-piece function of `pieces` (m_{i-2}, m_{i-1}, m_i, m_{i+1},
/// m_{i+2}) -> piece, so that each scheme gets its own loop, which vectorises.
macro_rules! with_piece {
    ($pieces:expr, |$f:ident| $body:expr) => {
        match $pieces {
            Pieces::Uniform(c) => {
                let $f = |_, _, m: f64, _, _| c * m;
                $body
            }
            Pieces::Taps(w) => {
                let $f = |a, b, m, c, d| tapped_piece(&w, a, b, m, c, d);
                $body
            }
            Pieces::Limited { c, k } => {
                let $f = |_, b, m, d, _| limited_piece(c, k, b, m, d);
                $body
            }
        }
    };
}

/// The right piece of every cell of a line into `out`, the line given with two cells before and
/// after it (`cells[i + 2]` is cell i).
#[inline(always)]
pub(super) fn line_pieces(pieces: &Pieces, cells: &[f64], out: &mut [f64]) {
    let len = out.len();
    let (minus2, minus1, mid) = (&cells[..len], &cells[1..len + 1], &cells[2..len + 2]);
    let (plus1, plus2) = (&cells[3..len + 3], &cells[4..len + 4]);
    with_piece!(*pieces, |piece| {
        for i in 0..len {
            out[i] = piece(minus2[i], minus1[i], mid[i], plus1[i], plus2[i]);
        }
    })
}

/// [`line_pieces`], the parabolic taps in the AVX-512 build's loop when `WIDE`
/// (`wide.rs`: fused multiply-adds, so within a few units in the last place of it), which also
/// returns the sum of all the pieces; `None` from the other loops.
#[inline(always)]
pub(super) fn line_pieces_in<const WIDE: bool>(
    pieces: &Pieces,
    cells: &[f64],
    out: &mut [f64],
) -> Option<f64> {
    #[cfg(target_arch = "x86_64")]
    if let (true, Pieces::Taps(w)) = (WIDE, pieces) {
        // SAFETY: `WIDE` is set only in the AVX-512 build of the passes, which runs only on a
        // CPU with AVX-512F and FMA (`Remap::rows`, `Remap::columns`).
        return Some(unsafe { super::wide::tapped_line(w, cells, out) });
    }
    line_pieces(pieces, cells, out);
    None
}

/// [`row_pieces`], the parabolic taps in the AVX-512 build's loop when `WIDE` (see
/// [`line_pieces_in`]).
#[inline(always)]
pub(super) fn row_pieces_in<const WIDE: bool>(
    pieces: &Pieces,
    rows: [&[f64]; 5],
    out: &mut [f64],
    mass: &mut [f64],
    sums: &mut [f64],
) {
    #[cfg(target_arch = "x86_64")]
    if let (true, Pieces::Taps(w)) = (WIDE, pieces) {
        // SAFETY: as in `line_pieces_in`.
        return unsafe { super::wide::tapped_row(w, rows, out, mass, sums) };
    }
    row_pieces(pieces, rows, out, mass, sums)
}

/// The right pieces of one row of the y pass, across its columns: `rows` are the rows
/// iy - 2 ..= iy + 2 (as wide as `out`), `out` gets row iy's pieces, and each column's mass and
/// pieces are added to `mass` and `sums`.
#[inline(always)]
pub(super) fn row_pieces(
    pieces: &Pieces,
    rows: [&[f64]; 5],
    out: &mut [f64],
    mass: &mut [f64],
    sums: &mut [f64],
) {
    let width = out.len();
    let [m2, m1, m, p1, p2] = rows;
    let (m2, m1, m) = (&m2[..width], &m1[..width], &m[..width]);
    let (p1, p2) = (&p1[..width], &p2[..width]);
    let (mass, sums) = (&mut mass[..width], &mut sums[..width]);
    with_piece!(*pieces, |piece| {
        for x in 0..width {
            let p = piece(m2[x], m1[x], m[x], p1[x], p2[x]);
            out[x] = p;
            mass[x] += m[x];
            sums[x] += p;
        }
    })
}

/// Restores a line's first moment: makes the right pieces sum to c times the line's mass, as
/// they do before the [0, m] clip (the PPM corrections telescope), keeping every piece in
/// [0, m]. A deficit is added in proportion to each cell's headroom m - F, an excess taken back
/// in proportion to F; both have room (headroom (1 - c) * mass + deficit, pieces c * mass +
/// excess). Without it a sharp belief's mean drifts ahead of the shift (docs/MODEL.md, "The
/// shift: a conservative PPM remap"). Returns (up, down): each right piece r becomes
/// r + up (m - r) + down r.
#[inline(always)]
pub(super) fn restore_first_moment(c: f64, mass: f64, pieces: f64) -> (f64, f64) {
    let deficit = c * mass - pieces;
    if deficit > 0.0 {
        let headroom = mass - pieces;
        (deficit / headroom, 0.0)
    } else if deficit < 0.0 {
        (0.0, deficit / pieces)
    } else {
        (0.0, 0.0)
    }
}

/// The fixed-up right part is r' = alpha r + beta m and the left part m - r' (see
/// [`restore_first_moment`]); scaled by `scale`, the cell receiving the left part of cell i and
/// the right part of cell i - 1 holds a m_i + b m_{i-1} + c (r_{i-1} - r_i) with
/// a = scale (1 - beta), b = scale beta, c = scale alpha. Returns (a, b, c).
#[inline(always)]
pub(super) fn placement(up: f64, down: f64, scale: f64) -> (f64, f64, f64) {
    let (alpha, beta) = (1.0 - up + down, up);
    (scale * (1.0 - beta), scale * beta, scale * alpha)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fix_up_keeps_a_spike_centred_where_the_clip_alone_would_not() {
        // A one-cell spike shifted by 0.77: PPM's parabola peaks mid-cell, so its right 0.77
        // holds 0.81 of the mass; the fix-up returns the excess, leaving c m = 0.77.
        let (m, c) = (1.0, 0.77);
        let mut right = [0.0];
        let pieces = Pieces::new(ShiftScheme::Parabolic, c);
        line_pieces(&pieces, &[0.0, 0.0, m, 0.0, 0.0], &mut right);
        assert!((right[0] - 0.8098).abs() < 1e-4, "{}", right[0]);
        let (up, down) = restore_first_moment(c, m, right[0]);
        assert_eq!(up, 0.0);
        assert!((right[0] + down * right[0] - c * m).abs() < 1e-15);
        // A deficit is filled from the headroom, never past the cell's mass.
        let (up, down) = restore_first_moment(0.5, 2.0, 0.6);
        assert!((up - 0.4 / 1.4).abs() < 1e-15 && down == 0.0);
    }
}

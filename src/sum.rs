//! Compensated sums: a belief's mass must sum to 1 to rounding over millions of cells, and a
//! sum that waits on one chain of additions is slower than the prediction step it checks.

/// The sum of `values`, compensated in eight lanes of TwoSum combined by Neumaier's sum: within
/// a few units in the last place of the exact total for non-negative terms.
pub fn compensated_sum(values: &[f64]) -> f64 {
    let mut total = LaneSum::default();
    total.add(values);
    total.total()
}

/// [`compensated_sum`] of the values of `pieces` one after the other, as if they were one
/// slice, to the bit, allocating nothing: on a CPU with AVX-512F read where they lie
/// ([`LaneSum::add_pieces_avx512`]), else copied in chunks of [`SUM_CHUNK`] values, fed to the
/// lanes whole, the remainder last, as the slice's own sum feeds them.
pub(crate) fn sum_in_order<'a>(pieces: impl Iterator<Item = &'a [f64]>) -> f64 {
    let mut total = LaneSum::default();
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx512f") {
        // SAFETY: the CPU has AVX-512F, checked just above.
        unsafe { total.add_pieces_avx512(pieces) };
        return total.total();
    }
    sum_in_chunks(&mut total, pieces, LaneSum::add);
    total.total()
}

/// Adds the values of `pieces` one after the other to `total` as `add` (`LaneSum::add` or its
/// portable build) adds their concatenation, copied in chunks of [`SUM_CHUNK`].
fn sum_in_chunks<'a>(
    total: &mut LaneSum,
    pieces: impl Iterator<Item = &'a [f64]>,
    add: impl Fn(&mut LaneSum, &[f64]),
) {
    let (mut chunk, mut filled) = ([0.0; SUM_CHUNK], 0);
    for mut piece in pieces {
        while !piece.is_empty() {
            let n = (SUM_CHUNK - filled).min(piece.len());
            chunk[filled..filled + n].copy_from_slice(&piece[..n]);
            (filled, piece) = (filled + n, &piece[n..]);
            if filled == SUM_CHUNK {
                add(total, &chunk);
                filled = 0;
            }
        }
    }
    add(total, &chunk[..filled]);
}

/// Values [`sum_in_chunks`] hands on at a time: a multiple of the lanes of [`LaneSum`] (8).
const SUM_CHUNK: usize = 64;

/// Neumaier's compensated sum, one term after the other: for the few lane sums of [`LaneSum`].
fn neumaier_sum(values: &[f64]) -> f64 {
    let (mut sum, mut compensation) = (0.0f64, 0.0f64);
    for &v in values {
        let t = sum + v;
        compensation += if sum.abs() >= v.abs() {
            (sum - t) + v
        } else {
            (v - t) + sum
        };
        sum = t;
    }
    sum + compensation
}

/// A compensated sum kept in eight independent lanes, so that it vectorises and streams at the
/// speed of memory: each lane adds its terms with Knuth's TwoSum (the exact rounding error of
/// every addition is carried in the lane's compensation), and the lanes and compensations are
/// combined with Neumaier's sum at the end. Accurate to a few units in the last place of the
/// total for non-negative terms.
#[derive(Debug, Default, Clone, Copy)]
pub(crate) struct LaneSum {
    sum: [f64; LANES],
    compensation: [f64; LANES],
}

/// Lanes of [`LaneSum`]: two AVX2 vectors, four SSE2 ones.
const LANES: usize = 8;

/// TwoSum: `*sum + x` = t + e exactly; `*sum` becomes t and e is added to `*compensation`.
#[inline(always)]
fn two_sum(sum: &mut f64, compensation: &mut f64, x: f64) {
    let t = *sum + x;
    let z = t - *sum;
    *compensation += (*sum - (t - z)) + (x - z);
    *sum = t;
}

impl LaneSum {
    /// Adds every value of `values`: on AVX-512 or AVX2 vectors when the CPU has them (the same
    /// operations on each lane in the same order, eight or four lanes a vector instead of two:
    /// the same result to the bit, in about a quarter or half the time).
    pub(crate) fn add(&mut self, values: &[f64]) {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F, checked just above.
            return unsafe { self.add_pieces_avx512(std::iter::once(values)) };
        }
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            return unsafe { self.add_avx2(values) };
        }
        self.add_body(values);
    }

    /// [`LaneSum::add`] on AVX2 vectors: lanes 0-3 in one, 4-7 in the other, each lane's TwoSum
    /// as [`two_sum`] writes it (LLVM left to itself vectorises half the lanes); the remainder
    /// as the portable build adds it.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn add_avx2(&mut self, values: &[f64]) {
        use std::arch::x86_64::{_mm256_add_pd, _mm256_loadu_pd, _mm256_storeu_pd, _mm256_sub_pd};
        let mut chunks = values.chunks_exact(LANES);
        // SAFETY: every load and store is of four f64 inside an array or chunk of eight.
        unsafe {
            let (s, c) = (self.sum.as_mut_ptr(), self.compensation.as_mut_ptr());
            let mut sum = [_mm256_loadu_pd(s), _mm256_loadu_pd(s.add(4))];
            let mut comp = [_mm256_loadu_pd(c), _mm256_loadu_pd(c.add(4))];
            for chunk in &mut chunks {
                for half in 0..2 {
                    let x = _mm256_loadu_pd(chunk.as_ptr().add(4 * half));
                    let t = _mm256_add_pd(sum[half], x);
                    let z = _mm256_sub_pd(t, sum[half]);
                    let e = _mm256_add_pd(
                        _mm256_sub_pd(sum[half], _mm256_sub_pd(t, z)),
                        _mm256_sub_pd(x, z),
                    );
                    comp[half] = _mm256_add_pd(comp[half], e);
                    sum[half] = t;
                }
            }
            _mm256_storeu_pd(s, sum[0]);
            _mm256_storeu_pd(s.add(4), sum[1]);
            _mm256_storeu_pd(c, comp[0]);
            _mm256_storeu_pd(c.add(4), comp[1]);
        }
        self.add_body(chunks.remainder());
    }

    /// The values of `pieces` one after the other added as [`LaneSum::add`] adds their
    /// concatenation, on one AVX-512 vector of the eight lanes: the j-th value of the
    /// concatenation into lane j mod 8, each lane's TwoSum as [`two_sum`] writes it, in the same
    /// order (the same bits). No copy: a piece's whole vectors are loaded where they lie, its
    /// remainder r < 8 by a masked load into the first r lanes of the register (the others
    /// kept by a blend), after which the register is rotated by r so that its first lane is
    /// the lane the next value goes to; the rotation is undone at the end.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn add_pieces_avx512<'a>(&mut self, pieces: impl Iterator<Item = &'a [f64]>) {
        use std::arch::x86_64::{
            __m512d, __m512i, _mm512_add_epi64, _mm512_add_pd, _mm512_and_si512, _mm512_loadu_pd,
            _mm512_mask_mov_pd, _mm512_maskz_loadu_pd, _mm512_permutexvar_pd, _mm512_set1_epi64,
            _mm512_set_epi64, _mm512_storeu_pd, _mm512_sub_pd,
        };
        #[inline(always)]
        fn step(sum: __m512d, comp: __m512d, x: __m512d) -> (__m512d, __m512d) {
            // SAFETY: `add_pieces_avx512` runs only on a CPU with AVX-512F.
            unsafe {
                let t = _mm512_add_pd(sum, x);
                let z = _mm512_sub_pd(t, sum);
                let e = _mm512_add_pd(_mm512_sub_pd(sum, _mm512_sub_pd(t, z)), _mm512_sub_pd(x, z));
                (t, _mm512_add_pd(comp, e))
            }
        }
        // The register rotated by r lanes: lane j takes lane (j + r) mod 8.
        #[inline(always)]
        fn rotate(v: __m512d, r: usize) -> __m512d {
            // SAFETY: as above.
            unsafe {
                let iota: __m512i = _mm512_set_epi64(7, 6, 5, 4, 3, 2, 1, 0);
                let by = _mm512_add_epi64(iota, _mm512_set1_epi64(r as i64));
                _mm512_permutexvar_pd(_mm512_and_si512(by, _mm512_set1_epi64(7)), v)
            }
        }
        // SAFETY: every load and store is of eight f64 inside an array or chunk of eight, or of
        // the first r < 8 values of a remainder of r by a masked load.
        unsafe {
            let (s, c) = (self.sum.as_mut_ptr(), self.compensation.as_mut_ptr());
            let (mut sum, mut comp) = (_mm512_loadu_pd(s), _mm512_loadu_pd(c));
            // Register lane j holds lane (offset + j) mod 8.
            let mut offset = 0;
            for piece in pieces {
                let mut chunks = piece.chunks_exact(LANES);
                for chunk in &mut chunks {
                    (sum, comp) = step(sum, comp, _mm512_loadu_pd(chunk.as_ptr()));
                }
                let rest = chunks.remainder();
                let r = rest.len();
                if r > 0 {
                    let mask = (1u8 << r) - 1;
                    let x = _mm512_maskz_loadu_pd(mask, rest.as_ptr());
                    let (t, e) = step(sum, comp, x);
                    sum = rotate(_mm512_mask_mov_pd(sum, mask, t), r);
                    comp = rotate(_mm512_mask_mov_pd(comp, mask, e), r);
                    offset = (offset + r) % LANES;
                }
            }
            let back = (LANES - offset) % LANES;
            _mm512_storeu_pd(s, rotate(sum, back));
            _mm512_storeu_pd(c, rotate(comp, back));
        }
    }

    /// What [`LaneSum::add`] computes, for any CPU.
    #[inline(always)]
    fn add_body(&mut self, values: &[f64]) {
        let (mut sum, mut comp) = (self.sum, self.compensation);
        let mut chunks = values.chunks_exact(LANES);
        for chunk in &mut chunks {
            for i in 0..LANES {
                two_sum(&mut sum[i], &mut comp[i], chunk[i]);
            }
        }
        for (i, &v) in chunks.remainder().iter().enumerate() {
            two_sum(&mut sum[i], &mut comp[i], v);
        }
        (self.sum, self.compensation) = (sum, comp);
    }

    /// Adds every value of `values`, multiplied first by its factor `factor(j)` for the j-th
    /// value, and stores it times `scale` in place. The lanes live in locals over the loop, so
    /// the eight TwoSums of a chunk run side by side (and vectorise).
    #[inline(always)]
    pub(crate) fn scale_with(
        &mut self,
        values: &mut [f64],
        scale: f64,
        factor: impl Fn(usize) -> f64,
    ) {
        let (mut sum, mut comp) = (self.sum, self.compensation);
        let done = values.len() - values.len() % LANES;
        let mut chunks = values.chunks_exact_mut(LANES);
        for (c, chunk) in (&mut chunks).enumerate() {
            for i in 0..LANES {
                let x = chunk[i] * factor(c * LANES + i);
                two_sum(&mut sum[i], &mut comp[i], x);
                chunk[i] = x * scale;
            }
        }
        for (i, v) in chunks.into_remainder().iter_mut().enumerate() {
            let x = *v * factor(done + i);
            two_sum(&mut sum[i], &mut comp[i], x);
            *v = x * scale;
        }
        (self.sum, self.compensation) = (sum, comp);
    }

    /// Adds every value of `values` and multiplies it by `scale` in place.
    pub(crate) fn scale(&mut self, values: &mut [f64], scale: f64) {
        self.scale_with(values, scale, |_| 1.0);
    }

    /// The sum of every value added.
    pub(crate) fn total(&self) -> f64 {
        let mut parts = [0.0; 2 * LANES];
        parts[..LANES].copy_from_slice(&self.sum);
        parts[LANES..].copy_from_slice(&self.compensation);
        neumaier_sum(&parts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The exact sum of `values` (all of the form k * 2^-60, |k| < 2^52): their sum in integers.
    fn exact(values: &[f64]) -> f64 {
        let scale = 2f64.powi(60);
        let total: i128 = values.iter().map(|&v| (v * scale) as i128).sum();
        total as f64 / scale
    }

    /// `n` seeded values uniform in [0, 1) (a 64-bit LCG's top 53 bits), value i times
    /// `scale(i)`.
    fn seeded_values(seed: u64, n: i32, scale: impl Fn(i32) -> f64) -> Vec<f64> {
        let mut state = seed;
        (0..n)
            .map(|i| {
                state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
                (state >> 11) as f64 / (1u64 << 53) as f64 * scale(i)
            })
            .collect()
    }

    #[test]
    fn sums_are_exact_to_the_last_place_where_a_plain_sum_drifts() {
        // 86 400 cells of a uniform-like belief with a spread of magnitudes, on a 2^-60 grid so
        // that the exact total is known.
        let mut state = 12345u64;
        let values: Vec<f64> = (0..86_401)
            .map(|_| {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let k = (state >> 20) as i64 % (1 << 42);
                k as f64 * 2f64.powi(-60)
            })
            .collect();
        let want = exact(&values);
        let plain: f64 = values.iter().sum();
        let ulp = want * f64::EPSILON;
        assert!((compensated_sum(&values) - want).abs() <= ulp, "lanes");
        assert!((neumaier_sum(&values) - want).abs() <= ulp, "neumaier");
        // The plain sum is the control: it does drift here, so the test can tell.
        assert!((plain - want).abs() > ulp, "plain sum {plain} vs {want}");
    }

    /// The AVX2 build and the dispatched one (AVX-512 on a CPU that has it) against the portable
    /// one, bit for bit: values of a dozen magnitudes (the TwoSum compensations all at work),
    /// added in pieces of every length 0..=20 (the lanes' remainders) and at once. Passes
    /// trivially on a CPU without AVX2, where all are one.
    #[test]
    fn the_vector_sums_are_the_portable_one_to_the_bit() {
        let values = seeded_values(99, 5000, |i| 10f64.powi(-(i % 12)));
        let (mut portable, mut dispatched) = (LaneSum::default(), LaneSum::default());
        let mut avx2 = LaneSum::default();
        let mut rest = &values[..];
        for len in (0..=20).cycle() {
            let (piece, tail) = rest.split_at(len.min(rest.len()));
            portable.add_body(piece);
            dispatched.add(piece);
            #[cfg(target_arch = "x86_64")]
            if std::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU has AVX2, checked just above.
                unsafe { avx2.add_avx2(piece) };
            } else {
                avx2.add_body(piece);
            }
            #[cfg(not(target_arch = "x86_64"))]
            avx2.add_body(piece);
            rest = tail;
            if rest.is_empty() {
                break;
            }
        }
        for other in [dispatched, avx2] {
            assert_eq!(portable.sum, other.sum);
            assert_eq!(portable.compensation, other.compensation);
        }
        let mut whole = LaneSum::default();
        whole.add_body(&values);
        assert_eq!(whole.total().to_bits(), compensated_sum(&values).to_bits());
        assert!(
            portable.compensation.iter().any(|&c| c != 0.0),
            "no rounding carried"
        );
    }

    #[test]
    fn a_sum_in_pieces_is_the_sum_of_their_concatenation_to_the_bit() {
        // restrict_to sums the kept rows where they lie; the cut's own sum is the reference.
        let values = seeded_values(7, 1000, |_| 1e-3);
        for width in [1, 3, 7, 8, 13, 64, 65] {
            let pieces = values.chunks(width).step_by(2);
            let kept: Vec<f64> = pieces.clone().flatten().copied().collect();
            assert_eq!(
                sum_in_order(pieces),
                compensated_sum(&kept),
                "rows of {width}"
            );
        }
    }

    /// The AVX-512 sum of pieces read where they lie against the portable sum of the same
    /// pieces copied in chunks, bit for bit (lanes and compensations): values of a dozen
    /// magnitudes in pieces of every length 0..=20, so that every remainder and rotation of the
    /// lanes occurs. Passes trivially on a CPU without AVX-512F, where both are one.
    #[test]
    fn the_avx512_sum_of_pieces_is_the_portable_one_to_the_bit() {
        let values = seeded_values(5, 3000, |i| 10f64.powi(-(i % 12)));
        let mut pieces = Vec::new();
        let mut rest = &values[..];
        for len in (0..=20).cycle() {
            let (piece, tail) = rest.split_at(len.min(rest.len()));
            pieces.push(piece);
            rest = tail;
            if rest.is_empty() {
                break;
            }
        }
        let mut portable = LaneSum::default();
        sum_in_chunks(&mut portable, pieces.iter().copied(), LaneSum::add_body);
        let mut dispatched = LaneSum::default();
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F, checked just above.
            unsafe { dispatched.add_pieces_avx512(pieces.iter().copied()) };
        } else {
            sum_in_chunks(&mut dispatched, pieces.iter().copied(), LaneSum::add);
        }
        assert_eq!(portable.sum, dispatched.sum);
        assert_eq!(portable.compensation, dispatched.compensation);
        assert!(
            portable.compensation.iter().any(|&c| c != 0.0),
            "no rounding carried"
        );
        assert_eq!(sum_in_order(pieces.iter().copied()), portable.total());
    }

    #[test]
    fn scaling_sums_the_products_and_scales_in_place() {
        let mut values: Vec<f64> = (1..=21).map(f64::from).collect();
        let mut total = LaneSum::default();
        total.scale_with(&mut values, 0.5, |j| if j % 2 == 0 { 2.0 } else { 1.0 });
        // Even positions (values 1, 3, .., 21) doubled: 2 * 121 + (2 + 4 + .. + 20) = 352.
        assert_eq!(total.total(), 352.0);
        assert_eq!(values[0], 1.0);
        assert_eq!(values[1], 1.0);
        assert_eq!(values[20], 21.0);
    }
}

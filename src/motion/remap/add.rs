//! Two outputs of x passes added into one, for a single y pass of their sum (the switching
//! shares of a heading and its mirror, `roboflag.rs`).

use super::Extent;

/// `into` += `from`, layers of rows of `nx` cells, each holding its layer only over its
/// extent (the x pass leaves what lies outside it stale); returns the extent of the sum, the
/// smallest holding both, over which `into` then holds it (the cells of that extent outside
/// both are zeroed). When one of them is empty the other is the sum (`from` swapped into
/// `into` when `into` is), nothing added. Each cell of the sum is a + b, or the one value when
/// only one extent holds the cell, as adding the two layers whole gives.
/// The AVX-512 build when the CPU has it (the same sums: each is one addition).
pub(in crate::motion) fn add_moved(
    into: (&mut Vec<f64>, Extent),
    from: (&mut Vec<f64>, Extent),
    nx: usize,
) -> Extent {
    #[cfg(target_arch = "x86_64")]
    if super::wide() {
        // SAFETY: the CPU has AVX2, AVX-512F and FMA, checked just above.
        return unsafe { add_moved_avx512(into, from, nx) };
    }
    add_moved_body(into, from, nx)
}

/// [`add_moved`] compiled for AVX-512.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,avx512f")]
unsafe fn add_moved_avx512(
    into: (&mut Vec<f64>, Extent),
    from: (&mut Vec<f64>, Extent),
    nx: usize,
) -> Extent {
    add_moved_body(into, from, nx)
}

/// The body of [`add_moved`], compiled into its portable and its AVX-512 build.
#[inline(always)]
fn add_moved_body(
    (into, into_extent): (&mut Vec<f64>, Extent),
    (from, from_extent): (&mut Vec<f64>, Extent),
    nx: usize,
) -> Extent {
    if from_extent.is_empty() {
        return into_extent;
    }
    if into_extent.is_empty() {
        std::mem::swap(into, from);
        return from_extent;
    }
    let sum = into_extent.union(from_extent);
    for iy in sum.y0..sum.y1 {
        let row = &mut into[iy * nx..(iy + 1) * nx];
        // The cells of `into`'s own, the rest of the sum's zeroed.
        let (a, b) = if (into_extent.y0..into_extent.y1).contains(&iy) {
            (into_extent.x0, into_extent.x1)
        } else {
            (sum.x0, sum.x0)
        };
        row[sum.x0..a].fill(0.0);
        row[b..sum.x1].fill(0.0);
        if (from_extent.y0..from_extent.y1).contains(&iy) {
            let (a, b) = (from_extent.x0, from_extent.x1);
            let from = &from[iy * nx + a..iy * nx + b];
            row[a..b].iter_mut().zip(from).for_each(|(o, v)| *o += v);
        }
    }
    sum
}

//! The probability map Map_T (eq. 3) and obstacle footprints.
//!
//! P_i(c) is the probability that obstacle i occupies cell c: the mass of its belief in c summed
//! over heading (eq. 3's inner integral), or, with a footprint of radius r, the probability that
//! its disc covers c, i.e. the mass of the cells whose centres lie within r of c's centre. The
//! obstacles are independent given the data, so the map is
//!
//! ```text
//! Map_T(c) = 1 - prod_{i=1..l} (1 - P_i(c))                                      (eq. 3)
//! ```
//!
//! with P_i(c) = cell_area/|R| (or its footprint's share) for each of the undetected obstacles.
//!
//! - `occupancy.rs`: P_i(c) of one obstacle, the undetected obstacles' P_u(c), [`Footprint`]
//!   and [`Occupancies`];
//! - `workspace.rs`: the [`Workspace`] the passes run in;
//! - here: eq. 3, serially and across the cores.
//!
//! docs/MODEL.md "The map (eq. 3)" gives the math.

mod occupancy;
mod workspace;

use rayon::prelude::*;

use crate::belief::Belief;
use crate::grid::{Grid, Window};

use occupancy::{local_occupancy, place_in_field};
pub use occupancy::{occupancy, occupancy_with, undetected_occupancy, Footprint, Occupancies};
use workspace::Buffers;
pub use workspace::Workspace;

/// Eq. 3 into `out` (resized to the field): Map_T(c) = 1 - prod_i (1 - P_i(c)) over the detected
/// `beliefs` and `undetected` uniform obstacles.
///
/// Each belief touches only the cells of its window (grown by the footprint's reach); the field
/// is passed over once for the undetected obstacles and once at the end. Values lie in [0, 1].
/// Allocates its workspace on every call; [`fused_map_with`] takes it from the caller.
pub fn fused_map<'a>(
    grid: &Grid,
    beliefs: impl IntoIterator<Item = &'a Belief>,
    undetected: usize,
    footprint: Option<&Footprint>,
    out: &mut Vec<f64>,
) {
    let mut work = Workspace::new();
    fused_map_with(grid, beliefs, undetected, footprint, &mut work, out);
}

/// [`fused_map`] with a caller-owned workspace: the same values to the bit, and no allocation
/// once `work` and `out` have grown (the first call with a footprint also fills the undetected
/// obstacles' cache, again whenever the grid, the footprint or the undetected count changes).
pub fn fused_map_with<'a>(
    grid: &Grid,
    beliefs: impl IntoIterator<Item = &'a Belief>,
    undetected: usize,
    footprint: Option<&Footprint>,
    work: &mut Workspace,
    out: &mut Vec<f64>,
) {
    fuse(
        grid,
        beliefs,
        undetected,
        footprint,
        work,
        out,
        |_, _, _| {},
    );
}

/// [`fused_map_with`] and, in the same pass over the beliefs' mass, each belief's P_i(c) over
/// the field into `occupancy[i]` (resized to one field per belief; the values of
/// [`occupancy_with`] to the bit). A node that publishes Map_T and every obstacle's occupancy
/// reads each belief once instead of twice.
///
/// With `parallel` the beliefs are split into as many runs as the pool has threads, each run's
/// occupancies computed by one worker in buffers of its own, then the field's rows are split
/// across the cores for the product, each row folding the beliefs in their order: the same
/// values to the bit, and no allocation either once the workspace has grown.
#[allow(clippy::too_many_arguments)]
pub fn fused_map_and_occupancy<'a, I>(
    grid: &Grid,
    beliefs: I,
    undetected: usize,
    footprint: Option<&Footprint>,
    work: &mut Workspace,
    out: &mut Vec<f64>,
    occupancy: &mut Vec<Vec<f64>>,
    parallel: bool,
) where
    I: IntoIterator<Item = &'a Belief>,
    I::IntoIter: Clone + Sync,
{
    if parallel {
        return fused_map_and_occupancy_split(
            grid,
            beliefs.into_iter(),
            undetected,
            footprint,
            work,
            out,
            occupancy,
        );
    }
    let mut count = 0;
    fuse(
        grid,
        beliefs,
        undetected,
        footprint,
        work,
        out,
        |i, w, local| {
            if occupancy.len() <= i {
                occupancy.push(Vec::new());
            }
            place_in_field(grid, w, local, &mut occupancy[i]);
            count = i + 1;
        },
    );
    occupancy.truncate(count);
}

/// [`fused_map_and_occupancy`] across the cores.
fn fused_map_and_occupancy_split<'a>(
    grid: &Grid,
    beliefs: impl Iterator<Item = &'a Belief> + Clone + Sync,
    undetected: usize,
    footprint: Option<&Footprint>,
    work: &mut Workspace,
    out: &mut Vec<f64>,
    occupancy: &mut Vec<Vec<f64>>,
) {
    undetected_product(grid, undetected, footprint, work, out);
    let n = beliefs.clone().count();
    occupancy.resize_with(n, Vec::new);
    let unset = Window {
        x0: 0,
        y0: 0,
        nx: 0,
        ny: 0,
    };
    work.windows.clear();
    work.windows.resize(n, unset);
    // Runs of consecutive beliefs, one per worker, each with the worker's own buffers.
    let workers = rayon::current_num_threads().clamp(1, n.max(1));
    let run = n.div_ceil(workers).max(1);
    occupancy
        .par_chunks_mut(run)
        .zip(work.windows.par_chunks_mut(run))
        .zip(Buffers::first(&mut work.workers, workers).par_iter_mut())
        .enumerate()
        .for_each(|(r, ((fields, windows), buffers))| {
            let mine = beliefs.clone().skip(r * run);
            for ((belief, field), w) in mine.zip(fields).zip(windows) {
                *w = local_occupancy(grid, belief, footprint, buffers);
                place_in_field(grid, *w, &buffers.local, field);
            }
        });
    let windows = &work.windows;
    // Rows in bands of a few, so a band is worth a hand-off; within a row the beliefs are
    // folded in order, as the serial pass folds them, from their clamped fields (clamping
    // twice changes nothing).
    const ROWS_PER_BAND: usize = 8;
    let nx = grid.nx;
    out.par_chunks_mut(nx * ROWS_PER_BAND)
        .enumerate()
        .for_each(|(band, q)| {
            let y0 = band * ROWS_PER_BAND;
            let y1 = y0 + q.len() / nx;
            for (w, field) in windows.iter().zip(occupancy.iter()) {
                for iy in w.y0.max(y0)..w.y1().min(y1) {
                    let row = iy * nx;
                    let p = &field[row + w.x0..row + w.x1()];
                    let q = &mut q[row - y0 * nx + w.x0..row - y0 * nx + w.x1()];
                    q.iter_mut().zip(p).for_each(|(q, p)| *q *= 1.0 - p);
                }
            }
            q.iter_mut().for_each(|q| *q = (1.0 - *q).clamp(0.0, 1.0));
        });
}

/// Eq. 3 into `out`, handing each belief's local occupancy (index, window, unclamped values) to
/// `each` as it is folded in.
fn fuse<'a>(
    grid: &Grid,
    beliefs: impl IntoIterator<Item = &'a Belief>,
    undetected: usize,
    footprint: Option<&Footprint>,
    work: &mut Workspace,
    out: &mut Vec<f64>,
    mut each: impl FnMut(usize, Window, &[f64]),
) {
    // `out` holds the product of (1 - P_i) until the last line.
    undetected_product(grid, undetected, footprint, work, out);
    let buffers = work.serial();
    for (i, belief) in beliefs.into_iter().enumerate() {
        let w = local_occupancy(grid, belief, footprint, buffers);
        let local = &buffers.local;
        each(i, w, local);
        for iy in w.y0..w.y1() {
            let row = &local[(iy - w.y0) * w.nx..(iy - w.y0 + 1) * w.nx];
            let q = &mut out[iy * grid.nx + w.x0..iy * grid.nx + w.x1()];
            q.iter_mut()
                .zip(row)
                .for_each(|(q, p)| *q *= 1.0 - p.clamp(0.0, 1.0));
        }
    }
    out.iter_mut().for_each(|q| *q = (1.0 - *q).clamp(0.0, 1.0));
}

/// prod over the `undetected` obstacles of (1 - P_u(c)) into `out` (resized to the field), from
/// the cache in `work` with a footprint.
fn undetected_product(
    grid: &Grid,
    undetected: usize,
    footprint: Option<&Footprint>,
    work: &mut Workspace,
    out: &mut Vec<f64>,
) {
    let n = grid.cells_xy();
    out.clear();
    match (undetected, footprint) {
        (0, _) => out.resize(n, 1.0),
        (u, None) => {
            let q = (1.0 - grid.cell_area() / grid.area()).powf(u as f64);
            out.resize(n, q);
        }
        (u, Some(fp)) => {
            let fresh = !matches!(&work.undetected,
                Some((g, f, count, _)) if g == grid && f == fp && *count == u);
            if fresh {
                let q = undetected_occupancy(grid, footprint)
                    .into_iter()
                    .map(|p| (1.0 - p).powf(u as f64))
                    .collect();
                work.undetected = Some((grid.clone(), fp.clone(), u, q));
            }
            let (_, _, _, q) = work.undetected.as_ref().expect("filled above");
            out.extend_from_slice(q);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Pose2;
    use crate::sensor::{coverage, posterior_from_uniform, Detection, SensorParams};

    fn blob(grid: &Grid, x: f64, y: f64, sigma_xy: f64) -> Belief {
        let p = SensorParams {
            sigma_xy,
            range: 1e3,
            angle: std::f64::consts::TAU,
            ..SensorParams::default()
        };
        let cov = coverage(grid, &p.cone(Pose2::default()));
        let m = Detection { x, y, yaw: 0.7 };
        posterior_from_uniform(grid, &p.likelihood(grid, &cov, &m).unwrap(), 0.0)
    }

    #[test]
    fn a_reused_workspace_gives_the_fresh_map_to_the_bit() {
        let grid = Grid::paper();
        // Windows of different sizes, so the buffers grow and shrink between beliefs; a wide
        // one (more than a block of cells) and one against a corner.
        let a = [blob(&grid, 0.0, 0.0, 0.5), blob(&grid, 3.0, -2.0, 6.0)];
        let b = [blob(&grid, 29.9, 19.9, 1.0)];
        let disc = Footprint::disc(&grid, 1.5);
        let small = Footprint::disc(&grid, 0.9);
        let mut work = Workspace::new();
        let (mut reused, mut fresh) = (Vec::new(), Vec::new());
        for (beliefs, undetected, footprint) in [
            (&a[..], 6, None),
            (&a[..], 6, disc.as_ref()),
            (&b[..], 7, disc.as_ref()),
            (&b[..], 5, disc.as_ref()),
            (&a[..], 6, small.as_ref()),
            (&b[..], 0, None),
        ] {
            fused_map_with(
                &grid,
                beliefs,
                undetected,
                footprint,
                &mut work,
                &mut reused,
            );
            fused_map(&grid, beliefs, undetected, footprint, &mut fresh);
            assert_eq!(reused.len(), grid.cells_xy());
            assert!(
                reused
                    .iter()
                    .zip(&fresh)
                    .all(|(r, f)| r.to_bits() == f.to_bits()),
                "{undetected} undetected, footprint {:?}",
                footprint.map(|f| f.offsets.len())
            );
        }
    }

    #[test]
    fn fusing_across_the_cores_gives_the_serial_map_and_occupancy_to_the_bit() {
        let grid = Grid::paper();
        // More beliefs than rows per band, windows overlapping, one against a corner, one
        // wider than the field's height.
        let beliefs: Vec<Belief> = (0..11)
            .map(|i| {
                let f = i as f64;
                blob(&grid, -28.0 + 5.3 * f, -19.0 + 3.7 * f, 0.4 + 1.1 * f)
            })
            .chain([blob(&grid, 29.9, 19.9, 1.0)])
            .collect();
        let disc = Footprint::disc(&grid, 1.5);
        for (undetected, footprint) in [(0, None), (3, None), (2, disc.as_ref())] {
            let mut work = Workspace::new();
            let (mut serial, mut split) = (Vec::new(), Vec::new());
            let (mut serial_occ, mut split_occ) = (Vec::new(), vec![vec![0.5; 3]; 20]);
            let args = (&grid, &beliefs, undetected, footprint);
            fused_map_and_occupancy(
                args.0,
                args.1,
                args.2,
                args.3,
                &mut work,
                &mut serial,
                &mut serial_occ,
                false,
            );
            fused_map_and_occupancy(
                args.0,
                args.1,
                args.2,
                args.3,
                &mut work,
                &mut split,
                &mut split_occ,
                true,
            );
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&serial), bits(&split), "{undetected} undetected");
            assert_eq!(split_occ.len(), beliefs.len());
            for (a, b) in serial_occ.iter().zip(&split_occ) {
                assert_eq!(bits(a), bits(b));
            }
            let mut alone = Vec::new();
            fused_map(&grid, &beliefs, undetected, footprint, &mut alone);
            assert_eq!(bits(&alone), bits(&serial));
        }
    }
}

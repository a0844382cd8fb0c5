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

use std::sync::Arc;

use rayon::prelude::*;

use crate::belief::{spread_blocks, Belief};
use crate::grid::{Cell, Grid, Window};

/// Cells covered by a disc of radius `obstacle_radius` around a cell, as (dx, dy) offsets.
#[derive(Debug, Clone, PartialEq)]
pub struct Footprint {
    /// Offsets (in cells) of every cell whose centre lies within the radius of the centre cell.
    pub offsets: Vec<(isize, isize)>,
}

impl Footprint {
    /// The disc footprint, or `None` for radius 0 (centres only, the paper's map). A radius
    /// below one cell gives the centre cell alone. Non-positive or non-finite radii give `None`
    /// (the parameter is validated where it is read).
    pub fn disc(grid: &Grid, radius: f64) -> Option<Self> {
        if !(radius.is_finite() && radius > 0.0) {
            return None;
        }
        let res = grid.resolution;
        // A centre exactly on the circle counts as inside; the slack absorbs the rounding of
        // radius / resolution.
        let reach = (radius / res * (1.0 + 1e-12)).floor() as isize;
        let limit = (radius / res).powi(2) * (1.0 + 1e-12);
        let offsets = (-reach..=reach)
            .flat_map(|dy| (-reach..=reach).map(move |dx| (dx, dy)))
            .filter(|&(dx, dy)| ((dx * dx + dy * dy) as f64) <= limit)
            .collect();
        Some(Self { offsets })
    }

    /// The largest |dx| or |dy| of the offsets: how far the footprint reaches, in cells.
    pub fn reach(&self) -> usize {
        self.offsets
            .iter()
            .map(|&(dx, dy)| dx.unsigned_abs().max(dy.unsigned_abs()))
            .max()
            .unwrap_or(0)
    }
}

/// P_i(c) of `belief` over the cells its footprint can reach, into `buffers.local`; returns
/// that window. Values are not yet clamped to [0, 1] (a disc's sum can exceed 1 only by
/// rounding); the callers clamp as they read. A coarse belief's cell mass is shared evenly by
/// the field cells in it (the piecewise-constant density it stands for), and the footprint is
/// then applied on the field's cells as for any belief.
fn local_occupancy(
    grid: &Grid,
    belief: &Belief,
    footprint: Option<&Footprint>,
    buffers: &mut Buffers,
) -> Window {
    let Buffers {
        coarse,
        marginal,
        local: out,
    } = buffers;
    let level = belief.level();
    let own = belief.window();
    let w = own.refined(level);
    // The (x, y) marginal, layer by layer (contiguous reads).
    let target = if footprint.is_some() {
        &mut *marginal
    } else {
        &mut *out
    };
    if level.is_fine() {
        belief.xy_marginal_into(target);
    } else {
        belief.xy_marginal_into(coarse);
        target.clear();
        target.resize(w.cells(), 0.0);
        spread_blocks(coarse, own.nx, level.xy, target, w.nx, 0);
    }
    let Some(fp) = footprint else {
        return w;
    };
    // Scatter each cell's mass onto the cells its disc covers: P(c) = sum over c' with
    // |c' - c| <= r of the marginal at c' (the disc is symmetric).
    let grown = w.grown(fp.reach(), grid);
    out.clear();
    out.resize(grown.cells(), 0.0);
    for iy in w.y0..w.y1() {
        for ix in w.x0..w.x1() {
            let p = marginal[w.offset(Cell::new(ix, iy))];
            if p == 0.0 {
                continue;
            }
            for &(dx, dy) in &fp.offsets {
                let (tx, ty) = (ix as isize + dx, iy as isize + dy);
                if tx >= 0 && ty >= 0 && (tx as usize) < grid.nx && (ty as usize) < grid.ny {
                    out[grown.offset(Cell::new(tx as usize, ty as usize))] += p;
                }
            }
        }
    }
    grown
}

/// P_i(c) over the whole field `[iy][ix]`: the belief's (x, y) marginal, or with a footprint the
/// probability that the obstacle's disc covers c. Allocates; [`occupancy_with`] does not.
pub fn occupancy(grid: &Grid, belief: &Belief, footprint: Option<&Footprint>) -> Vec<f64> {
    let mut field = Vec::new();
    occupancy_with(grid, belief, footprint, &mut Workspace::new(), &mut field);
    field
}

/// [`occupancy`] into `out` (resized to the field), with a caller-owned workspace: the same
/// values, and no allocation once `work` and `out` have grown.
pub fn occupancy_with(
    grid: &Grid,
    belief: &Belief,
    footprint: Option<&Footprint>,
    work: &mut Workspace,
    out: &mut Vec<f64>,
) {
    let buffers = work.serial();
    let w = local_occupancy(grid, belief, footprint, buffers);
    place_in_field(grid, w, &buffers.local, out);
}

/// The local occupancy `local` over window `w`, clamped to [0, 1], laid over the whole field in
/// `field` (resized; zero outside the window).
fn place_in_field(grid: &Grid, w: Window, local: &[f64], field: &mut Vec<f64>) {
    field.clear();
    field.resize(grid.cells_xy(), 0.0);
    for iy in w.y0..w.y1() {
        let row = &local[(iy - w.y0) * w.nx..(iy - w.y0 + 1) * w.nx];
        let to = &mut field[iy * grid.nx + w.x0..iy * grid.nx + w.x1()];
        to.iter_mut()
            .zip(row)
            .for_each(|(f, p)| *f = p.clamp(0.0, 1.0));
    }
}

/// P_i(c) of an undetected obstacle (uniform over R): cell_area/|R|, or its footprint's share.
///
/// With a footprint the share is cell_area/|R| times the number of footprint cells inside the
/// field, so it is smaller along the walls, where part of the disc around c lies outside R.
pub fn undetected_occupancy(grid: &Grid, footprint: Option<&Footprint>) -> Vec<f64> {
    let per_cell = grid.cell_area() / grid.area();
    let Some(fp) = footprint else {
        return vec![per_cell; grid.cells_xy()];
    };
    let inside = |i: usize, d: isize, n: usize| {
        let t = i as isize + d;
        t >= 0 && (t as usize) < n
    };
    let mut out = Vec::with_capacity(grid.cells_xy());
    for iy in 0..grid.ny {
        for ix in 0..grid.nx {
            let count = fp
                .offsets
                .iter()
                .filter(|&&(dx, dy)| inside(ix, dx, grid.nx) && inside(iy, dy, grid.ny))
                .count();
            out.push((count as f64 * per_cell).min(1.0));
        }
    }
    out
}

/// P_i(c) of every obstacle id 1..=l over the field, `[iy][ix]`, as
/// [`crate::Estimator::fused_map_and_occupancy`] leaves them: each detected obstacle's own
/// field, and one P_u(c) shared by the undetected ones instead of a copy each (a copy per
/// undetected id would cost as many fields a call).
#[derive(Debug, Clone, Default)]
pub struct Occupancies {
    /// The detected obstacles' fields, in the order of the estimator's tracks (the order the
    /// map pass writes them in, so their buffers are reused from call to call).
    pub(crate) by_track: Vec<Vec<f64>>,
    /// By id - 1: the obstacle's index in `by_track`, `None` while it is undetected.
    pub(crate) slot: Vec<Option<usize>>,
    /// P_u(c) of an undetected obstacle.
    pub(crate) undetected: Arc<[f64]>,
}

impl Occupancies {
    /// None yet; the estimator fills them.
    pub fn new() -> Self {
        Self::default()
    }

    /// The number of obstacle ids held (l once filled).
    pub fn len(&self) -> usize {
        self.slot.len()
    }

    /// Whether no id is held.
    pub fn is_empty(&self) -> bool {
        self.slot.is_empty()
    }

    /// P_i(c) of obstacle `id`. Panics unless 1 <= id <= [`Occupancies::len`].
    pub fn of(&self, id: usize) -> &[f64] {
        match self.slot_of(id) {
            Some(j) => &self.by_track[j],
            None => &self.undetected,
        }
    }

    /// Whether obstacle `id`'s field is the undetected obstacles' shared P_u(c). Panics unless
    /// 1 <= id <= [`Occupancies::len`].
    pub fn is_undetected(&self, id: usize) -> bool {
        self.slot_of(id).is_none()
    }

    /// Every id's field, in id order.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = &[f64]> + Clone + '_ {
        (0..self.len()).map(|i| self.of(i + 1))
    }

    fn slot_of(&self, id: usize) -> Option<usize> {
        assert!(
            (1..=self.len()).contains(&id),
            "Obstacle id {id} is not in 1..={}",
            self.len()
        );
        self.slot[id - 1]
    }
}

/// The map's workspace, owned by the caller of [`fused_map_with`], [`fused_map_and_occupancy`]
/// and [`occupancy_with`] and passed in, so that the map of every tick allocates nothing once
/// it has grown.
///
/// It holds the buffers one belief's P_i(c) is computed in (its (x, y) marginal, a coarse
/// belief's coarse marginal, the local occupancy), one set per worker of the pass split across
/// the cores (the serial pass uses the first), each grown to the largest window it has seen;
/// the split pass's window of each belief; and, with a footprint, the undetected obstacles'
/// prod (1 - P_u(c)), which depends only on the grid, the footprint and their number and costs
/// a pass over the footprint of every cell to build. Its contents never change a result: a
/// fresh workspace gives the same values to the bit.
#[derive(Debug, Clone, Default)]
pub struct Workspace {
    /// One set per worker; the serial pass uses the first.
    workers: Vec<Buffers>,
    /// The split pass's window of each belief's local occupancy, in the beliefs' order.
    windows: Vec<Window>,
    /// (grid, footprint, undetected count) and prod over them of (1 - P_u(c)), per cell.
    undetected: Option<(Grid, Footprint, usize, Vec<f64>)>,
}

/// The buffers one belief's P_i(c) is computed in.
#[derive(Debug, Clone, Default)]
struct Buffers {
    /// A coarse belief's (x, y) marginal on its own cells.
    coarse: Vec<f64>,
    /// The (x, y) marginal on the field's cells, with a footprint.
    marginal: Vec<f64>,
    /// P_i(c) over the window the belief's footprint can reach.
    local: Vec<f64>,
}

impl Workspace {
    /// Empty; it grows on first use.
    pub fn new() -> Self {
        Self::default()
    }

    /// The serial pass's buffers: the first worker's.
    fn serial(&mut self) -> &mut Buffers {
        &mut Buffers::first(&mut self.workers, 1)[0]
    }
}

impl Buffers {
    /// The first `n` sets of `sets`, grown to `n` when it holds fewer (it keeps more when an
    /// earlier call had more workers).
    fn first(sets: &mut Vec<Buffers>, n: usize) -> &mut [Buffers] {
        if sets.len() < n {
            sets.resize_with(n, Buffers::default);
        }
        &mut sets[..n]
    }
}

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

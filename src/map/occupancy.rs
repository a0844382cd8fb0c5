//! P_i(c), the probability that one obstacle occupies cell c (eq. 3's inner integral): its
//! belief's (x, y) marginal, or with a footprint the probability that its disc covers c; the
//! undetected obstacles' P_u(c); and the [`Occupancies`] of every id (docs/MODEL.md "The map
//! (eq. 3)").

use std::sync::Arc;

use super::workspace::{Buffers, Workspace};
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
pub(super) fn local_occupancy(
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
pub(super) fn place_in_field(grid: &Grid, w: Window, local: &[f64], field: &mut Vec<f64>) {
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

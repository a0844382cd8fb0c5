//! The probability map Map_T (eq. 3) and obstacle footprints.
//!
//! STUB: the API is fixed; the bodies are being written.

use crate::belief::Belief;
use crate::grid::Grid;

/// Cells covered by a disc of radius `obstacle_radius` around a cell, as (dx, dy) offsets.
#[derive(Debug, Clone, PartialEq)]
pub struct Footprint {
    /// Offsets (in cells) of every cell whose centre lies within the radius of the centre cell.
    pub offsets: Vec<(isize, isize)>,
}

impl Footprint {
    /// The disc footprint, or `None` for radius 0 (centres only, the paper's map).
    pub fn disc(grid: &Grid, radius: f64) -> Option<Self> {
        let _ = (grid, radius);
        todo!("Footprint::disc")
    }
}

/// P_i(c) over the whole field `[iy][ix]`: the belief's (x, y) marginal, or with a footprint the
/// probability that the obstacle's disc covers c.
pub fn occupancy(grid: &Grid, belief: &Belief, footprint: Option<&Footprint>) -> Vec<f64> {
    let _ = (grid, belief, footprint);
    todo!("map::occupancy")
}

/// P_i(c) of an undetected obstacle (uniform over R): cell_area/|R|, or its footprint's share.
pub fn undetected_occupancy(grid: &Grid, footprint: Option<&Footprint>) -> Vec<f64> {
    let _ = (grid, footprint);
    todo!("map::undetected_occupancy")
}

/// Eq. 3 into `out` (resized to the field): Map_T(c) = 1 - prod_i (1 - P_i(c)) over the detected
/// `beliefs` and `undetected` uniform obstacles.
pub fn fused_map<'a>(
    grid: &Grid,
    beliefs: impl IntoIterator<Item = &'a Belief>,
    undetected: usize,
    footprint: Option<&Footprint>,
    out: &mut Vec<f64>,
) {
    let _ = (grid, undetected, footprint, out);
    let _ = beliefs.into_iter();
    todo!("map::fused_map")
}

//! The map's workspace: the buffers the map passes run in, owned by their caller.

use super::Footprint;
use crate::grid::{Grid, Window};

/// The map's workspace, owned by the caller of [`fused_map_with`](super::fused_map_with),
/// [`fused_map_and_occupancy`](super::fused_map_and_occupancy) and
/// [`occupancy_with`](super::occupancy_with) and passed in, so that the map of every tick
/// allocates nothing once it has grown.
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
    pub(super) workers: Vec<Buffers>,
    /// The split pass's window of each belief's local occupancy, in the beliefs' order.
    pub(super) windows: Vec<Window>,
    /// (grid, footprint, undetected count) and prod over them of (1 - P_u(c)), per cell.
    pub(super) undetected: Option<(Grid, Footprint, usize, Vec<f64>)>,
}

/// The buffers one belief's P_i(c) is computed in.
#[derive(Debug, Clone, Default)]
pub(super) struct Buffers {
    /// A coarse belief's (x, y) marginal on its own cells.
    pub(super) coarse: Vec<f64>,
    /// The (x, y) marginal on the field's cells, with a footprint.
    pub(super) marginal: Vec<f64>,
    /// P_i(c) over the window the belief's footprint can reach.
    pub(super) local: Vec<f64>,
}

impl Workspace {
    /// Empty; it grows on first use.
    pub fn new() -> Self {
        Self::default()
    }

    /// The serial pass's buffers: the first worker's.
    pub(super) fn serial(&mut self) -> &mut Buffers {
        &mut Buffers::first(&mut self.workers, 1)[0]
    }
}

impl Buffers {
    /// The first `n` sets of `sets`, grown to `n` when it holds fewer (it keeps more when an
    /// earlier call had more workers).
    pub(super) fn first(sets: &mut Vec<Buffers>, n: usize) -> &mut [Buffers] {
        if sets.len() < n {
            sets.resize_with(n, Buffers::default);
        }
        &mut sets[..n]
    }
}

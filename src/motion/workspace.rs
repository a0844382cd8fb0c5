//! [`Workspace`]: every buffer a prediction step needs, owned by the caller and passed to
//! [`MotionModel::predict`](super::MotionModel::predict).

use super::blur::BlurBuffers;
use super::remap::{Extent, Move, Remap};
use super::switching::SwitchPath;
use crate::belief::Belief;

/// The buffers of prediction steps: one workspace serves any number of beliefs, of any window
/// and any model, one after the other; a thread predicting beliefs needs one of its own.
///
/// Every buffer only grows: once a workspace has served the largest window it will see, a step
/// allocates nothing (nor does the belief, once its window has stopped growing). Its contents
/// never outlive a step, so which beliefs it served before never changes a result.
///
/// A step computes the belief's next mass in the workspace's second buffer and then makes it
/// the belief's, swapped in or copied. Cloning copies the buffers, so a clone is as warm
/// as the original.
#[derive(Default, Clone)]
pub struct Workspace {
    /// The second half of the step's double buffer, the belief's own mass being the first.
    pub(super) next: Vec<f64>,
    /// The remaps' layers and line buffers.
    pub(super) passes: Passes,
    /// The blurs' layer and kernels.
    pub(super) blur: BlurBuffers,
    /// The switching mass's paths through the current step.
    pub(super) paths: Vec<SwitchPath>,
}

/// The layers the remaps of a step pass between them, and their line buffers.
#[derive(Debug, Default, Clone)]
pub(super) struct Passes {
    /// The x pass's outputs, one layer per move.
    pub(super) moved: Vec<Vec<f64>>,
    /// Where each of `moved` holds mass.
    pub(super) extents: Vec<Extent>,
    /// The moves of one x pass.
    pub(super) moves: Vec<Move>,
    /// The switching mass of each path after a leg, pooled over headings.
    pub(super) switched: Vec<Vec<f64>>,
    /// The same after the next leg (three-leg paths).
    pub(super) spare: Vec<f64>,
    pub(super) remap: Remap,
}

impl std::fmt::Debug for Workspace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Workspace")
            .field("next_capacity", &self.next.capacity())
            .field("layers", &self.passes.moved.len())
            .finish_non_exhaustive()
    }
}

impl Workspace {
    /// An empty workspace; its buffers grow on first use.
    pub fn new() -> Self {
        Self::default()
    }

    /// Sizes the buffers for a step of a belief of `len` values on a field of `field` (nx, ny)
    /// cells, with `moves` moves per x pass and `paths` switch paths. The layer and line
    /// buffers are sized for the whole field at once, so that they do not grow again with every
    /// window that grows (they hold one layer each, a small part of a belief); a window uses the
    /// first `cells()` of each. `next` is given exactly `len` values (its contents are stale: a
    /// step writes every value before it reads one). Nothing shrinks, so beliefs of different
    /// windows predicted one after the other do not clear the difference each time.
    pub(super) fn fit(&mut self, field: (usize, usize), len: usize, moves: usize, paths: usize) {
        if self.next.capacity() < len {
            // A fresh buffer: growing the old one would copy values no one reads.
            self.next = Vec::new();
            self.next = vec![0.0; len];
        } else {
            // Within capacity: at most a longer tail is written.
            self.next.resize(len, 0.0);
        }
        let n = field.0 * field.1;
        let passes = &mut self.passes;
        if passes.moved.len() < moves {
            passes.moved.resize_with(moves, Vec::new);
        }
        if passes.switched.len() < paths {
            passes.switched.resize_with(paths, Vec::new);
        }
        if passes.extents.len() < moves {
            passes.extents.resize(moves, Extent::EMPTY);
        }
        for buffer in passes
            .moved
            .iter_mut()
            .chain(passes.switched.iter_mut())
            .chain([&mut passes.spare])
        {
            if buffer.len() < n {
                buffer.resize(n, 0.0);
            }
        }
        passes.remap.reserve(field);
        self.blur.fit(n);
    }

    /// Makes the step's result the belief's mass when it is in `next` (`in_next`).
    ///
    /// Swapped in when the belief's buffer is at least as large as `next` (then the workspace
    /// keeps one at least as large as it had), copied otherwise: a smaller buffer swapped into
    /// the workspace would have to grow again for the next larger belief, each step, when beliefs
    /// of different sizes share a workspace. So the workspace never shrinks, the belief's buffer
    /// always holds its mass, and neither allocates in a steady state.
    pub(super) fn settle(&mut self, belief: &mut Belief, in_next: bool) {
        if !in_next {
            return;
        }
        if belief.mass_capacity() >= self.next.capacity() {
            belief.swap_mass(&mut self.next);
        } else {
            belief.mass_mut().copy_from_slice(&self.next);
        }
    }
}

/// The two halves of a step's double buffer: the belief's mass and the workspace's `next`, one
/// of them holding the current values.
pub(super) struct DoubleBuffer<'a> {
    halves: [&'a mut [f64]; 2],
    /// 0: the values are in the belief's mass; 1: in `next`.
    current: usize,
}

impl<'a> DoubleBuffer<'a> {
    /// The buffer over `mass` (current) and `next`, of the same length.
    pub(super) fn new(mass: &'a mut [f64], next: &'a mut [f64]) -> Self {
        debug_assert_eq!(mass.len(), next.len());
        Self {
            halves: [mass, next],
            current: 0,
        }
    }

    /// The current values.
    pub(super) fn current(&mut self) -> &mut [f64] {
        &mut *self.halves[self.current]
    }

    /// Runs `pass` from the current values into the other half, which becomes current.
    pub(super) fn pass(&mut self, pass: impl FnOnce(&[f64], &mut [f64])) {
        let [mass, next] = &mut self.halves;
        if self.current == 0 {
            pass(mass, next);
        } else {
            pass(next, mass);
        }
        self.current ^= 1;
    }

    /// Whether the current values are in the workspace's `next`.
    pub(super) fn in_next(&self) -> bool {
        self.current == 1
    }
}

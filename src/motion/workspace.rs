//! [`Workspace`]: every buffer a prediction step needs, owned by the caller and passed to
//! [`MotionModel::predict`](super::MotionModel::predict).

use super::blur::BlurBuffers;
use super::remap::{Extent, Move, Remap};
use super::switching::SwitchPath;
use crate::belief::Belief;
use crate::grid::Window;

/// The buffers of prediction steps: one workspace serves any number of beliefs, of any window
/// and any model, one after the other; a thread predicting beliefs needs one of its own.
///
/// Every buffer only grows: once a workspace has served the largest window it will see, a step
/// allocates nothing (nor does the belief, once its window has stopped growing). Its contents
/// never outlive a step, so which beliefs it served before never changes a result.
///
/// A step moves the belief's mass in place, heading layer by heading layer (see [`Layers`]);
/// a pass that reads every layer to write each, the heading blur, writes into the workspace's
/// second buffer, and the result is then made the belief's, swapped in or copied. Cloning copies
/// the buffers, so a clone is as warm as the original.
#[derive(Default, Clone)]
pub struct Workspace {
    /// The second half of the step's double buffer, the belief's own mass being the first.
    pub(super) next: Vec<f64>,
    /// Moves a step's layers from one half of its double buffer into the other, as the steps
    /// did before they moved them in place: for the test that both give the same bits.
    #[cfg(test)]
    pub(super) moves_apart: bool,
    /// Re-lays the belief over a step's grown window before the step ([`Belief::grow_to`]),
    /// so that the first x pass reads the layers laid over that window, as the steps did before
    /// it read them where the old window laid them ([`Workspace::grow`]): for the test that
    /// both give the same bits.
    #[cfg(test)]
    pub(super) relay_first: bool,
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
    /// The switching shares after their first leg that wait for their mirror heading's, to be
    /// pooled with them by one y pass (`roboflag.rs`), and the layers free for them.
    pub(super) waiting: Vec<Waiting>,
    pub(super) free: Vec<Vec<f64>>,
    pub(super) remap: Remap,
}

/// A switching share after its first leg (path `path`'s), waiting in [`Passes`] for the x pass
/// of `heading`, its heading's mirror.
#[derive(Debug, Clone)]
pub(super) struct Waiting {
    pub(super) heading: usize,
    pub(super) path: usize,
    pub(super) layer: Vec<f64>,
    pub(super) extent: Extent,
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

    /// Sizes the buffers for a step on a field of `field` (nx, ny) cells, with `moves` moves per
    /// x pass and `paths` switch paths. The layer and line buffers are sized for the whole field
    /// at once, so that they do not grow again with every window that grows (they hold one layer
    /// each, a small part of a belief); a window uses the first `cells()` of each. `next` is
    /// sized by the step's double buffer, only if a pass needs it ([`DoubleBuffer::pass`]).
    /// Nothing shrinks, so beliefs of different windows predicted one after the other do not
    /// clear the difference each time.
    pub(super) fn fit(&mut self, field: (usize, usize), moves: usize, paths: usize) {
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

    /// Makes `window` (which contains the belief's) the belief's for a step whose first x pass
    /// reads each layer where it lies and lays it over `window` ([`Belief::grow_unlaid`]);
    /// returns the window the layers lie over.
    pub(super) fn grow(&self, belief: &mut Belief, window: Window) -> Window {
        #[cfg(test)]
        if self.relay_first {
            belief.grow_to(window);
            return window;
        }
        belief.grow_unlaid(window)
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

/// Fits `next` to `len` values (its contents are stale: a pass writes every value before it
/// reads one): a fresh buffer when it has too little room (growing the old one would copy
/// values no one reads), else at most a longer tail written.
fn fit_next(next: &mut Vec<f64>, len: usize) {
    if next.capacity() < len {
        *next = Vec::new();
        *next = vec![0.0; len];
    } else {
        next.resize(len, 0.0);
    }
}

/// Where a step's moves read each heading layer and write it.
///
/// In place (the belief's own mass, or whichever half of the double buffer holds the values):
/// sound because every move of a step reads layer k of the mass only in the first x pass of
/// heading k, wholly, into its own output layers, before the y pass of that move writes layer k
/// (`Write::Set`, every cell of it), and nothing reads layer k after that but the later legs'
/// additions into it. A RoboFlag step reads the layers laid over the belief's old window
/// (m cells each, layer k from k m) and writes them over the grown one (n >= m cells, from
/// k n), the headings from the last to the first: the layer k written overlaps only the old
/// layers k and above (old layer j < k ends at (j + 1) m <= k n), all read by then. So no
/// layer is read after it is written, and the result is the one a separate destination gets,
/// to the bit (a test compares both).
pub(super) enum Layers<'a> {
    /// Every layer read and written in the same buffer.
    InPlace(&'a mut [f64]),
    /// Read from `src`, written into `dst`, of the same length.
    #[cfg(test)]
    Apart { src: &'a [f64], dst: &'a mut [f64] },
}

impl Layers<'_> {
    /// Layer k of the values read, layers of `n` cells.
    pub(super) fn source(&self, k: usize, n: usize) -> &[f64] {
        match self {
            Layers::InPlace(mass) => &mass[k * n..(k + 1) * n],
            #[cfg(test)]
            Layers::Apart { src, .. } => &src[k * n..(k + 1) * n],
        }
    }

    /// Layer k of the values written, layers of `n` cells.
    pub(super) fn target(&mut self, k: usize, n: usize) -> &mut [f64] {
        match self {
            Layers::InPlace(mass) => &mut mass[k * n..(k + 1) * n],
            #[cfg(test)]
            Layers::Apart { dst, .. } => &mut dst[k * n..(k + 1) * n],
        }
    }
}

/// The two halves of a step's double buffer: the belief's mass and the workspace's `next`, one
/// of them holding the current values.
pub(super) struct DoubleBuffer<'a> {
    mass: &'a mut [f64],
    /// Sized to the mass on the first pass into it.
    next: &'a mut Vec<f64>,
    /// Whether the current values are in `next`.
    in_next: bool,
    /// Whether [`DoubleBuffer::moves`] moves into the other half (the test of [`Layers`]).
    #[cfg(test)]
    apart: bool,
}

impl<'a> DoubleBuffer<'a> {
    /// The buffer over `mass` (current) and `work`'s `next`.
    pub(super) fn new(mass: &'a mut [f64], next: &'a mut Vec<f64>) -> Self {
        Self {
            mass,
            next,
            in_next: false,
            #[cfg(test)]
            apart: false,
        }
    }

    /// Makes its moves apart when `apart` (the test of [`Layers`]).
    #[cfg(test)]
    pub(super) fn set_apart(&mut self, apart: bool) {
        self.apart = apart;
    }

    /// The current values.
    pub(super) fn current(&mut self) -> &mut [f64] {
        if self.in_next {
            self.next
        } else {
            self.mass
        }
    }

    /// Runs `pass` from the current values into the other half, which becomes current.
    pub(super) fn pass(&mut self, pass: impl FnOnce(&[f64], &mut [f64])) {
        if self.in_next {
            pass(self.next, self.mass);
        } else {
            fit_next(self.next, self.mass.len());
            pass(self.mass, self.next);
        }
        self.in_next ^= true;
    }

    /// Runs `moves` on the current values, in place ([`Layers`]).
    pub(super) fn moves(&mut self, moves: impl FnOnce(Layers<'_>)) {
        #[cfg(test)]
        if self.apart {
            return self.pass(|src, dst| moves(Layers::Apart { src, dst }));
        }
        moves(Layers::InPlace(self.current()));
    }

    /// Whether the current values are in the workspace's `next`.
    pub(super) fn in_next(&self) -> bool {
        self.in_next
    }
}

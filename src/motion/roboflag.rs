//! [`RoboFlagModel`]: the paper's obstacles (section 5.1) without their target, as docs/MODEL.md
//! ("The RoboFlag model") reads them.
//!
//! How a step is computed. With [`SwitchTiming::Mean`] every cell is remapped three times: the
//! kept share along its heading, the switching share's first leg (one x pass over a heading
//! layer serves both, [`RoboFlagModel::kept_and_first_legs`]), and after pooling and the redraw
//! from h(theta | x, y) (multiplied in as the layer is read, never stored) the last leg
//! ([`RoboFlagModel::later_legs`]); then the optional blurs. Each remap is an x pass and a y
//! pass (see `remap/`).

use crate::belief::Belief;
use crate::error::ConfigError;
use crate::grid::{Cell, Grid, Window};

use super::blur::heading_blur;
use super::heading::HeadingTable;
use super::kinematics::{Kinematics, Walls};
use super::remap::{ShiftScheme, Source, Write};
use super::switching::{switch_paths, SwitchPath, SwitchTiming};
use super::workspace::{DoubleBuffer, Layers, Passes, Workspace};
use super::{MotionModel, MotionParams};

/// The RoboFlag obstacle (paper section 5.1) without its target, as docs/MODEL.md reads it.
///
/// One step of tau seconds (eq. 2): with p_s = 1 - exp(-lambda*tau),
/// - mass 1 - p_s keeps its heading theta and moves speed*tau along it;
/// - mass p_s switches inside the step: it moves speed*s on its old heading, takes a new heading
///   from h(theta | x, y) of the cell it has reached, and moves speed*(tau - s) on that, with
///   s = E[s | s < tau] ([`SwitchTiming::Mean`], the default; see [`SwitchTiming::Refined`] for
///   the alternative).
///
/// h(theta | x, y) is the distribution of the direction from (x, y) to a point uniform over R:
/// the area of R inside each heading bin's wedge, over |R|, averaged over the cell
/// ([`heading_distribution`](super::heading_distribution)); near a wall it has almost no mass
/// pointing into the wall.
#[derive(Debug, Clone)]
pub struct RoboFlagModel {
    kin: Kinematics,
    switch_rate: f64,
    timing: SwitchTiming,
    /// h(k | cell) over the whole field.
    heading: HeadingTable,
}

impl RoboFlagModel {
    /// The model for `grid` with `params` (whose `model` is not consulted), stepping at most `dt`
    /// seconds; builds the h(theta | x, y) table.
    pub fn new(grid: &Grid, params: &MotionParams, dt: f64) -> Result<Self, ConfigError> {
        let kin = Kinematics::new(grid, params, dt)?;
        Ok(Self {
            kin,
            switch_rate: params.switch_rate,
            timing: SwitchTiming::Mean,
            heading: HeadingTable::new(grid),
        })
    }

    /// The same model with another shift scheme than `params.shift` (default
    /// [`ShiftScheme::Parabolic`]).
    pub fn with_shift(mut self, scheme: ShiftScheme) -> Self {
        self.kin.scheme = scheme;
        self
    }

    /// The same model with another switch timing (default [`SwitchTiming::Mean`]).
    pub fn with_timing(mut self, timing: SwitchTiming) -> Self {
        self.timing = match timing {
            SwitchTiming::Refined { nodes } => SwitchTiming::Refined {
                nodes: nodes.max(1),
            },
            t => t,
        };
        self
    }

    /// h(k | cell): the probability that the direction from `cell` to a point uniform over R
    /// falls in heading bin k (sums to 1 over k).
    pub fn heading_probability(&self, k: usize, cell: Cell) -> f64 {
        self.heading.get(k, cell)
    }

    /// One step of `tau` (at most dt): the window grown, the moves, the blurs. The mass is
    /// not re-laid over the grown window first: the first x pass reads each layer where the
    /// old window laid it ([`RoboFlagModel::kept_and_first_legs`]).
    fn step(&self, grid: &Grid, belief: &mut Belief, tau: f64, work: &mut Workspace) {
        let mut paths = std::mem::take(&mut work.paths);
        switch_paths(self.switch_rate, self.timing, tau, &mut paths);
        let legs = paths.iter().map(|p| p.count).max().unwrap_or(1);
        let window = self.kin.grown_window(grid, belief, tau, legs);
        let laid = work.grow(belief, window);
        work.fit(self.kin.field(), 1 + paths.len(), paths.len());
        let step = Step {
            window,
            laid,
            walls: self.kin.walls(window),
            tau,
            paths: &paths,
        };
        let Workspace {
            next, passes, blur, ..
        } = work;
        let mut buffer = DoubleBuffer::new(belief.mass_mut(), next);
        #[cfg(test)]
        buffer.set_apart(work.moves_apart);
        buffer.moves(|mut layers| {
            self.kept_and_first_legs(&mut layers, &step, passes);
            self.later_legs(&mut layers, &step, passes);
        });
        if self.kin.blur.heading_kernel(tau, &mut blur.heading_kernel) {
            let (bins, kernel) = (self.kin.bins, &blur.heading_kernel);
            buffer.pass(|src, dst| heading_blur(src, dst, bins, kernel));
        }
        self.kin.blur.position(buffer.current(), window, tau, blur);
        let in_next = buffer.in_next();
        work.settle(belief, in_next);
        work.paths = paths;
    }

    /// The first remap of every cell, from the mass `layers` reads, laid over the old window
    /// (`step.laid`): one x pass over each heading layer serves every move that starts from it,
    /// and lays what it moves over the step's window. The share exp(-lambda*tau) that keeps
    /// heading k moves speed*tau along it into layer k of what `layers` writes; each path's
    /// share moves its first leg along it, and where it arrives the headings are pooled into
    /// the path's layer of `passes.switched` (the switch forgets the old one).
    ///
    /// In place, from the last heading to the first: layer k written (from k n, n the step
    /// window's cells) overlaps only the old layers k and above (layer j < k of the old window
    /// ends at (j + 1) m <= k m <= k n, m its cells), which the x passes of headings k and above
    /// have read wholly by then.
    fn kept_and_first_legs(&self, layers: &mut Layers<'_>, step: &Step<'_>, passes: &mut Passes) {
        let kin = &self.kin;
        let Step {
            window,
            laid,
            walls,
            tau,
            paths,
        } = *step;
        let n = window.cells();
        let p_keep = (-self.switch_rate * tau).exp();
        let Passes {
            moved,
            extents,
            moves,
            switched,
            remap,
            ..
        } = passes;
        let switched = &mut switched[..paths.len()];
        switched.iter_mut().for_each(|s| s[..n].fill(0.0));
        for k in (0..kin.bins).rev() {
            moves.clear();
            moves.push(kin.movement(k, kin.speed * tau, p_keep));
            moves.extend(
                paths
                    .iter()
                    .map(|path| kin.movement(k, kin.speed * path.legs[0], path.weight)),
            );
            let src = Source::within(layers.source(k, laid.cells()), laid, window);
            remap.rows(src, None, window, walls.x, moves, moved, extents);
            let dst = layers.target(k, n);
            let (keep, y) = (&moved[0], moves[0].y);
            remap.columns(keep, window, extents[0], y, dst, walls.y, Write::Set);
            for (j, pooled) in switched.iter_mut().enumerate() {
                let (moved, extent, y) = (&moved[1 + j], extents[1 + j], moves[1 + j].y);
                let pooled = &mut pooled[..n];
                remap.columns(moved, window, extent, y, pooled, walls.y, Write::Add);
            }
        }
    }

    /// Every later leg of every path: a new heading from h(theta | x, y) of the cell reached
    /// (multiplied in as the x pass reads the pooled layer), and that leg's move along it;
    /// pooled again between two switches (three-leg paths), added into layer k of what `layers`
    /// writes after the last.
    fn later_legs(&self, layers: &mut Layers<'_>, step: &Step<'_>, passes: &mut Passes) {
        let kin = &self.kin;
        let Step {
            window,
            walls,
            paths,
            ..
        } = *step;
        let n = window.cells();
        let Passes {
            moved,
            extents,
            switched,
            spare,
            remap,
            ..
        } = passes;
        for (path, pooled) in paths.iter().zip(switched.iter_mut()) {
            for (i, &leg) in path.legs[..path.count].iter().enumerate().skip(1) {
                let last = i + 1 == path.count;
                if !last {
                    spare[..n].fill(0.0);
                }
                for k in 0..kin.bins {
                    let mv = kin.movement(k, kin.speed * leg, 1.0);
                    let weights = Some((self.heading.layer(k), self.heading.stride()));
                    let one = std::slice::from_ref(&mv);
                    if k > 0 {
                        // The pooled layer is read once per heading, unchanged in between.
                        remap.same_source();
                    }
                    let src = Source::whole(&pooled[..n], window);
                    remap.rows(src, weights, window, walls.x, one, moved, extents);
                    let dst = if last {
                        layers.target(k, n)
                    } else {
                        &mut spare[..n]
                    };
                    let (moved, add) = (&moved[0], Write::Add);
                    remap.columns(moved, window, extents[0], mv.y, dst, walls.y, add);
                }
                if !last {
                    std::mem::swap(pooled, spare);
                }
            }
        }
    }
}

/// What the phases of a step share: the window the step works on, the belief's window before
/// it (where its mass is laid until the first x pass), the walls, the step's length (s) and the
/// switching mass's paths through it.
#[derive(Clone, Copy)]
struct Step<'a> {
    window: Window,
    laid: Window,
    walls: Walls,
    tau: f64,
    paths: &'a [SwitchPath],
}

impl MotionModel for RoboFlagModel {
    fn predict(&self, grid: &Grid, belief: &mut Belief, tau: f64, work: &mut Workspace) {
        self.kin
            .in_steps(grid, belief, tau, |b, t| self.step(grid, b, t, work));
    }

    fn reach(&self, tau: f64) -> f64 {
        self.kin.speed * tau.max(0.0)
    }
}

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
use super::remap::{add_moved, ShiftScheme, Source, Write};
use super::switching::{switch_paths, SwitchPath, SwitchTiming};
use super::workspace::{DoubleBuffer, Layers, Passes, Waiting, Workspace};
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
    /// the path's layer of `passes.switched` (the switch forgets the old one), by pairs
    /// ([`RoboFlagModel::pool_first_leg`]).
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
        passes.switched[..paths.len()]
            .iter_mut()
            .for_each(|s| s[..n].fill(0.0));
        for k in (0..kin.bins).rev() {
            let Passes {
                moved,
                extents,
                moves,
                remap,
                ..
            } = &mut *passes;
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
            self.pool_first_leg(k, step, passes);
        }
    }

    /// The switching shares of heading k after their first leg (`passes.moved` 1..) pooled
    /// into the paths' layers, by pairs: heading k and its mirror pi - theta_k
    /// ([`Kinematics::mirror`]) move by the same y shift (the same f64), so their shares are
    /// added after their x passes and take one y pass into the pooled layer. The first of the
    /// two (the higher bin) waits in `passes.waiting` for the second; a heading that is its own
    /// mirror takes its own y pass.
    fn pool_first_leg(&self, k: usize, step: &Step<'_>, passes: &mut Passes) {
        let (window, n) = (step.window, step.window.cells());
        let mirror = self.kin.mirror(k);
        let Passes {
            moved,
            extents,
            moves,
            switched,
            waiting,
            free,
            remap,
            ..
        } = passes;
        for (j, pooled) in switched[..step.paths.len()].iter_mut().enumerate() {
            let (share, mut extent) = (&mut moved[1 + j], extents[1 + j]);
            if mirror < k {
                // Its mirror's x pass comes later: the share waits for it.
                let mut layer = free.pop().unwrap_or_else(|| vec![0.0; share.len()]);
                std::mem::swap(&mut layer, share);
                waiting.push(Waiting {
                    heading: mirror,
                    path: j,
                    layer,
                    extent,
                });
                continue;
            }
            if mirror > k {
                let at = waiting.iter().position(|w| w.heading == k && w.path == j);
                let mut first = waiting.swap_remove(at.expect("the mirror's share waits"));
                extent = add_moved((share, extent), (&mut first.layer, first.extent), window.nx);
                free.push(first.layer);
            }
            let (y, pooled) = (moves[1 + j].y, &mut pooled[..n]);
            remap.columns(share, window, extent, y, pooled, step.walls.y, Write::Add);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::remap::{Extent, Remap};

    /// The first legs of a step worked by hand: every heading's x pass on its own into zeroed
    /// layers, the kept share's y pass into layer k of `out`, and each path's switching share of
    /// a heading and of its mirror added cell by cell over the whole window and given one y pass
    /// (k's shift, over the union of the two x passes' extents: the AVX-512 y pass over a wider
    /// extent can round a few values otherwise) into that path's pooled layer, which it
    /// returns.
    fn first_legs_by_hand(
        model: &RoboFlagModel,
        step: &Step<'_>,
        src: &[f64],
        out: &mut [f64],
        portable: bool,
    ) -> Vec<Vec<f64>> {
        let (kin, window, walls) = (&model.kin, step.window, step.walls);
        let (n, p) = (window.cells(), step.paths.len());
        let mut remap = Remap::default();
        remap.portable = portable;
        let p_keep = (-model.switch_rate * step.tau).exp();
        let mut shares = Vec::new();
        let mut y_shifts = Vec::new();
        for k in 0..kin.bins {
            let mut moves = vec![kin.movement(k, kin.speed * step.tau, p_keep)];
            for path in step.paths {
                moves.push(kin.movement(k, kin.speed * path.legs[0], path.weight));
            }
            let (mut outs, mut extents) = (vec![vec![0.0; n]; 1 + p], vec![Extent::EMPTY; 1 + p]);
            let m = step.laid.cells();
            let layer = Source::within(&src[k * m..(k + 1) * m], step.laid, window);
            remap.rows(
                layer,
                None,
                window,
                walls.x,
                &moves,
                &mut outs,
                &mut extents,
            );
            let dst = &mut out[k * n..(k + 1) * n];
            remap.columns(
                &outs[0],
                window,
                extents[0],
                moves[0].y,
                dst,
                walls.y,
                Write::Set,
            );
            shares.push((outs.split_off(1), extents.split_off(1)));
            y_shifts.push(moves.iter().skip(1).map(|mv| mv.y).collect::<Vec<_>>());
        }
        let mut pooled = vec![vec![0.0; n]; p];
        // (From the last heading to the first, as the step pools them.)
        for k in (0..kin.bins).rev().filter(|&k| kin.mirror(k) >= k) {
            let m = kin.mirror(k);
            for (j, pooled) in pooled.iter_mut().enumerate() {
                let (mut sum, mut extent) = (shares[k].0[j].clone(), shares[k].1[j]);
                if m != k {
                    sum.iter_mut()
                        .zip(&shares[m].0[j])
                        .for_each(|(a, b)| *a += b);
                    extent = extent.union(shares[m].1[j]);
                }
                let y = y_shifts[k][j];
                remap.columns(&sum, window, extent, y, pooled, walls.y, Write::Add);
            }
        }
        pooled
    }

    /// A heading and its mirror pi - theta pooled by one y pass ([`RoboFlagModel`]'s
    /// `kept_and_first_legs`) give, to the bit, the first legs worked by hand
    /// ([`first_legs_by_hand`]), in the portable build and in the CPU's own (AVX-512 on a CPU
    /// with it): the pairs' sums over the union of their extents (one of them empty where a
    /// heading layer is), the headings that are their own mirrors (pi/2 and 3 pi/2), bin
    /// counts even, odd, and not multiples of four; seeded random beliefs inside the field and
    /// against its walls and corners, the mean and the refined timing (one path, three). The
    /// kept layers and the pooled ones hold the mass they started from to 1e-12.
    #[test]
    fn mirror_headings_pooled_by_one_y_pass_are_the_pairs_summed_by_hand() {
        let mut state = 1815u64;
        let mut random = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let params = MotionParams::default();
        for bins in [36, 18, 12, 8, 7] {
            let grid = Grid::new(30.0, 20.0, 0.0, 0.0, 1.0, bins).unwrap();
            let model = RoboFlagModel::new(&grid, &params, 0.5).unwrap();
            for timing in [SwitchTiming::Mean, SwitchTiming::Refined { nodes: 2 }] {
                let model = model.clone().with_timing(timing);
                for (x0, y0, nx, ny) in [(10, 7, 9, 6), (0, 0, 7, 5), (22, 14, 8, 6), (0, 9, 30, 4)]
                {
                    let small = Window { x0, y0, nx, ny };
                    // Heading 1 empty, so its pair adds nothing; row 2 of every layer empty.
                    let mass: Vec<f64> = (0..small.cells() * bins)
                        .map(|i| {
                            let (k, iy) = (i / small.cells(), i % small.cells() / nx);
                            let value = random();
                            if k == 1 || iy == 2 {
                                0.0
                            } else {
                                value
                            }
                        })
                        .collect();
                    let total: f64 = mass.iter().sum();
                    let mass = mass.iter().map(|m| m / total).collect();
                    let mut belief = Belief::from_mass(small, bins, mass, 0.0).unwrap();
                    let tau = 0.5;
                    let mut paths = Vec::new();
                    switch_paths(model.switch_rate, model.timing, tau, &mut paths);
                    let legs = paths.iter().map(|p| p.count).max().unwrap();
                    // The mass where the old window lays it, as a step reads it.
                    let window = model.kin.grown_window(&grid, &belief, tau, legs);
                    let laid = belief.grow_unlaid(window);
                    let step = Step {
                        window,
                        laid,
                        walls: model.kin.walls(window),
                        tau,
                        paths: &paths,
                    };
                    let (n, p) = (window.cells(), paths.len());
                    let src = belief.mass();
                    for portable in [true, false] {
                        let case =
                            format!("{bins} bins, {timing:?}, {small:?}, portable {portable}");
                        let mut work = Workspace::new();
                        work.fit(model.kin.field(), 1 + p, p);
                        work.passes.remap.portable = portable;
                        let mut out = vec![f64::NAN; src.len()];
                        let mut layers = Layers::Apart { src, dst: &mut out };
                        model.kept_and_first_legs(&mut layers, &step, &mut work.passes);
                        let mut expected = vec![f64::NAN; src.len()];
                        let pooled =
                            first_legs_by_hand(&model, &step, src, &mut expected, portable);
                        let bits = |v: &[f64]| v.iter().map(|m| m.to_bits()).collect::<Vec<_>>();
                        assert_eq!(bits(&out), bits(&expected), "{case}: kept");
                        for (j, by_hand) in pooled.iter().enumerate() {
                            let engine = &work.passes.switched[j][..n];
                            assert_eq!(bits(engine), bits(by_hand), "{case}: path {j}");
                        }
                        let moved: f64 =
                            out.iter().sum::<f64>() + pooled.iter().flatten().sum::<f64>();
                        assert!((moved - 1.0).abs() < 1e-12, "{case}: mass {moved}");
                    }
                }
            }
        }
    }
}

//! Prediction (eq. 2): the a-priori motion model and the Chapman-Kolmogorov step on the grid.
//!
//! Two models implement [`MotionModel`]:
//! - [`RoboFlagModel`], the paper's obstacles (section 5.1) as docs/MODEL.md reads them: keep the
//!   heading with probability exp(-lambda*tau), else switch at a time inside the step and take a
//!   new heading from h(theta | x, y), the direction to a target uniform over R;
//! - [`ConstantVelocityModel`], constant speed along a heading that random-walks.
//!
//! Both move mass with one conservative remap per leg of motion ([`ShiftScheme`]): the shift
//! of a heading layer by a displacement of n + c cells along x, then along y, sends every cell's
//! mass to the two cells its shifted image overlaps, split by integrating a sub-cell
//! reconstruction of the mass over each overlap. Every cell gives away exactly its own mass, so
//! the remap conserves mass to rounding; a piece that would leave the field is kept in the wall
//! cell it would cross, so no mass is lost at walls or corners. Moves are never cut into
//! sub-steps: every remap adds some numerical diffusion, so each leg is one remap.
//!
//! How close the result is to the true RoboFlag dynamics (10^6 particles with targets, total
//! variation of the (x, y) marginal after the detection of docs/MODEL.md, `tests/prediction_accuracy.rs`):
//!
//! | horizon (s)                                | 0.5   | 1.0   | 1.5   | 3     | 5     | 10    |
//! |--------------------------------------------|-------|-------|-------|-------|-------|-------|
//! | docs/MODEL.md's target                          | 0.17  | 0.15  | 0.13  | 0.07  | 0.07  | 0.07  |
//! | bilinear shift, E[s \| s < tau] (docs/MODEL.md)  | 0.167 | 0.142 | 0.118 | 0.063 | 0.052 | 0.050 |
//! | limited linear shift, E[s \| s < tau]       | 0.166 | 0.114 | 0.087 | 0.046 | 0.040 | 0.039 |
//! | PPM shift, E[s \| s < tau] (default)        | 0.116 | 0.082 | 0.068 | 0.042 | 0.040 | 0.038 |
//! | PPM shift, [`SwitchTiming::Refined`] (2)   | 0.105 | 0.072 | 0.059 | 0.021 | 0.017 | 0.019 |
//!
//! The particles' own sampling noise is 0.002 to 0.012 on that scale; the exact target-free
//! Markov process (headings from h at Poisson times, no stopping) is 0.004 to 0.028 from them,
//! so what remains at short horizons is the grid (1 m cells for a 0.5 m detection), and at
//! long ones the single switch per step of [`SwitchTiming::Mean`].
//!
//! The belief is windowed (see [`crate::belief`]): a step first grows the window by the step's
//! reach, one cell for the fractional split, and the blur radius, clipped to the field; then it
//! works on the window only, double-buffered, allocating nothing once the window stops growing.
//!
//! How a step is computed. With [`SwitchTiming::Mean`] every cell is remapped three times: the
//! kept share along its heading, the switching share's first leg (one x pass over a heading
//! layer serves both), and after pooling and the redraw from h(theta | x, y) (multiplied in as
//! the layer is read, never stored) the last leg. Each remap is an x pass and a y pass, each
//! two loops per line: the right pieces, which for PPM are a 5-tap filter on the cells (weights
//! prepared once per shift, see `Pieces`) clipped to [0, m], with their sum; then the placement,
//! where the first-moment fix-up folds into three coefficients per line (per column in the y
//! pass) and every cell is written once. Rows and columns without mass are skipped (a fresh
//! detection fills few of its window's rows); the x pass computes every row of a layer over the
//! same columns (the union of the rows' spans, rounded up to whole vectors; the extra cells are
//! zero and add exactly nothing), so that its loops have no ends or remainders to mind and the
//! y pass, which reads only those columns, gets widths of whole vectors too. The y pass loops run across columns, so they are
//! vectorised whatever the shift; both passes are also compiled for AVX2 and chosen at run time
//! (Rust never fuses a multiply and an add, so both builds give the same bits). The answer is
//! the one of the straightforward implementation this replaced to rounding: within 4.5e-16 on
//! beliefs of peak 0.7 over twelve steps of every model and scheme
//! (`tests/motion_speed.rs`, `prediction_answers`).
//!
//! Models are `Sync` and [`MotionModel::predict`] takes `&self`: its work buffers are per thread,
//! so different beliefs can be predicted on different threads at once.

use std::cell::RefCell;
use std::f64::consts::{PI, TAU};

use crate::belief::Belief;
use crate::error::ConfigError;
use crate::grid::{Cell, Grid, Window};

/// A-priori statistics of obstacle motion, applied to one belief at a time.
pub trait MotionModel: Send + Sync {
    /// Advances `belief` by `tau` seconds (0 < tau <= dt), conserving its mass; grows its window
    /// as the mass spreads and sets `belief.time += tau`.
    fn predict(&self, grid: &Grid, belief: &mut Belief, tau: f64);

    /// The farthest (m) any mass can travel in `tau` seconds (for support windows and tests),
    /// not counting the Gaussian tails of an optional position blur.
    fn reach(&self, tau: f64) -> f64;
}

/// Which model `motion.model` names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MotionKind {
    /// The paper's RoboFlag dynamics (section 5.1): head for a uniform target, retarget at Poisson times.
    RoboFlag,
    /// Constant speed along a heading that random-walks.
    ConstantVelocity,
}

/// The `motion.*` parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionParams {
    /// The model (`motion.model`, default RoboFlag).
    pub model: MotionKind,
    /// Obstacle speed v_m (m/s, default 5).
    pub speed: f64,
    /// Retargeting rate lambda of the Poisson process (1/s, default 1.6).
    pub switch_rate: f64,
    /// Extra position diffusion: standard deviation after one second (m/sqrt(s), default 0).
    pub position_noise: f64,
    /// Extra heading diffusion: standard deviation after one second (rad/sqrt(s), default 0).
    /// For the constant-velocity model this is its random walk.
    pub heading_noise: f64,
}

impl Default for MotionParams {
    fn default() -> Self {
        Self {
            model: MotionKind::RoboFlag,
            speed: 5.0,
            switch_rate: 1.6,
            position_noise: 0.0,
            heading_noise: 0.0,
        }
    }
}

impl MotionParams {
    /// Checks every number: finite and not negative (a speed or rate of zero is allowed: the
    /// obstacles then stand still, or never retarget).
    pub fn validate(&self) -> Result<(), ConfigError> {
        for (name, value) in [
            ("motion.speed", self.speed),
            ("motion.switch_rate", self.switch_rate),
            ("motion.position_noise", self.position_noise),
            ("motion.heading_noise", self.heading_noise),
        ] {
            ConfigError::require_in(name, value, 0.0, f64::INFINITY)?;
        }
        Ok(())
    }
}

/// Builds the model `params` names for `grid`, stepping at most `dt` seconds at a time.
pub fn build(
    grid: &Grid,
    params: &MotionParams,
    dt: f64,
) -> Result<Box<dyn MotionModel>, ConfigError> {
    Ok(match params.model {
        MotionKind::RoboFlag => Box::new(RoboFlagModel::new(grid, params, dt)?),
        MotionKind::ConstantVelocity => Box::new(ConstantVelocityModel::new(grid, params, dt)?),
    })
}

/// How a layer's mass is split between the two cells a fractional shift overlaps.
///
/// A shift by n + c cells (0 <= c < 1) sends the left part (length 1 - c) of every cell to the
/// cell n further on and its right part (length c) to the one after. The schemes differ in how
/// the mass is assumed to lie inside a cell; each clips the right part's mass to [0, m] so no
/// piece is negative, each cell gives away exactly its mass, and each line's pieces are fixed up
/// to sum to c times its mass, so that the first moment moves by exactly the shift (the mean of
/// a constant-velocity belief moves speed*tau, however sharp the belief).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShiftScheme {
    /// Mass uniform inside each cell: the pieces are (1 - c) m and c m. Per axis this is the
    /// straightforward bilinear split; it adds a numerical variance of c (1 - c) cell^2 per
    /// shift, which at the paper's 2.5 cells a step doubles a fresh detection's variance.
    Bilinear,
    /// Piecewise-linear mass with the monotonised-central limiter (van Leer): sharp on slopes,
    /// flat at a peak.
    LinearLimited,
    /// Piecewise-parabolic mass (PPM, Colella and Woodward 1984) with fourth-order edge values
    /// and no monotonicity limiter, only the [0, m] clip: the sharpest of the three on smooth
    /// mass, including at its peak, where the limited schemes flatten.
    Parabolic,
}

/// How the switch times inside a step are modelled (the grid does not carry them).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SwitchTiming {
    /// docs/MODEL.md's rule: all switching mass, p_s = 1 - exp(-lambda*tau), switches once, at
    /// s = E[s | s < tau] ([`mean_switch_time`]).
    Mean,
    /// Closer to the Poisson process: the mass that jumps exactly once,
    /// lambda*tau*exp(-lambda*tau), switches at `nodes` equally spaced times (given one jump, its
    /// time is uniform over the step); the mass that jumps twice or more switches twice, at the
    /// mean first and last jump times given two or more ([`mean_first_of_several`]), with a
    /// leg on a heading from h between them.
    Refined {
        /// Switch times for the once-switching mass (at least 1).
        nodes: usize,
    },
}

/// One way through a step for part of the mass: move `legs[0]` seconds on the old heading, then
/// for each further leg take a new heading from h(theta | x, y) where it is and move that long.
#[derive(Debug, Clone, Copy, PartialEq)]
struct SwitchPath {
    weight: f64,
    legs: [f64; 3],
    count: usize,
}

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
/// ([`heading_distribution`]); near a wall it has almost no mass pointing into the wall.
#[derive(Debug, Clone)]
pub struct RoboFlagModel {
    kin: Kinematics,
    switch_rate: f64,
    timing: SwitchTiming,
    /// h(k | cell) over the whole field, `[k][iy][ix]`.
    heading_table: Vec<f64>,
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
            heading_table: heading_table(grid),
        })
    }

    /// The same model with another shift scheme (default [`ShiftScheme::Parabolic`]).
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
        self.heading_table[(k * self.kin.ny + cell.iy) * self.kin.nx + cell.ix]
    }

    /// The switching mass's paths through a step of `tau`, into `paths`; their weights sum to
    /// p_s.
    fn switch_paths(&self, tau: f64, paths: &mut Vec<SwitchPath>) {
        paths.clear();
        let x = self.switch_rate * tau;
        if x <= 0.0 {
            return;
        }
        match self.timing {
            SwitchTiming::Mean => {
                let s = mean_switch_time(self.switch_rate, tau);
                paths.push(SwitchPath {
                    weight: switch_probability(self.switch_rate, tau),
                    legs: [s, tau - s, 0.0],
                    count: 2,
                });
            }
            SwitchTiming::Refined { nodes } => {
                // P(N = 1) = x e^-x; P(N >= 2) = 1 - e^-x (1 + x), the latter from the series
                // x^2/2 - x^3/3 + x^4/8 - x^5/30 when x is small (the closed form cancels).
                let once = x * (-x).exp();
                let more = if x < 1e-3 {
                    x * x * (0.5 - x / 3.0 + x * x / 8.0)
                } else {
                    -(-x).exp_m1() - once
                };
                for j in 0..nodes {
                    let s = tau * (j as f64 + 0.5) / nodes as f64;
                    paths.push(SwitchPath {
                        weight: once / nodes as f64,
                        legs: [s, tau - s, 0.0],
                        count: 2,
                    });
                }
                // By time reversal the last jump is as far from the end as the first from
                // the start.
                let first = mean_first_of_several(self.switch_rate, tau);
                paths.push(SwitchPath {
                    weight: more,
                    legs: [first, tau - 2.0 * first, first],
                    count: 3,
                });
            }
        }
    }

    fn step(&self, grid: &Grid, belief: &mut Belief, tau: f64) {
        let kin = &self.kin;
        WORK.with(|work| {
            let work = &mut *work.borrow_mut();
            let mut paths = std::mem::take(&mut work.paths);
            self.switch_paths(tau, &mut paths);
            let legs = paths.iter().map(|p| p.count).max().unwrap_or(1);
            let window = kin.grow_window(grid, belief, tau, legs);
            work.fit(window, 1 + paths.len(), paths.len());
            let n = window.cells();
            let bins = kin.bins;
            let walls = kin.walls(window);
            let Work {
                moved,
                extents,
                moves,
                switched,
                spare,
                remap,
                ..
            } = work;
            let (mut cur, mut next) = belief.mass_and_scratch();
            let p_keep = (-self.switch_rate * tau).exp();
            let switched = &mut switched[..paths.len()];
            switched.iter_mut().for_each(|s| s[..n].fill(0.0));
            // One x pass over each layer serves every move that starts from it: the share
            // 1 - p_s that keeps heading k moves speed*tau along it into layer k of the result;
            // each path's share moves its first leg along it, and where it arrives the headings
            // are pooled (the switch forgets the old one).
            for k in 0..bins {
                moves.clear();
                moves.push(kin.movement(k, kin.speed * tau, p_keep));
                moves.extend(
                    paths
                        .iter()
                        .map(|path| kin.movement(k, kin.speed * path.legs[0], path.weight)),
                );
                let src = &cur[k * n..(k + 1) * n];
                remap.rows(src, None, window, walls.0, moves, moved, extents);
                let dst = &mut next[k * n..(k + 1) * n];
                let (keep, y) = (&moved[0], moves[0].y);
                remap.columns(keep, window, extents[0], y, dst, walls.1, Write::Set);
                for (j, pooled) in switched.iter_mut().enumerate() {
                    let (moved, extent, y) = (&moved[1 + j], extents[1 + j], moves[1 + j].y);
                    let pooled = &mut pooled[..n];
                    remap.columns(moved, window, extent, y, pooled, walls.1, Write::Add);
                }
            }
            // Every later leg: a new heading from h(theta | x, y) of the cell reached, and that
            // leg's move along it; pooled again between two switches (three-leg paths), into
            // layer k of the result after the last.
            for (path, pooled) in paths.iter().zip(switched.iter_mut()) {
                for (i, &leg) in path.legs[..path.count].iter().enumerate().skip(1) {
                    let last = i + 1 == path.count;
                    if !last {
                        spare[..n].fill(0.0);
                    }
                    for k in 0..bins {
                        let mv = kin.movement(k, kin.speed * leg, 1.0);
                        let weights = Some((self.heading_layer(k), kin.nx));
                        let one = std::slice::from_ref(&mv);
                        remap.rows(&pooled[..n], weights, window, walls.0, one, moved, extents);
                        let dst = if last {
                            &mut next[k * n..(k + 1) * n]
                        } else {
                            &mut spare[..n]
                        };
                        let (moved, add) = (&moved[0], Write::Add);
                        remap.columns(moved, window, extents[0], mv.y, dst, walls.1, add);
                    }
                    if !last {
                        std::mem::swap(pooled, spare);
                    }
                }
            }
            std::mem::swap(&mut cur, &mut next);
            let mut in_scratch = true;
            if kin.heading_kernel(tau, &mut work.heading_kernel) {
                heading_blur(cur, next, bins, &work.heading_kernel);
                in_scratch = !in_scratch;
                std::mem::swap(&mut cur, &mut next);
            }
            kin.position_blur(cur, window, tau, work);
            if in_scratch {
                belief.swap_scratch();
            }
            work.paths = paths;
        });
    }

    /// h(k | cell) over the whole field, `[iy][ix]`.
    fn heading_layer(&self, k: usize) -> &[f64] {
        let cells = self.kin.nx * self.kin.ny;
        &self.heading_table[k * cells..(k + 1) * cells]
    }
}

impl MotionModel for RoboFlagModel {
    fn predict(&self, grid: &Grid, belief: &mut Belief, tau: f64) {
        self.kin
            .in_steps(grid, belief, tau, |b, t| self.step(grid, b, t));
    }

    fn reach(&self, tau: f64) -> f64 {
        self.kin.speed * tau.max(0.0)
    }
}

/// Constant speed along a heading that random-walks: heading noise sigma_h rad/sqrt(s) as a
/// wrapped-normal blur across heading bins, half before and half after the move (so the
/// position spread it causes is neither a step early nor a step late), then the optional
/// position blur.
#[derive(Debug, Clone)]
pub struct ConstantVelocityModel {
    kin: Kinematics,
}

impl ConstantVelocityModel {
    /// The model for `grid` with `params` (whose `model` and `switch_rate` are not consulted),
    /// stepping at most `dt` seconds.
    pub fn new(grid: &Grid, params: &MotionParams, dt: f64) -> Result<Self, ConfigError> {
        Ok(Self {
            kin: Kinematics::new(grid, params, dt)?,
        })
    }

    /// The same model with another shift scheme (default [`ShiftScheme::Parabolic`]).
    pub fn with_shift(mut self, scheme: ShiftScheme) -> Self {
        self.kin.scheme = scheme;
        self
    }

    fn step(&self, grid: &Grid, belief: &mut Belief, tau: f64) {
        let kin = &self.kin;
        let window = kin.grow_window(grid, belief, tau, 1);
        let n = window.cells();
        let bins = kin.bins;
        let walls = kin.walls(window);
        WORK.with(|work| {
            let work = &mut *work.borrow_mut();
            work.fit(window, 1, 0);
            let (mut cur, mut next) = belief.mass_and_scratch();
            let mut in_scratch = false;
            let blur = kin.heading_kernel(0.5 * tau, &mut work.heading_kernel);
            if blur {
                heading_blur(cur, next, bins, &work.heading_kernel);
                in_scratch = !in_scratch;
                std::mem::swap(&mut cur, &mut next);
            }
            let Work {
                moved,
                extents,
                remap,
                ..
            } = work;
            for k in 0..bins {
                let mv = kin.movement(k, kin.speed * tau, 1.0);
                let src = &cur[k * n..(k + 1) * n];
                let one = std::slice::from_ref(&mv);
                remap.rows(src, None, window, walls.0, one, moved, extents);
                let dst = &mut next[k * n..(k + 1) * n];
                let (moved, set) = (&moved[0], Write::Set);
                remap.columns(moved, window, extents[0], mv.y, dst, walls.1, set);
            }
            in_scratch = !in_scratch;
            std::mem::swap(&mut cur, &mut next);
            if blur {
                heading_blur(cur, next, bins, &work.heading_kernel);
                in_scratch = !in_scratch;
                std::mem::swap(&mut cur, &mut next);
            }
            kin.position_blur(cur, window, tau, work);
            if in_scratch {
                belief.swap_scratch();
            }
        });
    }
}

impl MotionModel for ConstantVelocityModel {
    fn predict(&self, grid: &Grid, belief: &mut Belief, tau: f64) {
        self.kin
            .in_steps(grid, belief, tau, |b, t| self.step(grid, b, t));
    }

    fn reach(&self, tau: f64) -> f64 {
        self.kin.speed * tau.max(0.0)
    }
}

/// Probability that a Poisson process of `rate` (1/s) jumps within `tau` seconds:
/// p_s = 1 - exp(-rate * tau).
pub fn switch_probability(rate: f64, tau: f64) -> f64 {
    -(-rate * tau).exp_m1()
}

/// E[s | s < tau] (s): the mean time of the first jump of a Poisson process of `rate` (1/s),
/// given that it falls inside a step of `tau` seconds.
///
/// With s ~ Exp(rate) truncated to [0, tau):
/// E[s | s < tau] = int_0^tau s rate e^(-rate s) ds / (1 - e^(-rate tau))
///                = 1/rate - tau e^(-rate tau) / (1 - e^(-rate tau)),
/// which tends to tau/2 (uniform) as rate*tau -> 0; below 1e-4 the series
/// tau/2 - rate tau^2/12 is used instead of the cancelling closed form.
pub fn mean_switch_time(rate: f64, tau: f64) -> f64 {
    let x = rate * tau;
    if x < 1e-4 {
        tau * (0.5 - x / 12.0)
    } else {
        1.0 / rate - tau * (-x).exp() / -(-x).exp_m1()
    }
}

/// E[s_1 | N >= 2] (s): the mean first jump time of a Poisson process of `rate` (1/s) inside a
/// step of `tau` seconds, given at least two jumps in it.
///
/// Given N = n jumps they are n uniform points, so E[s_1 | N = n] = tau / (n + 1). With
/// x = rate*tau and P(N = n) = e^-x x^n / n!, sum_n P(n) / (n + 1) = (1 - e^-x) / x, hence
/// E[s_1 | N >= 2] = tau ((1 - e^-x)/x - e^-x (1 + x/2)) / (1 - e^-x (1 + x)),
/// which tends to tau/3 (the smaller of two uniform points) as x -> 0; below x = 1e-3 the
/// series tau (1/3 - x/36) replaces the cancelling closed form.
pub fn mean_first_of_several(rate: f64, tau: f64) -> f64 {
    let x = rate * tau;
    if x < 1e-3 {
        return tau * (1.0 / 3.0 - x / 36.0);
    }
    let e = (-x).exp();
    let num = -(-x).exp_m1() / x - e * (1.0 + 0.5 * x);
    let den = -(-x).exp_m1() - x * e;
    tau * num / den
}

/// h(theta | x, y) of [`RoboFlagModel`] for cell (ix, iy): entry k is the probability that the
/// direction from a point of the cell to a point uniform over R falls in heading bin k, averaged
/// over the cell. Exact per point (the area of R inside the bin's wedge, over |R|), averaged
/// over a g x g midpoint grid of the cell (g = 8 within three cells of a wall, where h changes
/// fastest, else 2).
pub fn heading_distribution(grid: &Grid, ix: usize, iy: usize) -> Vec<f64> {
    let edges = BinEdges::new(grid);
    let mut out = vec![0.0; grid.heading_bins];
    let g = subdivisions(grid, ix, iy);
    cell_heading_distribution(grid, &edges, ix, iy, g, &mut out);
    out
}

/// Points per side averaged over in cell (ix, iy): 8 within three cells of a wall, where h
/// changes fastest, else 2 (the unit tests bound the error of either against 32).
fn subdivisions(grid: &Grid, ix: usize, iy: usize) -> usize {
    let from_wall = ix.min(iy).min(grid.nx - 1 - ix).min(grid.ny - 1 - iy);
    if from_wall < 3 {
        8
    } else {
        2
    }
}

/// The upper edge of every heading bin, (k + 1/2) d_theta, with its tangent and cotangent.
#[derive(Debug, Clone)]
struct BinEdges {
    angle: Vec<f64>,
    tan: Vec<f64>,
    cot: Vec<f64>,
}

impl BinEdges {
    fn new(grid: &Grid) -> Self {
        let angle: Vec<f64> = (0..grid.heading_bins)
            .map(|k| (k as f64 + 0.5) * grid.d_theta())
            .collect();
        let tan = angle.iter().map(|a| a.tan()).collect();
        let cot = angle.iter().map(|a| 1.0 / a.tan()).collect();
        Self { angle, tan, cot }
    }
}

/// The g x g midpoint average over cell (ix, iy) of the exact per-point bin probabilities.
fn cell_heading_distribution(
    grid: &Grid,
    edges: &BinEdges,
    ix: usize,
    iy: usize,
    g: usize,
    out: &mut [f64],
) {
    let (length, width) = (grid.length(), grid.width());
    let res = grid.resolution;
    let bins = grid.heading_bins;
    let mut swept = vec![0.0; bins];
    out.iter_mut().for_each(|o| *o = 0.0);
    for sy in 0..g {
        for sx in 0..g {
            let px = (ix as f64 + (sx as f64 + 0.5) / g as f64) * res;
            let py = (iy as f64 + (sy as f64 + 0.5) / g as f64) * res;
            swept_areas(px, py, length, width, edges, &mut swept);
            // Bin k covers [(k - 1/2) d_theta, (k + 1/2) d_theta): bin 0 wraps through angle
            // 0, so its lower edge is the last upper edge one turn back.
            let mut lower = swept[bins - 1] - length * width;
            for (o, &upper) in out.iter_mut().zip(&swept) {
                *o += upper - lower;
                lower = upper;
            }
        }
    }
    let total: f64 = out.iter().sum();
    out.iter_mut().for_each(|o| *o /= total);
}

/// The area of the field [0, length] x [0, width] swept by a ray from the inside point
/// (px, py) turning counter-clockwise from angle 0 to each bin edge, into `out`.
///
/// With r, t, l, b the distances to the right, top, left and bottom walls, the ray meets the
/// right wall up to the corner angle a1 = atan2(t, r), the top one up to a2 = pi - atan2(t, l),
/// the left one up to a3 = pi + atan2(b, l), the bottom one up to a4 = 2 pi - atan2(b, r), and
/// the right one again. Between angles a and phi in front of a wall at distance d with normal
/// angle n it sweeps the triangle int_a^phi d^2 / (2 cos^2(u - n)) du
/// = d^2/2 (tan(phi - n) - tan(a - n)); the corner angles' tangents are ratios of the
/// distances, so only the edges' own tan and cot are needed:
///   [0, a1):  r^2/2 tan(phi)                      (r t / 2 at a1)
///   [a1, a2): r t/2 + t (r - t cot(phi)) / 2      (+ t (r + l) / 2 at a2)
///   [a2, a3): ... + l (l tan(phi) + t) / 2        (+ l (t + b) / 2 at a3)
///   [a3, a4): ... + b (l - b cot(phi)) / 2        (+ b (l + r) / 2 at a4)
///   [a4, 2pi): ... + r (r tan(phi) + b) / 2       (+ r b / 2: (r + l)(t + b) in all).
fn swept_areas(px: f64, py: f64, length: f64, width: f64, edges: &BinEdges, out: &mut [f64]) {
    let (r, t, l, b) = (length - px, width - py, px, py);
    let corner = [
        t.atan2(r),
        PI - t.atan2(l),
        PI + b.atan2(l),
        TAU - b.atan2(r),
    ];
    let c1 = 0.5 * r * t;
    let c2 = c1 + 0.5 * t * (r + l);
    let c3 = c2 + 0.5 * l * (t + b);
    let c4 = c3 + 0.5 * b * (l + r);
    let mut piece = 0;
    for (j, o) in out.iter_mut().enumerate() {
        let phi = edges.angle[j];
        while piece < 4 && phi >= corner[piece] {
            piece += 1;
        }
        let (tan, cot) = (edges.tan[j], edges.cot[j]);
        *o = match piece {
            0 => 0.5 * r * r * tan,
            1 => c1 + 0.5 * t * (r - t * cot),
            2 => c2 + 0.5 * l * (l * tan + t),
            3 => c3 + 0.5 * b * (l - b * cot),
            _ => c4 + 0.5 * r * (r * tan + b),
        };
    }
}

/// h(k | cell) for every cell, `[k][iy][ix]` over the whole field. The field is symmetric
/// about its two midlines: mirroring y maps bin k to bin -k, mirroring x (with an even bin count,
/// so that pi is a bin centre) maps it to bin K/2 - k; only one quarter is computed.
fn heading_table(grid: &Grid) -> Vec<f64> {
    let (nx, ny, bins) = (grid.nx, grid.ny, grid.heading_bins);
    let edges = BinEdges::new(grid);
    let mut table = vec![0.0; grid.cells()];
    let mut h = vec![0.0; bins];
    let mirror_x = bins % 2 == 0;
    let x_end = if mirror_x { nx.div_ceil(2) } else { nx };
    for iy in 0..ny.div_ceil(2) {
        for ix in 0..x_end {
            let g = subdivisions(grid, ix, iy);
            cell_heading_distribution(grid, &edges, ix, iy, g, &mut h);
            let mut put = |jx: usize, jy: usize, map: &dyn Fn(usize) -> usize| {
                for (k, p) in h.iter().enumerate() {
                    table[(map(k) * ny + jy) * nx + jx] = *p;
                }
            };
            let (mx, my) = (nx - 1 - ix, ny - 1 - iy);
            put(ix, iy, &|k| k);
            put(ix, my, &|k| (bins - k) % bins);
            if mirror_x {
                put(mx, iy, &|k| (bins / 2 + bins - k) % bins);
                put(mx, my, &|k| (bins / 2 + k) % bins);
            }
        }
    }
    table
}

/// What both models share: the grid's shape, the speed, the shift scheme and the noise.
#[derive(Debug, Clone)]
struct Kinematics {
    nx: usize,
    ny: usize,
    bins: usize,
    resolution: f64,
    d_theta: f64,
    dt: f64,
    speed: f64,
    position_noise: f64,
    heading_noise: f64,
    scheme: ShiftScheme,
    /// (cos, sin) of each bin's centre heading.
    directions: Vec<(f64, f64)>,
}

impl Kinematics {
    fn new(grid: &Grid, params: &MotionParams, dt: f64) -> Result<Self, ConfigError> {
        params.validate()?;
        if !dt.is_finite() {
            return Err(ConfigError::NotFinite {
                name: "dt",
                value: dt,
            });
        }
        if dt <= 0.0 {
            return Err(ConfigError::NotPositive {
                name: "dt",
                value: dt,
            });
        }
        Ok(Self {
            nx: grid.nx,
            ny: grid.ny,
            bins: grid.heading_bins,
            resolution: grid.resolution,
            d_theta: grid.d_theta(),
            dt,
            speed: params.speed,
            position_noise: params.position_noise,
            heading_noise: params.heading_noise,
            scheme: ShiftScheme::Parabolic,
            directions: (0..grid.heading_bins)
                .map(|k| {
                    let (s, c) = grid.bin_heading(k).sin_cos();
                    (c, s)
                })
                .collect(),
        })
    }

    /// Runs `step` over `tau` seconds in equal steps of at most dt; tau <= 0 does nothing.
    fn in_steps(
        &self,
        grid: &Grid,
        belief: &mut Belief,
        tau: f64,
        mut step: impl FnMut(&mut Belief, f64),
    ) {
        assert!(
            grid.nx == self.nx
                && grid.ny == self.ny
                && grid.heading_bins == self.bins
                && grid.resolution == self.resolution,
            "motion model built for another grid"
        );
        assert_eq!(belief.heading_bins(), self.bins, "belief of another grid");
        if tau.is_nan() || tau <= 0.0 || tau.is_infinite() {
            debug_assert!(tau == 0.0, "predict by tau = {tau}");
            return;
        }
        let steps = (tau / self.dt * (1.0 - 1e-12)).ceil().max(1.0) as usize;
        let sub = tau / steps as f64;
        let start = belief.time;
        for _ in 0..steps {
            step(belief, sub);
        }
        belief.time = start + tau;
    }

    /// Kernel radius (cells) of the position blur for a step of `tau`, 0 without one.
    fn blur_radius(&self, tau: f64) -> usize {
        let sigma = self.position_noise * tau.sqrt() / self.resolution;
        if sigma < 1e-6 {
            0
        } else {
            (4.0 * sigma).ceil() as usize
        }
    }

    /// Grows the belief's window by the step's margin ([`Kinematics::margin`]), clipped to the
    /// field; returns it.
    fn grow_window(&self, grid: &Grid, belief: &mut Belief, tau: f64, legs: usize) -> Window {
        let window = belief.window().grown(self.margin(tau, legs), grid);
        belief.grow_to(window);
        window
    }

    /// Cells a window grows by per step of `tau` whose paths have at most `legs` legs: the
    /// reach speed*tau rounded up, plus one cell for the fractional split (each leg after the
    /// first can overshoot its share of the reach by up to one more), plus the blur radius.
    fn margin(&self, tau: f64, legs: usize) -> usize {
        (self.speed * tau / self.resolution - 1e-9).ceil().max(0.0) as usize
            + legs.saturating_sub(1).max(1)
            + self.blur_radius(tau)
    }

    /// The move of `distance` metres along bin k's heading, scaling mass by `scale`.
    fn movement(&self, k: usize, distance: f64, scale: f64) -> Move {
        Move::new(self.scheme, self.displacement(k, distance), scale)
    }

    /// Displacement (cells, x and y) of a move of `distance` metres along bin k's heading.
    fn displacement(&self, k: usize, distance: f64) -> (f64, f64) {
        let (c, s) = self.directions[k];
        let scale = distance / self.resolution;
        (c * scale, s * scale)
    }

    /// Which ends of the window's rows (x) and columns (y) are field walls; elsewhere the
    /// window's margin keeps every piece inside.
    fn walls(&self, window: Window) -> ((bool, bool), (bool, bool)) {
        (
            (window.x0 == 0, window.x1() == self.nx),
            (window.y0 == 0, window.y1() == self.ny),
        )
    }

    /// Builds the heading blur's kernel for `tau` seconds; false if there is none.
    fn heading_kernel(&self, tau: f64, kernel: &mut Vec<f64>) -> bool {
        let sigma = self.heading_noise * tau.sqrt() / self.d_theta;
        if sigma < 1e-6 {
            return false;
        }
        // Wrapped normal: each offset's bin-integrated weight folded modulo the bin count.
        kernel.clear();
        kernel.resize(self.bins, 0.0);
        let r = (6.0 * sigma).ceil() as isize;
        for j in -r..=r {
            let w = normal_interval(j as f64 - 0.5, j as f64 + 0.5, sigma);
            kernel[j.rem_euclid(self.bins as isize) as usize] += w;
        }
        let total: f64 = kernel.iter().sum();
        kernel.iter_mut().for_each(|w| *w /= total);
        true
    }

    /// The position blur of `tau` seconds, in place, each layer separably; pieces that would
    /// leave the field stay in the wall cell.
    fn position_blur(&self, mass: &mut [f64], window: Window, tau: f64, work: &mut Work) {
        let r = self.blur_radius(tau);
        if r == 0 {
            return;
        }
        let sigma = self.position_noise * tau.sqrt() / self.resolution;
        let kernel = &mut work.position_kernel;
        kernel.clear();
        kernel.extend(
            (-(r as isize)..=r as isize)
                .map(|j| normal_interval(j as f64 - 0.5, j as f64 + 0.5, sigma)),
        );
        let total: f64 = kernel.iter().sum();
        kernel.iter_mut().for_each(|w| *w /= total);
        let (nx, ny) = (window.nx, window.ny);
        let layer = &mut work.layer[..window.cells()];
        for m in mass.chunks_exact_mut(window.cells()) {
            layer.fill(0.0);
            for (src, dst) in m.chunks_exact(nx).zip(layer.chunks_exact_mut(nx)) {
                for (j, &w) in kernel.iter().enumerate() {
                    add_shifted(dst, src, j as isize - r as isize, w);
                }
            }
            m.fill(0.0);
            for iy in 0..ny {
                let src = &layer[iy * nx..(iy + 1) * nx];
                for (j, &w) in kernel.iter().enumerate() {
                    let t = (iy as isize + j as isize - r as isize).clamp(0, ny as isize - 1);
                    let dst = &mut m[t as usize * nx..(t as usize + 1) * nx];
                    dst.iter_mut().zip(src).for_each(|(d, s)| *d += w * s);
                }
            }
        }
    }
}

/// dst_k = sum_j kernel[j] src_{(k - j) mod K}, layer by layer (circular in heading).
fn heading_blur(src: &[f64], dst: &mut [f64], bins: usize, kernel: &[f64]) {
    let n = src.len() / bins;
    dst.fill(0.0);
    for k in 0..bins {
        let out = &mut dst[k * n..(k + 1) * n];
        for (j, w) in kernel.iter().enumerate() {
            if *w < 1e-300 {
                continue;
            }
            let from = (k + bins - j) % bins;
            let layer = &src[from * n..(from + 1) * n];
            for (o, m) in out.iter_mut().zip(layer) {
                *o += w * m;
            }
        }
    }
}

/// Splits a displacement of `d` cells into n + c with n whole and 0 <= c < 1, snapping c within
/// 1e-9 of a whole cell (cos(pi/2) is 6e-17, not 0).
fn split_shift(d: f64) -> (isize, f64) {
    let n = d.floor();
    let c = d - n;
    if c < 1e-9 {
        (n as isize, 0.0)
    } else if c > 1.0 - 1e-9 {
        (n as isize + 1, 0.0)
    } else {
        (n as isize, c)
    }
}

/// How the right pieces of a fractional shift c are computed, prepared once per shift so that
/// the loops over cells do no division.
///
/// For the parabolic and bilinear schemes the unclipped right piece of cell i is linear in the
/// five nearest cells. PPM's edge values,
///   a_{i-1/2} = 7/12 (m_{i-1} + m_i) - 1/12 (m_{i-2} + m_{i+1}),
/// interpolate the cumulative mass by a cubic through the four nearest cell edges; the parabola
/// p(xi) = aL + xi (da + a6 (1 - xi)) with mean m, da = aR - aL, a6 = 6 m - 3 (aL + aR), has
/// over [1 - c, 1] the integral c (aR - c/2 (da - (1 - 2c/3) a6)). Collecting terms, the piece
/// is P aR + Q aL + S m with k1 = c/2, k2 = 1 - 2c/3, P = c - c k1 - 3 c k1 k2,
/// Q = c k1 - 3 c k1 k2 and S = 6 c k1 k2, that is the taps
///   (-Q, 7Q - P, 7P + 7Q + 12 S, 7P - Q, -P) / 12
/// on m_{i-2} ..= m_{i+2} (they sum to c, so a constant line gives c m). Bilinear is the single
/// tap c on m_i. Each piece is then clipped to [0, max(m, 0)]. The limited linear scheme is not
/// linear (its slope limiter), so it keeps its own formula.
#[derive(Debug, Clone, Copy)]
enum Pieces {
    /// c m_i (bilinear).
    Uniform(f64),
    /// Taps on cells i - 2 ..= i + 2 (parabolic).
    Taps([f64; 5]),
    /// Monotonised-central limited linear, with c and k = c (1 - c) / 2.
    Limited { c: f64, k: f64 },
}

impl Pieces {
    fn new(scheme: ShiftScheme, c: f64) -> Self {
        match scheme {
            ShiftScheme::Bilinear => Pieces::Uniform(c),
            ShiftScheme::LinearLimited => Pieces::Limited {
                c,
                k: 0.5 * c * (1.0 - c),
            },
            ShiftScheme::Parabolic => {
                let (k1, k2) = (0.5 * c, 1.0 - 2.0 * c / 3.0);
                let p = c - c * k1 - 3.0 * c * k1 * k2;
                let q = c * k1 - 3.0 * c * k1 * k2;
                let s = 6.0 * c * k1 * k2;
                let t = 1.0 / 12.0;
                Pieces::Taps([
                    -q * t,
                    (7.0 * q - p) * t,
                    (7.0 * (p + q)) * t + s,
                    (7.0 * p - q) * t,
                    -p * t,
                ])
            }
        }
    }
}

/// The parabolic or bilinear right piece of a cell of mass `m` from its taps (see [`Pieces`]),
/// clipped to [0, max(m, 0)].
#[inline(always)]
fn tapped_piece(w: &[f64; 5], minus2: f64, minus1: f64, m: f64, plus1: f64, plus2: f64) -> f64 {
    let p = ((w[0] * minus2 + w[1] * minus1) + w[2] * m) + (w[3] * plus1 + w[4] * plus2);
    // clamp(0, max(m, 0)) written as selects, which vectorise.
    let top = if m > 0.0 { m } else { 0.0 };
    let p = if p < 0.0 { 0.0 } else { p };
    if p > top {
        top
    } else {
        p
    }
}

/// The limited linear right piece of a cell of mass `m` between `minus1` and `plus1`, clipped
/// to [0, m].
///
/// Profile m + sigma (xi - 1/2) on xi in [0, 1]: its integral over [1 - c, 1] is
/// c m + c (1 - c) sigma / 2 = c m + k sigma, sigma the monotonised-central slope.
#[inline(always)]
fn limited_piece(c: f64, k: f64, minus1: f64, m: f64, plus1: f64) -> f64 {
    let (dl, dr) = (m - minus1, plus1 - m);
    let slope = if dl * dr <= 0.0 {
        0.0
    } else {
        (2.0 * dl.abs())
            .min(2.0 * dr.abs())
            .min(0.5 * (dl + dr).abs())
            .copysign(dl)
    };
    (c * m + k * slope).clamp(0.0, m)
}

/// Runs `body` with the right-piece function of `pieces` (m_{i-2}, m_{i-1}, m_i, m_{i+1},
/// m_{i+2}) -> piece, so that each scheme gets its own loop, which vectorises.
macro_rules! with_piece {
    ($pieces:expr, |$f:ident| $body:expr) => {
        match $pieces {
            Pieces::Uniform(c) => {
                let $f = |_, _, m: f64, _, _| c * m;
                $body
            }
            Pieces::Taps(w) => {
                let $f = |a, b, m, c, d| tapped_piece(&w, a, b, m, c, d);
                $body
            }
            Pieces::Limited { c, k } => {
                let $f = |_, b, m, d, _| limited_piece(c, k, b, m, d);
                $body
            }
        }
    };
}

/// The right piece of every cell of a line into `out`, the line given with two cells before and
/// after it (`cells[i + 2]` is cell i).
#[inline(always)]
fn line_pieces(pieces: &Pieces, cells: &[f64], out: &mut [f64]) {
    let len = out.len();
    let (minus2, minus1, mid) = (&cells[..len], &cells[1..len + 1], &cells[2..len + 2]);
    let (plus1, plus2) = (&cells[3..len + 3], &cells[4..len + 4]);
    with_piece!(*pieces, |piece| {
        for i in 0..len {
            out[i] = piece(minus2[i], minus1[i], mid[i], plus1[i], plus2[i]);
        }
    })
}
/// The fixed-up right part is r' = alpha r + beta m and the left part m - r' (see
/// [`restore_first_moment`]); scaled by `scale`, the cell receiving the left part of cell i and
/// the right part of cell i - 1 holds a m_i + b m_{i-1} + c (r_{i-1} - r_i) with
/// a = scale (1 - beta), b = scale beta, c = scale alpha. Returns (a, b, c).
#[inline(always)]
fn placement(up: f64, down: f64, scale: f64) -> (f64, f64, f64) {
    let (alpha, beta) = (1.0 - up + down, up);
    (scale * (1.0 - beta), scale * beta, scale * alpha)
}

/// out[i] = the left part of cell i of a line and the right part of cell i - 1, fixed up and
/// scaled by the [`placement`] coefficients, for a line that lands inside its row: `mid` and
/// `right` (the mass and the right pieces) start one cell before it, with a zero there.
#[inline(always)]
fn place_line(out: &mut [f64], mid: &[f64], right: &[f64], coef: (f64, f64, f64)) {
    let (a, b, c) = coef;
    let len = out.len();
    let (m, m_before) = (&mid[1..len + 1], &mid[..len]);
    let (r, r_before) = (&right[1..len + 1], &right[..len]);
    for i in 0..len {
        out[i] = (a * m[i] + b * m_before[i]) + c * (r_before[i] - r[i]);
    }
}

/// out = the left parts of the cells of a line at offset + i and their right parts at
/// offset + i + 1, fixed up and scaled by the [`placement`] coefficients; what would land
/// beyond an end of `out` stays in the end cell.
#[inline(always)]
fn place_pieces(out: &mut [f64], mid: &[f64], right: &[f64], offset: isize, coef: (f64, f64, f64)) {
    let (a, b, c) = coef;
    let (len, n) = (mid.len() as isize, out.len() as isize);
    // Cell i's left part (a m_i - c r_i) and right part (b m_i + c r_i), zero beyond the line.
    let left = |i: isize| {
        if (0..len).contains(&i) {
            a * mid[i as usize] - c * right[i as usize]
        } else {
            0.0
        }
    };
    let right_part = |i: isize| {
        if (0..len).contains(&i) {
            b * mid[i as usize] + c * right[i as usize]
        } else {
            0.0
        }
    };
    // Cells lo..=hi receive pieces; cell t takes the left part of cell t - offset and the
    // right part of cell t - offset - 1.
    let (lo, hi) = (offset.max(0), (offset + len).min(n - 1));
    if lo > hi {
        // Everything lands beyond one end.
        let total: f64 = (0..len).map(|i| left(i) + right_part(i)).sum();
        out.fill(0.0);
        out[if offset < 0 { 0 } else { n as usize - 1 }] = total;
        return;
    }
    out[..lo as usize].fill(0.0);
    out[hi as usize + 1..].fill(0.0);
    // Both parts exist for i = t - offset in 1..len.
    let (first, last) = ((offset + 1).max(lo), (offset + len - 1).min(hi));
    if first <= last {
        let (i0, count) = ((first - offset) as usize, (last + 1 - first) as usize);
        let (m, r) = (&mid[i0 - 1..i0 + count], &right[i0 - 1..i0 + count]);
        place_line(&mut out[first as usize..first as usize + count], m, r, coef);
    }
    for t in [lo, hi] {
        let i = t - offset;
        if !(1..len).contains(&i) {
            out[t as usize] = left(i) + right_part(i - 1);
        }
    }
    pile_at_walls(out, mid, right, offset, coef);
}

/// Adds to the end cells of `out` the parts of a line's cells (`mid`, `right` as for
/// [`place_pieces`]) that a shift to `offset` sends beyond them: left parts of cells
/// i < -offset and right parts of cells i < -offset - 1 below; left parts of
/// i > n - 1 - offset and right parts of i > n - 2 - offset above.
#[inline(always)]
fn pile_at_walls(
    out: &mut [f64],
    mid: &[f64],
    right: &[f64],
    offset: isize,
    coef: (f64, f64, f64),
) {
    let (a, b, c) = coef;
    let (len, n) = (mid.len() as isize, out.len() as isize);
    let left = |i: isize| a * mid[i as usize] - c * right[i as usize];
    let right_part = |i: isize| b * mid[i as usize] + c * right[i as usize];
    if offset < 0 {
        let below: f64 = (0..(-offset).min(len)).map(left).sum::<f64>()
            + (0..(-offset - 1).min(len)).map(right_part).sum::<f64>();
        out[0] += below;
    }
    if offset + len > n - 1 {
        let above: f64 = ((n - offset).max(0)..len).map(left).sum::<f64>()
            + ((n - 1 - offset).max(0)..len).map(right_part).sum::<f64>();
        out[n as usize - 1] += above;
    }
}

/// Restores a line's first moment: makes the right pieces sum to c times the line's mass, as
/// they do before the [0, m] clip (the PPM corrections telescope), keeping every piece in
/// [0, m]. A deficit is added in proportion to each cell's headroom m - F, an excess taken back
/// in proportion to F; both have room (headroom (1 - c) * mass + deficit, pieces c * mass +
/// excess). Without it a sharp belief's mean drifts: a one-cell belief moved diagonally ran
/// 0.18 m ahead in six steps.
#[inline(always)]
fn restore_first_moment(c: f64, mass: f64, pieces: f64) -> (f64, f64) {
    let deficit = c * mass - pieces;
    if deficit > 0.0 {
        let headroom = mass - pieces;
        (deficit / headroom, 0.0)
    } else if deficit < 0.0 {
        (0.0, deficit / pieces)
    } else {
        (0.0, 0.0)
    }
}

/// From the first to one past the last non-zero value of `values`, or `None` when all are zero.
/// (Not inlined: in the large loops it is called from, its counters would live in memory.)
#[inline(never)]
fn span(values: &[f64]) -> Option<(usize, usize)> {
    let a = values.iter().position(|&m| m != 0.0)?;
    let b = values.iter().rposition(|&m| m != 0.0)? + 1;
    Some((a, b))
}

/// The sum of `values` in eight running partial sums (so the loop vectorises and does not wait
/// on one chain of additions), added at the end.
#[inline(always)]
fn sum(values: &[f64]) -> f64 {
    let mut lanes = [0.0; 8];
    let chunks = values.chunks_exact(8);
    let rest: f64 = chunks.remainder().iter().sum();
    for chunk in chunks {
        for (lane, v) in lanes.iter_mut().zip(chunk) {
            *lane += v;
        }
    }
    lanes.iter().sum::<f64>() + rest
}

/// dst[clamp(i + offset)] += scale * src[i] for every i: the pieces that would land beyond an
/// end of `dst` stay in its end cell.
#[inline(always)]
fn add_shifted(dst: &mut [f64], src: &[f64], offset: isize, scale: f64) {
    let (len, src_len) = (dst.len() as isize, src.len() as isize);
    let lo = (-offset).clamp(0, src_len) as usize;
    let hi = (len - offset).clamp(0, src_len) as usize;
    if lo < hi {
        let to = &mut dst[(lo as isize + offset) as usize..(hi as isize + offset) as usize];
        for (d, s) in to.iter_mut().zip(&src[lo..hi]) {
            *d += scale * s;
        }
    }
    // Without overlap lo == hi (0 or src_len): everything is below or above.
    let below: f64 = src[..lo].iter().sum();
    if below != 0.0 {
        dst[0] += scale * below;
    }
    let above: f64 = src[hi..].iter().sum();
    if above != 0.0 {
        dst[len as usize - 1] += scale * above;
    }
}

/// One axis of a move: `n` whole cells and a fraction `c` in [0, 1) ([`split_shift`]), with the
/// pieces' weights for that fraction.
#[derive(Debug, Clone, Copy)]
struct Shift {
    n: isize,
    c: f64,
    pieces: Pieces,
}

impl Shift {
    fn new(scheme: ShiftScheme, d: f64) -> Self {
        let (n, c) = split_shift(d);
        Self {
            n,
            c,
            pieces: Pieces::new(scheme, c),
        }
    }
}

/// A move of a layer by a displacement, x then y, and the factor its mass is scaled by.
#[derive(Debug, Clone, Copy)]
struct Move {
    x: Shift,
    y: Shift,
    scale: f64,
}

impl Move {
    /// The move by `d` cells (x, y) under `scheme`, scaling mass by `scale`.
    fn new(scheme: ShiftScheme, d: (f64, f64), scale: f64) -> Self {
        Self {
            x: Shift::new(scheme, d.0),
            y: Shift::new(scheme, d.1),
            scale,
        }
    }
}

/// The cells of a layer (window-local, rows y0..y1 and columns x0..x1) outside which it is
/// exactly zero; empty when y0 >= y1.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Extent {
    x0: usize,
    x1: usize,
    y0: usize,
    y1: usize,
}

impl Extent {
    const EMPTY: Extent = Extent {
        x0: usize::MAX,
        x1: 0,
        y0: usize::MAX,
        y1: 0,
    };

    fn is_empty(&self) -> bool {
        self.y0 >= self.y1 || self.x0 >= self.x1
    }

    /// Adds columns x0..x1 of row iy.
    fn include(&mut self, iy: usize, x0: usize, x1: usize) {
        self.y0 = self.y0.min(iy);
        self.y1 = self.y1.max(iy + 1);
        self.x0 = self.x0.min(x0);
        self.x1 = self.x1.max(x1);
    }
}

/// Cells a line of [`Lines`] is rounded up to a multiple of: the vector loops then have no
/// remainder (four f64 to an AVX2 register).
const LINE_GROUP: usize = 4;

/// The rows and columns of a layer (window-local) outside which it is exactly zero, for the
/// x pass: every row of it is remapped as the same line of columns x0..x1, the union of the
/// rows' spans and one cell after it (for the right part of the last cell), rounded up to
/// whole groups of [`LINE_GROUP`] cells. The extra cells are zero, so their pieces are
/// zero and add nothing, and every value computed for a cell with mass is what the row's own
/// span gives, in the same order.
#[derive(Debug, Clone, Copy)]
struct Lines {
    x0: usize,
    x1: usize,
    y0: usize,
    y1: usize,
}

impl Lines {
    /// The lines of `layer` over `window`, `None` when it is all zero; each row's own span
    /// ([`span`]) into `spans`.
    fn of(layer: &[f64], window: Window, spans: &mut Vec<Option<(usize, usize)>>) -> Option<Lines> {
        let nx = window.nx;
        let (mut x0, mut x1, mut y0, mut y1) = (usize::MAX, 0, usize::MAX, 0);
        spans.clear();
        for (iy, row) in layer.chunks_exact(nx).enumerate() {
            let row_span = span(row);
            if let Some((a, b)) = row_span {
                (x0, x1, y0, y1) = (x0.min(a), x1.max(b), y0.min(iy), iy + 1);
            }
            spans.push(row_span);
        }
        if y0 >= y1 {
            return None;
        }
        let line = (x1 + 1 - x0).div_ceil(LINE_GROUP) * LINE_GROUP;
        Some(Lines {
            x0,
            x1: x0 + line,
            y0,
            y1,
        })
    }

    fn width(&self) -> usize {
        self.x1 - self.x0
    }

    /// The cells t0..t1 of a row of `nx` cells that the line shifted by `shift` lands on, if the
    /// shift has a fraction (a whole shift is a copy) and some of the line lands inside.
    fn target(&self, shift: Shift, nx: usize) -> Option<(usize, usize)> {
        let start = self.x0 as isize + shift.n;
        let (t0, t1) = (
            start.max(0),
            (start + self.width() as isize).min(nx as isize),
        );
        (shift.c > 0.0 && t0 < t1).then_some((t0 as usize, t1 as usize))
    }
}

/// Line buffers of the remaps: the conservative shift of a layer by a [`Move`], x pass then
/// y pass, over the cells that hold mass only (a zero cell gives away nothing).
#[derive(Debug, Default)]
struct Remap {
    /// A row with two zeros each side.
    padded: Vec<f64>,
    /// A row's right pieces (x pass).
    right: Vec<f64>,
    /// The right pieces of a line of [`Lines`], after a zero.
    line_right: Vec<f64>,
    /// Each row's span of cells with mass (x pass).
    spans: Vec<Option<(usize, usize)>>,
    /// Right pieces of a layer (y pass), rows of the extent's width.
    pieces: Vec<f64>,
    /// Per column of the y pass: its mass, then the placement coefficient a.
    column_mass: Vec<f64>,
    /// Per column: the sum of its pieces, then the placement coefficient c.
    column_pieces: Vec<f64>,
    /// Per column: the placement coefficient b.
    column_b: Vec<f64>,
    /// What the y pass moves beyond the first and the last row (kept there).
    pile_below: Vec<f64>,
    pile_above: Vec<f64>,
    /// A row of zeros (the mass beyond the extent).
    zeros: Vec<f64>,
}

impl Remap {
    /// Sizes the row buffers for rows of `nx` cells.
    fn fit(&mut self, nx: usize) {
        for buffer in [
            &mut self.right,
            &mut self.column_mass,
            &mut self.column_pieces,
            &mut self.column_b,
            &mut self.pile_below,
            &mut self.pile_above,
            &mut self.zeros,
        ] {
            if buffer.len() < nx {
                buffer.resize(nx, 0.0);
            }
        }
        if self.line_right.len() < nx + LINE_GROUP + 1 {
            self.line_right.resize(nx + LINE_GROUP + 1, 0.0);
        }
        // The cells beyond either end of a row are zero, whatever row came before: two for the
        // stencils, and past the end enough for a line of `Lines` rounded up.
        self.padded.resize(nx + 4 + LINE_GROUP, 0.0);
        self.padded[..2].fill(0.0);
        self.padded[nx + 2..].fill(0.0);
    }

    /// The x pass of every move at once: `outs[j]` = moves[j].scale * (src, times `weights`
    /// cell by cell when given, shifted along x by moves[j].x), row by row over `window`; a piece
    /// that would land beyond a row's end stays in the end cell (`walls` says which ends are
    /// field walls; elsewhere the window's margin keeps every piece inside). `extents[j]` is
    /// set to where `outs[j]` may be non-zero. `weights` is a whole-field layer (rows of
    /// `.1` cells), read over the window.
    #[allow(clippy::too_many_arguments)]
    fn rows(
        &mut self,
        src: &[f64],
        weights: Option<(&[f64], usize)>,
        window: Window,
        walls: (bool, bool),
        moves: &[Move],
        outs: &mut [Vec<f64>],
        extents: &mut [Extent],
    ) {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            return unsafe { self.rows_avx2(src, weights, window, walls, moves, outs, extents) };
        }
        self.rows_body(src, weights, window, walls, moves, outs, extents)
    }

    /// [`Remap::rows`] compiled for AVX2 (the same operations in the same order, on four
    /// numbers at a time: the same results).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn rows_avx2(
        &mut self,
        src: &[f64],
        weights: Option<(&[f64], usize)>,
        window: Window,
        walls: (bool, bool),
        moves: &[Move],
        outs: &mut [Vec<f64>],
        extents: &mut [Extent],
    ) {
        self.rows_body(src, weights, window, walls, moves, outs, extents)
    }

    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn rows_body(
        &mut self,
        src: &[f64],
        weights: Option<(&[f64], usize)>,
        window: Window,
        walls: (bool, bool),
        moves: &[Move],
        outs: &mut [Vec<f64>],
        extents: &mut [Extent],
    ) {
        let nx = window.nx;
        self.fit(nx);
        let extents = &mut extents[..moves.len()];
        extents.iter_mut().for_each(|e| *e = Extent::EMPTY);
        // The rows and columns where `src` holds mass: every line of the pass is computed over
        // the same columns (the union of its rows' spans), so that its loops have no ends to
        // mind and its output rows need no zeros around them (see `Lines`).
        let Remap {
            padded,
            right,
            line_right,
            spans,
            ..
        } = self;
        let Some(lines) = Lines::of(src, window, spans) else {
            return;
        };
        for iy in lines.y0..lines.y1 {
            let row = &src[iy * nx..(iy + 1) * nx];
            let inner = &mut padded[2..nx + 2];
            match weights {
                None => inner.copy_from_slice(row),
                Some((h, stride)) => {
                    let start = (window.y0 + iy) * stride + window.x0;
                    let h = &h[start..start + nx];
                    for ((o, m), p) in inner.iter_mut().zip(row).zip(h) {
                        *o = m * p;
                    }
                }
            }
            // Only the cells from the first to the last with mass move anything; the two cells
            // either side of them (zero) complete the stencils.
            // (Mass is never negative, so a row whose sum is zero is empty.)
            let mass = sum(inner);
            debug_assert!(inner.iter().all(|&m| m >= 0.0), "negative mass");
            // The row's span unless the weights zero one of its end cells.
            let span = match spans[iy] {
                _ if mass == 0.0 => None,
                Some((a, b)) if inner[a] != 0.0 && inner[b - 1] != 0.0 => Some((a, b)),
                _ => span(inner),
            };
            let Some((a, b)) = span else {
                // Between rows with mass: the y pass reads it, as zeros.
                for out in outs[..moves.len()].iter_mut() {
                    out[iy * nx..(iy + 1) * nx].fill(0.0);
                }
                continue;
            };
            let len = b - a;
            let q = &padded[a..b + 4];
            let mid = &q[2..len + 2];
            for (j, mv) in moves.iter().enumerate() {
                let out = &mut outs[j][iy * nx..(iy + 1) * nx];
                let Shift { n, c, pieces } = mv.x;
                let offset = a as isize + n;
                let split = (c > 0.0) as isize;
                debug_assert!(walls.0 || offset >= 0, "shift leaves the window");
                debug_assert!(
                    walls.1 || b as isize + n + split <= nx as isize,
                    "shift leaves the window"
                );
                if let Some((t0, t1)) = lines.target(mv.x, nx).filter(|_| {
                    // (Unless the row's own cells all land beyond one end.)
                    offset < nx as isize && offset + len as isize > 0
                }) {
                    // One loop over the line's cells, then what lands beyond the row's ends.
                    let (x0, line) = (lines.x0, lines.width());
                    let r = &mut line_right[..line + 1];
                    r[0] = 0.0;
                    let cells = &padded[x0..x0 + line + 4];
                    line_pieces(&pieces, cells, &mut r[1..]);
                    let own = &r[1 + a - x0..1 + b - x0];
                    let (up, down) = restore_first_moment(c, mass, sum(own));
                    let coef = placement(up, down, mv.scale);
                    // Cell t of the row takes line cell t - x0 - n.
                    let skip = (t0 as isize - x0 as isize - n) as usize;
                    let m = &padded[x0 + 1 + skip..x0 + line + 2];
                    place_line(&mut out[t0..t1], m, &r[skip..], coef);
                    pile_at_walls(out, mid, own, offset, coef);
                    extents[j].include(iy, t0, t1);
                    continue;
                }
                let last = (b as isize - 1 + n + split).clamp(0, nx as isize - 1);
                extents[j].include(
                    iy,
                    offset.clamp(0, nx as isize - 1) as usize,
                    last as usize + 1,
                );
                if c == 0.0 {
                    out.fill(0.0);
                    add_shifted(out, mid, offset, mv.scale);
                    continue;
                }
                let right = &mut right[..len];
                line_pieces(&pieces, q, right);
                let (up, down) = restore_first_moment(c, mass, sum(right));
                place_pieces(out, mid, right, offset, placement(up, down, mv.scale));
            }
        }
    }

    /// The y pass: `dst` (= or +=, per `write`) src (a layer over `window`, zero outside
    /// `extent`) shifted along y by `shift` (whole cells, fraction); pieces beyond the first or
    /// last row stay there.
    #[allow(clippy::too_many_arguments)]
    fn columns(
        &mut self,
        src: &[f64],
        window: Window,
        extent: Extent,
        shift: Shift,
        dst: &mut [f64],
        walls: (bool, bool),
        write: Write,
    ) {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            return unsafe { self.columns_avx2(src, window, extent, shift, dst, walls, write) };
        }
        self.columns_body(src, window, extent, shift, dst, walls, write)
    }

    /// [`Remap::columns`] compiled for AVX2 (same operations, same order, same results).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn columns_avx2(
        &mut self,
        src: &[f64],
        window: Window,
        extent: Extent,
        shift: Shift,
        dst: &mut [f64],
        walls: (bool, bool),
        write: Write,
    ) {
        self.columns_body(src, window, extent, shift, dst, walls, write)
    }

    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn columns_body(
        &mut self,
        src: &[f64],
        window: Window,
        extent: Extent,
        shift: Shift,
        dst: &mut [f64],
        walls: (bool, bool),
        write: Write,
    ) {
        if extent.is_empty() {
            if write == Write::Set {
                dst.fill(0.0);
            }
            return;
        }
        let (nx, len) = (window.nx, window.ny as isize);
        let width = extent.x1 - extent.x0;
        let (y0, y1) = (extent.y0 as isize, extent.y1 as isize);
        let Shift { n, c, .. } = shift;
        let split = (c > 0.0) as isize;
        // Rows first..=last receive mass; what lands beyond the first or last row piles there.
        let (first, last) = (y0 + n, y1 - 1 + n + split);
        debug_assert!(
            (first >= 0 || walls.0) && (last < len || walls.1),
            "shift leaves the window"
        );
        let (lo, hi) = (first.max(0), last.min(len - 1));
        let mut write = write;
        if write == Write::Set {
            // Everything the pass does not write is zero.
            if lo <= hi {
                let (lo, hi) = (lo as usize, hi as usize);
                dst[..lo * nx].fill(0.0);
                dst[(hi + 1) * nx..].fill(0.0);
                if width < nx {
                    for row in dst[lo * nx..(hi + 1) * nx].chunks_exact_mut(nx) {
                        row[..extent.x0].fill(0.0);
                        row[extent.x1..].fill(0.0);
                    }
                }
            } else {
                dst.fill(0.0);
                write = Write::Add;
            }
        }
        self.fit(nx);
        self.shift_columns(src, window, extent, shift, dst, write);
    }

    /// The pass proper of [`Remap::columns`], with `dst` prepared for `write`.
    #[inline(always)]
    fn shift_columns(
        &mut self,
        src: &[f64],
        window: Window,
        extent: Extent,
        shift: Shift,
        dst: &mut [f64],
        write: Write,
    ) {
        let (nx, len) = (window.nx, window.ny as isize);
        let (x0, width) = (extent.x0, extent.x1 - extent.x0);
        let (y0, y1) = (extent.y0 as isize, extent.y1 as isize);
        let Shift {
            n,
            c,
            pieces: weights,
        } = shift;
        let Remap {
            pieces,
            column_mass,
            column_pieces,
            column_b,
            pile_below,
            pile_above,
            zeros,
            ..
        } = self;
        let zeros = &zeros[..width];
        let row = |i: isize| -> &[f64] {
            if (y0..y1).contains(&i) {
                let start = i as usize * nx + x0;
                &src[start..start + width]
            } else {
                zeros
            }
        };
        let (below, above) = (&mut pile_below[..width], &mut pile_above[..width]);
        let (mut piled_below, mut piled_above) = (false, false);
        // Where row t of the result goes, and whether it is written (else added): in place
        // inside the window, onto a pile beyond it.
        macro_rules! target {
            ($t:expr) => {{
                let t: isize = $t;
                if t < 0 {
                    (&mut below[..], !std::mem::replace(&mut piled_below, true))
                } else if t >= len {
                    (&mut above[..], !std::mem::replace(&mut piled_above, true))
                } else {
                    let start = t as usize * nx + x0;
                    (&mut dst[start..start + width], write == Write::Set)
                }
            }};
        }
        if c == 0.0 {
            for iy in y0..y1 {
                let m = row(iy);
                let (out, set) = target!(iy + n);
                if set {
                    out.copy_from_slice(m);
                } else {
                    out.iter_mut().zip(m).for_each(|(o, m)| *o += m);
                }
            }
        } else {
            // Right pieces of every row, and per column the mass and the pieces' sum.
            let rows = (y1 - y0) as usize;
            if pieces.len() < rows * width {
                pieces.resize(rows * width, 0.0);
            }
            let (mass, sums) = (&mut column_mass[..width], &mut column_pieces[..width]);
            mass.fill(0.0);
            sums.fill(0.0);
            // Rows iy - 2 ..= iy + 2, rolled down one row at a time.
            let mut around = [zeros, zeros, row(y0), row(y0 + 1), row(y0 + 2)];
            for (iy, out) in (y0..y1).zip(pieces.chunks_exact_mut(width)) {
                let [m2, m1, m, p1, p2] = around;
                around = [m1, m, p1, p2, row(iy + 3)];
                let (m2, m1, m) = (&m2[..width], &m1[..width], &m[..width]);
                let (p1, p2, out) = (&p1[..width], &p2[..width], &mut out[..width]);
                let (mass, sums) = (&mut mass[..width], &mut sums[..width]);
                with_piece!(weights, |piece| {
                    for x in 0..width {
                        let p = piece(m2[x], m1[x], m[x], p1[x], p2[x]);
                        out[x] = p;
                        mass[x] += m[x];
                        sums[x] += p;
                    }
                })
            }
            // Per column, the first-moment fix-up as placement coefficients: a in `mass`,
            // b in `column_b`, c in `sums`.
            let b = &mut column_b[..width];
            for ((m, f), b) in mass.iter_mut().zip(sums.iter_mut()).zip(b.iter_mut()) {
                let (up, down) = restore_first_moment(c, *m, *f);
                (*m, *b, *f) = placement(up, down, 1.0);
            }
            let (a, b, c) = (&*mass, &*b, &*sums);
            // Row t takes the left parts of row t - n and the right parts of row t - n - 1;
            // the row after the last carries only right parts.
            let mut before: (&[f64], &[f64]) = (zeros, zeros);
            let pieces = &pieces[..rows * width];
            for (iy, r) in (y0..=y1).zip(pieces.chunks_exact(width).chain([zeros])) {
                let (m, r) = (row(iy), &r[..width]);
                let (m_before, r_before) = before;
                let (out, set) = target!(iy + n);
                let out = &mut out[..width];
                let (m_before, r_before) = (&m_before[..width], &r_before[..width]);
                if set {
                    for x in 0..width {
                        out[x] = (a[x] * m[x] + b[x] * m_before[x]) + c[x] * (r_before[x] - r[x]);
                    }
                } else {
                    for x in 0..width {
                        out[x] += (a[x] * m[x] + b[x] * m_before[x]) + c[x] * (r_before[x] - r[x]);
                    }
                }
                before = (m, r);
            }
        }
        for (piled, pile, t) in [(piled_below, &*below, 0), (piled_above, &*above, len - 1)] {
            if piled {
                let start = t as usize * nx + x0;
                let out = &mut dst[start..start + width];
                out.iter_mut().zip(pile).for_each(|(o, p)| *o += p);
            }
        }
    }
}

/// How the y pass writes its destination layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Write {
    /// dst = the shifted layer (nothing of what was there is kept).
    Set,
    /// dst += the shifted layer.
    Add,
}

/// Per-thread work buffers, so a step allocates nothing once the window stops growing (the
/// model is shared between beliefs and threads, `&self`).
#[derive(Debug, Default)]
struct Work {
    /// The x pass's outputs, one layer per move.
    moved: Vec<Vec<f64>>,
    /// Where each of `moved` holds mass.
    extents: Vec<Extent>,
    /// The moves of one x pass.
    moves: Vec<Move>,
    /// The switching mass of each path after a leg, pooled over headings.
    switched: Vec<Vec<f64>>,
    /// The same after the next leg (three-leg paths).
    spare: Vec<f64>,
    /// One layer: the position blur's intermediate.
    layer: Vec<f64>,
    position_kernel: Vec<f64>,
    heading_kernel: Vec<f64>,
    paths: Vec<SwitchPath>,
    remap: Remap,
}

impl Work {
    /// Sizes the buffers for `window`, `moves` moves per x pass and `paths` switch paths: each
    /// layer buffer holds at least the window's cells and is used as its first `cells()`. They
    /// only grow, so beliefs of different windows predicted one after the other do not clear
    /// the difference each time (3 % of a step at the paper's scale).
    fn fit(&mut self, window: Window, moves: usize, paths: usize) {
        let n = window.cells();
        if self.moved.len() < moves {
            self.moved.resize_with(moves, Vec::new);
        }
        if self.switched.len() < paths {
            self.switched.resize_with(paths, Vec::new);
        }
        if self.extents.len() < moves {
            self.extents.resize(moves, Extent::EMPTY);
        }
        for buffer in self
            .moved
            .iter_mut()
            .chain(self.switched.iter_mut())
            .chain([&mut self.spare, &mut self.layer])
        {
            if buffer.len() < n {
                buffer.resize(n, 0.0);
            }
        }
    }
}

thread_local! {
    static WORK: RefCell<Work> = RefCell::new(Work::default());
}

/// P(a < Z < b) for Z ~ N(0, sigma^2).
fn normal_interval(a: f64, b: f64, sigma: f64) -> f64 {
    crate::sensor::normal_mass(a / sigma, b / sigma)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::{Rng, SeedableRng};
    use std::f64::consts::FRAC_PI_2;

    fn paper_model() -> RoboFlagModel {
        RoboFlagModel::new(&Grid::paper(), &MotionParams::default(), 0.5).unwrap()
    }

    #[test]
    fn mean_switch_time_matches_the_closed_form_worked_by_hand() {
        // lambda = 1.6/s, tau = 0.5 s: e^-0.8 = 0.449329, 1 - e^-0.8 = 0.550671,
        // 1/1.6 - 0.5 * 0.449329 / 0.550671 = 0.625 - 0.407983 = 0.217017 s.
        assert!((mean_switch_time(1.6, 0.5) - 0.217017).abs() < 1e-6);
        // lambda = 1, tau = 1: 1 - 0.367879 / 0.632121 = 0.418023 s.
        assert!((mean_switch_time(1.0, 1.0) - 0.418023).abs() < 1e-6);
        // Rare switching: uniform inside the step; the series and the closed form agree at
        // the branch point.
        assert!((mean_switch_time(1e-9, 0.5) - 0.25).abs() < 1e-9);
        let (below, above) = (
            mean_switch_time(0.999_999e-4, 1.0),
            mean_switch_time(1.000_001e-4, 1.0),
        );
        assert!((below - above).abs() < 1e-10);
        // Against a numerical integral (Simpson, 2000 intervals) of s rate e^(-rate s).
        for (rate, tau) in [(0.3, 0.5), (1.6, 0.2), (5.0, 1.0)] {
            let n = 2000;
            let h = tau / n as f64;
            let f = |s: f64| s * rate * (-rate * s).exp();
            let integral: f64 = (0..=n)
                .map(|i| {
                    let w = if i == 0 || i == n {
                        1.0
                    } else if i % 2 == 1 {
                        4.0
                    } else {
                        2.0
                    };
                    w * f(i as f64 * h)
                })
                .sum::<f64>()
                * h
                / 3.0;
            let expected = integral / switch_probability(rate, tau);
            assert!((mean_switch_time(rate, tau) - expected).abs() < 1e-10);
        }
    }

    #[test]
    fn mean_first_of_several_matches_the_poisson_series() {
        // x = 0.8, tau = 0.5: ((0.688339 - 0.629061) / 0.191208) * 0.5 = 0.155010 s.
        assert!((mean_first_of_several(1.6, 0.5) - 0.155010).abs() < 1e-6);
        // Two uniform points in the limit: the smaller is tau/3 on average.
        assert!((mean_first_of_several(1e-9, 0.6) - 0.2).abs() < 1e-9);
        for (rate, tau) in [(0.02, 0.5), (1.6, 0.5), (6.0, 0.5)] {
            let x: f64 = rate * tau;
            let (mut p, mut num, mut den) = ((-x).exp() * x, 0.0, 0.0);
            for n in 2..80 {
                p *= x / n as f64;
                num += p * tau / (n as f64 + 1.0);
                den += p;
            }
            assert!((mean_first_of_several(rate, tau) - num / den).abs() < 1e-9);
        }
    }

    #[test]
    fn refined_paths_weigh_the_poisson_counts() {
        let model = paper_model().with_timing(SwitchTiming::Refined { nodes: 2 });
        let mut paths = Vec::new();
        model.switch_paths(0.5, &mut paths);
        let weights: Vec<f64> = paths.iter().map(|p| p.weight).collect();
        // P(N = 1) = 0.8 e^-0.8 = 0.359463, split over two nodes; P(N >= 2) = 0.191208.
        assert!((weights[0] - 0.179732).abs() < 1e-6 && (weights[1] - weights[0]).abs() < 1e-15);
        assert!((weights[2] - 0.191208).abs() < 1e-6);
        assert!((weights.iter().sum::<f64>() - switch_probability(1.6, 0.5)).abs() < 1e-15);
        assert_eq!(paths[0].legs[..2], [0.125, 0.375]);
        assert_eq!(paths[1].legs[..2], [0.375, 0.125]);
        let legs: f64 = paths[2].legs.iter().sum();
        assert!((legs - 0.5).abs() < 1e-15 && paths[2].count == 3);
        model
            .with_timing(SwitchTiming::Mean)
            .switch_paths(0.5, &mut paths);
        assert_eq!(paths.len(), 1);
        assert!((paths[0].legs[0] - mean_switch_time(1.6, 0.5)).abs() < 1e-15);
    }

    fn edges(angles: &[f64]) -> BinEdges {
        BinEdges {
            angle: angles.to_vec(),
            tan: angles.iter().map(|a| a.tan()).collect(),
            cot: angles.iter().map(|a| 1.0 / a.tan()).collect(),
        }
    }

    #[test]
    fn swept_areas_are_worked_by_hand() {
        // From the centre of the 60 x 40 field the wedge [-5, 5] degrees ends on the right
        // wall, 30 m away: two triangles of 30^2/2 tan(5 deg), 900 tan(5 deg) = 78.7398 m^2.
        let d = 5f64.to_radians();
        let e = edges(&[d, TAU - d]);
        let mut out = [0.0; 2];
        swept_areas(30.0, 20.0, 60.0, 40.0, &e, &mut out);
        assert!((out[0] + 2400.0 - out[1] - 78.7398).abs() < 1e-4);
        // From any point: up to pi/2 the swept part is the rectangle up and right of it, r t;
        // between pi/2 and 3 pi/2 the half-plane left of it, px * width; all of it at 2 pi.
        for (px, py) in [(7.3, 31.1), (0.01, 0.02), (59.5, 20.0), (30.0, 39.99)] {
            let e = edges(&[0.5 * PI, 1.5 * PI, TAU]);
            let mut out = [0.0; 3];
            swept_areas(px, py, 60.0, 40.0, &e, &mut out);
            assert!(
                (out[0] - (60.0 - px) * (40.0 - py)).abs() < 1e-9,
                "{px} {py}"
            );
            assert!((out[1] - out[0] - px * 40.0).abs() < 1e-9, "{px} {py}");
            assert!((out[2] - 2400.0).abs() < 1e-9, "{px} {py}");
        }
    }

    #[test]
    fn h_sums_to_one_in_every_cell() {
        let grid = Grid::paper();
        let model = paper_model();
        for iy in 0..grid.ny {
            for ix in 0..grid.nx {
                let total: f64 = (0..36)
                    .map(|k| model.heading_probability(k, Cell::new(ix, iy)))
                    .sum();
                assert!((total - 1.0).abs() < 1e-12, "cell ({ix}, {iy}): {total}");
                assert!((0..36).all(|k| model.heading_probability(k, Cell::new(ix, iy)) >= 0.0));
            }
        }
    }

    #[test]
    fn mirrored_table_entries_equal_direct_computation() {
        // Odd sizes and an odd bin count (no x mirror), and the paper's even ones.
        for grid in [
            Grid::new(7.0, 5.0, 0.0, 0.0, 1.0, 9).unwrap(),
            Grid::new(8.0, 6.0, -4.0, -3.0, 1.0, 12).unwrap(),
            Grid::paper(),
        ] {
            let model = RoboFlagModel::new(&grid, &MotionParams::default(), 0.5).unwrap();
            for (ix, iy) in [
                (0, 0),
                (grid.nx - 1, 0),
                (0, grid.ny - 1),
                (grid.nx - 1, grid.ny - 1),
                (grid.nx / 2, 1),
                (1, grid.ny / 2 + 1),
            ] {
                let direct = heading_distribution(&grid, ix, iy);
                for (k, p) in direct.iter().enumerate() {
                    let q = model.heading_probability(k, Cell::new(ix, iy));
                    assert!(
                        (p - q).abs() < 1e-12,
                        "{:?} cell ({ix}, {iy}) bin {k}: {p} vs {q}",
                        (grid.nx, grid.ny)
                    );
                }
            }
        }
    }

    #[test]
    fn cell_average_is_accurate_against_a_fine_one() {
        let grid = Grid::paper();
        let e = BinEdges::new(&grid);
        let mut fine = vec![0.0; 36];
        let mut worst: f64 = 0.0;
        for (ix, iy) in [
            (0, 0),
            (0, 20),
            (1, 1),
            (2, 30),
            (3, 3),
            (4, 17),
            (29, 19),
            (45, 35),
        ] {
            cell_heading_distribution(&grid, &e, ix, iy, 32, &mut fine);
            let h = heading_distribution(&grid, ix, iy);
            for (p, q) in h.iter().zip(&fine) {
                worst = worst.max((p - q).abs());
            }
        }
        // Measured 4.9e-5: far below any bin's probability (1/36 on average).
        assert!(worst < 2e-4, "worst bin error {worst}");
    }

    #[test]
    fn headings_into_a_wall_are_improbable_and_h_points_away_from_it() {
        let grid = Grid::paper();
        let model = paper_model();
        let d = grid.d_theta();
        // Left wall, mid-height: the direction points left (cos < 0) only for targets left of
        // the point, area px * width, so with px uniform over the cell P(cos < 0) = 0.5 / 60.
        // The bins wholly inside the left half-plane hold less than that.
        let into_wall: f64 = (0..36)
            .filter(|&k| (k as f64 - 0.5) * d > 0.5 * PI && (k as f64 + 0.5) * d < 1.5 * PI)
            .map(|k| model.heading_probability(k, Cell::new(0, 20)))
            .sum();
        assert!(into_wall > 0.0 && into_wall < 0.5 / 60.0, "{into_wall}");
        // Its mean direction is +x, away from the wall, and far from uniform.
        let (c, s) = (0..36).fold((0.0, 0.0), |(c, s), k| {
            let p = model.heading_probability(k, Cell::new(0, 20));
            (c + p * (k as f64 * d).cos(), s + p * (k as f64 * d).sin())
        });
        assert!(
            s.atan2(c).abs() < 0.02 && c.hypot(s) > 0.5,
            "{} {}",
            s.atan2(c),
            c.hypot(s)
        );
        // The corner cell (0, 0) looks into the field: mean direction inside the first
        // quadrant, toward the field's far corner and centre.
        let (c, s) = (0..36).fold((0.0, 0.0), |(c, s), k| {
            let p = model.heading_probability(k, Cell::new(0, 0));
            (c + p * (k as f64 * d).cos(), s + p * (k as f64 * d).sin())
        });
        let mean = s.atan2(c);
        assert!(mean > 0.2 && mean < 0.7 * FRAC_PI_2, "{mean}");
        // At the centre the four corners balance: no preferred direction.
        let (c, s) = (0..36).fold((0.0, 0.0), |(c, s), k| {
            let p: f64 = [(29, 19), (30, 19), (29, 20), (30, 20)]
                .iter()
                .map(|&(ix, iy)| model.heading_probability(k, Cell::new(ix, iy)))
                .sum();
            (c + p * (k as f64 * d).cos(), s + p * (k as f64 * d).sin())
        });
        assert!(c.hypot(s) < 1e-12);
    }

    #[test]
    fn h_agrees_with_sampled_targets() {
        // Independent truth: points uniform over the cell, targets uniform over R, binned.
        let grid = Grid::paper();
        let model = paper_model();
        let mut rng = StdRng::seed_from_u64(7);
        let n = 200_000;
        for (ix, iy) in [(0, 0), (0, 20), (17, 9)] {
            let mut counts = [0usize; 36];
            for _ in 0..n {
                let x = grid.origin_x + ix as f64 + rng.gen::<f64>();
                let y = grid.origin_y + iy as f64 + rng.gen::<f64>();
                let tx = rng.gen_range(-30.0..30.0);
                let ty = rng.gen_range(-20.0..20.0);
                counts[grid.bin_of((ty - y).atan2(tx - x))] += 1;
            }
            for (k, &c) in counts.iter().enumerate() {
                let p = model.heading_probability(k, Cell::new(ix, iy));
                let sigma = (p * (1.0 - p) / n as f64).sqrt().max(1e-6);
                let seen = c as f64 / n as f64;
                assert!(
                    (seen - p).abs() < 5.0 * sigma,
                    "cell ({ix}, {iy}) bin {k}: {seen} vs {p}"
                );
            }
        }
    }

    #[test]
    fn shifts_split_into_whole_and_fraction() {
        assert_eq!(split_shift(2.5), (2, 0.5));
        assert_eq!(split_shift(-2.5), (-3, 0.5));
        assert_eq!(split_shift(3.0), (3, 0.0));
        // cos(pi/2) * 2.5 cells is 1.5e-16, not 0: snapped to no shift at all.
        assert_eq!(split_shift((0.5 * PI).cos() * 2.5), (0, 0.0));
        assert_eq!(split_shift(-1e-16), (0, 0.0));
        assert_eq!(split_shift(1.0 - 1e-12), (1, 0.0));
    }

    #[test]
    fn shifted_pieces_beyond_the_ends_stay_in_the_end_cells() {
        let src = [1.0, 2.0, 3.0, 4.0];
        let mut dst = [0.0; 4];
        add_shifted(&mut dst, &src, 2, 0.5);
        assert_eq!(dst, [0.0, 0.0, 0.5, 4.5]);
        let mut dst = [0.0; 4];
        add_shifted(&mut dst, &src, -3, 1.0);
        assert_eq!(dst, [10.0, 0.0, 0.0, 0.0]);
        let mut dst = [0.0; 4];
        add_shifted(&mut dst, &src, 9, 1.0);
        assert_eq!(dst, [0.0, 0.0, 0.0, 10.0]);
    }

    /// A smooth bump of unit mass on a row of 40 cells, centred at `centre` (cells).
    fn bump(centre: f64, width: f64) -> Vec<f64> {
        let row: Vec<f64> = (0..40)
            .map(|i| (-0.5 * ((i as f64 + 0.5 - centre) / width).powi(2)).exp())
            .collect();
        let total: f64 = row.iter().sum();
        row.into_iter().map(|m| m / total).collect()
    }

    fn centroid(row: &[f64]) -> f64 {
        row.iter()
            .enumerate()
            .map(|(i, m)| (i as f64 + 0.5) * m)
            .sum::<f64>()
            / row.iter().sum::<f64>()
    }

    /// The x pass alone on one row between two walls: row shifted by `d` cells.
    fn remap_row(row: &[f64], d: f64, scheme: ShiftScheme) -> Vec<f64> {
        let window = Window {
            x0: 0,
            y0: 0,
            nx: row.len(),
            ny: 1,
        };
        let mv = Move::new(scheme, (d, 0.0), 1.0);
        let mut outs = vec![vec![0.0; row.len()]];
        let mut extents = [Extent::EMPTY];
        let mut remap = Remap::default();
        remap.rows(
            row,
            None,
            window,
            (true, true),
            &[mv],
            &mut outs,
            &mut extents,
        );
        outs.pop().unwrap()
    }

    #[test]
    fn remaps_conserve_mass_and_move_the_centroid_by_the_shift() {
        for scheme in [
            ShiftScheme::Bilinear,
            ShiftScheme::LinearLimited,
            ShiftScheme::Parabolic,
        ] {
            for d in [2.5, -1.3, 0.7, 4.0, -0.25] {
                let row = bump(17.3, 1.5);
                let out = remap_row(&row, d, scheme);
                assert!((out.iter().sum::<f64>() - 1.0).abs() < 1e-14);
                assert!(out.iter().all(|&m| m >= 0.0));
                // The first moment moves by exactly the shift: bilinear by construction, the
                // others by the fix-up after the clip.
                let tol = 1e-12;
                let moved = centroid(&out) - centroid(&row);
                assert!((moved - d).abs() < tol, "{scheme:?} by {d}: moved {moved}");
            }
        }
    }

    #[test]
    fn the_fix_up_keeps_a_spike_centred_where_the_clip_alone_would_not() {
        // A one-cell spike shifted by 0.77: PPM's parabola peaks mid-cell, so its right 0.77
        // holds 0.81 of the mass; the fix-up returns the excess, leaving c m = 0.77.
        let (m, c) = (1.0, 0.77);
        let mut right = [0.0];
        let pieces = Pieces::new(ShiftScheme::Parabolic, c);
        line_pieces(&pieces, &[0.0, 0.0, m, 0.0, 0.0], &mut right);
        assert!((right[0] - 0.8098).abs() < 1e-4, "{}", right[0]);
        let (up, down) = restore_first_moment(c, m, right[0]);
        assert_eq!(up, 0.0);
        assert!((right[0] + down * right[0] - c * m).abs() < 1e-15);
        // A deficit is filled from the headroom, never past the cell's mass.
        let (up, down) = restore_first_moment(0.5, 2.0, 0.6);
        assert!((up - 0.4 / 1.4).abs() < 1e-15 && down == 0.0);
    }

    #[test]
    fn a_wall_keeps_all_mass_and_a_whole_shift_is_exact() {
        let row = bump(36.0, 1.0);
        let out = remap_row(&row, 7.5, ShiftScheme::Parabolic);
        assert!((out.iter().sum::<f64>() - 1.0).abs() < 1e-14);
        assert!(out[39] > 0.9);
        let row = bump(10.0, 0.7);
        let out = remap_row(&row, 3.0, ShiftScheme::Parabolic);
        assert_eq!(out[3..], row[..37]);
    }

    #[test]
    fn column_remap_equals_row_remap_transposed() {
        let row = bump(17.3, 1.2);
        // A 3-wide layer whose columns all carry the bump.
        let layer: Vec<f64> = row.iter().flat_map(|&m| [m, m, m]).collect();
        let window = Window {
            x0: 0,
            y0: 0,
            nx: 3,
            ny: 40,
        };
        let extent = Extent {
            x0: 0,
            x1: 3,
            y0: 0,
            y1: 40,
        };
        let mut by_columns = vec![0.0; 120];
        let shift = Shift::new(ShiftScheme::Parabolic, -2.3);
        let mut remap = Remap::default();
        let scheme = ShiftScheme::Parabolic;
        remap.columns(
            &layer,
            window,
            extent,
            shift,
            &mut by_columns,
            (true, true),
            Write::Add,
        );
        let by_row = remap_row(&row, -2.3, scheme);
        for (i, m) in by_row.iter().enumerate() {
            assert!(
                (by_columns[3 * i] - m).abs() < 1e-16 && (by_columns[3 * i + 2] - m).abs() < 1e-16
            );
        }
    }

    #[test]
    fn zero_rows_and_columns_are_skipped_without_changing_the_result() {
        // A layer whose mass fills only a block: the passes over the block's extent give what
        // the passes over the whole window give.
        let window = Window {
            x0: 0,
            y0: 0,
            nx: 12,
            ny: 10,
        };
        let mut layer = vec![0.0; 120];
        for iy in 3..6 {
            for ix in 4..8 {
                layer[iy * 12 + ix] = 1.0 + (ix * iy) as f64 * 0.1;
            }
        }
        for scheme in [ShiftScheme::Parabolic, ShiftScheme::LinearLimited] {
            let mv = Move::new(scheme, (1.4, -1.7), 0.8);
            let mut outs = vec![vec![0.0; 120]];
            let mut extents = [Extent::EMPTY];
            let mut remap = Remap::default();
            let walls = (false, false);
            remap.rows(&layer, None, window, walls, &[mv], &mut outs, &mut extents);
            // The rows with mass, and the line of their columns 4..8 and one more, rounded up
            // to eight cells, moved by one and clipped to the row.
            assert_eq!(
                extents[0],
                Extent {
                    x0: 5,
                    x1: 12,
                    y0: 3,
                    y1: 6
                }
            );
            let full = Extent {
                x0: 0,
                x1: 12,
                y0: 0,
                y1: 10,
            };
            // Set overwrites whatever was there; Add onto zeros gives the same.
            let (mut skipped, mut whole) = (vec![7.0; 120], vec![0.0; 120]);
            remap.columns(
                &outs[0],
                window,
                extents[0],
                mv.y,
                &mut skipped,
                walls,
                Write::Set,
            );
            // (The whole window's edge rows are empty, but as far as the pass knows its mass
            // could reach past them: walls there.)
            let edges = (true, true);
            remap.columns(&outs[0], window, full, mv.y, &mut whole, edges, Write::Add);
            assert_eq!(skipped, whole);
            let total: f64 = whole.iter().sum();
            assert!((total - 0.8 * layer.iter().sum::<f64>()).abs() < 1e-12);
        }
    }

    #[test]
    fn the_avx2_build_gives_the_portable_builds_bits() {
        // Rust never fuses a multiply and an add on its own, so the AVX2 build of the passes
        // does the same operations in the same order as the portable one; this also runs the
        // portable one on a machine that would otherwise always take the AVX2 path.
        let window = Window {
            x0: 0,
            y0: 0,
            nx: 23,
            ny: 17,
        };
        let mut layer: Vec<f64> = (0..window.cells())
            .map(|i| ((i * 7919) % 101) as f64 * 0.01)
            .collect();
        layer[..40].iter_mut().for_each(|m| *m = 0.0);
        let h: Vec<f64> = (0..window.cells())
            .map(|i| 0.2 + (i % 13) as f64 * 0.05)
            .collect();
        let full = Extent {
            x0: 0,
            x1: 23,
            y0: 0,
            y1: 17,
        };
        for scheme in [
            ShiftScheme::Parabolic,
            ShiftScheme::LinearLimited,
            ShiftScheme::Bilinear,
        ] {
            let moves = [
                Move::new(scheme, (1.3, -2.6), 0.7),
                Move::new(scheme, (-0.4, 0.0), 0.3),
            ];
            let walls = (true, true);
            let mut remap = Remap::default();
            let (mut fast, mut portable) = (vec![vec![0.0; 391]; 2], vec![vec![0.0; 391]; 2]);
            let (mut e1, mut e2) = ([Extent::EMPTY; 2], [Extent::EMPTY; 2]);
            let weights = Some((&h[..], 23));
            remap.rows(&layer, weights, window, walls, &moves, &mut fast, &mut e1);
            remap.rows_body(
                &layer,
                weights,
                window,
                walls,
                &moves,
                &mut portable,
                &mut e2,
            );
            assert_eq!((&fast, e1), (&portable, e2), "{scheme:?} x pass");
            for write in [Write::Set, Write::Add] {
                let (mut a, mut b) = (layer.clone(), layer.clone());
                let y = moves[0].y;
                remap.columns(&fast[0], window, full, y, &mut a, walls, write);
                remap.columns_body(&fast[0], window, full, y, &mut b, walls, write);
                assert_eq!(a, b, "{scheme:?} y pass");
            }
        }
    }

    #[test]
    fn blur_kernels_sum_to_one() {
        let grid = Grid::paper();
        let params = MotionParams {
            heading_noise: 0.7,
            position_noise: 0.4,
            ..MotionParams::default()
        };
        let kin = Kinematics::new(&grid, &params, 0.5).unwrap();
        let mut kernel = Vec::new();
        assert!(kin.heading_kernel(0.5, &mut kernel));
        assert_eq!(kernel.len(), 36);
        assert!((kernel.iter().sum::<f64>() - 1.0).abs() < 1e-15);
        // sigma 0.7 sqrt(0.5) = 0.495 rad = 2.84 bins: the centre bin holds
        // P(|Z| < 0.5/2.84) = 0.140.
        assert!((kernel[0] - 0.1397).abs() < 1e-3, "{}", kernel[0]);
        assert_eq!(
            kin.blur_radius(0.5),
            (4.0f64 * 0.4 * 0.5f64.sqrt()).ceil() as usize
        );
        let quiet = Kinematics::new(&grid, &MotionParams::default(), 0.5).unwrap();
        assert!(!quiet.heading_kernel(0.5, &mut kernel));
        assert_eq!(quiet.blur_radius(0.5), 0);
    }

    #[test]
    fn bad_parameters_are_refused_with_their_name() {
        let grid = Grid::paper();
        let bad = MotionParams {
            speed: -1.0,
            ..MotionParams::default()
        };
        assert!(matches!(
            build(&grid, &bad, 0.5),
            Err(ConfigError::OutOfRange {
                name: "motion.speed",
                ..
            })
        ));
        let bad = MotionParams {
            heading_noise: f64::NAN,
            ..MotionParams::default()
        };
        assert!(matches!(
            bad.validate(),
            Err(ConfigError::NotFinite {
                name: "motion.heading_noise",
                ..
            })
        ));
        assert!(matches!(
            build(&grid, &MotionParams::default(), 0.0),
            Err(ConfigError::NotPositive { name: "dt", .. })
        ));
        assert!(build(&grid, &MotionParams::default(), 0.5).is_ok());
    }
}

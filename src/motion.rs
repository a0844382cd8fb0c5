//! Prediction (eq. 2): the a-priori motion model and the Chapman-Kolmogorov step on the grid.
//!
//! Two models implement [`MotionModel`]:
//! - [`RoboFlagModel`], the paper's obstacles (section 5.1) as MODEL.md reads them: keep the
//!   heading with probability exp(-lambda*tau), else switch at a time inside the step and take a
//!   new heading from h(theta | x, y), the direction to a target uniform over R;
//! - [`ConstantVelocityModel`], constant speed along a heading that random-walks.
//!
//! Both move mass with one conservative remap per leg of motion ([`ShiftScheme`]): the shift
//! of a heading layer by a displacement of n + c cells along x, then along y, sends every cell's
//! mass to the two cells its shifted image overlaps, split by integrating a sub-cell
//! reconstruction of the mass over each overlap. Every cell gives away exactly its own mass, so
//! the remap conserves mass to rounding; a piece that would leave the field is kept in the wall
//! cell it would cross, so no mass is lost at walls or corners.
//!
//! The belief is windowed (see [`crate::belief`]): a step first grows the window by the step's
//! reach, one cell for the fractional split, and the blur radius, clipped to the field; then it
//! works on the window only, double-buffered, allocating nothing once the window stops growing.

use std::cell::RefCell;
use std::f64::consts::{FRAC_PI_2, PI, TAU};

use crate::belief::Belief;
use crate::error::ConfigError;
use crate::grid::{Grid, Window};

/// A-priori statistics of obstacle motion, applied to one belief at a time.
pub trait MotionModel: Send + Sync {
    /// Advances `belief` by `tau` seconds (0 < tau <= dt), conserving its mass; grows its window
    /// as the mass spreads and sets `belief.time += tau`.
    fn predict(&self, grid: &Grid, belief: &mut Belief, tau: f64);

    /// The farthest (m) any mass can travel in `tau` seconds (for support windows and tests).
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
            if !value.is_finite() {
                return Err(ConfigError::NotFinite { name, value });
            }
            if value < 0.0 {
                return Err(ConfigError::OutOfRange {
                    name,
                    value,
                    min: 0.0,
                    max: f64::INFINITY,
                });
            }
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
/// piece is negative, and each cell gives away exactly its mass.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShiftScheme {
    /// Mass uniform inside each cell: the pieces are (1 - c) m and c m. Per axis this is the
    /// straightforward bilinear split; it adds a numerical variance of c (1 - c) cell^2 per
    /// shift, which at the paper's 2.5 cells a step doubles a fresh detection's variance.
    Bilinear,
    /// Piecewise-linear mass with the monotonised-central limiter (van Leer): sharp on slopes,
    /// flat at a peak, never a new extremum.
    LinearLimited,
    /// Piecewise-parabolic mass (PPM, Colella and Woodward 1984) with fourth-order edge values
    /// and no monotonicity limiter, only the [0, m] clip: the sharpest of the three on smooth
    /// mass, including at its peak, where the limited schemes flatten.
    Parabolic,
}

/// The RoboFlag obstacle (paper section 5.1) without its target, as MODEL.md reads it.
///
/// One step of tau seconds (eq. 2): with p_s = 1 - exp(-lambda*tau),
/// - mass 1 - p_s keeps its heading theta and moves speed*tau along it;
/// - mass p_s switches at a time s inside the step: it moves speed*s on its old heading, takes a
///   new heading from h(theta | x, y) of the cell it has reached, and moves speed*(tau - s) on
///   that. MODEL.md's rule puts all of it at s = E[s | s < tau] ([`mean_switch_time`]); with
///   `switch_nodes` J > 1 the switch time is split into J intervals of equal probability, each
///   moved at its own conditional mean (J = 1 is MODEL.md's rule exactly).
///
/// h(theta | x, y) is the distribution of the direction from (x, y) to a point uniform over R:
/// the area of R inside each heading bin's wedge, over |R|, averaged over the cell
/// ([`heading_distribution`]); near a wall it has almost no mass pointing into the wall.
#[derive(Debug, Clone)]
pub struct RoboFlagModel {
    kin: Kinematics,
    switch_rate: f64,
    switch_nodes: usize,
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
            switch_nodes: 1,
            heading_table: heading_table(grid),
        })
    }

    /// The same model with another shift scheme (default [`ShiftScheme::Parabolic`]).
    pub fn with_shift(mut self, scheme: ShiftScheme) -> Self {
        self.kin.scheme = scheme;
        self
    }

    /// The same model with the switch time split into `nodes` intervals of equal probability
    /// (at least 1; default 1, MODEL.md's E[s | s < tau]).
    pub fn with_switch_nodes(mut self, nodes: usize) -> Self {
        self.switch_nodes = nodes.max(1);
        self
    }

    /// h(k | cell): the probability that the direction from cell (ix, iy) to a point uniform over
    /// R falls in heading bin k (sums to 1 over k).
    pub fn heading_probability(&self, k: usize, ix: usize, iy: usize) -> f64 {
        self.heading_table[(k * self.kin.ny + iy) * self.kin.nx + ix]
    }

    fn step(&self, grid: &Grid, belief: &mut Belief, tau: f64) {
        let kin = &self.kin;
        let window = kin.grow_window(grid, belief, tau);
        let n = window.cells();
        let bins = kin.bins;
        let p_keep = (-self.switch_rate * tau).exp();
        let p_switch = -(-self.switch_rate * tau).exp_m1();
        let nodes = self.switch_nodes;
        WORK.with(|work| {
            let work = &mut *work.borrow_mut();
            work.fit(window);
            let (mut cur, mut next) = belief.mass_and_scratch();
            next.fill(0.0);
            for k in 0..bins {
                let d = kin.displacement(k, kin.speed * tau);
                let src = &cur[k * n..(k + 1) * n];
                let dst = &mut next[k * n..(k + 1) * n];
                kin.shift_add(src, p_keep, d, dst, window, work);
            }
            if p_switch > 0.0 {
                for j in 0..nodes {
                    let s = switch_node(self.switch_rate, tau, nodes, j);
                    let weight = p_switch / nodes as f64;
                    // First leg: the switching mass moves s on its old heading...
                    let mut switched = std::mem::take(&mut work.switched);
                    switched.fill(0.0);
                    for k in 0..bins {
                        let d = kin.displacement(k, kin.speed * s);
                        let src = &cur[k * n..(k + 1) * n];
                        kin.shift_add(src, weight, d, &mut switched, window, work);
                    }
                    // ...takes a new heading from h(theta | x, y) where it is, and moves the
                    // rest of the step on that.
                    let mut redrawn = std::mem::take(&mut work.redrawn);
                    for k in 0..bins {
                        let h = &self.heading_table[k * kin.nx * kin.ny..];
                        for iy in 0..window.ny {
                            let row = (window.y0 + iy) * kin.nx + window.x0;
                            let h_row = &h[row..row + window.nx];
                            let out = &mut redrawn[iy * window.nx..(iy + 1) * window.nx];
                            let sw = &switched[iy * window.nx..(iy + 1) * window.nx];
                            for ((o, m), p) in out.iter_mut().zip(sw).zip(h_row) {
                                *o = m * p;
                            }
                        }
                        let d = kin.displacement(k, kin.speed * (tau - s));
                        let dst = &mut next[k * n..(k + 1) * n];
                        kin.shift_add(&redrawn, 1.0, d, dst, window, work);
                    }
                    work.switched = switched;
                    work.redrawn = redrawn;
                }
            }
            std::mem::swap(&mut cur, &mut next);
            let mut in_scratch = true;
            if kin.heading_blur(tau, work) {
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

impl MotionModel for RoboFlagModel {
    fn predict(&self, grid: &Grid, belief: &mut Belief, tau: f64) {
        self.kin.in_steps(grid, belief, tau, |b, t| self.step(grid, b, t));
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
        let window = kin.grow_window(grid, belief, tau);
        let n = window.cells();
        let bins = kin.bins;
        WORK.with(|work| {
            let work = &mut *work.borrow_mut();
            work.fit(window);
            let (mut cur, mut next) = belief.mass_and_scratch();
            let mut in_scratch = false;
            let blur = kin.heading_blur(0.5 * tau, work);
            if blur {
                heading_blur(cur, next, bins, &work.heading_kernel);
                in_scratch = !in_scratch;
                std::mem::swap(&mut cur, &mut next);
            }
            next.fill(0.0);
            for k in 0..bins {
                let d = kin.displacement(k, kin.speed * tau);
                let src = &cur[k * n..(k + 1) * n];
                let dst = &mut next[k * n..(k + 1) * n];
                kin.shift_add(src, 1.0, d, dst, window, work);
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
        self.kin.in_steps(grid, belief, tau, |b, t| self.step(grid, b, t));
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

/// The switch time of node `j` of `nodes`: [0, tau) is cut into `nodes` intervals that each hold
/// 1/nodes of the truncated exponential, and the node is its interval's conditional mean (by
/// memorylessness, a + E[s | s < b - a] on [a, b)). One node is E[s | s < tau].
fn switch_node(rate: f64, tau: f64, nodes: usize, j: usize) -> f64 {
    if nodes == 1 || rate * tau < 1e-12 {
        return if nodes == 1 {
            mean_switch_time(rate, tau)
        } else {
            tau * (j as f64 + 0.5) / nodes as f64
        };
    }
    let p = switch_probability(rate, tau);
    // Quantile of the exponential truncated to [0, tau): F^-1(u) = -ln(1 - u p) / rate.
    let quantile = |u: f64| -(-u * p).ln_1p() / rate;
    let a = quantile(j as f64 / nodes as f64);
    let b = if j + 1 == nodes {
        tau
    } else {
        quantile((j + 1) as f64 / nodes as f64)
    };
    a + mean_switch_time(rate, b - a)
}

/// h(theta | x, y) of [`RoboFlagModel`] for cell (ix, iy): entry k is the probability that the
/// direction from a point of the cell to a point uniform over R falls in heading bin k, averaged
/// over the cell. Computed exactly per point (the area of R inside the bin's wedge, over |R|)
/// and averaged over a g x g midpoint grid of the cell (g = 8 within three cells of a wall,
/// where h changes fastest, else 3).
pub fn heading_distribution(grid: &Grid, ix: usize, iy: usize) -> Vec<f64> {
    let mut out = vec![0.0; grid.heading_bins];
    let from_wall = ix.min(iy).min(grid.nx - 1 - ix).min(grid.ny - 1 - iy);
    let g = if from_wall < 3 { 8 } else { 3 };
    cell_heading_distribution(grid, ix, iy, g, &mut out);
    out
}

/// The g x g midpoint average over cell (ix, iy) of the exact per-point wedge probabilities.
fn cell_heading_distribution(grid: &Grid, ix: usize, iy: usize, g: usize, out: &mut [f64]) {
    let (length, width) = (grid.length(), grid.width());
    let res = grid.resolution;
    let d_theta = grid.d_theta();
    out.iter_mut().for_each(|o| *o = 0.0);
    for sy in 0..g {
        for sx in 0..g {
            let px = (ix as f64 + (sx as f64 + 0.5) / g as f64) * res;
            let py = (iy as f64 + (sy as f64 + 0.5) / g as f64) * res;
            let sweep = Sweep::new(px, py, length, width);
            // Bin k covers [(k - 0.5) d_theta, (k + 0.5) d_theta): bin 0 wraps through angle
            // 0, so its lower edge's cumulative area is taken one turn back.
            let mut lower = sweep.area_to(TAU - 0.5 * d_theta) - sweep.total;
            for (k, o) in out.iter_mut().enumerate() {
                let upper = sweep.area_to((k as f64 + 0.5) * d_theta);
                *o += upper - lower;
                lower = upper;
            }
        }
    }
    let total: f64 = out.iter().sum();
    out.iter_mut().for_each(|o| *o /= total);
}

/// h(k | cell) for every cell, `[k][iy][ix]` over the whole field.
fn heading_table(grid: &Grid) -> Vec<f64> {
    let (nx, ny) = (grid.nx, grid.ny);
    let mut table = vec![0.0; grid.cells()];
    for iy in 0..ny {
        for ix in 0..nx {
            let h = heading_distribution(grid, ix, iy);
            for (k, p) in h.into_iter().enumerate() {
                table[(k * ny + iy) * nx + ix] = p;
            }
        }
    }
    table
}

/// The area of the rectangle [0, length] x [0, width] swept by a ray from an inside point
/// (px, py) turning counter-clockwise from angle 0.
///
/// The ray at angle phi meets one wall; the part of R between angles a and b that lies in front
/// of a wall at perpendicular distance d, normal angle n, is the triangle area
/// int_a^b d^2 / (2 cos^2(phi - n)) dphi = d^2/2 (tan(b - n) - tan(a - n)).
/// The walls take turns at the corner angles, so the swept area is a sum of such terms.
#[derive(Debug, Clone, Copy)]
struct Sweep {
    /// Angles where the ray starts to meet each wall: right, top, left, bottom, right again.
    start: [f64; 5],
    /// Area swept up to each start angle.
    cum: [f64; 5],
    /// Perpendicular distance and normal angle of the wall met after each start.
    dist: [f64; 5],
    normal: [f64; 5],
    /// length * width.
    total: f64,
}

impl Sweep {
    fn new(px: f64, py: f64, length: f64, width: f64) -> Self {
        let (right, top, left, bottom) = (length - px, width - py, px, py);
        let start = [
            0.0,
            top.atan2(right),
            PI - top.atan2(left),
            PI + bottom.atan2(left),
            TAU - bottom.atan2(right),
        ];
        let dist = [right, top, left, bottom, right];
        let normal = [0.0, FRAC_PI_2, PI, 1.5 * PI, TAU];
        let mut sweep = Self {
            start,
            cum: [0.0; 5],
            dist,
            normal,
            total: length * width,
        };
        for i in 0..4 {
            sweep.cum[i + 1] = sweep.cum[i] + sweep.piece(i, start[i + 1]);
        }
        sweep
    }

    /// Area swept inside piece i from its start to angle phi.
    fn piece(&self, i: usize, phi: f64) -> f64 {
        let d = self.dist[i];
        if d == 0.0 {
            return 0.0;
        }
        0.5 * d * d * ((phi - self.normal[i]).tan() - (self.start[i] - self.normal[i]).tan())
    }

    /// Area swept from angle 0 to `phi` in [0, 2*pi].
    fn area_to(&self, phi: f64) -> f64 {
        let i = (1..5).rev().find(|&i| phi >= self.start[i]).unwrap_or(0);
        self.cum[i] + self.piece(i, phi)
    }

    /// Area inside the wedge of angles [lo, hi] (lo <= hi <= lo + 2*pi, any real angles).
    #[cfg(test)]
    fn wedge(&self, lo: f64, hi: f64) -> f64 {
        let unwrapped = |phi: f64| {
            let turns = (phi / TAU).floor();
            self.area_to(phi - turns * TAU) + turns * self.total
        };
        unwrapped(hi) - unwrapped(lo)
    }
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
        if !(tau > 0.0) || !tau.is_finite() {
            debug_assert!(tau == 0.0, "predict by tau = {tau}");
            return;
        }
        let steps = (tau / self.dt * (1.0 - 1e-12)).ceil().max(1.0) as usize;
        let sub = tau / steps as f64;
        for _ in 0..steps {
            step(belief, sub);
            belief.time += sub;
        }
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

    /// Grows the belief's window by the step's reach, one cell for the fractional split and the
    /// blur radius, clipped to the field; returns it.
    fn grow_window(&self, grid: &Grid, belief: &mut Belief, tau: f64) -> Window {
        let margin = self.margin(tau);
        let window = belief.window().grown(margin, grid);
        belief.grow_to(window);
        window
    }

    /// Cells a window grows by per step of `tau`: the reach speed*tau rounded up (one cell
    /// covers the fractional split of a leg; two legs add at most one more), plus the blur.
    fn margin(&self, tau: f64) -> usize {
        (self.speed * tau / self.resolution - 1e-9).ceil().max(0.0) as usize
            + 1
            + self.blur_radius(tau)
    }

    /// Displacement (cells, x and y) of a move of `distance` metres along bin k's heading.
    fn displacement(&self, k: usize, distance: f64) -> (f64, f64) {
        let (c, s) = self.directions[k];
        let scale = distance / self.resolution;
        (c * scale, s * scale)
    }

    /// dst += shift(scale * src) by `d` cells over `window`, x then y.
    fn shift_add(
        &self,
        src: &[f64],
        scale: f64,
        d: (f64, f64),
        dst: &mut [f64],
        window: Window,
        work: &mut Work,
    ) {
        let (nx, ny) = (window.nx, window.ny);
        let layer = &mut work.layer;
        layer.fill(0.0);
        let walls_x = (window.x0 == 0, window.x1() == self.nx);
        for iy in 0..ny {
            let row = iy * nx..(iy + 1) * nx;
            remap_row(
                &src[row.clone()],
                scale,
                d.0,
                self.scheme,
                &mut layer[row],
                walls_x,
            );
        }
        let walls_y = (window.y0 == 0, window.y1() == self.ny);
        remap_columns(layer, nx, ny, d.1, self.scheme, dst, &work.zeros, walls_y);
    }

    /// Builds the heading blur's kernel for `tau` seconds into `work`; false if there is none.
    fn heading_blur(&self, tau: f64, work: &mut Work) -> bool {
        let sigma = self.heading_noise * tau.sqrt() / self.d_theta;
        if sigma < 1e-6 {
            return false;
        }
        // Wrapped normal: each offset's bin-integrated weight folded modulo the bin count.
        let kernel = &mut work.heading_kernel;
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
        let n = window.cells();
        let layer = &mut work.layer;
        for m in mass.chunks_exact_mut(n) {
            layer.fill(0.0);
            for iy in 0..ny {
                for ix in 0..nx {
                    let v = m[iy * nx + ix];
                    if v == 0.0 {
                        continue;
                    }
                    for (j, w) in kernel.iter().enumerate() {
                        let t = (ix as isize + j as isize - r as isize).clamp(0, nx as isize - 1);
                        layer[iy * nx + t as usize] += v * w;
                    }
                }
            }
            m.fill(0.0);
            for iy in 0..ny {
                for (j, w) in kernel.iter().enumerate() {
                    let t = (iy as isize + j as isize - r as isize).clamp(0, ny as isize - 1);
                    let t = t as usize;
                    for ix in 0..nx {
                        m[t * nx + ix] += layer[iy * nx + ix] * w;
                    }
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

/// Mass of the right part, of length c, of a cell of mass m0 whose neighbours hold
/// m_{-2}, m_{-1}, m_{+1}, m_{+2}, under `scheme`'s reconstruction; clipped to [0, m0].
#[inline]
fn right_piece(scheme: ShiftScheme, s: [f64; 5], c: f64) -> f64 {
    let m = s[2];
    if m <= 0.0 {
        return 0.0;
    }
    let f = match scheme {
        ShiftScheme::Bilinear => c * m,
        ShiftScheme::LinearLimited => {
            // Profile m + sigma (xi - 1/2) on xi in [0, 1]: its integral over [1 - c, 1] is
            // c m + c (1 - c) sigma / 2.
            let (a, b) = (m - s[1], s[3] - m);
            let slope = if a * b <= 0.0 {
                0.0
            } else {
                let mag = (2.0 * a.abs()).min(2.0 * b.abs()).min(0.5 * (a + b).abs());
                mag.copysign(a)
            };
            c * m + 0.5 * c * (1.0 - c) * slope
        }
        ShiftScheme::Parabolic => {
            // Edge values from the cumulative mass interpolated by a cubic through four
            // neighbours: a_{i+1/2} = 7/12 (m_i + m_{i+1}) - 1/12 (m_{i-1} + m_{i+2}).
            let left = (7.0 * (s[1] + s[2]) - (s[0] + s[3])) / 12.0;
            let right = (7.0 * (s[2] + s[3]) - (s[1] + s[4])) / 12.0;
            // Parabola p(xi) = aL + xi (da + a6 (1 - xi)) with mean m (PPM); its integral over
            // [1 - c, 1] is c (aR - c/2 (da - (1 - 2c/3) a6)).
            let da = right - left;
            let a6 = 6.0 * (m - 0.5 * (left + right));
            c * (right - 0.5 * c * (da - (1.0 - 2.0 * c / 3.0) * a6))
        }
    };
    f.clamp(0.0, m)
}

/// dst += scale * row shifted by `d` cells. A piece that would land beyond the row's end stays
/// in the end cell; `walls` says which ends are field walls (elsewhere the window's margin
/// keeps every piece inside).
fn remap_row(row: &[f64], scale: f64, d: f64, scheme: ShiftScheme, dst: &mut [f64], walls: (bool, bool)) {
    let len = row.len() as isize;
    let (n, c) = split_shift(d);
    let at = |i: isize| if (0..len).contains(&i) { row[i as usize] } else { 0.0 };
    for i in 0..len {
        let m = row[i as usize];
        if m == 0.0 {
            continue;
        }
        let right = if c > 0.0 {
            right_piece(scheme, [at(i - 2), at(i - 1), m, at(i + 1), at(i + 2)], c)
        } else {
            0.0
        };
        let t = i + n;
        debug_assert!(
            (t >= 0 || walls.0) && ((t + (c > 0.0) as isize) < len || walls.1),
            "shift leaves the window"
        );
        dst[t.clamp(0, len - 1) as usize] += scale * (m - right);
        if right > 0.0 {
            dst[(t + 1).clamp(0, len - 1) as usize] += scale * right;
        }
    }
}

/// dst += layer (nx by ny, rows of nx) shifted by `d` cells along y; pieces beyond the first or
/// last row stay there.
#[allow(clippy::too_many_arguments)]
fn remap_columns(
    layer: &[f64],
    nx: usize,
    ny: usize,
    d: f64,
    scheme: ShiftScheme,
    dst: &mut [f64],
    zeros: &[f64],
    walls: (bool, bool),
) {
    let len = ny as isize;
    let (n, c) = split_shift(d);
    let row = |i: isize| -> &[f64] {
        if (0..len).contains(&i) {
            &layer[i as usize * nx..(i as usize + 1) * nx]
        } else {
            &zeros[..nx]
        }
    };
    for iy in 0..len {
        let t = iy + n;
        let src = row(iy);
        if src.iter().all(|&m| m == 0.0) {
            continue;
        }
        debug_assert!(
            (t >= 0 || walls.0) && ((t + (c > 0.0) as isize) < len || walls.1),
            "shift leaves the window"
        );
        let t0 = t.clamp(0, len - 1) as usize;
        let t1 = (t + 1).clamp(0, len - 1) as usize;
        if c == 0.0 {
            let out = &mut dst[t0 * nx..(t0 + 1) * nx];
            out.iter_mut().zip(src).for_each(|(o, m)| *o += m);
            continue;
        }
        let (m2, m1, p1, p2) = (row(iy - 2), row(iy - 1), row(iy + 1), row(iy + 2));
        for ix in 0..nx {
            let m = src[ix];
            if m == 0.0 {
                continue;
            }
            let right = right_piece(scheme, [m2[ix], m1[ix], m, p1[ix], p2[ix]], c);
            dst[t0 * nx + ix] += m - right;
            dst[t1 * nx + ix] += right;
        }
    }
}

/// Per-thread work buffers, so a step allocates nothing once the window stops growing (the
/// model is shared between beliefs and threads, `&self`).
#[derive(Debug, Default)]
struct Work {
    /// One layer: the x-pass's output, the blur's intermediate.
    layer: Vec<f64>,
    /// The switching mass after its first leg, summed over headings.
    switched: Vec<f64>,
    /// That mass times h(k | cell).
    redrawn: Vec<f64>,
    /// A row of zeros (the mass beyond the window).
    zeros: Vec<f64>,
    position_kernel: Vec<f64>,
    heading_kernel: Vec<f64>,
}

impl Work {
    /// Sizes the buffers for `window` (grows only).
    fn fit(&mut self, window: Window) {
        let n = window.cells();
        for buffer in [&mut self.layer, &mut self.switched, &mut self.redrawn] {
            if buffer.len() != n {
                buffer.resize(n, 0.0);
            }
        }
        if self.zeros.len() < window.nx {
            self.zeros.resize(window.nx, 0.0);
        }
    }
}

thread_local! {
    static WORK: RefCell<Work> = RefCell::new(Work::default());
}

/// P(a < Z < b) for Z ~ N(0, sigma^2).
fn normal_interval(a: f64, b: f64, sigma: f64) -> f64 {
    let s = sigma * std::f64::consts::SQRT_2;
    0.5 * (erf(b / s) - erf(a / s))
}

/// The error function to about 1e-15, from the series
/// erf(x) = 2/sqrt(pi) e^(-x^2) sum_n 2^n x^(2n+1) / (1 * 3 * ... * (2n+1)),
/// whose terms are all positive (no cancellation); |erf(x)| rounds to 1 beyond |x| = 6
/// (1 - erf(6) = 2e-17).
fn erf(x: f64) -> f64 {
    let a = x.abs();
    if a >= 6.0 {
        return 1.0f64.copysign(x);
    }
    let x2 = a * a;
    let mut term = a;
    let mut sum = a;
    let mut n = 0.0;
    while term > sum * 1e-17 {
        n += 1.0;
        term *= 2.0 * x2 / (2.0 * n + 1.0);
        sum += term;
    }
    (2.0 / PI.sqrt() * (-x2).exp() * sum).copysign(x)
}

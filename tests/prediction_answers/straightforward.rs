//! The straightforward implementation of prediction (eq. 2) that the engine in `src/motion/`
//! replaced (commit 3972c9a's `src/motion.rs`), kept here as the reference it is checked
//! against: every heading layer of every move remapped whole, one row and one column at a time,
//! each piece computed from its own formula (PPM from its edge values, not from taps), the
//! fix-up applied to the pieces and each part added to its cell, no skipping of empty cells, no
//! vector builds. Only the step's inputs are taken from the library: h(theta | x, y) (the
//! model's table, `RoboFlagModel::heading_probability`), the switch times and the normal's mass.
//! What it computes follows the model: since the switching shares of a heading and of its mirror
//! pi - theta take one y shift together (docs/MODEL.md, "The shift"), so do they here.
//!
//! It implements the library's `MotionModel`, ignoring the workspace.

use probmap::motion::{
    mean_first_of_several, mean_switch_time, switch_probability, MotionModel, MotionParams,
    RoboFlagModel, ShiftScheme, SwitchTiming, Workspace,
};
use probmap::{Belief, Cell, Grid, Window};

/// Which model the reference runs.
#[derive(Debug, Clone, Copy)]
pub enum Kind {
    /// The RoboFlag model with its switch timing.
    RoboFlag(SwitchTiming),
    /// The constant-velocity model.
    ConstantVelocity,
}

/// The straightforward model of `kind`.
pub struct Straightforward {
    kind: Kind,
    nx: usize,
    ny: usize,
    bins: usize,
    resolution: f64,
    d_theta: f64,
    dt: f64,
    speed: f64,
    switch_rate: f64,
    position_noise: f64,
    heading_noise: f64,
    scheme: ShiftScheme,
    /// h(k | cell), `[k][iy][ix]`, read from the library's model.
    heading_table: Vec<f64>,
}

impl Straightforward {
    /// The model of `kind` for `grid` with `params`, stepping at most `dt` seconds.
    pub fn new(
        grid: &Grid,
        params: &MotionParams,
        dt: f64,
        kind: Kind,
        scheme: ShiftScheme,
    ) -> Self {
        let library = RoboFlagModel::new(grid, params, dt).expect("valid parameters");
        let mut heading_table = Vec::with_capacity(grid.cells());
        for k in 0..grid.heading_bins {
            for iy in 0..grid.ny {
                for ix in 0..grid.nx {
                    heading_table.push(library.heading_probability(k, Cell::new(ix, iy)));
                }
            }
        }
        let kind = match kind {
            Kind::RoboFlag(SwitchTiming::Refined { nodes }) => {
                Kind::RoboFlag(SwitchTiming::Refined {
                    nodes: nodes.max(1),
                })
            }
            k => k,
        };
        Self {
            kind,
            nx: grid.nx,
            ny: grid.ny,
            bins: grid.heading_bins,
            resolution: grid.resolution,
            d_theta: grid.d_theta(),
            dt,
            speed: params.speed,
            switch_rate: params.switch_rate,
            position_noise: params.position_noise,
            heading_noise: params.heading_noise,
            scheme,
            heading_table,
        }
    }

    /// The switching mass's paths through a step of `tau`: (weight, legs).
    fn switch_paths(&self, tau: f64) -> Vec<(f64, Vec<f64>)> {
        let (rate, x) = (self.switch_rate, self.switch_rate * tau);
        if x <= 0.0 {
            return Vec::new();
        }
        match self.kind {
            Kind::RoboFlag(SwitchTiming::Refined { nodes }) => {
                let once = x * (-x).exp();
                let more = if x < 1e-3 {
                    x * x * (0.5 - x / 3.0 + x * x / 8.0)
                } else {
                    -(-x).exp_m1() - once
                };
                let mut paths: Vec<(f64, Vec<f64>)> = (0..nodes)
                    .map(|j| {
                        let s = tau * (j as f64 + 0.5) / nodes as f64;
                        (once / nodes as f64, vec![s, tau - s])
                    })
                    .collect();
                let first = mean_first_of_several(rate, tau);
                paths.push((more, vec![first, tau - 2.0 * first, first]));
                paths
            }
            _ => {
                let s = mean_switch_time(rate, tau);
                vec![(switch_probability(rate, tau), vec![s, tau - s])]
            }
        }
    }

    fn blur_radius(&self, tau: f64) -> usize {
        let sigma = self.position_noise * tau.sqrt() / self.resolution;
        if sigma < 1e-6 {
            0
        } else {
            (4.0 * sigma).ceil() as usize
        }
    }

    fn grow_window(&self, grid: &Grid, belief: &mut Belief, tau: f64, legs: usize) -> Window {
        let margin = (self.speed * tau / self.resolution - 1e-9).ceil().max(0.0) as usize
            + legs.saturating_sub(1).max(1)
            + self.blur_radius(tau);
        let window = belief.window().grown(margin, grid);
        belief.grow_to(window);
        window
    }

    /// The bin of heading pi - theta_k: (bins/2 - k) mod bins, k itself when the bin count is
    /// odd (pi - theta_k between two bins).
    fn mirror(&self, k: usize) -> usize {
        if self.bins % 2 == 1 {
            k
        } else {
            (self.bins + self.bins / 2 - k) % self.bins
        }
    }

    /// The displacement of bin k's move, its y from the sin of the lower of k and its mirror
    /// (the same for both).
    fn displacement(&self, k: usize, distance: f64, grid: &Grid) -> (f64, f64) {
        let c = grid.bin_heading(k).cos();
        let s = grid.bin_heading(k.min(self.mirror(k))).sin();
        let scale = distance / self.resolution;
        (c * scale, s * scale)
    }

    /// scale * src shifted by `dx` cells along x, over `window`.
    fn shift_rows(&self, src: &[f64], scale: f64, dx: f64, window: Window) -> Vec<f64> {
        let nx = window.nx;
        let mut layer = vec![0.0; window.cells()];
        for iy in 0..window.ny {
            let row = iy * nx..(iy + 1) * nx;
            remap_row(&src[row.clone()], scale, dx, self.scheme, &mut layer[row]);
        }
        layer
    }

    /// dst += shift(scale * src) by `d` cells over `window`, x then y.
    fn shift_add(&self, src: &[f64], scale: f64, d: (f64, f64), dst: &mut [f64], window: Window) {
        if src.iter().all(|&m| m == 0.0) {
            return;
        }
        let layer = self.shift_rows(src, scale, d.0, window);
        remap_columns(&layer, window.nx, window.ny, d.1, self.scheme, dst);
    }

    fn heading_kernel(&self, tau: f64) -> Option<Vec<f64>> {
        let sigma = self.heading_noise * tau.sqrt() / self.d_theta;
        if sigma < 1e-6 {
            return None;
        }
        let mut kernel = vec![0.0; self.bins];
        let r = (6.0 * sigma).ceil() as isize;
        for j in -r..=r {
            let w = normal_interval(j as f64 - 0.5, j as f64 + 0.5, sigma);
            kernel[j.rem_euclid(self.bins as isize) as usize] += w;
        }
        let total: f64 = kernel.iter().sum();
        kernel.iter_mut().for_each(|w| *w /= total);
        Some(kernel)
    }

    fn position_blur(&self, mass: &mut [f64], window: Window, tau: f64) {
        let r = self.blur_radius(tau);
        if r == 0 {
            return;
        }
        let sigma = self.position_noise * tau.sqrt() / self.resolution;
        let mut kernel: Vec<f64> = (-(r as isize)..=r as isize)
            .map(|j| normal_interval(j as f64 - 0.5, j as f64 + 0.5, sigma))
            .collect();
        let total: f64 = kernel.iter().sum();
        kernel.iter_mut().for_each(|w| *w /= total);
        let (nx, ny) = (window.nx, window.ny);
        let mut layer = vec![0.0; window.cells()];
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

    fn roboflag_step(&self, grid: &Grid, belief: &mut Belief, tau: f64) {
        let paths = self.switch_paths(tau);
        let legs = paths.iter().map(|p| p.1.len()).max().unwrap_or(1);
        let window = self.grow_window(grid, belief, tau, legs);
        let n = window.cells();
        let cur = belief.mass().to_vec();
        let mut next = vec![0.0; cur.len()];
        let p_keep = (-self.switch_rate * tau).exp();
        for k in 0..self.bins {
            let d = self.displacement(k, self.speed * tau, grid);
            let (src, dst) = (&cur[k * n..(k + 1) * n], &mut next[k * n..(k + 1) * n]);
            self.shift_add(src, p_keep, d, dst, window);
        }
        for (weight, legs) in &paths {
            // First leg on the old heading, pooled where it arrives: a heading and its mirror
            // pi - theta (the same y shift) added after their x shifts, and shifted along y
            // together.
            let mut switched = vec![0.0; n];
            for k in (0..self.bins).filter(|&k| self.mirror(k) >= k) {
                let (m, leg) = (self.mirror(k), self.speed * legs[0]);
                let d = self.displacement(k, leg, grid);
                let mut layer = self.shift_rows(&cur[k * n..(k + 1) * n], *weight, d.0, window);
                if m != k {
                    let dx = self.displacement(m, leg, grid).0;
                    let other = self.shift_rows(&cur[m * n..(m + 1) * n], *weight, dx, window);
                    layer.iter_mut().zip(&other).for_each(|(a, b)| *a += b);
                }
                remap_columns(
                    &layer,
                    window.nx,
                    window.ny,
                    d.1,
                    self.scheme,
                    &mut switched,
                );
            }
            // Every later leg: a new heading from h where the mass is, and its move.
            for (i, &leg) in legs.iter().enumerate().skip(1) {
                let last = i + 1 == legs.len();
                let mut spare = vec![0.0; n];
                for k in 0..self.bins {
                    let redrawn = self.times_heading_probability(&switched, k, window);
                    let d = self.displacement(k, self.speed * leg, grid);
                    let dst = if last {
                        &mut next[k * n..(k + 1) * n]
                    } else {
                        &mut spare[..]
                    };
                    self.shift_add(&redrawn, 1.0, d, dst, window);
                }
                if !last {
                    switched = spare;
                }
            }
        }
        if let Some(kernel) = self.heading_kernel(tau) {
            next = heading_blur(&next, self.bins, &kernel);
        }
        self.position_blur(&mut next, window, tau);
        belief.mass_mut().copy_from_slice(&next);
    }

    /// mass * h(k | cell) over `window`.
    fn times_heading_probability(&self, mass: &[f64], k: usize, window: Window) -> Vec<f64> {
        let (nx, ny) = (self.nx, self.ny);
        let h = &self.heading_table[k * nx * ny..(k + 1) * nx * ny];
        let mut out = vec![0.0; window.cells()];
        for iy in 0..window.ny {
            let row = (window.y0 + iy) * nx + window.x0;
            let local = iy * window.nx..(iy + 1) * window.nx;
            let h_row = &h[row..row + window.nx];
            for ((o, m), p) in out[local.clone()].iter_mut().zip(&mass[local]).zip(h_row) {
                *o = m * p;
            }
        }
        out
    }

    fn constant_velocity_step(&self, grid: &Grid, belief: &mut Belief, tau: f64) {
        let window = self.grow_window(grid, belief, tau, 1);
        let n = window.cells();
        let mut cur = belief.mass().to_vec();
        let kernel = self.heading_kernel(0.5 * tau);
        if let Some(kernel) = &kernel {
            cur = heading_blur(&cur, self.bins, kernel);
        }
        let mut next = vec![0.0; cur.len()];
        for k in 0..self.bins {
            let d = self.displacement(k, self.speed * tau, grid);
            let (src, dst) = (&cur[k * n..(k + 1) * n], &mut next[k * n..(k + 1) * n]);
            self.shift_add(src, 1.0, d, dst, window);
        }
        if let Some(kernel) = &kernel {
            next = heading_blur(&next, self.bins, kernel);
        }
        self.position_blur(&mut next, window, tau);
        belief.mass_mut().copy_from_slice(&next);
    }
}

impl MotionModel for Straightforward {
    fn predict(&self, grid: &Grid, belief: &mut Belief, tau: f64, _work: &mut Workspace) {
        if tau.is_nan() || tau <= 0.0 || tau.is_infinite() {
            return;
        }
        let steps = (tau / self.dt * (1.0 - 1e-12)).ceil().max(1.0) as usize;
        let sub = tau / steps as f64;
        let start = belief.time;
        for _ in 0..steps {
            match self.kind {
                Kind::RoboFlag(_) => self.roboflag_step(grid, belief, sub),
                Kind::ConstantVelocity => self.constant_velocity_step(grid, belief, sub),
            }
        }
        belief.time = start + tau;
    }

    fn reach(&self, tau: f64) -> f64 {
        self.speed * tau.max(0.0)
    }
}

/// dst_k = sum_j kernel[j] src_{(k - j) mod K}.
fn heading_blur(src: &[f64], bins: usize, kernel: &[f64]) -> Vec<f64> {
    let n = src.len() / bins;
    let mut dst = vec![0.0; src.len()];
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
    dst
}

fn normal_interval(a: f64, b: f64, sigma: f64) -> f64 {
    probmap::sensor::normal_mass(a / sigma, b / sigma)
}

/// n + c with 0 <= c < 1, c within 1e-9 of a whole cell snapped.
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

/// The right part's mass, for a fractional shift c, of every cell of one line, clipped to
/// [0, m]; the line's cells shifted by -2..=2 are given as whole slices.
fn right_pieces(scheme: ShiftScheme, c: f64, cells: [&[f64]; 5], out: &mut [f64]) {
    let [minus2, minus1, mid, plus1, plus2] = cells;
    match scheme {
        ShiftScheme::Bilinear => {
            for (o, m) in out.iter_mut().zip(mid) {
                *o = c * m;
            }
        }
        ShiftScheme::LinearLimited => {
            // Profile m + sigma (xi - 1/2): over [1 - c, 1] it holds c m + c (1 - c) sigma / 2.
            let k = 0.5 * c * (1.0 - c);
            for (((o, &m), &a), &b) in out.iter_mut().zip(mid).zip(minus1).zip(plus1) {
                let (dl, dr) = (m - a, b - m);
                let slope = if dl * dr <= 0.0 {
                    0.0
                } else {
                    (2.0 * dl.abs())
                        .min(2.0 * dr.abs())
                        .min(0.5 * (dl + dr).abs())
                        .copysign(dl)
                };
                *o = (c * m + k * slope).clamp(0.0, m);
            }
        }
        ShiftScheme::Parabolic => {
            // Edge values a_{i+1/2} = 7/12 (m_i + m_{i+1}) - 1/12 (m_{i-1} + m_{i+2}); the
            // parabola with mean m holds c (aR - c/2 (da - (1 - 2c/3) a6)) over [1 - c, 1].
            let (k1, k2) = (0.5 * c, 1.0 - 2.0 * c / 3.0);
            for i in 0..out.len() {
                let m = mid[i];
                let left = (7.0 * (minus1[i] + m) - (minus2[i] + plus1[i])) / 12.0;
                let right = (7.0 * (m + plus1[i]) - (minus1[i] + plus2[i])) / 12.0;
                let da = right - left;
                let a6 = 6.0 * m - 3.0 * (left + right);
                out[i] = (c * (right - k1 * (da - k2 * a6))).clamp(0.0, m.max(0.0));
            }
        }
    }
}

/// (up, down): the fix-up that makes a line's pieces sum to c times its mass.
fn restore_first_moment(c: f64, mass: f64, pieces: f64) -> (f64, f64) {
    let deficit = c * mass - pieces;
    if deficit > 0.0 {
        (deficit / (mass - pieces), 0.0)
    } else if deficit < 0.0 {
        (0.0, deficit / pieces)
    } else {
        (0.0, 0.0)
    }
}

/// dst[clamp(i + offset)] += scale * src[i].
fn add_shifted(dst: &mut [f64], src: &[f64], offset: isize, scale: f64) {
    let len = dst.len() as isize;
    let lo = (-offset).clamp(0, len) as usize;
    let hi = (len - offset).clamp(0, len) as usize;
    if lo < hi {
        let to = &mut dst[(lo as isize + offset) as usize..(hi as isize + offset) as usize];
        for (d, s) in to.iter_mut().zip(&src[lo..hi]) {
            *d += scale * s;
        }
    }
    let below: f64 = src[..lo].iter().sum();
    if below != 0.0 {
        dst[0] += scale * below;
    }
    let above: f64 = src[hi..].iter().sum();
    if above != 0.0 {
        dst[len as usize - 1] += scale * above;
    }
}

/// dst += scale * row shifted by `d` cells; what would land beyond an end stays in it.
fn remap_row(row: &[f64], scale: f64, d: f64, scheme: ShiftScheme, dst: &mut [f64]) {
    let len = row.len();
    let (n, c) = split_shift(d);
    if c == 0.0 {
        add_shifted(dst, row, n, scale);
        return;
    }
    let mut p = vec![0.0, 0.0];
    p.extend_from_slice(row);
    p.extend_from_slice(&[0.0, 0.0]);
    let mut right = vec![0.0; len];
    let cells = [
        &p[0..len],
        &p[1..len + 1],
        &p[2..len + 2],
        &p[3..len + 3],
        &p[4..len + 4],
    ];
    right_pieces(scheme, c, cells, &mut right);
    let mass: f64 = row.iter().sum();
    let pieces: f64 = right.iter().sum();
    let (up, down) = restore_first_moment(c, mass, pieces);
    let mut left = vec![0.0; len];
    for ((l, &m), r) in left.iter_mut().zip(row).zip(right.iter_mut()) {
        *r += up * (m - *r) + down * *r;
        *l = m - *r;
    }
    add_shifted(dst, &left, n, scale);
    add_shifted(dst, &right, n + 1, scale);
}

/// dst += layer (`ny` rows of `nx`) shifted by `d` cells along y.
fn remap_columns(
    layer: &[f64],
    nx: usize,
    ny: usize,
    d: f64,
    scheme: ShiftScheme,
    dst: &mut [f64],
) {
    let len = ny as isize;
    let (n, c) = split_shift(d);
    let zeros = vec![0.0; nx];
    let row = |i: isize| -> &[f64] {
        if (0..len).contains(&i) {
            &layer[i as usize * nx..(i as usize + 1) * nx]
        } else {
            &zeros
        }
    };
    if c == 0.0 {
        for iy in 0..len {
            let t0 = (iy + n).clamp(0, len - 1) as usize;
            let out = &mut dst[t0 * nx..(t0 + 1) * nx];
            out.iter_mut().zip(row(iy)).for_each(|(o, m)| *o += m);
        }
        return;
    }
    let mut pieces = vec![0.0; nx * ny];
    let (mut column_mass, mut column_pieces) = (vec![0.0; nx], vec![0.0; nx]);
    for iy in 0..len {
        let i = iy as usize;
        let out = &mut pieces[i * nx..(i + 1) * nx];
        let cells = [row(iy - 2), row(iy - 1), row(iy), row(iy + 1), row(iy + 2)];
        right_pieces(scheme, c, cells, out);
        column_mass
            .iter_mut()
            .zip(row(iy))
            .for_each(|(a, m)| *a += m);
        column_pieces
            .iter_mut()
            .zip(out.iter())
            .for_each(|(a, f)| *a += f);
    }
    let fixes: Vec<(f64, f64)> = column_mass
        .iter()
        .zip(&column_pieces)
        .map(|(&m, &f)| restore_first_moment(c, m, f))
        .collect();
    for iy in 0..len {
        let src = row(iy);
        let t0 = (iy + n).clamp(0, len - 1) as usize;
        let t1 = (iy + n + 1).clamp(0, len - 1) as usize;
        let i = iy as usize;
        let pieces = &mut pieces[i * nx..(i + 1) * nx];
        for ((f, &m), &(up, down)) in pieces.iter_mut().zip(src).zip(&fixes) {
            *f += up * (m - *f) + down * *f;
        }
        let out = &mut dst[t0 * nx..(t0 + 1) * nx];
        for ((o, m), f) in out.iter_mut().zip(src).zip(pieces.iter()) {
            *o += m - f;
        }
        let out = &mut dst[t1 * nx..(t1 + 1) * nx];
        for (o, f) in out.iter_mut().zip(pieces.iter()) {
            *o += f;
        }
    }
}

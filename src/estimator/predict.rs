//! Prediction to a stamp (eq. 2), the support trimming and coarsening after each step, and the
//! long-run belief for long jumps.

use std::sync::Arc;

use rayon::prelude::*;

use super::{worth_splitting, Estimator, Track};
use crate::belief::Belief;
use crate::grid::{Grid, Level, Window};

/// Prediction steps shorter than this (s) only advance the clock: they would move no mass.
const MIN_STEP: f64 = 1e-9;

/// The long-run belief is taken as reached when one step of dt changes it by less than this in
/// total variation (at the paper's scale the change then shrinks by about a fifth a step, so
/// what is left to pi is a few times this).
const LONG_RUN_TOLERANCE: f64 = 1e-12;

impl Estimator {
    /// The model's long-run belief pi over the whole field: where an obstacle of D is believed
    /// to be after a jump longer than `max_prediction_horizon` (see the module docs).
    ///
    /// Computed once, on first need, by predicting the uniform belief in steps of dt until one
    /// step changes it by less than 1e-12 in total variation, or for at most twice
    /// `max_prediction_horizon`: at the paper's scale 134 steps, 0.6 s on this machine. It is
    /// held at the coarse level when there is one: on a 400 x 400 field of 0.25 m, 72 bins, the
    /// 240 steps of the default cap (120 s) on 1 m cells and 36 bins take 0.9 s here (160 s at
    /// the field's level, the last step changing it by 2.8e-11). Call it at start to take that
    /// cost before the first tick.
    pub fn long_run_belief(&mut self) -> &Belief {
        if self.long_run.is_none() {
            let (grid, motion, level) = match &self.coarse {
                Some(c) => (&c.grid, &c.motion, c.level),
                None => (&self.config.grid, &self.motion, Level::FINE),
            };
            let dt = self.config.dt;
            let max_steps = (2.0 * self.config.tuning.max_prediction_horizon / dt)
                .ceil()
                .max(1.0) as usize;
            let mut belief = Belief::uniform_at(&self.config.grid, level, 0.0);
            let mut previous = Vec::with_capacity(belief.mass().len());
            for _ in 0..max_steps {
                previous.clear();
                previous.extend_from_slice(belief.mass());
                motion.predict(grid, &mut belief, dt);
                self.stats.prediction_steps += 1;
                // The uniform belief's window is the field, and stays it: cell by cell.
                let change: f64 = belief
                    .mass()
                    .iter()
                    .zip(&previous)
                    .map(|(b, p)| (b - p).abs())
                    .sum();
                if 0.5 * change < LONG_RUN_TOLERANCE {
                    break;
                }
            }
            self.long_run = Some(Arc::new(belief));
        }
        self.long_run.as_deref().expect("computed above")
    }

    /// Predicts every belief to `t` in steps of at most dt; earlier `t` does nothing.
    ///
    /// The steps are dt long but the last, which is what remains (a step under 1 ns only moves
    /// the clock); each is followed by the support trimming of the module docs. A jump longer
    /// than `max_prediction_horizon` makes every belief the long-run belief instead. D^c needs
    /// no prediction: its obstacles stay uniform. A non-finite `t` does nothing.
    pub fn predict_to(&mut self, t: f64) {
        if !t.is_finite() || t <= self.time {
            return;
        }
        let jump = t - self.time;
        if jump > self.config.tuning.max_prediction_horizon {
            if !self.tracks.is_empty() {
                self.long_run_belief();
                let long_run = self.long_run.clone().expect("computed above");
                for track in &mut self.tracks {
                    track.belief.clone_from(&long_run);
                }
                self.stats.long_run_jumps += 1;
            }
        } else {
            let dt = self.config.dt;
            let mut remaining = jump;
            while remaining >= MIN_STEP {
                let tau = remaining.min(dt);
                self.predict_step(tau);
                remaining -= tau;
            }
        }
        // Set the clock exactly, not as a sum of steps that rounds.
        self.time = t;
        for track in &mut self.tracks {
            track.belief.time = t;
        }
    }

    /// One prediction step of `tau` (s) of every belief, each followed by its support trimming
    /// and, for a fine belief spread enough, its coarsening. Each belief is predicted by the
    /// model of its own level.
    fn predict_step(&mut self, tau: f64) {
        let cells: usize = self.tracks.iter().map(|t| t.belief.mass().len()).sum();
        let parallel = worth_splitting(cells, self.config.tuning.parallel_min_cells);
        let (grid, motion, epsilon) = (
            &self.config.grid,
            self.motion.as_ref(),
            self.config.tuning.support_epsilon,
        );
        let coarse = self.coarse.as_ref();
        let spread = coarse.map(|c| self.config.tuning.coarsen_spread * c.grid.resolution);
        let trimmed = &mut self.work.trimmed;
        trimmed.clear();
        trimmed.resize(self.tracks.len(), None);
        let step = |(track, trimmed): (&mut Track, &mut Option<f64>)| -> bool {
            let belief = &mut track.belief;
            let fine = belief.level().is_fine();
            let (own_grid, own_motion) = match coarse {
                Some(c) if !fine => (&c.grid, c.motion.as_ref()),
                _ => (grid, motion),
            };
            own_motion.predict(own_grid, belief, tau);
            *trimmed = trim_support(belief, epsilon);
            match (coarse, spread) {
                (Some(c), Some(spread)) if fine && spread_at_least(belief, grid, spread) => {
                    *belief = belief.coarsened(c.level);
                    true
                }
                _ => false,
            }
        };
        let coarsened = if parallel {
            self.tracks
                .par_iter_mut()
                .zip(trimmed.par_iter_mut())
                .map(step)
                .filter(|&c| c)
                .count()
        } else {
            self.tracks
                .iter_mut()
                .zip(trimmed.iter_mut())
                .map(step)
                .filter(|&c| c)
                .count()
        };
        self.stats.coarsened += coarsened as u64;
        // In track order, whatever thread trimmed what: the sums are the serial ones.
        for (track, &mass) in self.tracks.iter().zip(trimmed.iter()) {
            if let Some(mass) = mass {
                self.trimmed[track.id - 1] += mass;
                self.stats.trimmed_mass += mass;
                self.stats.support_trims += 1;
            }
        }
        self.stats.prediction_steps += self.tracks.len() as u64;
    }
}

/// Which edge line of a window.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Edge {
    Bottom,
    Top,
    Left,
    Right,
}

/// Support trimming (see the module docs): drops edge rows and columns of `belief`'s window,
/// lightest first, while the mass dropped stays at most `budget`, and renormalises. Returns the
/// mass dropped (a share of the belief's mass before), or `None` when the window is kept.
///
/// Each candidate line's mass is summed only until it exceeds what is left of the budget, so a
/// belief with mass on its edges (every belief that has spread to the walls) costs a few reads
/// per heading layer.
fn trim_support(belief: &mut Belief, budget: f64) -> Option<f64> {
    if budget <= 0.0 {
        return None;
    }
    let window = belief.window();
    let (nx, layer) = (window.nx, window.cells());
    let bins = belief.heading_bins();
    let mass = belief.mass();
    // Mass of the line at `edge` of the extent [x0, x1) x [y0, y1) (window-local), or `None`
    // once it exceeds `limit`.
    let line = |edge: Edge, (x0, x1, y0, y1): (usize, usize, usize, usize), limit: f64| {
        let mut sum = 0.0;
        for k in 0..bins {
            let layer = &mass[k * layer..(k + 1) * layer];
            sum += match edge {
                Edge::Bottom | Edge::Top => {
                    let iy = if edge == Edge::Bottom { y0 } else { y1 - 1 };
                    layer[iy * nx + x0..iy * nx + x1].iter().sum::<f64>()
                }
                Edge::Left | Edge::Right => {
                    let ix = if edge == Edge::Left { x0 } else { x1 - 1 };
                    (y0..y1).map(|iy| layer[iy * nx + ix]).sum::<f64>()
                }
            };
            if sum > limit {
                return None;
            }
        }
        Some(sum)
    };
    let mut extent = (0, nx, 0, window.ny);
    let mut dropped = 0.0;
    loop {
        let left = budget - dropped;
        let (x0, x1, y0, y1) = extent;
        let mut edges = [None; 4];
        if y1 - y0 > 1 {
            edges[0] = line(Edge::Bottom, extent, left).map(|m| (Edge::Bottom, m));
            edges[1] = line(Edge::Top, extent, left).map(|m| (Edge::Top, m));
        }
        if x1 - x0 > 1 {
            edges[2] = line(Edge::Left, extent, left).map(|m| (Edge::Left, m));
            edges[3] = line(Edge::Right, extent, left).map(|m| (Edge::Right, m));
        }
        // The lightest; the first in the order above on a tie.
        let Some((edge, m)) =
            edges
                .into_iter()
                .flatten()
                .fold(None, |best: Option<(Edge, f64)>, e| match best {
                    Some(b) if b.1 <= e.1 => Some(b),
                    _ => Some(e),
                })
        else {
            break;
        };
        dropped += m;
        match edge {
            Edge::Bottom => extent.2 += 1,
            Edge::Top => extent.3 -= 1,
            Edge::Left => extent.0 += 1,
            Edge::Right => extent.1 -= 1,
        }
    }
    let (x0, x1, y0, y1) = extent;
    if (x0, x1, y0, y1) == (0, nx, 0, window.ny) {
        return None;
    }
    let kept = Window {
        x0: window.x0 + x0,
        y0: window.y0 + y0,
        nx: x1 - x0,
        ny: y1 - y0,
    };
    // Refused (belief untouched) only if nothing would be left, which a budget below the
    // belief's mass rules out; then nothing was dropped.
    belief.restrict_to(kept).ok().map(|()| dropped)
}

/// Whether `belief`'s position spreads at least `spread` (m, a standard deviation) along its
/// narrower principal axis. A window narrower than twice that cannot (no distribution on an
/// interval of length a has a deviation above a/2), so most fresh beliefs cost no moments.
fn spread_at_least(belief: &Belief, grid: &Grid, spread: f64) -> bool {
    let w = belief.window();
    let res = belief.own_grid(grid).resolution;
    if (w.nx.min(w.ny) as f64) * res < 2.0 * spread {
        return false;
    }
    let (_, [[xx, xy], [_, yy]]) = belief.position_moments(grid);
    let half = 0.5 * (xx - yy);
    let smaller = 0.5 * (xx + yy) - half.hypot(xy);
    smaller >= spread * spread
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Cell;

    /// top row 1e-13 each (4e-13 in all), left column below it 3e-13 each (6e-13), the rest
    /// shares what is left. With a budget of 1e-12 the top row goes first (4e-13), then the
    /// left column's two remaining cells (6e-13): 1e-12 in all, exactly the budget; the next
    /// lightest line holds far more.
    #[test]
    fn trimming_drops_the_lightest_edges_within_the_budget() {
        let w = Window {
            x0: 5,
            y0: 7,
            nx: 4,
            ny: 3,
        };
        let mut layer = vec![0.0; 12];
        for ix in 0..4 {
            layer[2 * 4 + ix] = 1e-13;
        }
        layer[0] = 3e-13;
        layer[4] = 3e-13;
        let rest = (1.0 - 1e-12) / 6.0;
        for i in [1, 2, 3, 5, 6, 7] {
            layer[i] = rest;
        }
        let mut mass = vec![0.0; 48];
        mass[12..24].copy_from_slice(&layer);
        // from_mass normalises, which moves no cell's value by more than rounding here.
        let mut b = Belief::from_mass(w, 4, mass, 0.0).unwrap();
        let before = b.clone();
        let dropped = trim_support(&mut b, 1e-12).expect("trimmed");
        assert!((dropped - 1e-12).abs() < 1e-27, "{dropped:e}");
        assert_eq!(
            b.window(),
            Window {
                x0: 6,
                y0: 7,
                nx: 3,
                ny: 2
            }
        );
        assert!((b.total() - 1.0).abs() < 1e-15);
        let kept = 1.0 - dropped;
        assert!((b.get(1, Cell::new(6, 7)) - before.get(1, Cell::new(6, 7)) / kept).abs() < 1e-16);
        // A smaller budget keeps the left column (6e-13 does not fit after the top row).
        let mut c = before.clone();
        let dropped = trim_support(&mut c, 9e-13).expect("trimmed");
        assert!((dropped - 4e-13).abs() < 1e-27);
        assert_eq!(c.window(), Window { ny: 2, ..w });
        // No budget, or mass on every edge: untouched.
        let mut d = before.clone();
        assert_eq!(trim_support(&mut d, 0.0), None);
        assert_eq!(trim_support(&mut d, 1e-14), None);
        assert_eq!(d, before);
    }
}

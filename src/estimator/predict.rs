//! Prediction to a stamp (eq. 2; docs/MODEL.md "Step splitting"): every belief of D in steps of
//! at most dt, each step followed by the belief's support trimming (docs/MODEL.md "Support
//! trimming") and, for a fine belief spread enough, its move to the coarse level (docs/MODEL.md
//! "The coarse level"); a jump beyond the horizon makes every belief the long-run belief.

use std::sync::Arc;

use super::workspace::PredictBuffers;
use super::{worth_splitting, CoarseLevel, Estimator, Track};
use crate::belief::Belief;
use crate::grid::{Grid, Level, Window};
use crate::motion::{self, MotionModel};

/// Prediction steps shorter than this (s) only advance the clock: they would move no mass.
pub(super) const MIN_STEP: f64 = 1e-9;

/// The long-run belief is taken as reached when one step of dt changes it by less than this in
/// total variation (at the paper's scale the change then shrinks by about a fifth a step, so
/// what is left to pi is a few times this).
const LONG_RUN_TOLERANCE: f64 = 1e-12;

impl Estimator {
    /// The model's long-run belief pi over the whole field: where an obstacle of D is believed
    /// to be after a jump longer than `max_prediction_horizon` (docs/MODEL.md "The long-run
    /// belief for long jumps").
    ///
    /// Computed once, on first need, by predicting the uniform belief in steps of dt until one
    /// step changes it by less than 1e-12 in total variation, or for at most twice
    /// `max_prediction_horizon`; held at the coarse level when there is one. Call it at start
    /// to take that cost before the first tick (docs/PERFORMANCE.md gives it).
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
            let mut work = motion::Workspace::new();
            for _ in 0..max_steps {
                previous.clear();
                previous.extend_from_slice(belief.mass());
                motion.predict(grid, &mut belief, dt, &mut work);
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

    /// Predicts every belief to `t` in steps of at most dt (the last one what remains; a step
    /// under 1 ns only moves the clock), each followed by support trimming and coarsening
    /// ([`Estimator::predict_step`]); earlier or non-finite `t` does nothing. D^c needs no
    /// prediction: its obstacles stay uniform. The clock is then `t` exactly.
    ///
    /// A jump longer than H = `max_prediction_horizon` makes every belief the long-run belief pi
    /// instead. Why that is sound: prediction is a Markov kernel P and pi its fixed point,
    /// pi P = pi, and total variation never grows under a Markov kernel,
    ///   ||b P - pi|| = ||(b - pi) P|| <= ||b - pi||,
    /// so after H seconds of step-by-step prediction a belief would be within
    /// TV(b P^(H/dt), pi) of pi for the rest of the jump, and pi errs by at most that. A jump
    /// thus costs at most H/dt steps of every belief, or the one-off steps that compute pi: an
    /// absurd stamp cannot hang the caller (docs/MODEL.md "The long-run belief for long
    /// jumps").
    pub fn predict_to(&mut self, t: f64) {
        self.finish_pending_scan();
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

    /// One prediction step of `tau` (s) of every belief ([`Step::run`]), across the cores when
    /// the beliefs hold at least `parallel_min_cells` cells; then the mass trimmed is added to
    /// the counts in track order, whatever thread trimmed what, so that the sums are the serial
    /// ones.
    ///
    /// The tracks are shared out between the workers by their cells ([`Assignment::share`]: a
    /// step costs about the same per cell, and the beliefs of one scene differ in size several
    /// times over), each worker's predicted with a motion workspace of its own (serially too,
    /// so that each workspace serves the same beliefs either way and a steady step allocates
    /// nothing on either path). For the step D is ordered by worker, then by id, so that each
    /// worker's tracks are one run of it; it is sorted by id again before the step returns.
    fn predict_step(&mut self, tau: f64) {
        let cells: usize = self.tracks.iter().map(|t| t.belief.mass().len()).sum();
        let tuning = &self.config.tuning;
        let parallel = worth_splitting(cells, tuning.parallel_min_cells);
        let coarse = self.coarse.as_ref();
        let step = Step {
            grid: &self.config.grid,
            motion: self.motion.as_ref(),
            coarse,
            spread: coarse.map(|c| tuning.coarsen_spread * c.grid.resolution),
            epsilon: tuning.support_epsilon,
            tau,
        };
        let PredictBuffers {
            trimmed,
            motion,
            assignment,
        } = &mut self.work.predict;
        let workers = rayon::current_num_threads().max(1);
        if motion.len() < workers {
            motion.resize_with(workers, motion::Workspace::new);
        }
        assignment.share(&mut self.tracks, workers, self.config.obstacle_count);
        trimmed.clear();
        trimmed.resize(self.tracks.len(), None);
        let part = Part {
            tracks: &mut self.tracks,
            trimmed,
            work: &mut motion[..workers],
            runs: &assignment.runs,
        };
        let coarsened = part.run(&step, parallel);
        // Back to id order, each trimmed mass with its track's id.
        let by_id = &mut assignment.trimmed;
        for (track, &mass) in self.tracks.iter().zip(trimmed.iter()) {
            by_id[track.id - 1] = mass;
        }
        // Ids are distinct: an unstable sort orders them the same, without a buffer.
        self.tracks.sort_unstable_by_key(|t| t.id);
        self.stats.coarsened += coarsened as u64;
        for track in &self.tracks {
            if let Some(mass) = by_id[track.id - 1] {
                self.trimmed[track.id - 1] += mass;
                self.stats.trimmed_mass += mass;
                self.stats.support_trims += 1;
            }
        }
        self.stats.prediction_steps += self.tracks.len() as u64;
    }
}

/// How a prediction step shares the tracks out between its workers, in buffers kept from step
/// to step.
#[derive(Debug, Clone, Default)]
pub(super) struct Assignment {
    /// Positions of the tracks in D, the most cells first.
    order: Vec<usize>,
    /// Cells given to each worker so far.
    loads: Vec<usize>,
    /// The worker of obstacle id, at id - 1.
    worker: Vec<usize>,
    /// How many tracks each worker predicts, worker by worker.
    runs: Vec<usize>,
    /// The mass trimmed from obstacle id in the step, at id - 1.
    trimmed: Vec<Option<f64>>,
}

impl Assignment {
    /// Gives each track of `tracks` (obstacle ids 1..=`l`) to one of `workers`, the one with
    /// the fewest cells so far, the tracks with the most cells first (longest processing time
    /// first, within 4/3 of the best share; on a tie the lower id first and the lower worker),
    /// then orders `tracks` by worker, then id: each worker's tracks are one run, whose lengths
    /// are in `runs`. Only the cells decide, so the share is the same on either path.
    fn share(&mut self, tracks: &mut [Track], workers: usize, l: usize) {
        let cells = |t: &Track| t.belief.mass().len();
        self.order.clear();
        self.order.extend(0..tracks.len());
        self.order
            .sort_unstable_by_key(|&p| (std::cmp::Reverse(cells(&tracks[p])), tracks[p].id));
        self.loads.clear();
        self.loads.resize(workers, 0);
        self.worker.resize(l, 0);
        self.runs.clear();
        self.runs.resize(workers, 0);
        for &p in &self.order {
            let (w, _) = (self.loads.iter().enumerate())
                .min_by_key(|&(w, &load)| (load, w))
                .expect("at least one worker");
            self.loads[w] += cells(&tracks[p]);
            self.worker[tracks[p].id - 1] = w;
            self.runs[w] += 1;
        }
        let worker = &self.worker;
        tracks.sort_unstable_by_key(|t| (worker[t.id - 1], t.id));
        self.trimmed.resize(l, None);
    }
}

/// Consecutive tracks with their trimmed masses, the motion workspaces of the workers that
/// predict them, and how many of the tracks each of those workers predicts.
struct Part<'a> {
    tracks: &'a mut [Track],
    trimmed: &'a mut [Option<f64>],
    work: &'a mut [motion::Workspace],
    runs: &'a [usize],
}

impl Part<'_> {
    /// Predicts every track of the part by `step`, the part split between its workers
    /// ([`Part::split`]), the two halves on two threads when `parallel` (`rayon::join`, which
    /// allocates nothing); returns how many beliefs moved to the coarse level.
    fn run(self, step: &Step<'_>, parallel: bool) -> usize {
        match self.split() {
            Ok((left, right)) if parallel => {
                let (a, b) = rayon::join(|| left.run(step, true), || right.run(step, true));
                a + b
            }
            Ok((left, right)) => left.run(step, false) + right.run(step, false),
            Err(whole) => {
                let work = &mut whole.work[0];
                let each = whole.tracks.iter_mut().zip(whole.trimmed.iter_mut());
                each.map(|(t, m)| step.run(t, m, work))
                    .filter(|&c| c)
                    .count()
            }
        }
    }

    /// The part cut in two, the first half of its workers with their runs of tracks and the
    /// other half with theirs; the part itself back when one worker is left.
    fn split(self) -> Result<(Self, Self), Self> {
        let w = self.work.len();
        if w < 2 {
            return Err(self);
        }
        let half = w / 2;
        let at = self.runs[..half].iter().sum();
        let (tracks, rest) = self.tracks.split_at_mut(at);
        let (trimmed, rest_trimmed) = self.trimmed.split_at_mut(at);
        let (work, rest_work) = self.work.split_at_mut(half);
        let (runs, rest_runs) = self.runs.split_at(half);
        let left = Part {
            tracks,
            trimmed,
            work,
            runs,
        };
        let right = Part {
            tracks: rest,
            trimmed: rest_trimmed,
            work: rest_work,
            runs: rest_runs,
        };
        Ok((left, right))
    }
}

/// What one prediction step of every belief reads.
struct Step<'a> {
    /// The field's grid and its motion model.
    grid: &'a Grid,
    motion: &'a dyn MotionModel,
    /// The coarse level, if any, with its own grid and model.
    coarse: Option<&'a CoarseLevel>,
    /// Position deviation (m) from which a fine belief moves to the coarse level.
    spread: Option<f64>,
    /// The support trimming's budget per step.
    epsilon: f64,
    /// The step (s).
    tau: f64,
}

impl Step<'_> {
    /// One belief's step: predicted by the model of its own level, its support trimmed (the mass
    /// dropped into `trimmed`), and, when fine and spread enough, moved to the coarse level.
    /// Returns whether it was moved. The same on any thread and with any workspace `work`.
    fn run(
        &self,
        track: &mut Track,
        trimmed: &mut Option<f64>,
        work: &mut motion::Workspace,
    ) -> bool {
        let belief = &mut track.belief;
        let fine = belief.level().is_fine();
        let (own_grid, own_motion) = match self.coarse {
            Some(c) if !fine => (&c.grid, c.motion.as_ref()),
            _ => (self.grid, self.motion),
        };
        own_motion.predict(own_grid, belief, self.tau, work);
        *trimmed = trim_support(belief, self.epsilon);
        match (self.coarse, self.spread) {
            (Some(c), Some(spread)) if fine && spread_at_least(belief, self.grid, spread) => {
                *belief = belief.coarsened(c.level);
                true
            }
            _ => false,
        }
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

/// Lines [x0, x1) x [y0, y1) of a belief's window, window-local: what support trimming keeps
/// so far.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Extent {
    x0: usize,
    x1: usize,
    y0: usize,
    y1: usize,
}

/// Support trimming (docs/MODEL.md "Support trimming"): drops edge rows and columns of
/// `belief`'s window, lightest first, while the mass dropped stays at most `budget`, and
/// renormalises. Returns the mass dropped (a share of the belief's mass before), or `None` when
/// the window is kept.
///
/// Each candidate line's mass is summed only until it exceeds what is left of the budget, so a
/// belief with mass on its edges (every belief that has spread to the walls) costs a few reads
/// per heading layer.
fn trim_support(belief: &mut Belief, budget: f64) -> Option<f64> {
    if budget <= 0.0 {
        return None;
    }
    let window = belief.window();
    let whole = Extent {
        x0: 0,
        x1: window.nx,
        y0: 0,
        y1: window.ny,
    };
    let mut extent = whole;
    let mut dropped = 0.0;
    while let Some((edge, m)) = lightest_edge(belief, extent, budget - dropped) {
        dropped += m;
        match edge {
            Edge::Bottom => extent.y0 += 1,
            Edge::Top => extent.y1 -= 1,
            Edge::Left => extent.x0 += 1,
            Edge::Right => extent.x1 -= 1,
        }
    }
    if extent == whole {
        return None;
    }
    let kept = Window {
        x0: window.x0 + extent.x0,
        y0: window.y0 + extent.y0,
        nx: extent.x1 - extent.x0,
        ny: extent.y1 - extent.y0,
    };
    // Refused (belief untouched) only if nothing would be left, which a budget below the
    // belief's mass rules out; then nothing was dropped.
    belief.restrict_to(kept).ok().map(|()| dropped)
}

/// The lightest edge line of `extent` whose mass is at most `limit`, with its mass: the first
/// of bottom, top, left, right on a tie; rows only while more than one is left, columns
/// likewise. `None` when no line fits.
fn lightest_edge(belief: &Belief, extent: Extent, limit: f64) -> Option<(Edge, f64)> {
    let mut edges = [None; 4];
    let line = |edge| line_mass(belief, edge, extent, limit).map(|m| (edge, m));
    if extent.y1 - extent.y0 > 1 {
        edges[0] = line(Edge::Bottom);
        edges[1] = line(Edge::Top);
    }
    if extent.x1 - extent.x0 > 1 {
        edges[2] = line(Edge::Left);
        edges[3] = line(Edge::Right);
    }
    edges
        .into_iter()
        .flatten()
        .fold(None, |best: Option<(Edge, f64)>, e| match best {
            Some(b) if b.1 <= e.1 => Some(b),
            _ => Some(e),
        })
}

/// Mass of `belief`'s line at `edge` of `extent`, summed heading layer by heading layer, or
/// `None` as soon as it exceeds `limit`.
fn line_mass(belief: &Belief, edge: Edge, extent: Extent, limit: f64) -> Option<f64> {
    let window = belief.window();
    let (nx, cells) = (window.nx, window.cells());
    let Extent { x0, x1, y0, y1 } = extent;
    let mass = belief.mass();
    let mut sum = 0.0;
    for k in 0..belief.heading_bins() {
        let layer = &mass[k * cells..(k + 1) * cells];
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
    use crate::estimator::EstimatorConfig;
    use crate::grid::Cell;

    /// Tracks whose beliefs hold `widths[j]` x 1 cells of four heading bins each.
    fn tracks_of(widths: &[usize]) -> Vec<Track> {
        let track = |(id, &nx)| {
            let grid = Grid::new(nx as f64, 1.0, 0.0, 0.0, 1.0, 4).unwrap();
            let belief = Belief::uniform(&grid, 0.0);
            Track {
                id,
                belief,
                confirmed: true,
            }
        };
        (1..).zip(widths).map(track).collect()
    }

    /// The ids each of `workers` predicts when the tracks' beliefs are `widths` wide, worker by
    /// worker, as the share orders them.
    fn shared(widths: &[usize], workers: usize) -> Vec<Vec<usize>> {
        let mut tracks = tracks_of(widths);
        let mut assignment = Assignment::default();
        assignment.share(&mut tracks, workers, widths.len());
        let mut ids = tracks.iter().map(|t| t.id);
        let runs = assignment.runs.iter();
        runs.map(|&n| ids.by_ref().take(n).collect()).collect()
    }

    /// Longest processing time first, by hand (in widths; the cells are four times as many).
    /// Widths 1 1 1 1 8 8 8 8 on two workers: the 8s (ids 5 to 8) alternate, 5 and 7 to the
    /// first worker, 6 and 8 to the second (16 each), then the 1s likewise: 18 and 18, where
    /// runs of four by count would give 4 and 32. 2 40 3 3: the 40 alone, the rest together.
    /// Equal beliefs alternate. Three workers and 6 5 4 3 2 1: 6 | 5 | 4, then the 3 to the
    /// 4 (7), the 2 to the 5 (7), the 1 to the 6 (7).
    #[test]
    fn a_step_shares_the_tracks_out_by_their_cells() {
        assert_eq!(
            shared(&[1, 1, 1, 1, 8, 8, 8, 8], 2),
            [vec![1, 3, 5, 7], vec![2, 4, 6, 8]]
        );
        assert_eq!(shared(&[2, 40, 3, 3], 2), [vec![2], vec![1, 3, 4]]);
        assert_eq!(shared(&[5; 4], 2), [vec![1, 3], vec![2, 4]]);
        assert_eq!(shared(&[5], 2), [vec![1], vec![]]);
        assert_eq!(shared(&[5, 7, 9], 1), [vec![1, 2, 3]]);
        assert_eq!(
            shared(&[6, 5, 4, 3, 2, 1], 3),
            [vec![1, 6], vec![2, 5], vec![3, 4]]
        );
    }

    /// A step leaves D sorted by id whatever the share did to its order for the step (on two
    /// workers the largest belief, id 4, goes alone first).
    #[test]
    fn a_step_keeps_d_sorted_by_id() {
        let config = EstimatorConfig::paper();
        let corner = |n: f64| Grid::new(n, n, -30.0, -20.0, 1.0, 36).unwrap();
        let tracks = [2.0, 9.0, 4.0, 12.0, 3.0]
            .iter()
            .zip(1..)
            .map(|(&n, id)| Track {
                id,
                belief: Belief::uniform(&corner(n), 0.0),
                confirmed: true,
            })
            .collect();
        let mut est = Estimator::with_tracks(config, 0.0, tracks).unwrap();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        pool.install(|| est.predict_to(0.5));
        let ids: Vec<usize> = est.tracks().iter().map(|t| t.id).collect();
        assert_eq!(ids, [1, 2, 3, 4, 5]);
    }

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

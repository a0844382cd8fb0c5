//! Time-expanded A* over (cell, time), with the risk of [`crate::planner::risk`] on each step.
//!
//! The state is a cell and a time layer: layer k holds the times that round to t0 + k * tick,
//! tick = resolution / vehicle_speed (one side move; a diagonal takes sqrt(2) ticks, a wait one
//! tick). Each label keeps its exact time, and the risk is taken from the maps nearest the
//! exact times, so a path's reported cost is exact; two labels of one cell whose times round
//! to the same layer are merged, keeping the cheaper, which can cost the optimum a fraction of
//! a tick. From `MapSeries::constant_from` on the maps no longer change, so there a step's cost
//! depends on the cells alone: time is dropped from the state (one last layer per cell, where
//! the cheapest label dominates every later one exactly) and waiting, which would only add
//! time, is not offered. The state space is therefore finite, cells x (layers before the maps
//! settle + 1), and the search ends on its own; `max_expansions` caps its work.
//!
//! The heuristic is the octile distance to the goal cell over the speed: the shortest time
//! over the 8-neighbour lattice with no obstacle, a lower bound on the cost of any way there
//! (risk is never negative) and consistent (no step shortens it by more than its duration).

use std::cmp::Ordering;
use std::collections::hash_map::Entry;
use std::collections::{BinaryHeap, HashMap};
use std::f64::consts::SQRT_2;
use std::hash::{BuildHasherDefault, Hasher};

use crate::grid::Cell;
use crate::planner::config::PlannerConfig;
use crate::planner::error::PlanError;
use crate::planner::risk::{step_collision, Footprint, Step};
use crate::planner::series::MapSeries;

/// The search's buffers, owned by the caller and reused from plan to plan, so that once they
/// have grown a planner allocates only the path it returns.
#[derive(Debug, Default)]
pub struct Workspace {
    open: BinaryHeap<Open>,
    labels: HashMap<Key, Label, BuildHasherDefault<KeyHasher>>,
    footprint: Footprint,
}

/// A search state: `layer * cells + index`, a time layer and a cell's row-major index.
type Key = u64;

/// Hashes a [`Key`] by one multiplication (Fibonacci hashing), rotated so that the table's
/// bucket bits are the product's well-mixed high bits. The keys are ours, not an adversary's,
/// so the default SipHash's resistance to chosen keys buys nothing here, and a lookup per
/// neighbour makes its cost a large share of the search's.
#[derive(Debug, Default)]
struct KeyHasher(u64);

impl Hasher for KeyHasher {
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(u64::from(b));
        }
    }

    fn write_u64(&mut self, key: u64) {
        self.0 = (self.0 ^ key)
            .wrapping_mul(0x9e37_79b9_7f4a_7c15)
            .rotate_left(32);
    }

    fn finish(&self) -> u64 {
        self.0
    }
}

/// The cheapest way found so far to a state.
#[derive(Debug, Clone, Copy)]
struct Label {
    /// Exact time of arrival (s).
    t: f64,
    /// Cost so far: time since t0 + risk_weight * collisions (s).
    g: f64,
    /// Expected collisions so far.
    collisions: f64,
    /// The state it came from (itself for the start).
    parent: Key,
    /// Whether it is final (expanded, or the goal reached).
    closed: bool,
}

/// An entry of the open list; the heap pops the lowest f, then the highest g (the deepest, so
/// that of equally promising states the one nearer the goal goes first). Ties beyond that
/// are broken by the order of the pushes, which is itself deterministic.
#[derive(Debug, Clone, Copy)]
struct Open {
    f: f64,
    g: f64,
    key: Key,
}

impl Ord for Open {
    fn cmp(&self, other: &Self) -> Ordering {
        other.f.total_cmp(&self.f).then(self.g.total_cmp(&other.g))
    }
}

impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

impl PartialEq for Open {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}

impl Eq for Open {}

/// The cheapest way found from the start cell to the goal cell.
#[derive(Debug, Clone, PartialEq)]
pub struct Found {
    /// (cell, arrival time) from the start cell to the goal cell.
    pub states: Vec<(Cell, f64)>,
    /// Expected collisions along it.
    pub collisions: f64,
    /// States expanded.
    pub expansions: usize,
}

/// The eight neighbour moves, side ones first.
const MOVES: [(isize, isize); 8] = [
    (1, 0),
    (0, 1),
    (-1, 0),
    (0, -1),
    (1, 1),
    (-1, 1),
    (-1, -1),
    (1, -1),
];

/// One search: the validated inputs and the numbers derived from them.
struct Search<'a> {
    series: &'a MapSeries,
    config: &'a PlannerConfig,
    goal: Cell,
    /// Duration of a side move and of a wait (s).
    tick: f64,
    t0: f64,
    /// Index of the layer where time is dropped; the layers before it are 0..settled.
    settled: u64,
    /// Cells per layer.
    cells: u64,
    /// Where that layer begins (s).
    constant_from: f64,
}

/// Finds the cheapest way from `start` (reached at `start_time`) to `goal` over the validated
/// `series` and `config`.
pub fn search(
    series: &MapSeries,
    config: &PlannerConfig,
    start: Cell,
    start_time: f64,
    goal: Cell,
    work: &mut Workspace,
) -> Result<Found, PlanError> {
    let geometry = &series.geometry;
    let tick = geometry.resolution / config.vehicle_speed;
    let t0 = series.start_time();
    let constant_from = series.constant_from();
    let cells = geometry.cells().unwrap_or(usize::MAX) as u64;
    let before = ((constant_from - t0) / tick + 0.5).trunc();
    if before >= (u64::MAX / cells - 1) as f64 {
        return Err(PlanError::TooManyLayers { layers: before });
    }
    let search = Search {
        series,
        config,
        goal,
        tick,
        t0,
        settled: before as u64 + 1,
        cells,
        constant_from,
    };
    let reach = geometry.nx.max(geometry.ny);
    work.footprint
        .rebuild(config.vehicle_radius, geometry.resolution, reach);
    work.open.clear();
    work.labels.clear();
    let start_key = search.key(start, start_time);
    let g = start_time - t0;
    let label = Label {
        t: start_time,
        g,
        collisions: 0.0,
        parent: start_key,
        closed: false,
    };
    work.labels.insert(start_key, label);
    work.open.push(Open {
        f: g + search.heuristic(start),
        g,
        key: start_key,
    });
    search.run(work)
}

impl Search<'_> {
    /// The state of `cell` at time `t`.
    fn key(&self, cell: Cell, t: f64) -> Key {
        let layer = if t >= self.constant_from {
            self.settled
        } else {
            // Rounds to the nearest layer: t >= t0, and `as` truncates towards zero.
            (((t - self.t0) / self.tick + 0.5) as u64).min(self.settled - 1)
        };
        layer * self.cells + self.series.geometry.index(cell) as u64
    }

    fn cell_of(&self, key: Key) -> Cell {
        let index = (key % self.cells) as usize;
        let nx = self.series.geometry.nx;
        Cell::new(index % nx, index / nx)
    }

    /// Octile distance from `cell` to the goal over the speed (s).
    fn heuristic(&self, cell: Cell) -> f64 {
        let dx = cell.ix.abs_diff(self.goal.ix) as f64;
        let dy = cell.iy.abs_diff(self.goal.iy) as f64;
        (dx.max(dy) + (SQRT_2 - 1.0) * dx.min(dy)) * self.tick
    }

    /// Pops states until the goal's is final, expanding each.
    fn run(&self, work: &mut Workspace) -> Result<Found, PlanError> {
        let mut expansions = 0;
        while let Some(open) = work.open.pop() {
            let Some(known) = work.labels.get_mut(&open.key) else {
                continue; // cannot be: every pushed state has a label
            };
            if known.closed || open.g > known.g {
                continue; // expanded already, or a cheaper label replaced this one
            }
            known.closed = true;
            let label = *known;
            let cell = self.cell_of(open.key);
            if cell == self.goal {
                return Ok(self.trace(work, open.key, expansions));
            }
            if expansions == self.config.max_expansions {
                return Err(PlanError::SearchBound {
                    max_expansions: expansions,
                });
            }
            expansions += 1;
            self.expand(work, open.key, cell, label);
        }
        Err(PlanError::Unreachable { expansions })
    }

    /// Offers every move (and a wait, while the maps still change) from `label` at `cell`.
    fn expand(&self, work: &mut Workspace, key: Key, cell: Cell, label: Label) {
        let from_map = self.series.map_at(label.t);
        let wait = (self.config.hover && key / self.cells != self.settled).then_some((0, 0));
        for (dx, dy) in MOVES.into_iter().chain(wait) {
            let Some(to) = self.series.geometry.offset(cell, dx, dy) else {
                continue;
            };
            let diagonal = dx != 0 && dy != 0;
            let dt = if diagonal {
                SQRT_2 * self.tick
            } else {
                self.tick
            };
            let t = label.t + dt;
            let to_key = self.key(to, t);
            let known = work.labels.entry(to_key);
            // Risk is never negative: a state known at no more than the bare move's cost
            // gains nothing, and its risk need not be computed.
            if let Entry::Occupied(known) = &known {
                if known.get().closed || known.get().g <= label.g + dt {
                    continue;
                }
            }
            let step = Step {
                from: cell,
                from_map,
                to,
                to_map: self.series.map_at(t),
            };
            let blocking = self.config.blocking_probability;
            let Some(q) = step_collision(self.series, &work.footprint, step, blocking) else {
                continue;
            };
            let next = Label {
                t,
                g: label.g + dt + self.config.risk_weight * q,
                collisions: label.collisions + q,
                parent: key,
                closed: false,
            };
            match known {
                Entry::Occupied(mut known) => {
                    if next.g >= known.get().g {
                        continue;
                    }
                    known.insert(next);
                }
                Entry::Vacant(slot) => {
                    slot.insert(next);
                }
            }
            work.open.push(Open {
                f: next.g + self.heuristic(to),
                g: next.g,
                key: to_key,
            });
        }
    }

    /// The way to `goal_key`, from the start's state on.
    fn trace(&self, work: &Workspace, goal_key: Key, expansions: usize) -> Found {
        let goal = work.labels[&goal_key];
        let mut states = Vec::new();
        let mut key = goal_key;
        loop {
            let label = work.labels[&key];
            states.push((self.cell_of(key), label.t));
            if label.parent == key {
                break;
            }
            key = label.parent;
        }
        states.reverse();
        Found {
            states,
            collisions: goal.collisions,
            expansions,
        }
    }
}

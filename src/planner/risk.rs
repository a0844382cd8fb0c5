//! The risk model: the vehicle's footprint and the collision probability of one step.

use crate::grid::Cell;
use crate::planner::series::MapSeries;

/// The cells a vehicle centred on a cell covers: those whose centres lie within the vehicle's
/// radius of its centre (the map's `obstacle_radius` convention), as (dx, dy) offsets; and, for
/// each of the nine steps (a wait and the eight moves), which of them the step newly covers
/// and which it keeps covered.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Footprint {
    offsets: Vec<(isize, isize)>,
    /// Per step (see [`Self::step_index`]): the offsets, relative to the step's end cell, that
    /// were not covered at its start.
    new: [Vec<(isize, isize)>; 9],
    /// Per step: the offsets that were covered at its start too.
    kept: [Vec<(isize, isize)>; 9],
}

impl Footprint {
    /// Refills the footprint for a disc of `radius` (m) on cells of side `resolution` (m). It
    /// reaches at most `max_reach` cells (the field's larger side: farther is never on it).
    pub fn rebuild(&mut self, radius: f64, resolution: f64, max_reach: usize) {
        let cells = radius / resolution;
        // A centre exactly on the circle counts as inside, whatever the rounding of the
        // division.
        let limit = cells * cells * (1.0 + 1e-12);
        let covers = |dx: isize, dy: isize| ((dx * dx + dy * dy) as f64) <= limit;
        let reach = ((cells * (1.0 + 1e-12)).floor() as isize).min(max_reach as isize);
        self.offsets.clear();
        for dy in -reach..=reach {
            for dx in -reach..=reach {
                if covers(dx, dy) {
                    self.offsets.push((dx, dy));
                }
            }
        }
        for (sx, sy) in (-1..=1).flat_map(|sy| (-1..=1).map(move |sx| (sx, sy))) {
            let i = Self::step_index(sx, sy);
            let (new, kept) = (&mut self.new[i], &mut self.kept[i]);
            new.clear();
            kept.clear();
            for &(dx, dy) in &self.offsets {
                // Cell (dx, dy) of the end is (dx + sx, dy + sy) from the start.
                if covers(dx + sx, dy + sy) {
                    kept.push((dx, dy));
                } else {
                    new.push((dx, dy));
                }
            }
        }
    }

    /// Slot of the step that moves by (sx, sy), each in -1..=1.
    fn step_index(sx: isize, sy: isize) -> usize {
        debug_assert!(sx.abs() <= 1 && sy.abs() <= 1);
        ((sy + 1) * 3 + sx + 1) as usize
    }

    /// The covered offsets; (0, 0) is always among them.
    #[cfg(test)]
    pub fn offsets(&self) -> &[(isize, isize)] {
        &self.offsets
    }

    /// The offsets (from its end cell) that the step by (sx, sy) newly covers.
    pub fn newly_covered(&self, sx: isize, sy: isize) -> &[(isize, isize)] {
        &self.new[Self::step_index(sx, sy)]
    }

    /// The offsets (from its end cell) that the step by (sx, sy) keeps covered.
    pub fn kept_covered(&self, sx: isize, sy: isize) -> &[(isize, isize)] {
        &self.kept[Self::step_index(sx, sy)]
    }
}

/// One step of the vehicle: from cell `from` under map `from_map` to a neighbour `to` (or to
/// `from` itself: a wait) under map `to_map`, the maps nearest the step's start and end times.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// Where the step starts.
    pub from: Cell,
    /// Index of the map in effect at the step's start.
    pub from_map: usize,
    /// Where the step ends: `from` or one of its 8 neighbours.
    pub to: Cell,
    /// Index of the map in effect at the step's end.
    pub to_map: usize,
}

/// The probability that a collision begins during `step`, or `None` if, for one cell, the
/// chance a_c below is `blocking` or more (a wall, not a risk).
///
/// Cells off the field have probability 0 (obstacles stay in the field).
pub fn step_collision(
    series: &MapSeries,
    footprint: &Footprint,
    step: Step,
    blocking: f64,
) -> Option<f64> {
    let (sx, sy) = (
        step.to.ix as isize - step.from.ix as isize,
        step.to.iy as isize - step.from.iy as isize,
    );
    // The step moves the disc from F(a) at t to F(b) at t'. A collision *begins* in the step
    // when a cell of F(b) is occupied at t' by an obstacle not already under the disc at t.
    // With p_c(t) = Map_t(c), the probability that some obstacle occupies c at t (eq. 3, from
    // the map nearest t), the chance a_c of that for cell c of F(b) is
    // - newly covered (c not in F(a)): a_c = p_c(t'), the cell is occupied at t';
    // - kept covered (c in F(a)): "occupied at t' but not at t", which the marginals bound as
    //   P >= p_c(t') - p_c(t) (Frechet), with equality when no obstacle leaves c in between;
    //   a_c = max(0, p_c(t') - p_c(t)), 0 under one map. So waiting under an unchanging map is
    //   free of risk, waiting where an obstacle is predicted to arrive is not, and a vehicle
    //   already over a likely cell (at the start) may leave it.
    // Taking the cells as independent (as eq. 3 takes the obstacles),
    //     q = 1 - prod_{c in F(b)} (1 - a_c),
    // which lies between max_c a_c (cells fully correlated: one obstacle whose footprint covers
    // them all) and sum_c a_c (cells exclusive: one obstacle in at most one of them). Summing q
    // over a path's steps is, by linearity of expectation (no independence between steps
    // needed), the expected number of steps at which a collision begins: the expected number
    // of collisions, a contact lasting several steps counted once. It over-counts an obstacle
    // that keeps pace with the vehicle (counted again in each newly covered cell); it
    // under-counts traffic through a kept cell whose probability does not rise (arrivals
    // balanced by departures, which a marginal cannot show) and contacts that begin and end
    // between two steps (a step lasts resolution / vehicle_speed).
    let mut survive = 1.0;
    let geometry = &series.geometry;
    let on_field = |&(dx, dy): &(isize, isize)| geometry.offset(step.to, dx, dy);
    for c in footprint.newly_covered(sx, sy).iter().filter_map(on_field) {
        let a = series.probability(step.to_map, c);
        if a >= blocking {
            return None;
        }
        survive *= 1.0 - a;
    }
    if step.from_map != step.to_map {
        for c in footprint.kept_covered(sx, sy).iter().filter_map(on_field) {
            let a = series.probability(step.to_map, c) - series.probability(step.from_map, c);
            if a >= blocking {
                return None;
            }
            survive *= 1.0 - a.max(0.0);
        }
    }
    Some(1.0 - survive)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::series::{MapGeometry, TimedMap};

    fn footprint(radius: f64, resolution: f64) -> Footprint {
        let mut f = Footprint::default();
        f.rebuild(radius, resolution, 100);
        f
    }

    #[test]
    fn the_footprint_holds_the_centres_within_the_radius() {
        assert_eq!(footprint(0.0, 1.0).offsets(), &[(0, 0)]);
        assert_eq!(footprint(0.99, 1.0).offsets(), &[(0, 0)]);
        // Centres exactly on the circle count: the plus of radius 1.
        let plus = [(0, -1), (-1, 0), (0, 0), (1, 0), (0, 1)];
        assert_eq!(footprint(1.0, 1.0).offsets(), &plus);
        assert_eq!(footprint(0.3, 0.3).offsets(), &plus);
        assert_eq!(footprint(1.5, 1.0).offsets().len(), 9);
        assert_eq!(footprint(2.0, 1.0).offsets().len(), 13);
        // A side move of the plus newly covers the three cells ahead; a diagonal move (1, 1)
        // the centre and the two cells ahead, keeping the two it passes; a wait none.
        let f = footprint(1.0, 1.0);
        assert_eq!(f.newly_covered(1, 0), &[(0, -1), (1, 0), (0, 1)]);
        assert_eq!(f.kept_covered(1, 0), &[(-1, 0), (0, 0)]);
        assert_eq!(f.newly_covered(1, 1), &[(0, 0), (1, 0), (0, 1)]);
        assert_eq!(f.kept_covered(1, 1), &[(0, -1), (-1, 0)]);
        assert_eq!(f.newly_covered(0, 0), &[]);
        assert_eq!(f.kept_covered(0, 0), f.offsets());
        // The reach is capped by the field.
        let mut f = Footprint::default();
        f.rebuild(1e9, 1.0, 2);
        assert_eq!(f.offsets().len(), 25);
    }

    /// A 3 x 1 corridor, maps at 0 s and 1 s, footprint the plus of radius 1.
    fn corridor(present: [f64; 3], predicted: [f64; 3]) -> MapSeries {
        MapSeries {
            geometry: MapGeometry {
                origin_x: 0.0,
                origin_y: 0.0,
                resolution: 1.0,
                nx: 3,
                ny: 1,
            },
            maps: vec![
                TimedMap {
                    time: 0.0,
                    occupancy: present.to_vec(),
                },
                TimedMap {
                    time: 1.0,
                    occupancy: predicted.to_vec(),
                },
            ],
        }
    }

    fn step(from: usize, from_map: usize, to: usize, to_map: usize) -> Step {
        Step {
            from: Cell::new(from, 0),
            from_map,
            to: Cell::new(to, 0),
            to_map,
        }
    }

    /// By hand: from cell 0 (covering 0, 1) under map 0 to cell 1 (covering 0, 1, 2) under
    /// map 1, cells 0 and 1 are still covered and cell 2 is new:
    /// a = (max(0, 0 - 0), max(0, 0.1 - 0), 0.5), q = 1 - 1 * 0.9 * 0.5 = 0.55.
    #[test]
    fn a_step_counts_new_cells_whole_and_kept_cells_by_their_rise() {
        let s = corridor([0.0, 0.0, 0.2], [0.0, 0.1, 0.5]);
        let f = footprint(1.0, 1.0);
        let q = step_collision(&s, &f, step(0, 0, 1, 1), 1.0).unwrap();
        assert!((q - 0.55).abs() < 1e-15, "{q}");
        // Under one map, only the new cell 2 counts: q = 0.2.
        let q = step_collision(&s, &f, step(0, 0, 1, 0), 1.0).unwrap();
        assert!((q - 0.2).abs() < 1e-15, "{q}");
        // Waiting at 1 as the map changes: every cell kept, rises 0, 0.1, 0.3.
        let q = step_collision(&s, &f, step(1, 0, 1, 1), 1.0).unwrap();
        assert!((q - (1.0 - 0.9 * 0.7)).abs() < 1e-15, "{q}");
        // Waiting as the map clears costs nothing; waiting under one map neither.
        assert_eq!(step_collision(&s, &f, step(1, 1, 1, 0), 1.0), Some(0.0));
        assert_eq!(step_collision(&s, &f, step(1, 1, 1, 1), 1.0), Some(0.0));
    }

    #[test]
    fn a_blocked_cell_under_the_disc_forbids_the_step() {
        let s = corridor([0.0, 0.0, 0.0], [0.0, 0.0, 1.0]);
        let f = footprint(1.0, 1.0);
        assert_eq!(step_collision(&s, &f, step(0, 0, 1, 1), 1.0), None);
        assert_eq!(step_collision(&s, &f, step(0, 0, 1, 0), 1.0), Some(0.0));
        // A certain cell already under the disc does not hold the vehicle; one that becomes
        // certain while it stays does.
        let s = corridor([0.0, 0.0, 1.0], [0.0, 0.0, 1.0]);
        assert_eq!(step_collision(&s, &f, step(1, 0, 0, 1), 1.0), Some(0.0));
        assert_eq!(step_collision(&s, &f, step(1, 0, 1, 1), 1.0), Some(0.0));
        let s = corridor([0.0, 0.0, 0.0], [0.0, 0.0, 1.0]);
        assert_eq!(step_collision(&s, &f, step(1, 0, 1, 1), 1.0), None);
        // A lower blocking probability makes walls of likely cells.
        let s = corridor([0.0, 0.0, 0.0], [0.0, 0.0, 0.6]);
        assert_eq!(step_collision(&s, &f, step(0, 0, 1, 1), 0.5), None);
        let point = footprint(0.0, 1.0);
        assert_eq!(step_collision(&s, &point, step(0, 0, 1, 1), 0.5), Some(0.0));
    }
}

//! The planner's input: the present map and the predicted ones, on one geometry.
//!
//! The conventions are the node's `probability_map` ones: cell `{ ix, iy }` covers
//! `[origin_x + ix * resolution, origin_x + (ix + 1) * resolution)` and likewise in y; a map is
//! row-major, x fastest (`occupancy[iy * nx + ix]`); the field is the closed rectangle from the
//! origin (its lower-left corner) to the far corner, a point on a far edge belonging to the last
//! cell (as in `Grid::cell_of`).

use crate::grid::{Cell, Grid};
use crate::planner::error::{Endpoint, PlanError};

/// A position in the map frame (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
}

impl Point {
    /// The point (x, y).
    pub const fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }

    /// Euclidean distance to `other` (m).
    pub fn distance(self, other: Point) -> f64 {
        (self.x - other.x).hypot(self.y - other.y)
    }
}

/// Where the cells of every map of a series lie (an OccupancyGrid's `info`, without the time).
#[derive(Debug, Clone, PartialEq)]
pub struct MapGeometry {
    /// x of the field's lower-left corner (m).
    pub origin_x: f64,
    /// y of the field's lower-left corner (m).
    pub origin_y: f64,
    /// Side of a square cell (m).
    pub resolution: f64,
    /// Cells along x.
    pub nx: usize,
    /// Cells along y.
    pub ny: usize,
}

impl From<&Grid> for MapGeometry {
    fn from(grid: &Grid) -> Self {
        Self {
            origin_x: grid.origin_x,
            origin_y: grid.origin_y,
            resolution: grid.resolution,
            nx: grid.nx,
            ny: grid.ny,
        }
    }
}

impl MapGeometry {
    /// Number of cells, `nx * ny` (`None` if it overflows).
    pub fn cells(&self) -> Option<usize> {
        self.nx.checked_mul(self.ny)
    }

    /// Row-major index of `cell`, x fastest.
    pub fn index(&self, cell: Cell) -> usize {
        debug_assert!(cell.ix < self.nx && cell.iy < self.ny);
        cell.iy * self.nx + cell.ix
    }

    /// The cell holding `p`, or `None` outside the closed field rectangle.
    pub fn cell_of(&self, p: Point) -> Option<Cell> {
        let (u, v) = (
            (p.x - self.origin_x) / self.resolution,
            (p.y - self.origin_y) / self.resolution,
        );
        let inside = |w: f64, n: usize| (0.0..=n as f64).contains(&w);
        if !(inside(u, self.nx) && inside(v, self.ny)) {
            return None;
        }
        Some(Cell::new(
            (u as usize).min(self.nx - 1),
            (v as usize).min(self.ny - 1),
        ))
    }

    /// Centre of `cell` (m).
    pub fn centre(&self, cell: Cell) -> Point {
        Point::new(
            self.origin_x + (cell.ix as f64 + 0.5) * self.resolution,
            self.origin_y + (cell.iy as f64 + 0.5) * self.resolution,
        )
    }

    /// The cell at `cell + (dx, dy)`, or `None` off the field.
    pub fn offset(&self, cell: Cell, dx: isize, dy: isize) -> Option<Cell> {
        let ix = cell.ix.checked_add_signed(dx).filter(|&i| i < self.nx)?;
        let iy = cell.iy.checked_add_signed(dy).filter(|&i| i < self.ny)?;
        Some(Cell::new(ix, iy))
    }

    fn validate(&self) -> Result<usize, PlanError> {
        let invalid = |name, value, requirement| PlanError::InvalidGeometry {
            name,
            value,
            requirement,
        };
        for (name, value) in [("origin_x", self.origin_x), ("origin_y", self.origin_y)] {
            if !value.is_finite() {
                return Err(invalid(name, value, "finite"));
            }
        }
        if !(self.resolution.is_finite() && self.resolution > 0.0) {
            return Err(invalid(
                "resolution",
                self.resolution,
                "finite and positive",
            ));
        }
        for (name, n) in [("nx", self.nx), ("ny", self.ny)] {
            if n == 0 {
                return Err(invalid(name, 0.0, "at least 1"));
            }
        }
        self.cells().ok_or(invalid(
            "nx",
            self.nx as f64,
            "such that nx * ny fits in usize",
        ))
    }
}

/// One map of the series: Map at `time`, per cell the probability that it is occupied.
#[derive(Debug, Clone, PartialEq)]
pub struct TimedMap {
    /// The time the map holds for (s, on the clock of the start time).
    pub time: f64,
    /// Occupancy probability per cell in [0, 1], row-major, x fastest (`nx * ny` values).
    pub occupancy: Vec<f64>,
}

/// The present map at t0 and the maps predicted for t0 + h_i, all on one geometry.
#[derive(Debug, Clone, PartialEq)]
pub struct MapSeries {
    /// Where the cells lie.
    pub geometry: MapGeometry,
    /// The maps by increasing time; the first is the present map, whose time t0 is the start's.
    pub maps: Vec<TimedMap>,
}

impl MapSeries {
    /// Checks the geometry, every map's size, times (finite, strictly increasing) and
    /// probabilities (in [0, 1]); the error names the first offender.
    pub fn validate(&self) -> Result<(), PlanError> {
        let cells = self.geometry.validate()?;
        if self.maps.is_empty() {
            return Err(PlanError::NoMap);
        }
        for (map, m) in self.maps.iter().enumerate() {
            if m.occupancy.len() != cells {
                return Err(PlanError::SizeMismatch {
                    map,
                    len: m.occupancy.len(),
                    expected: cells,
                });
            }
            if !m.time.is_finite() {
                return Err(PlanError::NonFiniteTime { map, time: m.time });
            }
            if let Some(previous) = map.checked_sub(1).map(|i| self.maps[i].time) {
                if m.time <= previous {
                    return Err(PlanError::TimeNotIncreasing {
                        map,
                        time: m.time,
                        previous,
                    });
                }
            }
            if let Some((index, &value)) = m
                .occupancy
                .iter()
                .enumerate()
                .find(|(_, p)| !(0.0..=1.0).contains(*p))
            {
                return Err(PlanError::BadProbability { map, index, value });
            }
        }
        Ok(())
    }

    /// The cell of `p`, which must be finite and inside the field.
    pub(crate) fn endpoint_cell(&self, endpoint: Endpoint, p: Point) -> Result<Cell, PlanError> {
        let (x, y) = (p.x, p.y);
        if !(x.is_finite() && y.is_finite()) {
            return Err(PlanError::NonFinitePoint { endpoint, x, y });
        }
        self.geometry
            .cell_of(p)
            .ok_or(PlanError::OutsideField { endpoint, x, y })
    }

    /// t0, the present map's time (s), of a validated series.
    pub(crate) fn start_time(&self) -> f64 {
        self.maps[0].time
    }

    /// Index of the map whose time is nearest `t`: the last one from the midpoint between the
    /// last two on (and before t0, the first). A time exactly midway takes the later map.
    pub(crate) fn map_at(&self, t: f64) -> usize {
        self.maps
            .windows(2)
            .take_while(|pair| t >= 0.5 * (pair[0].time + pair[1].time))
            .count()
    }

    /// The time from which [`Self::map_at`] is the last map for good (s): the midpoint of the
    /// last two maps' times, or t0 for a single map. From it on the maps no longer change.
    pub(crate) fn constant_from(&self) -> f64 {
        match self.maps.len() {
            0 | 1 => self.start_time(),
            n => 0.5 * (self.maps[n - 2].time + self.maps[n - 1].time),
        }
    }

    /// Occupancy probability of `cell` in map `map` of a validated series.
    pub(crate) fn probability(&self, map: usize, cell: Cell) -> f64 {
        self.maps[map].occupancy[self.geometry.index(cell)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn geometry() -> MapGeometry {
        MapGeometry {
            origin_x: -3.0,
            origin_y: -2.0,
            resolution: 0.5,
            nx: 12,
            ny: 8,
        }
    }

    fn series(times: &[f64]) -> MapSeries {
        MapSeries {
            geometry: geometry(),
            maps: times
                .iter()
                .map(|&time| TimedMap {
                    time,
                    occupancy: vec![0.0; 96],
                })
                .collect(),
        }
    }

    #[test]
    fn cells_follow_the_grid_convention() {
        let g = geometry();
        assert_eq!(g.cell_of(Point::new(-3.0, -2.0)), Some(Cell::new(0, 0)));
        assert_eq!(g.cell_of(Point::new(-2.51, -1.49)), Some(Cell::new(0, 1)));
        // Far edges belong to the last cell; beyond them is outside.
        assert_eq!(g.cell_of(Point::new(3.0, 2.0)), Some(Cell::new(11, 7)));
        assert_eq!(g.cell_of(Point::new(3.0 + 1e-9, 0.0)), None);
        assert_eq!(g.cell_of(Point::new(0.0, -2.0 - 1e-9)), None);
        assert_eq!(g.centre(Cell::new(0, 0)), Point::new(-2.75, -1.75));
        assert_eq!(g.index(Cell::new(3, 2)), 2 * 12 + 3);
        assert_eq!(g.offset(Cell::new(0, 7), -1, 0), None);
        assert_eq!(g.offset(Cell::new(0, 7), 1, 0), Some(Cell::new(1, 7)));
        assert_eq!(g.offset(Cell::new(0, 7), 0, 1), None);
    }

    #[test]
    fn the_geometry_matches_a_grid() {
        let grid = Grid::paper();
        let g = MapGeometry::from(&grid);
        let p = Point::new(12.3, -7.9);
        assert_eq!(g.cell_of(p), grid.cell_of(p.x, p.y));
        let c = Cell::new(17, 33);
        let (x, y) = grid.cell_centre(c);
        assert_eq!(g.centre(c), Point::new(x, y));
    }

    /// The nearest map, the later one at a midpoint, the last one beyond the last midpoint.
    #[test]
    fn the_nearest_map_holds() {
        let s = series(&[10.0, 10.5, 11.0, 13.0]);
        let at = |t| s.map_at(t);
        assert_eq!((at(9.0), at(10.0), at(10.24), at(10.25)), (0, 0, 0, 1));
        assert_eq!((at(10.74), at(10.75), at(11.99), at(12.0)), (1, 2, 2, 3));
        assert_eq!(at(100.0), 3);
        assert_eq!(s.constant_from(), 12.0);
        assert_eq!(series(&[4.0]).constant_from(), 4.0);
        assert_eq!(series(&[4.0]).map_at(9.0), 0);
    }

    #[test]
    fn bad_series_are_refused() {
        assert_eq!(series(&[]).validate(), Err(PlanError::NoMap));
        assert_eq!(series(&[0.0, 1.0]).validate(), Ok(()));
        let mut s = series(&[0.0, 1.0]);
        s.maps[1].occupancy.pop();
        let size = Err(PlanError::SizeMismatch {
            map: 1,
            len: 95,
            expected: 96,
        });
        assert_eq!(s.validate(), size);
        let s = series(&[0.0, 0.0]);
        assert!(matches!(
            s.validate(),
            Err(PlanError::TimeNotIncreasing { map: 1, .. })
        ));
        let s = series(&[0.0, f64::NAN]);
        assert!(matches!(
            s.validate(),
            Err(PlanError::NonFiniteTime { map: 1, .. })
        ));
        for value in [f64::NAN, -0.01, 1.01, f64::INFINITY] {
            let mut s = series(&[0.0, 1.0]);
            s.maps[1].occupancy[7] = value;
            match s.validate() {
                Err(PlanError::BadProbability {
                    map: 1,
                    index: 7,
                    value: v,
                }) => {
                    assert!(v.is_nan() && value.is_nan() || v == value)
                }
                other => panic!("{value}: {other:?}"),
            }
        }
    }

    #[test]
    fn bad_geometry_is_refused() {
        type Spoil = fn(&mut MapGeometry);
        let spoilt: [(&str, Spoil); 5] = [
            ("origin_x", |g| g.origin_x = f64::NAN),
            ("origin_y", |g| g.origin_y = f64::INFINITY),
            ("resolution", |g| g.resolution = 0.0),
            ("nx", |g| g.nx = 0),
            ("nx", |g| g.nx = usize::MAX),
        ];
        for (field, spoil) in spoilt {
            let mut s = series(&[0.0]);
            spoil(&mut s.geometry);
            match s.validate() {
                Err(PlanError::InvalidGeometry { name, .. }) => assert_eq!(name, field),
                other => panic!("{field}: {other:?}"),
            }
        }
    }

    #[test]
    fn endpoints_must_be_finite_and_inside() {
        let s = series(&[0.0]);
        let start = Endpoint::Start;
        assert_eq!(
            s.endpoint_cell(start, Point::new(0.1, 0.1)),
            Ok(Cell::new(6, 4))
        );
        assert!(matches!(
            s.endpoint_cell(start, Point::new(f64::NAN, 0.0)),
            Err(PlanError::NonFinitePoint {
                endpoint: Endpoint::Start,
                ..
            })
        ));
        assert!(matches!(
            s.endpoint_cell(Endpoint::Goal, Point::new(0.0, 2.5)),
            Err(PlanError::OutsideField {
                endpoint: Endpoint::Goal,
                ..
            })
        ));
    }
}

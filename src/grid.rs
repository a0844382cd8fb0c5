//! Field geometry and the one place where index conventions live.
//!
//! Conventions (used by every other module and by the published messages):
//! - the field R is the rectangle `[origin_x, origin_x + length] x [origin_y, origin_y + width]`
//!   in the map frame; `origin` is its lower-left corner;
//! - cell [`Cell`] `{ ix, iy }` (column `ix` along x, row `iy` along y) covers `[origin_x + ix*res, origin_x + (ix+1)*res)` and likewise in y, so
//!   its centre is `origin + (i + 0.5) * res`;
//! - heading bin `k` is centred on `k * d_theta` and covers `[(k - 0.5) d_theta, (k + 0.5) d_theta)`,
//!   so the headings 0, pi/2, pi, 3pi/2 are bin centres whenever `heading_bins` is a multiple of 4;
//! - a belief over the whole field is stored as `[k][iy][ix]`, x fastest (the OccupancyGrid order
//!   within one heading layer);
//! - every function taking a state cell takes the heading bin first, then the cell:
//!   `(k, cell)`, as in [`Grid::index`] and [`crate::Belief::get`].

use std::f64::consts::{PI, TAU};

use crate::error::ConfigError;

/// The discretised state space X = R x Theta.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    /// x of the field's lower-left corner (m).
    pub origin_x: f64,
    /// y of the field's lower-left corner (m).
    pub origin_y: f64,
    /// Side of a square cell (m).
    pub resolution: f64,
    /// Cells along x (the field's length).
    pub nx: usize,
    /// Cells along y (the field's width).
    pub ny: usize,
    /// Heading bins over [0, 2*pi).
    pub heading_bins: usize,
}

impl Grid {
    /// Builds the grid of a field `length` (x) by `width` (y) metres whose lower-left corner is
    /// `(origin_x, origin_y)`. The length and width must be whole multiples of `resolution`
    /// (to 1e-6 of a cell), so that the cells tile R exactly and |R| is the cells' total area.
    pub fn new(
        length: f64,
        width: f64,
        origin_x: f64,
        origin_y: f64,
        resolution: f64,
        heading_bins: usize,
    ) -> Result<Self, ConfigError> {
        for (name, v) in [
            ("field.length", length),
            ("field.width", width),
            ("field.origin_x", origin_x),
            ("field.origin_y", origin_y),
            ("resolution", resolution),
        ] {
            if !v.is_finite() {
                return Err(ConfigError::NotFinite { name, value: v });
            }
        }
        for (name, v) in [
            ("field.length", length),
            ("field.width", width),
            ("resolution", resolution),
        ] {
            if v <= 0.0 {
                return Err(ConfigError::NotPositive { name, value: v });
            }
        }
        if heading_bins < 4 {
            return Err(ConfigError::OutOfRange {
                name: "heading_bins",
                value: heading_bins as f64,
                min: 4.0,
                max: f64::INFINITY,
            });
        }
        let cells = |name: &'static str, extent: f64| -> Result<usize, ConfigError> {
            let n = (extent / resolution).round();
            if n < 1.0 || ((n * resolution - extent) / resolution).abs() > 1e-6 {
                return Err(ConfigError::NotMultipleOfResolution {
                    name,
                    extent,
                    resolution,
                });
            }
            Ok(n as usize)
        };
        Ok(Self {
            origin_x,
            origin_y,
            resolution,
            nx: cells("field.length", length)?,
            ny: cells("field.width", width)?,
            heading_bins,
        })
    }

    /// The paper's field: 60 x 40 m centred on the origin, 1 m cells, 36 heading bins.
    pub fn paper() -> Self {
        Self::new(60.0, 40.0, -30.0, -20.0, 1.0, 36).expect("the paper's field is valid")
    }

    /// Field extent along x (m).
    pub fn length(&self) -> f64 {
        self.nx as f64 * self.resolution
    }

    /// Field extent along y (m).
    pub fn width(&self) -> f64 {
        self.ny as f64 * self.resolution
    }

    /// |R|, the field's area (m^2).
    pub fn area(&self) -> f64 {
        self.length() * self.width()
    }

    /// Area of one cell (m^2).
    pub fn cell_area(&self) -> f64 {
        self.resolution * self.resolution
    }

    /// Width of one heading bin (rad).
    pub fn d_theta(&self) -> f64 {
        TAU / self.heading_bins as f64
    }

    /// Volume of one state cell, cell_area * d_theta (m^2 rad): density = mass / cell_volume.
    pub fn cell_volume(&self) -> f64 {
        self.cell_area() * self.d_theta()
    }

    /// Number of (x, y) cells.
    pub fn cells_xy(&self) -> usize {
        self.nx * self.ny
    }

    /// Number of (x, y, theta) cells.
    pub fn cells(&self) -> usize {
        self.cells_xy() * self.heading_bins
    }

    /// The uniform density 1/(2*pi*|R|) of an undetected obstacle, the paper's threshold.
    pub fn uniform_density(&self) -> f64 {
        1.0 / (TAU * self.area())
    }

    /// Whether (x, y) lies in the closed field rectangle.
    pub fn contains(&self, x: f64, y: f64) -> bool {
        let (u, v) = (x - self.origin_x, y - self.origin_y);
        (0.0..=self.length()).contains(&u) && (0.0..=self.width()).contains(&v)
    }

    /// The cell holding (x, y); points on the far edges belong to the last cell.
    pub fn cell_of(&self, x: f64, y: f64) -> Option<Cell> {
        if !self.contains(x, y) {
            return None;
        }
        let ix = (((x - self.origin_x) / self.resolution) as usize).min(self.nx - 1);
        let iy = (((y - self.origin_y) / self.resolution) as usize).min(self.ny - 1);
        Some(Cell { ix, iy })
    }

    /// Centre of `cell` in the map frame.
    pub fn cell_centre(&self, cell: Cell) -> (f64, f64) {
        (
            self.origin_x + (cell.ix as f64 + 0.5) * self.resolution,
            self.origin_y + (cell.iy as f64 + 0.5) * self.resolution,
        )
    }

    /// Heading of bin k's centre (rad, in [0, 2*pi)).
    pub fn bin_heading(&self, k: usize) -> f64 {
        k as f64 * self.d_theta()
    }

    /// The heading bin holding angle `theta` (any real angle).
    pub fn bin_of(&self, theta: f64) -> usize {
        let k = (wrap_angle(theta) / self.d_theta()).round() as usize;
        k % self.heading_bins
    }

    /// Flat index of state cell (k, `cell`) in a full-field belief, `[k][iy][ix]`.
    pub fn index(&self, k: usize, cell: Cell) -> usize {
        debug_assert!(k < self.heading_bins && cell.iy < self.ny && cell.ix < self.nx);
        (k * self.ny + cell.iy) * self.nx + cell.ix
    }

    /// The coarse level for cells of side about `coarse_cell` (m) and at least `coarse_bins`
    /// heading bins: xy factor f = the largest integer <= coarse_cell / resolution that divides
    /// both nx and ny, heading factor h = the largest divisor of heading_bins leaving at least
    /// `coarse_bins` bins. [`Level::FINE`] (no coarse level) when f < 2, so a grid already as
    /// coarse as the paper's 1 m cells has none.
    pub fn coarse_level(&self, coarse_cell: f64, coarse_bins: usize) -> Level {
        let most = (coarse_cell / self.resolution * (1.0 + 1e-9)).floor();
        if most.is_nan() || most < 2.0 {
            return Level::FINE;
        }
        let most = most.min(self.nx.min(self.ny) as f64) as usize;
        let Some(xy) = (2..=most)
            .rev()
            .find(|f| self.nx.is_multiple_of(*f) && self.ny.is_multiple_of(*f))
        else {
            return Level::FINE;
        };
        let heading = (1..=self.heading_bins)
            .rev()
            .find(|h| {
                self.heading_bins.is_multiple_of(*h) && self.heading_bins / h >= coarse_bins.max(1)
            })
            .unwrap_or(1);
        Level { xy, heading }
    }

    /// The grid of `level`: the same field in cells of side `xy * resolution` and
    /// `heading_bins / heading` bins. `level` must divide the grid (as [`Grid::coarse_level`]'s do).
    pub fn coarsened(&self, level: Level) -> Grid {
        assert!(
            level.xy >= 1
                && level.heading >= 1
                && self.nx.is_multiple_of(level.xy)
                && self.ny.is_multiple_of(level.xy)
                && self.heading_bins.is_multiple_of(level.heading),
            "{level:?} does not divide the grid"
        );
        Grid {
            origin_x: self.origin_x,
            origin_y: self.origin_y,
            resolution: self.resolution * level.xy as f64,
            nx: self.nx / level.xy,
            ny: self.ny / level.xy,
            heading_bins: self.heading_bins / level.heading,
        }
    }

    /// The whole field as a window.
    pub fn full_window(&self) -> Window {
        Window {
            x0: 0,
            y0: 0,
            nx: self.nx,
            ny: self.ny,
        }
    }
}

/// An (x, y) cell of a grid: column `ix` (along x) and row `iy` (along y), both from the
/// field's lower-left corner.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Cell {
    /// Column, along x.
    pub ix: usize,
    /// Row, along y.
    pub iy: usize,
}

impl Cell {
    /// The cell in column `ix`, row `iy`.
    pub const fn new(ix: usize, iy: usize) -> Self {
        Self { ix, iy }
    }
}

/// How a belief is sampled relative to the field's grid: `xy` x `xy` blocks of cells and `heading`
/// heading bins per cell of its own grid ([`Grid::coarsened`]). [`Level::FINE`] is the field's grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Level {
    /// Field cells per side of one cell of this level.
    pub xy: usize,
    /// Field heading bins per heading bin of this level.
    pub heading: usize,
}

impl Level {
    /// The field's own grid.
    pub const FINE: Level = Level { xy: 1, heading: 1 };

    /// Whether this is the field's own grid.
    pub fn is_fine(&self) -> bool {
        *self == Level::FINE
    }
}

/// A rectangle of (x, y) cells: `[x0, x0 + nx) x [y0, y0 + ny)` in grid indices.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Window {
    /// First column.
    pub x0: usize,
    /// First row.
    pub y0: usize,
    /// Columns.
    pub nx: usize,
    /// Rows.
    pub ny: usize,
}

impl Window {
    /// Number of (x, y) cells in the window.
    pub fn cells(&self) -> usize {
        self.nx * self.ny
    }

    /// One past the last column.
    pub fn x1(&self) -> usize {
        self.x0 + self.nx
    }

    /// One past the last row.
    pub fn y1(&self) -> usize {
        self.y0 + self.ny
    }

    /// Whether grid cell `cell` lies in the window.
    pub fn contains(&self, cell: Cell) -> bool {
        (self.x0..self.x1()).contains(&cell.ix) && (self.y0..self.y1()).contains(&cell.iy)
    }

    /// The window grown by `margin` cells on every side, clipped to `grid`.
    pub fn grown(&self, margin: usize, grid: &Grid) -> Window {
        let x0 = self.x0.saturating_sub(margin);
        let y0 = self.y0.saturating_sub(margin);
        let x1 = (self.x1() + margin).min(grid.nx);
        let y1 = (self.y1() + margin).min(grid.ny);
        Window {
            x0,
            y0,
            nx: x1 - x0,
            ny: y1 - y0,
        }
    }

    /// The smallest window holding both.
    pub fn union(&self, other: &Window) -> Window {
        let x0 = self.x0.min(other.x0);
        let y0 = self.y0.min(other.y0);
        let x1 = self.x1().max(other.x1());
        let y1 = self.y1().max(other.y1());
        Window {
            x0,
            y0,
            nx: x1 - x0,
            ny: y1 - y0,
        }
    }

    /// The overlap of both, or `None` when they are disjoint.
    pub fn intersection(&self, other: &Window) -> Option<Window> {
        let x0 = self.x0.max(other.x0);
        let y0 = self.y0.max(other.y0);
        let x1 = self.x1().min(other.x1());
        let y1 = self.y1().min(other.y1());
        (x0 < x1 && y0 < y1).then(|| Window {
            x0,
            y0,
            nx: x1 - x0,
            ny: y1 - y0,
        })
    }

    /// The cells of `level`'s grid that hold this window's cells (blocks of `level.xy`).
    pub fn coarsened(&self, level: Level) -> Window {
        let f = level.xy;
        let (x0, y0) = (self.x0 / f, self.y0 / f);
        Window {
            x0,
            y0,
            nx: self.x1().div_ceil(f) - x0,
            ny: self.y1().div_ceil(f) - y0,
        }
    }

    /// The field cells of this window of `level`'s grid.
    pub fn refined(&self, level: Level) -> Window {
        let f = level.xy;
        Window {
            x0: self.x0 * f,
            y0: self.y0 * f,
            nx: self.nx * f,
            ny: self.ny * f,
        }
    }

    /// Offset of grid cell `cell` within one heading layer of the window.
    pub fn offset(&self, cell: Cell) -> usize {
        debug_assert!(self.contains(cell));
        (cell.iy - self.y0) * self.nx + (cell.ix - self.x0)
    }
}

/// A planar pose in the map frame: position (m) and yaw (rad, counter-clockwise from +x).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose2 {
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
    /// Yaw (rad).
    pub yaw: f64,
}

impl Pose2 {
    /// A pose from its parts.
    pub fn new(x: f64, y: f64, yaw: f64) -> Self {
        Self { x, y, yaw }
    }

    /// Whether every number is finite.
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.yaw.is_finite()
    }

    /// A point given in this pose's frame, expressed in the parent frame.
    pub fn transform(&self, local: Pose2) -> Pose2 {
        let (s, c) = self.yaw.sin_cos();
        Pose2 {
            x: self.x + c * local.x - s * local.y,
            y: self.y + s * local.x + c * local.y,
            yaw: wrap_angle(self.yaw + local.yaw),
        }
    }
}

/// The same angle in [0, 2*pi).
pub fn wrap_angle(theta: f64) -> f64 {
    let t = theta.rem_euclid(TAU);
    // rem_euclid can return TAU itself for tiny negative inputs.
    if t >= TAU {
        0.0
    } else {
        t
    }
}

/// The signed difference a - b in (-pi, pi].
pub fn angle_diff(a: f64, b: f64) -> f64 {
    let d = wrap_angle(a - b);
    if d > PI {
        d - TAU
    } else {
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_grid_has_2400_cells_and_the_papers_threshold() {
        let g = Grid::paper();
        assert_eq!((g.nx, g.ny, g.cells_xy()), (60, 40, 2400));
        assert_eq!(g.area(), 2400.0);
        assert!((g.uniform_density() - 1.0 / (4800.0 * PI)).abs() < 1e-18);
    }

    #[test]
    fn cells_and_bins_follow_the_stated_conventions() {
        let g = Grid::paper();
        assert_eq!(g.cell_of(-30.0, -20.0), Some(Cell::new(0, 0)));
        assert_eq!(g.cell_of(30.0, 20.0), Some(Cell::new(59, 39)));
        assert_eq!(g.cell_of(-29.5, -19.01), Some(Cell::new(0, 0)));
        assert_eq!(g.cell_of(30.01, 0.0), None);
        assert_eq!(g.cell_centre(Cell::new(0, 0)), (-29.5, -19.5));
        assert_eq!(g.bin_of(0.0), 0);
        assert_eq!(g.bin_of(-0.01), 0);
        assert_eq!(g.bin_of(PI), 18);
        assert_eq!(g.bin_of(-PI), 18);
        assert_eq!(g.bin_of(TAU - 0.01), 0);
        assert_eq!(g.index(1, Cell::new(0, 0)), 2400);
    }

    #[test]
    fn bad_fields_are_refused_with_the_parameter_named() {
        assert!(matches!(
            Grid::new(0.0, 40.0, 0.0, 0.0, 1.0, 36),
            Err(ConfigError::NotPositive {
                name: "field.length",
                ..
            })
        ));
        assert!(matches!(
            Grid::new(60.0, 40.0, 0.0, 0.0, f64::NAN, 36),
            Err(ConfigError::NotFinite {
                name: "resolution",
                ..
            })
        ));
        assert!(matches!(
            Grid::new(60.5, 40.0, 0.0, 0.0, 1.0, 36),
            Err(ConfigError::NotMultipleOfResolution {
                name: "field.length",
                ..
            })
        ));
        assert!(Grid::new(40.0, 40.0, 0.0, 0.0, 0.1, 72).is_ok());
    }

    #[test]
    fn angles_wrap_at_plus_minus_pi() {
        assert_eq!(wrap_angle(-1e-300), 0.0);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-15);
        assert!((angle_diff(0.1, TAU - 0.1) - 0.2).abs() < 1e-12);
        assert!((angle_diff(PI, -PI)).abs() < 1e-12);
        assert!((angle_diff(-PI / 2.0, PI / 2.0) - PI).abs() < 1e-12);
    }

    #[test]
    fn windows_grow_clip_and_intersect() {
        let g = Grid::paper();
        let w = Window {
            x0: 2,
            y0: 3,
            nx: 4,
            ny: 5,
        };
        assert_eq!(
            w.grown(3, &g),
            Window {
                x0: 0,
                y0: 0,
                nx: 9,
                ny: 11
            }
        );
        assert_eq!(g.full_window().grown(5, &g), g.full_window());
        let v = Window {
            x0: 5,
            y0: 0,
            nx: 10,
            ny: 4,
        };
        assert_eq!(
            w.intersection(&v),
            Some(Window {
                x0: 5,
                y0: 3,
                nx: 1,
                ny: 1
            })
        );
        assert_eq!(
            w.union(&v),
            Window {
                x0: 2,
                y0: 0,
                nx: 13,
                ny: 8
            }
        );
        assert_eq!(w.offset(Cell::new(3, 4)), 4 + 1);
    }
}

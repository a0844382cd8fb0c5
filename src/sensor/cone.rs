//! The field of view: the [`Cone`] at the vehicle pose, the sector geometry behind it, and its
//! [`Coverage`] of the grid's cells (docs/MODEL.md "Cell-integrated likelihoods").

use std::f64::consts::PI;

use super::{cells_meeting, crop, positive_bounds, SensorParams};
use crate::belief::add_blocks;
use crate::grid::{Cell, Grid, Level, Pose2, Window};

/// How many times a cell cut by the cone's edge is halved when its coverage is measured: depth 5
/// resolves the edge to 1/32 of a cell.
///
/// The error bound: a leaf square (side 1/32 of the cell) that the edge cuts is counted by its
/// midpoint, as 0 or 1. Against a straight edge that errs by at most half the leaf's area (the
/// side of the edge holding the midpoint holds at least half the square, as a line through the
/// centre halves it), and a straight line crosses at most 2 * 32 - 1 leaves of a cell, so each
/// straight edge crossing a cell puts its coverage off by at most 63 / 2048 = 3.1 % of the
/// cell; the arc, whose radius is many cells, is nearly straight across one. The errors of the
/// leaves along an edge have both signs and largely cancel: docs/MODEL.md gives the error
/// measured.
const COVERAGE_DEPTH: u32 = 5;

impl SensorParams {
    /// The field of view at `vehicle`.
    pub fn cone(&self, vehicle: Pose2) -> Cone {
        Cone {
            apex: vehicle,
            range: self.range,
            half_angle: 0.5 * self.angle,
        }
    }
}

/// The field of view: a circular sector of radius `range` and half-angle `half_angle` about the
/// apex's yaw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cone {
    /// Vehicle pose.
    pub apex: Pose2,
    /// Radius (m).
    pub range: f64,
    /// Half the aperture (rad).
    pub half_angle: f64,
}

impl Cone {
    /// Whether point (x, y) is inside the cone. The cone is closed: its edges and arc count as
    /// inside, and so does the apex.
    pub fn contains(&self, x: f64, y: f64) -> bool {
        Sector::new(self).contains(x, y)
    }
}

/// A cone prepared for many point and square tests: no trigonometry per test.
struct Sector {
    apex: (f64, f64),
    range: f64,
    range2: f64,
    /// Unit vector along the apex's yaw.
    axis: (f64, f64),
    cos_half: f64,
    cos2_half: f64,
    /// The aperture is the whole circle: a disc with no radial edges.
    disc: bool,
    /// The ends of the two radial edges on the arc.
    edge_ends: [(f64, f64); 2],
}

impl Sector {
    fn new(cone: &Cone) -> Self {
        let (sy, cy) = cone.apex.yaw.sin_cos();
        let cos_half = cone.half_angle.cos();
        let edge_ends = [-1.0, 1.0].map(|side| {
            let (s, c) = (cone.apex.yaw + side * cone.half_angle).sin_cos();
            (cone.apex.x + cone.range * c, cone.apex.y + cone.range * s)
        });
        Self {
            apex: (cone.apex.x, cone.apex.y),
            range: cone.range,
            range2: cone.range * cone.range,
            axis: (cy, sy),
            cos_half,
            cos2_half: cos_half * cos_half,
            disc: cone.half_angle >= PI,
            edge_ends,
        }
    }

    /// Inside iff within the range and the angle to the axis is at most the half-angle, i.e.
    /// dot(p, axis) >= |p| cos(half): squared, with the sign of cos(half) deciding the side.
    fn contains(&self, x: f64, y: f64) -> bool {
        let (dx, dy) = (x - self.apex.0, y - self.apex.1);
        let d2 = dx * dx + dy * dy;
        if d2 > self.range2 {
            return false;
        }
        if self.disc || d2 == 0.0 {
            return true;
        }
        let dot = dx * self.axis.0 + dy * self.axis.1;
        if self.cos_half >= 0.0 {
            dot >= 0.0 && dot * dot >= d2 * self.cos2_half
        } else {
            dot >= 0.0 || dot * dot <= d2 * self.cos2_half
        }
    }

    /// The axis-aligned bounding box `(x_min, y_min, x_max, y_max)` of the sector: the apex, the
    /// two edge ends, and the arc's extreme points along +-x and +-y that the aperture includes.
    fn bounding_box(&self) -> (f64, f64, f64, f64) {
        let ((ax, ay), r) = (self.apex, self.range);
        if self.disc {
            return (ax - r, ay - r, ax + r, ay + r);
        }
        let mut points = vec![(ax, ay)];
        points.extend(self.edge_ends);
        for (ux, uy) in [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)] {
            // The direction itself, not the point at distance r, whose rounding could put it
            // just beyond the range.
            if ux * self.axis.0 + uy * self.axis.1 >= self.cos_half {
                points.push((ax + r * ux, ay + r * uy));
            }
        }
        points.iter().fold(
            (
                f64::INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NEG_INFINITY,
            ),
            |(x0, y0, x1, y1), &(x, y)| (x0.min(x), y0.min(y), x1.max(x), y1.max(y)),
        )
    }

    /// Whether the cone's boundary (arc circle and radial edges) may meet the closed square
    /// `[x0, x0 + side] x [y0, y0 + side]`. Conservative: it may say yes for a square the arc's
    /// circle meets outside the aperture, never no for a square the boundary meets. A square the
    /// boundary does not meet lies wholly inside or wholly outside the cone.
    fn boundary_meets(&self, x0: f64, y0: f64, side: f64) -> bool {
        let eps = 1e-9 * side;
        let (lo, hi) = ((x0 - eps, y0 - eps), (x0 + side + eps, y0 + side + eps));
        let (ax, ay) = self.apex;
        // The circle meets the square iff the nearest point is within the radius and the
        // farthest corner beyond it.
        let near_x = ax.clamp(lo.0, hi.0) - ax;
        let near_y = ay.clamp(lo.1, hi.1) - ay;
        let far_x = (lo.0 - ax).abs().max((hi.0 - ax).abs());
        let far_y = (lo.1 - ay).abs().max((hi.1 - ay).abs());
        if near_x * near_x + near_y * near_y <= self.range2
            && far_x * far_x + far_y * far_y >= self.range2
        {
            return true;
        }
        !self.disc
            && self
                .edge_ends
                .iter()
                .any(|&end| segment_meets_box(self.apex, end, lo, hi))
    }

    /// The fraction of the square `[x0, x0 + side] x [y0, y0 + side]` inside the cone: exactly 0
    /// or 1 when the boundary misses the square, else the mean over its quarters, down to
    /// `depth` halvings and then the midpoint rule.
    fn square_fraction(&self, x0: f64, y0: f64, side: f64, depth: u32) -> f64 {
        let h = 0.5 * side;
        if depth == 0 || !self.boundary_meets(x0, y0, side) {
            return if self.contains(x0 + h, y0 + h) {
                1.0
            } else {
                0.0
            };
        }
        0.25 * (self.square_fraction(x0, y0, h, depth - 1)
            + self.square_fraction(x0 + h, y0, h, depth - 1)
            + self.square_fraction(x0, y0 + h, h, depth - 1)
            + self.square_fraction(x0 + h, y0 + h, h, depth - 1))
    }
}

/// Whether the segment p-q meets the closed box `[lo, hi]` (Liang-Barsky clipping).
fn segment_meets_box(p: (f64, f64), q: (f64, f64), lo: (f64, f64), hi: (f64, f64)) -> bool {
    let (mut t0, mut t1) = (0.0_f64, 1.0_f64);
    for (start, delta, low, high) in [(p.0, q.0 - p.0, lo.0, hi.0), (p.1, q.1 - p.1, lo.1, hi.1)] {
        if delta == 0.0 {
            if start < low || start > high {
                return false;
            }
        } else {
            let (a, b) = ((low - start) / delta, (high - start) / delta);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
            if t0 > t1 {
                return false;
            }
        }
    }
    true
}

/// Fraction of each (x, y) cell that lies inside a cone, over the window bounding it.
#[derive(Debug, Clone, PartialEq)]
pub struct Coverage {
    /// Cells the cone touches; `None` when the cone misses the field.
    pub window: Option<Window>,
    /// Fraction in [0, 1] per cell of the window, `[iy - y0][ix - x0]`.
    pub fraction: Vec<f64>,
}

impl Coverage {
    /// The coverage of the cells of `level` (a coarse cell's fraction is the mean of its field
    /// cells'): what a coarse belief's negative information reads. With it the coarse update
    /// is exactly the field-level update of the refined belief, coarsened again, and the cone
    /// is not measured a second time on cells where its edge would be resolved f times worse.
    pub fn coarsened(&self, level: Level) -> Coverage {
        let Some(w) = self.window else {
            return self.clone();
        };
        let f = level.xy;
        let coarse = w.coarsened(level);
        let mut fraction = vec![0.0; coarse.cells()];
        let share = 1.0 / (f * f) as f64;
        add_blocks(w, &self.fraction, f, share, coarse, &mut fraction);
        Coverage {
            window: Some(coarse),
            fraction,
        }
    }

    /// The fraction of grid cell `cell` inside the cone; 0 outside the window.
    pub fn get(&self, cell: Cell) -> f64 {
        match self.window {
            Some(w) if w.contains(cell) => self.fraction[w.offset(cell)],
            _ => 0.0,
        }
    }
}

/// The cone's coverage of every cell it touches. The window is the tightest rectangle of cells
/// with a positive fraction; cells the cone's boundary does not cut are exactly 0 or 1, cut cells
/// are measured adaptively (halved five times along the boundary, to 1/32 of a cell).
pub fn coverage(grid: &Grid, cone: &Cone) -> Coverage {
    let none = Coverage {
        window: None,
        fraction: Vec::new(),
    };
    if !(cone.apex.is_finite() && cone.range.is_finite() && cone.half_angle.is_finite()) {
        return none;
    }
    let sector = Sector::new(cone);
    let (bx0, by0, bx1, by1) = sector.bounding_box();
    let res = grid.resolution;
    let (x0, x1) = cells_meeting(bx0, bx1, grid.origin_x, res, grid.nx);
    let (y0, y1) = cells_meeting(by0, by1, grid.origin_y, res, grid.ny);
    if x0 >= x1 || y0 >= y1 {
        return none;
    }
    let nx = x1 - x0;
    let mut fraction = Vec::with_capacity(nx * (y1 - y0));
    for iy in y0..y1 {
        for ix in x0..x1 {
            let cx = grid.origin_x + ix as f64 * res;
            let cy = grid.origin_y + iy as f64 * res;
            fraction.push(sector.square_fraction(cx, cy, res, COVERAGE_DEPTH));
        }
    }
    let bounding = Window {
        x0,
        y0,
        nx,
        ny: y1 - y0,
    };
    match positive_bounds(&fraction, bounding) {
        None => none,
        Some(tight) => Coverage {
            fraction: crop(&fraction, bounding, tight, 1),
            window: Some(tight),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensor::SensorParams;
    use std::f64::consts::{FRAC_PI_2, TAU};

    #[test]
    fn cone_contains_across_the_wrap_at_pi() {
        // Looking along -x (yaw pi), aperture 60 degrees: points just above and below the -x
        // axis are inside although their atan2 are +pi - 0.1 and -pi + 0.1.
        let cone = SensorParams::default().cone(Pose2::new(1.0, 2.0, PI));
        assert!(cone.contains(1.0 - 5.0, 2.0 + 0.5));
        assert!(cone.contains(1.0 - 5.0, 2.0 - 0.5));
        assert!(cone.contains(1.0, 2.0), "the apex");
        assert!(!cone.contains(1.0 + 5.0, 2.0), "behind");
        assert!(!cone.contains(1.0 - 10.5, 2.0), "beyond the range");
        // On the edge (30 degrees off the axis, inside the range) counts as inside.
        let (s, c) = (PI + PI / 6.0).sin_cos();
        assert!(cone.contains(1.0 + 9.0 * c, 2.0 + 9.0 * s));
        let (s, c) = (PI + PI / 6.0 + 1e-6).sin_cos();
        assert!(!cone.contains(1.0 + 9.0 * c, 2.0 + 9.0 * s));
        // Yaw -pi is the same cone.
        let same = SensorParams::default().cone(Pose2::new(1.0, 2.0, -PI));
        assert!(same.contains(1.0 - 5.0, 2.0 - 0.5));
    }

    /// The fraction of `cell` inside the cone by brute force, 100 x 100 midpoints.
    fn fine_fraction(grid: &Grid, cone: &Cone, cell: Cell) -> f64 {
        let n = 100;
        let h = grid.resolution / n as f64;
        let (x0, y0) = (
            grid.origin_x + cell.ix as f64 * grid.resolution,
            grid.origin_y + cell.iy as f64 * grid.resolution,
        );
        let inside = (0..n * n)
            .filter(|i| {
                cone.contains(
                    x0 + (i % n) as f64 * h + h / 2.0,
                    y0 + (i / n) as f64 * h + h / 2.0,
                )
            })
            .count();
        inside as f64 / (n * n) as f64
    }

    #[test]
    fn coverage_is_exact_off_the_edge_and_close_on_it() {
        let g = Grid::paper();
        let params = SensorParams::default();
        for pose in [
            Pose2::new(0.3, -0.7, 0.4),
            Pose2::new(-25.2, 15.1, -2.9),
            Pose2::new(10.0, 0.0, FRAC_PI_2),
        ] {
            let cone = params.cone(pose);
            let cov = coverage(&g, &cone);
            let w = cov.window.expect("the cone is in the field");
            let near = w.grown(2, &g);
            let mut worst: f64 = 0.0;
            for iy in 0..g.ny {
                for ix in 0..g.nx {
                    let f = cov.get(Cell::new(ix, iy));
                    if !near.contains(Cell::new(ix, iy)) {
                        assert_eq!(f, 0.0);
                        continue;
                    }
                    let (x0, y0) = (
                        g.origin_x + ix as f64 * g.resolution,
                        g.origin_y + iy as f64 * g.resolution,
                    );
                    let corners = [
                        (x0, y0),
                        (x0 + 1.0, y0),
                        (x0, y0 + 1.0),
                        (x0 + 1.0, y0 + 1.0),
                    ];
                    // The default aperture is below pi, so the cone is convex: all four corners
                    // inside means the cell is.
                    if corners.iter().all(|&(x, y)| cone.contains(x, y)) {
                        assert_eq!(f, 1.0, "cell ({ix}, {iy}) is wholly inside");
                    }
                    let truth = fine_fraction(&g, &cone, Cell::new(ix, iy));
                    if !w.contains(Cell::new(ix, iy)) {
                        assert_eq!(f, 0.0);
                        assert_eq!(truth, 0.0, "cell ({ix}, {iy}) outside the window is cut");
                    }
                    worst = worst.max((f - truth).abs());
                }
            }
            assert!(worst < 0.01, "worst cut cell off by {worst}");
        }
    }

    #[test]
    fn coverage_area_is_the_sector_area() {
        let g = Grid::paper();
        for (range, angle) in [(10.0, FRAC_PI_2 / 1.5), (7.5, 4.0), (12.0, TAU)] {
            let params = SensorParams {
                range,
                angle,
                ..SensorParams::default()
            };
            let cov = coverage(&g, &params.cone(Pose2::new(1.3, -2.2, 0.7)));
            let area: f64 = cov.fraction.iter().sum::<f64>() * g.cell_area();
            let sector = 0.5 * range * range * angle;
            assert!(
                (area - sector).abs() < 2e-3 * sector,
                "range {range}, angle {angle}: {area} vs {sector}"
            );
        }
    }

    #[test]
    fn coverage_clips_to_the_field_and_misses_it() {
        let g = Grid::paper();
        let params = SensorParams::default();
        // Looking out of the field from outside it.
        let away = coverage(&g, &params.cone(Pose2::new(-35.0, 0.0, PI)));
        assert_eq!(away.window, None);
        assert!(away.fraction.is_empty());
        // At the left wall looking out: nothing inside but the cells at the apex.
        let wall = coverage(&g, &params.cone(Pose2::new(-29.5, 0.0, PI)));
        let w = wall.window.unwrap();
        assert_eq!((w.x0, w.nx), (0, 1));
        // Straddling the wall: the window starts at column 0.
        let straddle = coverage(&g, &params.cone(Pose2::new(-33.0, 0.0, 0.0)));
        let w = straddle.window.unwrap();
        assert_eq!(w.x0, 0);
        // The arc's tip touches column 7 at the single point x = -23: coverage 0, so the
        // window ends before it.
        assert_eq!(w.x1(), 7);
    }
}

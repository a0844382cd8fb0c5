//! The sensor: a cone at the vehicle pose, Gaussian noise, the measurement update (eq. 1) and
//! negative information from what a scan did not see.
//!
//! The likelihood f(m | x) of a detection m = (x_m, y_m, theta_m) given the state
//! x = (x, y, theta) is
//!
//! ```text
//! f(m | x) = N(x_m - x; sigma_xy) * N(y_m - y; sigma_xy) * WN(theta_m - theta; sigma_theta)
//!            * [ (x, y) inside the cone ]
//! ```
//!
//! with N the normal density and WN the wrapped normal. It is integrated over each state cell
//! (the per-axis normal masses are erf differences, the heading mass a sum of a few wraps),
//! not sampled at the cell centre: at sigma_xy = 0.5 m on 1 m cells, centre sampling is 0.05
//! (detection on a cell corner) to 0.15 (detection at a cell centre) in total variation from the
//! cell-integrated Gaussian (measured in the tests below). The cone mask is the fraction of each
//! cell inside the cone, so a cell the cone's edge cuts in half weighs half.

mod erf;

use std::f64::consts::{PI, TAU};

use crate::belief::{add_blocks, coarsen_mass, Belief};
use crate::error::{ConfigError, EstimateError};
use crate::grid::{angle_diff, Cell, Grid, Level, Pose2, Window};
use crate::sum::LaneSum;

pub use erf::{erf, erfc, normal_mass};

/// How far the likelihood window reaches from the detection, in position standard deviations.
///
/// Six: the normal mass beyond 6 sigma on one side is 1e-9, three orders below the 1e-6 the
/// estimator holds mass sums to, so truncating there changes no posterior visibly, and the change
/// it makes to a score p_i is at most 2e-9 times the prior's peak density, far below the
/// threshold 1/(2*pi*|R|) for any grid (a 1 m / 36-bin cell caps the density at 5.7, a 0.1 m one
/// at 573). The window is (12 sigma / resolution + 1)^2 cells, 7 x 7 at the paper's scale.
pub const LIKELIHOOD_CUTOFF_SIGMAS: f64 = 6.0;

/// How many times a cell cut by the cone's edge is halved when its coverage is measured: depth 5
/// resolves the edge at 1/32 of a cell, so the coverage of a cut cell is within 0.5 % (measured:
/// worst 0.3 %; depth 4 gives 1.5 % at half the cost, about 50 us a scan at the paper's scale).
const COVERAGE_DEPTH: u32 = 5;

/// One detected obstacle in the map frame: position (m) and heading (rad).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Detection {
    /// x (m).
    pub x: f64,
    /// y (m).
    pub y: f64,
    /// Heading (rad).
    pub yaw: f64,
}

/// The `sensor.*` parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorParams {
    /// Cone radius R_s (m).
    pub range: f64,
    /// Cone full aperture Omega_r (rad).
    pub angle: f64,
    /// Position noise standard deviation (m).
    pub sigma_xy: f64,
    /// Heading noise standard deviation of the wrapped normal (rad).
    pub sigma_theta: f64,
    /// Probability P_d that an obstacle inside the cone is detected.
    pub detection_probability: f64,
}

impl Default for SensorParams {
    fn default() -> Self {
        Self {
            range: 10.0,
            angle: std::f64::consts::FRAC_PI_3,
            sigma_xy: 0.5,
            sigma_theta: 0.2,
            detection_probability: 0.9,
        }
    }
}

impl SensorParams {
    /// Checks every number (finite, positive, P_d in (0, 1], angle in (0, 2*pi]); the error
    /// names the parameter as docs/INTERFACE.md does (`sensor.range`, ...).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let all = [
            ("sensor.range", self.range),
            ("sensor.angle", self.angle),
            ("sensor.sigma_xy", self.sigma_xy),
            ("sensor.sigma_theta", self.sigma_theta),
            ("sensor.detection_probability", self.detection_probability),
        ];
        for (name, value) in all {
            if !value.is_finite() {
                return Err(ConfigError::NotFinite { name, value });
            }
        }
        for (name, value) in all {
            if value <= 0.0 {
                return Err(ConfigError::NotPositive { name, value });
            }
        }
        for (name, value, max) in [
            ("sensor.angle", self.angle, TAU),
            (
                "sensor.detection_probability",
                self.detection_probability,
                1.0,
            ),
        ] {
            if value > max {
                return Err(ConfigError::OutOfRange {
                    name,
                    value,
                    min: 0.0,
                    max,
                });
            }
        }
        Ok(())
    }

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

/// The cells of `grid` whose extent along one axis meets `[lo, hi]` (m), as a half-open index
/// range; empty when the interval misses the field.
fn cells_meeting(lo: f64, hi: f64, origin: f64, resolution: f64, n: usize) -> (usize, usize) {
    let first = ((lo - origin) / resolution).floor();
    let last = ((hi - origin) / resolution).floor();
    if !(first.is_finite() && last.is_finite()) || last < 0.0 || first >= n as f64 {
        return (0, 0);
    }
    let first = first.max(0.0) as usize;
    let last = (last.min(n as f64 - 1.0)) as usize;
    (first, last + 1)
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

/// The tightest window holding every positive value of `values` (laid out over `window`, one
/// layer), or `None` when none is positive.
fn positive_bounds(values: &[f64], window: Window) -> Option<Window> {
    let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
    for (i, &v) in values.iter().enumerate() {
        if v > 0.0 {
            let (ix, iy) = (window.x0 + i % window.nx, window.y0 + i / window.nx);
            x0 = x0.min(ix);
            y0 = y0.min(iy);
            x1 = x1.max(ix + 1);
            y1 = y1.max(iy + 1);
        }
    }
    (x1 > 0).then(|| Window {
        x0,
        y0,
        nx: x1 - x0,
        ny: y1 - y0,
    })
}

/// `layers` layers of `values` laid out over `from`, cut down to `to` (inside `from`).
fn crop(values: &[f64], from: Window, to: Window, layers: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(to.cells() * layers);
    for layer in values.chunks_exact(from.cells()).take(layers) {
        for iy in to.y0..to.y1() {
            let start = from.offset(Cell::new(to.x0, iy));
            out.extend_from_slice(&layer[start..start + to.nx]);
        }
    }
    out
}

/// f(m | x) integrated over each state cell and masked by the cone, on a window around the
/// detection; laid out as a belief, `[k][iy - y0][ix - x0]`. Values are relative (any constant
/// factor cancels in eq. 1 and eq. 4).
///
/// As computed by [`SensorParams::likelihood`], `values[c]` is the integral of f(m | x) over
/// state cell c times the cell's cone coverage (dimensionless); divided by the cell volume it
/// is the cell's mean likelihood density.
#[derive(Debug, Clone, PartialEq)]
pub struct Likelihood {
    /// Cells where the likelihood is not negligible.
    pub window: Window,
    /// Likelihood per state cell of the window.
    pub values: Vec<f64>,
}

impl Likelihood {
    /// The likelihood over the cells of `level` (the field-level one summed by overlap,
    /// [`coarsen_mass`]): cell-integrated likelihoods are additive, so this is the integral of
    /// f(m | x) over each coarse cell, and eq. 7 against a coarse belief with it is eq. 7 at the
    /// field level against the refined belief ([`crate::association::score`]).
    pub fn coarsened(&self, level: Level) -> Likelihood {
        let bins = self.values.len() / self.window.cells();
        let (window, values) = coarsen_mass(self.window, bins, &self.values, level);
        Likelihood { window, values }
    }
}

impl SensorParams {
    /// The likelihood of `detection`, or `None` when it is zero on every cell of the cone (a
    /// detection farther than [`LIKELIHOOD_CUTOFF_SIGMAS`] from the cone or the field) or the
    /// detection is not finite.
    ///
    /// Position: per axis the normal mass of each cell's extent, an erf difference. Heading: the
    /// wrapped normal's mass over each bin, the sum of the normal masses of the bin shifted by
    /// the multiples of 2*pi that reach within 9 sigma_theta (one term for a narrow sigma, more
    /// as it widens, so the bins always sum to 1). Window: the cells meeting the square of
    /// half-side [`LIKELIHOOD_CUTOFF_SIGMAS`] * sigma_xy about the detection, intersected with
    /// the cone's coverage, then cut to the cells with a positive value.
    pub fn likelihood(
        &self,
        grid: &Grid,
        cone: &Coverage,
        detection: &Detection,
    ) -> Option<Likelihood> {
        if !(detection.x.is_finite() && detection.y.is_finite() && detection.yaw.is_finite()) {
            return None;
        }
        let res = grid.resolution;
        let reach = LIKELIHOOD_CUTOFF_SIGMAS * self.sigma_xy;
        let (x0, x1) = cells_meeting(
            detection.x - reach,
            detection.x + reach,
            grid.origin_x,
            res,
            grid.nx,
        );
        let (y0, y1) = cells_meeting(
            detection.y - reach,
            detection.y + reach,
            grid.origin_y,
            res,
            grid.ny,
        );
        if x0 >= x1 || y0 >= y1 {
            return None;
        }
        let near = Window {
            x0,
            y0,
            nx: x1 - x0,
            ny: y1 - y0,
        };
        let window = near.intersection(&cone.window?)?;

        // Per-axis cell masses: P(cell edge lo <= m <= cell edge hi) over the window.
        let axis = |first: usize, n: usize, origin: f64, m: f64| -> Vec<f64> {
            (first..first + n)
                .map(|i| {
                    let lo = origin + i as f64 * res;
                    normal_mass((lo - m) / self.sigma_xy, (lo + res - m) / self.sigma_xy)
                })
                .collect()
        };
        let px = axis(window.x0, window.nx, grid.origin_x, detection.x);
        let py = axis(window.y0, window.ny, grid.origin_y, detection.y);
        let mut xy = Vec::with_capacity(window.cells());
        for (j, &qy) in py.iter().enumerate() {
            for (i, &qx) in px.iter().enumerate() {
                xy.push(qx * qy * cone.get(Cell::new(window.x0 + i, window.y0 + j)));
            }
        }
        let tight = positive_bounds(&xy, window)?;
        let xy = crop(&xy, window, tight, 1);
        let heading = self.heading_masses(grid, detection.yaw);

        let mut values = Vec::with_capacity(tight.cells() * grid.heading_bins);
        for h in heading {
            values.extend(xy.iter().map(|&q| h * q));
        }
        Some(Likelihood {
            window: tight,
            values,
        })
    }

    /// The wrapped normal's mass over each heading bin, for a detection with heading `yaw`.
    ///
    /// WN(theta_m - theta) = sum_j N(theta_m - theta + 2*pi*j), so its mass over bin k,
    /// [c_k - d/2, c_k + d/2] with d = d_theta, is sum_j P(lo_k + 2*pi*j <= Z' <= hi_k + 2*pi*j)
    /// with lo_k, hi_k the bin's ends relative to theta_m taken in (-pi - d/2, pi + d/2].
    /// Shifts j whose interval lies more than 9 sigma out contribute below 1e-19 and are left out.
    pub fn heading_masses(&self, grid: &Grid, yaw: f64) -> Vec<f64> {
        let d = grid.d_theta();
        let s = self.sigma_theta;
        let wraps = ((9.0 * s + PI + 0.5 * d) / TAU).ceil() as i64;
        (0..grid.heading_bins)
            .map(|k| {
                let centre = angle_diff(grid.bin_heading(k), yaw);
                (-wraps..=wraps)
                    .map(|j| {
                        let shift = centre + TAU * j as f64;
                        normal_mass((shift - 0.5 * d) / s, (shift + 0.5 * d) / s)
                    })
                    .sum()
            })
            .collect()
    }
}

/// Eq. 4: the posterior of an obstacle whose prior is uniform, i.e. the normalised likelihood.
///
/// Panics if the likelihood is zero everywhere, which [`SensorParams::likelihood`] never returns.
pub fn posterior_from_uniform(grid: &Grid, likelihood: &Likelihood, time: f64) -> Belief {
    Belief::from_mass(
        likelihood.window,
        grid.heading_bins,
        likelihood.values.clone(),
        time,
    )
    .expect("a likelihood has positive mass")
}

/// The layer size and heading count of a likelihood, checked against a belief.
fn heading_layers(belief: &Belief, likelihood: &Likelihood) -> usize {
    let bins = belief.heading_bins();
    assert_eq!(
        likelihood.values.len(),
        likelihood.window.cells() * bins,
        "likelihood does not fit its window and the belief's heading bins"
    );
    bins
}

/// Eq. 1: b <- b * f(m|x) / sum(b * f(m|x)). Refuses, leaving `belief` untouched, when the
/// belief and the likelihood do not overlap.
///
/// The product is zero outside the likelihood's window, so the result's window is the overlap
/// of the belief's and the likelihood's. Also refused (`NoMass`, belief untouched) when the
/// product is zero on the overlap, e.g. a belief whose mass all lies in cells the likelihood
/// weighs zero.
///
/// `likelihood` is at the field's level. A coarse belief is refined first over the
/// likelihood's window ([`Belief::refined`]), where alone the product can leave mass, and the
/// result is a fine belief: exact for the piecewise-constant prior the coarse belief stands for.
pub fn measurement_update(
    belief: &mut Belief,
    likelihood: &Likelihood,
) -> Result<(), EstimateError> {
    if !belief.level().is_fine() {
        let mut fine = belief.refined(likelihood.window)?;
        measurement_update(&mut fine, likelihood)?;
        *belief = fine;
        return Ok(());
    }
    let bins = heading_layers(belief, likelihood);
    let (bw, lw) = (belief.window(), likelihood.window);
    let overlap = bw
        .intersection(&lw)
        .ok_or(EstimateError::NoMass { total: 0.0 })?;
    let mut product = Vec::with_capacity(overlap.cells() * bins);
    for k in 0..bins {
        let b = &belief.mass()[k * bw.cells()..(k + 1) * bw.cells()];
        let l = &likelihood.values[k * lw.cells()..(k + 1) * lw.cells()];
        for iy in overlap.y0..overlap.y1() {
            let (bs, ls) = (
                bw.offset(Cell::new(overlap.x0, iy)),
                lw.offset(Cell::new(overlap.x0, iy)),
            );
            product.extend(
                b[bs..bs + overlap.nx]
                    .iter()
                    .zip(&l[ls..ls + overlap.nx])
                    .map(|(b, l)| b * l),
            );
        }
    }
    // from_mass normalises and refuses a zero or non-finite total; the belief is replaced only
    // on success.
    *belief = Belief::from_mass(overlap, bins, product, belief.time)?;
    Ok(())
}

/// Negative information: b <- b * (1 - P_d * coverage), renormalised, for an obstacle the scan
/// did not see. `coverage` is at the belief's level ([`Coverage::coarsened`] for a coarse one).
///
/// Cells outside the coverage window keep their mass (factor 1). Untouched (`Ok`) when the
/// belief and the cone do not overlap; refused (`NoMass`, belief untouched) when nothing would
/// be left, i.e. P_d = 1 and all the mass lies in cells wholly inside the cone.
///
/// One pass over the window does the update and the renormalisation. With T the belief's total
/// before (1, up to the rounding a prediction leaves) and r = sum over the cone of
/// b * P_d * coverage the mass the scan rules out, the new total is T - r, so every cell is
/// multiplied by its factor and by s = 1 / (1 - r) while the products are summed (compensated)
/// to T' = T - r exactly. If T' s is then further than [`RENORMALISE_TOLERANCE`] from 1 (the
/// belief was not quite normalised, or r was near 1) a second pass scales by 1 / (T' s). So the
/// result sums to 1 within the tolerance and a rounding per cell (measured: 1.1e-15 at worst
/// over 20 scans of the paper's benchmark beliefs, where [`Belief::normalize`] leaves 2e-16),
/// and every cell is within the tolerance of b * factor / T' (measured: 9 units in the last
/// place after those 20 scans). Nothing is allocated.
pub fn negative_update(
    belief: &mut Belief,
    coverage: &Coverage,
    detection_probability: f64,
) -> Result<(), EstimateError> {
    let bw = belief.window();
    let Some(cw) = coverage.window else {
        return Ok(());
    };
    let Some(overlap) = bw.intersection(&cw) else {
        return Ok(());
    };
    let bins = belief.heading_bins();
    let cells = bw.cells();
    let p_d = detection_probability;
    // The coverage row of grid row iy over the overlap's columns.
    let cover_row = |iy: usize| {
        let at = cw.offset(Cell::new(overlap.x0, iy));
        &coverage.fraction[at..at + overlap.nx]
    };
    // Each layer's rows of the overlap: (start in the mass, grid row).
    let rows = move |k: usize| {
        (overlap.y0..overlap.y1())
            .map(move |iy| (k * cells + bw.offset(Cell::new(overlap.x0, iy)), iy))
    };
    // Decide before touching anything whether mass is left: what the overlap keeps (a sum of
    // non-negative terms, no cancellation), and only if that is nothing, whether any mass lies
    // outside the overlap (a pass over the window, in that rare case alone). `removed` is r.
    let mass = belief.mass();
    let (mut kept, mut removed) = (0.0, 0.0);
    for (at, iy) in (0..bins).flat_map(rows) {
        for (&m, &f) in mass[at..at + overlap.nx].iter().zip(cover_row(iy)) {
            kept += m * (1.0 - p_d * f);
            removed += m * (p_d * f);
        }
    }
    if kept.is_nan() {
        return Err(EstimateError::NoMass { total: kept });
    }
    if kept <= 0.0 {
        let outside = (0..bins).any(|k| {
            (bw.y0..bw.y1()).any(|iy| {
                (bw.x0..bw.x1()).any(|ix| {
                    !overlap.contains(Cell::new(ix, iy))
                        && mass[k * cells + bw.offset(Cell::new(ix, iy))] > 0.0
                })
            })
        });
        if !outside {
            return Err(EstimateError::NoMass { total: 0.0 });
        }
    }
    // The scale the new total calls for if the belief was normalised; when r leaves almost
    // nothing, the guess is poor and the exact total is taken first instead (two passes).
    let guess = 1.0 - removed;
    let scale = if guess > 1e-3 { 1.0 / guess } else { 1.0 };
    // The mass is one array: the overlap's rows in every layer are the covered runs, and the
    // cells between two of them (across rows and layers) one plain run.
    let mut total = LaneSum::default();
    let mass = belief.mass_mut();
    let mut done = 0;
    for (at, iy) in (0..bins).flat_map(rows) {
        total.scale(&mut mass[done..at], scale);
        let covered = &mut mass[at..at + overlap.nx];
        scale_covered(&mut total, covered, cover_row(iy), p_d, scale);
        done = at + overlap.nx;
    }
    total.scale(&mut mass[done..], scale);
    // T' s: what the cells now sum to (up to one rounding each).
    let reached = total.total() * scale;
    if !(reached.is_finite() && reached > 0.0) {
        return Err(EstimateError::NoMass { total: reached });
    }
    if (reached - 1.0).abs() > RENORMALISE_TOLERANCE {
        let correction = 1.0 / reached;
        mass.iter_mut().for_each(|m| *m *= correction);
    }
    Ok(())
}

/// How far from 1 (relative) the one-pass renormalisation of [`negative_update`] may leave a
/// belief's total before a second pass corrects it: 4 units in the last place of 1.0, the
/// rounding that a prediction step or a plain normalisation leaves anyway.
pub const RENORMALISE_TOLERANCE: f64 = 4.0 * f64::EPSILON;

/// Multiplies each value by its factor 1 - P_d * coverage, adds the product to `total`, and
/// scales it.
fn scale_covered(total: &mut LaneSum, values: &mut [f64], cover: &[f64], p_d: f64, scale: f64) {
    assert_eq!(values.len(), cover.len());
    total.scale_with(values, scale, |j| 1.0 - p_d * cover[j]);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sum::compensated_sum;
    use std::f64::consts::FRAC_PI_2;

    fn paper() -> Grid {
        Grid::paper()
    }

    /// A sensor whose cone covers the whole paper field from the origin.
    fn everywhere() -> SensorParams {
        SensorParams {
            range: 100.0,
            angle: TAU,
            ..SensorParams::default()
        }
    }

    #[test]
    fn validate_names_the_parameter() {
        assert_eq!(SensorParams::default().validate(), Ok(()));
        let bad = |f: fn(&mut SensorParams)| {
            let mut p = SensorParams::default();
            f(&mut p);
            p.validate().unwrap_err()
        };
        assert!(matches!(
            bad(|p| p.range = f64::NAN),
            ConfigError::NotFinite {
                name: "sensor.range",
                ..
            }
        ));
        assert!(matches!(
            bad(|p| p.range = 0.0),
            ConfigError::NotPositive {
                name: "sensor.range",
                ..
            }
        ));
        assert!(matches!(
            bad(|p| p.angle = 7.0),
            ConfigError::OutOfRange {
                name: "sensor.angle",
                ..
            }
        ));
        assert!(matches!(
            bad(|p| p.sigma_xy = -1.0),
            ConfigError::NotPositive {
                name: "sensor.sigma_xy",
                ..
            }
        ));
        assert!(matches!(
            bad(|p| p.sigma_theta = f64::INFINITY),
            ConfigError::NotFinite {
                name: "sensor.sigma_theta",
                ..
            }
        ));
        assert!(matches!(
            bad(|p| p.detection_probability = 1.5),
            ConfigError::OutOfRange {
                name: "sensor.detection_probability",
                ..
            }
        ));
        let full = SensorParams {
            angle: TAU,
            detection_probability: 1.0,
            ..SensorParams::default()
        };
        assert_eq!(full.validate(), Ok(()));
        assert_eq!(
            bad(|p| p.detection_probability = 0.0).to_string(),
            "Parameter sensor.detection_probability must be positive, got 0"
        );
    }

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

    /// The fraction of cell (ix, iy) inside the cone by brute force, 100 x 100 midpoints.
    fn fine_fraction(grid: &Grid, cone: &Cone, ix: usize, iy: usize) -> f64 {
        let n = 100;
        let h = grid.resolution / n as f64;
        let (x0, y0) = (
            grid.origin_x + ix as f64 * grid.resolution,
            grid.origin_y + iy as f64 * grid.resolution,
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
        let g = paper();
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
                    let truth = fine_fraction(&g, &cone, ix, iy);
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
        let g = paper();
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
        let g = paper();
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

    /// The likelihood of a state cell by brute force: the midpoint rule on 2000 points per axis
    /// of the cell for position and on 400 points of the bin for the wrapped normal (20 wraps).
    fn fine_cell_likelihood(
        grid: &Grid,
        p: &SensorParams,
        m: &Detection,
        k: usize,
        ix: usize,
        iy: usize,
    ) -> f64 {
        let normal = |z: f64, s: f64| (-0.5 * (z / s).powi(2)).exp() / (s * TAU.sqrt());
        let axis = |lo: f64, mean: f64| {
            let n = 2000;
            let h = grid.resolution / n as f64;
            (0..n)
                .map(|i| normal(lo + (i as f64 + 0.5) * h - mean, p.sigma_xy) * h)
                .sum::<f64>()
        };
        let qx = axis(grid.origin_x + ix as f64 * grid.resolution, m.x);
        let qy = axis(grid.origin_y + iy as f64 * grid.resolution, m.y);
        let d = grid.d_theta();
        let n = 400;
        let qt: f64 = (0..n)
            .map(|i| {
                let theta = grid.bin_heading(k) - d / 2.0 + (i as f64 + 0.5) * d / n as f64;
                (-20..=20)
                    .map(|j| normal(m.yaw - theta + TAU * j as f64, p.sigma_theta))
                    .sum::<f64>()
                    * d
                    / n as f64
            })
            .sum();
        qx * qy * qt
    }

    #[test]
    fn likelihood_is_the_cell_integral_of_the_density() {
        let g = Grid::new(20.0, 20.0, -10.0, -10.0, 1.0, 12).unwrap();
        let p = SensorParams {
            sigma_xy: 0.7,
            sigma_theta: 0.9,
            ..everywhere()
        };
        let m = Detection {
            x: 0.3,
            y: -1.8,
            yaw: 6.1,
        };
        let cov = coverage(&g, &p.cone(Pose2::default()));
        let lik = p.likelihood(&g, &cov, &m).unwrap();
        let w = lik.window;
        for (k, ix, iy) in [(0, 10, 8), (11, 10, 8), (5, 10, 8), (0, 12, 9), (1, 7, 5)] {
            let got = lik.values[k * w.cells() + w.offset(Cell::new(ix, iy))];
            let want = fine_cell_likelihood(&g, &p, &m, k, ix, iy);
            assert!(
                ((got - want) / want).abs() < 1e-5,
                "cell ({k}, {ix}, {iy}): {got:e} vs {want:e}"
            );
        }
        // The window is the cells meeting [m - 6 sigma, m + 6 sigma] = [-3.9, 4.5] x [-6, 2.4].
        assert_eq!((w.x0, w.x1(), w.y0, w.y1()), (6, 15, 4, 13));
        // Nothing is lost but the tails beyond 6 sigma: the values sum to 1 - 4e-9 or so.
        let total: f64 = lik.values.iter().sum();
        assert!((total - 1.0).abs() < 1e-8, "{total}");
    }

    #[test]
    fn heading_masses_sum_to_one_for_any_spread() {
        let g = paper();
        for sigma_theta in [0.01, 0.2, 3.0, 50.0] {
            let p = SensorParams {
                sigma_theta,
                ..SensorParams::default()
            };
            for yaw in [0.0, 0.05, PI, -3.1, 100.0] {
                let h = p.heading_masses(&g, yaw);
                let total: f64 = h.iter().sum();
                assert!((total - 1.0).abs() < 1e-14, "{sigma_theta} {yaw}: {total}");
                let best = (0..h.len()).max_by(|&a, &b| h[a].total_cmp(&h[b])).unwrap();
                if sigma_theta < 1.0 {
                    assert_eq!(best, g.bin_of(yaw));
                }
            }
        }
        // A very wide wrapped normal is uniform.
        let wide = SensorParams {
            sigma_theta: 50.0,
            ..SensorParams::default()
        };
        for h in wide.heading_masses(&g, 1.0) {
            assert!((h - 1.0 / 36.0).abs() < 1e-12);
        }
    }

    /// Total variation between the (x, y) marginal of the cell-integrated likelihood and centre
    /// sampling of the same Gaussian, normalised.
    fn centre_sampling_tv(x: f64, y: f64) -> f64 {
        let g = paper();
        let p = everywhere();
        let cov = coverage(&g, &p.cone(Pose2::default()));
        let m = Detection { x, y, yaw: 0.0 };
        let lik = p.likelihood(&g, &cov, &m).unwrap();
        let b = posterior_from_uniform(&g, &lik, 0.0);
        let integrated = b.field_marginal(&g);
        let mut sampled = vec![0.0; g.cells_xy()];
        for iy in 0..g.ny {
            for ix in 0..g.nx {
                let (cx, cy) = g.cell_centre(Cell::new(ix, iy));
                let z2 = ((cx - x).powi(2) + (cy - y).powi(2)) / p.sigma_xy.powi(2);
                sampled[iy * g.nx + ix] = (-0.5 * z2).exp();
            }
        }
        let s: f64 = sampled.iter().sum();
        0.5 * integrated
            .iter()
            .zip(&sampled)
            .map(|(a, b)| (a - b / s).abs())
            .sum::<f64>()
    }

    #[test]
    fn centre_sampling_is_far_from_the_cell_integral() {
        // Independent numpy computation (Phi differences per axis vs exp(-z^2/2) at centres,
        // sigma 0.5 on 1 m cells): 0.05344 with the detection on a cell corner, 0.15263 at a
        // cell centre, 0.110 averaged over the offset in the cell.
        let corner = centre_sampling_tv(0.0, 0.0);
        let centre = centre_sampling_tv(0.5, 0.5);
        assert!((corner - 0.05344).abs() < 2e-4, "{corner}");
        assert!((centre - 0.15263).abs() < 2e-4, "{centre}");
    }

    #[test]
    fn likelihood_is_masked_by_the_cone() {
        let g = paper();
        let p = SensorParams {
            sigma_xy: 1.0,
            ..SensorParams::default()
        };
        // The cone looks along +x from (-20, 0); the detection sits on its upper edge.
        let cone = p.cone(Pose2::new(-20.0, 0.0, 0.0));
        let cov = coverage(&g, &cone);
        let (s, c) = (PI / 6.0).sin_cos();
        let m = Detection {
            x: -20.0 + 6.0 * c,
            y: 6.0 * s,
            yaw: 0.3,
        };
        let lik = p.likelihood(&g, &cov, &m).unwrap();
        let unmasked = everywhere().likelihood(
            &g,
            &coverage(&g, &everywhere().cone(Pose2::default())),
            &Detection { ..m },
        );
        let unmasked = SensorParams {
            sigma_xy: 1.0,
            ..everywhere()
        }
        .likelihood(&g, &coverage(&g, &everywhere().cone(Pose2::default())), &m)
        .unwrap_or_else(|| unmasked.unwrap());
        let (w, u) = (lik.window, unmasked.window);
        let (mut inside, mut outside, mut cut) = (0, 0, 0);
        for k in [0, 2, 35] {
            for iy in u.y0..u.y1() {
                for ix in u.x0..u.x1() {
                    let full = unmasked.values[k * u.cells() + u.offset(Cell::new(ix, iy))];
                    let got = if w.contains(Cell::new(ix, iy)) {
                        lik.values[k * w.cells() + w.offset(Cell::new(ix, iy))]
                    } else {
                        0.0
                    };
                    let f = cov.get(Cell::new(ix, iy));
                    assert!(
                        (got - full * f).abs() <= 1e-15 * full,
                        "cell ({k}, {ix}, {iy})"
                    );
                    match f {
                        0.0 => outside += 1,
                        1.0 => inside += 1,
                        _ => cut += 1,
                    }
                }
            }
        }
        assert!(
            inside > 0 && outside > 0 && cut > 0,
            "{inside} {outside} {cut}"
        );
        // A detection beyond the cone (by more than the cutoff) has no likelihood.
        let far = Detection {
            x: -20.0 - 8.0,
            y: 0.0,
            yaw: 0.0,
        };
        assert_eq!(p.likelihood(&g, &cov, &far), None);
        let nan = Detection { x: f64::NAN, ..far };
        assert_eq!(p.likelihood(&g, &cov, &nan), None);
    }

    fn blob(g: &Grid, x: f64, y: f64, sigma: f64) -> Belief {
        let p = SensorParams {
            sigma_xy: sigma,
            sigma_theta: 1.0,
            ..everywhere()
        };
        let cov = coverage(g, &p.cone(Pose2::default()));
        let lik = p
            .likelihood(g, &cov, &Detection { x, y, yaw: 1.0 })
            .unwrap();
        posterior_from_uniform(g, &lik, 2.5)
    }

    #[test]
    fn posterior_from_uniform_is_the_normalised_likelihood() {
        let g = paper();
        let b = blob(&g, 3.2, -4.1, 0.5);
        assert!((b.total() - 1.0).abs() < 1e-12);
        assert_eq!(b.time, 2.5);
        let ((mx, my), _) = b.position_moments(&g);
        assert!(
            (mx - 3.2).abs() < 0.02 && (my + 4.1).abs() < 0.02,
            "{mx} {my}"
        );
    }

    #[test]
    fn measurement_update_is_the_normalised_product_on_the_overlap() {
        let g = paper();
        let prior = blob(&g, 0.0, 0.0, 2.0);
        let p = everywhere();
        let cov = coverage(&g, &p.cone(Pose2::default()));
        let m = Detection {
            x: 2.0,
            y: 1.0,
            yaw: 0.5,
        };
        let lik = p.likelihood(&g, &cov, &m).unwrap();
        let mut post = prior.clone();
        measurement_update(&mut post, &lik).unwrap();
        let overlap = prior.window().intersection(&lik.window).unwrap();
        assert_eq!(post.window(), overlap);
        // Brute force over the field: b * L / sum(b * L).
        let lw = lik.window;
        let mut want = Vec::new();
        for k in 0..g.heading_bins {
            for iy in 0..g.ny {
                for ix in 0..g.nx {
                    let l = if lw.contains(Cell::new(ix, iy)) {
                        lik.values[k * lw.cells() + lw.offset(Cell::new(ix, iy))]
                    } else {
                        0.0
                    };
                    want.push((k, iy, ix, prior.get(k, Cell::new(ix, iy)) * l));
                }
            }
        }
        let z: f64 = want.iter().map(|w| w.3).sum();
        for (k, iy, ix, v) in want {
            assert!((post.get(k, Cell::new(ix, iy)) - v / z).abs() < 1e-15);
        }
        assert!((post.total() - 1.0).abs() < 1e-12);
        assert_eq!(post.time, prior.time);
    }

    #[test]
    fn measurement_update_refuses_a_disjoint_likelihood() {
        let g = paper();
        let prior = blob(&g, -20.0, 0.0, 0.5);
        let p = everywhere();
        let cov = coverage(&g, &p.cone(Pose2::default()));
        let lik = p
            .likelihood(
                &g,
                &cov,
                &Detection {
                    x: 20.0,
                    y: 0.0,
                    yaw: 0.0,
                },
            )
            .unwrap();
        let mut b = prior.clone();
        assert!(matches!(
            measurement_update(&mut b, &lik),
            Err(EstimateError::NoMass { .. })
        ));
        assert_eq!(b, prior);
        // Overlapping windows but the product zero everywhere: refused too.
        let zero = Likelihood {
            window: prior.window(),
            values: vec![0.0; prior.mass().len()],
        };
        assert!(measurement_update(&mut b, &zero).is_err());
        assert_eq!(b, prior);
    }

    #[test]
    fn repeated_empty_scans_shrink_the_mass_in_the_cone() {
        let g = paper();
        let p = SensorParams {
            detection_probability: 0.7,
            ..SensorParams::default()
        };
        let cov = coverage(&g, &p.cone(Pose2::new(-10.0, 0.0, 0.0)));
        // Mass m on cells (-5..-2, -1..1) wholly inside the cone (checked), 1 - m on cells
        // (-5..-2, 12..14) wholly outside it.
        let m = 0.6;
        let window = Window {
            x0: 25,
            y0: 19,
            nx: 3,
            ny: 15,
        };
        let inside_rows = 19..21;
        let outside_rows = 32..34;
        let mut mass = vec![0.0; window.cells() * g.heading_bins];
        for k in 0..g.heading_bins {
            for iy in window.y0..window.y1() {
                for ix in window.x0..window.x1() {
                    let at = k * window.cells() + window.offset(Cell::new(ix, iy));
                    if inside_rows.contains(&iy) {
                        assert_eq!(cov.get(Cell::new(ix, iy)), 1.0);
                        mass[at] = m / (6.0 * 36.0);
                    } else if outside_rows.contains(&iy) {
                        assert_eq!(cov.get(Cell::new(ix, iy)), 0.0);
                        mass[at] = (1.0 - m) / (6.0 * 36.0);
                    }
                }
            }
        }
        let mut b = Belief::from_mass(window, g.heading_bins, mass, 0.0).unwrap();
        let mass_in = |b: &Belief| -> f64 {
            (0..g.heading_bins)
                .flat_map(|k| inside_rows.clone().map(move |iy| (k, iy)))
                .flat_map(|(k, iy)| (25..28).map(move |ix| (k, iy, ix)))
                .map(|(k, iy, ix)| b.get(k, Cell::new(ix, iy)))
                .sum()
        };
        for n in 1..=10 {
            negative_update(&mut b, &cov, p.detection_probability).unwrap();
            // By hand: each scan multiplies the inside mass by (1 - P_d) and renormalises, so
            // after n scans m_n = m (1 - P_d)^n / (m (1 - P_d)^n + 1 - m).
            let shrunk = m * 0.3_f64.powi(n);
            let want = shrunk / (shrunk + 1.0 - m);
            assert!((mass_in(&b) - want).abs() < 1e-14, "scan {n}");
            assert!((b.total() - 1.0).abs() < 1e-12);
        }
    }

    /// b * (1 - P_d * coverage) / sum, by brute force over the field, cell by cell.
    fn negative_by_hand(g: &Grid, b: &Belief, cov: &Coverage, p_d: f64) -> Vec<f64> {
        let mut out = Vec::new();
        for k in 0..g.heading_bins {
            for iy in 0..g.ny {
                for ix in 0..g.nx {
                    out.push(
                        b.get(k, Cell::new(ix, iy)) * (1.0 - p_d * cov.get(Cell::new(ix, iy))),
                    );
                }
            }
        }
        // Compensated: a plain sum of 86400 terms is off by 1e-14 itself.
        let total = compensated_sum(&out);
        out.iter_mut().for_each(|m| *m /= total);
        out
    }

    fn field_mass(g: &Grid, b: &Belief) -> Vec<f64> {
        (0..g.heading_bins)
            .flat_map(|k| (0..g.ny).flat_map(move |iy| (0..g.nx).map(move |ix| (k, iy, ix))))
            .map(|(k, iy, ix)| b.get(k, Cell::new(ix, iy)))
            .collect()
    }

    #[test]
    fn negative_update_renormalises_unnormalised_and_nearly_emptied_beliefs() {
        let g = paper();
        let p = SensorParams::default();
        let cov = coverage(&g, &p.cone(Pose2::new(-10.0, 0.0, 0.0)));
        // A belief that sums to 1.3, not 1: the one-pass guess is off and the second pass
        // must bring it to the normalised product.
        let mut b = blob(&g, -4.0, 1.0, 2.0);
        b.mass_mut().iter_mut().for_each(|m| *m *= 1.3);
        let want = negative_by_hand(&g, &b, &cov, 0.9);
        negative_update(&mut b, &cov, 0.9).unwrap();
        for (got, want) in field_mass(&g, &b).iter().zip(&want) {
            assert!((got - want).abs() <= 1e-14 * want, "{got:e} vs {want:e}");
        }
        assert!((b.total() - 1.0).abs() < 2e-15, "{}", b.total());
        // P_d = 1 with all but 5e-4 of the mass in cells wholly inside the cone: r is near 1,
        // and what is left outside is all the mass after.
        let w = Window {
            x0: 25,
            y0: 19,
            nx: 1,
            ny: 15,
        };
        let mut mass = vec![0.0; w.cells() * 36];
        for k in 0..36 {
            mass[k * w.cells()] = 0.9995 / 36.0; // row 19, inside
            mass[k * w.cells() + 14] = 0.0005 / 36.0; // row 33, outside
        }
        assert_eq!(
            (cov.get(Cell::new(25, 19)), cov.get(Cell::new(25, 33))),
            (1.0, 0.0)
        );
        let mut b = Belief::from_mass(w, 36, mass, 0.0).unwrap();
        let want = negative_by_hand(&g, &b, &cov, 1.0);
        negative_update(&mut b, &cov, 1.0).unwrap();
        for (got, want) in field_mass(&g, &b).iter().zip(&want) {
            assert!((got - want).abs() <= 1e-14 * want, "{got:e} vs {want:e}");
        }
        let outside: f64 = (0..36).map(|k| b.get(k, Cell::new(25, 33))).sum();
        assert!((outside - 1.0).abs() < 1e-15, "{outside}");
    }

    #[test]
    fn negative_update_leaves_unseen_and_refuses_emptied_beliefs() {
        let g = paper();
        let p = SensorParams::default();
        let cov = coverage(&g, &p.cone(Pose2::new(-10.0, 0.0, 0.0)));
        let far = blob(&g, 20.0, 10.0, 0.5);
        let mut b = far.clone();
        negative_update(&mut b, &cov, 0.9).unwrap();
        assert_eq!(b, far);
        // P_d = 1 and all the mass in cells wholly inside: nothing would be left.
        let w = Window {
            x0: 25,
            y0: 19,
            nx: 2,
            ny: 2,
        };
        let inside = Belief::from_mass(w, 36, vec![1.0; w.cells() * 36], 0.0).unwrap();
        let mut b = inside.clone();
        assert!(matches!(
            negative_update(&mut b, &cov, 1.0),
            Err(EstimateError::NoMass { .. })
        ));
        assert_eq!(b.mass(), inside.mass());
        // P_d = 1 with some mass outside the cone: the inside is emptied, the outside keeps all.
        let w = Window {
            x0: 25,
            y0: 19,
            nx: 1,
            ny: 15,
        };
        let mut b = Belief::from_mass(w, 36, vec![1.0; w.cells() * 36], 0.0).unwrap();
        negative_update(&mut b, &cov, 1.0).unwrap();
        let inside: f64 = (0..36)
            .map(|k| b.get(k, Cell::new(25, 19)) + b.get(k, Cell::new(25, 20)))
            .sum();
        assert_eq!(inside, 0.0);
        assert_eq!(cov.get(Cell::new(25, 33)), 0.0);
        assert!((b.total() - 1.0).abs() < 1e-12);
    }
}

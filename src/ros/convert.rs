//! Every conversion between the estimator's types and the ROS messages, in both directions, with
//! the conventions stated where they are applied.
//!
//! Inputs: a `geometry_msgs/Pose` becomes a planar [`Pose2`] (x, y, yaw; z, roll and pitch are
//! ignored) after its numbers are checked. Outputs: Map_T and P_i(c) become `OccupancyGrid`s and
//! `Float32MultiArray`s, decisions become association `DiagnosticStatus`es, tracks become RViz
//! markers, and the node's refusals ([`ScanRefusal`], [`Rejection`]) become the same statuses
//! through the same key writer. The `fill_*` functions write into a message kept by the caller, so that publishing
//! every tick reuses its buffers instead of allocating new ones.

use std::fmt::Write as _;

use rayon::prelude::*;
use thiserror::Error;

use crate::belief::Belief;
use crate::error::ScanError;
use crate::estimator::{worth_splitting, Decision, DecisionKind, Reason, Track};
use crate::grid::{wrap_angle, Grid, Pose2};
use crate::ros::msg::{
    ColorRGBA, DiagnosticStatus, Float32MultiArray, Header, KeyValue, Marker, MarkerArray,
    MultiArrayDimension, OccupancyGrid, Point, Pose, Quaternion, Time, Vector3,
};
use crate::ros::pose_history::PoseLookupError;
use crate::sensor::Detection;

/// How far the norm of an orientation quaternion may be from 1 and still be used (after
/// normalising it). Hand-written or float32-rounded unit quaternions are within 1e-6 of norm 1;
/// 1e-2 also accepts a few digits typed by hand (`z: 0.707, w: 0.707`). Anything further off
/// (or zero, or not finite) is not a rotation the sender meant, and is refused.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-2;

/// Why an input pose or detection was refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum InputError {
    /// A number we use is NaN or infinite.
    #[error("{what} is not finite")]
    NotFinite {
        /// Which number.
        what: &'static str,
    },
    /// The orientation is not a unit quaternion within [`QUATERNION_NORM_TOLERANCE`].
    #[error("Orientation quaternion has norm {norm:.6}, not 1 within {QUATERNION_NORM_TOLERANCE}")]
    BadQuaternion {
        /// Its norm.
        norm: f64,
    },
    /// A detection outside the field R: no obstacle can be there.
    #[error("Detection at ({x:.3}, {y:.3}) lies outside the field")]
    OutsideField {
        /// x in the map frame (m).
        x: f64,
        /// y in the map frame (m).
        y: f64,
    },
}

/// The yaw (rad, in [0, 2*pi)) of an orientation, refusing non-rotations.
///
/// A finite quaternion whose norm is within [`QUATERNION_NORM_TOLERANCE`] of 1 is normalised
/// (its yaw does not depend on the norm anyway); roll and pitch are ignored: the estimator is
/// planar.
pub fn yaw_of(q: &Quaternion) -> Result<f64, InputError> {
    if !(q.x.is_finite() && q.y.is_finite() && q.z.is_finite() && q.w.is_finite()) {
        return Err(InputError::NotFinite {
            what: "Orientation",
        });
    }
    let norm = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt();
    if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        return Err(InputError::BadQuaternion { norm });
    }
    let unit = Quaternion {
        x: q.x / norm,
        y: q.y / norm,
        z: q.z / norm,
        w: q.w / norm,
    };
    Ok(wrap_angle(unit.yaw()))
}

/// The planar pose (x, y, yaw) of a `geometry_msgs/Pose`; z is ignored.
pub fn pose2_of(p: &Pose) -> Result<Pose2, InputError> {
    if !(p.position.x.is_finite() && p.position.y.is_finite()) {
        return Err(InputError::NotFinite { what: "Position" });
    }
    Ok(Pose2::new(
        p.position.x,
        p.position.y,
        yaw_of(&p.orientation)?,
    ))
}

/// A detection in the map frame, refused outside the closed field rectangle.
pub fn detection_in_field(grid: &Grid, p: Pose2) -> Result<Detection, InputError> {
    if !grid.contains(p.x, p.y) {
        return Err(InputError::OutsideField { x: p.x, y: p.y });
    }
    Ok(Detection {
        x: p.x,
        y: p.y,
        yaw: p.yaw,
    })
}

/// A detection exactly as a message gives it (its own frame, NaN where unreadable), for the
/// association status of a detection rejected before it could be used.
pub fn detection_as_received(p: &Pose) -> Detection {
    Detection {
        x: p.position.x,
        y: p.position.y,
        yaw: p.orientation.yaw(),
    }
}

/// The published occupancy of a probability `p` in [0, 1]: `round(100 * p)` (halves away from
/// zero), clamped to [0, 100]; a NaN (which the estimator never produces) becomes -1, "unknown".
pub fn occupancy_value(p: f64) -> i8 {
    occupancy_percent(p) as i8
}

/// [`occupancy_value`] as an `i32`, in a form the fill loop vectorises (`f64::round` is a libm
/// call on baseline x86-64, and a saturating float-to-int cast costs more than the rest).
///
/// Clamping before rounding gives the same value as after it (0 and 100 are integers, rounding
/// is monotone), and `max` maps NaN to 0 so the clamped value is always in [0, 100]. Adding the
/// largest double below 0.5 and truncating rounds halves away from zero exactly, with no double
/// rounding near `k + 0.5` (LLVM lowers `round` the same way where SSE4.1 gives it a truncation).
#[inline(always)]
// `max` then `min`, not `clamp`: `clamp` keeps a NaN, which the unchecked cast must not see.
#[allow(clippy::manual_clamp)]
fn occupancy_percent(p: f64) -> i32 {
    const BELOW_HALF: f64 = 0.49999999999999994;
    let shifted = (100.0 * p).max(0.0).min(100.0) + BELOW_HALF;
    // SAFETY: `shifted` is finite and in [0, 101), so it truncates to an i32 without overflow.
    let rounded = unsafe { shifted.to_int_unchecked::<i32>() };
    if p.is_nan() {
        -1
    } else {
        rounded
    }
}

/// Writes a field of probabilities as a `nav_msgs/OccupancyGrid` into `out`.
///
/// The OccupancyGrid convention, as nav_msgs defines it and we apply it here: `data` is
/// row-major with x fastest, `data[iy * width + ix]` being cell (ix, iy); `width` = nx cells
/// along x, `height` = ny along y; `info.origin` is the lower-left corner of cell (0, 0), i.e.
/// the field's corner (`field.origin_x`, `field.origin_y`), with the identity orientation, so
/// row 0 is the field's lower (min y) edge; each value is `round(100 * p)` in [0, 100].
/// `values` is `[iy][ix]`, the estimator's field layout, which is the same order.
pub fn fill_occupancy_grid(
    grid: &Grid,
    values: &[f64],
    stamp: Time,
    frame_id: &str,
    out: &mut OccupancyGrid,
) {
    assert_eq!(
        values.len(),
        grid.cells_xy(),
        "values do not cover the field"
    );
    restamp_occupancy_grid(out, stamp, frame_id);
    out.info.resolution = grid.resolution as f32;
    out.info.width = grid.nx as u32;
    out.info.height = grid.ny as u32;
    out.info.origin = Pose {
        position: Point {
            x: grid.origin_x,
            y: grid.origin_y,
            z: 0.0,
        },
        orientation: Quaternion::IDENTITY,
    };
    // Widening to i32 in one loop and narrowing to i8 in another vectorises both; fused into one
    // loop, the compiler's narrowing of each lane costs more than the conversion itself.
    const CHUNK: usize = 64;
    out.data.clear();
    out.data.resize(values.len(), 0);
    for (out, values) in out.data.chunks_mut(CHUNK).zip(values.chunks(CHUNK)) {
        let mut percent = [0i32; CHUNK];
        for (q, &p) in percent.iter_mut().zip(values) {
            *q = occupancy_percent(p);
        }
        for (o, &q) in out.iter_mut().zip(&percent) {
            *o = q as i8;
        }
    }
}

/// The layout of `probability_map_raw`: dims `[row, col]`, row = iy (ny rows), col = ix.
pub fn map_layout_dims(grid: &Grid) -> [(&'static str, usize, usize); 2] {
    let (nx, ny) = (grid.nx, grid.ny);
    [("row", ny, ny * nx), ("col", nx, nx)]
}

/// The layout of `beliefs_raw`: dims `[obstacle, row, col]`, obstacle k holding id k + 1.
pub fn beliefs_layout_dims(grid: &Grid, obstacles: usize) -> [(&'static str, usize, usize); 3] {
    let (nx, ny) = (grid.nx, grid.ny);
    [
        ("obstacle", obstacles, obstacles * ny * nx),
        ("row", ny, ny * nx),
        ("col", nx, nx),
    ]
}

/// Sets a multi-array layout (std_msgs convention: dims outermost first, `stride` = entries
/// spanned by one step of that dim and all inner ones, `data_offset` 0), and clears the data.
pub fn set_layout(out: &mut Float32MultiArray, dims: &[(&'static str, usize, usize)]) {
    set_dims(out, dims);
    out.data.clear();
}

/// [`set_layout`]'s dims and offset, leaving the data as it is.
fn set_dims(out: &mut Float32MultiArray, dims: &[(&'static str, usize, usize)]) {
    let same = out.layout.dim.len() == dims.len()
        && out
            .layout
            .dim
            .iter()
            .zip(dims)
            .all(|(d, &(label, size, stride))| {
                d.label == label && d.size as usize == size && d.stride as usize == stride
            });
    if !same {
        out.layout.dim = dims
            .iter()
            .map(|&(label, size, stride)| MultiArrayDimension {
                label: label.to_string(),
                size: size as u32,
                stride: stride as u32,
            })
            .collect();
    }
    out.layout.data_offset = 0;
}

/// Writes Map_T at full (f32) precision as `probability_map_raw`: dims `[row, col]`,
/// `data[iy * nx + ix]`, the OccupancyGrid's order.
pub fn fill_map_raw(grid: &Grid, values: &[f64], out: &mut Float32MultiArray) {
    assert_eq!(
        values.len(),
        grid.cells_xy(),
        "values do not cover the field"
    );
    set_layout(out, &map_layout_dims(grid));
    out.data.extend(values.iter().map(|&p| p as f32));
}

/// Stamps a grid [`fill_occupancy_grid`] wrote, its values kept: the header and the map's load
/// time, as that would write them.
pub fn restamp_occupancy_grid(out: &mut OccupancyGrid, stamp: Time, frame_id: &str) {
    set_header(&mut out.header, stamp, frame_id);
    out.info.map_load_time = stamp;
}

/// Cells of all obstacles' fields together (l x nx x ny) from which [`fill_belief_grids`] and
/// [`fill_beliefs_raw`] split the obstacles across the cores. A cell costs about a nanosecond
/// to fill, a hand-off to the pool 10-40 us. Measured on the shared 2-core machine
/// (`cargo run --release --example fill_scale`, best of three runs): 8 x 14 400 cells fill
/// about as fast on two threads as on one, 32 x 10 000 1.3-1.75 times faster, 32 x 160 000
/// (the 400 x 400 field) up to 2 times when the second core is free and no slower when it is
/// busy; the paper's 8 x 2 400 cells are 3 times slower split. 250 000 keeps the paper's field
/// on one thread and splits from about 32 obstacles on a 90 x 90 field.
pub const PARALLEL_FILL_MIN_CELLS: usize = 250_000;

/// Every obstacle's P_i(c) (`occupancy[id - 1]`, `[iy][ix]`) as its `beliefs/obstacle_<id>`
/// grid `grids[id - 1]`, each as [`fill_occupancy_grid`] writes it. The obstacles are
/// independent, so with at least `parallel_min_cells` cells in all (normally
/// [`PARALLEL_FILL_MIN_CELLS`]) they are filled across the cores: the same bytes either way.
pub fn fill_belief_grids<F: AsRef<[f64]> + Sync>(
    grid: &Grid,
    occupancy: &[F],
    stamp: Time,
    frame_id: &str,
    grids: &mut [&mut OccupancyGrid],
    parallel_min_cells: usize,
) {
    assert_eq!(occupancy.len(), grids.len(), "one grid per obstacle");
    let fill = |(p, out): (&F, &mut &mut OccupancyGrid)| {
        fill_occupancy_grid(grid, p.as_ref(), stamp, frame_id, out)
    };
    if worth_splitting(occupancy.len() * grid.cells_xy(), parallel_min_cells) {
        occupancy.par_iter().zip(grids).for_each(fill);
    } else {
        occupancy.iter().zip(grids).for_each(fill);
    }
}

/// Writes every obstacle's P_i(c) (`occupancy[id - 1]`, `[iy][ix]`) at full (f32) precision as
/// `beliefs_raw`: dims [`beliefs_layout_dims`], `data[(id - 1) * ny * nx + iy * nx + ix]`. Split
/// across the cores as [`fill_belief_grids`], with the same bytes either way.
pub fn fill_beliefs_raw<F: AsRef<[f64]> + Sync>(
    grid: &Grid,
    occupancy: &[F],
    out: &mut Float32MultiArray,
    parallel_min_cells: usize,
) {
    let cells = grid.cells_xy();
    assert!(
        occupancy.iter().all(|p| p.as_ref().len() == cells),
        "values do not cover the field"
    );
    set_dims(out, &beliefs_layout_dims(grid, occupancy.len()));
    // Every entry is written below; a buffer already of this length (every tick but the first)
    // is not cleared first, which would cost a pass over all of it.
    let total = occupancy.len() * cells;
    out.data.truncate(total);
    out.data.resize(total, 0.0);
    let fill = |(to, p): (&mut [f32], &F)| {
        to.iter_mut()
            .zip(p.as_ref())
            .for_each(|(t, &p)| *t = p as f32);
    };
    if worth_splitting(total, parallel_min_cells) {
        out.data.par_chunks_mut(cells).zip(occupancy).for_each(fill);
    } else {
        out.data.chunks_mut(cells).zip(occupancy).for_each(fill);
    }
}

/// Writes `x` as C's `printf("%.9e")` does: `-1.234567890e+03`, `0.000000000e+00`, `nan`,
/// `inf`, `-inf`. The association status carries every float so.
pub fn write_e9(out: &mut String, x: f64) {
    if x.is_nan() {
        out.push_str("nan");
        return;
    }
    if x.is_infinite() {
        out.push_str(if x > 0.0 { "inf" } else { "-inf" });
        return;
    }
    // -0 (e.g. eq. 11 with nothing detected) is written as 0: the value is zero either way.
    let x = if x == 0.0 { 0.0 } else { x };
    let start = out.len();
    // Rust's `{:e}` rounds exactly like glibc (correctly rounded decimal) but writes the
    // exponent bare (`e3`, `e-5`); C writes a sign and at least two digits.
    write!(out, "{x:.9e}").expect("writing to a String cannot fail");
    let e = start + out[start..].find('e').expect("{:e} writes an exponent");
    let exponent: i32 = out[e + 1..]
        .parse()
        .expect("{:e} writes an integer exponent");
    out.truncate(e);
    let sign = if exponent < 0 { '-' } else { '+' };
    write!(out, "e{sign}{:02}", exponent.abs()).expect("writing to a String cannot fail");
}

/// `x` formatted as `%.9e`; see [`write_e9`].
pub fn fmt_e9(x: f64) -> String {
    let mut s = String::new();
    write_e9(&mut s, x);
    s
}

/// A stamp as exact decimal seconds, `sec.nanosec` with 9 fractional digits.
///
/// The association status's `scan_stamp` is written so, not in `%.9e`: ten significant digits
/// resolve only whole seconds of a system-clock stamp (~1.7e9 s), and a consumer must be able
/// to find the scan by its stamp. Any float parser reads it.
pub fn write_stamp(out: &mut String, stamp: Time) {
    let nanos = stamp.to_nanos();
    let sign = if nanos < 0 { "-" } else { "" };
    let abs = nanos.unsigned_abs();
    write!(
        out,
        "{sign}{}.{:09}",
        abs / 1_000_000_000,
        abs % 1_000_000_000
    )
    .expect("writing to a String cannot fail");
}

/// `name` of every association status.
pub const ASSOCIATION_STATUS_NAME: &str = "probmap/association";

/// Why the node refused a scan whole, every detection of it rejected with it (docs/INTERFACE.md
/// "Bad input"). A stale scan (older than the pose history or than `max_scan_age`) is dropped
/// rather than refused.
#[derive(Debug, Clone, PartialEq)]
pub enum ScanRefusal {
    /// ROS time has not started: no `/clock` yet.
    NoClock,
    /// The scan's frame is neither the map frame nor the vehicle frame.
    Frame {
        /// The scan's frame.
        frame: String,
        /// The map frame (`frame_id`).
        map: String,
        /// The vehicle frame (`base_frame`).
        vehicle: String,
    },
    /// Stamped too far ahead of ROS time.
    Future {
        /// How far ahead (s).
        ahead: f64,
    },
    /// No vehicle pose at the stamp.
    NoPose(PoseLookupError),
    /// The estimator refused it.
    Estimator(ScanError),
}

impl ScanRefusal {
    /// Whether the scan came too late (dropped as stale) rather than being refused.
    pub fn is_stale(&self) -> bool {
        matches!(
            self,
            ScanRefusal::NoPose(PoseLookupError::OlderThanHistory { .. })
                | ScanRefusal::Estimator(ScanError::TooOld { .. })
        )
    }
}

impl std::fmt::Display for ScanRefusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let verb = if self.is_stale() {
            "dropped"
        } else {
            "refused"
        };
        write!(f, "Scan {verb}: ")?;
        match self {
            ScanRefusal::NoClock => write!(f, "ROS time has not started (no /clock yet)"),
            ScanRefusal::Frame {
                frame,
                map,
                vehicle,
            } => write!(
                f,
                "frame {frame:?} is neither the map frame {map:?} nor the vehicle frame \
                 {vehicle:?}"
            ),
            ScanRefusal::Future { ahead } => {
                write!(f, "stamped {ahead:.3} s ahead of ROS time")
            }
            ScanRefusal::NoPose(e) => write!(f, "{e}"),
            ScanRefusal::Estimator(e) => write!(f, "{e}"),
        }
    }
}

/// Why a detection was rejected, as its association status says after `rejected: `.
#[derive(Debug, Clone, Copy)]
pub enum Rejection<'a> {
    /// By the estimator ([`Decision::reason`]; `None`: no reason given).
    Estimator(Option<Reason>),
    /// By the node alone: a pose it could not use.
    Input(&'a InputError),
    /// With its whole scan.
    Scan(&'a ScanRefusal),
}

impl std::fmt::Display for Rejection<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Rejection::Estimator(Some(reason)) => write_reason(f, *reason),
            Rejection::Estimator(None) => write!(f, "no reason given"),
            Rejection::Input(e) => write!(f, "{e}"),
            Rejection::Scan(r) => write!(f, "{r}"),
        }
    }
}

/// Writes an estimator's [`Reason`] as its sentence.
pub fn write_reason(out: &mut impl std::fmt::Write, reason: Reason) -> std::fmt::Result {
    match reason {
        Reason::NotFinite => write!(out, "Detection has a non-finite number"),
        Reason::OutsideField { x, y } => {
            write!(out, "Detection at ({x:.3}, {y:.3}) is outside the field")
        }
        Reason::OutsideCone { x, y } => {
            write!(
                out,
                "Detection at ({x:.3}, {y:.3}) is outside the sensor cone"
            )
        }
        Reason::NoObstacleLeft => write!(
            out,
            "No obstacle left for it: the scan has more detections than l"
        ),
        Reason::Forced { undetected: 0 } => write!(
            out,
            "Forced: no score beat the threshold and no undetected obstacle was left"
        ),
        Reason::Forced { undetected } => {
            write!(out, "Forced: no score beat the threshold and ")?;
            write_forced_case(out, undetected)
        }
        Reason::Reinitialised { obstacle, .. } => write!(
            out,
            "Obstacle {obstacle}'s belief did not overlap the detection; reinitialised from a \
             uniform prior"
        ),
    }
}

/// Writes why no undetected obstacle was left for a forced detection, given |D^c| before the
/// scan: none was undetected, or the joint assignment gave them all to other detections of the
/// scan.
fn write_forced_case(out: &mut impl std::fmt::Write, undetected: usize) -> std::fmt::Result {
    match undetected {
        0 => write!(out, "every obstacle is already detected"),
        1 => write!(
            out,
            "the one undetected obstacle went to another detection of the scan"
        ),
        n => write!(
            out,
            "all {n} undetected obstacles went to other detections of the scan"
        ),
    }
}

/// Writes one association decision as a `diagnostic_msgs/DiagnosticStatus` (docs/INTERFACE.md):
/// `name` `probmap/association`, `level` OK, WARN for forced and rejected; `message` a short
/// sentence; `values` in this order: `scan_stamp`, `detection_index`, `x`, `y`, `yaw`,
/// `decision`, `obstacle`, `threshold`, `best`, `p_best`, `p_<i>` for every i in D (by id),
/// `detected_before`, `p_error`, and `p_error_lower`, `p_error_upper` when eq. 9's bounds exist
/// (matched; forced too). Floats are `%.9e` ([`write_e9`]), the stamp exact ([`write_stamp`]),
/// integers plain; `obstacle` and `best` are `none` when there is no such obstacle.
pub fn association_status(d: &Decision, scan_stamp: Time) -> DiagnosticStatus {
    let obstacle = d
        .obstacle
        .map_or_else(|| "none".to_string(), |i| i.to_string());
    let (level, message) = match d.kind {
        DecisionKind::Matched => (DiagnosticStatus::OK, format!("matched obstacle {obstacle}")),
        DecisionKind::New => (DiagnosticStatus::OK, format!("new obstacle {obstacle}")),
        DecisionKind::Tentative => (
            DiagnosticStatus::OK,
            format!("tentative new obstacle {obstacle}"),
        ),
        DecisionKind::Forced => {
            let undetected = match d.reason {
                Some(Reason::Forced { undetected } | Reason::Reinitialised { undetected, .. }) => {
                    undetected
                }
                _ => 0,
            };
            let mut message = format!("forced onto obstacle {obstacle}: ");
            write_forced_case(&mut message, undetected).expect("writing to a String cannot fail");
            (DiagnosticStatus::WARN, message)
        }
        DecisionKind::Rejected => (
            DiagnosticStatus::WARN,
            format!("rejected: {}", Rejection::Estimator(d.reason)),
        ),
    };
    let fields = StatusFields {
        index: d.detection_index,
        detection: d.detection,
        kind: d.kind,
        obstacle: d.obstacle,
        threshold: d.threshold,
        best: d.best,
        p_best: d.p_best,
        scores: &d.scores,
        detected_before: d.detected_before,
        p_error: d.p_error,
        p_error_bounds: d.p_error_bounds,
    };
    status(level, message, &fields, scan_stamp)
}

/// The association status of a detection the node rejected before the estimator saw it, alone
/// or with its scan: what [`association_status`] writes of a rejected decision, against D as it
/// stands (`threshold`, m = `detected_before`), with `detection` as received.
pub fn rejection_status(
    index: usize,
    detection: Detection,
    why: Rejection<'_>,
    threshold: f64,
    detected_before: usize,
    scan_stamp: Time,
) -> DiagnosticStatus {
    let fields = StatusFields {
        index,
        detection,
        kind: DecisionKind::Rejected,
        obstacle: None,
        threshold,
        best: None,
        p_best: f64::NAN,
        scores: &[],
        detected_before,
        p_error: f64::NAN,
        p_error_bounds: None,
    };
    let message = format!("rejected: {why}");
    status(DiagnosticStatus::WARN, message, &fields, scan_stamp)
}

/// What an association status says of one detection, whoever decided it: the fields of
/// [`Decision`] that it publishes.
struct StatusFields<'a> {
    index: usize,
    detection: Detection,
    kind: DecisionKind,
    obstacle: Option<usize>,
    threshold: f64,
    best: Option<usize>,
    p_best: f64,
    scores: &'a [(usize, f64)],
    detected_before: usize,
    p_error: f64,
    p_error_bounds: Option<(f64, f64)>,
}

/// The key writer of every association status: `values` in the order of
/// [`association_status`].
fn status(level: u8, message: String, d: &StatusFields, scan_stamp: Time) -> DiagnosticStatus {
    let mut values = Vec::with_capacity(14 + d.scores.len());
    let mut kv = |key: &str, write: &dyn Fn(&mut String)| {
        let mut value = String::new();
        write(&mut value);
        values.push(KeyValue {
            key: key.to_string(),
            value,
        });
    };
    let e9 = |x: f64| move |s: &mut String| write_e9(s, x);
    let id = |i: Option<usize>| {
        move |s: &mut String| match i {
            Some(i) => write!(s, "{i}").expect("writing to a String cannot fail"),
            None => s.push_str("none"),
        }
    };
    kv("scan_stamp", &|s| write_stamp(s, scan_stamp));
    kv("detection_index", &|s| {
        write!(s, "{}", d.index).expect("writing to a String cannot fail")
    });
    kv("x", &e9(d.detection.x));
    kv("y", &e9(d.detection.y));
    kv("yaw", &e9(d.detection.yaw));
    kv("decision", &|s| s.push_str(d.kind.as_str()));
    kv("obstacle", &id(d.obstacle));
    kv("threshold", &e9(d.threshold));
    kv("best", &id(d.best));
    kv("p_best", &e9(d.p_best));
    for &(i, p) in d.scores {
        kv(&format!("p_{i}"), &e9(p));
    }
    kv("detected_before", &|s| {
        write!(s, "{}", d.detected_before).expect("writing to a String cannot fail")
    });
    kv("p_error", &e9(d.p_error));
    if let Some((lower, upper)) = d.p_error_bounds {
        kv("p_error_lower", &e9(lower));
        kv("p_error_upper", &e9(upper));
    }
    DiagnosticStatus {
        level,
        name: ASSOCIATION_STATUS_NAME.to_string(),
        message,
        hardware_id: String::new(),
        values,
    }
}

/// Sets a header's stamp and frame, reusing the frame string's buffer.
pub fn set_header(header: &mut Header, stamp: Time, frame_id: &str) {
    header.stamp = stamp;
    if header.frame_id != frame_id {
        header.frame_id.clear();
        header.frame_id.push_str(frame_id);
    }
}

/// A colour per obstacle id, cycling through eight distinguishable hues.
pub fn obstacle_color(id: usize, alpha: f32) -> ColorRGBA {
    const PALETTE: [(f32, f32, f32); 8] = [
        (0.90, 0.10, 0.10),
        (0.10, 0.45, 0.90),
        (0.10, 0.70, 0.20),
        (0.95, 0.60, 0.05),
        (0.60, 0.20, 0.80),
        (0.05, 0.75, 0.75),
        (0.85, 0.30, 0.60),
        (0.50, 0.50, 0.10),
    ];
    let (r, g, b) = PALETTE[(id.max(1) - 1) % PALETTE.len()];
    ColorRGBA { r, g, b, a: alpha }
}

/// The 2-sigma ellipse of a 2x2 covariance: (semi-axis along the major direction, minor
/// semi-axis, angle of the major axis from +x in rad).
///
/// For the symmetric [[a, b], [b, c]] the eigenvalues are (a + c)/2 +- sqrt(((a - c)/2)^2 + b^2)
/// and the major eigenvector lies at 0.5 * atan2(2b, a - c). Tiny negative eigenvalues from
/// rounding are taken as 0.
pub fn two_sigma_ellipse(cov: [[f64; 2]; 2]) -> (f64, f64, f64) {
    let (a, b, c) = (cov[0][0], 0.5 * (cov[0][1] + cov[1][0]), cov[1][1]);
    let mean = 0.5 * (a + c);
    let r = (0.25 * (a - c) * (a - c) + b * b).sqrt();
    let major = (mean + r).max(0.0).sqrt();
    let minor = (mean - r).max(0.0).sqrt();
    (2.0 * major, 2.0 * minor, 0.5 * (2.0 * b).atan2(a - c))
}

/// What the markers show of one detected obstacle.
#[derive(Debug, Clone, Copy)]
pub struct ObstacleView<'a> {
    /// Obstacle id, 1..=l.
    pub id: usize,
    /// Its belief.
    pub belief: &'a Belief,
    /// False while tentative.
    pub confirmed: bool,
}

impl<'a> From<&'a Track> for ObstacleView<'a> {
    fn from(t: &'a Track) -> Self {
        ObstacleView {
            id: t.id,
            belief: &t.belief,
            confirmed: t.confirmed,
        }
    }
}

/// Marker namespaces, one per kind of shape; the marker id is the obstacle id in each.
pub const MARKER_NAMESPACES: [&str; 4] = [
    "probmap/mean",
    "probmap/covariance",
    "probmap/heading",
    "probmap/label",
];

/// Writes the RViz markers of the detected obstacles into `out`: first one DELETEALL (so that
/// obstacles no longer in D vanish), then per track, in namespaces [`MARKER_NAMESPACES`] with
/// the obstacle id as marker id:
/// - a sphere at the mean position, one cell across;
/// - the 2-sigma covariance ellipse as a flat cylinder: its x and y diameters are twice the
///   2-sigma semi-axes (so its rim is the 2-sigma contour), rotated to the major axis;
/// - an arrow along the circular-mean heading, three cells long times the mean resultant length
///   (short when the heading is uncertain);
/// - a text label `obstacle <id>` (`(tentative)` until confirmed) above the mean.
///
/// All in the map frame `frame_id`, stamped `stamp` (the beliefs' time), living forever.
pub fn fill_obstacle_markers<'a>(
    grid: &Grid,
    obstacles: impl ExactSizeIterator<Item = ObstacleView<'a>>,
    stamp: Time,
    frame_id: &str,
    out: &mut MarkerArray,
) {
    let n = 1 + MARKER_NAMESPACES.len() * obstacles.len();
    out.markers.resize_with(n, Marker::default);
    out.markers.truncate(n);
    let cell = grid.resolution;
    let (clear, shapes) = out.markers.split_at_mut(1);
    let clear = &mut clear[0];
    set_header(&mut clear.header, stamp, frame_id);
    clear.action = Marker::DELETEALL;
    clear.ns.clear();
    clear.id = 0;

    for (track, group) in obstacles.zip(shapes.chunks_exact_mut(4)) {
        let ((mx, my), cov) = track.belief.position_moments(grid);
        let (heading, resultant) = track.belief.mean_heading(grid);
        let (major, minor, angle) = two_sigma_ellipse(cov);
        let alpha = if track.confirmed { 1.0 } else { 0.5 };
        let at = |z: f64, yaw: f64| Pose {
            position: Point { x: mx, y: my, z },
            orientation: Quaternion::from_yaw(yaw),
        };
        for (k, m) in group.iter_mut().enumerate() {
            set_header(&mut m.header, stamp, frame_id);
            if m.ns != MARKER_NAMESPACES[k] {
                m.ns.clear();
                m.ns.push_str(MARKER_NAMESPACES[k]);
            }
            m.id = track.id as i32;
            m.action = Marker::ADD;
            m.color = obstacle_color(track.id, alpha);
            m.text.clear();
        }
        let [mean, ellipse, arrow, label] = group else {
            unreachable!("chunks of four")
        };
        mean.type_ = Marker::SPHERE;
        mean.pose = at(0.0, 0.0);
        mean.scale = Vector3 {
            x: cell,
            y: cell,
            z: cell,
        };

        ellipse.type_ = Marker::CYLINDER;
        ellipse.pose = at(0.0, angle);
        // RViz refuses zero scales; a belief on one cell has zero spread between cell centres.
        let min_diameter = 1e-3 * cell;
        ellipse.scale = Vector3 {
            x: (2.0 * major).max(min_diameter),
            y: (2.0 * minor).max(min_diameter),
            z: 0.05 * cell,
        };
        ellipse.color.a = 0.35 * alpha;

        arrow.type_ = Marker::ARROW;
        arrow.pose = at(0.0, heading);
        arrow.scale = Vector3 {
            x: 3.0 * cell * resultant.max(0.1),
            y: 0.3 * cell,
            z: 0.3 * cell,
        };

        label.type_ = Marker::TEXT_VIEW_FACING;
        label.pose = at(1.5 * cell, 0.0);
        label.scale = Vector3 {
            x: 0.0,
            y: 0.0,
            z: cell,
        };
        write!(label.text, "obstacle {}", track.id).expect("writing to a String cannot fail");
        if !track.confirmed {
            label.text.push_str(" (tentative)");
        }
    }
}

#[cfg(test)]
mod tests {
    use std::f64::consts::{FRAC_PI_2, PI};

    use super::*;
    use crate::grid::Window;
    use crate::Cell;

    fn quaternion(x: f64, y: f64, z: f64, w: f64) -> Quaternion {
        Quaternion { x, y, z, w }
    }

    #[test]
    fn yaw_is_read_from_unit_and_nearly_unit_quaternions() {
        let q = Quaternion::from_yaw(FRAC_PI_2);
        assert!((yaw_of(&q).unwrap() - FRAC_PI_2).abs() < 1e-12);
        // Three digits typed by hand: norm 0.99985, accepted and normalised.
        let hand = quaternion(0.0, 0.0, 0.707, 0.707);
        assert!((yaw_of(&hand).unwrap() - FRAC_PI_2).abs() < 1e-12);
        // -pi/2 comes back in [0, 2*pi).
        let q = Quaternion::from_yaw(-FRAC_PI_2);
        assert!((yaw_of(&q).unwrap() - 1.5 * PI).abs() < 1e-12);
    }

    #[test]
    fn zero_scaled_and_non_finite_quaternions_are_refused() {
        assert_eq!(
            yaw_of(&quaternion(0.0, 0.0, 0.0, 0.0)),
            Err(InputError::BadQuaternion { norm: 0.0 })
        );
        assert!(matches!(
            yaw_of(&quaternion(0.0, 0.0, 0.0, 2.0)),
            Err(InputError::BadQuaternion { .. })
        ));
        assert!(matches!(
            yaw_of(&quaternion(
                0.0,
                0.0,
                0.0,
                1.0 + 1.5 * QUATERNION_NORM_TOLERANCE
            )),
            Err(InputError::BadQuaternion { .. })
        ));
        assert!(yaw_of(&quaternion(
            0.0,
            0.0,
            0.0,
            1.0 + 0.5 * QUATERNION_NORM_TOLERANCE
        ))
        .is_ok());
        assert!(matches!(
            yaw_of(&quaternion(f64::NAN, 0.0, 0.0, 1.0)),
            Err(InputError::NotFinite { .. })
        ));
    }

    #[test]
    fn poses_with_non_finite_positions_are_refused_z_is_ignored() {
        let mut p = Pose::default();
        p.position.z = f64::NAN;
        assert_eq!(pose2_of(&p).unwrap(), Pose2::new(0.0, 0.0, 0.0));
        p.position.x = f64::INFINITY;
        assert_eq!(
            pose2_of(&p),
            Err(InputError::NotFinite { what: "Position" })
        );
    }

    #[test]
    fn detections_outside_the_closed_field_are_refused() {
        let g = Grid::paper();
        assert!(detection_in_field(&g, Pose2::new(30.0, 20.0, 0.0)).is_ok());
        assert_eq!(
            detection_in_field(&g, Pose2::new(30.5, 0.0, 0.0)),
            Err(InputError::OutsideField { x: 30.5, y: 0.0 })
        );
    }

    #[test]
    fn e9_matches_c_printf() {
        // Values worked by hand against `printf '%.9e'`.
        assert_eq!(fmt_e9(0.0), "0.000000000e+00");
        assert_eq!(fmt_e9(-0.0), "0.000000000e+00");
        assert_eq!(fmt_e9(1234.5), "1.234500000e+03");
        assert_eq!(fmt_e9(-6.63145596216231e-5), "-6.631455962e-05");
        assert_eq!(fmt_e9(1.0 / (4800.0 * PI)), "6.631455962e-05");
        assert_eq!(fmt_e9(1e100), "1.000000000e+100");
        assert_eq!(fmt_e9(f64::NAN), "nan");
        assert_eq!(fmt_e9(f64::NEG_INFINITY), "-inf");
        // Rounds to nearest: 9.9999999996 has ten nines after rounding -> next power of ten.
        assert_eq!(fmt_e9(9.9999999996), "1.000000000e+01");
    }

    #[test]
    fn stamps_are_written_exactly() {
        let mut s = String::new();
        write_stamp(
            &mut s,
            Time {
                sec: 1_712_320_496,
                nanosec: 5,
            },
        );
        assert_eq!(s, "1712320496.000000005");
        s.clear();
        write_stamp(&mut s, Time::from_nanos(-1));
        assert_eq!(s, "-0.000000001");
    }

    #[test]
    fn occupancy_grid_is_row_major_x_fastest_from_the_lower_left_corner() {
        let g = Grid::new(3.0, 2.0, -1.5, -1.0, 0.5, 4).unwrap();
        // 6 x 4 cells; value = cell index / 100 so that data reads back the index.
        let values: Vec<f64> = (0..g.cells_xy()).map(|i| i as f64 / 100.0).collect();
        let mut msg = OccupancyGrid::default();
        let stamp = Time { sec: 3, nanosec: 7 };
        fill_occupancy_grid(&g, &values, stamp, "map", &mut msg);
        assert_eq!((msg.info.width, msg.info.height), (6, 4));
        assert_eq!(msg.info.resolution, 0.5);
        assert_eq!(
            (msg.info.origin.position.x, msg.info.origin.position.y),
            (-1.5, -1.0)
        );
        assert_eq!(msg.info.origin.orientation, Quaternion::IDENTITY);
        assert_eq!(msg.header.frame_id, "map");
        assert_eq!(msg.header.stamp, stamp);
        // Cell (ix 2, iy 1) covers [-0.5, 0) x [-0.5, 0).
        let Cell { ix, iy } = g.cell_of(-0.25, -0.25).unwrap();
        assert_eq!((ix, iy), (2, 1));
        assert_eq!(msg.data[iy * 6 + ix], (iy * 6 + ix) as i8);
        // Refilling reuses the buffer.
        let ptr = msg.data.as_ptr();
        fill_occupancy_grid(&g, &values, stamp, "map", &mut msg);
        assert_eq!(msg.data.as_ptr(), ptr);
    }

    #[test]
    fn occupancy_values_round_and_clamp() {
        assert_eq!(occupancy_value(0.0), 0);
        assert_eq!(occupancy_value(0.004), 0);
        assert_eq!(occupancy_value(0.005), 1);
        assert_eq!(occupancy_value(0.5), 50);
        assert_eq!(occupancy_value(1.0), 100);
        assert_eq!(occupancy_value(1.0 + 1e-12), 100);
        assert_eq!(occupancy_value(-1e-12), 0);
        assert_eq!(occupancy_value(f64::NAN), -1);
    }

    /// Probabilities next to every rounding boundary of `100 p` (the halves `k + 0.5` and the
    /// integers, with their neighbouring doubles), out of range, non-finite, and pseudo-random.
    fn awkward_probabilities() -> Vec<f64> {
        let mut ps = vec![
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            -0.0,
            f64::MIN_POSITIVE,
            f64::from_bits(1),
            1e300,
            -1e300,
            -0.5,
            1.5,
        ];
        for k in 0..=201 {
            let p = k as f64 * 0.005;
            for ulps in 0..=8 {
                ps.push(f64::from_bits(p.to_bits() + ulps));
                ps.push(f64::from_bits(p.to_bits().saturating_sub(ulps)));
            }
        }
        let mut state = 0x2545_f491_4f6c_dd1du64;
        for _ in 0..10_000 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            ps.push((state >> 11) as f64 / (1u64 << 53) as f64 * 1.2 - 0.1);
        }
        ps
    }

    /// The vectorising rounding is libm's: `round(100 p)` (halves away from zero) clamped to
    /// [0, 100], NaN as -1, for single values and for a whole field (whose length is no
    /// multiple of the fill's chunk).
    #[test]
    fn occupancy_values_equal_libm_rounding_at_every_boundary() {
        let libm = |p: f64| -> i8 {
            if p.is_nan() {
                -1
            } else {
                (100.0 * p).round().clamp(0.0, 100.0) as i8
            }
        };
        let ps = awkward_probabilities();
        for &p in &ps {
            assert_eq!(
                occupancy_value(p),
                libm(p),
                "p = {p:e} ({:#x})",
                p.to_bits()
            );
        }
        // The double just below 0.5 rounds down, where adding 0.5 would round it up.
        assert_eq!(occupancy_value(0.49999999999999994 / 100.0), 0);

        let g = Grid::new(6.5, 5.5, 0.0, 0.0, 0.5, 4).unwrap();
        let mut msg = OccupancyGrid::default();
        for start in (0..ps.len() - g.cells_xy()).step_by(g.cells_xy()) {
            let values = &ps[start..start + g.cells_xy()];
            fill_occupancy_grid(&g, values, Time::ZERO, "map", &mut msg);
            let want: Vec<i8> = values.iter().map(|&p| libm(p)).collect();
            assert_eq!(msg.data, want);
        }
    }

    #[test]
    fn raw_arrays_carry_labelled_dims_with_strides() {
        let g = Grid::new(3.0, 2.0, 0.0, 0.0, 1.0, 4).unwrap();
        let values: Vec<f64> = (0..6).map(|i| i as f64 * 0.1).collect();
        let mut map = Float32MultiArray::default();
        fill_map_raw(&g, &values, &mut map);
        let dims: Vec<(String, u32, u32)> = map
            .layout
            .dim
            .iter()
            .map(|d| (d.label.clone(), d.size, d.stride))
            .collect();
        assert_eq!(dims, [("row".to_string(), 2, 6), ("col".to_string(), 3, 3)]);
        assert_eq!(map.data[4], 0.4f32);

        let mut beliefs = Float32MultiArray::default();
        fill_beliefs_raw(
            &g,
            &[values.clone(), values.clone()],
            &mut beliefs,
            usize::MAX,
        );
        assert_eq!(beliefs.layout.dim[0].label, "obstacle");
        assert_eq!(
            (beliefs.layout.dim[0].size, beliefs.layout.dim[0].stride),
            (2, 12)
        );
        // Element [1][1][2] sits at 1 * stride[1] + 1 * stride[2] + 2 = 6 + 3 + 2.
        assert_eq!(beliefs.data.len(), 12);
        assert_eq!(beliefs.data[6 + 3 + 2], 0.5f32);
    }

    #[test]
    fn belief_fills_across_the_cores_write_the_serial_bytes() {
        let g = Grid::new(7.0, 5.0, -1.0, 2.0, 1.0, 4).unwrap();
        // Values over [0, 1] with halves and the ends, different per obstacle.
        let occupancy: Vec<Vec<f64>> = (0..5)
            .map(|i| {
                (0..g.cells_xy())
                    .map(|c| ((c * 7 + i * 3) % 21) as f64 / 20.0)
                    .collect()
            })
            .collect();
        let stamp = Time { sec: 3, nanosec: 5 };
        let run = |parallel_min_cells: usize| {
            let mut grids = vec![OccupancyGrid::default(); occupancy.len()];
            let mut refs: Vec<&mut OccupancyGrid> = grids.iter_mut().collect();
            fill_belief_grids(&g, &occupancy, stamp, "map", &mut refs, parallel_min_cells);
            // A raw buffer left longer by an earlier tick, which every entry must overwrite.
            let mut raw = Float32MultiArray {
                data: vec![7.0; 3 * occupancy.len() * g.cells_xy()],
                ..Default::default()
            };
            fill_beliefs_raw(&g, &occupancy, &mut raw, parallel_min_cells);
            (grids, raw)
        };
        let (serial_grids, serial_raw) = run(usize::MAX);
        let (parallel_grids, parallel_raw) = run(0);
        assert_eq!(serial_grids, parallel_grids);
        assert_eq!(serial_raw, parallel_raw);
        for (p, out) in occupancy.iter().zip(&serial_grids) {
            let mut one = OccupancyGrid::default();
            fill_occupancy_grid(&g, p, stamp, "map", &mut one);
            assert_eq!(&one, out);
        }
        let expected: Vec<f32> = occupancy.iter().flatten().map(|&p| p as f32).collect();
        assert_eq!(serial_raw.data, expected);
    }

    fn decision(kind: DecisionKind) -> Decision {
        Decision {
            detection_index: 2,
            detection: Detection {
                x: 1.5,
                y: -2.0,
                yaw: 0.25,
            },
            kind,
            obstacle: Some(3),
            threshold: 1.0 / (4800.0 * PI),
            best: Some(3),
            p_best: 1e-3,
            scores: vec![(1, 2e-5), (3, 1e-3)],
            detected_before: 2,
            p_error: 0.125,
            p_error_bounds: Some((0.1, 0.875)),
            reason: None,
        }
    }

    fn value<'a>(s: &'a DiagnosticStatus, key: &str) -> &'a str {
        &s.values
            .iter()
            .find(|kv| kv.key == key)
            .unwrap_or_else(|| panic!("no key {key}"))
            .value
    }

    #[test]
    fn association_status_has_every_key_in_order() {
        let stamp = Time {
            sec: 12,
            nanosec: 500_000_000,
        };
        let s = association_status(&decision(DecisionKind::Matched), stamp);
        let keys: Vec<&str> = s.values.iter().map(|kv| kv.key.as_str()).collect();
        assert_eq!(
            keys,
            [
                "scan_stamp",
                "detection_index",
                "x",
                "y",
                "yaw",
                "decision",
                "obstacle",
                "threshold",
                "best",
                "p_best",
                "p_1",
                "p_3",
                "detected_before",
                "p_error",
                "p_error_lower",
                "p_error_upper"
            ]
        );
        assert_eq!(s.name, "probmap/association");
        assert_eq!(s.level, DiagnosticStatus::OK);
        assert_eq!(s.message, "matched obstacle 3");
        assert_eq!(value(&s, "scan_stamp"), "12.500000000");
        assert_eq!(value(&s, "threshold"), "6.631455962e-05");
        assert_eq!(value(&s, "p_3"), "1.000000000e-03");
        assert_eq!(value(&s, "decision"), "matched");
        assert_eq!(value(&s, "detection_index"), "2");
    }

    #[test]
    fn rejected_and_forced_statuses_warn_and_say_why() {
        let d = decision(DecisionKind::Rejected);
        let outside = InputError::OutsideField { x: 99.0, y: 0.0 };
        let why = Rejection::Input(&outside);
        let s = rejection_status(2, d.detection, why, d.threshold, 2, Time::ZERO);
        assert_eq!(s.level, DiagnosticStatus::WARN);
        assert_eq!(
            s.message,
            "rejected: Detection at (99.000, 0.000) lies outside the field"
        );
        assert_eq!(value(&s, "obstacle"), "none");
        assert_eq!(value(&s, "p_error"), "nan");
        assert!(s.values.iter().all(|kv| kv.key != "p_error_lower"));

        let mut d = decision(DecisionKind::Forced);
        d.reason = Some(Reason::Forced { undetected: 0 });
        let s = association_status(&d, Time::ZERO);
        assert_eq!(s.level, DiagnosticStatus::WARN);
        assert_eq!(value(&s, "decision"), "forced");
        assert_eq!(
            s.message,
            "forced onto obstacle 3: every obstacle is already detected"
        );
    }

    /// Regression: a forced status said "every obstacle is already detected" also when D^c was
    /// not empty and the joint assignment had given its obstacles to other detections of the
    /// scan. It now says which case forced it, reinitialised or not.
    #[test]
    fn a_forced_status_says_whether_undetected_obstacles_went_to_other_detections() {
        let forced = |reason| {
            let mut d = decision(DecisionKind::Forced);
            d.reason = Some(reason);
            association_status(&d, Time::ZERO).message
        };
        assert_eq!(
            forced(Reason::Forced { undetected: 1 }),
            "forced onto obstacle 3: the one undetected obstacle went to another detection of the \
             scan"
        );
        assert_eq!(
            forced(Reason::Reinitialised {
                obstacle: 3,
                undetected: 2
            }),
            "forced onto obstacle 3: all 2 undetected obstacles went to other detections of the \
             scan"
        );
        assert_eq!(
            forced(Reason::Reinitialised {
                obstacle: 3,
                undetected: 0
            }),
            "forced onto obstacle 3: every obstacle is already detected"
        );
    }

    /// The estimator's reasons and the node's refusals, each as the sentence its status says.
    #[test]
    fn every_reason_and_refusal_has_its_sentence() {
        let text = |why: Rejection| why.to_string();
        let reason = |r| text(Rejection::Estimator(Some(r)));
        assert_eq!(
            reason(Reason::NotFinite),
            "Detection has a non-finite number"
        );
        assert_eq!(
            reason(Reason::OutsideField { x: 31.0, y: -0.5 }),
            "Detection at (31.000, -0.500) is outside the field"
        );
        assert_eq!(
            reason(Reason::OutsideCone { x: -5.0, y: 0.0 }),
            "Detection at (-5.000, 0.000) is outside the sensor cone"
        );
        assert_eq!(
            reason(Reason::NoObstacleLeft),
            "No obstacle left for it: the scan has more detections than l"
        );
        assert_eq!(
            reason(Reason::Forced { undetected: 0 }),
            "Forced: no score beat the threshold and no undetected obstacle was left"
        );
        assert_eq!(
            reason(Reason::Forced { undetected: 1 }),
            "Forced: no score beat the threshold and the one undetected obstacle went to another \
             detection of the scan"
        );
        assert_eq!(
            reason(Reason::Forced { undetected: 2 }),
            "Forced: no score beat the threshold and all 2 undetected obstacles went to other \
             detections of the scan"
        );
        assert_eq!(
            reason(Reason::Reinitialised {
                obstacle: 3,
                undetected: 0
            }),
            "Obstacle 3's belief did not overlap the detection; reinitialised from a uniform prior"
        );
        assert_eq!(text(Rejection::Estimator(None)), "no reason given");
        let refusal = |r: ScanRefusal| text(Rejection::Scan(&r));
        assert_eq!(
            refusal(ScanRefusal::NoClock),
            "Scan refused: ROS time has not started (no /clock yet)"
        );
        assert_eq!(
            refusal(ScanRefusal::Frame {
                frame: "camera".into(),
                map: "map".into(),
                vehicle: "base_link".into()
            }),
            "Scan refused: frame \"camera\" is neither the map frame \"map\" nor the vehicle frame \
             \"base_link\""
        );
        assert_eq!(
            refusal(ScanRefusal::Future { ahead: 2.5 }),
            "Scan refused: stamped 2.500 s ahead of ROS time"
        );
        assert_eq!(
            refusal(ScanRefusal::NoPose(PoseLookupError::Empty)),
            "Scan refused: No vehicle pose received yet"
        );
        let old = ScanRefusal::NoPose(PoseLookupError::OlderThanHistory { age: 3.0 });
        assert!(old.is_stale());
        assert_eq!(
            refusal(old),
            "Scan dropped: Stamp is 3.000 s older than the pose history (oldest pose kept)"
        );
        let too_old = ScanError::TooOld {
            stamp: 1.0,
            age: 2.0,
            max_age: 1.0,
        };
        assert!(ScanRefusal::Estimator(too_old.clone()).is_stale());
        assert_eq!(
            refusal(ScanRefusal::Estimator(too_old)),
            "Scan dropped: Scan stamped 1.000 s is 2.000 s older than the beliefs, beyond \
             max_scan_age 1.000 s"
        );
        let not_finite = ScanRefusal::Estimator(ScanError::NotFinite { what: "stamp" });
        assert!(!not_finite.is_stale());
        assert_eq!(
            refusal(not_finite),
            "Scan refused: Scan has a non-finite stamp"
        );
    }

    /// A detection rejected by the node has the status of one the estimator rejected, but for
    /// its sentence: the same keys in the same order, the same values.
    #[test]
    fn a_node_rejection_is_written_as_a_rejected_decision() {
        let mut d = decision(DecisionKind::Rejected);
        (d.obstacle, d.best, d.p_best) = (None, None, f64::NAN);
        d.scores.clear();
        (d.p_error, d.p_error_bounds) = (f64::NAN, None);
        d.reason = Some(Reason::NotFinite);
        let stamp = Time {
            sec: 3,
            nanosec: 25,
        };
        let decided = association_status(&d, stamp);
        let refused = ScanRefusal::NoClock;
        let why = Rejection::Scan(&refused);
        let node = rejection_status(2, d.detection, why, d.threshold, 2, stamp);
        assert_eq!(node.values, decided.values);
        assert_eq!((node.level, &node.name), (decided.level, &decided.name));
        assert_eq!(
            decided.message,
            "rejected: Detection has a non-finite number"
        );
        assert_eq!(
            node.message,
            "rejected: Scan refused: ROS time has not started (no /clock yet)"
        );
    }

    #[test]
    fn two_sigma_ellipse_of_a_rotated_covariance() {
        // Variances 4 and 1 along axes rotated by 30 degrees: R diag(4, 1) R^T.
        let t = PI / 6.0;
        let (c, s) = (t.cos(), t.sin());
        let cov = [
            [4.0 * c * c + s * s, 3.0 * c * s],
            [3.0 * c * s, 4.0 * s * s + c * c],
        ];
        let (major, minor, angle) = two_sigma_ellipse(cov);
        assert!((major - 4.0).abs() < 1e-12);
        assert!((minor - 2.0).abs() < 1e-12);
        assert!((angle - t).abs() < 1e-12);
        // Degenerate: all mass in one cell.
        assert_eq!(two_sigma_ellipse([[0.0, 0.0], [0.0, 0.0]]), (0.0, 0.0, 0.0));
    }

    #[test]
    fn markers_start_with_deleteall_then_four_shapes_per_track() {
        let g = Grid::paper();
        // One obstacle's mass split over cells (10, 20) and (12, 20), heading bin 0.
        let window = Window {
            x0: 10,
            y0: 20,
            nx: 3,
            ny: 1,
        };
        let mut mass = vec![0.0; 3 * g.heading_bins];
        mass[0] = 0.5;
        mass[2] = 0.5;
        let belief = Belief::from_mass(window, g.heading_bins, mass, 0.0).unwrap();
        let obstacle = ObstacleView {
            id: 4,
            belief: &belief,
            confirmed: true,
        };
        let mut out = MarkerArray::default();
        fill_obstacle_markers(&g, [obstacle].into_iter(), Time::ZERO, "map", &mut out);
        assert_eq!(out.markers.len(), 5);
        assert_eq!(out.markers[0].action, Marker::DELETEALL);
        let (mean, ellipse, arrow, label) = (
            &out.markers[1],
            &out.markers[2],
            &out.markers[3],
            &out.markers[4],
        );
        assert!(out.markers[1..]
            .iter()
            .all(|m| m.id == 4 && m.action == Marker::ADD));
        // Mean between the two cell centres x = -30 + 10.5 and -30 + 12.5.
        assert!((mean.pose.position.x - -18.5).abs() < 1e-12);
        assert!((mean.pose.position.y - 0.5).abs() < 1e-12);
        // sigma_x = 1 m: the x diameter is 2 * 2 sigma = 4 m; no spread in y.
        assert!((ellipse.scale.x - 4.0).abs() < 1e-12);
        assert!(ellipse.scale.y < 1e-2);
        assert_eq!(arrow.type_, Marker::ARROW);
        // Heading bin 0 only: resultant length 1, arrow 3 cells long along +x.
        assert!((arrow.scale.x - 3.0).abs() < 1e-12);
        assert_eq!(label.text, "obstacle 4");
        // Refilling with no tracks leaves only the DELETEALL.
        fill_obstacle_markers(&g, std::iter::empty(), Time::ZERO, "map", &mut out);
        assert_eq!(out.markers.len(), 1);
    }
}

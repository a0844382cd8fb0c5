//! The detected obstacles as RViz markers: mean, 2-sigma ellipse, heading, label.

use std::fmt::Write as _;

use super::set_header;
use crate::belief::Belief;
use crate::estimator::Track;
use crate::grid::Grid;
use crate::ros::msg::{ColorRGBA, Marker, MarkerArray, Point, Pose, Quaternion, Time, Vector3};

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
    let (clear, shapes) = out.markers.split_at_mut(1);
    fill_delete_all(&mut clear[0], stamp, frame_id);
    for (track, group) in obstacles.zip(shapes.chunks_exact_mut(4)) {
        fill_track_markers(grid, &track, stamp, frame_id, group);
    }
}

/// The DELETEALL that opens the array: no namespace, id 0.
fn fill_delete_all(clear: &mut Marker, stamp: Time, frame_id: &str) {
    set_header(&mut clear.header, stamp, frame_id);
    clear.action = Marker::DELETEALL;
    clear.ns.clear();
    clear.id = 0;
}

/// The four markers of one obstacle (mean, ellipse, arrow, label), from its belief's position
/// moments and circular-mean heading.
fn fill_track_markers(
    grid: &Grid,
    track: &ObstacleView<'_>,
    stamp: Time,
    frame_id: &str,
    group: &mut [Marker],
) {
    let cell = grid.resolution;
    let ((mx, my), cov) = track.belief.position_moments(grid);
    let (heading, resultant) = track.belief.mean_heading(grid);
    let (major, minor, angle) = two_sigma_ellipse(cov);
    let alpha = if track.confirmed { 1.0 } else { 0.5 };
    let at = |z: f64, yaw: f64| Pose {
        position: Point { x: mx, y: my, z },
        orientation: Quaternion::from_yaw(yaw),
    };
    for (m, ns) in group.iter_mut().zip(MARKER_NAMESPACES) {
        fill_common(m, ns, track.id, alpha, stamp, frame_id);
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

    fill_label(label, track, at(1.5 * cell, 0.0), cell);
}

/// What the four markers of an obstacle share: header, namespace (rewritten only when it
/// differs, so a reused array keeps its strings), the obstacle id, ADD, the colour, no text.
fn fill_common(m: &mut Marker, ns: &str, id: usize, alpha: f32, stamp: Time, frame_id: &str) {
    set_header(&mut m.header, stamp, frame_id);
    if m.ns != ns {
        m.ns.clear();
        m.ns.push_str(ns);
    }
    m.id = id as i32;
    m.action = Marker::ADD;
    m.color = obstacle_color(id, alpha);
    m.text.clear();
}

/// The text `obstacle <id>`, ` (tentative)` until confirmed, one cell high at `pose`.
fn fill_label(label: &mut Marker, track: &ObstacleView<'_>, pose: Pose, cell: f64) {
    label.type_ = Marker::TEXT_VIEW_FACING;
    label.pose = pose;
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

#[cfg(test)]
mod tests {
    use std::f64::consts::PI;

    use super::*;
    use crate::grid::Window;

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

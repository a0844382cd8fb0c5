//! The buffer against poses worked by hand.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, FRAC_PI_6, PI};

use nalgebra::{UnitQuaternion, Vector3};

use super::*;
use crate::grid::angle_diff;
use crate::ros::clock::NANOS_PER_SEC;
use crate::ros::msg::{Header, Quaternion, Time, Transform as TransformMsg, Vector3 as Vector3Msg};

const S: Nanos = NANOS_PER_SEC;
const EPS: f64 = 1e-12;

/// 10 s of history, the newest sample held 0.1 s.
fn buffer() -> TfBuffer {
    TfBuffer::new(10 * S, S / 10, 1000)
}

fn planar(x: f64, y: f64, yaw: f64) -> Transform {
    Transform::new(
        Vector3::new(x, y, 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
    )
}

fn stamped(
    parent: &str,
    child: &str,
    stamp: Nanos,
    t: Vector3Msg,
    q: Quaternion,
) -> TransformStamped {
    TransformStamped {
        header: Header {
            stamp: Time::from_nanos(stamp),
            frame_id: parent.into(),
        },
        child_frame_id: child.into(),
        transform: TransformMsg {
            translation: t,
            rotation: q,
        },
    }
}

fn assert_point(got: Vector3<f64>, want: [f64; 3]) {
    for i in 0..3 {
        assert!((got[i] - want[i]).abs() < 1e-9, "{got:?} != {want:?}");
    }
}

fn assert_pose2(t: &Transform, x: f64, y: f64, yaw: f64) {
    let p = t.to_pose2();
    assert!(
        (p.x - x).abs() < 1e-9 && (p.y - y).abs() < 1e-9 && angle_diff(p.yaw, yaw).abs() < 1e-9,
        "{p:?} != ({x}, {y}, {yaw})"
    );
}

/// map -> odom -> base_link, both edges moving. At 10.5 s: odom is at (1, 0.5) in map, turned
/// 90 degrees (its samples at 10 s and 12 s are (1, 0) and (1, 2), both turned 90 degrees);
/// base_link is at (2, 1) in odom, turned 45 degrees (halfway from (2, 0) at 0 degrees to (2, 2)
/// at 90). So base_link in map: R90 (2, 1) + (1, 0.5) = (-1, 2) + (1, 0.5) = (0, 2.5), turned
/// 90 + 45 = 135 degrees.
#[test]
fn chain_of_three_frames_is_interpolated_at_the_stamp() {
    let mut tf = buffer();
    let d = Kind::Dynamic;
    tf.insert("map", "odom", 10 * S, planar(1.0, 0.0, FRAC_PI_2), d)
        .unwrap();
    tf.insert("map", "odom", 12 * S, planar(1.0, 2.0, FRAC_PI_2), d)
        .unwrap();
    tf.insert("odom", "base_link", 10 * S, planar(2.0, 0.0, 0.0), d)
        .unwrap();
    tf.insert("odom", "base_link", 11 * S, planar(2.0, 2.0, FRAC_PI_2), d)
        .unwrap();

    let stamp = 10 * S + S / 2;
    let map_from_base = tf.lookup("map", "base_link", stamp).unwrap();
    assert_pose2(&map_from_base, 0.0, 2.5, 3.0 * FRAC_PI_4);
    // The other way round: a point 1 m ahead of base_link, given in map, is (1, 0, 0) in it.
    let ahead = Vector3::new(-FRAC_PI_4.cos(), 2.5 + FRAC_PI_4.sin(), 0.0);
    let base_from_map = tf.lookup("base_link", "map", stamp).unwrap();
    assert_point(base_from_map.transform_point(ahead), [1.0, 0.0, 0.0]);
    // At a sample's own stamp, the sample exactly.
    assert_eq!(
        tf.lookup("odom", "base_link", 11 * S).unwrap(),
        planar(2.0, 2.0, FRAC_PI_2)
    );
}

/// A camera 0.2 m ahead, 0.1 m left and 0.5 m up on base_link, turned 90 degrees left and
/// pitched 30 degrees down. Its quaternion, qz(90) qy(30), is written out by hand: with
/// (s45, c45, s15, c15) the half-angle sines and cosines, (x, y, z, w) = (-s45 s15, c45 s15,
/// s45 c15, c45 c15). A point 2 m along the camera's x axis: pitched, (2 cos 30, 0, -2 sin 30) =
/// (1.732, 0, -1); turned left, (0, 1.732, -1); offset, (0.2, 1.832, -0.5) in base_link. With
/// base_link at (3, 4) in map turned 180 degrees: (3 - 0.2, 4 - 1.832, -0.5) = (2.8, 2.168, -0.5),
/// and the detection's heading (the camera's x axis, level part along base_link's +y) is 270
/// degrees in map.
#[test]
fn static_camera_under_base_link_transforms_a_point() {
    let mut tf = buffer();
    let (s45, c45) = FRAC_PI_4.sin_cos();
    let (s15, c15) = (PI / 12.0).sin_cos();
    let q = Quaternion {
        x: -s45 * s15,
        y: c45 * s15,
        z: s45 * c15,
        w: c45 * c15,
    };
    let offset = Vector3Msg {
        x: 0.2,
        y: 0.1,
        z: 0.5,
    };
    tf.insert_msg(&stamped("base_link", "camera", 0, offset, q), Kind::Static)
        .unwrap();
    tf.insert(
        "map",
        "base_link",
        5 * S,
        planar(3.0, 4.0, PI),
        Kind::Dynamic,
    )
    .unwrap();

    let cos30 = FRAC_PI_6.cos();
    let base_from_camera = tf.lookup("base_link", "camera", 5 * S).unwrap();
    assert_point(
        base_from_camera.transform_point(Vector3::new(2.0, 0.0, 0.0)),
        [0.2, 0.1 + 2.0 * cos30, -0.5],
    );
    let map_from_camera = tf.lookup("map", "camera", 5 * S).unwrap();
    assert_point(
        map_from_camera.transform_point(Vector3::new(2.0, 0.0, 0.0)),
        [2.8, 4.0 - 0.1 - 2.0 * cos30, -0.5],
    );
    let detection = Transform::new(Vector3::new(2.0, 0.0, 0.0), UnitQuaternion::identity());
    assert_pose2(
        &(map_from_camera * detection),
        2.8,
        3.9 - 2.0 * cos30,
        1.5 * PI,
    );
}

#[test]
fn static_transforms_are_valid_at_any_stamp_and_survive_clear() {
    let mut tf = buffer();
    tf.insert(
        "base_link",
        "lidar",
        7 * S,
        planar(0.5, 0.0, PI),
        Kind::Static,
    )
    .unwrap();
    for stamp in [i64::MIN / 2, -S, 0, 7 * S, i64::MAX / 2] {
        assert_pose2(
            &tf.lookup("base_link", "lidar", stamp).unwrap(),
            0.5,
            0.0,
            PI,
        );
    }
    // A newer static transform replaces it, whatever its stamp.
    tf.insert("base_link", "lidar", 0, planar(0.6, 0.0, PI), Kind::Static)
        .unwrap();
    tf.clear();
    assert_pose2(
        &tf.lookup("lidar", "base_link", 3 * S).unwrap(),
        0.6,
        0.0,
        PI,
    );
}

/// Samples every second from 0 to 10 s with a 2 s buffer: 8, 9, 10 s are kept (8 s is exactly
/// 2 s old), 7.5 s is refused, and so is a new sample at 7 s.
#[test]
fn buffer_expires_samples_older_than_its_duration() {
    let mut tf = TfBuffer::new(2 * S, 0, 1000);
    for k in 0..=10 {
        tf.insert(
            "odom",
            "base_link",
            k * S,
            planar(k as f64, 0.0, 0.0),
            Kind::Dynamic,
        )
        .unwrap();
    }
    assert_pose2(
        &tf.lookup("odom", "base_link", 8 * S + S / 2).unwrap(),
        8.5,
        0.0,
        0.0,
    );
    let e = tf.lookup("odom", "base_link", 7 * S + S / 2).unwrap_err();
    assert_eq!(
        e.to_string(),
        "Stamp 7.500000000 s is 0.500 s older than the oldest transform from \"base_link\" to \
         \"odom\" kept (8.000000000 s)"
    );
    let e = tf
        .insert(
            "odom",
            "base_link",
            7 * S,
            planar(0.0, 0.0, 0.0),
            Kind::Dynamic,
        )
        .unwrap_err();
    assert!(matches!(e, InsertError::OlderThanBuffer { newest, .. } if newest == 10 * S));
    // Within the window, a late sample goes in stamp order.
    tf.insert(
        "odom",
        "base_link",
        9 * S + S / 2,
        planar(0.0, 5.0, 0.0),
        Kind::Dynamic,
    )
    .unwrap();
    assert_pose2(
        &tf.lookup("odom", "base_link", 9 * S + S / 4).unwrap(),
        4.5,
        2.5,
        0.0,
    );
}

#[test]
fn capacity_bounds_each_edge() {
    let mut tf = TfBuffer::new(100 * S, 0, 3);
    for k in 0..10 {
        tf.insert(
            "odom",
            "base_link",
            k * S,
            planar(k as f64, 0.0, 0.0),
            Kind::Dynamic,
        )
        .unwrap();
    }
    assert!(tf.lookup("odom", "base_link", 7 * S).is_ok());
    assert!(matches!(
        tf.lookup("odom", "base_link", 7 * S - 1),
        Err(LookupError::OlderThanBuffer { oldest, .. }) if oldest == 7 * S
    ));
}

/// a -> b -> c, then c as the parent of a: refused, and the tree is as before.
#[test]
fn an_edge_closing_a_loop_is_refused() {
    let mut tf = buffer();
    tf.insert("a", "b", 0, planar(1.0, 0.0, 0.0), Kind::Static)
        .unwrap();
    tf.insert("b", "c", 0, planar(1.0, 0.0, 0.0), Kind::Static)
        .unwrap();
    assert_eq!(
        tf.insert("c", "a", 0, planar(1.0, 0.0, 0.0), Kind::Static),
        Err(InsertError::Loop {
            parent: "c".into(),
            child: "a".into()
        })
    );
    assert_pose2(&tf.lookup("a", "c", 0).unwrap(), 2.0, 0.0, 0.0);
}

#[test]
fn frames_not_linked_are_refused_by_name() {
    let mut tf = buffer();
    tf.insert("map", "odom", 0, planar(0.0, 0.0, 0.0), Kind::Static)
        .unwrap();
    tf.insert(
        "base_link",
        "camera",
        0,
        planar(0.0, 0.0, 0.0),
        Kind::Static,
    )
    .unwrap();
    let e = tf.lookup("map", "camera", 0).unwrap_err();
    assert_eq!(
        e,
        LookupError::NotConnected {
            target_frame: "map".into(),
            source_frame: "camera".into(),
            target_root: "map".into(),
            source_root: "base_link".into(),
        }
    );
    assert_eq!(
        e.to_string(),
        "Frames \"map\" and \"camera\" are not connected in the TF tree (\"map\" is under \
         \"map\", \"camera\" under \"base_link\")"
    );
    assert_eq!(
        tf.lookup("map", "lidar", 0),
        Err(LookupError::UnknownFrame {
            frame: "lidar".into()
        })
    );
    // A frame to itself needs no transform.
    assert_eq!(tf.lookup("lidar", "lidar", 0), Ok(Transform::identity()));
}

#[test]
fn a_second_parent_is_refused_and_nothing_changes() {
    let mut tf = buffer();
    tf.insert("odom", "base_link", S, planar(1.0, 0.0, 0.0), Kind::Dynamic)
        .unwrap();
    let e = tf
        .insert("gps", "base_link", S, planar(5.0, 0.0, 0.0), Kind::Dynamic)
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "Frame \"base_link\" already has the parent \"odom\"; a transform to \"gps\" would give \
         it a second"
    );
    assert!(matches!(
        tf.lookup("gps", "odom", S),
        Err(LookupError::UnknownFrame { .. })
    ));
    assert_pose2(&tf.lookup("odom", "base_link", S).unwrap(), 1.0, 0.0, 0.0);
}

/// The base turns 90 degrees in one second: at half a second it has turned 45.
#[test]
fn slerp_at_the_midpoint_of_a_quarter_turn_gives_45_degrees() {
    let mut tf = buffer();
    tf.insert("odom", "base_link", 0, planar(0.0, 0.0, 0.0), Kind::Dynamic)
        .unwrap();
    tf.insert(
        "odom",
        "base_link",
        S,
        planar(0.0, 0.0, FRAC_PI_2),
        Kind::Dynamic,
    )
    .unwrap();
    let t = tf.lookup("odom", "base_link", S / 2).unwrap();
    assert!((t.rotation.angle() - FRAC_PI_4).abs() < EPS);
    assert!((t.yaw() - FRAC_PI_4).abs() < EPS);
}

/// The newest sample is held for the 0.1 s tolerance, no further: the refusal says by how much.
#[test]
fn extrapolation_beyond_the_tolerance_is_refused_with_the_amount() {
    let mut tf = buffer();
    tf.insert("odom", "base_link", 0, planar(0.0, 0.0, 0.0), Kind::Dynamic)
        .unwrap();
    tf.insert("odom", "base_link", S, planar(1.0, 0.0, 0.0), Kind::Dynamic)
        .unwrap();
    assert_pose2(&tf.lookup("map", "map", 0).unwrap(), 0.0, 0.0, 0.0);
    assert_pose2(
        &tf.lookup("odom", "base_link", S + S / 10).unwrap(),
        1.0,
        0.0,
        0.0,
    );
    let e = tf.lookup("odom", "base_link", S + S / 10 + 1).unwrap_err();
    assert_eq!(e.ahead(), Some(S / 10 + 1));
    assert!(matches!(
        e,
        LookupError::Extrapolation { newest, tolerance, .. } if newest == S && tolerance == S / 10
    ));
}

/// Only the edges between the two frames need a sample: camera to lidar, both static under
/// base_link, is found at a stamp where map -> base_link has none.
#[test]
fn only_the_path_below_the_common_ancestor_is_needed() {
    let mut tf = buffer();
    tf.insert(
        "map",
        "base_link",
        100 * S,
        planar(9.0, 9.0, 1.0),
        Kind::Dynamic,
    )
    .unwrap();
    tf.insert(
        "base_link",
        "camera",
        0,
        planar(1.0, 0.0, 0.0),
        Kind::Static,
    )
    .unwrap();
    tf.insert(
        "base_link",
        "lidar",
        0,
        planar(0.0, 1.0, FRAC_PI_2),
        Kind::Static,
    )
    .unwrap();
    // The camera origin seen from the lidar: (1, 0) in base_link is (1, -1) from the lidar's
    // origin, in the lidar's axes (turned 90 degrees) (-1, -1).
    assert_pose2(
        &tf.lookup("lidar", "camera", 0).unwrap(),
        -1.0,
        -1.0,
        -FRAC_PI_2,
    );
    assert!(matches!(
        tf.lookup("map", "camera", 0),
        Err(LookupError::OlderThanBuffer { .. })
    ));
}

/// In one TFMessage a zero quaternion and a NaN translation are refused, each alone; the good
/// transforms around them are taken, and the refused ones leave no frame behind.
#[test]
fn non_rigid_transforms_are_refused_alone_at_insertion() {
    let mut tf = buffer();
    let zero = Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 0.0,
    };
    let here = Vector3Msg {
        x: 1.0,
        y: 0.0,
        z: 0.0,
    };
    let nan = Vector3Msg {
        x: f64::NAN,
        ..here
    };
    let msg = TFMessage {
        transforms: vec![
            stamped("map", "odom", S, here, Quaternion::IDENTITY),
            stamped("odom", "camera", S, here, zero),
            stamped("odom", "lidar", S, nan, Quaternion::IDENTITY),
            stamped("odom", "base_link", S, here, Quaternion::IDENTITY),
        ],
    };
    let refused = tf.insert_message(&msg, Kind::Dynamic);
    assert_eq!(refused.len(), 2);
    assert_eq!(
        refused[0].to_string(),
        "Transform from \"camera\" to \"odom\" at 1.000000000 s is not rigid: Rotation \
         quaternion has norm 0.000000, not 1 within 0.01"
    );
    assert_eq!(
        refused[1].to_string(),
        "Transform from \"lidar\" to \"odom\" at 1.000000000 s is not rigid: Translation is not \
         finite"
    );
    assert_pose2(&tf.lookup("map", "base_link", S).unwrap(), 2.0, 0.0, 0.0);
    for frame in ["camera", "lidar"] {
        assert!(matches!(
            tf.lookup("map", frame, S),
            Err(LookupError::UnknownFrame { .. })
        ));
    }
    // A bad sample for an existing edge leaves its samples as they were.
    let bad = stamped("map", "odom", 2 * S, here, zero);
    assert!(tf.insert_msg(&bad, Kind::Dynamic).is_err());
    assert!(matches!(
        tf.lookup("map", "odom", 2 * S),
        Err(LookupError::Extrapolation { newest, .. }) if newest == S
    ));
}

#[test]
fn frame_ids_and_kinds_are_checked() {
    let mut tf = buffer();
    let t = planar(0.0, 0.0, 0.0);
    assert!(matches!(
        tf.insert("", "a", 0, t, Kind::Static),
        Err(InsertError::EmptyFrameId { .. })
    ));
    assert!(matches!(
        tf.insert("a", "a", 0, t, Kind::Static),
        Err(InsertError::SelfTransform { .. })
    ));
    tf.insert("base_link", "camera", 0, t, Kind::Static)
        .unwrap();
    assert_eq!(
        tf.insert("base_link", "camera", S, t, Kind::Dynamic),
        Err(InsertError::KindChanged {
            parent: "base_link".into(),
            child: "camera".into(),
            edge: Kind::Static,
            came: Kind::Dynamic,
        })
    );
}

/// After ROS time jumped back, the dynamic edges are gone (their frames may get new parents),
/// the static ones stay.
#[test]
fn clear_forgets_dynamic_edges() {
    let mut tf = buffer();
    tf.insert(
        "odom",
        "base_link",
        50 * S,
        planar(1.0, 0.0, 0.0),
        Kind::Dynamic,
    )
    .unwrap();
    tf.insert(
        "base_link",
        "camera",
        0,
        planar(0.0, 0.0, 0.0),
        Kind::Static,
    )
    .unwrap();
    tf.clear();
    assert!(matches!(
        tf.lookup("odom", "base_link", 50 * S),
        Err(LookupError::NotConnected { .. })
    ));
    tf.insert("map", "base_link", S, planar(2.0, 0.0, 0.0), Kind::Dynamic)
        .unwrap();
    assert_pose2(&tf.lookup("map", "camera", S).unwrap(), 2.0, 0.0, 0.0);
}

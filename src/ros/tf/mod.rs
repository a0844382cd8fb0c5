//! TF: the transforms between coordinate frames that `/tf` and `/tf_static` carry
//! (`tf2_msgs/TFMessage`), kept as tf2 keeps them and looked up at a stamp.
//!
//! Words as in tf2. A `geometry_msgs/TransformStamped` with `header.frame_id` P and
//! `child_frame_id` C is the transform *from* C *to* P: it maps coordinates in C to coordinates
//! in P, and is C's pose in P; P is C's parent. The frames form a tree (`map` -> `odom` ->
//! `base_link` -> `camera`, each arrow from parent to child): each frame has at most one parent,
//! and a second parent, or an edge that would close a loop, is refused. [`TfBuffer::lookup`]
//! `(target, source, stamp)` is tf2's `lookupTransform(target, source, stamp)`: the
//! [`Transform`] from `source` to `target` at `stamp`, composed along the path through the
//! tree, each dynamic edge interpolated at the stamp.
//!
//! Units: stamps are ROS time in integer nanoseconds ([`Nanos`](crate::ros::clock::Nanos)),
//! lengths metres, angles radians. Everything stays 3-D until [`Transform::to_pose2`] projects a
//! composed transform onto the map plane (x, y, yaw); see there for a tilted sensor.
//!
//! Nothing here touches DDS: the node feeds the transforms in ([`TfBuffer::insert_msg`]) and
//! asks for transforms; every function is plain computation, tested beside it.

mod buffer;
mod error;
mod transform;

pub use buffer::{Kind, TfBuffer};
pub use error::{InsertError, LookupError};
pub use transform::{NotRigid, Transform};

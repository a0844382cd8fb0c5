//! The ROS 2 node: the only code that touches `ros2_client` and `tokio`.

#[cfg(feature = "replay")]
pub mod bag;
pub mod clock;
pub mod convert;
pub mod msg;
pub mod node;
pub mod odometry;
pub mod params;
pub mod planner;
pub mod pose_history;
#[cfg(feature = "replay")]
pub mod replay;
pub mod tf;

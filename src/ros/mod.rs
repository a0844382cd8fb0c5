//! The ROS 2 node: the only code that touches `ros2_client` and `tokio`.

pub mod msg;
pub mod clock;
pub mod convert;
pub mod pose_history;

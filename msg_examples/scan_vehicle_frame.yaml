# geometry_msgs/msg/PoseArray on `detections`, in the vehicle frame (base_frame, default
# base_link): an obstacle 4 m ahead and 1 m to the left of the vehicle, heading -0.3 rad relative
# to it. The node transforms it into the map frame by the vehicle pose at the scan's stamp, so a
# pose must have been received first (publish pose.yaml).
header:
  stamp: now
  frame_id: base_link
poses:
  - position: {x: 4.0, y: 1.0, z: 0.0}
    orientation: {x: 0.0, y: 0.0, z: -0.14943813247359922, w: 0.9887710779360422}

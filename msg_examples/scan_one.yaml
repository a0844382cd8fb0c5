# geometry_msgs/msg/PoseArray on `detections`: one scan, one obstacle seen at (5, 3) m heading
# 0.5 rad, in the map frame. From the vehicle of pose.yaml it is 7.3 m away, 1.3 degrees off its
# heading: inside the default cone (10 m, 60 degrees).
header:
  stamp: now
  frame_id: map
poses:
  - position: {x: 5.0, y: 3.0, z: 0.0}
    orientation: {x: 0.0, y: 0.0, z: 0.24740395925452294, w: 0.9689124217106447}

# geometry_msgs/msg/PoseStamped on `pose`: the vehicle at (-2, 1) m, heading 0.3 rad, map frame.
# orientation = (0, 0, sin(0.15), cos(0.15)), the rotation by 0.3 rad about +z.
header:
  stamp: now
  frame_id: map
pose:
  position: {x: -2.0, y: 1.0, z: 0.0}
  orientation: {x: 0.0, y: 0.0, z: 0.14943813247359922, w: 0.9887710779360422}

# geometry_msgs/msg/PoseArray on `detections`: a scan that saw nothing. Not "no scan": the cone
# was looked at and found empty, so the obstacles' mass inside it drops (negative information).
header:
  stamp: now
  frame_id: map
poses: []

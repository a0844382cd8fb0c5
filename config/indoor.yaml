# probmap: an indoor robot among people, a 40 x 40 m hall at 0.1 m cells (400 x 400).
# Walking people: about 1 m/s, changing their goal every couple of seconds; a depth camera or a
# 2-D lidar with a person detector: short range, wide aperture, centimetre position noise.
# Maps are 160 000 cells (beliefs_raw 4 x 160 000 floats = 2.6 MB): subscribe with
# config/fastdds_large_messages.xml, see its comment. Use:
#   ros2 run probmap probmap_node --ros-args --params-file config/indoor.yaml
# Parameters left out keep their defaults (docs/INTERFACE.md).
probmap:
  ros__parameters:
    frame_id: map
    base_frame: base_link

    dt: 0.2                    # s: 0.2 m per step at walking speed (two cells)
    max_scan_age: 0.5          # s, cameras deliver within a few frames
    pose_timeout: 0.5          # s, how much newer than the newest pose a scan may be (0 = held forever)
    pose_source: pose          # vehicle pose from: pose (PoseStamped), odometry (nav_msgs/Odometry on odom) or tf
    tf_buffer_duration: 10.0   # s, /tf history kept with pose_source tf

    field:
      length: 40.0             # m
      width: 40.0              # m
      origin_x: -20.0          # m, the hall centred on the map origin
      origin_y: -20.0          # m
    resolution: 0.1            # m: 400 x 400 cells
    heading_bins: 24           # 15 degrees each: a person's heading is known only roughly

    obstacle_count: 4          # people in the hall
    obstacle_radius: 0.3       # m, a person's footprint on the map
    motion:
      model: roboflag          # walk towards a goal, pick a new goal at Poisson times
      speed: 1.0               # m/s, walking
      switch_rate: 0.5         # 1/s, a new goal every 2 s on average
      position_noise: 0.05     # m/sqrt(s), people do not walk at exactly 1 m/s
      heading_noise: 0.1       # rad/sqrt(s), nor in straight lines

    sensor:
      range: 5.0               # m, depth camera / person detector range
      angle: 1.5707963267948966  # rad, 90 degree aperture
      sigma_xy: 0.1            # m
      sigma_theta: 0.3         # rad, a person's heading is hard to measure
      detection_probability: 0.95

    association:
      space: xyt
      confirm_new_after: 2     # a second sighting confirms a new person (false alarms indoors)
    negative_information: true

    input_qos: best_effort
    publish:
      raw: true
      belief_grids: true

    # The coarse level (an addition beyond docs/INTERFACE.md), here at its defaults: a person unseen
    # long enough to spread 2 m (standard deviation) is held on 1 m cells (10 x 10 of these) with
    # all 24 heading bins (fewer than 36, so none are pooled); the published maps stay at 0.1 m.
    # cell: 0.0 keeps every belief at 0.1 m (exact, and slower once people are lost).
    coarse:
      cell: 1.0                # m
      heading_bins: 36
      spread: 2.0              # coarse cells

# probmap: the paper's RoboFlag simulation (Jun & D'Andrea, section 5.1).
# Every value here is the node's default (docs/INTERFACE.md, and for coarse.* an addition beyond it);
# the file lists every parameter so that it can be copied and edited. Use:
#   ros2 run probmap probmap_node --ros-args --params-file config/roboflag.yaml
# `/**` applies to the node whatever its name or namespace (-r __node:=..., -r __ns:=...).
/**:
  ros__parameters:
    # Frames.
    frame_id: map              # map frame: of the outputs, map-frame scans and the pose
    base_frame: base_link      # vehicle frame: such scans are transformed by the pose

    # Time.
    dt: 0.5                    # s, prediction step; the maps are published after each
    max_scan_age: 1.0          # s, a scan this much older than the beliefs is still applied
    pose_timeout: 0.5          # s, how much newer than the newest pose a scan may be (0 = held forever)
    pose_source: pose          # vehicle pose from: pose (PoseStamped), odometry (nav_msgs/Odometry on odom) or tf
    tf_buffer_duration: 10.0   # s, /tf history kept with pose_source tf
    vehicles: []               # names of several vehicles on one map ([] = one, on pose and detections);
                               # each vehicle's own sensor as a dotted key: vehicles.a.sensor.range: 5.0
    scan_reorder_window: 0.1   # s, with vehicles: how long a scan waits for an older one of another vehicle
    use_sim_time: false        # true: take time from /clock (rosgraph_msgs/Clock)

    # The field R (60 x 40 m, centred on the map origin) and its cells.
    field:
      length: 60.0             # m, extent along x
      width: 40.0              # m, extent along y
      origin_x: -30.0          # m, x of the lower-left corner
      origin_y: -20.0          # m, y of the lower-left corner
    resolution: 1.0            # m, cell side (length and width are whole multiples of it)
    heading_bins: 36           # bins over [0, 2*pi): 10 degrees each

    # The obstacles.
    obstacle_count: 8          # l, the number of obstacles in the field
    obstacle_radius: 0.0       # m, footprint radius for the map (0 = centres only)
    motion:
      model: roboflag          # roboflag | constant_velocity
      speed: 5.0               # m/s, v_m
      switch_rate: 1.6         # 1/s, lambda: retargeting rate of the Poisson process
      position_noise: 0.0      # m/sqrt(s), extra position diffusion (std after 1 s)
      heading_noise: 0.0       # rad/sqrt(s), extra heading diffusion (std after 1 s)
      shift: parabolic         # parabolic (PPM) | linear_limited | bilinear (the baseline)

    # The sensor cone and its noise (the paper leaves them open; these are our choice).
    sensor:
      range: 10.0              # m, cone radius R_s
      angle: 1.0471975511965979  # rad, full aperture Omega_r (pi/3 = 60 degrees)
      sigma_xy: 0.5            # m, std of a detection's position
      sigma_theta: 0.2         # rad, std of a detection's heading (wrapped normal)
      detection_probability: 0.9  # P_d inside the cone

    # Data association (Algorithm 1).
    association:
      space: xyt               # xyt: threshold 1/(2*pi*|R|); xy: 1/|R|
      method: joint            # joint (eq. 7 + Algorithm 1, the paper) | nearest (the baseline)
      confirm_new_after: 1     # detections before a new obstacle is confirmed (1 = the paper)
    negative_information: true # a scan that misses an obstacle lowers its mass in the cone

    # Inputs and outputs.
    input_qos: best_effort     # best_effort | reliable, for pose and detections (keep-last 10)
    publish:
      raw: true                # probability_map_raw and beliefs_raw (Float32MultiArray)
      belief_grids: true       # beliefs/obstacle_<i> (one OccupancyGrid per obstacle)
    prediction:
      horizons: []             # s, each in (0, 30], at most 10: predicted/map_<ms>ms at T + h

    # The coarse level spread beliefs are held at (an addition beyond docs/INTERFACE.md). On this
    # field of 1 m cells it does nothing: a coarse cell must be at least two field cells.
    coarse:
      cell: 1.0                # m, coarse cell side (0 = no coarse level)
      heading_bins: 36         # fewest heading bins of the coarse level
      spread: 2.0              # coarse cells: std (narrower axis) from which a belief is coarse

"""probmap's Python harness: a RoboFlag simulator node, a rosbags recorder, bag reading,
pictures, a scorecard and the demo behind `./run.sh demo`.

Modules:
- `roboflag`: the world (obstacles, vehicle mission, cone sensor) in numpy, no ROS;
- `sim_node`: that world on ROS topics, with /clock and sim time faster than real time;
- `recorder`: raw rclpy subscriptions written into a rosbag2 bag (MCAP or sqlite3) by rosbags;
- `bag`: a recorded bag read back with rosbags' AnyReader into numpy arrays (`load_run`);
- `pictures`: the paper's Figure 1 and Figure 3 situations and a Map_T strip, as PNG;
- `scorecard`: association, CLEAR-MOT, GOSPA, P(error) calibration and Brier scores;
- `demo`: node + simulator + recorder on the RoboFlag mission, writing out/;
- `testing`: fixtures and helpers for the pytest files (synthetic bags, process handling).
"""

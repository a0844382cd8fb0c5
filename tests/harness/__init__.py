"""probmap's Python harness: a RoboFlag simulator node, a rosbags recorder, bag reading,
pictures, a scorecard and the demo behind `./run.sh demo`.

Modules:
- `roboflag`: the world (obstacles, N vehicles' routes, cone sensors, seeded streams) in numpy,
  no ROS;
- `mission`: a vehicle's mission home -> target -> home and its collisions, no ROS;
- `pursuit`: pure pursuit of a planned path (nav_msgs/Path), no ROS;
- `sim_node`: that world on ROS topics (`[<name>/]pose`, `detections`, `detections_truth`,
  `goal`, `ground_truth`, `mission`, `/clock`; `plan` followed with --follow-plan), sim time
  faster than real time;
- `recorder`: raw rclpy subscriptions written into a rosbag2 bag (MCAP or sqlite3) by rosbags;
- `bag`: a recorded bag read back with rosbags' AnyReader into numpy arrays (`load_run`);
- `pictures`: the paper's Figure 1 and Figure 3 situations and a Map_T strip, as PNG;
- `play`: a recorded bag played back on its topics with /clock (`ros2 bag play --clock`);
- `metrics`: map scores (Brier, log score, reliability), P(error) calibration, CLEAR-MOT, GOSPA;
- `decay_map`: the costmap-style exponential-decay map, the baseline, offline and as a node
  (`decay_node`);
- `scorecard`: association vs truth, CLEAR-MOT, GOSPA, P(error) calibration, Brier scores, and
  probmap's map scored next to the baselines';
- `sweep`: the decay map's tau and hit swept over recorded runs;
- `sim_bag`: a seeded mission's simulator inputs written straight into a bag, no DDS;
- `param_sweep`: seeded missions x a grid of probmap's parameters through `probmap_replay` on
  every core, a CSV row of the scorecard per run and a plot (`./run.sh sweep`);
- `evaluate`: seeded missions through the live node (`--run`) or offline through
  `probmap_replay` (`--offline`), scored next to the baselines, mean and 95 % interval;
- `outcomes`: closed-loop mission outcomes (collisions, closest approach, mission time) and
  their mean, interval and paired differences over seeded missions, no ROS;
- `closed_loop`: seeded missions flown blind, by probmap_planner on the present map, on the
  predicted maps and on the decay costmap, compared on the same seeds;
- `demo`: node + simulator + recorder on the RoboFlag mission, writing out/ (with `--planner`,
  probmap_planner too, the vehicle flying its plan);
- `standin_node`: a toy Python node on the same topics, to test the harness without the binary;
- `rosutil`: QoS profiles, stamps, a background executor;
- `testing`: helpers for the pytest files (synthetic bags, scripted scans, recorded missions).

Each command has --help; run them inside `./run.sh netns` (loopback-only, PYTHONPATH=tests):

    python -m harness.demo --out out/ [--duration 120] [--seed 0] [--false-alarms 0.2]
    python -m harness.demo --out out/ --planner [--horizons 0.5 1 1.5 2 3]
    python -m harness.sim_node --duration 60 --rate 10 [--frame base_link] [--vehicles 2] [--follow-plan]
    python -m harness.recorder BAG_DIR [--storage sqlite3] [--use-sim-time]
    python -m harness.pictures BAG_DIR OUT_DIR
    python -m harness.scorecard BAG_DIR [--json FILE] [--decay-tau T] [--decay-hit H] [--png DIR]
    python -m harness.play BAG_DIR [--rate 1] [--clock-hz 100] [--topics ...] [--loop] [--by-stamp]
    python -m harness.decay_map --ros-args -p use_sim_time:=true -p decay.tau:=2.0
    python -m harness.sweep BAG_DIR [BAG_DIR ...] [--tau 0.1 1 10] [--hit 1 0.5]
    python -m harness.evaluate OUT --seeds 1-10 [--run | --offline] [--duration 120]
    python -m harness.param_sweep OUT --seeds 1-10 --param motion.switch_rate=0.8,1.6,3.2 [--jobs 2]
    python -m harness.closed_loop --missions 30 --out OUT [--jobs 2] [--configs blind present ...]
"""

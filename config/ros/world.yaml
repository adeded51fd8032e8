# ROS parameters of the world node (ROS 2 params-file format). The orchestrator
# passes this file with --params-file; command-line -p values win over it.
world:
  ros__parameters:
    action_timeout_s: 10.0   # wall time to wait for an agent's action before it WAITs this step
    lost_after: 3            # missed steps in a row before an agent is marked lost
    startup_timeout_s: 120.0 # wall time for every node to report READY before an episode
    realtime: false          # true (mhmr run --realtime): one step per world.step_duration_s of wall time, wall-clock stamps
    trust_timeout_s: 10.0    # wall time to wait at an episode's end for its last trust (calibration metrics)

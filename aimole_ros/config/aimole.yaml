# Parameters of the AI-MOLE nodes, for `ros2 launch aimole_ros aimole.launch.py` on a robot
# controller and for `aimole experiment` (which overrides the run-specific ones on its command
# line). Angles in rad, torques in N m, times in s. Values of the task's arm
# (scara_task.ArmSpec): change them to the datasheet of the real arm.

learner:
  ros__parameters:
    joint_names: [joint1, joint2]
    mode: ""                       # "" = the library's best-measured mode; "paper" = literal method
    seed: 0
    torque_limits: [60.0, 25.0]    # the learner never asks for more (motor limits)
    link_lengths: [0.225, 0.175]   # needle-tip error by forward kinematics
    trials_per_reference: 15
    feedback: false                # true: learned feedforward plus a time-varying LQR feedback law

trial_manager:
  ros__parameters:
    references: [workspace_sweep, reach_and_inject, fast_small_circles]   # or paths of .csv motion files
    trials_per_reference: 15
    duration: 0.0                  # 0 = each motion's own length (3 s)
    sample_time: 0.01
    timing: lockstep               # lockstep with the simulator; realtime on hardware
    joint_names: [joint1, joint2]
    torque_limits: [60.0, 25.0]
    joint_lower_limits: [-2.2166, -2.3736]   # 5 degrees inside the end stops
    joint_upper_limits: [2.2166, 2.3736]
    joint_speed_limits: [7.9, 12.6]            # a motion file may ask for no more (rad/s)
    joint_acceleration_limits: [50.0, 200.0]   # nor for more (rad/s^2)
    reference_joint_margin: 0.05               # a motion file stays this far inside the range (rad)
    tracking_error_margin: 0.5     # abort when a joint is this much further off than the motion spans
    robot_timeout: 2.0
    stale_state_limit: 3           # realtime: each tick needs a newer joint state within 3 samples
    learner_timeout: 600.0          # a GP update can take minutes on a small PC; a dead learner
                                   # is noticed sooner (its publisher leaves the graph, ~20 s)
    startup_timeout: 60.0          # as long as `aimole experiment` gives its nodes to appear (rig.STARTUP_TIMEOUT_S)
    reset_service: /scara/reset    # a homing service on a real arm
    recorder_node: ""              # node that must record before the first trial (launch/CLI set it)
    watchdog_node: ""              # watchdog that must watch the command publisher before a trial (launch/CLI set it)

recorder:
  ros__parameters:
    split_period: 30.0             # s; the bag also splits after every trial result
    min_free_bytes: 50000000       # stop recording (and the experiment) below 50 MB free
    max_bag_bytes: 0               # 0 = no quota for the bag

watchdog:
  ros__parameters:
    joint_names: [joint1, joint2]
    liveliness_lease: 0.5          # s; the trial manager's command publisher offers 0.2 s
    record_grace: 0.0              # s to wait for a cut trial's own record; 0 = the lease

scara_sim:
  ros__parameters:
    sample_time: 0.01              # must equal the trial manager's
    mode: lockstep                 # the trial manager's timing
    seed: 0

"""Start the AI-MOLE nodes on a robot controller: ``ros2 launch aimole_ros aimole.launch.py``.

Every node reads ``config/aimole.yaml`` (or ``params_file:=...``). Arguments:

* ``use_sim`` (default ``true``): start the simulated SCARA ``scara_sim``. On a real arm set it
  to ``false``; ros2_control must then offer ``/joint_states``, the effort
  ``forward_command_controller`` on ``/effort_controller/commands`` and a homing service at the
  trial manager's ``reset_service``.
* ``experiment_id`` (default: a new random id per launch): given to the learner and the trial
  manager, which uses only input trajectories that carry it;
* ``record`` (default ``true``): record every topic with the ``recorder`` (bag folder: its
  ``bag_dir`` parameter, by default time-stamped in the working directory); the trial manager
  then waits for the recorder before its first trial.

The ``watchdog`` always runs: it commands zero torque if the trial manager dies mid-trial, and
the trial manager streams no trial before the watchdog watches its command publisher
(``watchdog_node``).

The trial manager is a lifecycle node; launched like this (``serve`` false) it configures and
activates itself, learns the motions of its ``references`` parameter and exits. To serve
``LearnMotion`` goals instead, run it with ``-p serve:=true`` and bring it up with ``ros2
lifecycle set /trial_manager configure`` and ``activate`` (what ``aimole serve`` does).

``aimole experiment`` and ``aimole serve`` start the same nodes as plain processes where
``ros2 launch`` is not installed.
"""

import os
import uuid

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    default_params = os.path.join(get_package_share_directory("aimole_ros"), "config", "aimole.yaml")
    params_file = LaunchConfiguration("params_file")
    experiment_id = LaunchConfiguration("experiment_id")
    return LaunchDescription(
        [
            DeclareLaunchArgument("params_file", default_value=default_params,
                                  description="parameter file of all nodes"),
            DeclareLaunchArgument("use_sim", default_value="true",
                                  description="start the simulated SCARA arm"),
            DeclareLaunchArgument("experiment_id", default_value=uuid.uuid4().hex,
                                  description="id shared by the learner and the trial manager"),
            DeclareLaunchArgument("record", default_value="true",
                                  description="record every topic to a bag"),
            Node(package="sim_scara", executable="scara_sim", name="scara_sim", output="screen",
                 parameters=[params_file], condition=IfCondition(LaunchConfiguration("use_sim"))),
            Node(package="aimole_ros", executable="recorder", name="recorder", output="screen",
                 parameters=[params_file], condition=IfCondition(LaunchConfiguration("record"))),
            Node(package="aimole_ros", executable="learner", name="learner", output="screen",
                 parameters=[params_file, {"experiment_id": experiment_id}]),
            Node(package="aimole_ros", executable="watchdog", name="watchdog", output="screen",
                 parameters=[params_file, {"experiment_id": experiment_id}]),
            Node(package="aimole_ros", executable="trial_manager", name="trial_manager",
                 output="screen",
                 parameters=[params_file, {"experiment_id": experiment_id, "recorder_node": "recorder",
                                           "watchdog_node": "watchdog"}],
                 condition=IfCondition(LaunchConfiguration("record"))),
            Node(package="aimole_ros", executable="trial_manager", name="trial_manager",
                 output="screen", parameters=[params_file, {"experiment_id": experiment_id,
                                                            "watchdog_node": "watchdog"}],
                 condition=UnlessCondition(LaunchConfiguration("record"))),
        ]
    )

"""Exports for the user's other tools: ROS 2 (:mod:`~planner.export.ros`: JointTrajectory YAML /
JSON and rosbag2 MCAP through ``rosbags``). The URDF is :mod:`planner.dynamics.urdf`; GIS files
are :mod:`planner.gis`."""

from planner.export.ros import (
    RosTrajectory,
    joint_trajectory_dict,
    read_rosbag_states,
    ros_trajectory,
    write_joint_trajectory,
    write_rosbag,
)

__all__ = [
    "RosTrajectory",
    "joint_trajectory_dict",
    "read_rosbag_states",
    "ros_trajectory",
    "write_joint_trajectory",
    "write_rosbag",
]

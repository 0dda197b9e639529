"""The pose topics of setpoint_node (`pose_source`, also the topic name) and what it reads from
each: the 2-D pose and its covariance where the message has one (None: none, or all zero, ROS's
"unknown"); its stamp is read by inputs.measured_at."""
from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry

from mirrax_control.nodes.conversions import pose2d, pose_covariance

SOURCES: dict[str, type] = {"odom": Odometry, "pose": PoseStamped, "pose_cov": PoseWithCovarianceStamped}


class PoseReading(NamedTuple):
    pose: np.ndarray               # [x, y, yaw]
    covariance: np.ndarray | None  # (3, 3) of [x, y, yaw]


def read_pose(msg: Any) -> PoseReading:
    """From an Odometry, PoseStamped or PoseWithCovarianceStamped; InvalidField names the field."""
    if isinstance(msg, PoseStamped):
        return PoseReading(pose2d(msg.pose, "pose"), None)
    return PoseReading(pose2d(msg.pose.pose, "pose.pose"),
                       pose_covariance(msg.pose.covariance, "pose.covariance"))


"""goal_pose and goal_legs messages into set-points; Rejected says why a goal is not taken."""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState

from mirrax_control.nodes.conversions import InvalidField, joint_positions, pose2d

# m, the farthest goal taken from the world frame's origin. The controller's QP is well posed for goals
# up to about 1e32 m (measured: beyond, DAQP reports "problem non convex" and the node holds);
# 1000 km is past any mission of a robot that drives 0.1 m/s, far inside that.
GOAL_REACH = 1e6


class Rejected(ValueError):
    """A goal that is not taken: str() says why; `key` throttles its report, `level` is its
    severity ('warn' | 'error')."""

    def __init__(self, key: str, message: str, level: str = "error") -> None:
        super().__init__(message)
        self.key, self.level = key, level


def goal_pose(msg: PoseStamped, frame: str) -> np.ndarray:
    """[x, y, yaw] of a goal in the world frame `frame`."""
    if msg.header.frame_id != frame:
        raise Rejected("goal_pose:frame", f"goal_pose: rejected: frame '{msg.header.frame_id}', "
                       f"expected '{frame}'", "warn")
    try:
        pose = pose2d(msg.pose)
    except InvalidField as exc:
        raise Rejected("goal_pose:invalid", f"goal_pose: rejected: {exc}") from exc
    for field, value in zip(("x", "y"), pose[:2], strict=True):
        if abs(value) > GOAL_REACH:
            raise Rejected("goal_pose:reach", f"goal_pose: rejected: pose.position.{field} = {value:g} m "
                           f"is beyond {GOAL_REACH:g} m of the {frame} origin")
    return pose


def goal_legs(msg: JointState, names: Sequence[str], current: np.ndarray, lower: np.ndarray,
              upper: np.ndarray) -> np.ndarray:
    """The leg set-point: the named joints of the message, `current` for those it lacks; within
    the joint limits [lower, upper]."""
    try:
        values, missing = joint_positions(msg, names)
    except InvalidField as exc:
        raise Rejected("goal_legs:invalid", f"goal_legs: rejected: {exc}") from exc
    if len(missing) == len(names):
        raise Rejected("goal_legs:missing", f"goal_legs: rejected: none of {list(names)} in "
                       f"{list(msg.name)}", "warn")
    legs = np.where(np.isnan(values), current, values)
    if np.any(legs < lower) or np.any(legs > upper):
        raise Rejected("goal_legs:limits", f"goal_legs: rejected: {legs.tolist()} is outside the "
                       f"joint limits {lower.tolist()}..{upper.tolist()}")
    return legs

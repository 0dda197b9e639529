"""setpoint_node's measured inputs: the latest base pose and leg angles with the times they were
measured (their header stamps on the node's clock, s), whether they are fresh enough to control
from, and why not. By the stamp, not the arrival: a pose that waited in a queue or for the CPU is
as old as its stamp says."""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from mirrax_control.modes import is_fresh
from mirrax_control.nodes.conversions import InvalidField

MAX_FUTURE = 0.05  # s: a stamp further ahead of the node's clock is a clock fault, not a pose
MAX_AGE = 10.0     # s: a stamp older than this is a clock fault (or sim time against wall time)


def measured_at(header: Any, now: float) -> float:
    """The time (s, node clock) of a message stamped `header.stamp`: the stamp, or `now` for an
    unset (zero) stamp, whose age is unknown. A stamp more than MAX_FUTURE ahead of `now` or more
    than MAX_AGE behind it raises InvalidField naming the stamp and the offset."""
    stamp = header.stamp.sec + 1e-9 * header.stamp.nanosec
    if stamp == 0.0:
        return now
    field = f"header.stamp {header.stamp.sec}.{header.stamp.nanosec:09d}"
    if stamp > now + MAX_FUTURE:
        raise InvalidField(f"{field} is {stamp - now:.3f} s ahead of this node's clock (at most "
                           f"{MAX_FUTURE:g} s): clocks not synchronized, or use_sim_time differs")
    if stamp < now - MAX_AGE:
        raise InvalidField(f"{field} is {now - stamp:.3f} s behind this node's clock (at most "
                           f"{MAX_AGE:g} s): clocks not synchronized, or use_sim_time differs")
    return min(stamp, now)


class Inputs:
    def __init__(self, pose_topic: str, joint_topic: str) -> None:
        self.pose_topic, self.joint_topic = pose_topic, joint_topic
        self.pose: np.ndarray | None = None       # [x, y, yaw] in the world frame
        self.pose_time: float | None = None
        self.legs: np.ndarray | None = None       # [phi1, phi2]
        self.legs_time: float | None = None
        self.missing: tuple[list[str], list[str]] | None = None  # (missing, present) joints

    def take_pose(self, pose: np.ndarray, now: float) -> None:
        self.pose, self.pose_time = pose, now

    def take_legs(self, legs: np.ndarray, now: float) -> None:
        self.legs, self.legs_time, self.missing = legs, now, None

    def lack_joints(self, missing: list[str], present: list[str]) -> None:
        """The last joint_states had no position for `missing` (the legs are not updated)."""
        self.missing = (missing, present)

    def fresh(self, now: float, timeout: float) -> bool:
        """Both the pose and the legs were measured within `timeout` s of `now`."""
        return is_fresh(now, self.pose_time, timeout) and is_fresh(now, self.legs_time, timeout)

    def q(self) -> np.ndarray:
        """q = [x, y, theta, phi1, phi2] (both inputs present)."""
        return np.concatenate([self.pose, self.legs])

    def ages(self, now: float) -> dict[str, float]:
        return {name: now - stamp if stamp is not None else math.inf
                for name, stamp in (("pose_age_s", self.pose_time),
                                    ("joint_states_age_s", self.legs_time))}

    def stale_detail(self, now: float, timeout: float) -> str:
        """What is missing or too old, by topic ('' when nothing is)."""
        parts = []
        for topic, stamp in ((self.pose_topic, self.pose_time), (self.joint_topic, self.legs_time)):
            if stamp is None:
                parts.append(f"no valid {topic} yet")
            elif now - stamp > timeout:
                parts.append(f"{topic} {now - stamp:.2f} s old (input_timeout {timeout:g} s)")
        if self.missing is not None:
            missing, present = self.missing
            parts.append(f"joint_states lacks joints {', '.join(missing)} "
                         f"(has {', '.join(present) or 'none'})")
        return "; ".join(parts)

"""Messages to numpy and back. Every reader raises InvalidField naming the first bad field."""
from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np
from geometry_msgs.msg import Pose, Quaternion
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import Marker

from mirrax_control.nodes.driver_commands import command_problem


class InvalidField(ValueError):
    """A message field is non-finite or malformed; str() names the field."""


class Throttle:
    """Rate-limits reports of bad messages: one per key (topic and fault) every `period` s."""

    def __init__(self, period: float = 2.0) -> None:
        self.period = period
        self._last: dict[str, float] = {}

    def ready(self, key: str) -> bool:
        now = time.monotonic()
        if now - self._last.get(key, -math.inf) < self.period:
            return False
        self._last[key] = now
        return True


def _finite(field: str, value: float) -> float:
    if not math.isfinite(value):
        raise InvalidField(f"{field} is {value}")
    return float(value)


def yaw_from_quaternion(q: Quaternion, field: str = "orientation") -> float:
    """Rotation about z of a (not necessarily unit) quaternion, in (-pi, pi]."""
    x, y, z, w = (_finite(f"{field}.{n}", getattr(q, n)) for n in "xyzw")
    if x * x + y * y + z * z + w * w < 1e-12:
        raise InvalidField(f"{field} is the zero quaternion")
    return math.atan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z)


def quaternion_from_yaw(yaw: float) -> Quaternion:
    return Quaternion(z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def pose2d(pose: Pose, field: str = "pose") -> np.ndarray:
    """[x, y, yaw] of a geometry_msgs/Pose."""
    x = _finite(f"{field}.position.x", pose.position.x)
    y = _finite(f"{field}.position.y", pose.position.y)
    return np.array([x, y, yaw_from_quaternion(pose.orientation, f"{field}.orientation")])


POSE_2D = (0, 1, 5)  # x, y and yaw in a 6 x 6 (x, y, z, roll, pitch, yaw) row-major covariance


def pose_covariance(values: Sequence[float], field: str = "pose.covariance") -> np.ndarray | None:
    """The [x, y, yaw] block (3, 3) of a geometry_msgs/PoseWithCovariance covariance; None when
    every entry is 0 (the ROS convention for an unknown covariance)."""
    if len(values) != 36:
        raise InvalidField(f"{field} has {len(values)} values, expected 36")
    full = np.asarray(values, dtype=float).reshape(6, 6)
    block = full[np.ix_(POSE_2D, POSE_2D)]
    if not np.isfinite(block).all():
        raise InvalidField(f"{field} has a non-finite value in {block.tolist()}")
    if not block.any():
        return None
    if np.any(np.diag(block) < 0.0) or not np.allclose(block, block.T, rtol=1e-6, atol=1e-12):
        raise InvalidField(f"{field}: the x, y, yaw block {block.tolist()} is not a covariance "
                           "(negative variance or not symmetric)")
    return block


def covariance_values(block: np.ndarray) -> list[float]:
    """A 6 x 6 row-major covariance with `block` (3, 3) as its x, y, yaw entries, 0 elsewhere."""
    full = np.zeros((6, 6))
    full[np.ix_(POSE_2D, POSE_2D)] = block
    return full.ravel().tolist()


def joint_positions(msg: JointState, names: Sequence[str]) -> tuple[np.ndarray, list[str]]:
    """Positions of `names` (NaN where missing) and the missing names; other joints are ignored."""
    index = {name: i for i, name in enumerate(msg.name)}
    values = np.full(len(names), np.nan)
    missing = []
    for k, name in enumerate(names):
        i = index.get(name)
        if i is None or i >= len(msg.position):
            missing.append(name)
        else:
            values[k] = _finite(f"position[{i}] ({name})", msg.position[i])
    return values, missing


def float_array(msg: Float64MultiArray, length: int, names: str = "") -> np.ndarray:
    """The `length` finite values of a command (`names`: their meaning, for the error)."""
    problem = command_problem(msg.data, length, names)
    if problem:
        raise InvalidField(problem)
    return np.array(msg.data, dtype=float)


def float_array_msg(values: Sequence[float] | np.ndarray) -> Float64MultiArray:
    return Float64MultiArray(data=[float(v) for v in values])


def marker_circle(marker: Marker, field: str = "marker") -> tuple[float, float, float]:
    """x, y and radius max(scale.x, scale.y) / 2 of a CYLINDER or SPHERE marker."""
    x = _finite(f"{field}.pose.position.x", marker.pose.position.x)
    y = _finite(f"{field}.pose.position.y", marker.pose.position.y)
    sx = _finite(f"{field}.scale.x", marker.scale.x)
    sy = _finite(f"{field}.scale.y", marker.scale.y)
    if sx < 0.0 or sy < 0.0:
        raise InvalidField(f"{field}.scale is negative ({sx}, {sy})")
    return x, y, max(sx, sy) / 2.0


def marker_walls(marker: Marker, field: str = "marker") -> np.ndarray:
    """The walls (m, 5) of a LINE_STRIP (point k to k + 1) or LINE_LIST (point 2k to 2k + 1)
    marker, of thickness scale.x, its points transformed by the marker's pose (x, y, yaw)."""
    width = _finite(f"{field}.scale.x", marker.scale.x)
    if width < 0.0:
        raise InvalidField(f"{field}.scale.x is negative ({width})")
    points = np.array([[_finite(f"{field}.points[{k}].x", p.x), _finite(f"{field}.points[{k}].y", p.y)]
                       for k, p in enumerate(marker.points)]).reshape(-1, 2)
    strip = marker.type == Marker.LINE_STRIP
    if len(points) < 2 or (not strip and len(points) % 2):
        raise InvalidField(f"{field}.points has {len(points)} points, expected "
                           + ("at least 2" if strip else "an even number >= 2"))
    x, y, yaw = pose2d(marker.pose, f"{field}.pose")
    c, s = math.cos(yaw), math.sin(yaw)
    world = np.array([x, y]) + points @ np.array([[c, s], [-s, c]])
    a, b = (world[:-1], world[1:]) if strip else (world[0::2], world[1::2])
    return np.column_stack([a, b, np.full(len(a), width / 2.0)])

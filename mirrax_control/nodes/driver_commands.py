"""driver_node's commands (ROS-free): the check a command passes before it reaches the servos
(the mock's and the replay's too, through conversions.float_array), the wheel and leg clamps,
and what is written when commands stop arriving: the safe command, wheels zero and legs held
where they were measured when their command went stale."""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

WHEEL_VALUES = "omega1..omega4 in rad/s"  # the meaning of a wheel command's data
LEG_VALUES = "phi1, phi2 in rad"


def command_problem(data: Sequence[float], length: int, names: str = "") -> str:
    """What makes `data` unusable as a command of `length` values (`names`: their meaning),
    naming the field and the value; '' when it is usable."""
    if len(data) != length:
        return f"field data has {len(data)} values, expected {length}" + (f" ({names})" if names else "")
    bad = [(i, v) for i, v in enumerate(data) if not math.isfinite(v)]
    return f"field data[{bad[0][0]}] = {bad[0][1]} is not finite" if bad else ""


class Commands:
    """The latest wheel rates (rad/s) and leg angles (rad), with their arrival times (s, one
    clock, e.g. time.monotonic())."""

    def __init__(self, wheel_limit: float, leg_min: Sequence[float], leg_max: Sequence[float]) -> None:
        self.wheel_limit = float(wheel_limit)
        self.leg_min, self.leg_max = np.asarray(leg_min, float), np.asarray(leg_max, float)
        self.wheels, self.wheel_time = np.zeros(4), -math.inf
        self.legs, self.leg_time = np.zeros(2), -math.inf
        self.hold: np.ndarray | None = None  # the legs' goal since their command went stale
        self.wheels_stale = True

    def take_wheels(self, values: np.ndarray, now: float) -> bool:
        """Store the wheel rates clamped to +-wheel_limit; True when the clamp changed them. (A
        finite rate the servo's units overflow, e.g. 1e308, must not reach the conversion.)"""
        values = np.asarray(values, float)
        self.wheels, self.wheel_time = np.clip(values, -self.wheel_limit, self.wheel_limit), now
        return not np.array_equal(self.wheels, values)

    def take_legs(self, values: np.ndarray, now: float) -> bool:
        """Store the legs clamped to [leg_min, leg_max]; True when the clamp changed them."""
        values = np.asarray(values, float)
        self.legs, self.leg_time = np.clip(values, self.leg_min, self.leg_max), now
        return not np.array_equal(self.legs, values)

    def release_hold(self) -> None:
        """Forget the held legs (after a reconnect: hold where they are measured next)."""
        self.hold = None

    def goals(self, now: float, timeout: float, measured_legs: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        """(wheel rates, leg angles, the wheels have just gone stale). A command older than
        `timeout` s: wheels zero; legs held at `measured_legs` of the first stale cycle."""
        stale = now - self.wheel_time > timeout
        just_stale = stale and not self.wheels_stale  # (stale from the start: never had one)
        self.wheels_stale = stale
        wheels = np.zeros(4) if stale else self.wheels
        if now - self.leg_time <= timeout:
            self.hold = None
            return wheels, self.legs, just_stale
        if self.hold is None:
            self.hold = np.array(measured_legs, float)
        return wheels, self.hold, just_stale

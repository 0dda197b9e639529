"""Wheel odometry: integrate q_dot = pinv(A(q)) u (Eq. 2) from measured actuator rates.

q = [x, y, theta, phi1, phi2] (x, y, theta of base_link in the odom frame); u = [omega1..omega4
(rad/s at the wheel), phi1_dot, phi2_dot]. Integration is the explicit midpoint rule; measured
leg angles, when given, replace the integrated ones so they never drift.
"""
from __future__ import annotations

import numpy as np

from mirrax_control.kinematics import configuration_rate
from mirrax_control.model import RobotModel


def encoder_rates(previous: np.ndarray, current: np.ndarray, dt: float, jump: float,
                  read: np.ndarray, spans: np.ndarray | None = None) -> np.ndarray:
    """Wheel rates (rad/s) for the last dt s from the wheel angles: exact however irregular the
    samples, where a rate read at one instant times dt is not. `spans` (s, >= dt): the time since
    each wheel's `previous` angle (longer for a servo that missed reads: its whole increment
    counts now). A wheel whose angle changed faster than `jump` rad/s over its span restarted its
    count (a servo rebooted): `read` (its rate as read) stands in for it."""
    change = np.asarray(current, float) - np.asarray(previous, float)
    spans = np.full(change.shape, dt) if spans is None else np.asarray(spans, float)
    return np.where(np.abs(change) > jump * spans, read, change / dt)


class WheelOdometry:
    def __init__(self, model: RobotModel, q0: np.ndarray | None = None) -> None:
        self.model = model
        self.q = np.zeros(5) if q0 is None else np.asarray(q0, dtype=float).copy()
        self.q_dot = np.zeros(5)

    def reset(self, q: np.ndarray) -> None:
        self.q = np.asarray(q, dtype=float).copy()
        self.q_dot = np.zeros(5)

    def update(self, u: np.ndarray, dt: float, phi: np.ndarray | None = None) -> np.ndarray:
        """Advance by dt seconds at actuator rates u; return the new q."""
        u = np.asarray(u, dtype=float)
        k1 = configuration_rate(self.model, self.q, u)
        self.q_dot = configuration_rate(self.model, self.q + 0.5 * dt * k1, u)
        self.q = self.q + dt * self.q_dot
        self.q[2] = (self.q[2] + np.pi) % (2.0 * np.pi) - np.pi
        if phi is not None:
            self.q[3:5] = phi
        return self.q

    @property
    def pose(self) -> tuple[float, float, float]:
        """x, y (m), theta (rad) of the base in the odom frame."""
        return float(self.q[0]), float(self.q[1]), float(self.q[2])

    @property
    def twist(self) -> tuple[float, float, float]:
        """vx, vy (m/s) in the base frame and yaw rate (rad/s), as nav_msgs/Odometry wants."""
        c, s = np.cos(self.q[2]), np.sin(self.q[2])
        xd, yd = self.q_dot[0], self.q_dot[1]
        return float(c * xd + s * yd), float(-s * xd + c * yd), float(self.q_dot[2])

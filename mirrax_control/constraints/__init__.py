"""Constraint families of the QP, one file each (paper Sec. IV-A).

The QP's variable is v = q_dot (5,), with u = A(q) v: every u of that form lies in range(A), so
kinematic feasibility (Eq. 7, (I - A A^+) u = 0) holds by construction, and Eq. (6)
dh/dq A^+ u <= -eta h becomes dh/dq v <= -eta h. A family returns two-sided linear rows
lower <= G v <= upper, and the values of its vector-field functions h (h <= 0 is safe).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from mirrax_control.kinematics import KinematicState
from mirrax_control.model import RobotModel
from mirrax_control.params import ControllerParams


@dataclass(frozen=True)
class Rows:
    g: np.ndarray            # (m, 5) coefficients on v = q_dot
    lower: np.ndarray        # (m,), -inf where one-sided
    upper: np.ndarray        # (m,)
    h: np.ndarray            # (m,) h(q) of each row; NaN where the row is a plain bound
    labels: tuple[str, ...]  # one name per row, for status and diagnostics

    @staticmethod
    def empty() -> Rows:
        return Rows(np.zeros((0, 5)), np.zeros(0), np.zeros(0), np.zeros(0), ())


class ConstraintFamily(Protocol):
    name: str

    def rows(self, state: KinematicState, obstacles: np.ndarray) -> Rows:
        """Rows at this state; obstacles is (n_o, 3) of world [x, y, radius]."""


def build_families(model: RobotModel, params: ControllerParams) -> list[ConstraintFamily]:
    """The families switched on in params, in a fixed order."""
    from mirrax_control.constraints.balance_line import SupportLine
    from mirrax_control.constraints.balance_polygon import SupportPolygon
    from mirrax_control.constraints.collision import CircleCollision
    from mirrax_control.constraints.joint_limits import JointLimits
    from mirrax_control.constraints.rate_limits import RateLimits

    families: list[ConstraintFamily] = []
    if params.enable_rate_limits:
        families.append(RateLimits(params))
    if params.enable_joint_limits:
        families.append(JointLimits(model, params))
    if params.enable_collision:
        families.append(CircleCollision(model, params))
    if params.enable_balance:
        balance = SupportLine if params.balance_model == "support_line" else SupportPolygon
        families.append(balance(model, params))
    return families


def balance_value(model: RobotModel, params: ControllerParams, state: KinematicState) -> float:
    """h_b of the configured balance model at this state, whether or not the family is on:
    the support wheel's h for support_line, the largest edge h for support_polygon."""
    from mirrax_control.constraints.balance_line import support_line
    from mirrax_control.constraints.balance_polygon import edge_margins

    if params.balance_model == "support_line":
        return float(support_line(state, params.balance_margin)[0][0])
    return float(np.max(edge_margins(state, params.balance_margin)[0]))

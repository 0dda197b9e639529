"""Leg joint limits, Eq. (11)-(13): eta_phi (phi_l - phi) <= phi_dot <= eta_phi (phi_u - phi).

h of each row is the larger of phi - phi_u and phi_l - phi (<= 0 inside the limits).
"""
from __future__ import annotations

import numpy as np

from mirrax_control.constraints import Rows
from mirrax_control.kinematics import KinematicState
from mirrax_control.model import RobotModel
from mirrax_control.params import ControllerParams

B = np.array([[0.0, 0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 0.0, 1.0]])  # phi_dot = B v
LABELS = ("joint:phi1", "joint:phi2")


class JointLimits:
    name = "joint"

    def __init__(self, model: RobotModel, params: ControllerParams) -> None:
        self._lower, self._upper = model.joint_lower.tolist(), model.joint_upper.tolist()
        self._eta = params.eta_joint

    def rows(self, state: KinematicState, obstacles: np.ndarray) -> Rows:
        phi = state.q.tolist()[3:5]  # two joints: plain floats
        below = [lo - p for lo, p in zip(self._lower, phi)]  # phi_l - phi
        above = [up - p for up, p in zip(self._upper, phi)]  # phi_u - phi
        eta = self._eta
        lower, upper, h = np.array(([eta * x for x in below], [eta * x for x in above],
                                    [max(-a, b) for a, b in zip(above, below)]))
        return Rows(B, lower, upper, h, LABELS)

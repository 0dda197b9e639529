"""Wheel and leg rate limits, Eq. (9)-(10): -u_lim <= u = A(q) v <= u_lim."""
from __future__ import annotations

import numpy as np

from mirrax_control.constraints import Rows
from mirrax_control.kinematics import KinematicState
from mirrax_control.params import ControllerParams

LABELS = tuple(f"rate:{n}" for n in ("wheel1", "wheel2", "wheel3", "wheel4", "phi1", "phi2"))


class RateLimits:
    name = "rate"

    def __init__(self, params: ControllerParams) -> None:
        self._upper = params.u_lim.copy()
        self._lower = -self._upper
        self._h = np.full(6, np.nan)
        for constant in (self._upper, self._lower, self._h):  # shared by every step's rows
            constant.setflags(write=False)

    def rows(self, state: KinematicState, obstacles: np.ndarray) -> Rows:
        return Rows(state.a, self._lower, self._upper, self._h, LABELS)

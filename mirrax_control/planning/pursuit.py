"""The set-point moved along the plan (pure pursuit in C-space), so that the VFI controller drives
along the plan's straight segments instead of cutting towards a waypoint far ahead.

The plan (start, waypoints) is interpolated every SPACING metres of B (validity.py's bound of any
robot point's motion). Each step, the robot's place on it is the nearest sample within LOOK_AHEAD
ahead of the last place (it only moves forward); the set-point is the farthest sample after it
whose Eq. (3) velocity -eta (q - q_d), mapped to actuator rates by A(q) (Eq. 9), is within u_lim.
Then the QP's unconstrained answer is that velocity itself: it points along the path (plus a pull
back onto it), at the largest speed the rate limits allow, and the rate-limit rows do not bend it
away from the plan's certified corridor. The last sample is the goal itself, exact.
"""
from __future__ import annotations

import itertools
import math

import numpy as np

from mirrax_control.controller import wrap_angle
from mirrax_control.kinematics import evaluate
from mirrax_control.model import RobotModel
from mirrax_control.params import ControllerParams
from mirrax_control.planning.settings import PlanningSettings
from mirrax_control.planning.validity import CircleWorld, ValidityChecker

SPACING = 0.01     # m of B between two samples of the path
LOOK_AHEAD = 0.5   # m of B searched ahead of the robot's place
BISECTIONS = 12    # of the set-point between two samples


class Pursuit:
    def __init__(self, model: RobotModel, params: ControllerParams, settings: PlanningSettings) -> None:
        self.model, self.params = model, params
        check = ValidityChecker(model, params, settings, CircleWorld(np.zeros((0, 3))))
        self._weights = (check.rho, check.leg_reach)  # B's levers of yaw and legs (validity.py)
        self._limit = np.asarray(params.u_lim, dtype=float) / max(params.eta, 1e-12)
        self.path = np.zeros((0, 5))
        self.ends = np.zeros(0, dtype=int)  # the sample index of each waypoint
        self.place = self.target = 0

    def reset(self, start: np.ndarray, waypoints: np.ndarray) -> None:
        """A new plan: start (5,), then the waypoints (k, 5), the last the goal."""
        points = np.vstack([start, waypoints])
        parts, ends = [points[:1]], []
        for a, b in itertools.pairwise(points):
            d = _delta(a, b)
            n = max(1, math.ceil(self._size(d[None])[0] / SPACING))
            s = np.linspace(0.0, 1.0, n + 1)[1:, None]
            part = a + s * d
            part[:, 2] = np.vectorize(wrap_angle)(part[:, 2])
            part[-1] = b
            parts.append(part)
            ends.append(sum(len(p) for p in parts) - 1)
        self.path, self.ends = np.concatenate(parts), np.array(ends, dtype=int)
        self.place = self.target = 0

    def _size(self, d: np.ndarray) -> np.ndarray:
        rho, reach = self._weights
        return np.hypot(d[:, 0], d[:, 1]) + rho * np.abs(d[:, 2]) + reach * np.abs(d[:, 3:5]).max(axis=1)

    def setpoint(self, q: np.ndarray, hold: int | None = None) -> tuple[np.ndarray, int]:
        """The set-point at measured q and the index of the waypoint it heads for; it goes no
        farther than waypoint `hold` (a port passage's precise waypoint, until reached)."""
        behind = self.path[self.place:self.target + 1]  # the robot is not past the last set-point
        self.place += int(np.argmin(self._size(_delta_many(q, behind))))
        end = len(self.path) if hold is None else int(self.ends[hold]) + 1
        window = self.path[self.place:min(end, self.place + int(LOOK_AHEAD / SPACING) + 1)]
        a = evaluate(self.model, q).a

        def rates(d: np.ndarray) -> np.ndarray:  # (W, 5) set-point errors: fraction of u_lim
            return np.max(np.abs(d @ a.T) / self._limit, axis=1)

        d = _delta_many(q, window)
        inside = rates(d) <= 1.0
        if inside.all():
            self.target = self.place + len(window) - 1
            return self.path[self.target], self._waypoint(self.target)
        k = int(np.argmin(inside))  # the first sample too far: the set-point is before it
        self.target = self.place + max(k - 1, 0)
        lo, hi = (d[k - 1] if k else np.zeros(5)), d[k]
        for _ in range(BISECTIONS):  # rates() is convex along the segment lo -> hi
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if rates(mid[None])[0] <= 1.0 else (lo, mid)
        target = q + lo
        target[2] = wrap_angle(float(target[2]))
        return target, self._waypoint(self.place + k)

    def _waypoint(self, sample: int) -> int:
        return min(int(np.searchsorted(self.ends, sample)), len(self.ends) - 1)

    @property
    def done(self) -> bool:
        return self.place >= len(self.path) - 1


def _delta(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = np.asarray(b, dtype=float) - a
    d[2] = wrap_angle(float(d[2]))
    return d


def _delta_many(q: np.ndarray, points: np.ndarray) -> np.ndarray:
    d = points - q
    d[:, 2] = (d[:, 2] + math.pi) % (2 * math.pi) - math.pi
    return d

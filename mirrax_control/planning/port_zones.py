"""The ports as the planner sees them: where the port clearance applies, and how fast the support
relaxation R(q) (constraints/port_support.py) can change along a motion.

Port clearance. A port's tube leaves (w - 2 r_c) / 2 of play each side (5 mm at 150 mm), less
than the planning clearance, so a state whose robot circles come within `clearance` of a tube
(the rectangle 0 <= s <= D, |l| <= w / 2 in port coordinates) needs only `port_clearance`
against the obstacles. Since no robot point moves more than B along a motion (validity.py), a
motion whose start has every circle farther than B + clearance from every tube never gets there.

Lipschitz bound of R. H_ik (port_support.py) is a product of three smoothsteps of slope at most
1.5 / ell; the depth factors of a short port can both slope at once, so
|dH_ik / dp_i| <= sqrt(3^2 + 1.5^2) / ell = 1.5 sqrt(5) / ell per metre of wheel motion, and
|dU| <= sum_ik |dH_ik| (each factor of U's product is in [0, 1]). H_ik > 0 only where wheel i is
inside port k's support rectangle s0 < s < D - s0, |l| < w / 2 + ell; a wheel farther than B from
it keeps H_ik = 0 along the motion. Along a motion with robot-point bound B, R therefore changes
by at most R_max 1.5 sqrt(5) / ell * n B, n the wheel-port pairs within B of their rectangle.
"""
from __future__ import annotations

import math

import numpy as np

from mirrax_control.constraints.port_support import PortSupport, wheel_world
from mirrax_control.kinematics import KinematicState
from mirrax_control.params import ControllerParams
from mirrax_control.world.ports import port_coordinates

SLOPE = 1.5 * math.sqrt(5.0)  # bound of |dH / dp| times ell (module docstring)


def _outside(s: np.ndarray, lat: np.ndarray, s_lo: np.ndarray, s_hi: np.ndarray,
             half: np.ndarray) -> np.ndarray:
    """Distance of points (port coordinates, (k, n)) to the rectangles s_lo <= s <= s_hi,
    |l| <= half ((k,) each), 0 inside."""
    out_s = np.maximum(np.maximum(s_lo[:, None] - s, s - s_hi[:, None]), 0.0)
    return np.hypot(out_s, np.maximum(np.abs(lat) - half[:, None], 0.0))


class PortZones:
    """The planner's view of ports (k, 6): their tubes always, their support only where the
    relaxation is switched on (controller.enable_port_support)."""

    def __init__(self, params: ControllerParams, ports: np.ndarray | None = None) -> None:
        self.support = PortSupport(params, ports)
        self.ports = self.support.ports
        self.relaxing = self.support.enabled and len(self.ports) > 0
        self.lip = self.support.r_max * SLOPE / self.support.ramp  # m of R per m, per pair

    def __len__(self) -> int:
        return len(self.ports)

    def tube_gap(self, circles: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """Smallest distance of each state's robot circles (N, n_c, 2), radii (n_c,), to any tube
        (N,): negative where a circle overlaps one; +inf without ports."""
        if not len(self.ports):
            return np.full(len(circles), math.inf)
        n, n_c = circles.shape[:2]
        s, lat = port_coordinates(self.ports, circles.reshape(-1, 2))
        p = self.ports
        d = _outside(s, lat, np.zeros(len(p)), p[:, 4], p[:, 3] / 2.0) - np.tile(radii, n)[None]
        return d.min(axis=0).reshape(n, n_c).min(axis=1)

    def relaxation(self, state: KinematicState) -> float:
        """R(q) (m)."""
        return self.support.relaxation(state)[0] if self.relaxing else 0.0

    def relaxation_lipschitz(self, state: KinematicState, bound: float) -> float:
        """Bound of |dR / ds| along a motion from `state` whose robot points move at most `bound`
        (m) in total, s in [0, 1] (module docstring); 0 where no wheel can reach a support zone."""
        if not self.relaxing:
            return 0.0
        p, sup = self.ports, self.support
        s, lat = port_coordinates(p, wheel_world(state)[0])
        gap = _outside(s, lat, np.full(len(p), sup.depth), p[:, 4] - sup.depth, p[:, 3] / 2.0 + sup.ramp)
        return self.lip * int(np.count_nonzero(gap <= bound)) * bound

"""Static balance with the paper's support line, Eq. (19)-(20).

The support line passes through the wheel nearest the base link (smallest |y_b|), parallel to
x_b. The support polygon is taken to lie on the CoM's side of the x_b axis, sigma = +1 when
p_com,y >= 0 and -1 otherwise (the paper's alpha = -sigma, where its Fig. 4 changes sign). Then
  h_b = d_b - sigma (p_com,y - p_w,y),
d_b minus the CoM's signed distance from the line, positive towards the polygon. This is the
geometric meaning of Eq. (19); its printed sign convention contradicts its own figures.

Both legs towards +y_b (phi1 < 90 deg, phi2 > -90 deg): sigma = +1, the nearer inner wheel.
Both legs towards -y_b (the paper's Q4, e.g. 120/-140 deg: wheel 2): sigma = -1, mirrored.
One leg each way: the nearest wheel lies on the side opposite the CoM, so h_b = d_b - |p_com,y|
- |p_w,y|, which is continuous where the CoM crosses the axis; it is violated near the straight
line. The row is J_b v <= -eta_b h_b (Eq. 20); h_b depends on phi only. In the status, the
family's first h is h_b itself (the support wheel's). Each row is made to hold at the next sample,
over the period's leg motion, on x = (v, t) (balance_period.py). Inside a port every row is relaxed
to h_b - R(q) (port_support.py), and its coefficients gain -dR/dq.
"""
from __future__ import annotations

import numpy as np

from mirrax_control.constraints import Rows, minus_inf
from mirrax_control.constraints.balance_period import line_curvature, over_period
from mirrax_control.constraints.port_support import PortSupport
from mirrax_control.kinematics import KinematicState
from mirrax_control.model import RobotModel
from mirrax_control.params import ControllerParams


def support_line(state: KinematicState, margin: float,
                 band: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """h_b (Eq. 19) through each candidate wheel, gradients with respect to phi, wheel indices.

    The first entry is the support wheel, the one nearest the base link; among equally near
    wheels, the one with the smaller h_b, so that h_b is continuous where the CoM crosses the
    axis. The others are the wheels within `band` (per wheel, m) of being nearest, which can
    take over within one control step: their rows are kept too, so that the switch of the
    support wheel between two samples cannot cross the constraint.
    """
    wheels, h, grad = _candidates(state, margin, [0.0] * 4 if band is None else band.tolist())
    return np.array(h), np.array(grad), np.array(wheels)


def _candidates(state: KinematicState, margin: float, band: list[float]
                ) -> tuple[list[int], list[float], list[tuple[float, float]]]:
    """support_line in plain floats: four wheels cost a fraction of numpy's per-call overhead."""
    y = [p[1] for p in state.wheels.tolist()]
    com_y = state.com.tolist()[1]
    sigma = 1.0 if com_y >= 0.0 else -1.0
    near = [abs(yi) for yi in y]
    nearest = min(near)
    w = min((i for i in range(4) if near[i] - nearest <= 1e-9), key=lambda i: sigma * y[i])
    wheels = [w, *(i for i in range(4) if i != w and near[i] - nearest <= band[i])]
    # A candidate across x_b from the support wheel takes over only as the CoM crosses x_b too
    # (one leg each way: the nearest wheel is on the side opposite the CoM), so its row is h_b
    # with the side flipped; with sigma's, its h would be > 0 and the QP infeasible.
    sigmas = [sigma if (y[i] >= 0.0) == (y[w] >= 0.0) else -sigma for i in wheels]
    (jc1, jc2), jw = state.com_jac.tolist()[1], state.wheels_jac.tolist()
    h = [margin - s * (com_y - y[i]) for s, i in zip(sigmas, wheels)]
    grad = [(s * (jw[i][1][0] - jc1), s * (jw[i][1][1] - jc2)) for s, i in zip(sigmas, wheels)]
    return wheels, h, grad


class SupportLine:
    name = "balance"

    def __init__(self, model: RobotModel, params: ControllerParams,
                 support: PortSupport | None = None, band_extra: float = 0.0) -> None:
        self._margin, self._eta = params.balance_margin, params.eta_balance
        self._support = support
        # The gap between two wheels' |y_b| closes at most at (L_i + L_j) phi_dot_max; a planner
        # widens the band by band_extra (m) so that its paths keep clear of the band's edge.
        reach = params.dt * float(np.max(params.u_lim[4:])) * model.wheel_distance
        self._band_array = reach + reach.min() + band_extra
        self._band_array.flags.writeable = False
        self._band = self._band_array.tolist()  # _candidates' plain floats
        self._labels = [f"balance:support_line:W{w + 1}" for w in range(4)]
        self._curvature = line_curvature(model, params)

    @property
    def band(self) -> np.ndarray:
        """Per wheel (m): a wheel this much farther from the base link than the nearest is a
        candidate."""
        return self._band_array

    def rows(self, state: KinematicState, obstacles: np.ndarray) -> Rows:
        wheels, h, grad = _candidates(state, self._margin, self._band)
        g = np.array([(0.0, 0.0, 0.0, gx, gy) for gx, gy in grad])
        if self._support is not None:
            relaxed, g = self._support.apply(state, np.array(h), g)
            h = relaxed.tolist()
        eta = self._eta
        # A candidate (not yet the support wheel) may have h > 0 while h_b <= 0: its row only
        # stops that h from growing, so that it never drives a balanced robot at rest.
        upper = [-eta * h[0], *(-eta * min(hi, 0.0) for hi in h[1:])]
        return Rows(over_period(g, self._curvature[wheels]), minus_inf(len(h)), np.array(upper),
                    np.array(h), [self._labels[w] for w in wheels])

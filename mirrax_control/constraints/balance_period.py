"""The balance rows over one control period: Eq. (20) made to hold at the next sample.

Eq. (20), J_b v <= -eta_b h_b, bounds dh_b/dt at the sample. The command is then held for the
period T (the legs turn at constant rates w = (phi1_dot, phi2_dot): the servoed joints, and the
simulator's Euler step), and h_b, a function of phi only, is not linear in phi: over the period
  h(phi + T w) = h(phi) + T J_b w + r,   r <= 1/2 max_s |d^2/ds^2 h(phi + s T w)|  (Lagrange).
While the robot slides along h_b = 0 each period adds r, and the row takes back only eta_b T of
h (5 % at 20 Hz), so h_b settles at r / (eta_b T) above 0 (the +1.1e-4 m of issue 10).

A bound r <= 1/2 T sum_j k_j |w_j|, linear in |w_j|, makes the row exact for the sampled system:
  J_b w + 1/2 sum_j k_j |w_j| <= -eta_b h   =>   h(next sample) <= (1 - eta_b T) h(now).
|w_j| enters through two auxiliary variables t = (t_1, t_2) after v in the QP's variable
x = (v, t) (7,): the LEG_SPEED rows t_j >= +-w_j (one pair per leg, shared by every balance
constraint) and ONE row per balance constraint, J_b w + 1/2 k.t <= -eta_b h. Its projection onto
v is the same set as the 4 sign rows J_b + 1/2 (s_1 k_1, s_2 k_2), s in {+-1}^2, without their
near-parallel rows (OSQP's answers were 7.2e-5 off on them, DAQP needed a 1e-9 primal tolerance).
The cost on t (aux_cost) leaves the v-optimum exactly as it was. v = 0 (t = 0) still satisfies
the rows wherever h <= 0, so a balanced robot at rest is never pushed; only leg motion towards
(and along) the boundary is slowed. The k_j use
|w_j| <= X_j / T, X_j = T u_lim(phi_j) (the rate rows), through x_j x_i <= x_j X_i, x = T |w|:
- support line (balance_line.py): h = d_b - sigma (c_y - y_i) with every mass at l cos(phi_j)
  in y, so h = const + sum_j a_ij cos(phi_j), a_ij = sigma (l_i [j = leg of wheel i] - mu_j),
  mu_j = the leg's mass moment / total mass; |d^2 cos| <= 1 gives k_ij = |a_ij| X_j.
- support polygon (balance_polygon.py): h_e = d_b - n.(c - a), n the unit normal of the edge
  t = b - a. Every point moves on its leg as l d(phi_j) (|p'| <= l x_j, |p''| <= l x_j^2 along
  s), so |t'| <= alpha.x, |(c - a)'| <= beta.x (alpha: the edge wheels' l on their legs; beta:
  mu plus wheel a's l) and |n'| <= |t'| / |t|, |n''| <= |t''| / |t| + 3 |t'|^2 / |t|^2, so
  |f''| <= W (alpha_j X_j / T_e + 3 alpha.X alpha_j / T_e^2) + 2 alpha.X beta_j / T_e + beta_j X_j
  per x_j, with W = |c - a| + beta.X and T_e = |t| - alpha.X bounding them over the period
  (and the same with c - b: k is the mean of the two).
Inside a port the relaxation R(q) (port_support.py) is subtracted after this; its own curvature
is not bounded here, nor is anything with enable_rate_limits off (the legs are then unbounded).
"""
from __future__ import annotations

import numpy as np

from mirrax_control.constraints import Rows, minus_inf
from mirrax_control.kinematics import KinematicState
from mirrax_control.model import RobotModel
from mirrax_control.params import ControllerParams

AUX = 2                  # the auxiliary variables t_j >= |phi_j_dot|, after v (5,)
AUX_WEIGHT = 0.5         # eps of aux_cost, in (0, 1)
LEG_SPEED = ("leg_speed:phi1+", "leg_speed:phi2+", "leg_speed:phi1-", "leg_speed:phi2-")
_LEG_SPEED_G = np.zeros((4, 5 + AUX))
_LEG_SPEED_G[[0, 1, 2, 3], [3, 4, 3, 4]] = (1.0, 1.0, -1.0, -1.0)  # +-phi_j_dot - t_j <= 0
_LEG_SPEED_G[[0, 1, 2, 3], [5, 6, 5, 6]] = -1.0
_LEG_SPEED_G.setflags(write=False)
_ZERO4 = np.zeros(4)
_ZERO4.setflags(write=False)
_NAN4 = np.full(4, np.nan)
_NAN4.setflags(write=False)


def aux_cost(p: np.ndarray) -> np.ndarray:
    """P (5, 5) of the cost in v as the (7, 7) cost in x = (v, t): P - eps E on the legs and eps I
    on t (E: ones at the leg diagonal). For a fixed v the cheapest feasible t is t_j = |phi_j_dot|
    (0.5 eps t_j^2 grows with t_j >= |phi_j_dot|, and a smaller t only loosens the balance rows),
    where the cost is 0.5 v'Pv - 0.5 eps |phi_dot|^2 + 0.5 eps |phi_dot|^2 = 0.5 v'Pv: the v-optimum
    is the one without t, exactly, and t's is unique. P = I + lambda A'A >= I, so P - eps E >= (1 -
    eps) I: positive definite for eps < 1, as DAQP needs; eps = 0.5 keeps both blocks' eigenvalues
    >= 0.5 (no small pivot, unlike a negligible cost on t)."""
    out = np.zeros((5 + AUX, 5 + AUX))
    out[:5, :5] = p
    out[3, 3] -= AUX_WEIGHT
    out[4, 4] -= AUX_WEIGHT
    out[5, 5] = out[6, 6] = AUX_WEIGHT
    return out


def leg_speed_rows() -> Rows:
    """The rows +-phi_j_dot - t_j <= 0 on x (h: NaN, plain bounds), the same every step."""
    return Rows(_LEG_SPEED_G, minus_inf(4), _ZERO4, _NAN4, LEG_SPEED)


def widen(g: np.ndarray) -> np.ndarray:
    """Rows on v (m, 5) as rows on x = (v, t) (m, 7), zero on t; rows on x as they are."""
    if g.shape[1] == 5 + AUX:
        return g
    out = np.zeros((len(g), 5 + AUX))
    out[:, :5] = g
    return out


def leg_reach(params: ControllerParams) -> np.ndarray:
    """X_j = T u_lim(phi_j) (rad): the most a leg turns in one period, (2,)."""
    return params.dt * params.u_lim[4:6]


def line_curvature(model: RobotModel, params: ControllerParams) -> np.ndarray:
    """k_ij = |a_ij| X_j of the support line through wheel i, (4, 2)."""
    mu = model.leg_moment / model.total_mass
    own = np.zeros((4, 2))
    own[np.arange(4), model.wheel_leg] = model.wheel_distance
    return np.abs(own - mu[None]) * leg_reach(params)[None]


class PolygonCurvature:
    """k_ej of hull edges at a state; alpha and beta of every wheel pair and end, tabled once."""

    def __init__(self, model: RobotModel, params: ControllerParams) -> None:
        self._reach = leg_reach(params)
        per_leg = np.zeros((4, 2))  # l_i on wheel i's leg
        per_leg[np.arange(4), model.wheel_leg] = model.wheel_distance
        self._alpha = per_leg[:, None] + per_leg[None]                 # (4, 4, 2): edge i -> j
        self._beta = model.leg_moment / model.total_mass + per_leg     # (4, 2): c - p_i
        self._alpha_x, self._beta_x = self._alpha @ self._reach, self._beta @ self._reach

    def __call__(self, state: KinematicState, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(k, 2) for the edges a[e] -> b[e] (wheel indices): the mean of the bounds with c - a
        and with c - b (f is either; the mean of two bounds is one, and mirrored configurations
        get mirrored rows)."""
        reach, alpha, alpha_x = self._reach, self._alpha[a, b], self._alpha_x[a, b][:, None]
        p = state.wheels
        length = np.linalg.norm(p[b] - p[a], axis=1)[:, None] - alpha_x   # T_e
        total = np.zeros((len(a), 2))
        for end in (a, b):
            beta = self._beta[end]
            arm = np.linalg.norm(state.com[None] - p[end], axis=1)[:, None] + self._beta_x[end][:, None]  # W
            total += (arm * (alpha * reach / length + 3.0 * (alpha_x / length**2) * alpha)
                      + 2.0 * (alpha_x / length) * beta + beta * reach)
        return 0.5 * total


def over_period(g: np.ndarray, curvature: np.ndarray) -> np.ndarray:
    """Each row g v <= upper (m, 5) with its k (m, 2) as the row on x = (v, t), [g, 1/2 k] (m, 7)."""
    return np.concatenate((g, 0.5 * curvature), axis=1)

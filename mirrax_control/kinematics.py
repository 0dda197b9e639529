"""Kinematics of the two-leg Mecanum robot (paper Sec. III; design paper arXiv:2203.00337).

Conventions (REP 103):
  q = [x, y, theta, phi1, phi2]: base pose in the world frame and the two leg joints.
  u = [omega1..omega4, phi1_dot, phi2_dot]: wheel rates at the wheel and leg rates (rad/s).
  Base frame b at the centre of the base link, x_b from joint 1 to joint 2. A leg at angle phi
  points along d(phi) = (-sin phi, cos phi) (phi = 0: both legs along +y_b, the U shape); each
  wheel on it rolls along e(phi) = (cos phi, sin phi) and its axle lies along d(phi).

Eq. (1): u = A(q) q_dot with A = [D_w; 0 I]. Row i of D_w is the Mecanum relation
omega_i = (v_roll + tan(gamma_i) v_axle) / r applied to the velocity of wheel centre i in b:
R(theta)^T [x_dot, y_dot] + theta_dot z x p_i + dp_i/dphi phi_dot, with dp_i/dphi = -L_i e(phi).
Eq. (2): q_dot = A^+ u (A has full column rank, so A^+ = (A^T A)^-1 A^T).
All of it but A^+ is one matrix product per q: the linear map of geometry.py.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.linalg.lapack import dposv

from mirrax_control.geometry import features, kinematic_map
from mirrax_control.model import RobotModel


def rotation(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array(((c, -s), (s, c)))


def _outputs(model: RobotModel, q: np.ndarray) -> list[np.ndarray]:
    """Every KinematicState field but q and A^+, in order, from the linear map of geometry.py."""
    kin = kinematic_map(model)
    return kin.split(kin.matrix @ features(q))


def _named(model: RobotModel, q: np.ndarray) -> dict[str, np.ndarray]:
    return dict(zip(kinematic_map(model).names, _outputs(model, q)))


def wheel_positions(model: RobotModel, phi: np.ndarray) -> np.ndarray:
    """Wheel centres in b, (4, 2)."""
    return _named(model, np.array([0.0, 0.0, 0.0, *phi]))["wheels"]


def wheel_position_jacobian(model: RobotModel, phi: np.ndarray) -> np.ndarray:
    """d p_i / d phi in b, (4, 2, 2): [wheel, coordinate, leg]."""
    return _named(model, np.array([0.0, 0.0, 0.0, *phi]))["wheels_jac"]


def center_of_mass(model: RobotModel, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """CoM in b (2,) and its Jacobian with respect to phi (2, 2)."""
    out = _named(model, np.array([0.0, 0.0, 0.0, *phi]))
    return out["com"], out["com_jac"]


def actuation_matrix(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """A(q) of Eq. (1), (6, 5)."""
    return _named(model, q)["a"]


def pseudo_inverse(a: np.ndarray) -> np.ndarray:
    """A^+ of Eq. (2) for a full-column-rank A, (5, 6): (A^T A)^-1 A^T by Cholesky (LAPACK dposv,
    without numpy.linalg's per-call overhead, a third of the cost at this size)."""
    _, a_pinv, info = dposv(a.T @ a, a.T)
    return a_pinv if info == 0 else np.linalg.pinv(a)


def configuration_rate(model: RobotModel, q: np.ndarray, u: np.ndarray) -> np.ndarray:
    """q_dot = A^+ u (Eq. 2)."""
    return pseudo_inverse(actuation_matrix(model, q)) @ np.asarray(u, dtype=float)


def actuated_rate(model: RobotModel, q: np.ndarray, wheels: np.ndarray, legs: np.ndarray) -> np.ndarray:
    """q_dot of a robot whose legs move at `legs` (rad/s) and whose base moves at the rate that
    best fits the wheel rates `wheels`: least squares of the wheel rows of Eq. (1). For a feasible
    u = [wheels, legs] it is configuration_rate(model, q, u); for an infeasible one (the legs
    stopped at their target while the wheels turn on) the legs keep their rates, as servos do."""
    a = actuation_matrix(model, q)
    wheel_base = a[:4, :3]  # full column rank: the normal equations (a fifth of lstsq's cost)
    base = np.linalg.solve(wheel_base.T @ wheel_base, wheel_base.T @ (wheels - a[:4, 3:5] @ legs))
    return np.concatenate([base, legs])


def circle_positions(model: RobotModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Collision circle centres in the world frame (n_c, 2) and their Jacobians J_c (n_c, 2, 5)."""
    out = _named(model, q)
    return out["circles"], out["circles_jac"]


class KinematicState(NamedTuple):  # a tuple: built every step, at a third of a dataclass's cost
    """Everything the constraints need at one q, computed once per control step."""

    q: np.ndarray
    a: np.ndarray            # A(q), (6, 5)
    wheels: np.ndarray       # wheel centres in b, (4, 2)
    wheels_jac: np.ndarray   # (4, 2, 2) with respect to phi
    com: np.ndarray          # CoM in b, (2,)
    com_jac: np.ndarray      # (2, 2) with respect to phi
    circles: np.ndarray      # collision circle centres in the world, (n_c, 2)
    circles_jac: np.ndarray  # J_c, (n_c, 2, 5)
    a_pinv: np.ndarray       # A^+, (5, 6)


def evaluate(model: RobotModel, q: np.ndarray) -> KinematicState:
    q = np.asarray(q, dtype=float)
    out = _outputs(model, q)  # in the order of the fields above
    return KinematicState(q, *out, pseudo_inverse(out[0]))

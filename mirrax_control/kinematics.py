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
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mirrax_control.model import RobotModel

_WHEELS = np.arange(4)


def rotation(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array(((c, -s), (s, c)))


def _legs(phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """d and e of the two legs, (2, 2) each (row = leg): the trigonometry, once per q."""
    c1, s1, c2, s2 = math.cos(phi[0]), math.sin(phi[0]), math.cos(phi[1]), math.sin(phi[1])
    return np.array(((-s1, c1), (-s2, c2))), np.array(((c1, s1), (c2, s2)))


def _wheels(model: RobotModel, d_leg: np.ndarray) -> np.ndarray:
    return model.wheel_joint + model.wheel_distance[:, None] * d_leg[model.wheel_leg]


def _wheels_jac(model: RobotModel, e_leg: np.ndarray) -> np.ndarray:
    jac = np.zeros((4, 2, 2))
    jac[_WHEELS, :, model.wheel_leg] = -model.wheel_distance[:, None] * e_leg[model.wheel_leg]
    return jac


def _com(model: RobotModel, d_leg: np.ndarray, e_leg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # Per leg, the first mass moment of its link and wheels along the leg; the joints' part is fixed.
    com = model.leg_moment @ d_leg / model.total_mass
    com[0] += model.joint_moment_x
    return com, (-model.leg_moment / model.total_mass)[:, None].T * e_leg.T


def _actuation(model: RobotModel, theta: float, d_leg: np.ndarray, e_leg: np.ndarray,
               wheels: np.ndarray) -> np.ndarray:
    leg = model.wheel_leg
    d = d_leg[leg]
    n = (e_leg[leg] + model.tan_roller[:, None] * d) / model.wheel_radius  # omega_i = n_i . v_i
    a = model.actuation_template.copy()  # leg columns and the identity rows are constant
    a[:4, 0:2] = n @ rotation(theta).T  # n_i^T R^T: body-frame velocity of the base
    a[:4, 2] = n[:, 1] * wheels[:, 0] - n[:, 0] * wheels[:, 1]  # n_i . (z x p_i)
    return a


def _circles(model: RobotModel, q: np.ndarray, d_leg: np.ndarray,
             e_leg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    leg = model.circle_leg_index
    reach = model.circle_reach[:, None]
    rot = rotation(q[2])
    world = q[:2] + (model.circle_anchor + reach * d_leg[leg]) @ rot.T
    jac = model.circle_jac_template.copy()  # the identity in x, y
    jac[:, 0, 2] = q[1] - world[:, 1]  # R (z x c_b) = z x (R c_b)
    jac[:, 1, 2] = world[:, 0] - q[0]
    jac[model.circle_index, :, 3 + leg] = (-reach * e_leg[leg]) @ rot.T  # zero for base circles
    return world, jac


def wheel_positions(model: RobotModel, phi: np.ndarray) -> np.ndarray:
    """Wheel centres in b, (4, 2)."""
    return _wheels(model, _legs(phi)[0])


def wheel_position_jacobian(model: RobotModel, phi: np.ndarray) -> np.ndarray:
    """d p_i / d phi in b, (4, 2, 2): [wheel, coordinate, leg]."""
    return _wheels_jac(model, _legs(phi)[1])


def center_of_mass(model: RobotModel, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """CoM in b (2,) and its Jacobian with respect to phi (2, 2)."""
    return _com(model, *_legs(phi))


def actuation_matrix(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """A(q) of Eq. (1), (6, 5)."""
    d_leg, e_leg = _legs(q[3:5])
    return _actuation(model, q[2], d_leg, e_leg, _wheels(model, d_leg))


def pseudo_inverse(a: np.ndarray) -> np.ndarray:
    """A^+ of Eq. (2) for a full-column-rank A, (5, 6)."""
    return np.linalg.solve(a.T @ a, a.T)


def configuration_rate(model: RobotModel, q: np.ndarray, u: np.ndarray) -> np.ndarray:
    """q_dot = A^+ u (Eq. 2)."""
    return pseudo_inverse(actuation_matrix(model, q)) @ np.asarray(u, dtype=float)


def circle_positions(model: RobotModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Collision circle centres in the world frame (n_c, 2) and their Jacobians J_c (n_c, 2, 5)."""
    q = np.asarray(q, dtype=float)
    return _circles(model, q, *_legs(q[3:5]))


@dataclass(frozen=True)
class KinematicState:
    """Everything the constraints need at one q, computed once per control step."""

    q: np.ndarray
    a: np.ndarray            # A(q), (6, 5)
    a_pinv: np.ndarray       # A^+, (5, 6)
    wheels: np.ndarray       # wheel centres in b, (4, 2)
    wheels_jac: np.ndarray   # (4, 2, 2) with respect to phi
    com: np.ndarray          # CoM in b, (2,)
    com_jac: np.ndarray      # (2, 2) with respect to phi
    circles: np.ndarray      # collision circle centres in the world, (n_c, 2)
    circles_jac: np.ndarray  # J_c, (n_c, 2, 5)


def evaluate(model: RobotModel, q: np.ndarray) -> KinematicState:
    q = np.asarray(q, dtype=float)
    d_leg, e_leg = _legs(q[3:5])
    wheels = _wheels(model, d_leg)
    a = _actuation(model, q[2], d_leg, e_leg, wheels)
    com, com_jac = _com(model, d_leg, e_leg)
    circles, circles_jac = _circles(model, q, d_leg, e_leg)
    return KinematicState(q=q, a=a, a_pinv=pseudo_inverse(a), wheels=wheels,
                          wheels_jac=_wheels_jac(model, e_leg), com=com, com_jac=com_jac,
                          circles=circles, circles_jac=circles_jac)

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

from dataclasses import dataclass

import numpy as np

from mirrax_control.model import RobotModel


def leg_direction(phi: np.ndarray) -> np.ndarray:
    """d(phi), shape (..., 2)."""
    return np.stack([-np.sin(phi), np.cos(phi)], axis=-1)


def rolling_direction(phi: np.ndarray) -> np.ndarray:
    """e(phi) = -d'(phi), shape (..., 2)."""
    return np.stack([np.cos(phi), np.sin(phi)], axis=-1)


def rotation(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def wheel_positions(model: RobotModel, phi: np.ndarray) -> np.ndarray:
    """Wheel centres in b, (4, 2)."""
    joints = np.stack([model.joint_x, np.zeros(2)], axis=-1)
    leg = model.wheel_leg
    return joints[leg] + model.wheel_distance[:, None] * leg_direction(np.asarray(phi)[leg])


def wheel_position_jacobian(model: RobotModel, phi: np.ndarray) -> np.ndarray:
    """d p_i / d phi in b, (4, 2, 2): [wheel, coordinate, leg]."""
    jac = np.zeros((4, 2, 2))
    leg = model.wheel_leg
    jac[np.arange(4), :, leg] = -model.wheel_distance[:, None] * rolling_direction(np.asarray(phi)[leg])
    return jac


def center_of_mass(model: RobotModel, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """CoM in b (2,) and its Jacobian with respect to phi (2, 2)."""
    phi = np.asarray(phi, dtype=float)
    joints = np.stack([model.joint_x, np.zeros(2)], axis=-1)
    links = joints + model.leg_com_distance * leg_direction(phi)
    wheels = wheel_positions(model, phi)
    com = (model.leg_mass * links.sum(axis=0) + model.wheel_mass * wheels.sum(axis=0))
    link_jac = -model.leg_com_distance * rolling_direction(phi).T  # column j: d link_j / d phi_j
    jac = model.leg_mass * link_jac + model.wheel_mass * wheel_position_jacobian(model, phi).sum(axis=0)
    return com / model.total_mass, jac / model.total_mass


def actuation_matrix(model: RobotModel, q: np.ndarray) -> np.ndarray:
    """A(q) of Eq. (1), (6, 5)."""
    q = np.asarray(q, dtype=float)
    phi = q[3:5]
    p = wheel_positions(model, phi)
    e = rolling_direction(phi[model.wheel_leg])
    d = leg_direction(phi[model.wheel_leg])
    n = (e + np.tan(model.roller_angle)[:, None] * d) / model.wheel_radius  # omega_i = n_i . v_i
    a = np.zeros((6, 5))
    a[:4, 0:2] = n @ rotation(q[2]).T
    a[:4, 2] = n[:, 0] * -p[:, 1] + n[:, 1] * p[:, 0]  # n_i . (z x p_i)
    a[np.arange(4), 3 + model.wheel_leg] = -model.wheel_distance / model.wheel_radius
    a[4, 3] = a[5, 4] = 1.0
    return a


def pseudo_inverse(a: np.ndarray) -> np.ndarray:
    """A^+ of Eq. (2) for a full-column-rank A, (5, 6)."""
    return np.linalg.solve(a.T @ a, a.T)


def configuration_rate(model: RobotModel, q: np.ndarray, u: np.ndarray) -> np.ndarray:
    """q_dot = A^+ u (Eq. 2)."""
    return pseudo_inverse(actuation_matrix(model, q)) @ np.asarray(u, dtype=float)


def circle_positions(model: RobotModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Collision circle centres in the world frame (n_c, 2) and their Jacobians J_c (n_c, 2, 5)."""
    q = np.asarray(q, dtype=float)
    phi = q[3:5]
    leg = model.circle_leg
    on_leg = leg >= 0
    local = np.zeros((len(leg), 2))
    local[~on_leg, 0] = model.circle_offset[~on_leg]
    legs = leg[on_leg]
    local[on_leg] = (np.stack([model.joint_x[legs], np.zeros(len(legs))], axis=-1)
                     + model.circle_offset[on_leg, None] * leg_direction(phi[legs]))
    rot = rotation(q[2])
    world = q[:2] + local @ rot.T
    jac = np.zeros((len(leg), 2, 5))
    jac[:, 0, 0] = jac[:, 1, 1] = 1.0
    jac[:, :, 2] = np.stack([-local[:, 1], local[:, 0]], axis=-1) @ rot.T  # R (z x c_b)
    dlocal = -model.circle_offset[on_leg, None] * rolling_direction(phi[legs])
    jac[np.flatnonzero(on_leg), :, 3 + legs] = dlocal @ rot.T
    return world, jac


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
    com, com_jac = center_of_mass(model, q[3:5])
    circles, circles_jac = circle_positions(model, q)
    a = actuation_matrix(model, q)
    return KinematicState(
        q=q, a=a, a_pinv=pseudo_inverse(a),
        wheels=wheel_positions(model, q[3:5]), wheels_jac=wheel_position_jacobian(model, q[3:5]),
        com=com, com_jac=com_jac, circles=circles, circles_jac=circles_jac)

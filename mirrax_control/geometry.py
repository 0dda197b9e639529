"""The kinematics of kinematics.py as one linear map of 17 features of q.

Every body-frame point of the robot is a fixed anchor plus a reach along its leg's direction
d(phi) = (-sin phi, cos phi). Its position, its derivative with respect to its leg angle
(-reach e(phi), e = (cos phi, sin phi)), the CoM, the Mecanum rows n_i = (e + tan(gamma_i) d) / r
and n_i . (z x p_i) = (sin phi j_x - cos phi j_y + tan(gamma_i) (cos phi j_x + sin phi j_y) - L_i) / r
(wheel i at j + L_i d) are therefore linear in f = [1, cos phi1, sin phi1, cos phi2, sin phi2].
Rotated into the world frame they are linear in [f, cos(theta) f, sin(theta) f], and the world
positions add [x, y]. So with the features
  F(q) = [f, cos(theta) f, sin(theta) f, x, y]   (17,)
A(q), the wheel, CoM and circle positions and all their Jacobians are `matrix` @ F(q): one
matrix product per control step, whatever the number of circles.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from mirrax_control.model import RobotModel

N_F = 5            # f
N_FEATURES = 17    # F
_X, _Y = 15, 16    # x and y in F


def features(q: np.ndarray) -> np.ndarray:
    """F(q), (17,)."""
    x, y, theta, phi1, phi2 = q.tolist()
    c1, s1, c2, s2 = math.cos(phi1), math.sin(phi1), math.cos(phi2), math.sin(phi2)
    c, s = math.cos(theta), math.sin(theta)
    return np.array((1.0, c1, s1, c2, s2, c, c * c1, c * s1, c * c2, c * s2,
                     s, s * c1, s * s1, s * c2, s * s2, x, y))


def features_many(q: np.ndarray) -> np.ndarray:
    """F(q) of every row of q (N, 5), (N, 17): the batched form of `features`."""
    x, y, theta, phi1, phi2 = np.asarray(q, dtype=float).T
    c1, s1, c2, s2 = np.cos(phi1), np.sin(phi1), np.cos(phi2), np.sin(phi2)
    c, s = np.cos(theta), np.sin(theta)
    one = np.ones_like(x)
    return np.stack((one, c1, s1, c2, s2, c, c * c1, c * s1, c * c2, c * s2,
                     s, s * c1, s * s1, s * c2, s * s2, x, y), axis=1)


def _cos(leg: int) -> int:
    return 1 + 2 * leg  # index of cos(phi_leg) in f


def _sin(leg: int) -> int:
    return 2 + 2 * leg


def _on_leg(anchor: np.ndarray, leg: np.ndarray, reach: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(2, k, 5) f-coefficients of anchor + reach d(phi_leg) and of its derivative -reach e(phi_leg)."""
    k = len(leg)
    pos, dphi = np.zeros((2, k, N_F)), np.zeros((2, k, N_F))
    for j in range(k):
        c, s = _cos(int(leg[j])), _sin(int(leg[j]))
        pos[:, j, 0] = anchor[j]
        pos[0, j, s], pos[1, j, c] = -reach[j], reach[j]
        dphi[0, j, c], dphi[1, j, s] = -reach[j], -reach[j]
    return pos, dphi


def _mecanum(model: RobotModel) -> tuple[np.ndarray, np.ndarray]:
    """(2, 4, 5) f-coefficients of n_i and (4, 5) of n_i . (z x p_i), as in the docstring."""
    n, yaw = np.zeros((2, 4, N_F)), np.zeros((4, N_F))
    for i, leg in enumerate(model.wheel_leg.tolist()):
        c, s, t = _cos(leg), _sin(leg), float(model.tan_roller[i])
        jx, jy = model.wheel_joint[i]
        n[0, i, c], n[0, i, s] = 1.0, -t
        n[1, i, s], n[1, i, c] = 1.0, t
        yaw[i, 0], yaw[i, c], yaw[i, s] = -model.wheel_distance[i], t * jx - jy, jx + t * jy
    return n / model.wheel_radius, yaw / model.wheel_radius


def _body(coef: np.ndarray) -> np.ndarray:
    """F-coefficients (..., 17) of a body-frame quantity with f-coefficients (..., 5)."""
    out = np.zeros((*coef.shape[:-1], N_FEATURES))
    out[..., :N_F] = coef
    return out


def _world(coef: np.ndarray) -> np.ndarray:
    """F-coefficients (2, ..., 17) of R(theta) v for a body-frame vector v with (2, ..., 5)."""
    out = np.zeros((*coef.shape[:-1], N_FEATURES))
    out[0, ..., N_F:2 * N_F], out[0, ..., 2 * N_F:3 * N_F] = coef[0], -coef[1]  # c v_x - s v_y
    out[1, ..., N_F:2 * N_F], out[1, ..., 2 * N_F:3 * N_F] = coef[1], coef[0]   # s v_x + c v_y
    return out


@dataclass(frozen=True)
class KinematicMap:
    """matrix (K, 17) @ F(q): every output of kinematics.evaluate but A^+, flattened in turn."""

    matrix: np.ndarray
    names: tuple[str, ...]                   # the outputs, in the order of the matrix's rows
    cuts: tuple[tuple[int, int, tuple[int, ...]], ...]  # (start, stop, shape) of each

    def split(self, values: np.ndarray) -> list[np.ndarray]:
        """matrix @ F, cut into the outputs (views), in the order of `names`."""
        return [values[start:stop].reshape(shape) for start, stop, shape in self.cuts]


def kinematic_map(model: RobotModel) -> KinematicMap:
    """A(q) and every position and Jacobian of `model` as one linear map, built once per model
    (kept in model.derived)."""
    built = model.derived.get("kinematic_map")
    if built is None:
        built = model.derived["kinematic_map"] = _build(model)
    return built


def _build(model: RobotModel) -> KinematicMap:
    wheels, wheels_dphi = _on_leg(model.wheel_joint, model.wheel_leg, model.wheel_distance)
    circles, circles_dphi = _on_leg(model.circle_anchor, model.circle_leg_index, model.circle_reach)
    moment = model.leg_moment / model.total_mass  # CoM = (joint_moment_x, 0) + sum_l moment_l d_l
    com, com_dphi = _on_leg(np.zeros((2, 2)), np.arange(2), moment)
    com = com.sum(axis=1)
    com[0, 0] = model.joint_moment_x
    n, yaw = _mecanum(model)
    n_c = len(model.circle_leg)

    a = _body(model.actuation_template[..., None] * np.eye(N_F)[0])  # constant part
    a[:4, 0], a[:4, 1] = _world(n)       # n_i^T R^T: body-frame velocity of the base
    a[:4, 2] = _body(yaw)                # n_i . (z x p_i)
    offset = _world(circles)             # R c_b, (2, n_c, 17)
    world = np.moveaxis(offset, 0, 1).copy()
    world[:, 0, _X] = world[:, 1, _Y] = 1.0
    jac = np.zeros((n_c, 2, 5, N_FEATURES))
    jac[:, 0, 0, 0] = jac[:, 1, 1, 0] = 1.0
    jac[:, 0, 2], jac[:, 1, 2] = -offset[1], offset[0]  # R (z x c_b) = z x (R c_b)
    on_leg = model.circle_leg >= 0
    jac[on_leg, :, 3 + model.circle_leg[on_leg]] = np.moveaxis(_world(circles_dphi), 0, 1)[on_leg]
    wheels_jac = np.zeros((4, 2, 2, N_FEATURES))
    wheels_jac[np.arange(4), :, model.wheel_leg] = np.moveaxis(_body(wheels_dphi), 0, 1)
    parts = {"a": a, "wheels": np.moveaxis(_body(wheels), 0, 1), "wheels_jac": wheels_jac,
             "com": _body(com), "com_jac": _body(com_dphi), "circles": world,
             "circles_jac": jac}
    matrix = np.concatenate([p.reshape(-1, N_FEATURES) for p in parts.values()])
    matrix.setflags(write=False)
    ends = np.cumsum([math.prod(p.shape[:-1]) for p in parts.values()]).tolist()
    cuts = tuple((start, stop, p.shape[:-1]) for start, stop, p in zip([0, *ends], ends, parts.values()))
    return KinematicMap(matrix, tuple(parts), cuts)

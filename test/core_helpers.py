"""Shared helpers for the core tests: the packaged model and parameters, seeded sampling,
central finite differences, and re-derivations of the geometry written from
doc robot-model.md (not from the code under test), used as independent references."""
from __future__ import annotations

from collections.abc import Callable

import numpy as np
import osqp
import scipy.sparse as sp
from scipy.spatial import ConvexHull

from mirrax_control import kinematics as kin
from mirrax_control.config import read_parameters
from mirrax_control.constraints import build_families
from mirrax_control.model import RobotModel, load_model
from mirrax_control.params import ControllerParams, load_params

FLAT = read_parameters()
MODEL = load_model()
PARAMS = load_params()
DEG = np.pi / 180.0


def q_of(phi1_deg: float, phi2_deg: float, x: float = 0.0, y: float = 0.0,
         theta: float = 0.0) -> np.ndarray:
    return np.array([x, y, theta, phi1_deg * DEG, phi2_deg * DEG])


def random_q(rng: np.random.Generator, model: RobotModel = MODEL, margin: float = 0.02) -> np.ndarray:
    """A configuration with the legs strictly inside the joint limits."""
    phi = rng.uniform(model.joint_lower + margin, model.joint_upper - margin)
    return np.concatenate([rng.uniform(-1.0, 1.0, 2), [rng.uniform(-np.pi, np.pi)], phi])


def central_diff(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """d f / d x by central differences, shape f(x).shape + (len(x),)."""
    cols = []
    for j in range(len(x)):
        dx = np.zeros(len(x))
        dx[j] = eps
        cols.append((np.asarray(f(x + dx)) - np.asarray(f(x - dx))) / (2 * eps))
    return np.stack(cols, axis=-1)


def rot(theta: float) -> np.ndarray:
    return np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])


def leg_dir(phi: float) -> np.ndarray:
    """Leg direction in b: phi = 0 along +y_b, phi = +90 deg along -x_b (robot-model.md)."""
    return np.array([-np.sin(phi), np.cos(phi)])


def wheel_centres(phi: np.ndarray, flat: dict = FLAT) -> np.ndarray:
    """Wheel centres in b, straight from the parameter file: joint + distance * d(phi_leg)."""
    out = []
    for leg, dist in zip(flat["robot.wheel_leg"], flat["robot.wheel_distance"], strict=True):
        joint = np.array([flat["robot.joint_x"][leg - 1], 0.0])
        out.append(joint + dist * leg_dir(phi[leg - 1]))
    return np.array(out)


def com(phi: np.ndarray, flat: dict = FLAT) -> np.ndarray:
    """CoM in b: base at the origin, each link at its CoM along the leg, wheels at their centres."""
    moment = np.zeros(2)
    mass = flat["robot.base_mass"]
    for leg in (0, 1):
        joint = np.array([flat["robot.joint_x"][leg], 0.0])
        moment += flat["robot.leg_mass"] * (joint + flat["robot.leg_com_distance"] * leg_dir(phi[leg]))
        mass += flat["robot.leg_mass"]
    for p in wheel_centres(phi, flat):
        moment += flat["robot.wheel_mass"] * p
        mass += flat["robot.wheel_mass"]
    return moment / mass


def circle_centres(q: np.ndarray, flat: dict = FLAT) -> np.ndarray:
    """World centres of the collision circles, in the model's order: base, leg 1, leg 2."""
    local = [np.array([x, 0.0]) for x in flat["robot.base_circle_x"]]
    for leg in (0, 1):
        joint = np.array([flat["robot.joint_x"][leg], 0.0])
        local += [joint + s * leg_dir(q[3 + leg]) for s in flat["robot.leg_circle_distance"]]
    return q[:2] + np.array(local) @ rot(q[2]).T


def circle_radii(flat: dict = FLAT) -> np.ndarray:
    return np.array(list(flat["robot.base_circle_radius"]) + 2 * list(flat["robot.leg_circle_radius"]))


def mecanum_rate(v_b: np.ndarray, phi_leg: float, gamma: float, radius: float) -> float:
    """omega = (v_roll + tan(gamma) v_axle) / r; rolling e = (cos, sin), axle along the leg."""
    e = np.array([np.cos(phi_leg), np.sin(phi_leg)])
    return (v_b @ e + np.tan(gamma) * (v_b @ leg_dir(phi_leg))) / radius


def actuation_by_differences(q: np.ndarray, flat: dict = FLAT, eps: float = 1e-6) -> np.ndarray:
    """A(q) from first principles: each wheel centre's world velocity (finite differences of its
    world position), rotated into b and split by the Mecanum relation; legs rows [0 I]."""
    def world_wheels(qq: np.ndarray) -> np.ndarray:
        return qq[:2] + wheel_centres(qq[3:5], flat) @ rot(qq[2]).T

    dp = central_diff(world_wheels, q, eps)  # (4, 2, 5)
    a = np.zeros((6, 5))
    for i, leg in enumerate(flat["robot.wheel_leg"]):
        for j in range(5):
            v_b = rot(q[2]).T @ dp[i, :, j]
            a[i, j] = mecanum_rate(v_b, q[2 + leg], flat["robot.roller_angle"][i],
                                   flat["robot.wheel_radius"])
    a[4, 3] = a[5, 4] = 1.0
    return a


def hull_margins(points: np.ndarray, c: np.ndarray, margin: float) -> np.ndarray:
    """margin - (distance of c inside each hull facet), from scipy's Qhull (sorted)."""
    h = ConvexHull(points)
    normals, offsets = h.equations[:, :2], h.equations[:, 2]  # n . x + off <= 0 inside, |n| = 1
    return np.sort(margin + normals @ c + offsets)


def wrap(angle: float) -> float:
    """To (-pi, pi] via the complex argument."""
    return float(np.angle(np.exp(1j * angle)))


def paper_qp(model: RobotModel, params: ControllerParams, q: np.ndarray, q_goal: np.ndarray,
             obstacles: np.ndarray) -> np.ndarray:
    """u of the paper's 6-variable QP, Eq. (4): min ||A^+ u + eta q~||^2 + lambda ||u||^2
    s.t. (I - A A^+) u = 0 (Eq. 7), -u_lim <= u <= u_lim (Eq. 9), the joint rows B u of Eq. (13),
    and the collision and balance rows (unculled) mapped to u through A^+ (Eq. 18, 20)."""
    a = kin.actuation_matrix(model, q)
    a_pinv = np.linalg.pinv(a)
    err = q - q_goal
    err[2] = wrap(err[2])
    p = 2.0 * (a_pinv.T @ a_pinv + params.damping * np.eye(6))
    lin = 2.0 * params.eta * a_pinv.T @ err
    eye = np.eye(6)
    b = eye[4:]
    phi = q[3:5]
    # Eq. (7): I - A A^+ is the projector n n' onto range(A)'s normal n (A is 6 x 5 of rank 5);
    # pass its rank-1 factor, an equivalent, well-posed equality n' u = 0.
    projector = eye - a @ a_pinv
    w, vecs = np.linalg.eigh(projector)
    n = vecs[:, -1]
    assert np.allclose(np.outer(n, n), projector, atol=1e-10) and np.allclose(w[:-1], 0, atol=1e-10)
    rows = [n[None], eye, b]
    lo = [np.zeros(1), -params.u_lim, params.eta_joint * (model.joint_lower - phi)]
    hi = [np.zeros(1), params.u_lim, params.eta_joint * (model.joint_upper - phi)]
    state = kin.evaluate(model, q)
    for family in build_families(model, params.replace(cull_obstacles=False)):
        if family.name in ("collision", "balance"):
            r = family.rows(state, obstacles)
            rows.append(r.g @ a_pinv)
            lo.append(np.maximum(r.lower, -1e30))
            hi.append(np.minimum(r.upper, 1e30))
    g = np.vstack(rows)
    solver = osqp.OSQP()
    solver.setup(sp.csc_matrix(np.triu(p)), lin, sp.csc_matrix(g), np.concatenate(lo),
                 np.concatenate(hi), verbose=False, eps_abs=1e-10, eps_rel=1e-10, max_iter=100000,
                 polishing=True, polish_refine_iter=10, adaptive_rho=False)
    result = solver.solve(raise_error=False)
    assert result.info.status_val == osqp.SolverStatus.OSQP_SOLVED, result.info.status
    return np.asarray(result.x)

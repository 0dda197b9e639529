"""Shared helpers for the core tests: the packaged model and parameters, seeded sampling,
central finite differences, and re-derivations of the geometry written from
doc robot-model.md (not from the code under test), used as independent references."""
from __future__ import annotations

from collections.abc import Callable

import numpy as np
import osqp
import scipy.sparse as sp
from scipy.spatial import ConvexHull

from mirrax_control.config import read_parameters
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


def circle_jacobians(q: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """J_c_i = d p_c_i / d q of every circle, (n_c, 2, 5), by central differences of circle_centres."""
    return central_diff(circle_centres, q, eps)


def collision_rows(params: ControllerParams, q: np.ndarray, obstacles: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. (14)-(17) for every circle-obstacle pair (no culling), written from the paper:
    d = r_i + r_j (+ margin), h = d^2 - |p_obs - p_c|^2, 2 (p_obs - p_c)' J_c q_dot <= -eta_c h.
    Returns the coefficients on q_dot (k, 5), the upper bounds (k,) and h (k,)."""
    centres, radii, jac = circle_centres(q), circle_radii(), circle_jacobians(q)
    g, upper, h = [], [], []
    for i in range(len(centres)):
        for x, y, r in obstacles:
            diff = np.array([x, y]) - centres[i]
            d = radii[i] + r + params.collision_margin
            h.append(d * d - diff @ diff)
            g.append(2.0 * diff @ jac[i])
            upper.append(-params.eta_collision * h[-1])
    return np.array(g).reshape(-1, 5), np.array(upper), np.array(h)


def support_line_h(phi: np.ndarray, wheel: int, side: float, margin: float) -> float:
    """Eq. (19) through one wheel, h = alpha [0 1](p_w - p_com) + d_b with alpha = -side (the side
    of x_b where the support polygon lies, README 'Balance rule')."""
    return margin - side * (com(phi)[1] - wheel_centres(phi)[wheel, 1])


def support_line_rows(params: ControllerParams, q: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[int]]:
    """The support_line rows by the README's rule: the wheel nearest x_b (ties: the smaller h),
    on the CoM's side; and the wheels within one control step of becoming nearest, with the side
    flipped for a wheel across x_b, whose rows only keep their h from growing; each row over the
    period (over_period_by_hand). Coefficients on (q_dot, t) (k, 7) from central
    differences of support_line_h, upper bounds, h, and the k wheel indices."""
    phi, d_b, eta = q[3:5], params.balance_margin, params.eta_balance
    y = wheel_centres(phi)[:, 1]
    side = 1.0 if com(phi)[1] >= 0 else -1.0
    reach = params.dt * max(params.u_lim[4:]) * np.array(FLAT["robot.wheel_distance"])
    band = reach + reach.min()  # the gap |y_i| - |y_w| closes at most at (L_i + L_w) phi_dot_max
    nearest = np.abs(y).min()
    ties = [i for i in range(4) if abs(y[i]) - nearest <= 1e-9]
    w = min(ties, key=lambda i: support_line_h(phi, i, side, d_b))
    wheels = [w] + [i for i in range(4) if i != w and abs(y[i]) - nearest <= band[i]]
    g, upper, h, curv = [], [], [], []
    for i in wheels:
        s = side if (y[i] >= 0) == (y[w] >= 0) else -side
        h.append(support_line_h(phi, i, s, d_b))
        g.append(np.r_[0.0, 0.0, 0.0, central_diff(lambda p, i=i, s=s: support_line_h(p, i, s, d_b), phi)])
        upper.append(-eta * (h[-1] if i == w else min(h[-1], 0.0)))
        # |d^2 h / d phi_j^2| is largest where cos(phi_j) = 1 (h is linear in the cos(phi_j)):
        # a second difference there, times the leg's turn in one period.
        curv.append([abs(second_diff(lambda x, i=i, s=s, j=j: support_line_h(
            np.where(np.arange(2) == j, x, phi), i, s, d_b), 0.0)) * params.dt * params.u_lim[4 + j]
            for j in (0, 1)])
    g, upper, h = over_period_by_hand(np.array(g), np.array(upper), np.array(h), np.array(curv))
    return g, upper, h, wheels


def support_polygon_rows(params: ControllerParams, q: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One row per facet of scipy's hull of the wheel centres: h = d_b - (CoM's distance inside),
    J_e q_dot <= -eta_b h_e (Eq. 20), gradients by central differences with the facet held; each
    row over the period (over_period_by_hand)."""
    def facet_h(phi: np.ndarray, a: int, b: int, inside: np.ndarray) -> float:
        p, c = wheel_centres(phi), com(phi)
        t = p[b] - p[a]
        normal = np.array([-t[1], t[0]]) / np.linalg.norm(t)
        normal *= np.sign(normal @ (inside - p[a]))  # towards the hull's interior
        return params.balance_margin - normal @ (c - p[a])

    phi = q[3:5]
    points = wheel_centres(phi)
    hull = ConvexHull(points)
    inside = points[hull.vertices].mean(axis=0)
    g, upper, h, curv = [], [], [], []
    for a, b in hull.simplices:
        h.append(facet_h(phi, a, b, inside))
        g.append(np.r_[0.0, 0.0, 0.0, central_diff(lambda p, a=a, b=b: facet_h(p, a, b, inside), phi)])
        upper.append(-params.eta_balance * h[-1])
        # n.(c - p_a) = n.(c - p_b): the mean of the bounds from either end
        curv.append(0.5 * (np.array(facet_curvature_by_hand(params, phi, a, b))
                           + facet_curvature_by_hand(params, phi, b, a)))
    return over_period_by_hand(np.array(g), np.array(upper), np.array(h), np.array(curv))


def second_diff(f: Callable[[float], float], x: float, eps: float = 1e-4) -> float:
    return (f(x + eps) - 2.0 * f(x) + f(x - eps)) / eps**2


def over_period_by_hand(g: np.ndarray, upper: np.ndarray, h: np.ndarray, curv: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """constraints/balance_period.py: each row J w + 1/2 sum_j k_j |w_j| <= upper as one row on
    x = (q_dot, t), t_j >= |w_j|: J on q_dot, 1/2 k_j on t_j."""
    return np.array([np.r_[row, 0.5 * k[0], 0.5 * k[1]] for row, k in zip(g, curv)]).reshape(-1, 7), upper, h


def sign_rows_by_hand(g: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows J w + 1/2 k.t <= upper on (q_dot, t) (k, 7) without t: J w + 1/2 sum_j k_j |w_j| <=
    upper as the four rows J + 1/2 (s_1 k_1, s_2 k_2) on q_dot (4k, 5), one per sign pair (max_s
    s.x = |x|): the same set of q_dot."""
    out = [row[:5] + np.r_[0.0, 0.0, 0.0, s1 * row[5], s2 * row[6]]
           for row in g for s1, s2 in ((1, 1), (1, -1), (-1, 1), (-1, -1))]
    return np.array(out).reshape(-1, 5), np.repeat(upper, 4)


def facet_curvature_by_hand(params: ControllerParams, phi: np.ndarray, a: int, b: int) -> list[float]:
    """The bound on |d^2 h_e / ds^2| per |phi_j| turned that balance_period.py states (h_e =
    d_b - n.(c - p_a) of the facet p_a p_b), written again with the geometry from the parameter
    file; that it bounds the exact h is test_balance_period's check."""
    leg = [i - 1 for i in FLAT["robot.wheel_leg"]]
    dist = FLAT["robot.wheel_distance"]
    mass = FLAT["robot.base_mass"] + 2 * FLAT["robot.leg_mass"] + 4 * FLAT["robot.wheel_mass"]
    mu = [(FLAT["robot.leg_mass"] * FLAT["robot.leg_com_distance"]
           + FLAT["robot.wheel_mass"] * sum(d for i, d in enumerate(dist) if leg[i] == j)) / mass for j in (0, 1)]
    reach = [params.dt * params.u_lim[4 + j] for j in (0, 1)]
    alpha = [dist[a] * (leg[a] == j) + dist[b] * (leg[b] == j) for j in (0, 1)]  # |t'| per |dphi_j|
    beta = [mu[j] + dist[a] * (leg[a] == j) for j in (0, 1)]                     # |(c - p_a)'|
    ax, bx = np.dot(alpha, reach), np.dot(beta, reach)
    p = wheel_centres(phi)
    length = np.linalg.norm(p[b] - p[a]) - ax
    arm = np.linalg.norm(com(phi) - p[a]) + bx
    return [arm * (alpha[j] * reach[j] / length + 3 * ax * alpha[j] / length**2)
            + 2 * ax * beta[j] / length + beta[j] * reach[j] for j in (0, 1)]


def paper_qp(model: RobotModel, params: ControllerParams, q: np.ndarray, q_goal: np.ndarray,
             obstacles: np.ndarray) -> np.ndarray:
    """u of the paper's 6-variable QP, Eq. (4): min ||A^+ u + eta q~||^2 + lambda ||u||^2
    s.t. (I - A A^+) u = 0 (Eq. 7), -u_lim <= u <= u_lim (Eq. 9), the joint rows B u of Eq. (13),
    and the collision (Eq. 18) and balance (Eq. 20) rows built here by hand, on u through A^+,
    the balance rows over the period as their four sign rows (sign_rows_by_hand), not with the
    controller's auxiliary t. A is derived here too (actuation_by_differences); nothing of constraints/ is used."""
    a = actuation_by_differences(q)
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
    assert np.allclose(np.outer(n, n), projector, atol=1e-8) and np.allclose(w[:-1], 0, atol=1e-8)
    rows, lo, hi = [n[None]], [np.zeros(1)], [np.zeros(1)]
    if params.enable_rate_limits:
        rows.append(eye)
        lo.append(-params.u_lim)
        hi.append(params.u_lim)
    if params.enable_joint_limits:
        rows.append(b)
        lo.append(params.eta_joint * (model.joint_lower - phi))
        hi.append(params.eta_joint * (model.joint_upper - phi))
    one_sided = []
    if params.enable_collision and len(obstacles):
        one_sided.append(collision_rows(params, q, obstacles)[:2])
    if params.enable_balance:
        line = params.balance_model == "support_line"
        one_sided.append(sign_rows_by_hand(*(support_line_rows if line else support_polygon_rows)(params, q)[:2]))
    for g_v, upper in one_sided:
        rows.append(g_v @ a_pinv)
        lo.append(np.full(len(upper), -1e30))
        hi.append(upper)
    g = np.vstack(rows)
    solver = osqp.OSQP()
    solver.setup(sp.csc_matrix(np.triu(p)), lin, sp.csc_matrix(g), np.concatenate(lo),
                 np.concatenate(hi), verbose=False, eps_abs=1e-10, eps_rel=1e-10, max_iter=100000,
                 polishing=True, polish_refine_iter=10, adaptive_rho=False)
    result = solver.solve(raise_error=False)
    assert result.info.status_val == osqp.SolverStatus.OSQP_SOLVED, result.info.status
    return np.asarray(result.x)

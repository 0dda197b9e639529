"""Constraint rows (Sec. IV-A): rate and joint limits by hand, the collision and balance rows
against finite differences of their h, the family selection by the enable flags, and the
collision rows' effect on Controller.step (the VFI bound, closed loop, culling)."""
from __future__ import annotations

import numpy as np
import pytest
from controller_cases import BACKENDS, all_h, nearby_obstacles, with_backend
from core_helpers import (
    MODEL,
    PARAMS,
    central_diff,
    circle_centres,
    circle_radii,
    com,
    hull_margins,
    q_of,
    random_q,
    support_line_rows,
    support_polygon_rows,
    wheel_centres,
)

from mirrax_control import kinematics as kin
from mirrax_control.constraints import (
    ChainedLabels,
    PairLabels,
    balance_value,
    build_families,
    minus_inf,
)
from mirrax_control.constraints.balance_line import support_line
from mirrax_control.constraints.balance_polygon import edge_margins
from mirrax_control.constraints.collision import CircleCollision
from mirrax_control.constraints.joint_limits import JointLimits
from mirrax_control.constraints.rate_limits import RateLimits
from mirrax_control.controller import Controller

NO_OBSTACLES = np.zeros((0, 3))


def family(name: str, **changes: object):
    params = PARAMS.replace(**changes) if changes else PARAMS
    (found,) = [f for f in build_families(MODEL, params) if f.name == name]
    return found


def test_build_families_follows_the_flags() -> None:
    names = [f.name for f in build_families(MODEL, PARAMS)]
    assert names == ["rate", "joint", "collision", "balance"]
    for flag, name in [("enable_rate_limits", "rate"), ("enable_joint_limits", "joint"),
                       ("enable_collision", "collision"), ("enable_balance", "balance")]:
        names = [f.name for f in build_families(MODEL, PARAMS.replace(**{flag: False}))]
        assert name not in names and len(names) == 3


def test_rate_rows_bound_u_itself() -> None:
    q = random_q(np.random.default_rng(1))
    s = kin.evaluate(MODEL, q)
    r = RateLimits(PARAMS).rows(s, NO_OBSTACLES)
    # G v = A v = u, so the rows are -u_lim <= u <= u_lim (Eq. 9).
    np.testing.assert_allclose(r.g, kin.actuation_matrix(MODEL, q))
    np.testing.assert_array_equal(r.lower, -PARAMS.u_lim)
    np.testing.assert_array_equal(r.upper, PARAMS.u_lim)
    assert np.isnan(r.h).all() and len(r.labels) == 6


def test_joint_rows_by_hand() -> None:
    params = PARAMS.replace(eta_joint=2.0)
    s = kin.evaluate(MODEL, q_of(30.0, -170.0))
    r = JointLimits(MODEL, params).rows(s, NO_OBSTACLES)
    phi = np.radians([30.0, -170.0])
    np.testing.assert_array_equal(r.g, [[0, 0, 0, 1, 0], [0, 0, 0, 0, 1]])
    # eta_phi (phi_l - phi) <= phi_dot <= eta_phi (phi_u - phi), limits [0, 3.12] and [-3.12, 0].
    np.testing.assert_allclose(r.lower, 2.0 * (np.array([0.0, -3.12]) - phi))
    np.testing.assert_allclose(r.upper, 2.0 * (np.array([3.12, 0.0]) - phi))
    # h is the nearer limit's violation: phi1 0.5236 from 0, phi2 0.1455 from -3.12.
    np.testing.assert_allclose(r.h, [-phi[0], -3.12 - phi[1]])


def random_obstacles(rng: np.random.Generator, q: np.ndarray, n: int) -> np.ndarray:
    centres = circle_centres(q)
    pick = rng.integers(len(centres), size=n)
    return np.column_stack([centres[pick] + rng.normal(scale=0.15, size=(n, 2)),
                            rng.uniform(0.02, 0.2, n)])


def test_collision_rows_are_the_gradient_of_h() -> None:
    rng = np.random.default_rng(11)
    coll = family("collision", cull_obstacles=False, collision_margin=0.01, eta_collision=0.7)
    radii = circle_radii()
    for _ in range(40):
        q = random_q(rng)
        obstacles = random_obstacles(rng, q, 3)

        def h_of(qq: np.ndarray, obs: np.ndarray = obstacles) -> np.ndarray:
            # (n_c, n_o), Eq. (15), circles in the model's order
            diff = obs[None, :, :2] - circle_centres(qq)[:, None]
            d = radii[:, None] + obs[None, :, 2] + 0.01
            return d**2 - (diff**2).sum(axis=-1)

        r = coll.rows(kin.evaluate(MODEL, q), obstacles)
        n_c = len(radii)
        assert len(r.labels) == n_c * 3
        fd = central_diff(h_of, q)  # (n_c, n_o, 5)
        for k, label in enumerate(r.labels):
            i, j = (int(part[1:]) for part in label.split(":")[1].split("-"))
            assert r.h[k] == pytest.approx(h_of(q)[i, j], abs=1e-12)
            # dh/dq v <= -eta h (Eq. 17): the row's coefficients are dh/dq.
            np.testing.assert_allclose(r.g[k], fd[i, j], atol=1e-7)
            assert r.upper[k] == pytest.approx(-0.7 * r.h[k])
            assert r.lower[k] == -np.inf


def test_collision_rows_without_obstacles_are_empty() -> None:
    r = family("collision").rows(kin.evaluate(MODEL, np.zeros(5)), NO_OBSTACLES)
    assert r.g.shape == (0, 5) and r.labels == ()


def test_culling_drops_only_far_obstacles() -> None:
    s = kin.evaluate(MODEL, np.zeros(5))
    near = [0.35, 0.0, 0.05]   # 0.15 from the base circle at x_b = 0.2
    far = [30.0, 30.0, 0.1]
    r = CircleCollision(MODEL, PARAMS).rows(s, np.array([near, far]))
    assert r.labels and all(label.endswith("-o0") for label in r.labels)
    # Without rate limits there is no speed bound, so nothing may be culled.
    r = CircleCollision(MODEL, PARAMS.replace(enable_rate_limits=False)).rows(s, np.array([near, far]))
    assert len(r.labels) == 2 * len(circle_radii())


def test_circle_speed_bound_is_an_upper_bound() -> None:
    # No command within the rate limits moves a circle faster than the bound.
    rng = np.random.default_rng(4)
    coll = CircleCollision(MODEL, PARAMS)
    for _ in range(10):
        q = random_q(rng)
        s = kin.evaluate(MODEL, q)
        bound = coll.circle_speed_bound(s)
        for _ in range(50):
            u = PARAMS.u_lim * rng.choice([-1.0, 1.0], size=6)
            speed = np.linalg.norm(s.circles_jac @ (s.a_pinv @ u), axis=1)
            assert np.all(speed <= bound * (1 + 1e-12))


def test_support_line_gradient_matches_finite_differences() -> None:
    rng = np.random.default_rng(12)
    band = np.full(4, 10.0)  # every wheel's row, so that every gradient is checked
    checked = 0
    for _ in range(200):
        q = random_q(rng)

        def h_of(phi: np.ndarray, base: np.ndarray = q[:3]) -> np.ndarray:
            return support_line(kin.evaluate(MODEL, np.concatenate([base, phi])), 0.035, band)

        eps = 1e-6
        phi = q[3:5]
        ends = [h_of(phi + d) for d in (np.array([eps, 0]), -np.array([eps, 0]),
                                        np.array([0, eps]), -np.array([0, eps]))]
        _, grad, wheels = h_of(phi)
        assert len(wheels) == 4  # the band takes every wheel
        if any(not np.array_equal(e[2], wheels) for e in ends) or abs(com(phi)[1]) < 1e-4:
            continue  # the support wheel or the CoM's side switches within the step
        fd = central_diff(lambda p: h_of(p)[0], phi, eps)
        np.testing.assert_allclose(grad, fd, atol=1e-8)
        checked += 1
    assert checked > 150


def test_support_line_value_by_hand() -> None:
    # phi = (20, -50) deg: both legs towards +y_b, the nearest wheel is W3 (y = 0.1215 cos 50),
    # and h_b = d_b - (y_com - y_W3).
    phi = np.radians([20.0, -50.0])
    h, _, wheels = support_line(kin.evaluate(MODEL, np.r_[0, 0, 0, phi]), 0.035)
    assert wheels[0] == 2
    assert h[0] == pytest.approx(0.035 - (com(phi)[1] - 0.1215 * np.cos(phi[1])), abs=1e-12)


def test_support_line_band_keeps_wheels_about_to_take_over() -> None:
    # W2 and W3 equally near at q = 0: both rows; far outer wheels: none.
    _, _, wheels = support_line(kin.evaluate(MODEL, np.zeros(5)), 0.035, np.full(4, 0.01))
    assert sorted(wheels.tolist()) == [1, 2]
    # no band: the support wheel only (W3: 0.1215 cos 11 deg < 0.1215 cos 10 deg), unless another
    # is exactly as near
    _, _, wheels = support_line(kin.evaluate(MODEL, q_of(10.0, -11.0)), 0.035)
    assert wheels.tolist() == [2]
    rows = family("balance").rows(kin.evaluate(MODEL, q_of(10.0, -11.0)), NO_OBSTACLES)
    assert {"balance:support_line:W2", "balance:support_line:W3"} <= set(rows.labels)


def test_edge_margins_gradient_matches_finite_differences() -> None:
    rng = np.random.default_rng(13)
    checked = 0
    for _ in range(200):
        q = random_q(rng)

        def margins(phi: np.ndarray, base: np.ndarray = q[:3]) -> tuple[np.ndarray, np.ndarray, list[str]]:
            return edge_margins(kin.evaluate(MODEL, np.concatenate([base, phi])), 0.035)

        eps = 1e-6
        _, grad, labels = margins(q[3:5])
        ends = [margins(q[3:5] + d)[2] for d in np.array([[eps, 0], [-eps, 0], [0, eps], [0, -eps]])]
        if any(e != labels for e in ends):
            continue  # the hull changes within the step
        fd = central_diff(lambda p: margins(p)[0], q[3:5], eps)
        np.testing.assert_allclose(grad, fd, atol=1e-8)
        checked += 1
    assert checked > 150


@pytest.mark.parametrize("phi", [(40.0, -35.0), (44.21, -40.65), (86.8, -52.6), (60.0, -118.0),
                                 (74.0, -109.0), (120.0, -140.0), (70.0, -175.0)])
@pytest.mark.parametrize("leg_limits", [(0.8, 0.8), (0.8, 0.3), (0.3, 0.8)])
def test_balance_rows_against_hand_built_rows(phi: tuple[float, float],
                                              leg_limits: tuple[float, float]) -> None:
    # Against core_helpers' rows, built from the README's rule with their own CoM, wheel centres
    # and Qhull, gradients by central differences: coefficients, bounds (Eq. 20) and h. The band
    # of candidate wheels follows the faster leg (74 / -109 deg: W3 is in it at 0.8 rad/s only).
    q = q_of(*phi)
    s = kin.evaluate(MODEL, q)
    u_lim = np.r_[PARAMS.u_lim[:4], leg_limits]
    params = PARAMS.replace(balance_model="support_line", eta_balance=1.7, u_lim=u_lim)
    r = family("balance", balance_model="support_line", eta_balance=1.7, u_lim=u_lim).rows(s, NO_OBSTACLES)
    g, upper, h, wheels = support_line_rows(params, q)
    assert list(r.labels) == [f"balance:support_line:W{w + 1}" for w in wheels]
    np.testing.assert_allclose(r.g, g, atol=1e-8)
    np.testing.assert_allclose(r.upper, upper, atol=1e-12)
    np.testing.assert_allclose(r.h, h, atol=1e-12)
    assert np.all(r.lower == -np.inf)
    assert balance_value(MODEL, params, s) == pytest.approx(h[0], abs=1e-12)
    params = params.replace(balance_model="support_polygon")
    r = family("balance", balance_model="support_polygon", eta_balance=1.7, u_lim=u_lim).rows(s, NO_OBSTACLES)
    g, upper, h = support_polygon_rows(params, q)
    order, hand = np.argsort(r.h, kind="stable"), np.argsort(h, kind="stable")
    np.testing.assert_allclose(r.h[order], h[hand], atol=1e-12)
    np.testing.assert_allclose(r.g[order], g[hand], atol=1e-8)
    np.testing.assert_allclose(r.upper[order], upper[hand], atol=1e-12)
    assert np.all(r.lower == -np.inf)
    assert balance_value(MODEL, params, s) == pytest.approx(h.max(), abs=1e-12)


def test_balance_rows_keep_a_balanced_robot_at_rest_feasible() -> None:
    # h_b <= 0 at q: v = 0 must satisfy every balance row, candidates included.
    rng = np.random.default_rng(15)
    for model_name in ("support_line", "support_polygon"):
        rows = family("balance", balance_model=model_name)
        checked = 0
        for _ in range(300):
            s = kin.evaluate(MODEL, random_q(rng))
            if balance_value(MODEL, PARAMS.replace(balance_model=model_name), s) <= 0:
                assert np.all(rows.rows(s, NO_OBSTACLES).upper >= 0.0)
                checked += 1
        assert checked > 50


def test_edge_margins_only_use_wheel_positions() -> None:
    # The same margins from the independently computed wheel centres and CoM (scipy's Qhull).
    rng = np.random.default_rng(14)
    for _ in range(30):
        q = random_q(rng)
        h, _, _ = edge_margins(kin.evaluate(MODEL, q), 0.035)
        np.testing.assert_allclose(np.sort(h), hull_margins(wheel_centres(q[3:5]), com(q[3:5]), 0.035),
                                   atol=1e-10)


def test_labels_name_every_row_in_order() -> None:
    pairs = PairLabels("collision:c", np.array([0, 3, 10]), np.array([2, 0, 1]))
    assert list(pairs) == ["collision:c0-o2", "collision:c3-o0", "collision:c10-o1"]
    assert pairs[-3] == "collision:c0-o2" and pairs[-1] == "collision:c10-o1"
    for k in (3, -4):
        with pytest.raises(IndexError):
            pairs[k]
    chained = ChainedLabels([("rate:a", "rate:b"), (), ("joint:c",), pairs])
    names = ["rate:a", "rate:b", "joint:c", *pairs]
    assert len(chained) == 6 and list(chained) == names
    assert [chained[k] for k in range(-6, 0)] == names
    assert chained.pick([0, 1, 2, 5]) == ("rate:a", "rate:b", "joint:c", "collision:c10-o1")
    assert chained.pick([]) == ()
    for k in (6, -7):
        with pytest.raises(IndexError):
            chained[k]
    assert len(ChainedLabels([])) == 0 and len(ChainedLabels([(), ()])) == 0


def test_one_sided_rows_have_minus_infinite_lower_bounds_for_any_count() -> None:
    for n in (0, 1, 63, 64, 65, 200):
        lower = minus_inf(n)
        assert lower.shape == (n,) and np.all(lower == -np.inf)
    # a step with more than 64 collision rows (11 circles x 7 obstacles, unculled)
    q = q_of(30.0, -40.0)
    obstacles = np.column_stack([np.linspace(-1, 1, 7), np.full(7, 1.5), np.full(7, 0.1)])
    r = family("collision", cull_obstacles=False).rows(kin.evaluate(MODEL, q), obstacles)
    assert len(r.lower) == 7 * len(circle_radii()) > 64 and np.all(r.lower == -np.inf)


# --- the collision rows in Controller.step ---------------------------------------------------------

def h_collision(q: np.ndarray, obstacle: np.ndarray) -> np.ndarray:
    """h (Eq. 15) of every robot circle against one obstacle, from independent geometry."""
    d = circle_radii() + obstacle[2] + PARAMS.collision_margin
    return d**2 - np.sum((obstacle[:2] - circle_centres(q)) ** 2, axis=1)


def test_collision_row_binds_and_obeys_the_vfi() -> None:
    # Base circle at x_b = 0.2 (r 0.07), an obstacle of r 0.05 at x = 0.35: h = 0.12^2 - 0.15^2.
    q = np.zeros(5)
    goal = np.array([1.0, 0, 0, 0, 0])
    obstacle = np.array([0.35, 0.0, 0.05])
    free = Controller(MODEL, PARAMS).step(q, goal)
    r = Controller(MODEL, PARAMS).step(q, goal, obstacle[None])
    assert r.status.ok
    assert any(label.startswith("collision:") for label in r.status.active)
    h = h_collision(q, obstacle)
    assert h.max() == pytest.approx(0.12**2 - 0.15**2)
    dh = central_diff(lambda s: h_collision(q + s[0] * r.q_dot, obstacle), np.zeros(1))[:, 0]
    eta = PARAMS.eta_collision
    near = int(np.argmax(h))
    assert near == 4                                      # the base circle at x_b = 0.2
    assert np.all(dh <= -eta * h + 1e-7)                  # dh/dt <= -eta h for every circle
    assert dh[near] == pytest.approx(-eta * h[near], abs=1e-6)  # at the bound for the near one
    assert r.q_dot[0] < free.q_dot[0] - 0.05              # slower than without the obstacle
    # The near circle moves at (v_x, v_y + 0.2 theta_dot): 2 * 0.15 * v_x <= 0.5 (0.15^2 - 0.12^2).
    assert r.q_dot[0] == pytest.approx(eta * (0.15**2 - 0.12**2) / (2 * 0.15), abs=1e-6)


def test_collision_is_avoided_in_closed_loop() -> None:
    # Drive at a goal behind obstacles; no circle may enter one at any sample.
    ctrl = Controller(MODEL, PARAMS)
    obstacles = np.array([[0.6, 0.05, 0.1], [0.2, 0.55, 0.08]])
    q, goal = np.zeros(5), np.array([1.5, 0.3, 0.3, 0.3, -0.3])
    for _ in range(300):
        q = q + PARAMS.dt * ctrl.step(q, goal, obstacles).q_dot
        for obstacle in obstacles:
            assert h_collision(q, obstacle).max() <= 1e-9
    assert q[0] > 0.8  # and it got past them


def culling_radius(s: np.ndarray, d: np.ndarray, eta: float) -> np.ndarray:
    """Distance beyond which eta (dist^2 - d^2) > 2 dist s, the culling test of collision.py."""
    return (s + np.sqrt(s**2 + eta**2 * d**2)) / eta


@pytest.mark.parametrize("backend", BACKENDS)
def test_culling_never_changes_the_command(backend: str | None) -> None:
    params = with_backend(PARAMS, backend)
    # The same QP either way: equal to the accuracy of the solver (OSQP's ADMM, eps 1e-7,
    # occasionally leaves a few 1e-6 in u; an active-set solver is exact).
    tol = 1e-5 if backend in (None, "osqp") else 1e-6
    rng = np.random.default_rng(41)
    with_cull = Controller(MODEL, params)
    without = Controller(MODEL, params.replace(cull_obstacles=False))
    coll = CircleCollision(MODEL, params)
    radii = circle_radii()
    trials = compared = culled = 0
    while trials < 60:
        q = random_q(rng, margin=0.05)
        state = kin.evaluate(MODEL, q)
        speed = coll.circle_speed_bound(state)
        obstacles = [*nearby_obstacles(rng, q, 2, (0.005, 0.05))]
        for i in rng.integers(len(radii), size=6):  # just outside / inside one circle's radius
            r_obs = rng.uniform(0.03, 0.15)
            reach = culling_radius(speed[i], radii[i] + r_obs, params.eta_collision)
            angle = rng.uniform(-np.pi, np.pi)
            dist = reach * (1 + rng.choice([-1, 1]) * rng.uniform(1e-4, 5e-3))
            obstacles.append([*(state.circles[i] + dist * np.array([np.cos(angle), np.sin(angle)])), r_obs])
        obstacles += [*np.column_stack([rng.uniform(-3, 3, (4, 2)), rng.uniform(0.05, 0.3, 4)])]
        obstacles = np.array(obstacles)
        if np.any(all_h(params, q, obstacles) > 0):
            continue
        trials += 1
        goal = q + rng.normal(scale=[1.0, 1.0, 1.0, 0.8, 0.8])
        a, b = with_cull.step(q, goal, obstacles), without.step(q, goal, obstacles)
        culled += len(b.status.labels) - len(a.status.labels)
        if a.status.ok and b.status.ok:  # else a solver failure, tested below
            np.testing.assert_allclose(a.u, b.u, atol=tol)
            compared += 1
    assert compared >= 30  # solver failures: test_feasible_problems_are_solved_to_the_optimum
    assert culled > 60 * 10  # culling did remove rows


"""Controller.step (Eq. 3-20): the reduced QP on v = q_dot against the paper's 6-variable QP,
rate and joint limits, optimality, failures, input checks, wrapping and the status. The collision
rows' effect on the command and culling: test_constraints.py (random cases: controller_cases.py)."""
from __future__ import annotations

import numpy as np
import pytest
from controller_cases import (
    BACKENDS,
    all_h,
    feasible_cases,
    nearby_obstacles,
    with_backend,
)
from core_helpers import (
    MODEL,
    PARAMS,
    circle_centres,
    collision_rows,
    paper_qp,
    q_of,
    random_q,
    support_line_rows,
    wrap,
)

from mirrax_control import kinematics as kin
from mirrax_control.controller import (
    ACTIVE_TOL,
    FEASIBILITY_TOL,
    QP,
    Controller,
    configuration_error,
    wrap_angle,
)
from mirrax_control.params import ControllerParams
from mirrax_control.solvers import Solution

# --- the objective ------------------------------------------------------------------------------

def test_unconstrained_step_is_the_error_dynamics() -> None:
    # Small error, nothing binding: q_dot = -eta q~ (Eq. 3), u = A q_dot.
    q = q_of(30.0, -40.0, x=0.2, y=-0.1, theta=0.4)
    goal = q + np.array([1e-3, -2e-3, 1e-3, 2e-3, -1e-3])
    r = Controller(MODEL, PARAMS).step(q, goal)
    assert r.status.ok and r.status.reason == ""
    np.testing.assert_allclose(r.q_dot, -PARAMS.eta * (q - goal), atol=1e-6)
    np.testing.assert_allclose(r.u, kin.actuation_matrix(MODEL, q) @ r.q_dot, atol=1e-12)


def test_damping_solves_the_regularised_normal_equations() -> None:
    # min ||v + eta q~||^2 + lambda ||A v||^2 unconstrained: (I + lambda A'A) v = -eta q~.
    q = q_of(30.0, -40.0)
    goal = q + np.array([1e-3, -2e-3, 1e-3, 2e-3, -1e-3])
    params = PARAMS.replace(damping=0.01)
    r = Controller(MODEL, params).step(q, goal)
    a = kin.actuation_matrix(MODEL, q)
    expected = np.linalg.solve(np.eye(5) + 0.01 * a.T @ a, -PARAMS.eta * (q - goal))
    np.testing.assert_allclose(r.q_dot, expected, atol=1e-6)
    assert np.linalg.norm(r.q_dot + PARAMS.eta * (q - goal)) > 1e-4  # damping matters here


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("damping", [0.0, 0.02])
def test_reduced_qp_matches_the_papers_full_qp(damping: float, backend: str | None) -> None:
    # Kinematic feasibility by construction (u = A v) gives the same command as Eq. (4) with
    # the equality (I - A A^+) u = 0 of Eq. (7) on a free u.
    params = with_backend(PARAMS.replace(damping=damping), backend)
    ctrl = Controller(MODEL, params)
    active_rows = compared = 0
    for q, goal, obstacles in feasible_cases(21, 25):
        r = ctrl.step(q, goal, obstacles)
        if not r.status.ok:
            continue  # a solver failure: test_feasible_problems_are_solved_to_the_optimum
        u_full = paper_qp(MODEL, params, q, goal, obstacles)
        np.testing.assert_allclose(r.u, u_full, atol=1e-5)
        active_rows += len(r.status.active)
        compared += 1
    assert compared >= 22
    assert active_rows > compared  # constraints do bind in these cases


def test_damping_changes_the_constrained_command() -> None:
    # So that the damped comparison above is not the undamped one in disguise.
    diffs = []
    for q, goal, obstacles in feasible_cases(21, 10):
        u0 = Controller(MODEL, PARAMS).step(q, goal, obstacles).u
        u1 = Controller(MODEL, PARAMS.replace(damping=0.02)).step(q, goal, obstacles).u
        diffs.append(np.max(np.abs(u0 - u1)))
    assert max(diffs) > 1e-2


# --- rate and joint limits ------------------------------------------------------------------------

def objective(q: np.ndarray, goal: np.ndarray, v: np.ndarray) -> float:
    err = q - goal
    err[2] = wrap(err[2])
    return float(np.sum((v + PARAMS.eta * err) ** 2))


def test_rate_limits_saturate_the_far_goal() -> None:
    # A far goal: some actuator at its limit, none beyond, and the command at least as good
    # as the unconstrained direction -eta q~ scaled down into the limits.
    rng = np.random.default_rng(7)
    ctrl = Controller(MODEL, PARAMS.replace(enable_balance=False, enable_joint_limits=False))
    for _ in range(20):
        q = random_q(rng, margin=0.3)
        goal = q + rng.normal(scale=2.0, size=5)
        r = ctrl.step(q, goal)
        assert r.status.ok
        ratio = np.abs(r.u) / PARAMS.u_lim
        assert ratio.max() == pytest.approx(1.0, abs=1e-6)
        assert any(label.startswith("rate:") for label in r.status.active)
        direction = -PARAMS.eta * (q - goal)
        direction[2] = -PARAMS.eta * wrap(q[2] - goal[2])
        scaled = direction / np.max(np.abs(kin.actuation_matrix(MODEL, q) @ direction) / PARAMS.u_lim)
        assert objective(q, goal, r.q_dot) <= objective(q, goal, scaled) * (1 + 1e-6)


@pytest.mark.parametrize("backend", BACKENDS)
def test_commands_never_exceed_the_rate_limits(backend: str | None) -> None:
    # Random q in the limits (balanced or not), random nearby obstacles (collision-free).
    params = with_backend(PARAMS, backend)
    ctrl = Controller(MODEL, params)
    rng = np.random.default_rng(31)
    n_ok = n = 0
    while n < 150:
        q = random_q(rng, margin=0.0)
        obstacles = nearby_obstacles(rng, q, int(rng.integers(0, 6)), (0.001, 0.3))
        if np.any(all_h(params.replace(enable_balance=False), q, obstacles) > 0):
            continue
        n += 1
        goal = q + rng.normal(scale=[2.0, 2.0, 2.0, 1.5, 1.5])
        r = ctrl.step(q, goal, obstacles)
        assert np.all(np.isfinite(r.u)) and np.all(np.isfinite(r.q_dot))
        assert np.max(np.abs(r.u) / params.u_lim) <= 1 + 1e-9
        np.testing.assert_allclose(r.u, kin.actuation_matrix(MODEL, q) @ r.q_dot, atol=1e-12)
        n_ok += r.status.ok
    assert n_ok > 100


def test_joint_limit_row_slows_the_leg_near_its_limit() -> None:
    # phi1 0.1 rad below its upper limit 3.12, goal beyond: phi1_dot <= eta_phi (phi_u - phi1).
    q = np.array([0.0, 0.0, 0.0, 3.02, -0.5])
    params = PARAMS.replace(enable_balance=False, eta_joint=1.0)
    r = Controller(MODEL, params).step(q, np.array([0.0, 0.0, 0.0, 3.5, -0.5]))
    assert r.status.ok
    assert r.q_dot[3] == pytest.approx(1.0 * (3.12 - 3.02), abs=1e-6)
    assert "joint:phi1" in r.status.active
    # Integrated, the leg approaches the limit and never crosses it.
    ctrl = Controller(MODEL, params)
    for _ in range(200):
        q = q + params.dt * ctrl.step(q, np.array([0.0, 0.0, 0.0, 3.5, -0.5])).q_dot
        assert q[3] <= 3.12
    assert q[3] > 3.1


# --- optimality -------------------------------------------------------------------------------

@pytest.mark.parametrize("backend", BACKENDS)
def test_feasible_problems_are_solved_to_the_optimum(backend: str | None) -> None:
    # Every h <= 0 at q, so v = 0 satisfies every row: the step must succeed, and a command
    # reported ok must be the QP's optimum (Eq. 4), not just some feasible point.
    params = with_backend(PARAMS, backend)
    ctrl = Controller(MODEL, params)
    failures, off = [], []
    for k, (q, goal, obstacles) in enumerate(feasible_cases(99, 120)):
        r = ctrl.step(q, goal, obstacles)
        if not r.status.ok:
            failures.append((k, r.status.reason))
            continue
        error = float(np.max(np.abs(r.u - paper_qp(MODEL, params, q, goal, obstacles))))
        if error > 1e-5:
            off.append((k, r.status.solver_status, r.status.iterations, error))
    assert not failures, f"failed steps: {failures}"
    assert not off, f"ok but not the optimum (case, solver status, iterations, |du|): {off}"


# --- failures and input checks ------------------------------------------------------------------

def infeasible_cases() -> list[tuple[str, ControllerParams, np.ndarray, np.ndarray]]:
    centre = circle_centres(np.zeros(5))[2]
    return [
        # An obstacle centred on a robot circle: row 0 . v <= -eta h < 0.
        ("on-circle", PARAMS, np.zeros(5), np.array([[*centre, 0.05]])),
        # Deep inside with a large gain: the escape speed exceeds the rate limits.
        ("deep-inside", PARAMS.replace(eta_collision=1000.0), np.zeros(5),
         np.array([[centre[0] + 0.02, centre[1], 0.05]])),
        # The straight line with a large balance gain: unfolding fast enough is out of reach.
        ("balance", PARAMS.replace(eta_balance=1000.0), q_of(90.0, -90.0), np.zeros((0, 3))),
    ]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("case", infeasible_cases(), ids=lambda c: c[0])
def test_infeasible_problem_fails_loudly_with_zero_command(case, backend: str | None) -> None:
    _, params, q, obstacles = case
    ctrl = Controller(MODEL, with_backend(params, backend))
    r = ctrl.step(q, q + np.array([0.5, 0.2, 0.1, 0.1, -0.1]), obstacles)
    assert not r.status.ok
    assert r.status.reason
    np.testing.assert_array_equal(r.u, np.zeros(6))
    np.testing.assert_array_equal(r.q_dot, np.zeros(5))
    # The same controller recovers on a feasible problem.
    r = ctrl.step(q_of(10.0, -10.0), q_of(12.0, -12.0, x=0.001))
    assert r.status.ok and r.status.reason == ""


GOOD_Q = np.zeros(5)
GOOD_OBS = np.array([[2.0, 2.0, 0.1]])


@pytest.mark.parametrize("name, q, goal, obstacles", [
    ("q", [0.0, 0.0, np.nan, 0.0, 0.0], GOOD_Q, GOOD_OBS),
    ("q", [0.0, 0.0, 0.0, np.inf, 0.0], GOOD_Q, GOOD_OBS),
    ("q", np.zeros(4), GOOD_Q, GOOD_OBS),
    ("q", np.zeros((5, 1)), GOOD_Q, GOOD_OBS),
    ("q", "abcde", GOOD_Q, GOOD_OBS),
    ("q_goal", GOOD_Q, [0.0, np.nan, 0.0, 0.0, 0.0], GOOD_OBS),
    ("q_goal", GOOD_Q, np.zeros(6), GOOD_OBS),
    ("obstacles", GOOD_Q, GOOD_Q, np.array([[1.0, np.inf, 0.1]])),
    ("obstacles", GOOD_Q, GOOD_Q, np.array([1.0, 1.0, 0.1])),
    ("obstacles", GOOD_Q, GOOD_Q, np.zeros((2, 2))),
    ("obstacles", GOOD_Q, GOOD_Q, np.array([[1.0, 1.0, -0.1]])),
    ("obstacles", GOOD_Q, GOOD_Q, [[1.0, 1.0, 0.1], [1.0, 1.0]]),
])
def test_bad_input_raises_naming_the_argument(name: str, q, goal, obstacles) -> None:
    with pytest.raises(ValueError, match=rf"^{name}\b(?!_goal)"):
        Controller(MODEL, PARAMS).step(q, goal, obstacles)


def test_no_obstacles_is_accepted() -> None:
    ctrl = Controller(MODEL, PARAMS)
    a = ctrl.step(GOOD_Q, q_of(0.0, 0.0, x=0.1))
    b = ctrl.step(GOOD_Q, q_of(0.0, 0.0, x=0.1), np.zeros((0, 3)))
    np.testing.assert_allclose(a.u, b.u, atol=1e-9)


# --- angle wrapping ----------------------------------------------------------------------------

def test_wrap_angle_lands_in_the_half_open_interval() -> None:
    rng = np.random.default_rng(51)
    for x in np.concatenate([rng.uniform(-20, 20, 500), [0.0, 1.0, -1.0]]):
        w = float(wrap_angle(x))
        assert -np.pi < w <= np.pi
        assert w == pytest.approx(wrap(x), abs=1e-12)
        assert (x - w) / (2 * np.pi) == pytest.approx(round((x - w) / (2 * np.pi)), abs=1e-9)
    for x in (np.pi, -np.pi, 3 * np.pi, -3 * np.pi, np.nextafter(np.pi, 4.0), np.nextafter(-np.pi, -4.0)):
        w = float(wrap_angle(x))
        assert -np.pi < w <= np.pi, x
        assert (x - w) / (2 * np.pi) == pytest.approx(round((x - w) / (2 * np.pi)), abs=1e-9), x
    assert float(wrap_angle(-np.pi)) == pytest.approx(np.pi)
    np.testing.assert_allclose(wrap_angle(np.array([2 * np.pi - 0.1, -2 * np.pi + 0.1])), [-0.1, 0.1])


def test_turns_the_short_way_across_pi() -> None:
    q = np.array([0.0, 0.0, -np.pi + 0.1, 0.0, 0.0])
    goal = np.array([0.0, 0.0, np.pi - 0.1, 0.0, 0.0])
    r = Controller(MODEL, PARAMS).step(q, goal)
    # The goal is 0.2 rad clockwise (through -pi), not 2 pi - 0.2 counter-clockwise.
    assert r.status.ok and r.q_dot[2] < 0
    # Only the wrapped difference matters: the same command as turning from 0 to -0.2.
    same = Controller(MODEL, PARAMS).step(np.zeros(5), np.array([0.0, 0.0, -0.2, 0.0, 0.0]))
    np.testing.assert_allclose(r.u, same.u, atol=1e-7)


def test_every_family_off_solves_the_unconstrained_qp() -> None:
    params = PARAMS.replace(enable_rate_limits=False, enable_joint_limits=False,
                            enable_collision=False, enable_balance=False)
    q, goal = np.array([0.1, -0.2, 0.3, 0.4, -0.5]), np.array([1.0, 0.5, -0.3, 0.9, -1.0])
    r = Controller(MODEL, params).step(q, goal)
    assert r.status.ok and len(r.status.labels) == 0 and r.status.active == ()
    np.testing.assert_allclose(r.q_dot, -params.eta * (q - goal), atol=1e-6)  # min |v + eta q~|^2


# --- the configuration error, the acceptance check and the status ----------------------------

def test_configuration_error_wraps_the_heading_difference_only() -> None:
    # theta components anywhere (unwrapped odometry too): q~_theta is the difference wrapped to
    # (-pi, pi] (the complex argument, core_helpers.wrap), the other components plain differences.
    rng = np.random.default_rng(53)
    specials = [(np.pi - 0.1, -np.pi + 0.1), (-np.pi + 0.1, np.pi - 0.1), (2.0, -2.0), (-2.0, 2.0),
                (np.pi, 0.0), (0.0, np.pi), (np.nextafter(np.pi, 4.0), 0.0), (7.0, 0.0), (0.0, 7.0)]
    pairs = specials + [tuple(rng.uniform(-10.0, 10.0, 2)) for _ in range(300)]
    for theta, theta_goal in pairs:
        q = np.array([0.3, -0.2, theta, 0.4, -0.5])
        goal = np.array([-0.1, 0.6, theta_goal, 1.0, -1.5])
        err = configuration_error(q, goal)
        np.testing.assert_array_equal(err[[0, 1, 3, 4]], (q - goal)[[0, 1, 3, 4]])
        assert -np.pi < err[2] <= np.pi, (theta, theta_goal)
        turns = (theta - theta_goal - err[2]) / (2 * np.pi)
        assert turns == pytest.approx(round(turns), abs=1e-9), (theta, theta_goal)
    assert configuration_error(np.array([0, 0, 2.0, 0, 0]), np.array([0, 0, -2.0, 0, 0]))[2] == \
        pytest.approx(4.0 - 2 * np.pi)


def solution(x: np.ndarray, solved: bool = True, status: str = "solved") -> Solution:
    """A backend's answer, constructed: what Controller._check is given."""
    return Solution(x, solved, status, iterations=3, solve_time=0.0, backend="daqp", fallback=False,
                    at_limit=False)


def test_check_rejects_a_solution_that_violates_a_row() -> None:
    # Controller._check on constructed solutions: a row may be violated by FEASIBILITY_TOL
    # relative to 1 + max |G v| (controller.py), here 1 + 100. Rows: 100 v_x <= 100, |v_y| <= 1.
    qp = QP(p=np.eye(5), q=np.zeros(5), g=np.array([[100.0, 0, 0, 0, 0], [0, 1.0, 0, 0, 0]]),
            lower=np.array([-np.inf, -1.0]), upper=np.array([100.0, 1.0]), labels=None, h={})
    scale = 1.0 + 100.0
    for excess, accepted in [(0.0, True), (0.5, True), (5.0, False), (1e3, False)]:
        v = np.array([1.0 + excess * FEASIBILITY_TOL * scale / 100.0, 0.5, 0, 0, 0])
        reason, slack, unit = Controller._check(solution(v), v, qp)
        assert (reason == "") is accepted, (excess, reason)
        assert unit == pytest.approx(1.0 + 100.0 * v[0])
        np.testing.assert_allclose(slack, [100.0 - 100.0 * v[0], 0.5])
        if not accepted:
            assert reason == f"solver: solution violates a constraint by {100.0 * v[0] - 100.0:.3g}"


def test_status_tolerance_is_relative_to_the_rows_values() -> None:
    q, goal = q_of(30.0, -40.0), q_of(30.0, -40.0, x=1.0)
    obstacles = np.array([[0.35, 0.0, 0.05]])
    qp = Controller(MODEL, PARAMS).assemble(q, goal, obstacles)[1]
    r = Controller(MODEL, PARAMS).step(q, goal, obstacles)
    assert r.status.ok
    x = np.r_[r.q_dot, np.abs(r.q_dot[3:5])]  # t = |phi_dot| at the optimum (balance_period.aux_cost)
    assert r.status.tolerance == pytest.approx(ACTIVE_TOL * (1.0 + np.abs(qp.g @ x).max()), rel=1e-6)


def test_check_names_a_non_finite_or_unsolved_solution() -> None:
    q, goal = q_of(30.0, -40.0), q_of(30.0, -40.0, x=1.0)
    qp = Controller(MODEL, PARAMS).assemble(q, goal)[1]
    for bad in ([np.nan, 0, 0, 0, 0], [0, 0, np.inf, 0, 0]):
        v = np.array(bad, dtype=float)
        reason, slack, _ = Controller._check(solution(v), v, qp)
        assert reason == "solver: non-finite solution" and len(slack) == 0
    v = np.zeros(5)
    reason, slack, _ = Controller._check(solution(v, solved=False, status="primal infeasible"), v, qp)
    assert reason == "solver: primal infeasible" and len(slack) == 0


def test_status_h_max_is_each_familys_largest_h() -> None:
    q = q_of(30.0, -40.0)
    obstacles = np.array([[0.35, 0.0, 0.05], [0.0, 0.9, 0.1]])
    r = Controller(MODEL, PARAMS.replace(cull_obstacles=False)).step(q, q, obstacles)
    assert r.status.h_max("collision") == pytest.approx(collision_rows(PARAMS, q, obstacles)[2].max())
    assert r.status.h_max("balance") == pytest.approx(support_line_rows(PARAMS, q)[2].max())
    assert r.status.h_max("no such family") == -np.inf

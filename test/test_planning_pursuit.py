"""planning/pursuit.py (the set-point moved along the plan) and the planner's widened candidate
band, against hand-derived references: the rate limit of a straight drive, the distance of the
robot from a corner path, Eq. (19) for every wheel."""
import itertools
import math

import numpy as np
import pytest

from mirrax_control.controller import Controller
from mirrax_control.kinematics import evaluate
from mirrax_control.model import load_model
from mirrax_control.params import load_params
from mirrax_control.planning import CircleWorld, load_settings
from mirrax_control.planning.navigator import Navigator, NavState
from mirrax_control.planning.planner import Plan, Planner, PlanStatus
from mirrax_control.planning.pursuit import Pursuit
from mirrax_control.planning.repair import Repair
from mirrax_control.solvers import quiet_solver

MODEL, PARAMS, SETTINGS = load_model(), load_params(), load_settings()


def test_the_setpoint_is_where_the_wheels_reach_their_rate_limit():
    # Driving along x_b with the legs at 0, every wheel turns at x_dot / r (the base columns of
    # A are 1/r), so Eq. (3)'s -eta (q - q_d) reaches u_lim = 1.5 rad/s at q_d - q = u_lim r / eta.
    pursuit = Pursuit(MODEL, PARAMS, SETTINGS)
    pursuit.reset(np.zeros(5), np.array([[1.0, 0, 0, 0, 0]]))
    target, index = pursuit.setpoint(np.zeros(5))
    ahead = 1.5 * 0.0615 / 10.0
    assert np.allclose(target, [ahead, 0, 0, 0, 0], atol=1e-5) and index == 0
    # moved along (less than the set-point's lead a step): the same distance ahead of it
    for x in np.linspace(0.0, 0.5, 61):
        target, _ = pursuit.setpoint(np.array([x, 0, 0, 0, 0]))
    assert np.allclose(target, [0.5 + ahead, 0, 0, 0, 0], atol=1e-5)
    # near the end the set-point is the goal itself, exact
    for x in np.linspace(0.5, 0.995, 61):
        target, _ = pursuit.setpoint(np.array([x, 0, 0, 0, 0]))
    assert np.array_equal(target, [1.0, 0, 0, 0, 0])


def corner_run(navigator: Navigator, steps: int = 600) -> tuple[float, np.ndarray]:
    """The controller (no obstacles) tracking (0,0) -> (0.4,0) -> (0.4,0.4): the largest
    distance (m) of the base from the two segments, and the last q."""
    goal = np.array([0.4, 0.4, 0, 0, 0])
    navigator.set_goal(goal, 0.0)
    q = np.zeros(5)
    navigator.accept(navigator.request(q), Plan(PlanStatus.PLANNED, np.array([[0.4, 0, 0, 0, 0], goal]), 0.0), 0.0)
    controller, worst = Controller(MODEL, PARAMS), 0.0
    with quiet_solver():
        for k in range(steps):
            step = controller.step(q, navigator.setpoint(q, k * PARAMS.dt))
            q = q + PARAMS.dt * step.q_dot
            x, y = q[:2]
            first = abs(y) if x <= 0.4 else math.hypot(x - 0.4, y)
            second = abs(x - 0.4) if 0.0 <= y <= 0.4 else math.hypot(x - 0.4, y - 0.4 * (y > 0))
            worst = max(worst, min(first, second))
    return worst, q


def test_the_robot_keeps_to_the_plan_segments_round_a_corner():
    # Handed over within 0.1 m, the set-point jumps to the corner's far end and the robot cuts
    # the corner; pursued, it keeps within half the planning resolution (validity.py: what the
    # motion check certifies lies within resolution / 2 of a checked state).
    worst, q = corner_run(Navigator(SETTINGS, Pursuit(MODEL, PARAMS, SETTINGS)))
    assert worst <= SETTINGS.resolution / 2
    assert np.allclose(q, [0.4, 0.4, 0, 0, 0], atol=1e-3)  # and it gets there (30 s)
    handed_over, _ = corner_run(Navigator(SETTINGS))
    assert handed_over > 2 * SETTINGS.resolution


def test_a_pursuit_that_makes_no_progress_replans_after_stall_time():
    nav = Navigator(SETTINGS.replace(stall_time=2.0), Pursuit(MODEL, PARAMS, SETTINGS))
    goal = np.array([1.0, 0, 0, 0, 0])
    nav.set_goal(goal, 0.0)
    nav.accept(nav.request(np.zeros(5)), Plan(PlanStatus.PLANNED, goal[None], 0.0), 0.0)
    for t in np.arange(0.0, 1.9, 0.05):  # moving along: no replan
        nav.setpoint(np.array([0.1 * t, 0, 0, 0, 0]), t)
    assert nav.state is NavState.TRACKING
    stuck = np.array([0.19, 0, 0, 0, 0])
    for t in np.arange(1.9, 4.0, 0.05):
        nav.setpoint(stuck, t)
    assert nav.state is NavState.REPLANNING and "stalled" in nav.status
    assert np.array_equal(nav.remaining(stuck)[[0, -1]], [stuck, goal])


def wheels_in_band_with_h_above_zero(q: np.ndarray, extra: float) -> bool:
    """Eq. (19) by hand for every wheel: the support wheel is the one nearest x_b; a wheel
    within the controller's band (one control step: dt phi_dot_max (L_i + L_min)) plus `extra`
    of being nearest, with h_i = d_b - sigma_i (p_com,y - p_w,y) > 0 (sigma_i flipped for a wheel
    across x_b from the support wheel)."""
    state = evaluate(MODEL, q)
    y, com_y = state.wheels[:, 1], state.com[1]
    near = np.abs(y)
    sigma = 1.0 if com_y >= 0 else -1.0
    ties = np.flatnonzero(near - near.min() <= 1e-9)
    w = ties[np.argmin(sigma * y[ties])]
    reach = PARAMS.dt * 0.8 * MODEL.wheel_distance
    band = reach + reach.min() + extra
    for i in range(4):
        s = sigma if (y[i] >= 0) == (y[w] >= 0) else -sigma
        if i != w and near[i] - near.min() <= band[i] and PARAMS.balance_margin - s * (com_y - y[i]) > 0:
            return True
    return False


def test_planned_states_keep_every_wheel_near_the_band_edge_at_h_le_0():
    # Both legs towards -y_b near the symmetric fold (where the robot stalled in the bench): a
    # wheel just outside the controller's band with h > 0 is left out of its rows, and a robot a
    # little off the plan finds it inside with h > 0, whose row holds it (v = 0). Planned states
    # keep such wheels at h <= 0 within 2 mm more (validity.CANDIDATE_BAND, chosen by measurement:
    # README Planner).
    check = Planner(MODEL, PARAMS, SETTINGS).checker(CircleWorld(np.zeros((0, 3))))
    rng = np.random.default_rng(3)
    accepted = edge = 0
    for phi in rng.uniform([2.2, -3.1], [3.1, -2.2], (3000, 2)):
        q = np.array([0, 0, 0, *phi])
        if check.valid(q):
            accepted += 1
            assert not wheels_in_band_with_h_above_zero(q, 0.002), q
            edge += wheels_in_band_with_h_above_zero(q, 0.012)
    assert accepted >= 200 and edge >= 5  # states near the band's edge were among them


# The stall of pocket-0 in the 40-task bench (README Planner), its base moved to the origin (the
# balance rows depend on the legs alone): a straight leg motion that leaves wheel 4 inside the
# controller's band while its h of Eq. (19) grows through 0. The planner's motion check passed it.
STALL_START = np.array([0.0, 0.0, 0.0, 0.81, -1.501])
STALL_GOAL = np.array([0.0, 0.0, 0.0, 0.87151, -1.41863])


def drive(plan: Plan, start: np.ndarray, seconds: float) -> tuple[np.ndarray, float]:
    """The controller (no obstacles) tracking `plan` from start for `seconds`: the last q and
    the largest h_b of the configured balance model at any sample."""
    navigator = Navigator(SETTINGS, Pursuit(MODEL, PARAMS, SETTINGS))
    navigator.set_goal(plan.waypoints[-1], 0.0)
    navigator.accept(navigator.request(start), plan, 0.0)
    controller, q, worst = Controller(MODEL, PARAMS), start.copy(), -math.inf
    with quiet_solver():
        for k in range(round(seconds / PARAMS.dt)):
            step = controller.step(q, navigator.setpoint(q, k * PARAMS.dt))
            worst = max(worst, step.status.h_max("balance"))
            q = q + PARAMS.dt * step.q_dot
    return q, worst


def states(start: np.ndarray, waypoints: np.ndarray, step: float = 0.001) -> np.ndarray:
    """The plan's straight segments every `step` rad of either leg (x, y, yaw fixed here)."""
    points = np.vstack([start, waypoints])
    parts = [a + np.linspace(0.0, 1.0, max(2, math.ceil(np.abs(b - a)[3:].max() / step) + 1))[:, None] * (b - a)
             for a, b in itertools.pairwise(points)]
    return np.concatenate(parts)


@pytest.mark.parametrize("cut", [None, 0.07])
def test_a_segment_through_a_candidate_row_is_detoured_and_then_driven(cut):
    # cut: the segment split by a waypoint inside the broken stretch (the planner cuts its path
    # into waypoints between the states it checked), which is dropped
    ends = [STALL_GOAL] if cut is None else [STALL_START + cut * (STALL_GOAL - STALL_START), STALL_GOAL]
    straight = Plan(PlanStatus.PLANNED, np.array(ends), 0.0)
    # by hand (Eq. 19): the straight segment has states with wheel 4 in the controller's band at h > 0
    assert any(wheels_in_band_with_h_above_zero(q, 0.0) for q in states(STALL_START, straight.waypoints))
    assert cut is None or wheels_in_band_with_h_above_zero(ends[0], 0.002)  # in the planner's band
    q, _ = drive(straight, STALL_START, 10.0)
    assert np.abs(q - STALL_GOAL).max() > 0.03  # and the controller stops short of its end
    planner = Planner(MODEL, PARAMS, SETTINGS)
    repaired = Repair(planner.checker(CircleWorld(np.zeros((0, 3))))).plan(STALL_START, straight)
    assert np.array_equal(repaired.waypoints[-1], STALL_GOAL) and repaired.precise[:-1].all()
    assert not any(wheels_in_band_with_h_above_zero(q, 0.0) for q in states(STALL_START, repaired.waypoints))
    q, worst = drive(repaired, STALL_START, 10.0)
    assert np.abs(q - STALL_GOAL).max() <= 2e-3 and worst <= 0.0  # reached, balanced throughout


def test_a_plan_without_a_broken_stretch_is_left_as_it_is():
    # legs folding well clear of any band edge (both towards +y_b, h_b about -0.06 m)
    plan = Plan(PlanStatus.PLANNED, np.array([[0.3, 0.1, 0.2, 0.6, -2.0], [0.6, 0.1, 0.2, 0.8, -2.1]]), 0.0)
    check = Planner(MODEL, PARAMS, SETTINGS).checker(CircleWorld(np.zeros((0, 3))))
    start = np.array([0.0, 0.0, 0.0, 0.5236, -2.2689])
    assert not any(wheels_in_band_with_h_above_zero(q, 0.002) for q in states(start, plan.waypoints))
    assert Repair(check).plan(start, plan) is plan

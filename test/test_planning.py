"""planning/: the validity checker against hand-computed geometry and balance, the OMPL planner,
the navigator's hand-over and replanning, refusals, and the paper's narrow gap from q_f alone."""
import itertools
import math

import numpy as np
import pytest

from mirrax_control.config import ConfigError
from mirrax_control.constraints import balance_value
from mirrax_control.constraints.balance_line import SupportLine
from mirrax_control.geometry import features, features_many
from mirrax_control.kinematics import evaluate
from mirrax_control.model import load_model
from mirrax_control.params import load_params
from mirrax_control.planning import CircleWorld, load_settings, validity
from mirrax_control.planning.navigator import Navigator, NavState
from mirrax_control.planning.planner import Plan, Planner, PlanStatus
from mirrax_control.planning.settings import PlanningSettings
from mirrax_control.sim.planned import simulate_planned
from mirrax_control.sim.scenario import Scenario, Setpoint, load_scenario
from mirrax_control.solvers import quiet_solver
from mirrax_control.world.clearance import clearance

MODEL, PARAMS, SETTINGS = load_model(), load_params(), load_settings()
D = math.radians


def checker(obstacles, **changes):
    return Planner(MODEL, PARAMS, SETTINGS.replace(**changes)).checker(CircleWorld(np.array(obstacles)))


def test_features_many_is_features_row_by_row():
    q = np.random.default_rng(0).uniform(-3, 3, (20, 5))
    assert np.allclose(features_many(q), [features(row) for row in q], atol=1e-15)


def test_clearance_of_a_hand_placed_obstacle():
    # U shape at the origin: the front leg's outer circle (0.4005 along +y from the joint at
    # x = 0.216, radius 0.07) ends at y = 0.4705; an obstacle of r 0.05 centred 0.15 above it.
    obstacle = [0.216, 0.4005 + 0.07 + 0.1 + 0.05, 0.05]
    check = checker([obstacle])
    assert check.gaps(np.zeros((1, 5)))[0] == pytest.approx(0.1, abs=1e-12)
    assert check.valid(np.zeros(5))  # 0.1 > clearance 0.02
    close = checker([[0.216, 0.4705 + 0.01 + 0.05, 0.05]])  # 0.01 m: inside the planning clearance
    assert not close.valid(np.zeros(5)) and close.reason(np.zeros(5)) == ""  # not a hard violation


def test_reasons_name_the_broken_constraint():
    check = checker([[0.0, 0.0, 0.1]])  # on the base link
    assert "inside an obstacle" in check.reason(np.zeros(5))
    free = checker(np.zeros((0, 3)))
    assert "unbalanced" in free.reason(np.array([0, 0, 0, D(90), D(-90)]))  # the straight line
    assert "joint limits" in free.reason(np.array([0, 0, 0, -0.2, 0.0]))
    assert free.reason(np.zeros(5)) == ""


def test_a_thin_obstacle_between_two_valid_states_invalidates_the_motion():
    check = checker([[0.0, 0.0, 0.01]])
    a, b = np.array([-1.5, 0, 0, 0, 0]), np.array([1.5, 0, 0, 0, 0])
    assert check.valid(a) and check.valid(b)
    assert not check.motion_valid(a, b)  # a check of the ends alone would pass
    assert check.motion_valid(a, np.array([-1.5, -1.0, 0, 0, 0]))


def test_balance_between_two_balanced_states_is_checked():
    # (0, -80 deg) and (80, 0 deg) are balanced; half way is the symmetric fold at 40 deg, past
    # the 37.93 deg where h_b = 0 (acos(0.035 / 0.04437), the support line with d_b = 0.035).
    check = checker(np.zeros((0, 3)))
    a, b = np.array([0, 0, 0, 0, D(-80)]), np.array([0, 0, 0, D(80), 0])
    assert check.valid(a) and check.valid(b)
    assert check.balance(0.5 * (a + b)) > 0.0
    assert not check.motion_valid(a, b)
    # every fold on the way to 20 deg keeps h_b <= -0.0067 (within the 0.005 planning margin);
    # at 30 deg h_b = -0.0034: balanced, but inside the margin
    assert check.motion_valid(np.zeros(5), np.array([0, 0, 0, D(20), D(-20)]))
    assert not check.motion_valid(np.zeros(5), np.array([0, 0, 0, D(30), D(-30)]))


def candidate_rows_max(a, b, samples=201):
    """The largest h of the controller's own support-line rows (support wheel and candidates,
    constraints/balance_line.py) on a dense sampling of the straight motion a -> b."""
    rows = SupportLine(MODEL, PARAMS)
    return max(float(np.max(rows.rows(evaluate(MODEL, a + t * (b - a)), np.zeros((0, 3))).h))
               for t in np.linspace(0.0, 1.0, samples))


def test_a_motion_where_a_candidate_wheel_goes_positive_is_invalid(monkeypatch):
    # Both ends keep every row <= -0.005 m, but on the way the inner wheel W2 comes within a
    # control step of taking over with h > 0 (the controller's row then forbids that h to grow,
    # and the robot stalls at the kink): the motion must not be part of a plan. The controller's
    # own band (no widening), so that the certificate between checked states is what rejects it.
    monkeypatch.setattr(validity, "CANDIDATE_BAND", 0.0)
    check = checker(np.zeros((0, 3)))
    a, b = np.array([0, 0, 0, 0.4086, -0.6764]), np.array([0, 0, 0, 0.3773, -0.5441])
    assert check.valid(a) and check.valid(b)
    assert candidate_rows_max(a, b) > 1e-4
    assert not check.motion_valid(a, b)
    # and every accepted motion near that kink keeps every row <= 0 between its ends
    rng = np.random.default_rng(1)
    accepted = 0
    for _ in range(150):
        a = np.array([0, 0, 0, *rng.uniform([0.2, -0.8], [0.6, -0.4])])
        b = a + [0, 0, 0, *rng.uniform(-0.15, 0.15, 2)]
        if check.valid(a) and check.valid(b) and check.motion_valid(a, b):
            accepted += 1
            assert candidate_rows_max(a, b) <= 1e-9, (a, b)
    assert accepted >= 20


def eq19_candidates(q):
    """By hand from the kinematics: (h, in_band) of each wheel at q, Eq. (19) through that wheel,
    h = d_b - (p_com,y - p_w,y) (legs both towards +y_b, sigma = +1), and whether its |y_b| is
    within the planner's widened candidate band of the nearest wheel's: one control step of both
    wheels at the leg rate limit, dt u_max (L_i + min L), plus CANDIDATE_BAND."""
    state = evaluate(MODEL, q)
    y, com_y = state.wheels[:, 1], state.com[1]
    assert com_y >= 0.0 and np.all(y >= 0.0)  # the sigma = +1 case
    band = PARAMS.dt * 0.8 * (MODEL.wheel_distance + MODEL.wheel_distance.min()) + validity.CANDIDATE_BAND
    return PARAMS.balance_margin - (com_y - y), y - y.min() <= band


def test_a_motion_on_which_a_wheel_enters_the_candidate_band_with_h_above_0_is_invalid():
    # Both ends are valid (every candidate h <= 0, h_b <= -margin). At a, wheel W4 is a
    # candidate with h = 0; its h grows as the legs move, to +4.4 mm where W4 leaves the band
    # (s = 0.149), and the planning value jumps down there: the Lipschitz bound between two
    # checked states on either side of the jump does not hold.
    check = checker(np.zeros((0, 3)))
    a, b = np.array([0, 0, 0, 0.81, -1.501]), np.array([0, 0, 0, 0.87151, -1.41863])
    check.anchors = [a, b]
    assert check.valid(a) and check.valid(b)
    s = np.linspace(0.0, 1.0, 2001)
    h, band = (np.array(column) for column in zip(*(eq19_candidates(a + t * (b - a)) for t in s)))
    broken = band[:, 3] & (h[:, 3] > 0.0)  # W4 a candidate with h > 0
    assert broken.any() and not broken[0] and not broken[-1]
    assert 0.002 < h[broken, 3].max() < 0.006
    assert not check.motion_valid(a, b)
    # the rest of the motion, from just after W4 has left the band: every state is fine
    after = np.flatnonzero(broken)[-1] + 10
    assert np.all(h[after:, 2] <= 0.0) and not band[after:, 3].any()
    assert check.motion_valid(a + s[after] * (b - a), b)


def test_a_plan_around_a_wall_is_valid_and_ends_exactly_at_the_goal():
    wall = np.array([[0.9, y, 0.1] for y in np.arange(-0.6, 0.61, 0.15)])
    start, goal = np.zeros(5), np.array([1.8, 0.0, 0.0, 0.3, -0.3])
    planner = Planner(MODEL, PARAMS, SETTINGS)
    check = planner.checker(CircleWorld(wall))
    assert not check.motion_valid(start, goal)
    plan = planner.plan(start, goal, CircleWorld(wall))
    assert plan.ok, plan.message
    assert np.array_equal(plan.waypoints[-1], goal)
    # the waypoints lie on the planned segments: densely sampled (every 5 mm of robot motion),
    # they keep the hard constraints by the core's own measures (not the planner's checker)
    path = np.vstack([start, plan.waypoints])
    dense = np.vstack([check.interpolate(a, b, 0.005) for a, b in itertools.pairwise(path)])
    assert min(clearance(MODEL, q, wall) for q in dense) >= 0.0
    assert max(balance_value(MODEL, PARAMS, evaluate(MODEL, q)) for q in dense) <= 0.0
    assert np.all((dense[:, 3:] >= MODEL.joint_lower) & (dense[:, 3:] <= MODEL.joint_upper))
    steps = [check.bound(a, b) for a, b in zip(plan.waypoints[:-1], plan.waypoints[1:])]
    assert max(steps) <= SETTINGS.waypoint_spacing + 1e-9


@pytest.mark.parametrize("phi2, status", [(1e-4, PlanStatus.PLANNED), (0.05, PlanStatus.INVALID_START)])
def test_a_leg_measured_a_hair_past_its_limit_is_planned_from_the_limit(phi2, status):
    # phi2's upper limit is 0 (config); a leg resting there reads +1e-4 after noise and the
    # discrete-time joint rows: planned from 0. 0.05 rad (5x the 0.01 rad slack) past: refused.
    start = np.array([0.0, 0.0, 0.0, 0.0, phi2])
    plan = Planner(MODEL, PARAMS, SETTINGS).plan(start, np.array([0.3, 0.0, 0.0, 0.0, 0.0]),
                                                 CircleWorld(np.zeros((0, 3))))
    assert plan.status is status, plan.message
    if status is PlanStatus.PLANNED:
        assert np.all(plan.waypoints[:, 4] <= 0.0)


@pytest.mark.parametrize("goal, why", [
    (np.array([1.0, 0.0, 0.0, 0.0, 0.0]), "inside an obstacle"),
    (np.array([0.0, 0.0, 0.0, D(90), D(-90)]), "unbalanced"),
])
def test_a_goal_no_plan_can_reach_is_refused(goal, why):
    plan = Planner(MODEL, PARAMS, SETTINGS).plan(np.zeros(5) + [-1, 0, 0, 0, 0], goal,
                                                 CircleWorld(np.array([[1.0, 0.0, 0.2]])))
    assert plan.status is PlanStatus.INVALID_GOAL and why in plan.message
    assert plan.plan_time < 0.5 and len(plan.waypoints) == 0
    nav = Navigator(SETTINGS)
    nav.set_goal(goal, 0.0)
    request = nav.request(np.zeros(5))
    nav.accept(request, plan, 0.0)
    assert nav.state is NavState.REFUSED and why in nav.status
    assert nav.setpoint(np.zeros(5), 1.0) is None  # hold still: no wandering towards it


def test_navigator_hands_over_within_the_tolerance_and_replans_when_stalled():
    nav = Navigator(SETTINGS.replace(handover_xy=0.1, handover_angle=0.2, stall_time=2.0, max_replans=1))
    goal = np.array([1.0, 0, 0, 0, 0])
    waypoints = np.array([[0.5, 0, 0, 0, 0], [0.5, 0.5, 0, 0, 0], goal])
    nav.set_goal(goal, 0.0)
    assert nav.setpoint(np.zeros(5), 0.0) is None  # planning: hold still
    request = nav.request(np.zeros(5))
    assert nav.request(np.zeros(5)) is None  # one request per plan wanted
    nav.accept(request, Plan(PlanStatus.PLANNED, waypoints, 0.1), 0.0)
    assert np.array_equal(nav.setpoint(np.zeros(5), 0.0), waypoints[0])
    assert np.array_equal(nav.setpoint(np.array([0.45, 0, 0, 0, 0.19]), 0.1), waypoints[1])  # within
    assert np.array_equal(nav.setpoint(np.array([0.5, 0.39, 0, 0, 0]), 0.2), waypoints[1])  # 0.11 m: not
    # the last waypoint is the goal, exact: no hand-over past it
    assert np.array_equal(nav.setpoint(np.array([0.5, 0.45, 0, 0, 0]), 0.3), goal)
    assert np.array_equal(nav.setpoint(np.array([0.95, 0, 0, 0, 0]), 0.4), goal)
    stuck = np.array([0.7, 0.3, 0, 0, 0])
    for t in np.arange(0.5, 3.0, 0.1):  # no progress for stall_time
        nav.setpoint(stuck, t)
    assert nav.state is NavState.REPLANNING and "stalled" in nav.status
    again = nav.request(stuck)
    assert np.array_equal(again.start, stuck)
    nav.accept(again, Plan(PlanStatus.NO_PLAN, np.zeros((0, 5)), 5.0, "no plan found in 5 s"), 3.0)
    assert nav.state is NavState.TRACKING and "old path kept" in nav.status  # nothing better found
    assert np.array_equal(nav.setpoint(stuck, 3.1), goal)  # still its current waypoint
    for t in np.arange(3.2, 6.0, 0.1):  # stalled again: max_replans (1) used up
        nav.setpoint(stuck, t)
    assert nav.state is NavState.NO_PLAN and "replans exhausted" in nav.status  # the direct set-point
    assert np.array_equal(nav.setpoint(stuck, 6.1), goal)


def test_a_first_search_out_of_time_is_tried_again_then_the_direct_setpoint():
    # RRTConnect is random: a first search that ran out of time is run again (a fresh search,
    # counted as a replan) while the robot holds still; after max_replans, the direct set-point
    nav = Navigator(SETTINGS.replace(max_replans=2))
    goal, q = np.array([1.0, 0, 0, 0, 0]), np.zeros(5)
    nav.set_goal(goal, 0.0)
    timeout = Plan(PlanStatus.NO_PLAN, np.zeros((0, 5)), 5.0, "no plan found in 5 s")
    for attempt in range(2):
        nav.accept(nav.request(q), timeout, 5.0 * (attempt + 1))
        assert nav.state is NavState.PLANNING and "trying again" in nav.status
        assert nav.setpoint(q, 5.0 * (attempt + 1)) is None and nav.log.replans == attempt + 1
    nav.accept(nav.request(q), timeout, 15.0)
    assert nav.state is NavState.NO_PLAN and nav.request(q) is None
    assert np.array_equal(nav.setpoint(q, 15.0), goal)


def test_an_answer_for_an_old_goal_is_ignored():
    nav = Navigator(SETTINGS)
    nav.set_goal(np.array([1.0, 0, 0, 0, 0]), 0.0)
    old = nav.request(np.zeros(5))
    nav.set_goal(np.array([0.0, 1.0, 0, 0, 0]), 0.1)
    nav.accept(old, Plan(PlanStatus.PLANNED, np.array([[1.0, 0, 0, 0, 0]]), 0.1), 0.2)
    assert nav.state is NavState.PLANNING and nav.setpoint(np.zeros(5), 0.2) is None


def test_settings_name_a_bad_key():
    with pytest.raises(ConfigError, match="planning.algorithm"):
        SETTINGS.replace(algorithm="astar")
    with pytest.raises(ConfigError, match="planning: unknown key"):
        PlanningSettings.from_mapping({**SETTINGS.__dict__, "speed": 1})
    with pytest.raises(ConfigError, match="planning.max_replans"):
        SETTINGS.replace(max_replans=1.5)


def test_narrow_gap_from_the_final_setpoint_alone():
    """The paper's gap without q_I: the planner's waypoints get the robot there, and the
    controller keeps every constraint at every sample."""
    scenario = load_scenario(load_settings.__globals__["cfg"].default_config_path().parent
                             / "scenarios" / "narrow_gap_planned.yaml")
    assert len(scenario.setpoints) == 1
    with quiet_solver():
        result = simulate_planned(scenario, MODEL, PARAMS, SETTINGS)
    final = scenario.setpoints[-1].q
    assert np.hypot(*(result.q[-1, :2] - final[:2])) <= 0.05
    assert np.max(np.abs(result.q[-1, 3:] - final[3:])) <= 0.05
    assert result.clearance.min() >= 0.0 and result.h_balance.max() <= 0.0
    assert result.ok.all() and result.planning.replans <= SETTINGS.max_replans
    plan = result.planning.plans[0][1]
    assert plan.ok and len(plan.waypoints) > 1
    # without the planner the same set-point is not reached: the gap is in the way
    direct = Scenario(start=scenario.start, setpoints=(Setpoint(q=final),), obstacles=scenario.obstacles,
                      duration=scenario.duration)
    from mirrax_control.sim.simulator import simulate

    with quiet_solver():
        alone = simulate(direct, MODEL, PARAMS)
    assert np.hypot(*(alone.q[-1, :2] - final[:2])) > 0.05

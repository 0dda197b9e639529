"""The planner's travel time (Planner.travel_time) against hand values from A(q) and u_lim, the
search that keeps the fastest of its paths (ompl_setup.solve with improve_time), and the task
generator's feasibility (a plan the robot can drive within the task's duration)."""
import math

import numpy as np

from mirrax_control.model import load_model
from mirrax_control.params import load_params
from mirrax_control.planning import CircleWorld, load_settings, ompl_setup
from mirrax_control.planning.planner import Planner
from mirrax_control.planning.tasks import task

MODEL, PARAMS, SETTINGS = load_model(), load_params(), load_settings()
R, U = 0.0615, 1.5  # wheel radius (m), wheel rate limit (rad/s) of config/mirrax.yaml


def test_travel_time_of_straight_motions_by_hand():
    planner = Planner(MODEL, PARAMS, SETTINGS)
    # along x_b every wheel turns at x_dot / r
    assert math.isclose(planner.travel_time(np.array([[0, 0, 0, 0, 0], [1.0, 0, 0, 0, 0]])), 1.0 / (U * R), rel_tol=1e-9)
    # a leg alone: its outer wheel turns at L phi_dot / r (L = 0.4005 m), before phi_dot's own 0.8 rad/s
    legs = np.array([[0, 0, 0, 0, 0], [0, 0, 0, 1.0, 0]])
    assert math.isclose(planner.travel_time(legs), 0.4005 / R / U, rel_tol=1e-9)
    # diagonal: two wheels at (x_dot + y_dot) / r, so 1 m at 45 deg takes sqrt(2) times as long
    diagonal = np.array([[0, 0, 0, 0, 0], [math.sqrt(0.5), math.sqrt(0.5), 0, 0, 0]])
    assert math.isclose(planner.travel_time(diagonal), math.sqrt(2.0) / (U * R), rel_tol=1e-9)


def test_the_search_keeps_its_fastest_path():
    wall = np.array([[0.9, y, 0.1] for y in np.arange(-0.6, 0.61, 0.15)])
    start, goal = np.zeros(5), np.array([1.8, 0.0, 0.0, 0.3, -0.3])
    settings = SETTINGS.replace(improve_time=1.0, checks_per_second=2500.0)  # 2500 checks: any load
    check = Planner(MODEL, PARAMS, settings).checker(CircleWorld(wall))
    check.anchors = [start, goal]
    seen = []

    def cost(path):  # each later path costs more: the first one must be kept
        seen.append(path.copy())
        return float(len(seen))

    path = ompl_setup.solve(MODEL, settings, check, start, goal, cost)
    assert path is not None and check.path_valid(path)
    assert len(seen) >= 2  # searched again after the first path, within improve_time
    assert np.array_equal(path, seen[0])


def test_a_task_is_kept_only_when_its_plan_can_be_driven_in_its_duration():
    planner = Planner(MODEL, PARAMS, SETTINGS.replace(time_limit=5.0))
    kept = task("wall", 0, MODEL, PARAMS, planner, duration=120.0)
    assert kept is not None
    path = np.vstack([kept.scenario.start, kept.plan.waypoints])
    # no wheel turns slower than |dx| + |dy| over r needs, so the drive takes at least the x-y
    # length over U r: a lower bound that the kept plan meets within 120 s
    xy = float(np.sum(np.hypot(*np.diff(path[:, :2], axis=0).T)))
    assert xy / (U * R) <= 120.0
    # the same task in 5 s (0.46 m at full speed; its goal is farther): not feasible, dropped
    assert math.hypot(*(kept.scenario.setpoints[-1].q[:2] - kept.scenario.start[:2])) > 5.0 * U * R
    assert task("wall", 0, MODEL, PARAMS, planner, duration=5.0) is None

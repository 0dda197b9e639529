"""The planner's two path-quality and reproducibility pieces: the search's limits counted in
validity checks (ompl_setup.Clock, settings.checks_per_second: the same search on a loaded
machine as on an idle one) and the travel-time shortcuts (planning/shortcut.py), against
hand values of the travel time (x_dot / r per wheel, Planner.travel_time's own hand test)."""
import math
import subprocess
import sys
import textwrap

import numpy as np

from mirrax_control.model import load_model
from mirrax_control.params import load_params
from mirrax_control.planning import CircleWorld, load_settings, ompl_setup
from mirrax_control.planning.planner import Planner
from mirrax_control.planning.shortcut import shortcut

MODEL, PARAMS, SETTINGS = load_model(), load_params(), load_settings()
R, U = 0.0615, 1.5  # wheel radius (m), wheel rate limit (rad/s) of config/mirrax.yaml
# a ring of circles round the goal at (2, 0): the goal is clear and balanced but unreachable
RING = np.array([[2.0 + 0.75 * math.cos(a), 0.75 * math.sin(a), 0.1]
                 for a in np.linspace(0.0, 2 * math.pi, 24, endpoint=False)])


def counted(check):
    """check with its state and motion checks counted in calls[0]."""
    calls = [0]
    valid, motion = check.valid, check.motion_valid

    def count_valid(q):
        calls[0] += 1
        return valid(q)

    def count_motion(a, b):
        calls[0] += 1
        return motion(a, b)

    check.valid, check.motion_valid = count_valid, count_motion
    return calls


def test_a_search_on_the_check_clock_stops_after_its_budget_of_checks():
    # no path exists, so the search runs to its limit: 0.4 s at 1000 checks/s is 400 checks
    # (plus the iteration under way when the condition is read), whatever the wall clock says
    settings = SETTINGS.replace(checks_per_second=1000.0, time_limit=0.4, improve_time=0.0)
    start, goal = np.zeros(5), np.array([2.0, 0.0, 0.0, 0.0, 0.0])
    check = Planner(MODEL, PARAMS, settings).checker(CircleWorld(RING))
    check.anchors = [start, goal]
    assert check.valid(goal)
    calls = counted(check)
    assert ompl_setup.solve(MODEL, settings, check, start, goal, lambda p: 0.0) is None
    assert 400 <= calls[0] <= 420


def test_the_check_clock_reads_checks_over_the_rate_and_the_wall_clock_otherwise():
    clock = ompl_setup.Clock(250.0)
    clock.checks = 100
    assert clock.now() == 0.4
    assert not clock.until(0.5)()  # the termination condition, read as OMPL reads it
    clock.checks = 125
    assert clock.until(0.5)()
    wall = ompl_setup.Clock(0.0)
    wall.checks = 10**9
    assert not wall.until(wall.now() + 60.0)()


SAME_PLAN = textwrap.dedent("""
    import sys, time
    import numpy as np
    from mirrax_control.model import load_model
    from mirrax_control.params import load_params
    from mirrax_control.planning import CircleWorld, load_settings
    from mirrax_control.planning.planner import Planner
    from mirrax_control.planning import validity
    slow = float(sys.argv[1])  # s of sleep per state check: a machine that much busier
    if slow:
        valid = validity.ValidityChecker.valid
        validity.ValidityChecker.valid = lambda self, q: (time.sleep(slow), valid(self, q))[1]
    settings = load_settings().replace(checks_per_second=2000.0, time_limit=2.0, improve_time=0.3)
    wall = np.array([[0.9, y, 0.1] for y in np.arange(-0.6, 0.61, 0.15)])
    plan = Planner(load_model(), load_params(), settings).plan(
        np.zeros(5), np.array([1.8, 0.0, 0.0, 0.3, -0.3]), CircleWorld(wall))
    print(plan.status.value, np.round(plan.waypoints, 9).tolist())
""")


def test_the_same_seed_gives_the_same_plan_on_a_busy_machine():
    # two processes, one with every state check 2 ms slower: the same checks, the same path
    out = [subprocess.run([sys.executable, "-c", SAME_PLAN, slow], capture_output=True, text=True,
                          timeout=120, check=True).stdout for slow in ("0", "0.002")]
    assert out[0].startswith("planned") and out[0] == out[1]


def test_shortcuts_cut_a_detour_in_free_space_to_the_straight_run():
    planner = Planner(MODEL, PARAMS, SETTINGS)
    check = planner.checker(CircleWorld(np.zeros((0, 3))))
    detour = np.array([[0, 0, 0, 0, 0], [0.5, 0.8, 0, 0, 0], [1.0, -0.6, 0, 0, 0], [2.0, 0, 0, 0, 0]], float)
    check.anchors = [detour[0], detour[-1]]
    out = shortcut(detour, check, planner.travel_time, 200, np.random.default_rng(0), 0.25)
    assert np.array_equal(out[0], detour[0]) and np.array_equal(out[-1], detour[-1])
    assert check.path_valid(out)
    # 2 m along x_b: every wheel at x_dot / r, 2 / (U r) s (the straight run, by hand)
    assert math.isclose(planner.travel_time(out), 2.0 / (U * R), rel_tol=1e-6)


def test_shortcuts_fold_while_driving():
    # fold the front leg by 0.6 rad first, then drive 2 m: the fold alone costs 0.4005 * 0.6 /
    # (r U) s on top of the drive (by hand); folded while driving, the path is faster, and no
    # faster than 2 m at x_dot = U r, the lower bound of every wheel
    planner = Planner(MODEL, PARAMS, SETTINGS)
    check = planner.checker(CircleWorld(np.zeros((0, 3))))
    given = np.array([[0, 0, 0, 0, 0], [0, 0, 0, 0.6, 0], [2.0, 0, 0, 0.6, 0]], float)
    check.anchors = [given[0], given[-1]]
    out = shortcut(given, check, planner.travel_time, 300, np.random.default_rng(1), 0.25)
    assert check.path_valid(out)
    before, after = planner.travel_time(given), planner.travel_time(out)
    assert math.isclose(before - planner.travel_time(given[1:]), 0.4005 * 0.6 / (U * R), rel_tol=1e-6)
    assert 2.0 / (U * R) - 1e-9 <= after < before - 0.5 * 0.4005 * 0.6 / (U * R)


def test_shortcuts_never_cut_through_an_obstacle():
    # round a post on the straight line: faster after the shortcuts, valid, and slower than the
    # straight run through the post (2 / (U r) s) that they must not take
    planner = Planner(MODEL, PARAMS, SETTINGS)
    check = planner.checker(CircleWorld(np.array([[1.0, 0.0, 0.1]])))
    given = np.array([[0, 0, 0, 0, 0], [0.3, 1.0, 0, 0, 0], [1.7, 1.0, 0, 0, 0], [2.0, 0, 0, 0, 0]], float)
    check.anchors = [given[0], given[-1]]
    assert check.path_valid(given) and not check.motion_valid(given[0], given[-1])
    out = shortcut(given, check, planner.travel_time, 300, np.random.default_rng(2), 0.25)
    assert check.path_valid(out)
    after = planner.travel_time(out)
    assert 2.0 / (U * R) < after < planner.travel_time(given)

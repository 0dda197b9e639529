"""The ROS-free mode logic of setpoint_node."""
import math

import numpy as np
import pytest

from mirrax_control.modes import (
    RELEASE,
    SAFE_MODES,
    SEVERITY,
    GoalError,
    Mode,
    ModeLogic,
    Tolerances,
    blocking_mode,
    is_fresh,
)

GOAL = np.array([1.0, 0.0, 0.0, 0.5, -0.5])
MOVING = np.array([0.05, 0.0, 0.0, 0.0, 0.0])
STILL = np.zeros(5)


def error(dx: float = 0.0, dtheta: float = 0.0, dleg: float = 0.0) -> GoalError:
    return GoalError.of(GOAL + [dx, 0.0, dtheta, dleg, 0.0], GOAL)


def test_goal_error_wraps_theta_and_takes_the_larger_leg():
    e = GoalError.of(np.array([0.0, 0.0, math.pi - 0.01, 0.1, -0.3]),
                     np.array([0.3, 0.4, -math.pi + 0.01, 0.0, 0.0]))
    assert e.xy == pytest.approx(0.5)
    assert e.theta == pytest.approx(0.02)
    assert e.legs == pytest.approx(0.3)
    assert e.normalised(Tolerances(0.5, 0.02, 0.3)) == pytest.approx(math.sqrt(3.0))


def test_fresh_and_blocking():
    assert not is_fresh(1.0, None, 0.25)
    assert is_fresh(1.0, 0.8, 0.25)
    assert not is_fresh(1.0, 0.7, 0.25)
    assert blocking_mode(False, True) is Mode.STALE_INPUT
    assert blocking_mode(False, False) is Mode.STALE_INPUT
    assert blocking_mode(True, False) is Mode.WAITING
    assert blocking_mode(True, True) is None
    assert blocking_mode(True, True, stopped=True) is Mode.STOPPED   # the operator's stop first
    assert blocking_mode(False, False, stopped=True) is Mode.STOPPED
    assert SAFE_MODES == {Mode.WAITING, Mode.REACHED, Mode.STALE_INPUT, Mode.SOLVER_FAILURE,
                          Mode.STOPPED, Mode.PLANNING, Mode.GOAL_REFUSED}  # planner: hold still
    assert set(SEVERITY) == set(Mode)


@pytest.mark.parametrize("kwargs, reached", [
    ({"dx": 0.049}, True), ({"dx": 0.051}, False), ({"dtheta": 0.051}, False),
    ({"dleg": -0.051}, False), ({"dx": 0.04, "dtheta": 0.04, "dleg": 0.04}, True)])
def test_reached_within_every_tolerance(kwargs, reached):
    logic = ModeLogic(Tolerances(), stall_time=5.0, still_speed=0.005)
    assert (logic.update(0.0, error(**kwargs), True, MOVING, False) is Mode.REACHED) == reached


def test_reached_has_hysteresis_and_resets_on_a_new_goal():
    logic = ModeLogic(Tolerances(), stall_time=5.0, still_speed=0.005)
    assert logic.update(0.0, error(dx=0.04), True, STILL, False) is Mode.REACHED
    assert logic.update(0.1, error(dx=0.09), True, STILL, False) is Mode.REACHED
    assert logic.update(0.2, error(dx=0.05 * RELEASE + 0.01), True, STILL, False) is Mode.TRACKING
    logic.update(0.3, error(dx=0.04), True, STILL, False)
    logic.reset()
    assert logic.update(0.4, error(dx=0.09), True, STILL, False) is Mode.TRACKING


def test_solver_failure():
    logic = ModeLogic(Tolerances(), stall_time=5.0, still_speed=0.005)
    assert logic.update(0.0, error(dx=0.0), False, STILL, False) is Mode.SOLVER_FAILURE


def test_balance_limited_needs_an_active_balance_row_and_no_motion():
    logic = ModeLogic(Tolerances(), stall_time=5.0, still_speed=0.005)
    assert logic.update(0.0, error(dleg=0.3), True, STILL, True) is Mode.BALANCE_LIMITED
    assert logic.update(0.1, error(dleg=0.3), True, MOVING, True) is Mode.TRACKING
    assert logic.update(0.2, error(dleg=0.3), True, STILL, False) is Mode.TRACKING


def test_stalled_after_stall_time_without_progress():
    logic = ModeLogic(Tolerances(), stall_time=2.0, still_speed=0.005)
    assert logic.update(0.0, error(dx=0.5), True, MOVING, False) is Mode.TRACKING
    assert logic.update(1.9, error(dx=0.499), True, MOVING, False) is Mode.TRACKING
    assert logic.update(2.0, error(dx=0.499), True, MOVING, False) is Mode.STALLED
    # progress (0.1 normalised = 5 mm at 0.05 m tolerance) restarts the clock
    assert logic.update(2.1, error(dx=0.49), True, MOVING, False) is Mode.TRACKING
    assert logic.update(4.0, error(dx=0.49), True, MOVING, False) is Mode.TRACKING
    assert logic.update(4.2, error(dx=0.49), True, MOVING, False) is Mode.STALLED
    logic.reset()
    assert logic.update(4.3, error(dx=0.49), True, MOVING, False) is Mode.TRACKING


def test_leaving_reached_does_not_count_as_stalled():
    logic = ModeLogic(Tolerances(), stall_time=2.0, still_speed=0.005)
    logic.update(0.0, error(dx=0.5), True, MOVING, False)
    logic.update(1.0, error(dx=0.01), True, STILL, False)
    assert logic.update(10.0, error(dx=0.2), True, MOVING, False) is Mode.TRACKING


def test_an_input_exactly_input_timeout_old_is_still_fresh():
    # 1/4 s steps: exact in binary, so the age equals the timeout exactly
    assert is_fresh(1.25, 1.0, 0.25)
    assert not is_fresh(1.375, 1.0, 0.25)
    assert is_fresh(1.0, 1.0, 0.0) and not is_fresh(1.0, 1.0, -0.125)


def test_the_modes_names_and_severities_as_published_on_diagnostics():
    """msg_docs/setpoint_node.md: the mode strings and their /diagnostics level."""
    names = {"waiting": "ok", "tracking": "ok", "reached": "ok", "planning": "ok",
             "stale_input": "error", "solver_failure": "error", "goal_refused": "error",
             "balance_limited": "warn", "stalled": "warn", "stopped": "warn"}
    assert {Mode(name).value: SEVERITY[Mode(name)] for name in names} == names
    assert len(Mode) == len(names)


def test_reached_holds_within_release_tolerances_in_every_component():
    logic = ModeLogic(Tolerances(), stall_time=5.0, still_speed=0.005)
    assert logic.update(0.0, GoalError(0.05, 0.05, 0.05), True, STILL, False) is Mode.REACHED  # <=
    # once reached: up to RELEASE = 2 tolerances in each component (0.1 m, 0.1 rad, 0.1 rad)
    assert logic.update(0.1, GoalError(0.1, 0.1, 0.1), True, STILL, False) is Mode.REACHED
    for leaving in (GoalError(0.101, 0.0, 0.0), GoalError(0.0, 0.101, 0.0), GoalError(0.0, 0.0, 0.101)):
        logic.update(0.2, GoalError(0.04, 0.0, 0.0), True, STILL, False)
        assert logic.update(0.3, leaving, True, STILL, False) is Mode.TRACKING
        # left: back to the plain tolerances
        assert logic.update(0.4, GoalError(0.06, 0.0, 0.0), True, STILL, False) is Mode.TRACKING


def test_a_solver_failure_forgets_reached_and_the_stall_clock():
    logic = ModeLogic(Tolerances(), stall_time=2.0, still_speed=0.005)
    logic.update(0.0, error(dx=0.04), True, STILL, False)
    assert logic.update(0.1, error(dx=0.04), False, STILL, False) is Mode.SOLVER_FAILURE
    assert logic.update(0.2, error(dx=0.09), True, STILL, False) is Mode.TRACKING  # no hysteresis
    logic.update(1.0, error(dx=0.5), True, MOVING, False)
    logic.update(2.5, error(dx=0.5), False, MOVING, False)  # the clock of 1.0 is forgotten
    assert logic.update(3.5, error(dx=0.5), True, MOVING, False) is Mode.TRACKING
    assert logic.update(5.5, error(dx=0.5), True, MOVING, False) is Mode.STALLED


def test_progress_must_exceed_a_tenth_of_the_normalised_error():
    """Tolerance 1/8 m: the normalised error is 8 xy (exact: a power of two)."""
    tol = Tolerances(xy=0.125)
    logic = ModeLogic(tol, stall_time=2.0, still_speed=0.005)
    assert logic.update(0.0, GoalError(1.0, 0.0, 0.0), True, MOVING, False) is Mode.TRACKING  # 8.0
    # 0.5 better: progress, the clock restarts at 1.5
    assert logic.update(1.5, GoalError(0.9375, 0.0, 0.0), True, MOVING, False) is Mode.TRACKING
    assert logic.update(3.0, GoalError(0.9375, 0.0, 0.0), True, MOVING, False) is Mode.TRACKING
    assert logic.update(3.5, GoalError(0.9375, 0.0, 0.0), True, MOVING, False) is Mode.STALLED
    logic.reset()
    logic.update(0.0, GoalError(1.0, 0.0, 0.0), True, MOVING, False)
    just = GoalError((8.0 - 0.1) / 8.0, 0.0, 0.0)  # exactly 0.1 better, not more: no progress
    assert just.normalised(tol) == 8.0 - 0.1
    assert logic.update(1.5, just, True, MOVING, False) is Mode.TRACKING
    assert logic.update(2.0, just, True, MOVING, False) is Mode.STALLED  # the clock of 0.0 ran on
    better = GoalError(7.8 / 8.0, 0.0, 0.0)  # 0.2 better
    assert logic.update(2.5, better, True, MOVING, False) is Mode.TRACKING
    assert logic.update(4.0, better, True, MOVING, False) is Mode.TRACKING


def test_balance_limited_below_still_speed_in_every_component():
    logic = ModeLogic(Tolerances(), stall_time=5.0, still_speed=0.005)
    for k in range(5):
        rate = np.zeros(5)
        rate[k] = -0.005  # at still_speed: moving
        assert logic.update(0.0, error(dleg=0.3), True, rate, True) is Mode.TRACKING
        rate[k] = -0.0049
        assert logic.update(0.0, error(dleg=0.3), True, rate, True) is Mode.BALANCE_LIMITED


def test_normalised_error_and_within_by_hand():
    tol = Tolerances(0.5, 0.02, 0.3)
    e = GoalError(0.25, 0.04, 0.9)  # 0.5, 2 and 3 tolerances
    assert e.normalised(tol) == pytest.approx(math.sqrt(0.25 + 4.0 + 9.0))
    assert GoalError(0.75, 0.0, 0.0).normalised(tol) == pytest.approx(1.5)
    assert GoalError(0.0, 0.03, 0.0).normalised(tol) == pytest.approx(1.5)
    assert GoalError(0.0, 0.0, 0.45).normalised(tol) == pytest.approx(1.5)
    assert GoalError(0.5, 0.02, 0.3).within(tol)              # the default factor is 1
    assert not GoalError(0.6, 0.0, 0.0).within(tol)
    assert GoalError(0.6, 0.0, 0.0).within(tol, factor=1.5)

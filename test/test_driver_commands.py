"""driver_node's command check, leg clamp and stale-command hold (nodes/driver_commands.py),
against values worked by hand. Times and the timeout are multiples of 1/8 s, exact in binary, so
an age equal to the timeout is exactly the timeout (still fresh: stale is older than it)."""
import math

import numpy as np
import pytest

from mirrax_control.nodes.driver_commands import Commands, command_problem

TIMEOUT = 0.25
WHEEL_LIMIT = 5.0  # rad/s (driver_node's wheel_velocity_limit; above the rates used below)
LEG_MIN, LEG_MAX = (-1.0, -0.5), (1.0, 2.0)  # a different range per leg: an index swap shows


@pytest.mark.parametrize("data, length, problem", [
    ([0.0, 1.0, -1.0, 1e308], 4, ""),
    ([0.1, 0.2], 2, ""),
    ([0.1, 0.2, 0.3], 4, "field data has 3 values, expected 4 (names)"),
    ([0.1, 0.2, 0.3, 0.4, 0.5], 4, "field data has 5 values, expected 4 (names)"),
    ([], 2, "field data has 0 values, expected 2 (names)"),
    ([0.0, 0.0, math.nan, 0.0], 4, "field data[2] = nan is not finite"),
    ([math.inf, 0.0], 2, "field data[0] = inf is not finite"),
    ([0.0, -math.inf], 2, "field data[1] = -inf is not finite"),
    ([0.0, math.nan, math.inf, 0.0], 4, "field data[1] = nan is not finite"),  # the first one
])
def test_a_command_needs_its_length_of_finite_values(data, length, problem):
    assert command_problem(data, length, "names") == problem


@pytest.mark.parametrize("command, stored, clamped", [
    ([1e308, -1e308, 0.5, -6.0], [5.0, -5.0, 0.5, -5.0], True),  # 1e308 x gear / unit is inf
    ([5.0, -5.0, 0.0, 1.0], [5.0, -5.0, 0.0, 1.0], False),       # at the limit: unchanged
    ([0.1, 0.2, 0.3, 5.0 + 1e-9], [0.1, 0.2, 0.3, 5.0], True),
])
def test_wheels_are_clamped_to_the_wheel_limit(command, stored, clamped):
    c = Commands(WHEEL_LIMIT, LEG_MIN, LEG_MAX)
    assert c.take_wheels(np.array(command), 1.0) is clamped
    np.testing.assert_array_equal(c.wheels, stored)
    wheels, _, _ = c.goals(1.0, TIMEOUT, np.zeros(2))
    np.testing.assert_array_equal(wheels, stored)


@pytest.mark.parametrize("command, stored, clamped", [
    ([5.0, -5.0], [1.0, -0.5], True),     # each leg to its own limit
    ([-5.0, 5.0], [-1.0, 2.0], True),
    ([0.3, 1.5], [0.3, 1.5], False),
    ([1.0, -0.5], [1.0, -0.5], False),    # at the limits: unchanged
    ([-1.0, 2.0], [-1.0, 2.0], False),
    ([0.3, 2.0 + 1e-9], [0.3, 2.0], True),
])
def test_legs_are_clamped_to_each_legs_limits(command, stored, clamped):
    c = Commands(WHEEL_LIMIT, LEG_MIN, LEG_MAX)
    assert c.take_legs(np.array(command), 1.0) is clamped
    np.testing.assert_array_equal(c.legs, stored)
    assert c.leg_time == 1.0


def test_without_any_command_the_wheels_stop_and_the_legs_hold_where_measured():
    c = Commands(WHEEL_LIMIT, LEG_MIN, LEG_MAX)
    measured = np.array([0.1, 0.2])
    wheels, legs, just_stale = c.goals(0.0, TIMEOUT, measured)
    np.testing.assert_array_equal(wheels, [0, 0, 0, 0])
    np.testing.assert_array_equal(legs, [0.1, 0.2])
    assert not just_stale  # never had a command: nothing went stale


def test_a_wheel_command_is_used_until_it_is_older_than_the_timeout():
    c = Commands(WHEEL_LIMIT, LEG_MIN, LEG_MAX)
    legs = np.zeros(2)
    c.take_wheels(np.array([1.0, -2.0, 3.0, -4.0]), 1.0)
    for now in (1.0, 1.125, 1.25):  # ages 0, 1/8 and exactly the timeout
        wheels, _, just_stale = c.goals(now, TIMEOUT, legs)
        np.testing.assert_array_equal(wheels, [1.0, -2.0, 3.0, -4.0])
        assert not just_stale
    wheels, _, just_stale = c.goals(1.375, TIMEOUT, legs)  # 3/8 s old
    np.testing.assert_array_equal(wheels, [0, 0, 0, 0])
    assert just_stale  # reported once, at the first stale cycle
    wheels, _, just_stale = c.goals(1.5, TIMEOUT, legs)
    np.testing.assert_array_equal(wheels, [0, 0, 0, 0])
    assert not just_stale
    c.take_wheels(np.array([0.5, 0.5, 0.5, 0.5]), 2.0)  # commands again, then stale again
    wheels, _, just_stale = c.goals(2.0, TIMEOUT, legs)
    np.testing.assert_array_equal(wheels, [0.5, 0.5, 0.5, 0.5])
    assert not just_stale
    assert c.goals(2.5, TIMEOUT, legs)[2]


def test_a_stale_leg_command_holds_the_legs_where_they_were_at_the_first_stale_cycle():
    c = Commands(WHEEL_LIMIT, LEG_MIN, LEG_MAX)
    c.take_wheels(np.ones(4), 1.0)
    c.take_legs(np.array([0.3, 0.4]), 1.0)
    position = np.array([0.0, 0.0, 0.0, 0.0, 0.1, 0.2])  # the chain's joint positions
    _, legs, _ = c.goals(1.25, TIMEOUT, position[4:6])    # exactly the timeout: still the command
    np.testing.assert_array_equal(legs, [0.3, 0.4])
    _, legs, _ = c.goals(1.375, TIMEOUT, position[4:6])   # stale: held where measured
    np.testing.assert_array_equal(legs, [0.1, 0.2])
    position[4:6] = [0.15, 0.25]                          # the legs sag on: the hold stays put
    _, legs, _ = c.goals(1.5, TIMEOUT, position[4:6])
    np.testing.assert_array_equal(legs, [0.1, 0.2])
    c.take_legs(np.array([0.5, 0.6]), 2.0)                # a new command ends the hold
    _, legs, _ = c.goals(2.0, TIMEOUT, position[4:6])
    np.testing.assert_array_equal(legs, [0.5, 0.6])
    position[4:6] = [0.45, 0.55]
    _, legs, _ = c.goals(2.5, TIMEOUT, position[4:6])     # stale again: held at the new position
    np.testing.assert_array_equal(legs, [0.45, 0.55])


def test_wheels_and_legs_go_stale_independently():
    c = Commands(WHEEL_LIMIT, LEG_MIN, LEG_MAX)
    c.take_wheels(np.full(4, 2.0), 1.0)
    c.take_legs(np.array([0.3, 0.4]), 1.25)
    wheels, legs, _ = c.goals(1.375, TIMEOUT, np.array([0.1, 0.2]))  # wheels 3/8 s, legs 1/8 s old
    np.testing.assert_array_equal(wheels, [0, 0, 0, 0])
    np.testing.assert_array_equal(legs, [0.3, 0.4])
    c.take_wheels(np.full(4, 2.0), 1.625)
    wheels, legs, _ = c.goals(1.625, TIMEOUT, np.array([0.1, 0.2]))  # legs 3/8 s old
    np.testing.assert_array_equal(wheels, [2, 2, 2, 2])
    np.testing.assert_array_equal(legs, [0.1, 0.2])


def test_after_a_reconnect_the_legs_hold_where_they_are_measured_then():
    c = Commands(WHEEL_LIMIT, LEG_MIN, LEG_MAX)
    np.testing.assert_array_equal(c.goals(1.0, TIMEOUT, np.array([0.1, 0.2]))[1], [0.1, 0.2])
    c.release_hold()  # the servos were re-initialised and may have moved
    np.testing.assert_array_equal(c.goals(1.125, TIMEOUT, np.array([0.7, 0.8]))[1], [0.7, 0.8])

"""A command's age from its DDS source timestamp (nodes/qos.publish_time), against ages worked by
hand, and what the driver's command store makes of it: a command that arrives late by more than
the command timeout, however late, is stale (wheels zero), never fresh."""
import numpy as np
import pytest

from mirrax_control.nodes.driver_commands import Commands
from mirrax_control.nodes.qos import publish_time

NOW = 100.0             # s, time.monotonic() when the command is taken
CLOCK = 1_700_000_000_000_000_000  # ns, the node's system clock at that moment
TIMEOUT = 0.2           # s, command_timeout


@pytest.mark.parametrize("age", [0.0, 0.05, 0.5, 1.01, 3.0, 60.0])
def test_a_stamped_command_is_as_old_as_its_stamp(age):
    when, _ = publish_time(NOW, CLOCK, CLOCK - round(age * 1e9))
    assert when == pytest.approx(NOW - age, abs=1e-9)


@pytest.mark.parametrize("age, stale", [(0.05, False), (0.19, False), (0.5, True), (1.01, True),
                                        (3.0, True)])
def test_the_driver_stops_the_wheels_for_a_command_older_than_its_timeout(age, stale):
    commands = Commands(2.0, [-1.0, -1.0], [1.0, 1.0])
    when, _ = publish_time(NOW, CLOCK, CLOCK - round(age * 1e9))
    commands.take_wheels(np.full(4, 2.0), when)
    wheels, _, _ = commands.goals(NOW, TIMEOUT, np.zeros(2))
    np.testing.assert_array_equal(wheels, np.zeros(4) if stale else np.full(4, 2.0))


def test_a_command_over_a_second_old_is_named_with_its_stamp_and_age():
    stamp = CLOCK - 3_000_000_000
    _, problem = publish_time(NOW, CLOCK, stamp)
    assert str(stamp) in problem and "3.00 s old" in problem
    assert publish_time(NOW, CLOCK, CLOCK - 500_000_000)[1] == ""


def test_without_a_stamp_or_with_one_ahead_the_arrival_time_stands_in():
    assert publish_time(NOW, CLOCK, 0) == (NOW, "")
    assert publish_time(NOW, CLOCK, CLOCK + 50_000_000) == (NOW, "")  # 50 ms: within MAX_SKEW
    when, problem = publish_time(NOW, CLOCK, CLOCK + 2_000_000_000)
    assert when == NOW and "2.000 s ahead" in problem

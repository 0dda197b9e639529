"""setpoint_node over real DDS: what runs a cycle. trigger input runs one on each pose (low
latency), its watchdog sends the safe command when poses stop; trigger timer runs every cycle
from the timer. Domain ids 38-41.

Timing: what the node decides is checked against its own clock at each cycle (Cycles records
it), and waits are on conditions and counts of events, so that a busy machine (pytest --load N)
delays the tests but does not fail them. Wall-clock margins are left to mirrax-bench --ros."""
import math
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from ros_helpers import ros
from setpoint_helpers import (
    LATENCY_BOUND,
    PERIOD,
    WATCHDOG,
    Cycles,
    FakeRobot,
    assert_stale_exactly_when_an_input_is_old,
    diag_values,
    goal,
    make_node,
    moving,
    pose_arrivals,
    robot_after_tick,
)
from std_msgs.msg import Float64MultiArray

from mirrax_control.modes import Mode
from mirrax_control.nodes.setpoint_node import WHEEL_TOPIC


def test_trigger_input_runs_a_cycle_on_each_pose_with_low_latency():
    with ros(38) as r:
        node = make_node(r)
        cycles = Cycles(node)
        arrivals = pose_arrivals(node)
        wheels = r.listen(Float64MultiArray, WHEEL_TOPIC)
        diags = r.listen(DiagnosticArray, "/diagnostics")
        robot = robot_after_tick(r, wheels)  # the watchdog's tick: no input yet
        goal(r)
        assert r.spin_until(lambda: node.mode is Mode.TRACKING and moving(wheels.last), 5.0)
        mark, first, start = len(cycles.events), len(arrivals), time.monotonic()
        assert r.spin_until(lambda: len(arrivals) >= first + 40, 20.0)  # 2 s at 20 Hz, unloaded
        window = cycles.since(mark)
        inputs = [c.now for c in window if c.source == "input"]
        taken = arrivals[first:]
        assert set(inputs) <= set(taken)  # an input cycle runs in the pose's own callback
        assert np.all(np.diff(inputs) >= 0.5 * PERIOD - 1e-9)  # at most at the rate
        previous = [max((t for t in inputs if t < a), default=-math.inf) for a in taken]
        for a, before in zip(taken, previous):  # a pose a period after the last cycle runs one
            assert a - before < PERIOD or a in inputs, (a, before)
        assert len(inputs) >= 0.5 * len(taken)
        for c in window:  # the watchdog runs a cycle only when no pose did for 1.5 periods
            if c.source == "timer":
                assert c.now - max((t for t in inputs if t < c.now), default=-math.inf) >= WATCHDOG
        # the status of a tracking cycle (a busy machine may leave the last one stale)
        assert r.spin_until(lambda: "backend" in diag_values(diags.last), 5.0)
        values = diag_values(diags.last)
        assert values["trigger"] == "input"
        # the default solver, no fallback
        assert (values["backend"], values["fallback"], values["fallbacks"]) == ("daqp", "False", "0")
        poses_at = np.array(robot.pose_times)  # the probe's clock: pose published -> command received
        commands = np.array([t for t in wheels.times if t >= start])
        newest = poses_at[np.searchsorted(poses_at, commands, side="right") - 1]
        assert np.median(commands - newest) < LATENCY_BOUND


@pytest.mark.parametrize("domain, stop", [(39, "silent"), (40, "nan")])
def test_trigger_input_watchdog_sends_the_safe_command_when_poses_stop(domain, stop):
    with ros(domain) as r:
        node = make_node(r)
        cycles = Cycles(node)
        arrivals = pose_arrivals(node)
        robot = FakeRobot(r.probe, period=PERIOD)
        wheels = r.listen(Float64MultiArray, WHEEL_TOPIC)
        goal(r)
        assert r.spin_until(lambda: moving(wheels.last), 5.0)
        if stop == "silent":
            robot.send_pose = False
        else:
            robot.nan_x = True  # dropped poses run no cycle
        mark, taken, in_flight = len(cycles.events), len(arrivals), len(robot.pose_times)
        assert r.spin_until(lambda: len(cycles.since(mark, Mode.STALE_INPUT)) >= 8
                            and not moving(wheels.last), 5.0)
        after = cycles.since(mark)
        assert_stale_exactly_when_an_input_is_old(after)
        # only the poses already sent (in flight on a busy machine) may still run a cycle
        assert len(arrivals) - taken <= in_flight - taken
        assert sum(c.source == "input" for c in after) <= len(arrivals) - taken
        assert all(c.source == "timer" for c in after if c.mode is Mode.STALE_INPUT)
        n = len(wheels.messages)
        assert r.spin_until(lambda: len(wheels.messages) >= n + 8, 5.0)  # the watchdog goes on
        assert not any(moving(m) for m in wheels.messages[n - 1:])
        assert node.mode is Mode.STALE_INPUT


def test_trigger_timer_runs_every_cycle_from_the_timer():
    with ros(41) as r:
        node = make_node(r, trigger="timer")
        wheels = r.listen(Float64MultiArray, WHEEL_TOPIC)
        diags = r.listen(DiagnosticArray, "/diagnostics")
        robot_after_tick(r, wheels)
        goal(r)
        assert r.spin_until(lambda: node.mode is Mode.TRACKING and moving(wheels.last), 5.0)
        n = node.cycles
        assert r.spin_until(lambda: node.cycles >= n + 20 and diags.last is not None
                            and int(diag_values(diags.last)["cycles"]) >= n + 20, 10.0)
        values = diag_values(diags.last)
        assert values["trigger"] == "timer" and values["input_cycles"] == "0"
        assert values["timer_cycles"] == values["cycles"] != "0"
        # each pose waits for the next tick (~45 ms at this phase): why trigger input is the default
        assert float(values["latency_p50_ms"]) > 1e3 * LATENCY_BOUND, values


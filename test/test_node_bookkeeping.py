"""setpoint_node's ROS-free bookkeeping: the input-trigger schedule and input freshness."""
import numpy as np

from mirrax_control.nodes.inputs import Inputs
from mirrax_control.nodes.schedule import CycleSchedule


def test_schedule_runs_at_most_at_the_rate_and_restarts_after_the_watchdog():
    s = CycleSchedule(0.05)
    assert s.on_input(1.0) == (True, None)          # the first pose runs at once
    assert s.on_input(1.02) == (False, None)        # 20 ms later: more than half a period early
    run, late = s.on_input(1.03)                    # within half a period of 1.05: runs, not late
    assert run and late == 0.0
    run, late = s.on_input(1.11)                    # next due 1.10: 10 ms late
    assert run and abs(late - 0.01) < 1e-12
    assert not s.watchdog_due(1.11 + 0.074)         # 1.5 periods = 75 ms without a pose cycle
    assert s.watchdog_due(1.11 + 0.076)
    assert s.on_input(1.2) == (True, None)          # after the watchdog: at once, schedule anew


def test_inputs_are_fresh_only_when_both_arrived_within_the_timeout():
    inputs = Inputs("odom", "joint_states")
    assert not inputs.fresh(0.0, 0.25)
    assert inputs.stale_detail(0.0, 0.25) == "no valid odom yet; no valid joint_states yet"
    inputs.take_pose(np.zeros(3), 1.0)
    inputs.take_legs(np.zeros(2), 0.7)
    assert not inputs.fresh(1.0, 0.25)              # legs 0.3 s old
    assert inputs.stale_detail(1.0, 0.25) == "joint_states 0.30 s old (input_timeout 0.25 s)"
    inputs.take_legs(np.array([0.1, -0.2]), 0.9)
    assert inputs.fresh(1.0, 0.25)
    np.testing.assert_array_equal(inputs.q(), [0, 0, 0, 0.1, -0.2])
    inputs.lack_joints(["phi2"], ["phi1"])
    assert "lacks joints phi2 (has phi1)" in inputs.stale_detail(1.0, 0.25)


def test_diagnostics_name_the_solver_and_count_fallbacks():
    """An OSQP limited to one iteration cannot solve a step with active rows from a cold start:
    DAQP's answer is used, and /diagnostics says so."""
    from mirrax_control.controller import Controller
    from mirrax_control.model import load_model
    from mirrax_control.nodes.diagnostics import step_values
    from mirrax_control.params import load_params
    from mirrax_control.solvers import OsqpBackend, quiet_solver

    model, params = load_model(), load_params()
    goal = np.array([2.0, 0.0, 0.0, 0.0, 0.0])  # far: the wheel rate limits bind
    default = Controller(model, params)
    values = step_values(default.step(np.zeros(5), goal), default)
    assert values["backend"] == "daqp" and values["fallback"] is False and values["fallbacks"] == 0
    limited = Controller(model, params.replace(backend="osqp"), OsqpBackend(settings={"max_iter": 1}))
    with quiet_solver():
        results = [limited.step(np.zeros(5), goal) for _ in range(2)]
    first = results[0].status
    assert first.backend == "daqp" and first.fallback and first.at_limit and first.ok
    np.testing.assert_allclose(results[0].u, default.step(np.zeros(5), goal).u, atol=1e-9)
    # OSQP warm-started from DAQP's answer then solves the same QP within its one iteration
    values = step_values(results[1], limited)
    assert values["backend"] == "osqp" and values["fallback"] is False and values["fallbacks"] == 1


def test_schedule_boundaries_in_exact_quarter_periods():
    """Period 1/4 s (exact in binary): half a period early still runs; the watchdog fires at
    exactly 1.5 periods (3/8 s) without a pose cycle."""
    s = CycleSchedule(0.25)
    assert s.on_input(1.0) == (True, None)           # next due 1.25
    assert s.on_input(1.0) == (False, None)
    assert s.on_input(1.125) == (True, 0.0)          # exactly half a period early: runs; due 1.5
    assert s.on_input(1.25) == (False, None)         # due 1.5: more than half a period early
    assert s.on_input(1.5) == (True, 0.0)            # on time; due 1.75
    assert s.on_input(2.0) == (True, 0.25)           # late: due a period after now, 2.25
    assert s.on_input(2.0) == (False, None)
    assert s.on_input(2.125) == (True, 0.0)          # half a period before 2.25
    assert not s.watchdog_due(2.125 + 0.25)
    assert s.watchdog_due(2.125 + 0.375)             # 1.5 periods exactly
    assert s.on_input(2.5) == (True, None)           # after the watchdog: at once, as the first
    assert s.on_input(2.5625) == (False, None)       # due 2.75: early
    assert CycleSchedule(0.25, watchdog_periods=3.0).watchdog_due(-1e300) is True  # never ran
    w = CycleSchedule(0.25, watchdog_periods=3.0)
    w.on_input(0.0)
    assert not w.watchdog_due(0.5) and w.watchdog_due(0.75)


def test_input_ages_and_what_is_stale_by_topic():
    inputs = Inputs("pose", "joint_states")
    assert inputs.pose is None and inputs.legs is None  # the safe command then sends no legs
    assert inputs.ages(1.0) == {"pose_age_s": float("inf"), "joint_states_age_s": float("inf")}
    inputs.take_pose(np.array([1.0, 2.0, 0.5]), 1.0)
    assert inputs.stale_detail(1.0, 0.25) == "no valid joint_states yet"
    inputs.take_legs(np.array([0.1, -0.2]), 1.0)
    assert inputs.ages(1.5) == {"pose_age_s": 0.5, "joint_states_age_s": 0.5}
    assert inputs.fresh(1.25, 0.25) and inputs.stale_detail(1.25, 0.25) == ""  # exactly the timeout
    assert not inputs.fresh(1.375, 0.25)
    assert inputs.stale_detail(1.375, 0.25) == ("pose 0.38 s old (input_timeout 0.25 s); "
                                                "joint_states 0.38 s old (input_timeout 0.25 s)")
    inputs.take_pose(np.array([1.0, 2.0, 0.5]), 1.375)
    assert not inputs.fresh(1.375, 0.25)                # the pose alone is not enough
    np.testing.assert_array_equal(inputs.q(), [1.0, 2.0, 0.5, 0.1, -0.2])
    inputs.lack_joints(["phi1", "phi2"], [])
    assert inputs.stale_detail(1.375, 0.25) == ("joint_states 0.38 s old (input_timeout 0.25 s); "
                                                "joint_states lacks joints phi1, phi2 (has none)")
    inputs.lack_joints(["phi2"], ["phi1", "wheel1"])
    assert inputs.stale_detail(1.375, 0.25).endswith("lacks joints phi2 (has phi1, wheel1)")
    inputs.take_legs(np.array([0.2, -0.1]), 1.375)      # complete again
    assert inputs.fresh(1.375, 0.25) and inputs.stale_detail(1.375, 0.25) == ""

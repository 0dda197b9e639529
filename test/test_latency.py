"""Latency compensation and held commands, ROS-free: the command log, the prediction of q from
the commands since a measurement's stamp (against motions derived by hand), the stamp check of
setpoint_node's inputs, and the held rows of the QP (constraints/held.py)."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

from mirrax_control.constraints.held import held_rate_map, hold_average
from mirrax_control.controller import Controller
from mirrax_control.kinematics import actuation_matrix, evaluate
from mirrax_control.latency.commands import CommandLog
from mirrax_control.latency.predict import predict
from mirrax_control.model import load_model
from mirrax_control.nodes.conversions import InvalidField
from mirrax_control.nodes.inputs import MAX_AGE, MAX_FUTURE, measured_at
from mirrax_control.params import load_params
from mirrax_control.world.clearance import clearance

MODEL = load_model()
LEGS = np.array([0.3, -0.3])
Q0 = np.array([0.0, 0.0, 0.0, *LEGS])
TIMEOUT = 0.2  # s, the robot's command timeout


def wheels_for(q_dot, q=Q0):
    """The wheel rates of a base rate q_dot (world frame) at q, legs still: rows 1-4 of Eq. (1)."""
    return (actuation_matrix(MODEL, q) @ np.asarray(q_dot, dtype=float))[:4]


def test_a_wheel_command_moves_the_base_from_its_send_time_until_the_timeout():
    v = 0.08
    log = CommandLog(keep=5.0)
    log.add(-1.0, np.zeros(4), LEGS)                # in effect at the stamp: standing still
    log.add(0.1, wheels_for([v, 0, 0, 0, 0]), LEGS)  # then straight along x
    q = predict(MODEL, log, Q0[:3], 0.0, LEGS, 0.0, until=0.25, timeout=TIMEOUT)
    np.testing.assert_allclose(q, [v * 0.15, 0, 0, *LEGS], atol=1e-12)
    # held until the timeout (0.1 + 0.2 s), then stopped
    q = predict(MODEL, log, Q0[:3], 0.0, LEGS, 0.0, until=1.0, timeout=TIMEOUT)
    np.testing.assert_allclose(q, [v * TIMEOUT, 0, 0, *LEGS], atol=1e-12)
    # nothing before the stamp counts, and `until` at the stamp is the measurement
    np.testing.assert_array_equal(predict(MODEL, log, Q0[:3], 0.3, LEGS, 0.3, 0.3, TIMEOUT), Q0)


def test_a_turning_base_follows_the_arc_of_its_body_twist():
    """Constant wheel rates are a constant body twist (v along x_b, omega): the world path is the
    arc x = v/omega sin(omega t), y = v/omega (1 - cos(omega t))."""
    v, omega, t = 0.06, 0.5, 0.24
    log = CommandLog(keep=5.0)
    log.add(0.0, wheels_for([v, 0, omega, 0, 0]), LEGS)
    q = predict(MODEL, log, Q0[:3], 0.0, LEGS, 0.0, until=t, timeout=1.0)
    arc = [v / omega * math.sin(omega * t), v / omega * (1 - math.cos(omega * t)), omega * t]
    # the midpoint rule in steps of h = 50 ms errs by about v omega^2 h^2 t / 12 = 7.5e-7 m
    np.testing.assert_allclose(q[:3], arc, atol=2e-6)
    np.testing.assert_allclose(q[3:], LEGS, atol=1e-12)


def test_legs_approach_their_target_at_the_commanded_rate_and_hold_there():
    log = CommandLog(keep=5.0)
    target = LEGS + [0.05, -0.02]
    log.add(0.0, wheels_for([0, 0, 0, 0.5, -0.5]), target, [0.5, -0.5])
    q = predict(MODEL, log, Q0[:3], 0.0, LEGS, 0.0, until=0.06, timeout=TIMEOUT)
    # leg 1: 0.5 rad/s for 0.06 s (0.03 of its 0.05); leg 2 reached its target at 0.04 s
    np.testing.assert_allclose(q[3:], LEGS + [0.03, -0.02], atol=1e-12)
    q = predict(MODEL, log, Q0[:3], 0.0, LEGS, 0.0, until=0.15, timeout=TIMEOUT)
    np.testing.assert_allclose(q[3:], target, atol=1e-12)
    # legs measured later than the pose move only after their own stamp
    q = predict(MODEL, log, Q0[:3], 0.0, LEGS, 0.05, until=0.06, timeout=TIMEOUT)
    np.testing.assert_allclose(q[3:], LEGS + [0.005, -0.005], atol=1e-12)
    # past the timeout the robot holds its legs where they are
    q = predict(MODEL, log, Q0[:3], 0.0, LEGS, 0.19, until=1.0, timeout=TIMEOUT)
    np.testing.assert_allclose(q[3:], LEGS + [0.005, -0.005], atol=1e-12)


def test_the_log_keeps_the_command_in_effect_and_forgets_a_stepped_back_clock():
    log = CommandLog(keep=1.0)
    for k in range(50):
        log.add(0.1 * k, np.full(4, float(k)), None)
    assert [c.wheels[0] for c in log.since(4.05)] == [40.0, *range(41, 50)]
    # older than keep (before 4.9 - 1.0) is gone, but for the one in effect at 3.9
    assert log.since(3.0)[0].time == pytest.approx(3.8)
    log.add(1.0, np.zeros(4), None)              # the clock stepped back
    assert len(log) == 1


def header(sec, nanosec=0):
    return SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=nanosec))


def test_the_measurement_time_is_the_stamp_and_a_clock_fault_names_it():
    now = 1000.5
    assert measured_at(header(1000, 200_000_000), now) == pytest.approx(1000.2)
    assert measured_at(header(0), now) == now                   # unset: aged from its arrival
    assert measured_at(header(1000, 520_000_000), now) == now   # ahead within MAX_FUTURE: now
    with pytest.raises(InvalidField, match=r"header.stamp 1001.000000000 is 0.500 s ahead"):
        measured_at(header(1001), now)
    with pytest.raises(InvalidField, match=r"header.stamp 900.000000000 is 100.500 s behind"):
        measured_at(header(900), now)
    assert MAX_FUTURE < 0.1 and MAX_AGE >= 10.0  # input_timeout may be up to 10 s


def test_the_held_rate_is_the_least_squares_base_rate_of_the_wheels_with_the_legs_still():
    state = evaluate(MODEL, np.array([0.4, -0.2, 0.3, 0.6, -1.1]))
    m = held_rate_map(state)
    rng = np.random.default_rng(3)
    for v in rng.normal(size=(5, 5)):
        held = m @ v
        wheels, base = state.a[:4], state.a[:4, :3]
        # the normal equations of min |A_b x - A_w v|, and legs still
        np.testing.assert_allclose(base.T @ (base @ held[:3] - wheels @ v), 0.0, atol=1e-12)
        np.testing.assert_array_equal(held[3:], 0.0)
    # a base motion alone is held as it is
    np.testing.assert_allclose(m @ [0.1, -0.05, 0.2, 0, 0], [0.1, -0.05, 0.2, 0, 0], atol=1e-12)


def test_with_held_rows_the_command_stays_safe_after_the_legs_stop():
    """Near an obstacle, with the legs unfolding: the controller's v keeps dh/dt <= -eta h, and
    so does the average rate over the longest hold with the rows; without them that rate closes
    on the obstacle faster than Eq. (17) allows. The clearance along each rate is measured by world/clearance.py,
    not by the rows."""
    params = load_params()
    q = np.array([1.30, 0.0, 0.0, math.radians(30), math.radians(-130)])
    goal = np.array([2.3, -0.35, 0.0, 0.0, 0.0])
    obstacles = np.array([[1.2, 0.40, 0.25], [1.2, -0.40, 0.25]])

    def rate_of_clearance(rate):
        eps = 1e-6
        return (clearance(MODEL, q + eps * rate, obstacles, None)
                - clearance(MODEL, q, obstacles, None)) / eps

    hold = TIMEOUT - params.dt  # until the robot's command timeout stops the wheels
    plain = Controller(MODEL, params).step(q, goal, obstacles)
    held = Controller(MODEL, params, hold=hold).step(q, goal, obstacles)
    assert plain.status.ok and held.status.ok
    m = hold_average(plain.state, params.dt, hold)  # the average rate over the longest hold
    np.testing.assert_allclose(m, (params.dt * np.eye(5) + hold * held_rate_map(plain.state))
                               / TIMEOUT, atol=1e-12)
    assert any(label.startswith("held:") for label in held.status.labels.pick(
        range(len(held.status.labels))))
    c0 = clearance(MODEL, q, obstacles, None)
    bound = -params.eta_collision * c0  # the clearance's own rate bound, roughly: d' >= -eta d
    assert rate_of_clearance(m @ plain.q_dot) < bound
    assert rate_of_clearance(m @ held.q_dot) >= bound

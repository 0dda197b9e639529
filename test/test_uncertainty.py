"""Margins from uncertainty (mirrax_control/uncertainty.py) against hand-derived values, a
Monte-Carlo run of the loop they model, and the robot's own motion under a held command."""
import math

import numpy as np
import pytest
from core_helpers import FLAT, MODEL, PARAMS, q_of

from mirrax_control.config import ConfigError
from mirrax_control.constraints import balance_value
from mirrax_control.kinematics import evaluate
from mirrax_control.nodes.margins import Margins, quantized
from mirrax_control.nodes.mock_driver_node import true_rate
from mirrax_control.uncertainty import (
    STILL,
    Pairs,
    Rates,
    UncertaintyParams,
    balance_constants,
    balance_margin,
    circle_accelerations,
    circle_sigmas,
    collision_margin,
    collision_terms,
    correlation,
    delay_ok,
    injected_gain,
    locked_circle_velocities,
    near_pairs,
    noise_gain,
    prediction_error,
    q_covariance,
    slip_margins,
)
from mirrax_control.world.index import SegmentIndex
from mirrax_control.world.model import Walls

UNC = UncertaintyParams(enable=True, confidence=3.0, sigma_xy=0.0, sigma_theta=0.0,
                        sigma_legs=0.0, correlation_time=0.0, slip=0.0)


def test_packaged_config_reads_and_bad_values_name_the_key():
    unc = UncertaintyParams.from_params(FLAT)
    assert unc.confidence > 0.0
    with pytest.raises(ConfigError, match=r"uncertainty\.sigma_xy"):
        UncertaintyParams.from_params({**FLAT, "uncertainty.sigma_xy": -0.01})
    with pytest.raises(ConfigError, match=r"uncertainty\.enable"):
        UncertaintyParams.from_params({**FLAT, "uncertainty.enable": 1})


def test_noise_gain_hand_values():
    # white error: g / (2 - g); a bias passes whole; deadbeat (g = 1) passes the error whole
    assert noise_gain(0.025, 0.0) == pytest.approx(0.025 / 1.975)
    assert noise_gain(0.025, 1.0) == pytest.approx(1.0)
    assert noise_gain(1.0, 0.0) == pytest.approx(1.0)
    # g 0.5, a 0.5: 0.5 (1 + 0.25) / (1.5 (1 - 0.25)) = 0.625 / 1.125
    assert noise_gain(0.5, 0.5) == pytest.approx(0.625 / 1.125)
    assert noise_gain(0.0, 0.0) == 1.0  # no VFI gain: no filtering assumed
    assert correlation(0.05, 0.0) == 0.0 and correlation(0.05, 0.05) == pytest.approx(math.exp(-1.0))


@pytest.mark.parametrize("g, a", [(0.025, 0.0), (0.05, 0.8), (0.3, 0.5)])
def test_noise_gain_matches_a_monte_carlo_run_of_the_loop(g, a):
    """y' = (1 - g) y + g e with an AR(1) e of unit variance: var(y) over many samples."""
    rng = np.random.default_rng(1)
    n, runs = 4000, 200
    e = np.zeros(runs)
    y = np.zeros(runs)
    samples = []
    for k in range(n):
        e = a * e + math.sqrt(1.0 - a * a) * rng.standard_normal(runs)
        y = (1.0 - g) * y + g * e
        if k > 10.0 / g:  # past the transient
            samples.append(y.copy())
    var = float(np.var(np.array(samples)))
    assert var == pytest.approx(noise_gain(g, a), rel=0.1)


@pytest.mark.parametrize("g", [0.025, 0.05, 0.3])
def test_injected_gain_matches_a_monte_carlo_run_of_the_position_loop(g):
    """y' = (1 - g)(y + e), white e of unit variance (a leg commanded from its measured angle)."""
    rng = np.random.default_rng(4)
    runs, y, samples = 200, np.zeros(200), []
    for k in range(6000):
        y = (1.0 - g) * (y + rng.standard_normal(runs))
        if k > 10.0 / g:
            samples.append(y.copy())
    assert float(np.var(np.array(samples))) == pytest.approx(injected_gain(g), rel=0.1)
    # hand value: g = 0.05 -> 0.95^2 / (0.05 * 1.95)
    assert injected_gain(0.05) == pytest.approx(0.9025 / 0.0975)


def test_circle_sigmas_hand_values():
    state = evaluate(MODEL, np.zeros(5))
    sx = 0.01
    # x and y only: every circle moves with the base
    sig = circle_sigmas(state, q_covariance(np.diag([sx ** 2, (sx / 2) ** 2, 0.0]), 0.0))
    assert sig == pytest.approx(np.full(len(sig), sx))
    # yaw only: |p_i - base| sigma_theta; base circle x_b = 0.2 -> 0.2; leg 2's outer circle at
    # joint (0.216, 0) + 0.4005 (-sin 0, cos 0) -> hypot(0.216, 0.4005)
    st = 0.02
    sig = circle_sigmas(state, q_covariance(np.diag([0.0, 0.0, st ** 2]), 0.0))
    base = list(MODEL.circle_offset[MODEL.circle_leg < 0])
    assert sig[base.index(0.2)] == pytest.approx(0.2 * st)
    outer2 = int(np.flatnonzero((MODEL.circle_leg == 1) & (MODEL.circle_offset == 0.4005))[0])
    assert sig[outer2] == pytest.approx(math.hypot(0.216, 0.4005) * st)
    # legs only: l sigma_legs on a leg circle, 0 on the base
    sig = circle_sigmas(state, q_covariance(np.zeros((3, 3)), 0.01))
    assert sig[outer2] == pytest.approx(0.4005 * 0.01)
    assert sig[base.index(0.2)] == pytest.approx(0.0, abs=1e-12)


def test_balance_constants_hand_values_and_bound_the_real_h_b():
    # c = (0.3 * 0.23 + 1.15 * (0.1215 + 0.4005)) / (2.87 + 2 * 0.3 + 4 * 1.15), L = 0.4005
    c = (0.3 * 0.23 + 1.15 * 0.522) / 8.07
    grad, curv = balance_constants(MODEL)
    assert grad == pytest.approx(math.hypot(c + 0.4005, c))
    assert curv == pytest.approx(2 * c + 0.4005)
    rng = np.random.default_rng(2)
    h = 1e-4
    for _ in range(200):
        q = q_of(rng.uniform(0, 178), rng.uniform(-178, 0))
        def hb(dq, q=q):
            return balance_value(MODEL, PARAMS, evaluate(MODEL, q + dq))
        if abs(hb(np.zeros(5)) - hb(np.array([0, 0, 0, 1e-3, 1e-3]))) > 1e-2:
            continue  # the support wheel switches here: h_b has a kink, no derivative
        g = [(hb(np.eye(5)[3 + j] * h) - hb(-np.eye(5)[3 + j] * h)) / (2 * h) for j in (0, 1)]
        assert math.hypot(*g) <= grad + 1e-6
        for j in (0, 1):
            second = (hb(np.eye(5)[3 + j] * 1e-3) - 2 * hb(np.zeros(5)) + hb(-np.eye(5)[3 + j] * 1e-3)) / 1e-6
            assert abs(second) <= curv + 1e-3


def test_circle_accelerations_bound_the_motion_under_a_held_command():
    """The mock's kinematics (legs at the commanded rate, base by least squares of the wheels),
    integrated finely for H = 0.3 s (a 0.25 s old pose and a period) from random q under random
    held commands within u_lim: every circle stays within a_i t^2 / 2 of its straight-line
    prediction, a_i at the start state from the largest rates of the motion (the node takes the
    largest of its recent commands)."""
    rng = np.random.default_rng(3)
    u_lim = PARAMS.u_lim
    horizon, n = 0.3, 150
    dt = horizon / n
    for _ in range(100):
        q = np.array([*rng.uniform(-1, 1, 2), rng.uniform(-np.pi, np.pi),
                      rng.uniform(0, 3.0), rng.uniform(-3.0, 0)])
        state = evaluate(MODEL, q)
        v = state.a_pinv @ (rng.uniform(-1, 1, 6) * u_lim)  # a commanded u = A v, as the QP's
        u = state.a @ v
        u *= 1.0 / max(1.0, float(np.max(np.abs(u) / u_lim)))
        p0 = state.circles.copy()
        rate0 = (state.circles_jac @ true_rate(MODEL, q, u[:4], u[4:])).copy()
        x, path, rates = q.copy(), [], Rates.of(true_rate(MODEL, q, u[:4], u[4:]))
        for k in range(1, n + 1):
            mid = x + 0.5 * dt * true_rate(MODEL, x, u[:4], u[4:])
            x = x + dt * true_rate(MODEL, mid, u[:4], u[4:])
            rates = rates.max(Rates.of(true_rate(MODEL, x, u[:4], u[4:])))
            path.append((k * dt, evaluate(MODEL, x).circles))
        bound = circle_accelerations(MODEL, rates, state)
        for t, circles in path:
            deviation = np.linalg.norm(circles - (p0 + rate0 * t), axis=1)
            assert np.all(deviation <= 0.5 * bound * t * t + 1e-9), (q, u, t)


# B r at phi = 0 (the U shape), written from robot-model.md: wheel k at p_k = (x_joint, l_k), rolling
# along e = (1, 0), axle along the leg (0, 1), rollers -45, +45, -45, +45 deg: row k =
# [1, tan g_k, -p_ky + tan g_k p_kx] (omega_k r = (e + tan g a).(v + theta_dot S p_k)).
U_ROWS = np.array([[1.0, -1.0, -0.4005 + 0.216], [1.0, 1.0, -0.1215 - 0.216],
                   [1.0, -1.0, -0.1215 - 0.216], [1.0, 1.0, -0.4005 + 0.216]])


def test_circle_accelerations_hand_values():
    # yaw 0.5 rad/s, base 0.1 m/s, leg 2 at 0.8 rad/s, leg 1 still, at phi = 0 (theta = 0)
    state = evaluate(MODEL, np.zeros(5))
    a = circle_accelerations(MODEL, Rates(0.1, 0.5, (0.0, 0.8)), state)
    # rows of B' v_b: leg 2's wheels W3 (l 0.1215, |p| <= 0.216 + 0.1215) and W4 (0.4005):
    # 0.8 (sqrt 2 (0.1 + 0.5 |p|) + l 0.5) / r; leg 1's rows 0
    rows = [0.8 * (math.sqrt(2) * (0.1 + 0.5 * (0.216 + l)) + 0.5 * l) / 0.0615 for l in (0.1215, 0.4005)]
    turn = math.hypot(*rows)
    b_pinv = 0.0615 * np.linalg.pinv(U_ROWS)  # B^+ = r (B r)^+
    base = list(MODEL.circle_offset[MODEL.circle_leg < 0])
    # base circle at x_b = 0.2: J_base = [[1, 0, 0], [0, 1, 0.2]]; theta_dot v + theta_dot^2 0.2
    gain = np.linalg.norm(np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.2]]) @ b_pinv, 2)
    assert a[base.index(0.2)] == pytest.approx(0.05 + 0.25 * 0.2 + gain * turn, rel=1e-7)
    # leg 2's outer circle at (0.216, 0.4005): + 2 theta_dot l phi_dot + l phi_dot^2, lever
    # |anchor| + l
    outer2 = int(np.flatnonzero((MODEL.circle_leg == 1) & (MODEL.circle_offset == 0.4005))[0])
    gain = np.linalg.norm(np.array([[1.0, 0.0, -0.4005], [0.0, 1.0, 0.216]]) @ b_pinv, 2)
    assert a[outer2] == pytest.approx(0.05 + 0.25 * (0.216 + 0.4005) + 2 * 0.5 * 0.4005 * 0.8
                                      + 0.4005 * 0.64 + gain * turn, rel=1e-7)
    # legs still: no turning of the base rate; still robot: nothing
    still_legs = circle_accelerations(MODEL, Rates(0.1, 0.5, (0.0, 0.0)), state)
    assert still_legs[base.index(0.2)] == pytest.approx(0.05 + 0.25 * 0.2)
    assert np.all(circle_accelerations(MODEL, STILL, state) == 0.0)


def test_margins_hand_values():
    state = evaluate(MODEL, np.zeros(5))
    params = PARAMS  # dt 0.05, eta_o 0.5, eta_b 1
    rates = Rates(0.1, 0.5, (0.0, 0.8))
    accel = circle_accelerations(MODEL, rates, state)
    # no uncertainty, no age: the second-order term of one period
    assert collision_margin(MODEL, params, UNC, state, None, 0.0, rates) == pytest.approx(
        0.5 * float(accel.max()) * 0.05 ** 2)
    # white pose noise only on x, y: k sqrt(g / (2 - g)) sigma with g = 0.025, plus that term
    cov = np.diag([0.01 ** 2, 0.01 ** 2, 0.0])
    expected = 3.0 * math.sqrt(0.025 / 1.975) * 0.01 + 0.5 * accel * (0.1 + 0.05) ** 2
    assert collision_margin(MODEL, params, UNC, state, cov, 0.1, rates) == pytest.approx(
        float(expected.max()))
    # the configured sigmas stand in for a missing covariance
    unc = UncertaintyParams(True, 3.0, 0.01, 0.0, 0.0, 0.0, 0.0)
    assert collision_margin(MODEL, params, unc, state, None, 0.1, rates) == pytest.approx(
        float(expected.max()))
    # legs' noise, still robot: k sqrt((1 - g)^2 / (g (2 - g))) l sigma_legs on the outer leg circle
    unc = UncertaintyParams(True, 3.0, 0.0, 0.0, 0.001, 0.0, 0.0)
    assert collision_margin(MODEL, params, unc, state, None, 0.0, STILL) == pytest.approx(
        3.0 * math.sqrt(0.975 ** 2 / (0.025 * 1.975)) * 0.4005 * 0.001)
    # balance: k sqrt((1 - g)^2 / (g (2 - g))) G sigma_legs + C phi_dot^2 T^2 / 2, g = 0.05
    grad, curv = balance_constants(MODEL)
    assert balance_margin(MODEL, params, unc, rates) == pytest.approx(
        3.0 * math.sqrt(0.9025 / 0.0975) * grad * 0.001 + 0.5 * curv * 0.8 ** 2 * 0.05 ** 2)
    # predicted to now (latency compensation): the curvature of the period only, whatever the age
    assert collision_margin(MODEL, params, UNC, state, None, 0.2, rates, None, True) == pytest.approx(
        0.5 * float(accel.max()) * 0.05 ** 2)
    off = UncertaintyParams(False, 3.0, 0.01, 0.01, 0.01, 0.0, 0.5)
    assert collision_margin(MODEL, params, off, state, cov, 0.1, rates) == 0.0
    assert balance_margin(MODEL, params, off, rates) == 0.0
    assert delay_ok(0.5, 0.15) and not delay_ok(1.0, 0.4)


def test_slip_blends_in_the_motion_with_the_wheels_locked():
    """The mock's q_dot under slip s is (1 - s) q_dot_commanded + s q_dot_locked, exactly: the
    circles' velocities of the difference are s times locked_circle_velocities."""
    rng = np.random.default_rng(5)
    for _ in range(50):
        q = np.array([0.0, 0.0, rng.uniform(-3, 3), rng.uniform(0, 3.0), rng.uniform(-3.0, 0)])
        state = evaluate(MODEL, q)
        u = state.a @ (state.a_pinv @ (rng.uniform(-1, 1, 6) * PARAMS.u_lim))
        s = 0.2
        slipped = true_rate(MODEL, q, (1.0 - s) * u[:4], u[4:])
        commanded = true_rate(MODEL, q, u[:4], u[4:])
        np.testing.assert_allclose(state.circles_jac @ (slipped - (1.0 - s) * commanded),
                                   s * locked_circle_velocities(state, u[4:]), atol=1e-12)
    # pure translation: nothing with the wheels locked
    state = evaluate(MODEL, np.zeros(5))
    np.testing.assert_allclose(locked_circle_velocities(state, np.zeros(2)), 0.0)


def test_slip_margins_hand_values():
    """Both legs turning at w = 0.5 rad/s at phi = 0, wheels locked: B r v = -C r phi_dot =
    (0.4005, 0.1215, 0.1215, 0.4005) w has the exact solution theta_dot = 0.279 / 0.153 w
    (rows 1 - 3), x_dot = 0.261 (1 + 0.279 / 0.153) w (rows 1 + 2), y_dot = 0: the circle at the
    base centre moves at (0.73694 w, 0)."""
    state = evaluate(MODEL, np.zeros(5))
    w = 0.5
    centre = list(MODEL.circle_offset[MODEL.circle_leg < 0]).index(0.0)
    vx = 0.261 * (1.0 + 0.279 / 0.153) * w
    np.testing.assert_allclose(locked_circle_velocities(state, np.array([w, w]))[centre], [vx, 0.0],
                               atol=1e-9)
    np.testing.assert_allclose(np.linalg.solve(U_ROWS[:3], [0.4005 * w, 0.1215 * w, 0.1215 * w]),
                               [vx, 0.0, 0.279 / 0.153 * w], atol=1e-9)  # the hand solution
    unc = UncertaintyParams(True, 3.0, 0.0, 0.0, 0.0, 0.0, 0.2)
    rates = Rates.of(np.array([0.0, 0.0, 0.0, w, w]), state)
    # no world: s |v| / ((1 - s) eta_o) = 0.2 vx / (0.8 * 0.5) in any direction
    free = slip_margins(PARAMS, unc, rates, None, len(MODEL.circle_leg))
    assert free[centre, 0] == pytest.approx(0.2 * vx / 0.4)
    # an obstacle ahead (+x) of the centre circle is pushed towards, one behind is not
    ahead = np.array([[state.circles[centre, 0] + 0.3, 0.0, 0.1]])
    behind = np.array([[state.circles[centre, 0] - 0.3, 0.0, 0.1]])
    for obstacle, expected in ((ahead, 0.2 * vx / 0.4), (behind, 0.0)):
        pairs = Pairs.of(MODEL, PARAMS, state, obstacle, None)
        np.testing.assert_allclose(pairs.normals[centre, 0], [-np.sign(obstacle[0, 0]), 0.0], atol=1e-12)
        assert pairs.gaps[centre, 0] == pytest.approx(0.3 - 0.07 - 0.1)
        slip = slip_margins(PARAMS, unc, rates, pairs.normals, len(MODEL.circle_leg))
        assert slip[centre, 0] == pytest.approx(expected, abs=1e-8)
    # a wall along y at x = 0.5: the gap to its capsule (half thickness 0.01), the normal -x
    wall = np.array([[0.5, -1.0, 0.5, 1.0, 0.01]])
    pairs = Pairs.of(MODEL, PARAMS, state, None, wall)
    assert pairs.gaps[centre, 0] == pytest.approx(0.5 - 0.07 - 0.01)
    np.testing.assert_allclose(pairs.normals[centre, 0], [-1.0, 0.0], atol=1e-12)
    # the still robot: no slip margin
    assert np.all(slip_margins(PARAMS, unc, STILL, pairs.normals, len(MODEL.circle_leg)) == 0.0)


def test_prediction_error_hand_values():
    """s age (|locked| + v + theta_dot |r_i| + l_i phi_dot_i): the base circle at x_b = 0.2 with
    a locked velocity (0.3, 0.4), v 0.1, yaw 0.5, s 0.2, age 0.1: 0.2 0.1 (0.5 + 0.1 + 0.1)."""
    base = list(MODEL.circle_offset[MODEL.circle_leg < 0])
    i = base.index(0.2)
    locked = np.zeros((1, len(MODEL.circle_leg), 2))
    locked[0, i] = (0.3, 0.4)
    unc = UncertaintyParams(True, 3.0, 0.0, 0.0, 0.0, 0.0, 0.2)
    error = prediction_error(MODEL, unc, Rates(0.1, 0.5, (0.0, 0.0), locked), (len(MODEL.circle_leg), 2), 0.1)
    assert error[i].tolist() == pytest.approx([0.2 * 0.1 * 0.7] * 2)
    outer2 = int(np.flatnonzero((MODEL.circle_leg == 1) & (MODEL.circle_offset == 0.4005))[0])
    error = prediction_error(MODEL, unc, Rates(0.0, 0.0, (0.0, 0.8), locked), (len(MODEL.circle_leg), 1), 0.1)
    assert error[outer2, 0] == pytest.approx(0.2 * 0.1 * 0.4005 * 0.8)  # l phi_dot, nothing locked there
    assert np.all(prediction_error(MODEL, UNC, Rates(0.1, 0.5, (0.0, 0.0), locked), (10, 1), 0.1) == 0.0)


def test_only_near_pairs_count():
    """(1 - eta_o H) g < 2 m + E: eta_o 0.5, H 0.2, m 0.01, E 0.005 -> g < 0.025 / 0.9."""
    required = np.array([[0.01, 0.01]])
    near = near_pairs(required, np.array([0.005]), np.array([[0.0277, 0.0278]]), 0.5, 0.2)
    assert near.tolist() == [[True, False]]
    assert near_pairs(required, np.zeros(1), np.array([[5.0, 5.0]]), 0.5, 2.0).all()  # eta H >= 1
    # a far obstacle leaves the margin 0; a near one gives its pair's m
    state = evaluate(MODEL, np.zeros(5))
    unc = UncertaintyParams(True, 3.0, 0.01, 0.0, 0.0, 0.0, 0.0)
    far = Pairs.of(MODEL, PARAMS, state, np.array([[5.0, 0.0, 0.1]]), None)
    assert collision_margin(MODEL, PARAMS, unc, state, None, 0.0, STILL, far) == 0.0
    close = Pairs.of(MODEL, PARAMS, state, np.array([[0.0, -0.2, 0.1]]), None)
    terms = collision_terms(MODEL, PARAMS, unc, state, None, 0.0, STILL, close)
    assert terms.margin == pytest.approx(3.0 * math.sqrt(0.025 / 1.975) * 0.01)  # sigma_i = sigma_xy
    assert terms.near[:, 0].any() and not terms.near[:, 0].all()


def test_margins_count_a_wall_of_setpoint_nodes_walls_index():
    """nodes/margins.Margins.step with the node's world (obstacles, world.model.Walls): a wall
    1 cm from the base circle at x_b = 0.2 (the robot still, at its goal) is a near pair, and the
    margin is that circle's noise term, k sqrt(g / (2 - g)) sigma_xy (white, no yaw)."""
    unc = UncertaintyParams(True, 3.0, 0.01, 0.0, 0.0, 0.0, 0.0)
    keeper = Margins(MODEL, unc)
    q = np.zeros(5)
    wall = np.array([[0.2 + 0.07 + 0.01 + 0.005, -0.3, 0.2 + 0.07 + 0.01 + 0.005, 0.0, 0.005]])
    walls = Walls(SegmentIndex(wall), np.zeros((0, 5)))
    keeper.take_pose(0.0, None, 0.0)
    controller = keeper.build(keeper.apply(PARAMS))
    _, result = keeper.step(controller, PARAMS, 0.0, q, q, np.zeros((0, 3)), walls)
    assert result.status.ok
    assert keeper.breakdown()["margin_near_pairs"] >= 1
    assert keeper.collision == pytest.approx(quantized(3.0 * math.sqrt(0.025 / 1.975) * 0.01))
    # the same wall far away: nothing near, no margin
    far = Walls(SegmentIndex(wall + np.array([5.0, 0.0, 5.0, 0.0, 0.0])), np.zeros((0, 5)))
    keeper.step(controller, PARAMS, 0.05, q, q, np.zeros((0, 3)), far)
    assert keeper.collision == 0.0 and keeper.breakdown()["margin_near_pairs"] == 0

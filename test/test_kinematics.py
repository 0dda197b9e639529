"""Kinematics (Eq. 1-2): positions by hand, every analytic Jacobian against central finite
differences, and A(q) against a first-principles derivation of the wheel rates."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from core_helpers import (
    FLAT,
    MODEL,
    actuation_by_differences,
    central_diff,
    circle_centres,
    com,
    leg_dir,
    mecanum_rate,
    q_of,
    random_q,
    rot,
    wheel_centres,
)

from mirrax_control import kinematics as kin

RNG_SEED = 20220
N_RANDOM = 60
STRAIGHT = q_of(90.0, -90.0)
R = FLAT["robot.wheel_radius"]


def random_qs(n: int = N_RANDOM, seed: int = RNG_SEED) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [random_q(rng) for _ in range(n)]


def test_wheel_positions_by_hand() -> None:
    # robot-model.md: joints at x_b = -/+0.216, inner wheels 0.1215 and outer 0.4005 along the leg.
    u_shape = kin.wheel_positions(MODEL, np.zeros(2))
    np.testing.assert_allclose(u_shape, [[-0.216, 0.4005], [-0.216, 0.1215],
                                         [0.216, 0.1215], [0.216, 0.4005]], atol=1e-12)
    line = kin.wheel_positions(MODEL, STRAIGHT[3:5])
    np.testing.assert_allclose(line, [[-0.6165, 0.0], [-0.3375, 0.0],
                                      [0.3375, 0.0], [0.6165, 0.0]], atol=1e-12)


def test_wheel_positions_match_parameter_file() -> None:
    for q in random_qs(20):
        np.testing.assert_allclose(kin.wheel_positions(MODEL, q[3:5]), wheel_centres(q[3:5]), atol=1e-12)


def test_wheel_position_jacobian_matches_finite_differences() -> None:
    for q in random_qs():
        fd = central_diff(lambda phi: kin.wheel_positions(MODEL, phi), q[3:5])
        np.testing.assert_allclose(kin.wheel_position_jacobian(MODEL, q[3:5]), fd, atol=1e-8)


def test_center_of_mass_by_hand() -> None:
    # Mass 2.87 + 2 * 0.3 + 4 * 1.15 = 8.07 kg; at phi = 0 the y moment is
    # 2 * 0.3 * 0.23 + 2 * 1.15 * (0.1215 + 0.4005) = 1.3386 kg m, so y_com = 0.16587 m.
    c, _ = kin.center_of_mass(MODEL, np.zeros(2))
    np.testing.assert_allclose(c, [0.0, 1.3386 / 8.07], atol=1e-12)
    # Symmetric fold: x stays 0 and y scales with cos(phi).
    c, _ = kin.center_of_mass(MODEL, np.radians([50.0, -50.0]))
    np.testing.assert_allclose(c, [0.0, 1.3386 / 8.07 * np.cos(np.radians(50.0))], atol=1e-12)
    for q in random_qs(20):
        np.testing.assert_allclose(kin.center_of_mass(MODEL, q[3:5])[0], com(q[3:5]), atol=1e-12)


def test_center_of_mass_jacobian_matches_finite_differences() -> None:
    for q in random_qs():
        fd = central_diff(lambda phi: kin.center_of_mass(MODEL, phi)[0], q[3:5])
        np.testing.assert_allclose(kin.center_of_mass(MODEL, q[3:5])[1], fd, atol=1e-9)


def test_circle_positions_match_parameter_file() -> None:
    for q in random_qs(20):
        world, _ = kin.circle_positions(MODEL, q)
        np.testing.assert_allclose(world, circle_centres(q), atol=1e-12)


def test_circle_jacobian_matches_finite_differences() -> None:
    for q in random_qs():
        fd = central_diff(lambda qq: kin.circle_positions(MODEL, qq)[0], q)
        _, jac = kin.circle_positions(MODEL, q)
        np.testing.assert_allclose(jac, fd, atol=1e-8)


@pytest.mark.parametrize("q", random_qs(30) + [STRAIGHT, np.zeros(5)], ids=lambda q: str(np.round(q, 2)))
def test_actuation_matrix_matches_first_principles(q: np.ndarray) -> None:
    np.testing.assert_allclose(kin.actuation_matrix(MODEL, q), actuation_by_differences(q), atol=1e-7)


def test_full_column_rank_and_pseudo_inverse() -> None:
    for q in random_qs() + [STRAIGHT, np.zeros(5), q_of(0.0, -90.0), q_of(90.0, 0.0)]:
        a = kin.actuation_matrix(MODEL, q)
        assert a.shape == (6, 5)
        sv = np.linalg.svd(a, compute_uv=False)
        assert sv[-1] > 1e-3 * sv[0], q
        a_pinv = kin.pseudo_inverse(a)
        np.testing.assert_allclose(a_pinv @ a, np.eye(5), atol=1e-10)
        np.testing.assert_allclose(a_pinv, np.linalg.pinv(a), atol=1e-10)


def test_configuration_rate_inverts_actuation() -> None:
    rng = np.random.default_rng(3)
    for q in random_qs(20):
        q_dot = rng.normal(size=5)
        u = kin.actuation_matrix(MODEL, q) @ q_dot
        np.testing.assert_allclose(kin.configuration_rate(MODEL, q, u), q_dot, atol=1e-10)


@pytest.mark.parametrize("leg", [0, 1])
def test_leg_rotation_turns_its_wheels_so_they_do_not_drag(leg: int) -> None:
    # Base still, one leg rotating at rate w: each wheel centre on that leg moves at
    # dp/dphi * w (finite differences of its position); the wheel must turn at the Mecanum
    # rate of that velocity, the other leg's wheels not at all.
    w = 0.37
    for q in random_qs(20):
        q_dot = np.zeros(5)
        q_dot[3 + leg] = w
        u = kin.actuation_matrix(MODEL, q) @ q_dot
        dp = central_diff(lambda phi: wheel_centres(phi), q[3:5])[:, :, leg]  # (4, 2)
        for i, wheel_leg in enumerate(FLAT["robot.wheel_leg"]):
            if wheel_leg - 1 == leg:
                expected = mecanum_rate(dp[i] * w, q[3 + leg], FLAT["robot.roller_angle"][i], R)
                # The centre moves purely along the rolling direction: omega = -L w / r.
                assert abs(dp[i] @ leg_dir(q[3 + leg])) < 1e-8
            else:
                expected = 0.0
            assert u[i] == pytest.approx(expected, abs=1e-7)
        np.testing.assert_allclose(u[4:], q_dot[3:])


def test_driving_straight_turns_all_wheels_equally() -> None:
    v = 0.05
    u = kin.actuation_matrix(MODEL, np.zeros(5)) @ np.array([v, 0, 0, 0, 0])
    np.testing.assert_allclose(u, [v / R] * 4 + [0.0, 0.0], atol=1e-12)
    # Same along the heading when the base is turned: the wheels only see body-frame motion.
    theta = 0.7
    q_dot = np.array([v * np.cos(theta), v * np.sin(theta), 0.0, 0.0, 0.0])
    u = kin.actuation_matrix(MODEL, np.array([0.3, -0.2, theta, 0.0, 0.0])) @ q_dot
    np.testing.assert_allclose(u, [v / R] * 4 + [0.0, 0.0], atol=1e-12)


def test_sideways_and_turning_follow_the_roller_pattern() -> None:
    # At phi = 0 the rolling direction is +x_b and the axle +y_b: sideways motion v_y gives
    # omega_i = tan(gamma_i) v_y / r, alternating in sign with gamma = -45, +45, -45, +45 deg.
    v = 0.04
    u = kin.actuation_matrix(MODEL, np.zeros(5)) @ np.array([0, v, 0, 0, 0])
    np.testing.assert_allclose(u[:4], np.tan(FLAT["robot.roller_angle"]) * v / R, atol=1e-9)
    # Turning in place: wheel i's centre moves at omega z x p_i.
    w = 0.3
    u = kin.actuation_matrix(MODEL, np.zeros(5)) @ np.array([0, 0, w, 0, 0])
    for i, p in enumerate(wheel_centres(np.zeros(2))):
        expected = mecanum_rate(w * np.array([-p[1], p[0]]), 0.0, FLAT["robot.roller_angle"][i], R)
        assert u[i] == pytest.approx(expected, abs=1e-12)


def test_evaluate_bundles_consistent_values() -> None:
    q = random_qs(1, seed=5)[0]
    s = kin.evaluate(MODEL, q)
    np.testing.assert_allclose(s.a, kin.actuation_matrix(MODEL, q))
    np.testing.assert_allclose(s.a_pinv @ s.a, np.eye(5), atol=1e-10)
    np.testing.assert_allclose(s.wheels, wheel_centres(q[3:5]), atol=1e-12)
    np.testing.assert_allclose(s.com, com(q[3:5]), atol=1e-12)
    np.testing.assert_allclose(s.circles, circle_centres(q), atol=1e-12)
    assert s.circles_jac.shape == (len(s.circles), 2, 5)
    # The one linear map of geometry.py, cut in the order of the fields.
    np.testing.assert_allclose(s.wheels_jac, kin.wheel_position_jacobian(MODEL, q[3:5]), atol=1e-12)
    np.testing.assert_allclose(s.com_jac, kin.center_of_mass(MODEL, q[3:5])[1], atol=1e-12)
    np.testing.assert_allclose(s.circles_jac, kin.circle_positions(MODEL, q)[1], atol=1e-12)


def test_rotation_is_counter_clockwise() -> None:
    np.testing.assert_allclose(kin.rotation(np.pi / 2) @ [1.0, 0.0], [0.0, 1.0], atol=1e-15)
    np.testing.assert_allclose(kin.rotation(0.3), rot(0.3))


def test_a_changed_model_gets_its_own_kinematic_map() -> None:
    # geometry.kinematic_map is built once per model and kept in it: a model made from MODEL by
    # dataclasses.replace (here a wheel of twice the radius) must not use MODEL's map. Straight
    # ahead at v the wheels turn at v / r (robot-model.md's Mecanum relation with v_axle = 0).
    v = 0.05
    kin.actuation_matrix(MODEL, np.zeros(5))  # MODEL's map built first
    big = dataclasses.replace(MODEL, wheel_radius=2.0 * R)
    u = kin.actuation_matrix(big, np.zeros(5)) @ np.array([v, 0, 0, 0, 0])
    np.testing.assert_allclose(u[:4], [v / (2.0 * R)] * 4, atol=1e-12)
    u = kin.actuation_matrix(MODEL, np.zeros(5)) @ np.array([v, 0, 0, 0, 0])
    np.testing.assert_allclose(u[:4], [v / R] * 4, atol=1e-12)

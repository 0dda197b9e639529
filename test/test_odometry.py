"""WheelOdometry integrates pinv(A) u exactly for the motions the core kinematics predicts."""
import numpy as np
import pytest

from mirrax_control.kinematics import actuation_matrix, configuration_rate
from mirrax_control.model import load_model
from mirrax_control.odometry import WheelOdometry, encoder_rates


@pytest.fixture(scope="module")
def model():
    return load_model()


def test_straight_line_in_the_base_frame(model) -> None:
    q0 = np.array([1.0, 2.0, 0.5, 0.3, -0.4])
    odom = WheelOdometry(model, q0)
    body = np.array([0.2, -0.1])  # m/s in base_link
    c, s = np.cos(q0[2]), np.sin(q0[2])
    u = actuation_matrix(model, q0) @ np.array([c * body[0] - s * body[1], s * body[0] + c * body[1], 0, 0, 0])
    for _ in range(100):
        odom.update(u, 0.02, q0[3:5])
    assert odom.pose == pytest.approx((1.0 + 2 * (c * 0.2 + s * 0.1), 2.0 + 2 * (s * 0.2 - c * 0.1), 0.5))
    assert odom.twist == pytest.approx((0.2, -0.1, 0.0), abs=1e-9)


def test_rotation_and_translation_match_fine_integration(model) -> None:
    q0 = np.array([0.0, 0.0, 0.0, 0.2, -0.6])
    u = np.array([0.6, 0.2, -0.3, 0.5, 0.0, 0.0])
    odom = WheelOdometry(model, q0)
    for _ in range(50):
        odom.update(u, 0.02)  # 50 Hz, like the driver
    q = q0.copy()
    for _ in range(10000):
        q = q + 1e-4 * configuration_rate(model, q, u)
    assert odom.q == pytest.approx(q, abs=1e-5)
    assert abs(odom.twist[2]) > 0.01  # it really turned


def test_leg_motion_and_measured_angles(model) -> None:
    odom = WheelOdometry(model, np.array([0.0, 0.0, 0.0, 0.1, -0.1]))
    q_dot = np.array([0.0, 0.0, 0.0, 0.2, -0.2])  # legs fold, base still: wheels must turn
    u = actuation_matrix(model, odom.q) @ q_dot
    assert np.any(np.abs(u[:4]) > 1e-6)
    odom.update(u, 0.01)
    assert odom.q[:3] == pytest.approx(np.zeros(3), abs=1e-6)
    assert odom.q[3:] == pytest.approx([0.102, -0.102], abs=1e-6)
    odom.update(np.zeros(6), 0.01, phi=np.array([0.5, -0.5]))
    assert odom.q[3:] == pytest.approx([0.5, -0.5])


def test_encoder_rates_are_the_angle_increments_and_a_restarted_count_reads_its_rate():
    previous = np.array([1.0, -2.0, 0.5, 100.0])
    current = np.array([1.25, -2.5, 0.5, 3.0])  # wheel4: 97 rad back in 0.25 s, a reboot
    read = np.array([9.0, 9.0, 9.0, 0.75])
    # 0.25 s: 1 rad/s, -2 rad/s, 0, and wheel4's rate as read; jump limit 3.2 rad/s
    np.testing.assert_array_equal(encoder_rates(previous, current, 0.25, 3.2, read), [1.0, -2.0, 0.0, 0.75])
    # exactly at the jump limit (0.8 rad in 0.25 s = 3.2 rad/s): an increment, not a restart
    np.testing.assert_array_equal(encoder_rates([0.0], [0.8], 0.25, 3.2, [0.0]), [3.2])


def test_a_wheel_that_missed_reads_adds_its_whole_increment_when_it_answers():
    from mirrax_control.odometry import encoder_rates
    # 0.5 rad since its last reading 0.5 s ago (3 missed cycles of 0.125 s): 1 rad/s, within the
    # 3.2 rad/s jump limit; all of it counts in this cycle: 0.5 rad / 0.125 s = 4 rad/s
    np.testing.assert_array_equal(encoder_rates([0.0], [0.5], 0.125, 3.2, [9.0], [0.5]), [4.0])
    # the same increment within one cycle is faster than the jump limit: the rate read
    np.testing.assert_array_equal(encoder_rates([0.0], [0.5], 0.125, 3.2, [9.0], [0.125]), [9.0])

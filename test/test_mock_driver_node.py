"""mock_driver_node over real DDS: integration, command timeout, leg servo, slip, noise, latency.
Domain ids 23-27.

Timing: the node's ticks are recorded as it saw them (Ticks), and each check is against the
node's own clock and integrated time, so that a busy machine (pytest --load N) delays the tests
but does not fail them."""
import time
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from ros_helpers import pub_examples, ros
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from mirrax_control.kinematics import actuation_matrix
from mirrax_control.nodes.conversions import yaw_from_quaternion
from mirrax_control.nodes.mock_driver_node import JOINT_NAMES, MockDriverNode
from mirrax_control.nodes.setpoint_node import LEG_TOPIC, WHEEL_TOPIC

DOCS = Path(__file__).resolve().parents[1] / "msg_docs" / "mock_driver_node.md"


PERIOD = 1.0 / 50.0    # s, the default sim_rate_hz: the longest integration step
TIMEOUT = 0.2          # s, the default command_timeout
HANG_S = 30.0          # s, a bound on waits for what a few seconds bring unloaded (a hang guard)


class Ticks:
    """Every integration step of `mock` (wraps its step): the node's clock at its end, its dt, the
    age of the last wheel command then (since it was published), and q and q_dot after it."""

    def __init__(self, mock):
        self.now, self.dt, self.command_age, self.q, self.q_dot = [], [], [], [], []
        step = mock.step

        def recorded(dt, now):
            step(dt, now)
            self.now.append(now)
            self.dt.append(dt)
            wheel_time = mock._wheel_time
            self.command_age.append(now - wheel_time if wheel_time is not None else np.inf)
            self.q.append(mock.q.copy())
            self.q_dot.append(mock.q_dot.copy())

        mock.step = recorded

    def __len__(self):
        return len(self.now)


def make_mock(r, **params):
    overrides = [Parameter(k, value=v) for k, v in params.items()]
    return r.add(MockDriverNode(context=r.context, parameter_overrides=overrides))


class Commander:
    """Repeats a wheel and a leg command at 20 Hz from the probe node while `on`."""

    def __init__(self, node, wheels=(0.0,) * 4, legs=None):
        self.wheels, self.legs, self.on = list(wheels), legs, True
        self.wheel_pub = node.create_publisher(Float64MultiArray, WHEEL_TOPIC, 10)
        self.leg_pub = node.create_publisher(Float64MultiArray, LEG_TOPIC, 10)
        node.create_timer(0.05, self._tick)

    def _tick(self):
        if self.on:
            self.wheel_pub.publish(Float64MultiArray(data=[float(w) for w in self.wheels]))
            if self.legs is not None:
                self.leg_pub.publish(Float64MultiArray(data=[float(p) for p in self.legs]))


def test_wheels_move_the_base_as_the_model_says_and_stop_when_commands_go_stale():
    with ros(23) as r:
        mock = make_mock(r, initial_q=[0.0, 0.0, 0.0, 0.3, -0.3])
        ticks = Ticks(mock)
        q0 = mock.q.copy()
        speed = 0.05  # wheel rates below the 1.6 rad/s limit
        u = actuation_matrix(mock.model, q0) @ np.array([speed, 0.0, 0.0, 0.0, 0.0])
        cmd = Commander(r.probe, wheels=u[:4])
        true_q = r.listen(Float64MultiArray, "/mock_driver_node/true_q")
        joints = r.listen(JointState, "joint_states", qos_profile_sensor_data)
        odom = r.listen(Odometry, "odom", qos_profile_sensor_data)
        assert r.spin_until(lambda: mock.q[0] > 0.0, 5.0)
        k = len(ticks)
        assert r.spin_until(lambda: len(ticks) >= k + 50, 20.0)  # 1 s at 50 Hz, unloaded
        # x advances by speed * dt in every step with a fresh command; the steps follow each
        # other without a gap (the whole elapsed time is integrated, after a stall too), each at
        # most a period long
        x, dt, now = np.array(ticks.q)[k - 1:, 0], np.array(ticks.dt[k:]), np.array(ticks.now[k - 1:])
        fresh = np.array(ticks.command_age[k:]) <= TIMEOUT
        assert fresh.sum() >= 0.5 * len(dt)
        np.testing.assert_allclose(np.diff(x)[fresh], speed * dt[fresh], rtol=1e-6)
        np.testing.assert_allclose(np.diff(now), dt, rtol=0, atol=1e-9)
        assert dt.max() <= PERIOD + 1e-12
        np.testing.assert_allclose(mock.q[1:], q0[1:], atol=1e-6)  # straight, legs held
        msg = odom.last
        assert (msg.header.frame_id, msg.child_frame_id) == ("odom", "base_link")
        assert msg.pose.pose.position.x == pytest.approx(true_q.last.data[0], abs=0.01)
        assert msg.twist.twist.linear.x == pytest.approx(speed, rel=1e-3)
        assert list(joints.last.name) == list(JOINT_NAMES)
        np.testing.assert_allclose(joints.last.velocity[:4], u[:4], rtol=1e-9)
        np.testing.assert_allclose(joints.last.position[4:], q0[3:5], atol=1e-9)
        cmd.on = False
        off, k = time.monotonic(), len(ticks)
        # stopped, and every command published before `off` is too old to move it again
        assert r.spin_until(lambda: mock.q_dot[0] == 0.0 and time.monotonic() - off > TIMEOUT, 5.0)
        n = len(ticks)
        assert r.spin_until(lambda: len(ticks) >= n + 15, 5.0)
        # the wheels stop in the first step whose last command is older than command_timeout,
        # and not before; then the base stays where it stopped
        age, moving = np.array(ticks.command_age[k:]), np.abs(np.array(ticks.q_dot[k:])[:, 0]) > 0
        np.testing.assert_array_equal(moving, age <= TIMEOUT)
        assert np.ptp(np.array(ticks.q[n:])[:, 0]) == 0.0


def test_leg_servo_follows_position_commands_within_the_rate_limit():
    with ros(24) as r:
        mock = make_mock(r, rate_limit=[1.6, 1.6, 1.6, 1.6, 0.5, 0.5])
        Commander(r.probe, legs=[0.4, -0.2])
        joints = r.listen(JointState, "joint_states", qos_profile_sensor_data)
        assert r.spin_until(lambda: np.allclose(mock.q[3:5], [0.4, -0.2], atol=1e-3), 5.0)
        rates = np.array([m.velocity[4:] for m in joints.messages])
        assert np.max(np.abs(rates)) <= 0.5 + 1e-9
        assert np.max(np.abs(rates[:, 0])) == pytest.approx(0.5)  # rate-limited at first
        # the wheels do not turn, so they hold the base against the legs' motion (least squares)
        assert np.all(np.isfinite(mock.q)) and np.linalg.norm(mock.q[:2]) < 0.1


def test_slip_noise_latency_and_pose():
    with ros(25) as r:
        mock = make_mock(r, wheel_slip=0.5, noise_std=0.01, joint_noise_std=0.01, seed=3, latency=0.2, publish_pose=True)
        measured, measure = [], mock._measurements  # before the first tick: the k-th odom is its
        mock._measurements = lambda now, noise: (measured.append(now), measure(now, noise))
        published, publish = [], mock.odom_pub.publish  # the node's clock as each odom goes out
        mock.odom_pub.publish = lambda msg: (published.append(time.monotonic()), publish(msg))
        u = actuation_matrix(mock.model, mock.q) @ np.array([0.05, 0.0, 0.0, 0.0, 0.0])
        Commander(r.probe, wheels=u[:4])
        pose = r.listen(PoseStamped, "pose", qos_profile_sensor_data)
        joints = r.listen(JointState, "joint_states", qos_profile_sensor_data)
        assert r.spin_until(lambda: mock.q[0] > 0.03, HANG_S)  # 1.2 s of fresh commands
        assert mock.odometry.q[0] == pytest.approx(2.0 * mock.q[0], rel=0.1)  # slip
        p = pose.last.pose
        assert p.position.x == pytest.approx(mock.q[0], abs=0.1)
        assert yaw_from_quaternion(p.orientation) == pytest.approx(0.0, abs=0.1)
        assert pose.last.header.frame_id == "odom"
        legs = np.array([m.position[4:] for m in joints.messages])
        assert 0.002 < np.std(legs) < 0.05  # noisy around 0
        # each odom goes out in the first tick at least `latency` after the tick that measured it
        # (by the node's clock, whatever the ticks' spacing on a busy machine): the tick that
        # sent it is the last one to start before it went out
        ticks, sent = np.array(measured), len(published)
        assert sent >= 10
        sender = np.searchsorted(ticks, published, side="right") - 1
        assert np.all(ticks[sender] >= ticks[:sent] + 0.2)      # never earlier
        assert np.all(ticks[sender - 1] < ticks[:sent] + 0.2)   # and not a tick later


def taken_commands(mock):
    """The wheel commands the mock takes from its subscription (wraps its _command)."""
    taken, read = [], mock._command
    mock._command = lambda msg, length, *rest: (taken.append(list(msg.data)) if length == 4 else None,
                                                read(msg, length, *rest))[1]
    return taken


def test_only_the_newest_command_is_taken_and_an_old_one_does_not_drive():
    """KEEP_LAST 1: commands queued while the mock could not run are not executed one by one;
    and a command is as old as its DDS source timestamp says, not fresh from its late arrival."""
    with ros(27) as r:
        mock = make_mock(r, initial_q=[0.0, 0.0, 0.0, 0.3, -0.3])
        taken = taken_commands(mock)
        ticks = Ticks(mock)
        pub = r.probe.create_publisher(Float64MultiArray, WHEEL_TOPIC, 10)
        assert r.spin_until(lambda: pub.get_subscription_count() == 1 and len(ticks) > 0, 5.0)
        for k in range(5):  # without spinning: the mock's reader keeps the newest only
            pub.publish(Float64MultiArray(data=[0.01 * (k + 1)] * 4))
        assert r.spin_until(lambda: len(taken) >= 1, 5.0)
        n = len(ticks)
        assert r.spin_until(lambda: len(ticks) >= n + 5, 5.0)
        assert taken == [[0.05] * 4]
        assert r.spin_until(lambda: not np.any(mock.q_dot), 5.0)  # it timed out: standing
        # a command that waited longer than command_timeout before the mock took it
        q, mark, before = mock.q.copy(), len(taken), len(ticks)
        pub.publish(Float64MultiArray(data=[1.0] * 4))
        time.sleep(TIMEOUT + 0.1)  # nothing spins: the command ages in the mock's reader
        assert r.spin_until(lambda: len(taken) > mark, 5.0)
        n = len(ticks)
        assert r.spin_until(lambda: len(ticks) >= n + 5, 5.0)
        assert taken[-1] == [1.0] * 4
        np.testing.assert_array_equal(mock.q, q)
        assert np.all(np.array(ticks.command_age[n:]) > TIMEOUT)
        # the stall (0.3 s, 15 periods) is integrated: steps of at most a period, without a gap
        now, dt = np.array(ticks.now[before - 1:]), np.array(ticks.dt[before:])
        np.testing.assert_allclose(np.diff(now), dt, rtol=0, atol=1e-9)
        assert dt.max() <= PERIOD + 1e-12


def test_bad_commands_dropped_and_docs_examples_work():
    with ros(26) as r:
        mock = make_mock(r)
        pub = r.probe.create_publisher(Float64MultiArray, WHEEL_TOPIC, 10)
        pub.publish(Float64MultiArray(data=[1.0, 1.0, 1.0]))
        pub.publish(Float64MultiArray(data=[1.0, float("nan"), 1.0, 1.0]))
        ticks = Ticks(mock)
        assert r.spin_until(lambda: len(ticks) >= 15, 5.0)  # 0.3 s at 50 Hz, unloaded
        assert np.all(mock.q == 0.0)
        examples = pub_examples(DOCS.read_text())
        assert {t for t, _ in examples} == {"/wheel_velocity_controller/commands",
                                            "/leg_position_controller/commands"}
        for topic, msg in examples:
            r.probe.create_publisher(type(msg), topic, 10).publish(msg)
        assert r.spin_until(lambda: mock.q[3] > 0.1 and np.any(mock.q[:2] != 0.0), 3.0)

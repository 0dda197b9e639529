"""mock_driver_node over real DDS: integration, command timeout, leg servo, slip, noise, latency.
Domain ids 23-27."""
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
        q0 = mock.q.copy()
        speed = 0.05  # wheel rates below the 1.6 rad/s limit
        u = actuation_matrix(mock.model, q0) @ np.array([speed, 0.0, 0.0, 0.0, 0.0])
        cmd = Commander(r.probe, wheels=u[:4])
        true_q = r.listen(Float64MultiArray, "/mock_driver_node/true_q")
        joints = r.listen(JointState, "joint_states", qos_profile_sensor_data)
        odom = r.listen(Odometry, "odom", qos_profile_sensor_data)
        assert r.spin_until(lambda: mock.q[0] > 0.0, 5.0)
        start, x_start = time.monotonic(), mock.q[0]
        r.spin_for(1.0)
        moved = mock.q[0] - x_start
        assert moved == pytest.approx(speed * (time.monotonic() - start), rel=0.15)
        np.testing.assert_allclose(mock.q[1:], q0[1:], atol=1e-6)  # straight, legs held
        msg = odom.last
        assert (msg.header.frame_id, msg.child_frame_id) == ("odom", "base_link")
        assert msg.pose.pose.position.x == pytest.approx(true_q.last.data[0], abs=0.01)
        assert msg.twist.twist.linear.x == pytest.approx(speed, rel=1e-3)
        assert list(joints.last.name) == list(JOINT_NAMES)
        np.testing.assert_allclose(joints.last.velocity[:4], u[:4], rtol=1e-9)
        np.testing.assert_allclose(joints.last.position[4:], q0[3:5], atol=1e-9)
        cmd.on = False
        stopped = time.monotonic()
        assert r.spin_until(lambda: mock.q_dot[0] == 0.0, 1.0)
        assert time.monotonic() - stopped <= 0.2 + 3 * 0.02
        x = mock.q[0]
        r.spin_for(0.3)
        assert mock.q[0] == x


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
        mock = make_mock(r, wheel_slip=0.5, noise_std=0.01, seed=3, latency=0.2, publish_pose=True)
        u = actuation_matrix(mock.model, mock.q) @ np.array([0.05, 0.0, 0.0, 0.0, 0.0])
        Commander(r.probe, wheels=u[:4])
        odom = r.listen(Odometry, "odom", qos_profile_sensor_data)
        pose = r.listen(PoseStamped, "pose", qos_profile_sensor_data)
        joints = r.listen(JointState, "joint_states", qos_profile_sensor_data)
        assert r.spin_until(lambda: mock.q[0] > 0.03, 5.0)
        assert mock.odometry.q[0] == pytest.approx(2.0 * mock.q[0], rel=0.1)  # slip
        p = pose.last.pose
        assert p.position.x == pytest.approx(mock.q[0], abs=0.1)
        assert yaw_from_quaternion(p.orientation) == pytest.approx(0.0, abs=0.1)
        assert pose.last.header.frame_id == "odom"
        legs = np.array([m.position[4:] for m in joints.messages])
        assert 0.002 < np.std(legs) < 0.05  # noisy around 0
        msg, arrived = odom.last, odom.times[-1]
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        age = time.time() - (time.monotonic() - arrived) - stamp
        assert 0.15 < age < 0.35  # published 0.2 s after its stamp


def test_bad_commands_dropped_and_docs_examples_work():
    with ros(26) as r:
        mock = make_mock(r)
        pub = r.probe.create_publisher(Float64MultiArray, WHEEL_TOPIC, 10)
        pub.publish(Float64MultiArray(data=[1.0, 1.0, 1.0]))
        pub.publish(Float64MultiArray(data=[1.0, float("nan"), 1.0, 1.0]))
        r.spin_for(0.3)
        assert np.all(mock.q == 0.0)
        examples = pub_examples(DOCS.read_text())
        assert {t for t, _ in examples} == {"/wheel_velocity_controller/commands",
                                            "/leg_position_controller/commands"}
        for topic, msg in examples:
            r.probe.create_publisher(type(msg), topic, 10).publish(msg)
        assert r.spin_until(lambda: mock.q[3] > 0.1 and np.any(mock.q[:2] != 0.0), 3.0)

"""Poses with covariance: the conversion, mock_driver_node's pose_cov against the noise it adds,
and setpoint_node's margins from a PoseWithCovarianceStamped source (pose_source: pose_cov)."""
import math

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from ros_helpers import ros
from sensor_msgs.msg import JointState

from mirrax_control.kinematics import evaluate
from mirrax_control.model import load_model
from mirrax_control.nodes.conversions import (
    InvalidField,
    covariance_values,
    pose_covariance,
    yaw_from_quaternion,
)
from mirrax_control.nodes.margins import quantized
from mirrax_control.nodes.mock_driver_node import MockDriverNode
from mirrax_control.nodes.pose_sources import read_pose
from mirrax_control.nodes.setpoint_node import SetpointNode
from mirrax_control.uncertainty import circle_sigmas, q_covariance


def test_pose_covariance_reads_the_x_y_yaw_block():
    full = np.zeros((6, 6))
    full[0, 0], full[1, 1], full[5, 5], full[0, 1] = 4.0, 9.0, 0.25, 1.0
    full[1, 0] = 1.0
    full[2, 2] = full[3, 3] = 99.0  # z, roll: not ours
    block = pose_covariance(full.ravel().tolist())
    np.testing.assert_array_equal(block, [[4.0, 1.0, 0.0], [1.0, 9.0, 0.0], [0.0, 0.0, 0.25]])
    assert pose_covariance([0.0] * 36) is None  # all zero: unknown
    np.testing.assert_array_equal(pose_covariance(covariance_values(block)), block)
    for bad, text in ((full.ravel()[:35].tolist(), "35 values"),
                      (np.where(np.arange(36) == 0, math.nan, full.ravel()).tolist(), "non-finite"),
                      (np.where(np.arange(36) == 7, -1.0, full.ravel()).tolist(), "not a covariance"),
                      (np.where(np.arange(36) == 5, 3.0, full.ravel()).tolist(), "not a covariance")):
        with pytest.raises(InvalidField, match=text):
            pose_covariance(bad, "pose.covariance")


def test_read_pose_takes_the_covariance_of_odometry_and_pose_with_covariance():
    block = np.diag([4e-4, 1e-4, 2.5e-3])
    odom = Odometry()
    odom.pose.pose.position.x, odom.pose.pose.orientation.w = 0.5, 1.0
    odom.pose.covariance = covariance_values(block)
    reading = read_pose(odom)
    np.testing.assert_allclose(reading.pose, [0.5, 0.0, 0.0])
    np.testing.assert_array_equal(reading.covariance, block)
    with_cov = PoseWithCovarianceStamped()
    with_cov.pose.pose.orientation.z, with_cov.pose.pose.orientation.w = math.sin(0.25), math.cos(0.25)
    assert read_pose(with_cov).covariance is None  # all zero: unknown
    assert read_pose(with_cov).pose[2] == pytest.approx(0.5)
    stamped = PoseStamped()
    stamped.pose.orientation.w = 1.0
    assert read_pose(stamped).covariance is None
    odom.pose.covariance = covariance_values(np.diag([-1e-4, 1e-4, 1e-4]))
    with pytest.raises(InvalidField, match=r"pose\.covariance"):
        read_pose(odom)


def test_mock_pose_cov_reports_the_noise_it_adds():
    noise = 0.01
    with ros(45) as r:
        mock = r.add(MockDriverNode(context=r.context, parameter_overrides=[
            Parameter("noise_std", value=noise), Parameter("publish_pose", value=True),
            Parameter("seed", value=7)]))
        poses = r.listen(PoseWithCovarianceStamped, "pose_cov", qos_profile_sensor_data)
        assert r.spin_until(lambda: len(poses.messages) >= 100, 10.0)
        # the robot stands still at q = 0, so the pose is the noise itself
        x = np.array([m.pose.pose.position.x for m in poses.messages])
        yaw = np.array([yaw_from_quaternion(m.pose.pose.orientation) for m in poses.messages])
        assert np.all(mock.q == 0.0)
        # sample std of 100 normal draws: within 25 % of sigma (about 3.5 standard errors)
        assert np.std(x) == pytest.approx(noise, rel=0.25)
        assert np.std(yaw) == pytest.approx(noise, rel=0.25)
        np.testing.assert_allclose(pose_covariance(poses.last.pose.covariance), np.eye(3) * noise ** 2)
        assert poses.last.header.frame_id == "odom"


class CovariancePose:
    """Publishes a PoseWithCovarianceStamped at q0 (stamped `age` s in the past) and the legs."""

    def __init__(self, node, q, covariance, age):
        self.node, self.q, self.covariance, self.age = node, q, covariance, age
        self.sent = 0  # poses published
        self.pub = node.create_publisher(PoseWithCovarianceStamped, "pose_cov", qos_profile_sensor_data)
        self.joints = node.create_publisher(JointState, "joint_states", qos_profile_sensor_data)
        node.create_timer(0.02, self._tick)

    def _tick(self):
        msg = PoseWithCovarianceStamped()
        msg.header.frame_id = "odom"
        now = self.node.get_clock().now().nanoseconds - int(self.age * 1e9)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(now, 1_000_000_000)
        msg.pose.pose.position.x, msg.pose.pose.position.y = self.q[0], self.q[1]
        msg.pose.pose.orientation.w = 1.0
        msg.pose.covariance = covariance_values(self.covariance)
        self.pub.publish(msg)
        self.sent += 1
        joints = JointState(name=["phi1", "phi2"], position=list(self.q[3:]))
        joints.header.stamp = msg.header.stamp
        self.joints.publish(joints)


def test_setpoint_node_margins_from_the_pose_covariance(tmp_path):
    """A robot held at its goal (q_dot = 0: no curvature term), an obstacle 1 cm beyond the circle
    of the largest sigma (so that its pair counts): the collision margin is the noise term alone,
    k sqrt(rho) sigma_max with rho = g / (2 - g) for white noise (g = eta_o T)."""
    q0 = np.array([0.0, 0.0, 0.0, 0.3, -0.3])
    cov = np.diag([0.02 ** 2, 0.01 ** 2, 0.01 ** 2])
    state = evaluate(load_model(), q0)
    sigmas = circle_sigmas(state, q_covariance(cov, 0.0))
    worst = int(np.argmax(sigmas))
    out = state.circles[worst] / np.linalg.norm(state.circles[worst])
    x, y = state.circles[worst] + out * (load_model().circle_radius[worst] + 0.01 + 0.05)
    scenario = tmp_path / "obstacle.yaml"
    scenario.write_text(f"obstacles: [{{x: {x:.6f}, y: {y:.6f}, r: 0.05}}]\n")
    with ros(47) as r:
        node = r.add(SetpointNode(context=r.context, parameter_overrides=[
            Parameter("obstacles_file", value=str(scenario)),
            Parameter("pose_source", value="pose_cov"), Parameter("uncertainty.correlation_time", value=0.0),
            Parameter("initial_goal_legs", value=[0.3, -0.3]), Parameter("diagnostics_period", value=0.0)]))
        base = node.params.collision_margin
        source = CovariancePose(r.probe, q0, cov, age=0.1)
        msg = PoseStamped()
        msg.header.frame_id = "odom"
        msg.pose.orientation.w = 1.0
        r.probe.create_publisher(PoseStamped, "goal_pose", 10).publish(msg)
        assert r.spin_until(lambda: node.cycles > 20 and node.margins.collision > 0.0, 20.0)
        g = node.params.eta_collision * node.params.dt
        sigma = sigmas[worst]
        assert node.margins.unc.confidence == 4.0  # the packaged k
        expected = quantized(4.0 * math.sqrt(g / (2.0 - g)) * sigma)
        assert node.margins.collision == pytest.approx(expected)
        assert node.controller.params.collision_margin == pytest.approx(base + expected)
        assert node.params.collision_margin == base  # the configured one, as set
        # by the stamp (0.1 s old when sent), at most input_timeout (0.25 s) on a loaded machine
        assert 0.1 <= node.margins.values()["pose_age_max_s"] <= 0.25
        # a covariance that is not one drops the message (the pose stops updating)
        source.covariance = np.diag([-1.0, 0.01, 0.01])
        sent = source.sent
        assert r.spin_until(lambda: source.sent >= sent + 5, 5.0)  # none of the good ones in flight
        stopped = node.inputs.pose_time
        assert r.spin_until(lambda: source.sent >= sent + 20, 5.0)
        assert node.inputs.pose_time == stopped

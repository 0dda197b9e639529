"""mock_driver_node: a kinematic stand-in for the robot and driver_node, for tests and the demo.

It takes the driver's command topics and integrates the core's model over the elapsed wall-clock
time, in steps of at most 1 / sim_rate_hz: at every tick, and when a command arrives (so each
command acts from its arrival, as on the robot). The legs are stiff position servos: phi_dot = clip((phi_cmd - phi) /
max(tau, dt), +-rate_limit). The base moves at the rate that best matches the wheel rates
(1 - wheel_slip) * omega given phi_dot, least squares of the wheel rows of Eq. (1); for a
kinematically feasible u = [omega, phi_dot] that is exactly q_dot = configuration_rate(model, q, u)
(Eq. 2) (kinematics.actuated_rate). Commands older than command_timeout by their age since they
were published (the DDS source timestamp; a command that waited in a queue is that much older):
wheels stop, legs hold.
It publishes what driver_node publishes (joint_states, odom from wheel odometry of the measured
joint rates) plus, optionally, a motion-capture-like `pose` of the true base, and `~/true_q`, the
true [x, y, theta, phi1, phi2] (test/debug output). With a `world_file` (a scenario YAML:
`obstacles` and `walls`) it also simulates a lidar (nodes/mock_lidar.py) and publishes `scan`
from its true pose. Topics, QoS, parameters: msg_docs/mock_driver_node.md.
"""
from __future__ import annotations

import sys
import time
from collections import deque
from typing import Any

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from mirrax_control import config as cfg
from mirrax_control.config import ConfigError
from mirrax_control.controller import wrap_angle
from mirrax_control.kinematics import actuated_rate as true_rate
from mirrax_control.model import RobotModel
from mirrax_control.modes import is_fresh
from mirrax_control.nodes import mock_lidar, ros_params
from mirrax_control.nodes.conversions import (
    InvalidField,
    Throttle,
    covariance_values,
    float_array,
    float_array_msg,
    quaternion_from_yaw,
)
from mirrax_control.nodes.driver_commands import LEG_VALUES, WHEEL_VALUES
from mirrax_control.nodes.qos import COMMANDS, RELIABLE, published_at
from mirrax_control.nodes.ros_params import Spec
from mirrax_control.nodes.setpoint_node import LEG_TOPIC, WHEEL_TOPIC
from mirrax_control.odometry import WheelOdometry

JOINT_NAMES = ("wheel1", "wheel2", "wheel3", "wheel4", "phi1", "phi2")  # as driver_node
MAX_STALL = 2.0  # s: a longer gap between ticks is integrated only this far (a suspended process)

# name: (default, spec); config/mirrax.yaml's `/**` block repeats these defaults.
NODE_PARAMETERS: dict[str, tuple[Any, Spec]] = {
    "sim_rate_hz": (50.0, Spec("integration and publishing rate (Hz)", 1.0, 1000.0, read_only=True)),
    "initial_q": ([0.0] * 5, Spec("start [x, y, theta, phi1, phi2] (m, rad)", read_only=True,
                                  constraints="5 values")),
    "command_timeout": (0.2, Spec("commands older than this (s): wheels stop, legs hold", 0.01, 10.0)),
    "servo_time_constant": (0.01, Spec("leg position servo time constant tau (s)", 0.001, 10.0)),
    "rate_limit": ([1.6] * 6, Spec("actuator rate limits (rad/s): wheel1..wheel4, phi1, phi2",
                                   read_only=True, constraints="6 values > 0")),
    "wheel_slip": (0.0, Spec("fraction of the wheel rates lost to slip (moves the base less than "
                             "odometry thinks)", 0.0, 0.99)),
    "noise_std": (0.0, Spec("std of Gaussian noise on the published pose, x, y (m) and yaw (rad); "
                            "pose_cov carries its covariance", 0.0, 1.0)),
    "joint_noise_std": (0.0, Spec("std of Gaussian noise on the measured joint positions and rates "
                                  "(rad, rad/s; odom integrates the noisy rates)", 0.0, 1.0)),
    "seed": (0, Spec("seed of the noise", 0, 2**31 - 1, read_only=True, integer=True)),
    "latency": (0.0, Spec("delay (s) of joint_states, odom and pose", 0.0, 2.0)),
    "publish_pose": (False, Spec("also publish the true base pose (with noise) on pose, and on "
                                 "pose_cov with the covariance of that noise", read_only=True)),
    "odom_frame": ("odom", Spec("frame of odom and pose", read_only=True)),
    "base_frame": ("base_link", Spec("child frame of odom", read_only=True)),
    **mock_lidar.PARAMETERS,
}


class MockDriverNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("mock_driver_node", **kwargs)
        defaults = {**ros_params.core_defaults("robot"), **{n: d for n, (d, _) in NODE_PARAMETERS.items()}}
        specs = {n: s for n, (_, s) in NODE_PARAMETERS.items()}
        self._values = ros_params.declare(self, defaults, specs)
        self.model = RobotModel.from_params(self._values)
        q0 = cfg.array(self._values, "initial_q", 5)
        self._limit = cfg.array(self._values, "rate_limit", 6, low=0.0, low_open=True)
        self.add_post_set_parameters_callback(self._apply_parameters)

        self.q, self.q_dot = q0.copy(), np.zeros(5)      # the robot itself
        self.odometry = WheelOdometry(self.model, q0)   # what its encoders say
        self.wheel_angle = np.zeros(4)
        self._rng = np.random.default_rng(self._values["seed"])
        self._wheel_cmd, self._wheel_time = np.zeros(4), None
        self._leg_cmd, self._leg_time = q0[3:5].copy(), None
        self._outbox: deque[tuple[float, Any, Any]] = deque()  # (due, publisher, message)
        self._throttle = Throttle()
        self.create_subscription(Float64MultiArray, WHEEL_TOPIC, self._on_wheels, COMMANDS)
        self.create_subscription(Float64MultiArray, LEG_TOPIC, self._on_legs, COMMANDS)
        self.joint_pub = self.create_publisher(JointState, "joint_states", qos_profile_sensor_data)
        self.odom_pub = self.create_publisher(Odometry, "odom", qos_profile_sensor_data)
        self.pose_pub = (self.create_publisher(PoseStamped, "pose", qos_profile_sensor_data)
                         if self._values["publish_pose"] else None)
        self.pose_cov_pub = (self.create_publisher(PoseWithCovarianceStamped, "pose_cov",
                                                   qos_profile_sensor_data)
                             if self._values["publish_pose"] else None)
        self.true_pub = self.create_publisher(Float64MultiArray, "~/true_q", RELIABLE)
        self.lidar = mock_lidar.MockLidar(self, self.model, self._values)
        self._period = 1.0 / self._values["sim_rate_hz"]
        self._integrated = time.monotonic()  # the robot is where it is at this time
        self._measured = (np.concatenate([self.wheel_angle, q0[3:5]]), np.zeros(6))
        self.create_timer(self._period, self._on_timer)
        self.get_logger().info(f"mock robot at q = {q0.tolist()}, {self._values['sim_rate_hz']:g} Hz")

    def _apply_parameters(self, changed: list[Parameter]) -> None:
        self._values.update({p.name: ros_params.plain(p.value) for p in changed})

    def _command(self, msg: Float64MultiArray, length: int, topic: str, names: str) -> np.ndarray | None:
        try:
            return float_array(msg, length, names)
        except InvalidField as exc:
            if self._throttle.ready(topic):
                self.get_logger().error(f"{topic}: dropped a command: {exc}")
            return None

    def _on_wheels(self, msg: Float64MultiArray, info: dict[str, int]) -> None:
        cmd = self._command(msg, 4, WHEEL_TOPIC, WHEEL_VALUES)
        if cmd is not None:
            self._advance(time.monotonic())  # the previous command up to now
            self._wheel_cmd, self._wheel_time = cmd, published_at(self, info)

    def _on_legs(self, msg: Float64MultiArray, info: dict[str, int]) -> None:
        cmd = self._command(msg, 2, LEG_TOPIC, LEG_VALUES)
        if cmd is not None:
            self._advance(time.monotonic())
            self._leg_cmd, self._leg_time = cmd, published_at(self, info)

    def _advance(self, now: float) -> None:
        """Integrate the robot from where it is up to `now`, in steps of at most a period."""
        self._integrated = max(self._integrated, now - MAX_STALL)
        while now - self._integrated > 1e-9:
            dt = min(self._period, now - self._integrated)
            self._integrated += dt
            self.step(dt, self._integrated)

    def step(self, dt: float, now: float) -> None:
        """Advance the robot by dt seconds to `now` under the current commands."""
        v = self._values
        timeout = v["command_timeout"]
        phi = self.q[3:5]
        wheels = np.zeros(4)
        if is_fresh(now, self._wheel_time, timeout):
            wheels = np.clip(self._wheel_cmd, -self._limit[:4], self._limit[:4])
        target = self._leg_cmd if is_fresh(now, self._leg_time, timeout) else phi
        legs = np.clip((target - phi) / max(v["servo_time_constant"], dt), -self._limit[4:], self._limit[4:])
        rolled = (1.0 - v["wheel_slip"]) * wheels
        k1 = true_rate(self.model, self.q, rolled, legs)
        self.q_dot = true_rate(self.model, self.q + 0.5 * dt * k1, rolled, legs)  # midpoint rule
        self.q = self.q + dt * self.q_dot
        self.q[2] = wrap_angle(self.q[2])
        self.wheel_angle += dt * wheels
        rates = np.concatenate([wheels, legs])
        positions = np.concatenate([self.wheel_angle, self.q[3:5]])
        joint_noise = v["joint_noise_std"]
        if joint_noise:
            rates = rates + self._rng.normal(0.0, joint_noise, 6)
            positions = positions + self._rng.normal(0.0, joint_noise, 6)
        self.odometry.update(rates, dt, phi=positions[4:])
        self._measured = (positions, rates)

    def _measurements(self, now: float, noise: float) -> None:
        """Queue joint_states, odom and pose, as the robot is now, for publishing `latency` s
        after `now`."""
        positions, rates = self._measured
        stamp = self.get_clock().now().to_msg()
        due = now + self._values["latency"]
        joints = JointState(name=list(JOINT_NAMES), position=positions.tolist(), velocity=rates.tolist())
        joints.header.stamp = stamp
        self._outbox.append((due, self.joint_pub, joints))
        odom = Odometry(child_frame_id=self._values["base_frame"])
        odom.header.stamp, odom.header.frame_id = stamp, self._values["odom_frame"]
        x, y, theta = self.odometry.pose
        odom.pose.pose.position.x, odom.pose.pose.position.y = x, y
        odom.pose.pose.orientation = quaternion_from_yaw(theta)
        vx, vy, wz = self.odometry.twist
        odom.twist.twist.linear.x, odom.twist.twist.linear.y, odom.twist.twist.angular.z = vx, vy, wz
        self._outbox.append((due, self.odom_pub, odom))
        if self.pose_pub is not None:
            pose = PoseStamped()
            pose.header.stamp, pose.header.frame_id = stamp, self._values["odom_frame"]
            x, y, theta = self.q[:3] + (self._rng.normal(0.0, noise, 3) if noise else 0.0)
            pose.pose.position.x, pose.pose.position.y = float(x), float(y)
            pose.pose.orientation = quaternion_from_yaw(float(theta))
            self._outbox.append((due, self.pose_pub, pose))
            # the same noisy pose, with the covariance of the noise added: noise_std^2 on x, y, yaw
            with_cov = PoseWithCovarianceStamped(header=pose.header)
            with_cov.pose.pose = pose.pose
            with_cov.pose.covariance = covariance_values(np.eye(3) * noise ** 2)
            self._outbox.append((due, self.pose_cov_pub, with_cov))

    def _on_timer(self) -> None:
        now = time.monotonic()
        self._advance(now)
        self._measurements(now, self._values["noise_std"])
        while self._outbox and self._outbox[0][0] <= now:
            _, pub, msg = self._outbox.popleft()
            pub.publish(msg)
        self.true_pub.publish(float_array_msg(self.q))


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args)
    try:
        node = MockDriverNode()
    except ConfigError as exc:
        rclpy.logging.get_logger("mock_driver_node").fatal(f"bad parameter: {exc}")
        rclpy.try_shutdown()
        return 2
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())

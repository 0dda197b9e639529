"""setpoint_node's inputs by their stamps and its commands from the predicted q, over real DDS.
Domain ids 32, 33.

A pose that arrives on time but was measured long ago is stale; a stamp ahead of the node's clock
is dropped and named. With mock_driver_node delaying its measurements (`latency`), the leg
commands are built on the leg predicted to now, not on the late measurement that would pull the
leg back. Waits are on conditions and counts of messages."""
import time

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from ros_helpers import ros
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from mirrax_control.modes import Mode
from mirrax_control.nodes.mock_driver_node import MockDriverNode
from mirrax_control.nodes.setpoint_node import WHEEL_TOPIC, SetpointNode

TIMEOUT = 0.25  # s, the default input_timeout
LEGS = [0.3, -0.3]


class StampedRobot:
    """Publishes a still pose and legs every 20 ms, stamped `age` s before the probe's clock."""

    def __init__(self, node, age):
        self.node, self.age = node, age
        self.pose_pub = node.create_publisher(PoseStamped, "pose", qos_profile_sensor_data)
        self.joint_pub = node.create_publisher(JointState, "joint_states", qos_profile_sensor_data)
        self.sent = 0
        node.create_timer(0.02, self._tick)

    def _tick(self):
        stamp = self.node.get_clock().now().nanoseconds - int(self.age * 1e9)
        pose = PoseStamped()
        pose.header.frame_id = "odom"
        pose.header.stamp.sec, pose.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        pose.pose.orientation.w = 1.0
        joints = JointState(name=["phi1", "phi2"], position=LEGS)
        joints.header.stamp = pose.header.stamp
        self.joint_pub.publish(joints)
        self.pose_pub.publish(pose)
        self.sent += 1


def send_goal(r, x=0.3, legs=None):
    msg = PoseStamped()
    msg.header.frame_id = "odom"
    msg.pose.position.x = x
    msg.pose.orientation.w = 1.0
    r.probe.create_publisher(PoseStamped, "goal_pose", 10).publish(msg)
    if legs is not None:
        r.probe.create_publisher(JointState, "goal_legs", 10).publish(
            JointState(name=["phi1", "phi2"], position=legs))


def test_inputs_are_aged_by_their_stamps_and_a_stamp_ahead_is_dropped():
    with ros(32) as r:
        node = r.add(SetpointNode(context=r.context, parameter_overrides=[
            Parameter("pose_source", value="pose"), Parameter("initial_goal_legs", value=LEGS)]))
        reports = []
        report = node._report
        node._report = lambda key, message, level="error": (reports.append(message),
                                                             report(key, message, level))
        wheels = r.listen(Float64MultiArray, WHEEL_TOPIC)
        robot = StampedRobot(r.probe, age=TIMEOUT + 0.15)  # on time, but measured 0.4 s ago
        send_goal(r)
        assert r.spin_until(lambda: robot.sent > 20 and node.cycles > 10, 10.0)
        assert node.mode is Mode.STALE_INPUT
        assert "/pose 0.4" in node.detail and "input_timeout 0.25 s" in node.detail, node.detail
        assert wheels.last is not None and not any(wheels.last.data)
        robot.age = 0.0  # fresh: tracking
        assert r.spin_until(lambda: node.mode is Mode.TRACKING and any(wheels.last.data), 10.0)
        robot.age = -1.0  # one second ahead of the node's clock: a clock fault, dropped
        mark = robot.sent
        assert r.spin_until(lambda: robot.sent > mark + 20 and node.mode is Mode.STALE_INPUT, 10.0)
        assert any("header.stamp" in m and "ahead of this node's clock" in m for m in reports), reports


def test_leg_commands_start_from_the_leg_predicted_to_now():
    """mock_driver_node publishes its joints 0.1 s (two periods) late; the legs unfold. A leg
    command phi + dt u built on the leg predicted to now moves the leg by dt u: over many cycles
    the true legs move by the sum of dt u. Built on the late measurement it would repeat the
    motion of the two commands since and move the leg about a third of that (the wheels, which
    assume dt u, then drag the base)."""
    with ros(33) as r:
        mock = r.add(MockDriverNode(context=r.context, parameter_overrides=[
            Parameter("initial_q", value=[0.0, 0.0, 0.0, *LEGS]), Parameter("latency", value=0.1),
            Parameter("publish_pose", value=True)]))
        node = r.add(SetpointNode(context=r.context, parameter_overrides=[
            Parameter("pose_source", value="pose"), Parameter("initial_goal_legs", value=LEGS)]))
        steps, legs, publish = [], [], node.leg_pub.publish

        def recorded(msg):
            if node.mode is Mode.TRACKING:
                mock._advance(time.monotonic())  # the true leg now (as when this command arrives)
                steps.append(node.params.dt * node.result.u[4:])
                legs.append(mock.q[3:5].copy())
            publish(msg)

        node.leg_pub.publish = recorded
        send_goal(r, x=0.0, legs=[1.2, -1.2])  # the legs alone: phi1 up, phi2 down
        assert r.spin_until(lambda: len(steps) >= 30, 20.0)
        commanded = np.sum(steps[5:29], axis=0)  # each done before the next command is built
        moved = legs[29] - legs[5]
        assert np.all(np.abs(commanded) > 0.1), commanded
        np.testing.assert_allclose(moved / commanded, 1.0, atol=0.25)

"""setpoint_node's ~/stop, ~/resume, ~/cancel_goal (std_srvs/Trigger) and estop (std_msgs/Bool)
over real DDS, with the probe publishing a fixed robot: the safe command is then exactly wheels
zero and legs at Q0's. Domain ids 70-73."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from ros_helpers import ros
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray
from std_srvs.srv import Trigger

from mirrax_control.modes import Mode
from mirrax_control.nodes.operator import ESTOP_QOS, StopLatch
from mirrax_control.nodes.setpoint_node import LEG_TOPIC, WHEEL_TOPIC, SetpointNode

ROOT = Path(__file__).resolve().parents[1]
Q0 = np.array([0.0, 0.0, 0.0, 0.3, -0.3])
WINDOW = 20     # commands sent while stopped (a second at RATE): more than the DDS queues hold
TIMEOUT = 10.0  # s, bound of every wait (a loaded machine)
RECEIVED = 3    # commands received over DDS once WINDOW were sent (KEEP_LAST 1: not each)


def sent(publisher) -> list:
    """Every message `publisher` sends, in order (wraps its publish)."""
    messages, publish = [], publisher.publish
    publisher.publish = lambda msg: (messages.append(msg), publish(msg))[1]
    return messages


class Rig:
    """setpoint_node, a fixed robot at Q0 (odom + joint_states at 50 Hz) and the probe's ends."""

    def __init__(self, r) -> None:
        self.r = r
        # at the measured legs: the fixed robot does not move where the commands (and the
        # latency compensation's prediction) would take it
        overrides = [Parameter("diagnostics_period", value=0.0),
                     Parameter("latency_compensation", value=False)]
        self.node = r.add(SetpointNode(context=r.context, parameter_overrides=overrides))
        probe = r.probe
        self.odom = probe.create_publisher(Odometry, "odom", qos_profile_sensor_data)
        self.joints = probe.create_publisher(JointState, "joint_states", qos_profile_sensor_data)
        self.goals = probe.create_publisher(PoseStamped, "goal_pose", 10)
        self.goal_legs = probe.create_publisher(JointState, "goal_legs", 10)
        self.estop_pub = probe.create_publisher(Bool, "estop", ESTOP_QOS)
        probe.create_timer(0.02, self._robot)
        self.wheels = r.listen(Float64MultiArray, WHEEL_TOPIC)
        self.legs = r.listen(Float64MultiArray, LEG_TOPIC)
        self.diags = r.listen(DiagnosticArray, "/diagnostics")
        self.clients = {name: probe.create_client(Trigger, f"/setpoint_node/{name}")
                        for name in ("stop", "resume", "cancel_goal")}
        # the node's own record: what it sent, and how much it had sent when it handled a stop
        self.sent_wheels, self.sent_legs = sent(self.node.wheel_pub), sent(self.node.leg_pub)
        self.stops: list[tuple[int, int]] = []
        on_stop = self.node.operator._on_stop

        def recorded() -> None:
            self.stops.append((len(self.sent_wheels), len(self.sent_legs)))
            on_stop()

        self.node.operator._on_stop = recorded

    def _robot(self) -> None:
        msg = Odometry()
        msg.header.frame_id = "odom"
        msg.pose.pose.orientation.w = 1.0
        self.odom.publish(msg)
        self.joints.publish(JointState(name=["phi1", "phi2"], position=[float(Q0[3]), float(Q0[4])]))

    def goal(self, x: float, legs: tuple[float, float] | None = None) -> None:
        if legs is not None:
            self.goal_legs.publish(JointState(name=["phi1", "phi2"], position=list(legs)))
        msg = PoseStamped()
        msg.header.frame_id = "odom"
        msg.pose.position.x, msg.pose.orientation.w = x, 1.0
        self.goals.publish(msg)

    def call(self, name: str) -> Trigger.Response:
        client = self.clients[name]
        assert self.r.spin_until(client.service_is_ready, TIMEOUT), f"~/{name} not offered"
        future = client.call_async(Trigger.Request())
        assert self.r.spin_until(future.done, TIMEOUT), f"~/{name}: no response"
        return future.result()

    def moving(self) -> bool:
        return bool(self.wheels.messages) and float(np.max(np.abs(self.wheels.last.data))) > 1e-3

    def wait_moving(self) -> None:
        count = len(self.wheels.messages)
        assert self.r.spin_until(lambda: len(self.wheels.messages) > count and self.moving(), TIMEOUT)

    def safe_since_stop(self, count: int = WINDOW) -> tuple[list, list]:
        """What the node sent from its handling of the last stop on (the first is the stop's own
        command), once `count` wheel commands have been sent; with what was received after that
        moment, RECEIVED or more: by then the reader's queue (depth 10) and the writer's (1) hold
        only commands sent after the stop. Counts of sends, not time: a busy machine runs many
        control steps during the service call, and stale inputs make safe commands before it."""
        assert self.stops, "the node handled no stop"
        wheels_sent, legs_sent = self.stops[-1]
        assert self.r.spin_until(lambda: len(self.sent_wheels) >= wheels_sent + count, TIMEOUT)
        wheels_at, legs_at = len(self.wheels.messages), len(self.legs.messages)
        assert self.r.spin_until(lambda: len(self.wheels.messages) >= wheels_at + RECEIVED
                                 and len(self.legs.messages) >= legs_at + RECEIVED, TIMEOUT)
        return (self.sent_wheels[wheels_sent:] + self.wheels.messages[wheels_at:],
                self.sent_legs[legs_sent:] + self.legs.messages[legs_at:])

    def status(self) -> dict[str, str]:
        status = self.diags.last.status[0]
        return {"message": status.message, **{kv.key: kv.value for kv in status.values}}

    def wait_status(self, mode: str) -> dict[str, str]:
        assert self.r.spin_until(lambda: self.diags.last is not None
                                 and self.status().get("mode") == mode, TIMEOUT)
        return self.status()


def assert_safe(wheels: list, legs: list) -> None:
    """Every command the safe one: wheels exactly zero, legs exactly where the robot is."""
    assert wheels and legs
    assert all(list(m.data) == [0.0] * 4 for m in wheels), [m.data for m in wheels if any(m.data)][:3]
    assert all(list(m.data) == Q0[3:5].tolist() for m in legs), [m.data for m in legs][:3]


def test_stop_latches_the_safe_command_whatever_goals_arrive_until_resume():
    with ros(70) as r:
        rig = Rig(r)
        rig.goal(1.0, legs=(0.6, -0.6))
        rig.wait_moving()
        assert r.spin_until(lambda: rig.legs.last is not None  # the legs are commanded to move too
                            and list(rig.legs.last.data) != Q0[3:5].tolist(), TIMEOUT)
        response = rig.call("stop")
        assert response.success and "stopped" in response.message
        for k in range(3):  # new goals and leg goals while stopped
            rig.goal(-1.0 + k, legs=(0.1 * k, -0.1 * k))
            r.spin_for(0.1)
        assert_safe(*rig.safe_since_stop())
        assert rig.node.mode is Mode.STOPPED
        status = rig.wait_status("stopped")
        assert (status["stopped"], status["stopped_by"]) == ("True", "~/stop")
        assert "call ~/resume" in status["message"]
        assert rig.call("stop").success  # a second stop: still stopped
        response = rig.call("resume")
        assert response.success and response.message == "resumed"
        rig.wait_moving()  # towards the latest goal, x = 1.0
        assert float(np.mean(rig.wheels.last.data)) != 0.0
        assert rig.wait_status("tracking")["stopped"] == "False"
        assert rig.call("resume").message == "not stopped"


def test_estop_stops_and_resume_waits_for_its_release():
    with ros(71) as r:
        rig = Rig(r)
        rig.goal(1.0, legs=(0.6, -0.6))
        rig.wait_moving()
        rig.estop_pub.publish(Bool(data=True))
        assert r.spin_until(lambda: rig.node.mode is Mode.STOPPED, TIMEOUT)
        rig.goal(2.0)
        refused = rig.call("resume")
        assert not refused.success and "estop is pressed" in refused.message
        assert_safe(*rig.safe_since_stop())
        status = rig.wait_status("stopped")
        assert (status["stopped_by"], status["estop_pressed"]) == ("estop", "True")
        rig.estop_pub.publish(Bool(data=False))  # released: still stopped until ~/resume
        assert r.spin_until(lambda: not rig.node.operator.latch.estop_pressed, TIMEOUT)
        count = len(rig.wheels.messages)
        assert r.spin_until(lambda: len(rig.wheels.messages) >= count + 5, TIMEOUT)
        assert_safe(rig.wheels.messages[count:], rig.legs.messages[-5:])
        assert rig.call("resume").success
        rig.wait_moving()


def test_cancel_goal_drops_the_goal_and_holds():
    with ros(72) as r:
        rig = Rig(r)
        rig.goal(1.0, legs=(0.6, -0.6))
        rig.wait_moving()
        response = rig.call("cancel_goal")
        assert response.success and response.message == "goal cancelled: holding"
        assert_safe(*rig.safe_since_stop())
        assert rig.node.mode is Mode.WAITING
        assert rig.call("cancel_goal").message == "no goal: holding"
        rig.goal(0.5)  # a new goal runs again (no resume needed)
        rig.wait_moving()


def test_msg_docs_service_examples_name_the_nodes_services():
    doc = (ROOT / "msg_docs" / "setpoint_node.md").read_text()
    calls = set(re.findall(r"ros2 service call (\S+) std_srvs/srv/Trigger", doc))
    assert calls == {"/setpoint_node/stop", "/setpoint_node/resume", "/setpoint_node/cancel_goal"}
    assert re.search(r'ros2 topic pub --once /estop std_msgs/msg/Bool "\{data: true\}"', doc)
    with ros(73) as r:
        rig = Rig(r)
        for name in calls:
            assert rig.call(name.rsplit("/", 1)[1]).success


@pytest.mark.parametrize("events, stopped, resumable", [
    ([], False, True),
    (["stop"], True, True),
    (["press"], True, False),
    (["press", "release"], True, True),      # released: resume needed
    (["stop", "press", "release"], True, True),
])
def test_stop_latch(events, stopped, resumable):
    latch = StopLatch()
    for event in events:
        {"stop": lambda: latch.stop("~/stop"), "press": lambda: latch.estop(True),
         "release": lambda: latch.estop(False)}[event]()
    assert latch.stopped is stopped
    ok, _ = latch.resume()
    assert ok is resumable
    assert latch.stopped is (stopped and not resumable)
    assert bool(latch.detail) == latch.stopped  # says what it takes to run again

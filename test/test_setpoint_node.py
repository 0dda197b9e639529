"""setpoint_node over real DDS, with a test node publishing odom and joint_states (no mock robot).
Domain ids 10-22, 38-43.

Timing: what the node decides is checked against its own clock at each cycle (Cycles records
it), and waits are on conditions and counts of events, so that a busy machine (pytest --load N)
delays the tests but does not fail them. Wall-clock margins are left to mirrax-bench --ros."""
import math
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.qos import (
    DurabilityPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from ros_helpers import pub_examples, ros
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import Marker, MarkerArray

from mirrax_control.config import read_parameters
from mirrax_control.modes import Mode
from mirrax_control.nodes import mock_driver_node, ros_params, setpoint_node
from mirrax_control.nodes.setpoint_node import LEG_TOPIC, WHEEL_TOPIC, SetpointNode

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config" / "mirrax.yaml"
LATCHED = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
Q0 = np.array([0.0, 0.0, 0.0, 0.3, -0.3])
PERIOD = 0.05  # s, of the default rate_hz 20
TIMEOUT = 0.25  # s, the default input_timeout
# Half a period. A pose that runs the cycle (trigger input) waits for the step only, a few ms; one
# that waits for the next tick (trigger timer) waits up to a period: ~45 ms after robot_after_tick.
# Checked on the median, which a few stalls of a busy machine do not move.
LATENCY_BOUND = 0.5 * PERIOD
WATCHDOG = 1.5 * PERIOD  # schedule.WATCHDOG_PERIODS: no pose cycle for this long runs the timer's


@dataclass(frozen=True)
class Cycle:
    now: float          # the node's clock (time.monotonic()) at the cycle
    pose_age: float     # of its inputs then, by their stamps (inf: none yet)
    legs_age: float
    mode: Mode          # the mode it chose
    source: str         # input | timer


class Cycles:
    """Every control cycle of `node`, as the node saw it (wraps its _cycle)."""

    def __init__(self, node):
        self.events: list[Cycle] = []
        run = node._cycle

        def recorded(now, lateness, source):
            clocks, seconds = [], node._seconds  # the ROS clock the cycle judged its inputs by
            node._seconds = lambda: (clocks.append(seconds()), clocks[-1])[1]
            try:
                run(now, lateness, source)
            finally:
                del node._seconds
            ages = node.inputs.ages(clocks[0])  # by the stamps
            self.events.append(Cycle(now, ages["pose_age_s"], ages["joint_states_age_s"], node.mode,
                                     source))

        node._cycle = recorded

    def since(self, mark: int, mode: Mode | None = None) -> list[Cycle]:
        return [c for c in self.events[mark:] if mode is None or c.mode is mode]


def assert_stale_exactly_when_an_input_is_old(cycles: list[Cycle]) -> None:
    """The safe command in every cycle with an input older than input_timeout, and only there."""
    for c in cycles:
        old = c.pose_age > TIMEOUT or c.legs_age > TIMEOUT
        assert (c.mode is Mode.STALE_INPUT) == old, c


class FakeRobot:
    """Publishes a fixed odom (or pose) and joint_states every `period` s (default 50 Hz) from the
    probe node; pose_times: when each pose was published."""

    def __init__(self, node, q=Q0, names=("wheel1", "phi1", "phi2"), pose_topic="odom", period=0.02):
        self.node, self.q = node, np.array(q, dtype=float)
        self.names = list(names)
        self.send_pose = self.send_joints = True
        self.nan_x = False
        self.pose_times = []
        kind = Odometry if pose_topic == "odom" else PoseStamped
        self.pose_pub = node.create_publisher(kind, pose_topic, qos_profile_sensor_data)
        self.joint_pub = node.create_publisher(JointState, "joint_states", qos_profile_sensor_data)
        node.create_timer(period, self._tick)

    @property
    def last_pose(self):
        return self.pose_times[-1] if self.pose_times else None

    def _tick(self):
        if self.send_pose:
            msg = Odometry() if isinstance(self.pose_pub.msg_type(), Odometry) else PoseStamped()
            msg.header.frame_id = "odom"
            pose = msg.pose.pose if isinstance(msg, Odometry) else msg.pose
            pose.position.x = math.nan if self.nan_x else self.q[0]
            pose.position.y = self.q[1]
            pose.orientation.z, pose.orientation.w = math.sin(self.q[2] / 2), math.cos(self.q[2] / 2)
            msg.header.stamp = self.node.get_clock().now().to_msg()  # measured now, as a driver's
            self.pose_pub.publish(msg)
            self.pose_times.append(time.monotonic())
        if self.send_joints:
            legs = {"phi1": self.q[3], "phi2": self.q[4], "wheel1": math.nan}  # others ignored
            joints = JointState(name=self.names, position=[legs[n] for n in self.names])
            joints.header.stamp = self.node.get_clock().now().to_msg()
            self.joint_pub.publish(joints)


def make_node(r, *args, **params):
    overrides = [Parameter(k, value=v) for k, v in {"diagnostics_period": 0.0, **params}.items()]
    return r.add(SetpointNode(context=r.context, parameter_overrides=overrides, cli_args=list(args)))


def goal(r, x=0.3, y=0.0, yaw=0.0, frame="odom"):
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.pose.position.x, msg.pose.position.y = x, y
    msg.pose.orientation.z, msg.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    r.probe.create_publisher(PoseStamped, "goal_pose", 10).publish(msg)


def moving(cmd):
    return cmd is not None and np.max(np.abs(cmd.data)) > 1e-3


def diag_values(msg):
    return {kv.key: kv.value for kv in msg.status[0].values}


def robot_after_tick(r, wheels):
    """A FakeRobot at the control rate whose poses go out just after setpoint_node's timer ticks,
    the worst phase for a timer-run cycle: its timer starts as a tick's wheel command arrives."""
    count = len(wheels.messages)
    assert r.spin_until(lambda: len(wheels.messages) > count, 5.0)
    return FakeRobot(r.probe, period=PERIOD)


def test_waits_for_input_then_for_a_goal():
    with ros(10) as r:
        node = make_node(r)
        wheels = r.listen(Float64MultiArray, WHEEL_TOPIC)
        legs = r.listen(Float64MultiArray, LEG_TOPIC)
        diags = r.listen(DiagnosticArray, "/diagnostics")
        assert r.spin_until(lambda: len(wheels.messages) >= 3 and diags.last is not None, 5.0)
        assert node.mode is Mode.STALE_INPUT
        assert not legs.messages  # never measured: no leg command
        assert all(np.all(np.array(m.data) == 0.0) for m in wheels.messages)
        status = diags.last.status[0]
        assert status.level == b"\x02" and "no valid /odom yet" in status.message
        FakeRobot(r.probe)
        assert r.spin_until(lambda: node.mode is Mode.WAITING and legs.last is not None, 5.0)
        np.testing.assert_allclose(legs.last.data, Q0[3:5])  # held where measured
        assert np.all(np.array(wheels.last.data) == 0.0)
        goal(r)
        assert r.spin_until(lambda: node.mode is Mode.TRACKING and moving(wheels.last), 5.0)


def test_stale_pose_stops_the_wheels_and_tracking_resumes():
    with ros(11) as r:
        node = make_node(r)
        cycles = Cycles(node)
        robot = FakeRobot(r.probe)
        wheels = r.listen(Float64MultiArray, WHEEL_TOPIC)
        diags = r.listen(DiagnosticArray, "/diagnostics")
        goal(r)
        assert r.spin_until(lambda: moving(wheels.last), 5.0)
        robot.send_pose = False
        mark = len(cycles.events)
        # the watchdog keeps running cycles without poses: the input goes stale and stays so
        assert r.spin_until(lambda: len(cycles.since(mark, Mode.STALE_INPUT)) >= 8
                            and not moving(wheels.last), 5.0)
        after = cycles.since(mark)
        assert_stale_exactly_when_an_input_is_old(after)
        first = next(i for i, c in enumerate(after) if c.mode is Mode.STALE_INPUT)
        # (a pose in flight when they stopped may still arrive: fresh by its stamp for a while)
        assert after[-1].mode is Mode.STALE_INPUT
        assert first == 0 or after[first - 1].pose_age <= TIMEOUT  # the first cycle past it
        n = len(wheels.messages)
        assert r.spin_until(lambda: len(wheels.messages) >= n + 5, 5.0)
        assert not any(moving(m) for m in wheels.messages[n - 1:])
        assert node.mode is Mode.STALE_INPUT
        assert r.spin_until(lambda: "/odom" in diags.last.status[0].message
                            and "s old" in diags.last.status[0].message, 5.0)
        robot.send_pose = True
        assert r.spin_until(lambda: moving(wheels.last) and node.mode is Mode.TRACKING, 5.0)


def test_stale_joint_states_stop_the_wheels_and_hold_the_legs():
    # The poses keep coming: only joint_states is old, and that alone must give the safe command.
    with ros(22) as r:
        node = make_node(r)
        cycles = Cycles(node)
        robot = FakeRobot(r.probe)
        wheels = r.listen(Float64MultiArray, WHEEL_TOPIC)
        legs = r.listen(Float64MultiArray, LEG_TOPIC)
        diags = r.listen(DiagnosticArray, "/diagnostics")
        sent, publish = [], node.leg_pub.publish  # every leg command with the mode it was sent in
        node.leg_pub.publish = lambda msg: (sent.append((node.mode, np.array(msg.data))), publish(msg))
        goal(r)
        r.probe.create_publisher(JointState, "goal_legs", 10).publish(
            JointState(name=["phi1", "phi2"], position=[0.6, -0.6]))
        assert r.spin_until(lambda: moving(wheels.last) and legs.last is not None
                            and np.max(np.abs(np.array(legs.last.data) - Q0[3:5])) > 1e-3, 5.0)
        robot.send_joints = False
        mark = len(cycles.events)
        assert r.spin_until(lambda: len(cycles.since(mark, Mode.STALE_INPUT)) >= 8
                            and not moving(wheels.last), 5.0)
        after = cycles.since(mark)
        assert any(c.legs_age > TIMEOUT and c.pose_age <= TIMEOUT for c in after)  # legs alone
        assert_stale_exactly_when_an_input_is_old(after)
        # held where the leg commands since the last measurement put the legs: within one
        # period's motion of the last target (nodes/compensation.py), and still there
        last_target = [data for mode, data in sent if mode is Mode.TRACKING][-1]
        holds = np.array([data for mode, data in sent if mode is Mode.STALE_INPUT])
        assert np.all(np.abs(holds[-1] - last_target) <= node.params.dt * node.params.u_lim[4:] + 1e-9)
        np.testing.assert_array_equal(holds[-1], legs.last.data)
        np.testing.assert_allclose(holds[-5:], np.tile(holds[-1], (5, 1)), atol=1e-12)
        assert r.spin_until(lambda: "/joint_states" in diags.last.status[0].message
                            and "s old" in diags.last.status[0].message, 5.0)
        robot.send_joints = True
        assert r.spin_until(lambda: moving(wheels.last) and node.mode is Mode.TRACKING, 5.0)


def test_nan_pose_dropped_and_commands_finite_within_rate_limits():
    with ros(12) as r:
        node = make_node(r)
        robot = FakeRobot(r.probe)
        reports = []
        report = node._report
        node._report = lambda key, message, level="error": (reports.append(message),
                                                            report(key, message, level))
        wheels = r.listen(Float64MultiArray, WHEEL_TOPIC)
        legs = r.listen(Float64MultiArray, LEG_TOPIC)
        goal(r, x=0.5, y=0.3, yaw=0.5)
        legs_goal = JointState(name=["phi2", "phi1"], position=[-1.0, 1.2])
        r.probe.create_publisher(JointState, "goal_legs", 10).publish(legs_goal)
        assert r.spin_until(lambda: moving(wheels.last), 5.0)
        robot.nan_x = True  # every pose from now on is NaN: dropped, so the input goes stale
        assert r.spin_until(lambda: node.mode is Mode.STALE_INPUT and any(
            "/odom" in m and "pose.pose.position.x is nan" in m for m in reports), 2.0)
        robot.nan_x = False
        assert r.spin_until(lambda: node.mode is Mode.TRACKING, 2.0)
        r.spin_for(0.5)
        u_lim, dt = node.params.u_lim, node.params.dt
        w = np.array([m.data for m in wheels.messages])
        p = np.array([m.data for m in legs.messages])
        assert np.all(np.isfinite(w)) and np.all(np.isfinite(p))
        assert np.all(np.abs(w) <= u_lim[:4] + 1e-9)
        # one period of leg motion beyond the leg predicted from the commands since its
        # measurement, at most input_timeout of them (nodes/compensation.py)
        assert np.all(np.abs(p - Q0[3:5]) <= (dt + TIMEOUT) * u_lim[4:] + 1e-9)
        assert np.any(np.abs(p - Q0[3:5]) > 1e-3)  # the legs were moving toward goal_legs


def test_joint_states_without_the_leg_names_is_reported():
    with ros(13) as r:
        node = make_node(r)
        FakeRobot(r.probe, names=("wheel1", "phi1"))
        diags = r.listen(DiagnosticArray, "/diagnostics")
        assert r.spin_until(lambda: diags.last is not None
                            and "lacks joints phi2" in diags.last.status[0].message, 5.0)
        assert node.mode is Mode.STALE_INPUT
        assert "has wheel1, phi1" in diags.last.status[0].message


def test_pose_source_pose_controls_from_the_pose_topic_not_odom():
    with ros(14) as r:
        # at the measured pose (the still fake robot is not where the prediction moves it to)
        node = make_node(r, pose_source="pose", latency_compensation=False)
        wheels = r.listen(Float64MultiArray, WHEEL_TOPIC)
        FakeRobot(r.probe, q=[0.4, -0.2, 0.5, 0.0, 0.0], names=("phi1", "phi2"), pose_topic="pose")
        FakeRobot(r.probe, q=[-1.0, 1.0, -1.0, 0.0, 0.0], pose_topic="odom")  # to be ignored
        assert r.spin_until(lambda: node.mode is Mode.WAITING, 5.0)
        goal(r, x=0.4, y=-0.2, yaw=0.5)  # where the pose says the robot is: reached at once
        assert r.spin_until(lambda: node.mode is Mode.REACHED, 5.0), node.mode
        np.testing.assert_allclose(node.inputs.pose, [0.4, -0.2, 0.5], atol=1e-9)
        assert np.all(np.array(wheels.last.data) == 0.0)
        goal(r, x=0.7, y=-0.2, yaw=0.5)  # 0.3 m ahead along the robot's heading
        assert r.spin_until(lambda: node.mode is Mode.TRACKING and moving(wheels.last), 5.0)
        np.testing.assert_allclose(node.result.state.q[:3], [0.4, -0.2, 0.5], atol=1e-9)
        assert node.result.q_dot[0] > 0.0 and abs(node.result.q_dot[1]) < node.result.q_dot[0]


def pose_arrivals(node) -> list[float]:
    """The node's clock at every valid pose it takes (wraps its schedule's on_input)."""
    arrivals, take = [], node._schedule.on_input
    node._schedule.on_input = lambda now: (arrivals.append(now), take(now))[1]
    return arrivals


def test_trigger_input_runs_a_cycle_on_each_pose_with_low_latency():
    with ros(38) as r:
        node = make_node(r)
        cycles = Cycles(node)
        arrivals = pose_arrivals(node)
        wheels = r.listen(Float64MultiArray, WHEEL_TOPIC)
        diags = r.listen(DiagnosticArray, "/diagnostics")
        robot = robot_after_tick(r, wheels)  # the watchdog's tick: no input yet
        goal(r)
        assert r.spin_until(lambda: node.mode is Mode.TRACKING and moving(wheels.last), 5.0)
        mark, first, start = len(cycles.events), len(arrivals), time.monotonic()
        assert r.spin_until(lambda: len(arrivals) >= first + 40, 20.0)  # 2 s at 20 Hz, unloaded
        window = cycles.since(mark)
        inputs = [c.now for c in window if c.source == "input"]
        taken = arrivals[first:]
        assert set(inputs) <= set(taken)  # an input cycle runs in the pose's own callback
        assert np.all(np.diff(inputs) >= 0.5 * PERIOD - 1e-9)  # at most at the rate
        previous = [max((t for t in inputs if t < a), default=-math.inf) for a in taken]
        for a, before in zip(taken, previous):  # a pose a period after the last cycle runs one
            assert a - before < PERIOD or a in inputs, (a, before)
        assert len(inputs) >= 0.5 * len(taken)
        for c in window:  # the watchdog runs a cycle only when no pose did for 1.5 periods
            if c.source == "timer":
                assert c.now - max((t for t in inputs if t < c.now), default=-math.inf) >= WATCHDOG
        # the status of a tracking cycle (a busy machine may leave the last one stale)
        assert r.spin_until(lambda: "backend" in diag_values(diags.last), 5.0)
        values = diag_values(diags.last)
        assert values["trigger"] == "input"
        # the default solver, no fallback
        assert (values["backend"], values["fallback"], values["fallbacks"]) == ("daqp", "False", "0")
        poses_at = np.array(robot.pose_times)  # the probe's clock: pose published -> command received
        commands = np.array([t for t in wheels.times if t >= start])
        newest = poses_at[np.searchsorted(poses_at, commands, side="right") - 1]
        assert np.median(commands - newest) < LATENCY_BOUND


@pytest.mark.parametrize("domain, stop", [(39, "silent"), (40, "nan")])
def test_trigger_input_watchdog_sends_the_safe_command_when_poses_stop(domain, stop):
    with ros(domain) as r:
        node = make_node(r)
        cycles = Cycles(node)
        arrivals = pose_arrivals(node)
        robot = FakeRobot(r.probe, period=PERIOD)
        wheels = r.listen(Float64MultiArray, WHEEL_TOPIC)
        goal(r)
        assert r.spin_until(lambda: moving(wheels.last), 5.0)
        if stop == "silent":
            robot.send_pose = False
        else:
            robot.nan_x = True  # dropped poses run no cycle
        mark, taken, in_flight = len(cycles.events), len(arrivals), len(robot.pose_times)
        assert r.spin_until(lambda: len(cycles.since(mark, Mode.STALE_INPUT)) >= 8
                            and not moving(wheels.last), 5.0)
        after = cycles.since(mark)
        assert_stale_exactly_when_an_input_is_old(after)
        # only the poses already sent (in flight on a busy machine) may still run a cycle
        assert len(arrivals) - taken <= in_flight - taken
        assert sum(c.source == "input" for c in after) <= len(arrivals) - taken
        assert all(c.source == "timer" for c in after if c.mode is Mode.STALE_INPUT)
        n = len(wheels.messages)
        assert r.spin_until(lambda: len(wheels.messages) >= n + 8, 5.0)  # the watchdog goes on
        assert not any(moving(m) for m in wheels.messages[n - 1:])
        assert node.mode is Mode.STALE_INPUT


def test_trigger_timer_runs_every_cycle_from_the_timer():
    with ros(41) as r:
        node = make_node(r, trigger="timer")
        wheels = r.listen(Float64MultiArray, WHEEL_TOPIC)
        diags = r.listen(DiagnosticArray, "/diagnostics")
        robot_after_tick(r, wheels)
        goal(r)
        assert r.spin_until(lambda: node.mode is Mode.TRACKING and moving(wheels.last), 5.0)
        n = node.cycles
        assert r.spin_until(lambda: node.cycles >= n + 20 and diags.last is not None
                            and int(diag_values(diags.last)["cycles"]) >= n + 20, 10.0)
        values = diag_values(diags.last)
        assert values["trigger"] == "timer" and values["input_cycles"] == "0"
        assert values["timer_cycles"] == values["cycles"] != "0"
        # each pose waits for the next tick (~45 ms at this phase): why trigger input is the default
        assert float(values["latency_p50_ms"]) > 1e3 * LATENCY_BOUND, values


def test_goals_and_markers_in_another_frame_or_outside_the_limits_are_rejected():
    with ros(15) as r:
        node = make_node(r)
        reports = []
        report = node._report
        node._report = lambda key, message, level="error": (reports.append(message),
                                                            report(key, message, level))
        FakeRobot(r.probe)
        pub = r.probe.create_publisher(MarkerArray, "obstacles", LATCHED)
        markers = []
        for mid, frame in enumerate(("map", "odom")):
            m = Marker(ns="frames", id=mid, type=Marker.CYLINDER, action=Marker.ADD)
            m.header.frame_id = frame
            m.pose.position.x, m.scale.x, m.scale.y = 1.0 + mid, 0.2, 0.2
            markers.append(m)
        pub.publish(MarkerArray(markers=markers))
        goal(r, frame="map")
        bad_legs = JointState(name=["phi1", "phi2"], position=[0.3, 0.5])  # phi2 > 0
        r.probe.create_publisher(JointState, "goal_legs", 10).publish(bad_legs)
        expected = ("goal_pose: rejected: frame 'map', expected 'odom'",
                    "obstacles: marker ('frames', 0) rejected: frame 'map', expected 'odom'",
                    "goal_legs: rejected: [0.3, 0.5] is outside the joint limits")
        assert r.spin_until(lambda: all(any(e in m for m in reports) for e in expected)
                            and len(node.world.markers) == 1, 5.0), reports
        assert node.world.circles().tolist() == [[2.0, 0.0, 0.1]]  # the odom one only
        assert node._goal_pose is None
        np.testing.assert_allclose(node._goal_legs, [0.0, 0.0])
        n = node.cycles
        assert r.spin_until(lambda: node.cycles >= n + 5, 5.0)
        assert node.mode is Mode.WAITING


def test_obstacle_marker_expires_after_its_lifetime():
    lifetime = 0.5
    with ros(42) as r:
        node = make_node(r)
        FakeRobot(r.probe)  # its poses run the cycles, which expire markers
        pub = r.probe.create_publisher(MarkerArray, "obstacles", LATCHED)
        markers = []
        for mid, life in enumerate((lifetime, 0.0)):  # 0: forever
            m = Marker(ns="life", id=mid, type=Marker.CYLINDER, action=Marker.ADD,
                       lifetime=Duration(sec=int(life), nanosec=int(1e9 * (life % 1))))
            m.header.frame_id = "odom"
            m.pose.position.x, m.scale.x, m.scale.y = 1.0 + mid, 0.2, 0.2
            markers.append(m)
        sent = time.monotonic()
        pub.publish(MarkerArray(markers=markers))
        assert r.spin_until(lambda: len(node.world.markers) == 2, 5.0)
        assert r.spin_until(lambda: len(node.world.markers) == 1, 5.0 + lifetime)
        assert time.monotonic() - sent >= lifetime  # not before its lifetime (from its arrival)
        assert node.world.circles().tolist() == [[2.0, 0.0, 0.1]]
        n = node.cycles
        assert r.spin_until(lambda: node.cycles >= n + 5, 5.0)
        assert len(node.world.markers) == 1  # the one without a lifetime stays


def test_obstacle_markers_as_rviz_treats_them():
    with ros(16) as r:
        node = make_node(r)
        pub = r.probe.create_publisher(MarkerArray, "obstacles", LATCHED)

        def marker(ns, mid, x, kind=Marker.CYLINDER, frame="odom", action=Marker.ADD, sx=0.2, sy=0.2):
            m = Marker(ns=ns, id=mid, type=kind, action=action)
            m.header.frame_id = frame
            m.pose.position.x = x
            m.scale.x, m.scale.y, m.scale.z = sx, sy, 0.5
            return m

        def obstacles():
            return node.world.circles().tolist()

        pub.publish(MarkerArray(markers=[
            marker("a", 0, 1.0, sx=0.2, sy=0.4), marker("a", 1, 2.0, kind=Marker.SPHERE),
            marker("b", 0, 3.0, kind=Marker.CUBE), marker("c", 0, 4.0, frame="map"),
            marker("d", 0, math.nan)]))
        assert r.spin_until(lambda: len(node.world.markers) == 2, 5.0)
        assert obstacles() == [[1.0, 0.0, 0.2], [2.0, 0.0, 0.1]]
        pub.publish(MarkerArray(markers=[marker("a", 0, 1.5), marker("a", 1, 0.0, action=Marker.DELETE),
                                         marker("b", 7, 5.0)]))
        assert r.spin_until(lambda: obstacles() == [[1.5, 0.0, 0.1], [5.0, 0.0, 0.1]], 5.0)
        pub.publish(MarkerArray(markers=[Marker(action=Marker.DELETEALL), marker("e", 0, 6.0)]))
        assert r.spin_until(lambda: obstacles() == [[6.0, 0.0, 0.1]], 5.0)


def test_static_obstacles_file_and_markers_topic(tmp_path):
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text("obstacles: [{x: 0.0, y: -0.6, r: 0.2}]\n")
    with ros(17) as r:
        # at the measured q: the still fake robot is not where the prediction moves it to
        node = make_node(r, obstacles_file=str(scenario), latency_compensation=False)
        FakeRobot(r.probe)
        shown = r.listen(MarkerArray, "/setpoint_node/markers")
        diags = r.listen(DiagnosticArray, "/diagnostics")
        goal(r)
        assert r.spin_until(lambda: shown.last is not None and node.mode is Mode.TRACKING, 5.0)
        r.spin_until(lambda: False, 0.3)
        namespaces = {m.ns for m in shown.last.markers}
        assert {"circles", "com", "support", "obstacles/file", "goal"} <= namespaces
        assert shown.last.markers[0].action == Marker.DELETEALL
        values = {kv.key: kv.value for kv in diags.last.status[0].values}
        assert values["obstacles"] == "1"
        assert float(values["min_clearance"]) == pytest.approx(0.6 - 0.07 - 0.2, abs=1e-3)
        for key in ("h_balance", "solve_time_ms", "active", "latency_p50_ms", "latency_p99_ms",
                    "lateness_p50_ms", "lateness_p99_ms"):
            assert key in values


@pytest.mark.parametrize("args, name", [
    (["-p", "controller.eta:=-1.0"], "controller.eta"),
    (["-p", "controller.balance_model:=tipping"], "controller.balance_model"),
    (["-p", "rate_hz:=10.0"], "controller.dt"),
    (["-p", "controller.u_lim:=[2.0, 1.5, 1.5, 1.5, 0.8, 0.8]"], "controller.u_lim"),
    (["-p", "controller.eta:=10"], "controller.eta"),
    (["-p", "trigger:=clock"], "trigger: expected one of input, timer, got 'clock'"),
])
def test_bad_parameter_at_start_exits_naming_it(args, name):
    env = {**os.environ, "ROS_DOMAIN_ID": "18", "PYTHONPATH": f"{ROOT}{os.pathsep}"
           f"{os.environ.get('PYTHONPATH', '')}"}
    proc = subprocess.run([sys.executable, "-m", "mirrax_control.nodes.setpoint_node", "--ros-args",
                           *args], check=False, capture_output=True, text=True, timeout=30, env=env)
    assert proc.returncode == 2
    assert name in proc.stderr, proc.stderr


def test_runtime_parameter_changes_validated():
    with ros(19) as r:
        node = make_node(r)
        assert node.set_parameters([Parameter("controller.eta", value=-1.0)])[0].successful is False
        result = node.set_parameters([Parameter("controller.u_lim", value=[2.0, 1.5, 1.5, 1.5, 0.8, 0.8])])[0]
        assert not result.successful and "u_lim_max" in result.reason
        result = node.set_parameters([Parameter("controller.balance_model", value="tipping")])[0]
        assert not result.successful and "controller.balance_model" in result.reason
        assert not node.set_parameters([Parameter("robot.wheel_radius", value=0.1)])[0].successful
        assert node.params.eta == 10.0 and node.get_parameter("controller.eta").value == 10.0
        assert node.params.balance_model == "support_line"

        client = r.probe.create_client(SetParameters, "/setpoint_node/set_parameters")
        assert r.spin_until(client.service_is_ready, 5.0)

        def call(*params):
            future = client.call_async(SetParameters.Request(
                parameters=[p.to_parameter_msg() for p in params]))
            assert r.spin_until(future.done, 5.0)
            return future.result().results[0]

        result = call(Parameter("controller.balance_margin", value=-0.1))
        assert not result.successful and node.params.balance_margin == 0.035
        old = node.controller
        assert call(Parameter("controller.eta", value=5.0)).successful
        assert node.params.eta == 5.0 and node.controller is not old and node.controller.params.eta == 5.0
        assert call(Parameter("controller.enable_balance", value=False)).successful
        assert not node.params.enable_balance
        assert call(Parameter("goal_tolerance_xy", value=0.1)).successful
        assert node.logic.tolerances.xy == 0.1


def test_packaged_parameter_file_loads_and_matches_the_declared_defaults():
    doc = yaml.safe_load(CONFIG.read_text())
    assert list(doc) == ["/**"]  # one block: a node-specific section would beat -p (README)
    flat = read_parameters()
    nodes = [{name: default for name, (default, _) in module.NODE_PARAMETERS.items()}
             for module in (setpoint_node, mock_driver_node)]
    for own in nodes:
        assert {name: flat[name] for name in own} == own
    # one block: a shared name means one value; scan_offset, the lidar mount, is one by design
    # (and command_timeout, the robot's, which setpoint_node's prediction uses)
    assert set(nodes[0]) & set(nodes[1]) == {"scan_offset", "command_timeout"}
    for key in set(flat) - set(nodes[0]) - set(nodes[1]):  # every core key has its own description
        assert key in ros_params.ROBOT_SPECS or key in ros_params.CONTROLLER_SPECS \
            or key in ros_params.PLANNING_SPECS or key in ros_params.UNCERTAINTY_SPECS, key
    with ros(20) as r:
        node = make_node(r, "--ros-args", "--params-file", str(CONFIG))
        assert node.get_parameter("rate_hz").value == 20.0
        assert node.get_parameter("controller.eta").value == 10.0
        assert node.get_parameter("robot.wheel_leg").value == [1, 1, 2, 2]
        descriptor = node.describe_parameter("controller.eta")
        assert descriptor.floating_point_range[0].to_value == 100.0
        assert node.describe_parameter("robot.wheel_radius").read_only


def test_msg_docs_examples_drive_the_node():
    examples = pub_examples((ROOT / "msg_docs" / "setpoint_node.md").read_text())
    assert {topic for topic, _ in examples} >= {"/goal_pose", "/goal_legs", "/obstacles", "/map", "/scan"}
    with ros(21) as r:
        node = make_node(r)
        for topic, msg in examples:
            qos = LATCHED if topic in ("/obstacles", "/map") else 10
            r.probe.create_publisher(type(msg), topic, qos).publish(msg)
        assert r.spin_until(lambda: node._goal_pose is not None and len(node.world.markers) > 0
                            and not np.allclose(node._goal_legs, 0.0), 5.0)
        # the map: one column of 3 cells from x = 1.5 to 1.75, one run
        assert r.spin_until(lambda: len(node.world.map_walls) == 1, 5.0)
        np.testing.assert_allclose(node.world.map_walls, [[1.625, -0.375, 1.625, 0.375, 0.125]])
        # the scan arrives and is dropped: no pose stamped near it (no pose at all here)
        assert r.spin_until(lambda: node.world_inputs.counts["scans_rejected"] == 1, 5.0)

"""setpoint_node's DDS tests share these: a test node publishing odom and joint_states (FakeRobot,
no mock robot), the node's own record of its cycles (Cycles), goals and the configured periods.

Timing: what the node decides is checked against its own clock at each cycle (Cycles records
it), and waits are on conditions and counts of events, so that a busy machine (pytest --load N)
delays the tests but does not fail them. Wall-clock margins are left to mirrax-bench --ros."""
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from rclpy.qos import (
    DurabilityPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from sensor_msgs.msg import JointState

from mirrax_control.modes import Mode
from mirrax_control.nodes.setpoint_node import SetpointNode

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


def pose_arrivals(node) -> list[float]:
    """The node's clock at every valid pose it takes (wraps its schedule's on_input)."""
    arrivals, take = [], node._schedule.on_input
    node._schedule.on_input = lambda now: (arrivals.append(now), take(now))[1]
    return arrivals


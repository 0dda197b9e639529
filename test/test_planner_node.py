"""setpoint_node with `planner: ompl` and mock_driver_node over real DDS: a goal behind a wall of
obstacles is reached through a plan on ~/plan; the control cycle keeps running while the worker
process plans; refused and unplannable goals are reported, and the robot never wanders.
Domain ids 46-47."""
import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.parameter import Parameter
from rclpy.qos import (
    DurabilityPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from ros_helpers import ros
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import Marker, MarkerArray

from mirrax_control.modes import Mode
from mirrax_control.nodes.mock_driver_node import MockDriverNode
from mirrax_control.nodes.setpoint_node import WHEEL_TOPIC, SetpointNode
from mirrax_control.planning.navigator import NavState
from mirrax_control.world.clearance import clearance

LATCHED = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
MOCK_RATE, RATE = 50.0, 20.0  # Hz: the mock's poses, the control cycle
QUEUED = 2 * qos_profile_sensor_data.depth  # poses an executor blocked meanwhile finds queued
HANG_S = 300.0  # s, bound of the waits for what takes seconds to a minute unloaded (a hang guard)


def start(r, obstacles, **params):
    setpoint = r.add(SetpointNode(context=r.context, parameter_overrides=[
        Parameter("planner", value="ompl"), *(Parameter(k, value=v) for k, v in params.items())]))
    mock = r.add(MockDriverNode(context=r.context))
    true_q = r.listen(Float64MultiArray, "/mock_driver_node/true_q")
    markers = []
    for j, (x, y, radius) in enumerate(obstacles):
        m = Marker(ns="wall", id=j, type=Marker.CYLINDER, action=Marker.ADD)
        m.header.frame_id = "odom"
        m.pose.position.x, m.pose.position.y = float(x), float(y)
        m.scale.x = m.scale.y = 2 * float(radius)
        markers.append(m)
    r.probe.create_publisher(MarkerArray, "obstacles", LATCHED).publish(MarkerArray(markers=markers))
    assert r.spin_until(lambda: len(setpoint.world.circles()) == len(obstacles), 5.0)
    goal_pub = r.probe.create_publisher(PoseStamped, "goal_pose", 10)
    legs_pub = r.probe.create_publisher(JointState, "goal_legs", 10)

    def send(q_goal):
        legs_pub.publish(JointState(name=["phi1", "phi2"], position=[float(q_goal[3]), float(q_goal[4])]))
        msg = PoseStamped()
        msg.header.frame_id = "odom"
        msg.pose.position.x, msg.pose.position.y = float(q_goal[0]), float(q_goal[1])
        msg.pose.orientation.z, msg.pose.orientation.w = math.sin(q_goal[2] / 2), math.cos(q_goal[2] / 2)
        goal_pub.publish(msg)

    return setpoint, mock, true_q, send


def test_a_goal_behind_a_wall_is_reached_through_the_published_plan():
    wall = np.array([[0.7, y, 0.1] for y in np.arange(-0.3, 0.31, 0.15)])  # overlapping circles
    goal = np.array([1.3, 0.0, 0.0, 0.0, 0.0])
    with ros(46) as r:
        setpoint, mock, true_q, send = start(r, wall)
        plan = r.listen(Path, "/setpoint_node/plan", LATCHED)
        legs = r.listen(Float64MultiArray, "/setpoint_node/plan_legs", LATCHED)
        diagnostics = r.listen(DiagnosticArray, "/diagnostics")
        send(goal)
        assert r.spin_until(lambda: setpoint.planning.navigator.state is NavState.TRACKING, HANG_S)
        assert r.spin_until(lambda: plan.last is not None and legs.last is not None, 5.0)
        path = plan.last
        assert path.header.frame_id == "odom" and len(path.poses) >= 3  # the robot, then >= 2 waypoints
        end = path.poses[-1].pose.position
        assert (end.x, end.y) == (goal[0], goal[1])
        assert np.allclose(np.reshape(legs.last.data, (-1, 2))[-1], goal[3:5])
        xs = np.array([p.pose.position.y for p in path.poses])
        assert np.max(np.abs(xs)) > 0.3  # around the wall, not through it
        assert r.spin_until(lambda: setpoint.mode is Mode.REACHED, HANG_S), (setpoint.mode, setpoint.detail)
        gaps = [clearance(mock.model, np.array(m.data), wall) for m in true_q.messages]
        assert min(gaps) >= 0.0
        statuses = [s for d in diagnostics.messages for s in d.status if s.name == "setpoint_node: controller"]
        planner = [kv.value for s in statuses for kv in s.values if kv.key == "planner"]
        assert any(v.startswith("tracking waypoint") for v in planner)


def test_the_cycle_runs_while_planning_and_unreachable_goals_are_reported():
    # a closed ring around the goal: valid, but no plan exists; the search runs its whole limit
    ring = np.array([[2.5 + math.cos(a), math.sin(a), 0.12]  # 0.21 m apart: overlapping
                     for a in np.linspace(0, 2 * math.pi, 30, endpoint=False)])
    inside_obstacle = np.array([3.5, 0.0, 0.0, 0.0, 0.0])
    time_limit = 2.0
    with ros(47) as r:
        setpoint, mock, true_q, send = start(r, ring, **{"planning.time_limit": time_limit})
        wheels = r.listen(Float64MultiArray, WHEEL_TOPIC)
        poses = r.listen(Odometry, "odom", qos_profile_sensor_data)
        sent, publish = [], setpoint.wheel_pub.publish  # the node's own record of its commands
        setpoint.wheel_pub.publish = lambda msg: (sent.append(msg), publish(msg))[1]
        q0 = mock.q.copy()
        # a goal inside an obstacle: refused at once, the robot holds still
        send(inside_obstacle)
        assert r.spin_until(lambda: setpoint.mode is Mode.GOAL_REFUSED, 20.0), setpoint.mode
        assert "inside an obstacle" in setpoint.detail
        # unbalanced goal legs: refused too
        send(np.array([0.5, 0.0, 0.0, math.radians(90), math.radians(-90)]))
        assert r.spin_until(lambda: setpoint.mode is Mode.GOAL_REFUSED and "unbalanced" in setpoint.detail, 10.0)
        # the ring's centre: the worker searches for time_limit s while the node keeps cycling
        send(np.array([2.5, 0.0, 0.0, 0.0, 0.0]))
        assert r.spin_until(lambda: setpoint.mode is Mode.PLANNING, 5.0)
        cycles, n_wheels, n_poses = setpoint.cycles_by.copy(), len(wheels.messages), len(poses.messages)
        n_sent = len(sent)
        assert r.spin_until(lambda: setpoint.planning.navigator.state is NavState.NO_PLAN, 4 * time_limit + 10)
        ran = {k: setpoint.cycles_by[k] - cycles[k] for k in cycles}
        commands, arrived = len(sent) - n_sent, len(poses.messages) - n_poses
        # poses kept arriving through the search: more than the mock's and the listener's queues
        # hold (a search on this thread would stop the executor for time_limit, which then finds
        # at most those); how many more depends on the CPU the machine leaves the mock, not counted
        # here. They ran a cycle each period: arrived * RATE / MOCK_RATE cycles, less 20 % for the
        # jitter of a loaded machine (a pose that comes too early for a due cycle), the watchdog
        # filling in for a late one
        cycles_run = ran["input"] + ran["timer"]
        assert arrived > QUEUED, arrived
        assert cycles_run >= 0.8 * arrived * RATE / MOCK_RATE - 2, (ran, arrived)
        assert commands >= cycles_run  # each cycle published its command
        assert len(wheels.messages) > n_wheels  # and they came over DDS (KEEP_LAST 1: not each)
        assert np.max(np.abs(mock.q - q0)) < 1e-6  # it held still while refused and planning
        assert "no plan found" in setpoint.planning.navigator.message
        # no plan: the direct set-point, whose controller keeps the robot outside the ring
        assert r.spin_until(lambda: mock.q[0] > q0[0] + 0.3, 20.0)
        assert min(clearance(mock.model, np.array(m.data), ring) for m in true_q.messages) >= 0.0

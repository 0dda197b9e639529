"""setpoint_node over real DDS: its inputs and the safe command. It waits for inputs, then a goal;
a stale, NaN or incomplete input gives the safe command (wheels zero, legs held) exactly while it
lasts; pose_source picks the pose topic. Triggers: test_setpoint_trigger.py; goals, markers and
the world: test_setpoint_world.py; parameters: test_setpoint_params.py (helpers:
setpoint_helpers.py). Domain ids 10-14, 22.

Timing: what the node decides is checked against its own clock at each cycle (Cycles records
it), and waits are on conditions and counts of events, so that a busy machine (pytest --load N)
delays the tests but does not fail them. Wall-clock margins are left to mirrax-bench --ros."""

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from ros_helpers import ros
from sensor_msgs.msg import JointState
from setpoint_helpers import (
    Q0,
    TIMEOUT,
    Cycles,
    FakeRobot,
    assert_stale_exactly_when_an_input_is_old,
    goal,
    make_node,
    moving,
)
from std_msgs.msg import Float64MultiArray

from mirrax_control.modes import Mode
from mirrax_control.nodes.setpoint_node import LEG_TOPIC, WHEEL_TOPIC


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
        n = len(wheels.messages)
        assert r.spin_until(lambda: len(wheels.messages) >= n + 10, 5.0)  # ten more commands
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


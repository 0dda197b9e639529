"""setpoint_node over real DDS: goals and the world it sees. Goals and markers in another frame or
outside the limits are rejected; obstacle markers as RViz treats them (lifetime, DELETE,
DELETEALL); the static obstacles file; msg_docs' examples drive the node. Domain ids 15-17, 21, 42.

Timing: what the node decides is checked against its own clock at each cycle (Cycles records
it), and waits are on conditions and counts of events, so that a busy machine (pytest --load N)
delays the tests but does not fail them. Wall-clock margins are left to mirrax-bench --ros."""
import math
import re
import time

import numpy as np
import pytest
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import OccupancyGrid
from ros_helpers import pub_examples, ros
from sensor_msgs.msg import JointState
from setpoint_helpers import (
    LATCHED,
    ROOT,
    FakeRobot,
    diag_values,
    goal,
    make_node,
)
from visualization_msgs.msg import Marker, MarkerArray

from mirrax_control.modes import Mode
from mirrax_control.nodes import goals
from mirrax_control.nodes.conversions import InvalidField
from mirrax_control.nodes.goals import Rejected
from mirrax_control.nodes.map_source import map_walls
from mirrax_control.nodes.obstacle_markers import apply_markers
from mirrax_control.world.markers import MarkerStore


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
        goal(r, x=1e300)  # the QP is not posed for it (DAQP: "problem non convex"): refused
        bad_legs = JointState(name=["phi1", "phi2"], position=[0.3, 0.5])  # phi2 > 0
        r.probe.create_publisher(JointState, "goal_legs", 10).publish(bad_legs)
        expected = ("goal_pose: rejected: frame 'map', expected 'odom'",
                    "goal_pose: rejected: pose.position.x = 1e+300 m is beyond 1e+06 m of the odom origin",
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


@pytest.mark.parametrize("x, y, field", [(1e300, 0.0, "x = 1e+300"), (0.0, -2e6, "y = -2e+06"),
                                         (1e6 + 1.0, 0.0, "x = 1e+06")])
def test_a_goal_beyond_the_reach_is_refused_naming_the_field(x, y, field):
    msg = PoseStamped()
    msg.header.frame_id = "odom"
    msg.pose.position.x, msg.pose.position.y, msg.pose.orientation.w = x, y, 1.0
    with pytest.raises(Rejected, match=re.escape(f"pose.position.{field} m is beyond 1e+06 m")):
        goals.goal_pose(msg, "odom")
    msg.pose.position.x, msg.pose.position.y = -goals.GOAL_REACH, goals.GOAL_REACH  # the edge: taken
    np.testing.assert_array_equal(goals.goal_pose(msg, "odom"), [-1e6, 1e6, 0.0])


def test_a_wall_marker_or_a_map_beyond_the_limit_is_dropped_naming_it():
    store, reports = MarkerStore(), []
    m = Marker(ns="far", id=0, type=Marker.LINE_STRIP, action=Marker.ADD)
    m.header.frame_id, m.pose.orientation.w, m.scale.x = "odom", 1.0, 0.1
    m.points = [Point(x=0.0, y=0.0), Point(x=2e6, y=0.0)]
    apply_markers(store, MarkerArray(markers=[m]), "odom", 0.0, lambda key, text, level: reports.append(text))
    assert reports == [("obstacles: marker ('far', 0) dropped: obstacle ('far', 0): wall 0 x2 = 2e+06 m "
                       "is beyond 1e+06 m (its closest point would lose precision)")]
    assert len(store.arrays()[1]) == 0
    grid = OccupancyGrid(data=[100])
    grid.header.frame_id, grid.info.width, grid.info.height, grid.info.resolution = "odom", 1, 1, 0.1
    grid.info.origin.position.x, grid.info.origin.orientation.w = 5e6, 1.0
    with pytest.raises(InvalidField, match=re.escape("map: wall 0 x1 = 5e+06 m is beyond 1e+06 m")):
        map_walls(grid, "odom", 50)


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
        shows = {"circles", "com", "support", "obstacles/file", "goal"}
        # markers of a cycle with the goal, and the status of a tracking cycle (a busy machine
        # may leave the last one stale)
        assert r.spin_until(lambda: shown.last is not None and shows <= {m.ns for m in shown.last.markers}
                            and diags.last is not None and "solve_time_ms" in diag_values(diags.last), 5.0)
        assert shown.last.markers[0].action == Marker.DELETEALL
        values = diag_values(diags.last)
        assert values["obstacles"] == "1"
        assert float(values["min_clearance"]) == pytest.approx(0.6 - 0.07 - 0.2, abs=1e-3)
        for key in ("h_balance", "solve_time_ms", "active", "latency_p50_ms", "latency_p99_ms",
                    "lateness_p50_ms", "lateness_p99_ms"):
            assert key in values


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

"""The world over ROS: setpoint_node sees walls only through the mock driver's simulated lidar
(`scan`), or only through an OccupancyGrid on `map`, in closed loop over real DDS; bad scans and
maps are dropped and reported on /diagnostics; LINE_STRIP markers are walls; every source is
drawn on ~/markers. Domain ids 46-49.

The goal's straight line crosses a wall that a local controller cannot go around: the robot must
stop at the wall without touching it (clearance >= 0 from the mock's true pose, every pose) and
stall there; the world then allows a second goal (on this side of the wall; or, with the map, a
new map without the wall) and the robot reaches it."""
import math

import numpy as np
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import OccupancyGrid
from rclpy.qos import (
    DurabilityPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from ros_helpers import ros
from sensor_msgs.msg import LaserScan
from setpoint_helpers import FakeRobot, goal, make_node
from std_msgs.msg import Float64MultiArray
from test_closed_loop import start, within
from visualization_msgs.msg import Marker, MarkerArray

from mirrax_control.kinematics import circle_positions
from mirrax_control.modes import RELEASE, Mode
from mirrax_control.nodes.setpoint_node import WHEEL_TOPIC
from mirrax_control.world.clearance import clearance

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
WALL = {"x1": 0.75, "y1": -1.0, "x2": 0.75, "y2": 1.0, "thickness": 0.05}
GOAL_BEHIND = np.array([1.5, 0.0, 0.0, 0.0, 0.0])  # the straight line crosses the wall at x = 0.75
GOAL_HERE = np.array([0.1, -0.3, 0.0, 0.0, 0.0])    # on this side of the wall


def test_scan_only_world_stops_at_the_wall_then_reaches_a_goal_it_allows(tmp_path):
    world = tmp_path / "world.yaml"
    world.write_text(yaml.safe_dump({"walls": [WALL], "obstacles": [{"x": -0.6, "y": 0.6, "r": 0.15}]}))
    circles = np.array([[-0.6, 0.6, 0.15]])
    walls = np.array([[0.75, -1.0, 0.75, 1.0, 0.025]])
    with ros(46) as r:
        setpoint, mock, true_q, send = start(r, np.zeros(5), {"world_file": str(world)}, stall_time=1.0)
        assert r.spin_until(lambda: len(setpoint.world.scan_walls) >= 1, 10.0)  # the wall, seen
        assert len(setpoint.world.walls().index) == 0 and len(setpoint.world.markers) == 0  # scan only
        send(GOAL_BEHIND)
        assert r.spin_until(lambda: setpoint.mode is Mode.STALLED, 30.0), setpoint.mode
        gaps = [clearance(mock.model, np.array(m.data), circles, walls) for m in true_q.messages]
        assert min(gaps) >= 0.0 and len(gaps) > 100
        assert gaps[-1] < 0.05 and mock.q[0] > 0.2  # it drove up to the wall and stopped there
        seen = len(true_q.messages)
        send(GOAL_HERE)
        assert r.spin_until(lambda: setpoint.mode is Mode.REACHED, 30.0), setpoint.mode
        # the true pose: the node judged reached on its measured, delayed pose, and commands in
        # flight may carry the robot on a little, not beyond RELEASE tolerances (test_closed_loop)
        assert within(mock.q, GOAL_HERE, RELEASE * 0.05)
        gaps = [clearance(mock.model, np.array(m.data), circles, walls) for m in true_q.messages[seen:]]
        assert min(gaps) >= 0.0
        assert setpoint.world_inputs.last_scan.on_body > 0  # the lidar saw the legs; dropped


def box_gap(model, q, lo, hi):
    """Smallest gap of the robot's circles to the box [lo, hi] (the occupied cells)."""
    centres, _ = circle_positions(model, q)
    outside = np.maximum(np.maximum(lo - centres, centres - hi), 0.0)
    return float(np.min(np.hypot(outside[:, 0], outside[:, 1]) - model.circle_radius))


def grid(wall: bool) -> OccupancyGrid:
    """4 m x 4 m at 0.05 m from (-2, -2) rotated by 0 (origin honoured: the cells are offset);
    with the wall, columns 55-56 of rows 20-59 occupied: the box [0.75, 0.85] x [-1, 1]."""
    msg = OccupancyGrid()
    msg.header.frame_id = "odom"
    msg.info.resolution, msg.info.width, msg.info.height = 0.05, 80, 80
    msg.info.origin.position.x = msg.info.origin.position.y = -2.0
    msg.info.origin.orientation.w = 1.0
    cells = np.zeros((80, 80), dtype=np.int8)
    cells[0, 0] = -1
    if wall:
        cells[20:60, 55:57] = 100
    msg.data = cells.ravel().tolist()
    return msg


def test_map_only_world_stops_at_the_wall_and_a_new_map_frees_the_path():
    with ros(47) as r:
        setpoint, mock, true_q, send = start(r, np.zeros(5), stall_time=1.0, scan_enabled=False)
        pub = r.probe.create_publisher(OccupancyGrid, "map", LATCHED)
        pub.publish(grid(True))
        assert r.spin_until(lambda: len(setpoint.world.map_walls) == 2, 5.0)  # 2 runs of 40 cells
        send(GOAL_BEHIND)
        assert r.spin_until(lambda: setpoint.mode is Mode.STALLED, 30.0), setpoint.mode
        lo, hi = np.array([0.75, -1.0]), np.array([0.85, 1.0])
        gaps = [box_gap(mock.model, np.array(m.data), lo, hi) for m in true_q.messages]
        assert min(gaps) >= 0.0 and gaps[-1] < 0.05 and mock.q[0] > 0.2
        pub.publish(grid(False))  # a new map replaces the old
        assert r.spin_until(lambda: setpoint.mode is Mode.REACHED, 30.0), setpoint.mode
        # (true pose 1.464, 0.035 under --load 2: 0.050 m off when the node said reached)
        assert within(mock.q, GOAL_BEHIND, RELEASE * 0.05) and len(setpoint.world.map_walls) == 0


def world_status(diags):
    for array in reversed(diags.messages):
        for status in array.status:
            if status.name.endswith("world"):
                return status, {kv.key: kv.value for kv in status.values}
    return None, {}


def scan(node, ranges, increment=math.pi / 2):
    """A scan stamped at the last pose `node` took (a busy machine may deliver FakeRobot's poses
    more than scan_source.POSE_GAP apart)."""
    msg = LaserScan(angle_min=0.0, angle_increment=increment, range_min=0.05, range_max=10.0)
    msg.header.frame_id = "laser"
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(round(node.inputs.pose_time * 1e9), 10**9)
    msg.ranges = [float(x) for x in ranges]
    return msg


def test_bad_scans_and_maps_are_dropped_and_reported_and_markers_show_every_source():
    with ros(48) as r:
        node = make_node(r, scan_voxel=0.0)
        FakeRobot(r.probe, q=np.zeros(5))
        diags = r.listen(DiagnosticArray, "/diagnostics")
        shown = r.listen(MarkerArray, "/setpoint_node/markers")
        wheels = r.listen(Float64MultiArray, WHEEL_TOPIC)
        scans = r.probe.create_publisher(LaserScan, "scan", qos_profile_sensor_data)
        maps = r.probe.create_publisher(OccupancyGrid, "map", LATCHED)
        obstacles = r.probe.create_publisher(MarkerArray, "obstacles", LATCHED)
        assert r.spin_until(lambda: node.inputs.pose is not None and node.inputs.legs is not None, 5.0)
        # NaN and inf beams dropped, the rest kept: 2 points at 3 m (+x and +y of the base)
        scans.publish(scan(node, [3.0, 3.0, math.nan, math.inf]))
        assert r.spin_until(lambda: world_status(diags)[1].get("scan_invalid_beams") == "2", 5.0)
        assert len(node.world.scan) == 2
        # a negative angle increment: the whole scan dropped, named on /diagnostics
        scans.publish(scan(node, [3.0] * 4, increment=-0.1))
        assert r.spin_until(lambda: world_status(diags)[1].get("scans_rejected") == "1", 5.0)
        status, _ = world_status(diags)
        assert status.level == DiagnosticStatus.WARN and "angle_increment is -0.1" in status.message
        # a NaN angle_min: dropped and named, not NaN obstacles that make the controller's step
        # raise (a goal where the robot is, so that the step runs in every cycle)
        goal(r, x=0.0)
        assert r.spin_until(lambda: node.mode is Mode.REACHED, 5.0), node.mode
        bad_angle = scan(node, [3.0] * 4)
        bad_angle.angle_min = math.nan
        cycles = node.cycles
        scans.publish(bad_angle)
        assert r.spin_until(lambda: world_status(diags)[1].get("scans_rejected") == "2"
                            and node.cycles >= cycles + 3, 5.0)
        assert "angle_min is nan" in world_status(diags)[0].message
        # a map whose data does not fit its size, and one of resolution 0: dropped, named
        good = grid(True)
        bad_size, bad_resolution = grid(True), grid(True)
        bad_size.info.width = 79
        bad_resolution.info.resolution = 0.0
        maps.publish(good)
        assert r.spin_until(lambda: len(node.world.map_walls) == 2, 5.0)
        maps.publish(bad_size)
        assert r.spin_until(lambda: "data has 6400 cells" in world_status(diags)[0].message, 5.0)
        maps.publish(bad_resolution)
        assert r.spin_until(lambda: "info.resolution is 0.0" in world_status(diags)[0].message, 5.0)
        assert len(node.world.map_walls) == 2  # the last good map stays
        # a LINE_STRIP of 3 points is 2 walls; a LINE_LIST of 3 points is dropped
        strip = Marker(ns="walls", id=0, type=Marker.LINE_STRIP, action=Marker.ADD)
        strip.header.frame_id = "odom"
        strip.pose.orientation.w, strip.scale.x = 1.0, 0.1
        strip.points = [type(strip.pose.position)(x=x, y=y) for x, y in ((-1.0, 2.0), (1.0, 2.0), (1.0, 3.0))]
        odd = Marker(ns="walls", id=1, type=Marker.LINE_LIST, action=Marker.ADD, points=strip.points)
        odd.header.frame_id = "odom"
        obstacles.publish(MarkerArray(markers=[strip, odd]))
        assert r.spin_until(lambda: len(node.world.markers) == 1, 5.0)
        np.testing.assert_allclose(node.world.markers.arrays()[1],
                                   [[-1, 2, 1, 2, 0.05], [1, 2, 1, 3, 0.05]])
        # every source on ~/markers, by namespace (the scan may have expired: send one more)
        scans.publish(scan(node, [3.0, 3.0, 3.0, 3.0]))

        def namespaces():
            return {m.ns for m in shown.last.markers} if shown.last else set()

        assert r.spin_until(lambda: {"obstacles/map", "obstacles/markers", "obstacles/scan"} <= namespaces(), 5.0)
        assert node.cycles > 0 and wheels.messages
        assert all(np.isfinite(m.data).all() for m in wheels.messages)

"""The message checks of the nodes (nodes/conversions.py; mock_driver_node's command check is
float_array): every reader names the bad field, values worked by hand. No DDS: messages are
built in Python."""
import math

import numpy as np
import pytest
from geometry_msgs.msg import Point, Pose, Quaternion
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import Marker

from mirrax_control.nodes.conversions import (
    InvalidField,
    Throttle,
    covariance_values,
    float_array,
    float_array_msg,
    joint_positions,
    marker_circle,
    marker_walls,
    pose2d,
    pose_covariance,
    quaternion_from_yaw,
    yaw_from_quaternion,
)

S = math.sqrt(0.5)


@pytest.mark.parametrize("data, length, names, message", [
    ([1.0, 2.0, 3.0], 4, "", "field data has 3 values, expected 4"),
    ([1.0, 2.0, 3.0, 4.0, 5.0], 4, "", "field data has 5 values, expected 4"),
    ([1.0, 2.0, 3.0], 4, "omega1..omega4 in rad/s",
     "field data has 3 values, expected 4 (omega1..omega4 in rad/s)"),
    ([1.0, math.nan], 2, "", "field data[1] = nan is not finite"),
    ([-math.inf, 0.0], 2, "phi1, phi2 in rad", "field data[0] = -inf is not finite"),
])
def test_a_bad_command_is_refused_naming_the_field(data, length, names, message):
    """The one command check of driver_node, mock_driver_node and replay (driver_commands)."""
    with pytest.raises(InvalidField) as exc:
        float_array(Float64MultiArray(data=data), length, names)
    assert str(exc.value) == message


def test_a_good_command_is_read_as_it_is():
    got = float_array(Float64MultiArray(data=[0.5, -1.5, 1e300, 0.0]), 4)
    np.testing.assert_array_equal(got, [0.5, -1.5, 1e300, 0.0])
    assert list(float_array_msg(np.array([1.0, -2.0])).data) == [1.0, -2.0]


@pytest.mark.parametrize("q, yaw", [
    ((0.0, 0.0, math.sin(0.25), math.cos(0.25)), 0.5),            # about z by 0.5 rad
    ((0.0, 0.0, 3 * math.sin(0.25), 3 * math.cos(0.25)), 0.5),    # not unit: the same yaw
    ((0.0, 0.0, -math.sin(0.25), -math.cos(0.25)), 0.5),          # -q is the same rotation
    ((0.0, 0.0, 1.0, 0.0), math.pi),                              # half a turn
    ((0.0, 0.0, -S, S), -math.pi / 2),
    ((S, 0.0, 0.0, S), 0.0),                                      # a roll of 90 deg: no yaw
    ((S, S, 0.0, 0.0), math.pi / 2),  # yaw 90 deg then roll 180 deg: (0,0,S,S) * (1,0,0,0)
])
def test_yaw_of_quaternions_worked_by_hand(q, yaw):
    x, y, z, w = q
    assert yaw_from_quaternion(Quaternion(x=x, y=y, z=z, w=w)) == pytest.approx(yaw, abs=1e-12)


def test_a_zero_or_non_finite_quaternion_is_refused_naming_the_field():
    with pytest.raises(InvalidField, match=r"^orientation is the zero quaternion$"):
        yaw_from_quaternion(Quaternion(x=0.0, y=0.0, z=0.0, w=0.0))
    with pytest.raises(InvalidField, match="zero quaternion"):  # |q|^2 = 4e-14 < 1e-12
        yaw_from_quaternion(Quaternion(x=1e-7, y=1e-7, z=1e-7, w=1e-7))
    assert yaw_from_quaternion(Quaternion(x=0.0, y=0.0, z=0.0, w=1e-5)) == 0.0  # 1e-10: usable
    with pytest.raises(InvalidField, match=r"^pose.orientation.z is nan$"):
        pose2d(Pose(orientation=Quaternion(z=math.nan, w=1.0)))


def test_quaternion_from_yaw():
    q = quaternion_from_yaw(0.5)
    assert (q.x, q.y) == (0.0, 0.0)
    assert q.z == pytest.approx(0.24740395925452294) and q.w == pytest.approx(0.9689124217106447)


def test_pose2d_reads_x_y_yaw_and_names_a_bad_field():
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = 1.5, -2.0, 7.0
    pose.orientation = Quaternion(z=S, w=S)
    np.testing.assert_allclose(pose2d(pose), [1.5, -2.0, math.pi / 2], atol=1e-12)
    pose.position.y = math.inf
    with pytest.raises(InvalidField, match=r"^odom.pose.position.y is inf$"):
        pose2d(pose, "odom.pose")
    pose.position.x = math.nan
    with pytest.raises(InvalidField, match=r"^pose.position.x is nan$"):
        pose2d(pose)


def _symmetric_6x6() -> np.ndarray:
    i, j = np.indices((6, 6))
    return (i + j) + 100.0 * (i == j)  # diagonal 100 + 2i, off-diagonal i + j


def test_the_covariance_block_is_x_y_yaw():
    block = pose_covariance(_symmetric_6x6().ravel().tolist())
    np.testing.assert_array_equal(block, [[100, 1, 5], [1, 102, 6], [5, 6, 110]])
    assert pose_covariance([0.0] * 36) is None  # all zero: unknown covariance
    full = _symmetric_6x6()
    full[2, 2] = math.nan  # z is not in the block: ignored
    assert pose_covariance(full.ravel().tolist())[2, 2] == 110


@pytest.mark.parametrize("change, message", [
    (lambda f: f[:35], "pose.covariance has 35 values, expected 36"),
    (lambda f: f + [0.0], "pose.covariance has 37 values, expected 36"),
    (lambda f: f[:5] + [math.inf] + f[6:], "non-finite"),             # (x, yaw)
    (lambda f: f[:7] + [-1.0] + f[8:], "negative variance or not symmetric"),  # var(y) < 0
    (lambda f: f[:1] + [2.0] + f[2:], "negative variance or not symmetric"),   # (x, y) != (y, x)
])
def test_a_bad_covariance_is_refused(change, message):
    with pytest.raises(InvalidField, match=message):
        pose_covariance(change(_symmetric_6x6().ravel().tolist()))


def test_covariance_values_places_the_block_at_x_y_yaw():
    values = covariance_values(np.arange(1.0, 10.0).reshape(3, 3))
    assert len(values) == 36
    # row-major 6 x 6: (x,x)=0 (x,y)=1 (x,yaw)=5 (y,x)=6 (y,y)=7 (y,yaw)=11 (yaw,x)=30 ... (yaw,yaw)=35
    assert {k: v for k, v in enumerate(values) if v} == {0: 1, 1: 2, 5: 3, 6: 4, 7: 5, 11: 6,
                                                         30: 7, 31: 8, 35: 9}


def test_joint_positions_by_name_with_the_missing_ones():
    msg = JointState(name=["wheel1", "phi2", "phi1", "extra"], position=[9.0, -0.2, 0.1])
    values, missing = joint_positions(msg, ["phi1", "phi2"])
    np.testing.assert_array_equal(values, [0.1, -0.2])
    assert missing == []
    values, missing = joint_positions(msg, ["phi1", "extra", "none"])  # 'extra' has no position
    assert values[0] == 0.1 and np.isnan(values[1:]).all()
    assert missing == ["extra", "none"]
    msg.position = [9.0, math.nan, 0.1]
    with pytest.raises(InvalidField, match=r"^position\[1\] \(phi2\) is nan$"):
        joint_positions(msg, ["phi1", "phi2"])


def test_marker_circle_takes_the_larger_scale_as_the_diameter():
    m = Marker(type=Marker.CYLINDER)
    m.pose.position.x, m.pose.position.y = 1.0, -2.0
    m.scale.x, m.scale.y = 0.4, 0.6
    assert marker_circle(m) == pytest.approx((1.0, -2.0, 0.3))
    m.scale.x, m.scale.y = 0.8, 0.6
    assert marker_circle(m)[2] == pytest.approx(0.4)
    m.scale.y = -0.1
    with pytest.raises(InvalidField, match=r"^obstacle.scale is negative \(0.8, -0.1\)$"):
        marker_circle(m, "obstacle")
    m.scale.y, m.pose.position.y = 0.1, math.nan
    with pytest.raises(InvalidField, match=r"^marker.pose.position.y is nan$"):
        marker_circle(m)


def _marker(kind: int, points: list[tuple[float, float]]) -> Marker:
    m = Marker(type=kind, points=[Point(x=x, y=y) for x, y in points])
    m.scale.x = 0.1
    m.pose.position.x, m.pose.position.y = 1.0, 2.0
    m.pose.orientation = Quaternion(z=S, w=S)  # yaw 90 deg: (x, y) -> (1 - y, 2 + x)
    return m


def test_marker_walls_strip_and_list_in_the_markers_pose():
    strip = marker_walls(_marker(Marker.LINE_STRIP, [(0, 0), (1, 0), (1, 1)]))
    np.testing.assert_allclose(strip, [[1, 2, 1, 3, 0.05], [1, 3, 0, 3, 0.05]], atol=1e-12)
    pairs = marker_walls(_marker(Marker.LINE_LIST, [(0, 0), (1, 0), (1, 1), (2, 1)]))
    np.testing.assert_allclose(pairs, [[1, 2, 1, 3, 0.05], [0, 3, 0, 4, 0.05]], atol=1e-12)


@pytest.mark.parametrize("kind, points, message", [
    (Marker.LINE_STRIP, [(0, 0)], "has 1 points, expected at least 2"),
    (Marker.LINE_LIST, [(0, 0), (1, 0), (2, 0)], "has 3 points, expected an even number >= 2"),
    (Marker.LINE_LIST, [], "has 0 points, expected an even number >= 2"),
])
def test_marker_walls_with_too_few_points_are_refused(kind, points, message):
    with pytest.raises(InvalidField, match=message):
        marker_walls(_marker(kind, points))


def test_marker_walls_name_a_bad_point_or_width():
    m = _marker(Marker.LINE_STRIP, [(0, 0), (1, math.nan)])
    with pytest.raises(InvalidField, match=r"^marker.points\[1\].y is nan$"):
        marker_walls(m)
    m = _marker(Marker.LINE_STRIP, [(0, 0), (1, 0)])
    m.scale.x = -0.1
    with pytest.raises(InvalidField, match=r"^marker.scale.x is negative \(-0.1\)$"):
        marker_walls(m)


def test_throttle_reports_once_per_key_and_period():
    t = Throttle(period=3600.0)
    assert t.ready("odom") and not t.ready("odom") and t.ready("scan") and not t.ready("scan")
    always = Throttle(period=-1.0)
    assert always.ready("odom") and always.ready("odom")


@pytest.mark.parametrize("field", ["pose.position.x", "pose.position.y", "scale.x", "scale.y"])
def test_marker_circle_names_each_non_finite_field(field):
    m = Marker(type=Marker.SPHERE)
    m.scale.x = m.scale.y = 0.2
    part, name = field.rsplit(".", 1)
    setattr(m.pose.position if part == "pose.position" else m.scale, name, math.nan)
    with pytest.raises(InvalidField, match=rf"^obstacles\[3\]\.{field} is nan$"):
        marker_circle(m, "obstacles[3]")


def test_zero_sizes_are_valid():
    m = Marker(type=Marker.CYLINDER)
    m.scale.x, m.scale.y = 0.0, 0.4
    assert marker_circle(m)[2] == pytest.approx(0.2)
    m.scale.x, m.scale.y = 0.4, 0.0
    assert marker_circle(m)[2] == pytest.approx(0.2)
    wall = _marker(Marker.LINE_STRIP, [(0, 0), (1, 0)])  # two points: the fewest, one wall
    wall.scale.x = 0.0
    np.testing.assert_allclose(marker_walls(wall), [[1, 2, 1, 3, 0.0]], atol=1e-12)
    pair = _marker(Marker.LINE_LIST, [(0, 0), (1, 0)])
    np.testing.assert_allclose(marker_walls(pair), [[1, 2, 1, 3, 0.05]], atol=1e-12)


@pytest.mark.parametrize("where, message", [
    ("x", r"^walls\.points\[1\]\.x is inf$"),
    ("scale", r"^walls\.scale\.x is nan$"),
    ("pose", r"^walls\.pose\.position\.x is nan$"),
])
def test_marker_walls_name_each_non_finite_field(where, message):
    m = _marker(Marker.LINE_STRIP, [(0, 0), (1, 0)])
    if where == "x":
        m.points[1].x = math.inf
    elif where == "scale":
        m.scale.x = math.nan
    else:
        m.pose.position.x = math.nan
    with pytest.raises(InvalidField, match=message):
        marker_walls(m, "walls")


def test_small_and_zero_variances_are_a_covariance():
    """A mocap's variances are tiny, and one may be exactly 0 (known exactly): both are valid."""
    full = np.zeros((6, 6))
    full[0, 0], full[1, 1], full[5, 5], full[0, 1], full[1, 0] = 1e-4, 2.5e-5, 0.0, 1e-6, 1e-6
    np.testing.assert_array_equal(pose_covariance(full.ravel().tolist()),
                                  [[1e-4, 1e-6, 0.0], [1e-6, 2.5e-5, 0.0], [0.0, 0.0, 0.0]])

"""The ROS-free world model (mirrax_control/world/): marker-keyed elements, world files, the
occupancy grid's runs, scan points, and World's queries, against values derived by hand."""
import math

import numpy as np
import pytest
from core_helpers import MODEL, circle_centres, circle_radii

from mirrax_control.config import ConfigError
from mirrax_control.world.circles import load_world_file, parse_obstacles
from mirrax_control.world.clearance import clearance
from mirrax_control.world.grid import check_grid, grid_walls
from mirrax_control.world.markers import MarkerStore
from mirrax_control.world.model import World
from mirrax_control.world.scan import (
    PoseHistory,
    ScanSettings,
    check_scan,
    scan_points,
    voxel_filter,
)
from mirrax_control.world.segments import distances, parse_walls

WALL = np.array([[0.0, 1.0, 2.0, 1.0, 0.05]])


def test_add_modify_delete_by_key():
    store = MarkerStore()
    store.add_circle(("a", 1), 1.0, 2.0, 0.1)
    store.add_circle(("b", 1), 3.0, 0.0, 0.2)
    store.add_circle(("a", 1), 1.5, 2.0, 0.3)  # MODIFY replaces, same key
    store.add_walls(("w", 0), WALL)
    assert len(store) == 3
    np.testing.assert_allclose(store.arrays()[0], [[1.5, 2.0, 0.3], [3.0, 0.0, 0.2]])
    np.testing.assert_allclose(store.arrays()[1], WALL)
    store.add_circle(("w", 0), 0.0, 0.0, 0.1)  # a key holds one element: the wall is replaced
    assert store.arrays()[1].shape == (0, 5)
    assert store.delete(("a", 1))
    assert not store.delete(("a", 1))
    np.testing.assert_allclose(store.arrays()[0], [[3.0, 0.0, 0.2], [0.0, 0.0, 0.1]])


def test_delete_all_keeps_the_file_and_the_map():
    world = World(np.array([[0.0, 1.0, 0.5]]), WALL)
    world.markers.add_circle(("x", 0), 1.0, 1.0, 0.1)
    world.markers.add_walls(("y", 0), WALL + [0, 1, 0, 1, 0])
    world.set_map(WALL - [0, 1, 0, 1, 0])
    assert len(world.circles()) == 2 and len(world.walls()) == 3
    world.markers.delete_all()
    np.testing.assert_allclose(world.circles(), [[0.0, 1.0, 0.5]])
    np.testing.assert_allclose(world.walls().walls, np.vstack([WALL, WALL - [0, 1, 0, 1, 0]]))
    world.set_map(np.zeros((0, 5)))  # a new map replaces the old
    np.testing.assert_allclose(world.walls().walls, WALL)


def test_lifetime_and_scan_expire():
    world = World()
    world.markers.add_circle(("t", 0), 0.0, 0.0, 0.1, expires=10.0)
    world.markers.add_circle(("t", 1), 0.0, 0.0, 0.1)
    world.set_scan(np.array([[5.0, 5.0, 0.02]]), expires=10.5)
    world.expire(9.9)
    assert len(world.circles()) == 3
    world.expire(10.0)
    assert len(world.circles()) == 2
    world.expire(10.5)
    assert len(world.circles()) == 1


@pytest.mark.parametrize("circle", [(math.nan, 0.0, 0.1), (0.0, math.inf, 0.1), (0.0, 0.0, -0.1)])
def test_bad_obstacle_rejected(circle):
    with pytest.raises(ValueError, match="obstacle"):
        MarkerStore().add_circle(("n", 0), *circle)


def test_bad_wall_rejected():
    with pytest.raises(ValueError, match="non-finite"):
        MarkerStore().add_walls(("n", 0), np.array([[0.0, 0.0, math.nan, 1.0, 0.0]]))


def test_world_file(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("start: [0, 0, 0, 0, 0]\nobstacles:\n  - {x: 1.0, y: 0.5, r: 0.2}\n"
                    "walls:\n  - {x1: 0, y1: 1, x2: 2, y2: 1, thickness: 0.1}\n  - {x1: 0, y1: 0, x2: 0, y2: 3}\n")
    circles, walls = load_world_file(path)
    np.testing.assert_allclose(circles, [[1.0, 0.5, 0.2]])
    np.testing.assert_allclose(walls, [[0, 1, 2, 1, 0.05], [0, 0, 0, 3, 0.0]])
    path.write_text("setpoints: []\n")
    assert load_world_file(path)[0].shape == (0, 3) and load_world_file(path)[1].shape == (0, 5)
    with pytest.raises(ConfigError, match="cannot read"):
        load_world_file(tmp_path / "missing.yaml")
    (tmp_path / "list.yaml").write_text("- 1\n")
    with pytest.raises(ConfigError, match="expected a mapping"):
        load_world_file(tmp_path / "list.yaml")


@pytest.mark.parametrize("items, message", [
    ({"x": 1}, "expected a list"),
    ([{"x": 1.0, "y": 0.0}], r"obstacles\[0\]: expected a mapping with exactly x, y, r"),
    ([{"x": 1.0, "y": 0.0, "r": -1.0}], r"obstacles\[0\].r: must be in"),
    ([{"x": "a", "y": 0.0, "r": 1.0}], r"obstacles\[0\].x: expected a finite number"),
])
def test_parse_obstacles_errors_name_the_entry(items, message):
    with pytest.raises(ConfigError, match=message):
        parse_obstacles(items)


@pytest.mark.parametrize("items, message", [
    ({"x1": 1}, "expected a list"),
    ([{"x1": 0, "y1": 0, "x2": 1}], r"walls\[0\]: expected a mapping with x1, y1, x2, y2"),
    ([{"x1": 0, "y1": 0, "x2": 1, "y2": 1, "r": 1}], r"walls\[0\]: expected a mapping"),
    ([{"x1": 0, "y1": 0, "x2": 1, "y2": 1, "thickness": -1}], r"walls\[0\].thickness: must be in"),
    ([{"x1": 0, "y1": "a", "x2": 1, "y2": 1}], r"walls\[0\].y1: expected a finite number"),
    ([{"x1": 0, "y1": 0, "x2": 1, "y2": 1}, {"x1": 0, "y1": 0, "x2": 2e6, "y2": 0}],
     r"walls: wall 1 x2 = 2e\+06 m is beyond 1e\+06 m \(its closest point would lose precision\)"),
])
def test_parse_walls_errors_name_the_entry(items, message):
    with pytest.raises(ConfigError, match=message):
        parse_walls(items)


def test_clearance_of_circles_and_walls():
    q = np.zeros(5)
    assert clearance(MODEL, q, np.zeros((0, 3))) == math.inf
    # Base circles at x_b in [-0.2, 0.2] with r 0.07: an obstacle r 0.1 at (0, -0.5) is
    # 0.5 - 0.07 - 0.1 away from the middle circle (the legs point to +y).
    assert clearance(MODEL, q, np.array([[0.0, -0.5, 0.1]])) == pytest.approx(0.33)
    assert clearance(MODEL, q, np.array([[0.0, 0.0, 0.1]])) < 0.0
    # A wall along y = -0.3, 0.02 thick: 0.3 - 0.07 - 0.01 from the base circles.
    wall = np.array([[-5.0, -0.3, 5.0, -0.3, 0.01]])
    assert clearance(MODEL, q, np.zeros((0, 3)), wall) == pytest.approx(0.22)
    # The legs' end circles at (-+0.216, 0.4005): the same wall at y = 0.6 is 0.6 - 0.4005 - 0.07 - 0.01 away
    assert clearance(MODEL, q, np.zeros((0, 3)), wall * [1, -2, 1, -2, 1]) == pytest.approx(0.1195)


def test_world_gaps_match_brute_force():
    rng = np.random.default_rng(2)
    circles = np.column_stack([rng.uniform(-5, 5, (30, 2)), rng.uniform(0.05, 0.3, 30)])
    starts = rng.uniform(-5, 5, (60, 2))
    walls = np.column_stack([starts, starts + rng.normal(size=(60, 2)), rng.uniform(0, 0.05, 60)])
    world = World(circles, walls)
    points, radii = rng.uniform(-5, 5, (200, 2)), rng.uniform(0.05, 0.1, 200)
    brute = np.minimum(
        (np.hypot(*(points[:, None] - circles[None, :, :2]).transpose(2, 0, 1)) - circles[:, 2]).min(axis=1),
        (distances(points, walls) - walls[:, 4]).min(axis=1)) - radii
    np.testing.assert_allclose(world.gaps(points, radii, limit=0.5), np.minimum(brute, 0.5), atol=1e-12)
    assert world.clearance(points[:1], radii[:1], limit=10.0) == pytest.approx(brute[0])


def cells_covered(walls, origin, res, cells):
    """Sample points of each cell (corners pulled in by 1e-9, edge midpoints, centre): inside
    some capsule?"""
    c, s = math.cos(origin[2]), math.sin(origin[2])
    out = []
    for i, j in cells:
        u = np.array([0.0, 0.5, 1.0])
        local = np.stack(np.meshgrid(j + u, i + u), axis=-1).reshape(-1, 2) * res
        local = np.clip(local, [j * res + 1e-9, i * res + 1e-9], [(j + 1) * res - 1e-9, (i + 1) * res - 1e-9])
        world = origin[:2] + local @ np.array([[c, s], [-s, c]])
        out.append(np.all((distances(world, walls) - walls[:, 4]).min(axis=1) <= 0.0))
    return out


GRID = np.array([  # row i (y) from the bottom; 100 occupied, 65 occupied (threshold), 64 and -1 free
    [0, 0, 0, 0, 0, 100, 0],
    [0, 100, 100, 65, 100, 0, 0],
    [0, 0, 0, 0, 0, 100, 0],
    [0, 0, 100, 0, 0, 100, 64],
    [-1, 0, 0, 0, 0, 100, 0],
])


@pytest.mark.parametrize("origin", [(0.0, 0.0, 0.0), (2.0, -1.0, math.pi / 2), (0.3, 0.4, 0.7)])
def test_grid_runs_cover_the_occupied_cells(origin):
    res = 0.1
    walls = grid_walls(GRID, res, origin)
    # one horizontal run (row 1, columns 1-4), the column-5 cells of rows 0 and 2-4 as two
    # vertical runs, the single cell (3, 2): 4 segments where cells would be 10
    assert len(walls) == 4
    np.testing.assert_allclose(walls[:, 4], res / 2)
    lengths = np.sort(np.hypot(walls[:, 2] - walls[:, 0], walls[:, 3] - walls[:, 1]))
    np.testing.assert_allclose(lengths, [0.1, 0.1, 0.3, 0.4])
    occupied = list(zip(*np.nonzero(GRID >= 65)))
    free = list(zip(*np.nonzero(GRID < 65)))
    assert all(cells_covered(walls, np.array(origin), res, occupied))
    c, s = math.cos(origin[2]), math.sin(origin[2])
    centres = np.array([origin[:2] + np.array([[c, -s], [s, c]]) @ ((np.array([j, i]) + 0.5) * res)
                        for i, j in free])
    assert np.all((distances(centres, walls) - walls[:, 4]).min(axis=1) >= -1e-12)  # free cells stay free


@pytest.mark.parametrize("args, message", [
    ((0, 5, 0.1, 0), "width x info.height is 0 x 5"),
    ((5, 5, 0.0, 25), "resolution is 0.0"),
    ((5, 5, math.nan, 25), "resolution is nan"),
    ((5, 5, 0.1, 24), "data has 24 cells, expected"),
])
def test_bad_grid_named(args, message):
    with pytest.raises(ValueError, match=message):
        check_grid(*args)


SETTINGS = ScanSettings(point_radius=0.02, voxel=0.0, offset=(0.1, 0.0, 0.0))


def test_scan_points_by_hand():
    # Base at (1, 2) facing +y (theta 90 deg), legs along +y_b = world -x; the sensor 0.1 ahead at
    # (1, 2.1). Beam 0 (sensor angle 0 = world +y) at 1.0 -> (1, 3.1); beam 3 (270 deg = world +x)
    # at 0.5 -> (1.5, 2.1); NaN, inf and below range_min dropped.
    q = np.array([1.0, 2.0, math.pi / 2, 0.0, 0.0])
    out = scan_points(MODEL, q, [1.0, math.nan, math.inf, 0.5, 0.01], 0.0, math.pi / 2, 0.05, 10.0, SETTINGS)
    np.testing.assert_allclose(out.circles, [[1.0, 3.1, 0.02], [1.5, 2.1, 0.02]], atol=1e-12)
    assert out.invalid == 3 and out.on_body == 0


def test_scan_points_on_the_robot_are_dropped():
    # phi1 = 0: leg 1's end circle at (-0.216, 0.4005) in b = world with q = 0; a sensor at the
    # origin facing it sees it at range |(-0.216, 0.4005)|
    q = np.zeros(5)
    centre = circle_centres(q)[7]
    angle, dist = math.atan2(centre[1], centre[0]), float(np.hypot(*centre))
    settings = SETTINGS._replace(offset=(0.0, 0.0, 0.0))
    out = scan_points(MODEL, q, [dist, dist + circle_radii()[7] + 0.03], angle, 1e-6, 0.0, 10.0, settings)
    assert out.on_body == 1 and len(out.circles) == 1


def test_voxel_keeps_one_point_per_cell():
    points = np.array([[0.01, 0.01], [0.04, 0.02], [0.06, 0.01], [0.02, 0.049], [-0.01, 0.0]])
    np.testing.assert_allclose(voxel_filter(points, 0.05), [[0.01, 0.01], [0.06, 0.01], [-0.01, 0.0]])


@pytest.mark.parametrize("args, message", [
    ((-0.01, 0.1, 10.0), "angle_increment is -0.01"),
    ((math.nan, 0.1, 10.0), "angle_increment is nan"),
    ((0.01, 0.1, math.inf), "range_min, range_max are 0.1, inf"),
    ((0.01, 1.0, 0.5), "range_min, range_max are 1.0, 0.5"),
])
def test_bad_scan_named(args, message):
    with pytest.raises(ValueError, match=message):
        check_scan(*args)


@pytest.mark.parametrize("angle_min, increment, message", [
    (math.nan, 0.1, "angle_min is nan"),
    (-math.inf, 0.1, "angle_min is -inf"),
    (0.0, 1e308, r"angle_increment is 1e\+308: beam 3 is at inf rad"),  # 3e308 overflows
])
def test_a_scan_whose_beam_angles_are_not_finite_is_refused(angle_min, increment, message):
    # else its points are NaN and reach the controller as obstacles, which refuses them (raises)
    with pytest.raises(ValueError, match=message):
        scan_points(MODEL, np.zeros(5), [1.0] * 4, angle_min, increment, 0.05, 10.0, SETTINGS)
    out = scan_points(MODEL, np.zeros(5), [1.0] * 4, 0.0, 1e307, 0.05, 10.0, SETTINGS)  # finite
    assert np.all(np.isfinite(out.circles))


def test_pose_history_nearest():
    history = PoseHistory(size=3)
    for t in (1.0, 1.1, 1.2, 1.3):
        history.add(t, np.full(5, t))
    assert history.nearest(1.14, 0.05)[0] == 1.1
    assert history.nearest(1.0, 0.05) is None  # dropped from the history (size 3)
    assert history.nearest(2.0, 0.05) is None  # too far from any


def test_grid_chooses_the_direction_with_fewer_runs():
    thick = np.zeros((40, 10), dtype=np.int8)
    thick[:, 4:6] = 100  # a wall two cells thick along the columns: 2 runs, not 40
    walls = grid_walls(thick, 0.05, (0.0, 0.0, 0.0))
    np.testing.assert_allclose(walls, [[0.225, 0.0, 0.225, 2.0, 0.025], [0.275, 0.0, 0.275, 2.0, 0.025]])
    assert len(grid_walls(thick.T, 0.05, (0.0, 0.0, 0.0))) == 2


def test_raycast_by_hand():
    from mirrax_control.world.raycast import cast

    circles = np.array([[2.0, 0.0, 0.5]])
    walls = np.array([[0.0, 1.0, 4.0, 1.0, 0.0], [-3.0, -1.0, -3.0, 1.0, 0.1]])
    angles = np.array([0.0, math.pi / 2, math.pi, -math.pi / 2, math.atan2(1.0, 1.0)])
    ranges = cast(np.zeros(2), angles, circles, walls)
    # +x: the circle's near side at 1.5; +y: the thin wall at 1; -x: the thick wall's face at
    # 3 - 0.1; -y: nothing; 45 deg: the thin wall at sqrt 2 (the circle is missed: its centre is
    # sqrt 2 off the ray, more than 0.5)
    np.testing.assert_allclose(ranges, [1.5, 1.0, 2.9, np.inf, math.sqrt(2.0)])
    # from inside the circle, the ray passes through it and hits the wall beyond it at y = 1
    assert cast(np.array([2.0, 0.0]), np.array([math.pi / 2]), circles, walls)[0] == pytest.approx(1.0)
    # the thick wall's end cap: a ray along y = 1.05 towards -x hits the cap of (-3, 1) r 0.1
    cap = cast(np.array([0.0, 1.05]), np.array([math.pi]), circles[:0], walls[1:])[0]
    assert cap == pytest.approx(3.0 - math.sqrt(0.1**2 - 0.05**2))


def test_scan_chains_become_walls_that_cover_every_point():
    # A flat wall at x = 1.5 seen from the origin over -0.5..0.5 rad (points 7.5 mm apart) with
    # a 0.3 m hole in it around beam 100, and one point far out alone: two straight chains, one
    # segment each, every point within the tolerance of them; the lone point stays a circle.
    q = np.zeros(5)
    q[3:5] = [math.pi / 2, -math.pi / 2]  # legs along the base axis: out of the way
    angles = np.linspace(-0.5, 0.5, 201)
    ranges = 1.5 / np.cos(angles)
    hole = np.abs(1.5 * np.tan(angles)) < 0.15
    ranges[hole] = math.inf
    ranges[0] = 4.0
    settings = ScanSettings(point_radius=0.02, voxel=0.0, offset=(0.0, 0.0, 0.0), join=0.1, tolerance=0.01)
    out = scan_points(MODEL, q, ranges, -0.5, 0.005, 0.05, 10.0, settings)
    np.testing.assert_allclose(out.circles, [[4.0 * math.cos(0.5), -4.0 * math.sin(0.5), 0.02]], atol=1e-12)
    assert len(out.walls) == 2 and out.points == 201 - hole.sum()
    np.testing.assert_allclose(out.walls[:, [0, 2]], 1.5, atol=1e-9)
    np.testing.assert_allclose(out.walls[:, 4], 0.03)
    ys = np.sort(out.walls[:, [1, 3]].ravel())
    assert ys[1] < -0.15 + 0.01 and ys[2] > 0.15 - 0.01  # the hole stays open
    # a curved chain (a circle of radius 0.5 seen from its centre) keeps enough vertices that
    # every point is within the tolerance
    arc = np.stack([0.5 * np.cos(angles), 0.5 * np.sin(angles)], axis=-1) + [2.0, 0.0]
    from mirrax_control.world.scan import chains
    single, segments = chains(arc, 0.1, 0.01)
    walls = np.column_stack([segments, np.zeros(len(segments))])
    assert len(single) == 0 and 3 < len(segments) < 50
    assert distances(arc, walls).min(axis=1).max() <= 0.01 + 1e-12

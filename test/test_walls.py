"""Wall segments (world/segments.py, constraints/walls.py): the point-to-segment distance and its
gradient against finite differences of a distance written here (interior, both ends, both sides),
the rows against finite differences of h, exact culling, the spatial index, and one segment
against the densest circle approximation of it."""
from __future__ import annotations

import re

import numpy as np
import pytest
from core_helpers import (
    MODEL,
    PARAMS,
    central_diff,
    circle_centres,
    circle_radii,
    random_q,
)

from mirrax_control import kinematics as kin
from mirrax_control.constraints.collision import circle_speed_bound
from mirrax_control.constraints.walls import WallCollision
from mirrax_control.controller import Controller
from mirrax_control.world.index import SegmentIndex
from mirrax_control.world.segments import distance_gradient, distances

A, B = np.array([1.0, 0.5]), np.array([3.0, 1.5])  # a segment at an angle


def reference_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Cases by hand: beyond a, beyond b (the end points), else the perpendicular distance
    |cross(b - a, p - a)| / |b - a|."""
    e = b - a
    if (p - a) @ e <= 0.0:
        return float(np.hypot(*(p - a)))
    if (p - b) @ e >= 0.0:
        return float(np.hypot(*(p - b)))
    return float(abs(e[0] * (p - a)[1] - e[1] * (p - a)[0]) / np.hypot(*e))


@pytest.mark.parametrize("where, point", [
    ("interior, left", [2.0, 1.6]), ("interior, right", [2.2, 0.4]),
    ("past a, left", [0.6, 0.9]), ("past a, right", [0.9, 0.1]), ("behind a", [0.2, 0.1]),
    ("past b, left", [3.1, 2.2]), ("past b, right", [3.4, 1.2]), ("behind b", [3.9, 1.9]),
])
def test_distance_and_gradient_against_finite_differences(where, point):
    p = np.array(point)
    wall = np.array([*A, *B, 0.0])
    assert distances(p[None], wall[None])[0, 0] == pytest.approx(reference_distance(p, A, B), abs=1e-12)
    fd = central_diff(lambda x: reference_distance(x, A, B), p)
    np.testing.assert_allclose(distance_gradient(p, wall), fd, atol=1e-8)
    assert np.hypot(*distance_gradient(p, wall)) == pytest.approx(1.0)


def test_degenerate_segment_is_a_point():
    wall = np.array([1.0, 1.0, 1.0, 1.0, 0.0])
    assert distances(np.array([[4.0, 5.0]]), wall[None])[0, 0] == pytest.approx(5.0)


def wall_h(q: np.ndarray, walls: np.ndarray, margin: float) -> np.ndarray:
    """h_ij = (r_i + w_j + margin)^2 - dist(p_i, wall_j)^2 (Eq. 15 with the segment distance), from
    the circle centres and the distance written in this file."""
    centres, radii = circle_centres(q), circle_radii()
    dist = np.array([[reference_distance(c, w[:2], w[2:4]) for w in walls] for c in centres])
    return (radii[:, None] + walls[None, :, 4] + margin) ** 2 - dist**2


def test_rows_are_the_gradient_of_h():
    rng = np.random.default_rng(3)
    walls_family = WallCollision(MODEL, PARAMS.replace(cull_obstacles=False, collision_margin=0.01,
                                                       eta_collision=0.7))
    kinds = {"interior": 0, "end": 0}
    for _ in range(30):
        q = random_q(rng)
        centres = circle_centres(q)
        walls = []
        for _ in range(3):  # walls near random circles, at random angles and lengths
            c = centres[rng.integers(len(centres))] + rng.normal(scale=0.2, size=2)
            e = rng.normal(size=2) * rng.uniform(0.05, 0.6)
            walls.append([*(c - e), *(c + e), rng.uniform(0.0, 0.05)])
        walls = np.array(walls)
        r = walls_family.rows(kin.evaluate(MODEL, q), walls)
        assert len(r.labels) == len(centres) * len(walls)
        fd = central_diff(lambda x, w=walls: wall_h(x, w, 0.01), q)
        h = wall_h(q, walls, 0.01)
        for k, label in enumerate(r.labels):
            i, j = (int(part[1:]) for part in label.split(":")[1].split("-"))
            assert r.h[k] == pytest.approx(h[i, j], abs=1e-12)
            np.testing.assert_allclose(r.g[k], fd[i, j], atol=1e-6)
            assert r.upper[k] == pytest.approx(-0.7 * r.h[k]) and r.lower[k] == -np.inf
            e = walls[j, 2:4] - walls[j, :2]
            t = (centres[i] - walls[j, :2]) @ e / (e @ e)
            kinds["interior" if 0.0 < t < 1.0 else "end"] += 1
    assert min(kinds.values()) > 50  # both cases covered


def culling_radius(speed: np.ndarray, eta: float, d: np.ndarray) -> np.ndarray:
    """The root of eta (R^2 - d^2) = 2 R s (test_culling.py's, for the centre line distance)."""
    a = speed / eta
    return a + np.sqrt(a * a + d * d)


def test_culling_and_the_index_never_change_the_command():
    """Walls at and just beyond each circle's culling radius (tangent there), plus walls near:
    the culled rows, the index's rows and every row give the same command (daqp: exact)."""
    rng = np.random.default_rng(5)
    params = PARAMS.replace(backend="daqp")
    culled, full = Controller(MODEL, params), Controller(MODEL, params.replace(cull_obstacles=False))
    fewer = active = 0
    for _ in range(60):
        q = random_q(rng)
        state = kin.evaluate(MODEL, q)
        speed = circle_speed_bound(state, params.u_lim)
        walls = []
        for factor in (1.0 - 1e-9, 1.0 + 1e-9, 1.0 + 1e-6, 1.01, 1.2):
            i = rng.integers(len(speed))
            w = rng.uniform(0.0, 0.05)
            radius = culling_radius(speed[i], params.eta_collision, MODEL.circle_radius[i] + w) * factor
            normal = rng.normal(size=2)
            normal /= np.hypot(*normal)
            foot = state.circles[i] + radius * normal
            tangent = np.array([-normal[1], normal[0]]) * rng.uniform(0.1, 1.0)
            walls.append([*(foot - tangent), *(foot + tangent), w])
        walls = np.array(walls)
        keep = [np.min(distances(state.circles, walls[j:j + 1])[:, 0] - MODEL.circle_radius - walls[j, 4]) > 0
                for j in range(len(walls))]
        walls = walls[keep]
        goal = q + rng.uniform(-0.5, 0.5, 5)
        goal[3:5] = np.clip(goal[3:5], MODEL.joint_lower, MODEL.joint_upper)
        a, b = culled.step(q, goal, None, walls), full.step(q, goal, None, walls)
        c = culled.step(q, goal, None, SegmentIndex(walls, bin_size=rng.uniform(0.1, 2.0)))
        fine = culled.step(q, goal, None, SegmentIndex(walls, bin_size=0.03))  # bins near exact
        assert a.status.ok and b.status.ok and c.status.ok and fine.status.ok
        np.testing.assert_allclose(a.u, b.u, atol=1e-9)
        np.testing.assert_allclose(c.u, b.u, atol=1e-9)
        np.testing.assert_allclose(fine.u, b.u, atol=1e-9)
        fewer += len(a.status.h["walls"]) < len(b.status.h["walls"])
        active += any(label.startswith("walls") for label in b.status.active)
    assert fewer >= 50 and active >= 3  # culling happened, and walls bound the command


def test_index_near_returns_every_wall_within_the_radius():
    rng = np.random.default_rng(8)
    starts = rng.uniform(-10, 10, (400, 2))
    walls = np.column_stack([starts, starts + rng.normal(scale=1.0, size=(400, 2)),
                             rng.uniform(0, 0.1, 400)])
    index = SegmentIndex(walls)
    for _ in range(200):
        points = rng.uniform(-10, 10, (3, 2))
        radii = rng.uniform(0.0, 2.0, 3)
        near = index.near(points, radii)
        gap = distances(points, walls) - walls[:, 4] - radii[:, None]
        expected = walls[np.any(gap <= 0.0, axis=0)]
        found = {tuple(w) for w in near.tolist()}
        assert {tuple(w) for w in expected.tolist()} <= found
        assert len(near) < len(walls) / 4  # and it is a small part of the map
    assert len(index.near(points, np.full(3, np.inf))) == len(walls)
    assert SegmentIndex(np.zeros((0, 5))).near(points, radii).shape == (0, 5)


@pytest.mark.parametrize("half_length", [20.0, 1e4, 1e6])
def test_a_wall_of_any_length_is_found_and_binds_as_the_same_wall_unindexed(half_length):
    # A wall across x = 0.5, 0.05 thick: near the robot every length is the same wall. 20 m is
    # binned; 1e4 m (40 000 bins) and 1e6 m (segments.COORD_LIMIT: longer walls are refused) are
    # kept apart and returned by every query.
    wall = np.array([[0.5, -half_length, 0.5, half_length, 0.05]])
    index = SegmentIndex(wall)
    np.testing.assert_array_equal(index.near(np.zeros((1, 2)), np.array([1.0])), wall)
    ctrl = Controller(MODEL, PARAMS)
    q, goal = np.zeros(5), np.array([1.0, 0.0, 0.0, 0.0, 0.0])
    indexed = ctrl.step(q, goal, None, index)
    plain = ctrl.step(q, goal, None, np.array([[0.5, -20.0, 0.5, 20.0, 0.05]]))  # no index
    assert indexed.status.ok and any(a.startswith("walls") for a in indexed.status.active)
    np.testing.assert_allclose(indexed.u, plain.u, atol=1e-9)


def line_of_circles(a: np.ndarray, b: np.ndarray, w: float, n: int) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)[:, None]
    return np.column_stack([a + (b - a) * t, np.full(n, w)])


STRAIGHT = np.array([0.0, 0.0, 0.0, np.pi / 2, -np.pi / 2])  # every circle on the x axis


def test_one_segment_commands_what_the_densest_circles_do_head_on():
    """The robot in its straight line drives at a wall across its path (symmetric about the x
    axis, so the binding circle moves along the wall's normal). Circles of radius w every s along
    the segment (one at the foot of the binding circle) lie between the capsules of half thickness
    w - delta and w, delta = w - sqrt(w^2 - (s/2)^2): the command may differ from the wall's by at
    most what that change of w does. The wall is one row a robot circle, the circles hundreds."""
    params = PARAMS.replace(backend="daqp", enable_balance=False)
    controller = Controller(MODEL, params)
    goal = STRAIGHT + [1.0, 0, 0, 0, 0]
    w, s = 0.05, 0.002
    x = 0.216 + 0.4005 + 0.07 + w + 0.02  # 2 cm in front of the front circle
    a, b = np.array([x, -0.5]), np.array([x, 0.5])
    delta = w - np.sqrt(w * w - (s / 2) ** 2)
    wall = controller.step(STRAIGHT, goal, None, np.array([[*a, *b, w]]))
    thinner = controller.step(STRAIGHT, goal, None, np.array([[*a, *b, w - delta]]))
    circles = controller.step(STRAIGHT, goal, line_of_circles(a, b, w, round(1.0 / s) + 1))
    assert wall.status.ok and circles.status.ok
    assert wall.status.active == ("walls:c10-o0",)  # the front circle binds
    geometric = float(np.max(np.abs(thinner.u - wall.u)))
    assert 0.0 < geometric < 1e-3
    assert np.max(np.abs(circles.u - wall.u)) <= geometric
    rows_wall, rows_circles = len(wall.status.h["walls"]), len(circles.status.h["collision"])
    assert rows_wall <= len(MODEL.circle_radius) and rows_circles > 100 * rows_wall


def test_dense_circles_also_brake_sliding_along_the_wall():
    """Where the binding circle slides along the wall at V_t, circle j at e along the wall from
    the foot has h_j = h - e^2 and the row's left side gains 2 e V_t: the wall's command violates
    it by 2 e V_t - eta e^2, at most V_t^2 / eta at e = V_t / eta (independent of the spacing).
    The circles are the stricter model by that much; one segment is exactly the wall."""
    params = PARAMS.replace(backend="daqp", enable_balance=False)
    controller = Controller(MODEL, params)
    q = np.array([0.0, 0.0, 0.0, 0.5, -0.5])
    goal = np.array([2.0, 1.0, 0.0, 0.5, -0.5])  # forward and along the wall
    w, s = 0.05, 0.001
    a, b = np.array([0.75, -1.0]), np.array([0.75, 1.0])
    wall = controller.step(q, goal, None, np.array([[*a, *b, w]]))
    (label,) = [x for x in wall.status.active if x.startswith("walls")]
    i = int(label.split(":c")[1].split("-")[0])
    v_t = float((wall.state.circles_jac[i] @ wall.q_dot)[1])  # along the wall (y)
    circles = line_of_circles(a, b, w, round(2.0 / s) + 1)
    _, qp = controller.assemble(q, goal, circles)
    rows = [k for k, name in enumerate(qp.labels) if name.startswith(f"collision:c{i}-")]
    violation = float(np.max(qp.g[rows, :5] @ wall.q_dot - qp.upper[rows]))  # collision: 0 on t
    eta = params.eta_collision
    assert abs(v_t) > 0.01
    assert v_t**2 / eta - eta * s * s / 4 - 1e-9 <= violation <= v_t**2 / eta + 1e-9


def test_controller_checks_walls():
    controller = Controller(MODEL, PARAMS)
    q, goal = np.zeros(5), np.zeros(5)
    with pytest.raises(ValueError, match="walls"):
        controller.step(q, goal, None, np.array([[0.0, 1.0, np.nan, 1.0, 0.0]]))
    with pytest.raises(ValueError, match="walls"):
        controller.step(q, goal, None, np.zeros((1, 4)))
    with pytest.raises(ValueError, match="half thickness"):
        controller.step(q, goal, None, np.array([[0.0, 1.0, 1.0, 1.0, -0.1]]))
    # coordinates past COORD_LIMIT = 1e6 m: refused, named (such a wall across the path, from
    # y = -1.234e20 to 3.21e20 m, did not bind: its closest point lost to rounding; at 1e154 m
    # the squares overflow); at the limit, an asymmetric wall binds as a 20 m one does
    for a, b in ((-1.234e20, 3.21e20), (-1e154, 1e154)):
        with pytest.raises(ValueError, match=re.escape(f"wall 0 y1 = {a:g} m is beyond 1e+06 m")):
            controller.step(q, goal, None, np.array([[0.5, a, 0.5, b, 0.05]]))
    ahead = np.array([1.0, 0.0, 0.0, 0.0, 0.0])  # through the wall across x = 0.5: it binds
    edge = controller.step(q, ahead, None, np.array([[0.5, -0.3e6, 0.5, 1e6, 0.05]]))
    near = controller.step(q, ahead, None, np.array([[0.5, -20.0, 0.5, 20.0, 0.05]]))
    assert edge.status.ok and any(a.startswith("walls") for a in edge.status.active)
    np.testing.assert_allclose(edge.u, near.u, atol=1e-9)
    # walls=None is the circles-only controller: no walls rows
    result = controller.step(q, goal + [0.1, 0, 0, 0, 0])
    assert len(result.status.h["walls"]) == 0

"""Wall segments: the distance of points to segments [a, b] and its gradient, and the walls key
of scenario files.

For a point p, the closest point of [a, b] is c = a + t (b - a) with t = clip((p - a).(b - a) /
|b - a|^2, 0, 1), the distance dist = |p - c| and, for dist > 0, its gradient n = (p - c) / dist,
the unit vector from the closest point: along the normal inside the segment, radial past an
end. (At t in (0, 1), dc/dp is along b - a, orthogonal to p - c; at an end c is fixed.)
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from mirrax_control import config as cfg

WALL_KEYS = {"x1", "y1", "x2", "y2"}
# m, the largest wall coordinate taken. closest_offsets subtracts products of coordinates, so the
# closest point's error grows as eps |coordinate|: a wall from y = -1.234e20 to 3.21e20 m across
# the robot's path did not bind at all, and beyond 1e154 m the squares overflow. Within 1e6 m the
# error is under 1e-9 m.
COORD_LIMIT = 1e6


def closest_offsets(px: np.ndarray, py: np.ndarray, walls: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """p - c for points (px, py) (n,) against walls (m, 5): two (n, m) arrays (walls on the fast
    axis)."""
    ax, ay, bx, by = walls[:, 0], walls[:, 1], walls[:, 2], walls[:, 3]
    ex, ey = bx - ax, by - ay
    length2 = ex * ex + ey * ey
    inv = np.divide(1.0, length2, out=np.zeros_like(length2), where=length2 > 0.0)  # a == b: t = 0
    dx, dy = px[:, None] - ax, py[:, None] - ay  # p - a
    t = np.clip((dx * ex + dy * ey) * inv, 0.0, 1.0)
    return dx - t * ex, dy - t * ey


def distances(points: np.ndarray, walls: np.ndarray) -> np.ndarray:
    """Distance of each point (n, 2) to each segment's centre line, (n, m)."""
    ox, oy = closest_offsets(points[:, 0], points[:, 1], walls)
    return np.hypot(ox, oy)


def distance_gradient(point: np.ndarray, wall: np.ndarray) -> np.ndarray:
    """d dist / d p of one point against one wall, (2,) (the unit vector from the closest point);
    zero on the segment, where the distance has no gradient."""
    ox, oy = closest_offsets(point[:1], point[1:2], wall[None])
    offset = np.array([ox[0, 0], oy[0, 0]])
    norm = float(np.hypot(*offset))
    return offset / norm if norm > 0.0 else np.zeros(2)


def parse_walls(items: Any, where: str = "walls") -> np.ndarray:
    """A file's `walls: [{x1, y1, x2, y2, thickness?}, ...]` as (m, 5) with w = thickness / 2
    (default thickness 0); ConfigError names the bad entry."""
    if not isinstance(items, list):
        raise cfg.ConfigError(f"{where}: expected a list of {{x1, y1, x2, y2, thickness?}}, got {items!r}")
    rows = []
    for j, item in enumerate(items):
        key = f"{where}[{j}]"
        if not isinstance(item, Mapping) or not WALL_KEYS <= set(item) <= WALL_KEYS | {"thickness"}:
            raise cfg.ConfigError(f"{key}: expected a mapping with x1, y1, x2, y2 and an optional "
                                  f"thickness, got {item!r}")
        flat = {f"{key}.{k}": v for k, v in item.items()}
        thickness = cfg.number(flat, f"{key}.thickness", low=0.0) if "thickness" in item else 0.0
        rows.append([*(cfg.number(flat, f"{key}.{k}") for k in ("x1", "y1", "x2", "y2")),
                     thickness / 2.0])
    try:
        return check_walls(np.array(rows, dtype=float).reshape(-1, 5), where)
    except ValueError as exc:  # a coordinate beyond COORD_LIMIT
        raise cfg.ConfigError(str(exc)) from exc


def check_walls(walls: np.ndarray, where: str = "walls") -> np.ndarray:
    """As a float (m, 5) array; ValueError naming `where` on a bad shape, a non-finite value or a
    negative half thickness."""
    arr = np.asarray(walls, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 5:
        raise ValueError(f"{where}: expected shape (m, 5) [x1, y1, x2, y2, w], got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{where}: non-finite value in {arr[~np.isfinite(arr).all(axis=1)].tolist()}")
    far = np.abs(arr[:, :4]) > COORD_LIMIT
    if far.any():
        row, col = np.argwhere(far)[0]
        raise ValueError(f"{where}: wall {row} {('x1', 'y1', 'x2', 'y2')[col]} = {arr[row, col]:g} m is "
                         f"beyond {COORD_LIMIT:g} m (its closest point would lose precision)")
    if len(arr) and arr[:, 4].min() < 0.0:
        raise ValueError(f"{where}: negative half thickness in {arr[:, 4].tolist()}")
    return arr

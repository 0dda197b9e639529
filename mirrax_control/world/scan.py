"""A laser scan as point obstacles in the world frame.

Beam k at angle angle_min + k angle_increment in the sensor frame with a valid range (finite,
range_min..range_max) is the point r (cos a, sin a); the sensor sits at scan_offset [x, y, yaw]
in base_link (no TF in this package: the offset is a parameter), the base at the pose of the
scan's stamp (the nearest of a short pose history). Points are decimated to one per voxel
(square cells of side `voxel`, the first beam's point in each), and points inside the robot's
own circles (the lidar sees its legs) are dropped.

Consecutive points (in beam order) at most `join` apart form a chain; each chain is simplified
(Douglas-Peucker) to a polyline that no point of it is more than `tolerance` from, and becomes
walls of half thickness point_radius + tolerance: they cover every point's disc, and a wall seen
by hundreds of beams is a few segments in the QP instead of hundreds of nearly parallel circle
rows (which make OSQP crawl). A gap of at most `join` between two point discs is closed; with join
below the diameter of the robot's smallest circle no passage the robot could use is. Points
without a neighbour stay circles.
"""
from __future__ import annotations

import math
from collections import deque
from typing import NamedTuple

import numpy as np

from mirrax_control.kinematics import circle_positions
from mirrax_control.model import RobotModel


class ScanSettings(NamedTuple):
    point_radius: float                    # radius of each point obstacle (m)
    voxel: float                           # decimation cell (m); 0: none
    offset: tuple[float, float, float]     # sensor pose in base_link [x, y, yaw]
    join: float = 0.1                      # neighbours at most this apart are chained (m); 0: none
    tolerance: float = 0.01                # of the polyline simplification (m)


class ScanPoints(NamedTuple):
    circles: np.ndarray   # (n, 3) world [x, y, point_radius]: points without a neighbour
    walls: np.ndarray     # (m, 5) the chains' simplified polylines
    points: int           # points kept (after decimation and the body)
    invalid: int          # beams dropped for a non-finite or out-of-range value
    on_body: int          # points dropped inside the robot's circles


def check_scan(angle_increment: float, range_min: float, range_max: float) -> None:
    """ValueError naming the field when the scan's geometry is unusable."""
    if not (math.isfinite(angle_increment) and angle_increment > 0.0):
        raise ValueError(f"angle_increment is {angle_increment}, expected a finite value > 0")
    if not (math.isfinite(range_min) and math.isfinite(range_max) and 0.0 <= range_min < range_max):
        raise ValueError(f"range_min, range_max are {range_min}, {range_max}, expected finite "
                         "0 <= range_min < range_max")


def check_angles(angle_min: float, angle_increment: float, beams: int) -> None:
    """ValueError naming the field when a beam's angle is not finite (NaN points would reach
    the controller as obstacles)."""
    if not math.isfinite(angle_min):
        raise ValueError(f"angle_min is {angle_min}, expected a finite value")
    last = angle_min + angle_increment * max(beams - 1, 0)
    if not math.isfinite(last):
        raise ValueError(f"angle_increment is {angle_increment}: beam {beams - 1} is at {last} rad, "
                         "expected a finite angle")


def voxel_filter(points: np.ndarray, voxel: float) -> np.ndarray:
    """One point per square cell of side voxel (the first in order), (k, 2)."""
    if voxel <= 0.0 or len(points) < 2:
        return points
    cells = np.floor(points / voxel).astype(np.int64)
    _, first = np.unique(cells[:, 0] * (1 << 32) + cells[:, 1], return_index=True)
    return points[np.sort(first)]


def scan_points(model: RobotModel, q: np.ndarray, ranges: np.ndarray, angle_min: float,
                angle_increment: float, range_min: float, range_max: float,
                settings: ScanSettings) -> ScanPoints:
    """The obstacles of one scan taken at configuration q (ValueError from check_scan and
    check_angles)."""
    check_scan(angle_increment, range_min, range_max)
    ranges = np.asarray(ranges, dtype=float)
    check_angles(angle_min, angle_increment, len(ranges))
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(ranges) & (ranges >= range_min) & (ranges <= range_max)
    beams = np.flatnonzero(valid)
    r = ranges[beams]
    x, y, yaw = settings.offset
    angle = q[2] + yaw + angle_min + angle_increment * beams
    c, s = math.cos(q[2]), math.sin(q[2])
    sensor = (q[0] + c * x - s * y, q[1] + s * x + c * y)
    points = voxel_filter(np.stack([sensor[0] + r * np.cos(angle), sensor[1] + r * np.sin(angle)],
                                   axis=-1), settings.voxel)
    centres, _ = circle_positions(model, q)
    dist = np.hypot(points[:, None, 0] - centres[:, 0], points[:, None, 1] - centres[:, 1])
    body = np.any(dist < model.circle_radius + settings.point_radius, axis=1)
    kept = points[~body]
    single, walls = chains(kept, settings.join, settings.tolerance)
    circles = np.column_stack([single, np.full(len(single), settings.point_radius)])
    walls = np.column_stack([walls, np.full(len(walls), settings.point_radius + settings.tolerance)])
    return ScanPoints(circles, walls, len(kept), len(ranges) - len(beams), int(body.sum()))


def simplify(chain: np.ndarray, tolerance: float) -> np.ndarray:
    """Douglas-Peucker: the indices of the vertices kept, every point within tolerance of the
    polyline through them."""
    keep = np.zeros(len(chain), dtype=bool)
    keep[[0, -1]] = True
    stack = [(0, len(chain) - 1)]
    while stack:
        i, j = stack.pop()
        if j - i < 2:
            continue
        a, e = chain[i], chain[j] - chain[i]
        rel = chain[i + 1:j] - a
        length2 = float(e @ e)
        t = np.minimum(np.maximum(rel @ e / length2, 0.0), 1.0) if length2 > 0.0 else np.zeros(len(rel))
        off = rel - t[:, None] * e
        k = int(np.argmax(off[:, 0] ** 2 + off[:, 1] ** 2))
        if off[k] @ off[k] > tolerance * tolerance:
            keep[i + 1 + k] = True
            stack += [(i, i + 1 + k), (i + 1 + k, j)]
    return np.flatnonzero(keep)


def chains(points: np.ndarray, join: float, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """Points (in beam order) without a neighbour within join, (k, 2), and the segments (m, 4) of
    the simplified chains of the others."""
    if len(points) < 2 or join <= 0.0:
        return points, np.zeros((0, 4))
    gap = np.hypot(*np.diff(points, axis=0).T)
    breaks = np.flatnonzero(gap > join) + 1
    starts, ends = np.concatenate([[0], breaks]), np.concatenate([breaks, [len(points)]])
    single = [points[s] for s, e in zip(starts, ends) if e - s == 1]
    segments = []
    for s, e in zip(starts, ends):
        if e - s >= 2:
            chain = points[s:e]
            vertices = chain[simplify(chain, tolerance)]
            segments.append(np.column_stack([vertices[:-1], vertices[1:]]))
    return (np.array(single).reshape(-1, 2),
            np.vstack(segments) if segments else np.zeros((0, 4)))


class PoseHistory:
    """The last configurations with their times, for the pose at a scan's stamp."""

    def __init__(self, size: int = 64) -> None:
        self._items: deque[tuple[float, np.ndarray]] = deque(maxlen=size)

    def add(self, t: float, q: np.ndarray) -> None:
        self._items.append((t, q))

    def nearest(self, t: float, max_gap: float) -> np.ndarray | None:
        """q of the entry nearest to t, None when none is within max_gap."""
        best = min(self._items, key=lambda item: abs(item[0] - t), default=None)
        return best[1] if best is not None and abs(best[0] - t) <= max_gap else None

"""Obstacle circles in the world frame: a store keyed like RViz markers, the scenario file's
static list, and the robot's clearance from them. ROS-free; the nodes convert messages to calls.

Marker semantics follow RViz: ADD and MODIFY insert or replace the obstacle of (ns, id), DELETE
removes it, DELETEALL removes every marker obstacle (all namespaces); a non-zero lifetime makes
an obstacle expire. Static obstacles (from a file) are configuration: DELETEALL keeps them.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mirrax_control import config as cfg
from mirrax_control.kinematics import circle_positions
from mirrax_control.model import RobotModel

Key = tuple[str, int]


class ObstacleStore:
    """The array the controller reads is built once per change, not once per control cycle."""

    def __init__(self, static: np.ndarray | None = None) -> None:
        self.static = np.zeros((0, 3)) if static is None else np.asarray(static, float).reshape(-1, 3)
        self._items: dict[Key, tuple[np.ndarray, float]] = {}  # key -> ([x, y, r], expiry time)
        self._array: np.ndarray | None = None  # cache of array(); None after a change
        self._next_expiry = math.inf

    def add(self, key: Key, x: float, y: float, r: float, expires: float = math.inf) -> None:
        """Insert or replace; ValueError on a non-finite value or a negative radius."""
        circle = np.array([x, y, r], dtype=float)
        if not np.all(np.isfinite(circle)) or r < 0.0:
            raise ValueError(f"obstacle {key}: expected finite x, y and r >= 0, got {circle.tolist()}")
        self._items[key] = (circle, expires)
        self._next_expiry = min(self._next_expiry, expires)
        self._array = None

    def delete(self, key: Key) -> bool:
        """Remove one; False when it was not there."""
        self._array = None
        return self._items.pop(key, None) is not None

    def delete_all(self) -> None:
        self._items.clear()
        self._array = None

    def expire(self, now: float) -> None:
        if now < self._next_expiry:
            return
        self._items = {k: v for k, v in self._items.items() if v[1] > now}
        self._next_expiry = min((v[1] for v in self._items.values()), default=math.inf)
        self._array = None

    def __len__(self) -> int:
        return len(self.static) + len(self._items)

    def array(self) -> np.ndarray:
        """(n, 3) world [x, y, r], read-only: the static ones first, then the markers in
        insertion order."""
        if self._array is None:
            dynamic = [circle for circle, _ in self._items.values()]
            self._array = np.vstack([self.static, *dynamic]) if dynamic else self.static.copy()
            self._array.flags.writeable = False
        return self._array


def parse_obstacles(items: Any, where: str = "obstacles") -> np.ndarray:
    """A scenario's `obstacles: [{x, y, r}, ...]` as (n, 3); ConfigError names the bad entry."""
    if not isinstance(items, list):
        raise cfg.ConfigError(f"{where}: expected a list of {{x, y, r}}, got {items!r}")
    rows = []
    for j, item in enumerate(items):
        key = f"{where}[{j}]"
        if not isinstance(item, Mapping) or set(item) != {"x", "y", "r"}:
            raise cfg.ConfigError(f"{key}: expected a mapping with exactly x, y, r, got {item!r}")
        flat = {f"{key}.{k}": v for k, v in item.items()}
        rows.append([cfg.number(flat, f"{key}.x"), cfg.number(flat, f"{key}.y"),
                     cfg.number(flat, f"{key}.r", low=0.0)])
    return np.array(rows, dtype=float).reshape(-1, 3)


def load_obstacles_file(path: str | Path) -> np.ndarray:
    """The `obstacles` list of a scenario file (other keys are ignored); (0, 3) when absent."""
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise cfg.ConfigError(f"cannot read obstacles file {path}: {exc}") from exc
    if not isinstance(doc, Mapping):
        raise cfg.ConfigError(f"{path}: expected a mapping with an obstacles list")
    return parse_obstacles(doc.get("obstacles", []), f"{path}: obstacles")


def gaps(model: RobotModel, q: np.ndarray, obstacles: np.ndarray) -> np.ndarray:
    """Each obstacle's gap to its nearest robot circle (m), (n_o,); negative when they overlap."""
    circles, _ = circle_positions(model, q)
    dist = np.linalg.norm(obstacles[None, :, :2] - circles[:, None, :], axis=-1)
    return np.min(dist - model.circle_radius[:, None] - obstacles[None, :, 2], axis=0)


def clearance(model: RobotModel, q: np.ndarray, obstacles: np.ndarray) -> float:
    """Smallest gap between a robot circle and an obstacle (m); negative when they overlap,
    +inf without obstacles."""
    return float(np.min(gaps(model, q, obstacles))) if len(obstacles) else math.inf
"""Shared by test_controller.py and test_constraints.py: the solver backends and random feasible cases (every
h <= 0 at q, so v = 0 satisfies every row), built from core_helpers' independent geometry."""
from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from core_helpers import (
    PARAMS,
    circle_centres,
    circle_radii,
    collision_rows,
    random_q,
    support_line_rows,
    support_polygon_rows,
)

from mirrax_control.params import ControllerParams

try:
    from mirrax_control.solvers import BACKENDS
except ImportError:  # a single built-in solver
    BACKENDS = (None,)


def with_backend(params: ControllerParams, backend: str | None) -> ControllerParams:
    if backend is None:
        return params
    if backend == "daqp":
        pytest.importorskip("daqp")
    return params.replace(backend=backend)


def all_h(params: ControllerParams, q: np.ndarray, obstacles: np.ndarray) -> np.ndarray:
    """h of every VFI row (hand-built, unculled); all <= 0 makes v = 0 feasible."""
    h = [np.zeros(0)]
    if params.enable_collision and len(obstacles):
        h.append(collision_rows(params, q, obstacles)[2])
    if params.enable_balance:
        line = params.balance_model == "support_line"
        h.append((support_line_rows if line else support_polygon_rows)(params, q)[2])
    return np.concatenate(h)


def nearby_obstacles(rng: np.random.Generator, q: np.ndarray, n: int, gap: tuple[float, float]) -> np.ndarray:
    """n obstacles each a random gap outside a random robot circle."""
    centres, radii = circle_centres(q), circle_radii()
    out = []
    for i in rng.integers(len(centres), size=n):
        r_obs = rng.uniform(0.03, 0.15)
        angle = rng.uniform(-np.pi, np.pi)
        dist = radii[i] + r_obs + rng.uniform(*gap)
        out.append([*(centres[i] + dist * np.array([np.cos(angle), np.sin(angle)])), r_obs])
    return np.array(out).reshape(-1, 3)


def feasible_cases(seed: int, n: int, params: ControllerParams = PARAMS
                   ) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(q, goal, obstacles) with every h <= 0 at q (collision-free, balanced, in the limits)."""
    rng = np.random.default_rng(seed)
    found = 0
    while found < n:
        q = random_q(rng, margin=0.05)
        obstacles = nearby_obstacles(rng, q, 3, (0.002, 0.08))
        if np.any(all_h(params, q, obstacles) > 0):
            continue
        goal = q + rng.normal(scale=[1.0, 1.0, 1.0, 0.8, 0.8])
        found += 1
        yield q, goal, obstacles


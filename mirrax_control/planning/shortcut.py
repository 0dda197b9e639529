"""Shortcuts that make a valid path faster to drive: OMPL's simplifier shortens the path in its
own distance, which is not the robot's travel time (Planner.travel_time: a fold of the legs,
driven alone, costs as long as driving L phi; a diagonal sqrt(2) times a straight run). Here the
path is cut into states `spacing` apart, and for `tries` random pairs (i, j) of them the straight
motion q_i -> q_j replaces the states between when it takes less time and is valid (the
planner's own motion check, so the result is as valid as the search's). The pairs come from a
seeded generator: the same path gives the same result.
"""
from __future__ import annotations

import itertools
from collections.abc import Callable

import numpy as np

from mirrax_control.planning.validity import ValidityChecker


def shortcut(path: np.ndarray, check: ValidityChecker, cost: Callable[[np.ndarray], float],
             tries: int, rng: np.random.Generator, spacing: float,
             more: Callable[[], bool] = lambda: True) -> np.ndarray:
    """path (n, 5), valid, with cost(path) the time to drive it: a path with the same ends, valid
    and no slower; at most `tries`, each after more() says there is time left. A segment is cut
    into states only where its pieces are valid motions themselves (they are checked at other
    points than the whole)."""
    states = [path[0]]
    for a, b in itertools.pairwise(path):
        pieces = check.interpolate(a, b, spacing)
        cut = len(pieces) > 2 and all(check.motion_valid(p, r) for p, r in itertools.pairwise(pieces))
        states.extend(pieces[1:] if cut else [b])
    q = np.array(states)
    times = [cost(q[i:i + 2]) for i in range(len(q) - 1)]  # times[i]: q_i -> q_i+1
    for _ in range(tries):
        if len(q) < 3 or not more():
            break
        i, j = sorted(int(k) for k in rng.choice(len(q), 2, replace=False))
        if j - i < 2:
            continue
        direct = cost(q[[i, j]])
        if direct >= sum(times[i:j]) or not check.motion_valid(q[i], q[j]):
            continue
        q = np.vstack([q[:i + 1], q[j:]])
        times = [*times[:i], direct, *times[j:]]
    return q

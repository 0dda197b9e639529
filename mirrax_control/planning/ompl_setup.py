"""OMPL (PyPI `ompl` 2.x, nanobind bindings): the state space, the search, the simplifier.

The 2.x API: states come from the space (`space.allocState()`), a compound state is indexed
(s[0] the SE2 part, s[1][0], s[1][1] the legs), the validity checker is a plain callable, the RNG
seed is set once per process before the first sample. At interpreter exit the bindings print
"nanobind: leaked ..." lines (noise of the bindings); `prepare` keeps them off the terminal.
"""
from __future__ import annotations

import atexit
import math
import os
import threading
import time
from collections.abc import Callable

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from mirrax_control.model import RobotModel
from mirrax_control.planning.settings import PlanningSettings
from mirrax_control.planning.validity import ValidityChecker

_PLANNERS = {"rrtconnect": og.RRTConnect, "rrt": og.RRT, "prm": og.PRM}
_prepared = threading.Lock()
_seeded = False


def prepare(seed: int) -> None:
    """Once per process: OMPL's RNG seed and log level, and the exit-time leak report silenced."""
    global _seeded
    with _prepared:
        if _seeded:
            return
        ou.RNG.setSeed(int(seed))
        ou.setLogLevel(ou.LogLevel.LOG_ERROR)
        atexit.register(_silence_stderr)  # runs before the bindings' teardown prints
        _seeded = True


def _silence_stderr() -> None:
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 2)


def to_q(state: object) -> np.ndarray:
    se2, legs = state[0], state[1]  # type: ignore[index]
    return np.array((se2.getX(), se2.getY(), se2.getYaw(), legs[0], legs[1]))


def _set(state: object, q: np.ndarray) -> None:
    se2, legs = state[0], state[1]  # type: ignore[index]
    se2.setX(float(q[0]))
    se2.setY(float(q[1]))
    se2.setYaw(float(q[2]))
    legs[0], legs[1] = float(q[3]), float(q[4])


def _space(model: RobotModel, settings: PlanningSettings, start: np.ndarray, goal: np.ndarray
           ) -> ob.CompoundStateSpace:
    se2 = ob.SE2StateSpace()
    box = ob.RealVectorBounds(2)
    for i in range(2):
        box.setLow(i, float(min(start[i], goal[i]) - settings.bounds_margin))
        box.setHigh(i, float(max(start[i], goal[i]) + settings.bounds_margin))
    se2.setBounds(box)
    legs = ob.RealVectorStateSpace(2)
    limits = ob.RealVectorBounds(2)
    for i in range(2):
        limits.setLow(i, float(model.joint_lower[i]))
        limits.setHigh(i, float(model.joint_upper[i]))
    legs.setBounds(limits)
    space = ob.CompoundStateSpace()
    space.addSubspace(se2, 1.0)
    space.addSubspace(legs, settings.leg_weight)
    return space


class _Motions(ob.MotionValidator):
    """OMPL's motion check by validity.py's batched one."""

    def __init__(self, si: ob.SpaceInformation, check: ValidityChecker) -> None:
        super().__init__(si)
        self._check = check

    def checkMotion(self, a: object, b: object) -> bool:
        return self._check.motion_valid(to_q(a), to_q(b))


def solve(model: RobotModel, settings: PlanningSettings, check: ValidityChecker,
          start: np.ndarray, goal: np.ndarray, cost: Callable[[np.ndarray], float]) -> np.ndarray | None:
    """A simplified valid path start -> goal, (n, 5) including both; None within the time limit.
    After the first path, fresh searches run for improve_time, and the path of least `cost` is
    kept: RRTConnect's first answer, even shortened, often takes the long way round."""
    space = _space(model, settings, start, goal)
    setup = og.SimpleSetup(space)
    setup.setStateValidityChecker(lambda s: check.valid(to_q(s)))
    si = setup.getSpaceInformation()
    motions = _Motions(si, check)
    si.setMotionValidator(motions)
    a, b = space.allocState(), space.allocState()
    _set(a, start)
    _set(b, goal)
    setup.setStartAndGoalStates(a, b)
    setup.setPlanner(_PLANNERS[settings.algorithm](si))
    best, best_cost = None, math.inf
    budget, until = settings.time_limit, math.inf
    while budget > 0.0:
        status = setup.solve(budget)
        if setup.haveExactSolutionPath() and str(status) == "Exact solution":
            setup.simplifySolution(settings.simplify_time)
            path = setup.getSolutionPath()
            states = np.array([to_q(path.getState(i)) for i in range(path.getStateCount())])
            states[0], states[-1] = start, goal
            value = cost(states) if check.path_valid(states) else math.inf  # the simplifier's result
            if value < best_cost:
                best, best_cost = states, value
        if best is None:
            return None
        until = min(until, time.perf_counter() + settings.improve_time)
        budget = until - time.perf_counter()
        setup.clear()
    return best

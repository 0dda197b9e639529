"""OMPL (PyPI `ompl` 2.x, nanobind bindings): the state space, the search, the simplifier.

The 2.x API: states come from the space (`space.allocState()`), a compound state is indexed
(s[0] the SE2 part, s[1][0], s[1][1] the legs), the validity checker is a plain callable, the RNG
seed is set once per process before the first sample. At interpreter exit the bindings print
"nanobind: leaked ..." lines (noise of the bindings); `prepare` keeps them off the terminal.

The search's limits (time_limit, simplify_time, improve_time) are seconds of a Clock: the wall
clock (the node: a robot waits in real time), or, with `checks_per_second` > 0, the count of
validity checks (states and motions) over that rate, so that the same seed gives the same search
and the same path on a loaded machine as on an idle one (the benches).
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
from mirrax_control.planning.shortcut import shortcut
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


class Clock:
    """Seconds of planning: wall time, or (rate > 0) validity checks / rate."""

    def __init__(self, rate: float) -> None:
        self.rate, self.checks = rate, 0

    def now(self) -> float:
        return self.checks / self.rate if self.rate > 0.0 else time.perf_counter()

    def until(self, deadline: float) -> ob.PlannerTerminationCondition:
        return ob.PlannerTerminationCondition(lambda: self.now() >= deadline)


class _Motions(ob.MotionValidator):
    """OMPL's motion check by validity.py's batched one, counted on the clock."""

    def __init__(self, si: ob.SpaceInformation, check: ValidityChecker, clock: Clock) -> None:
        super().__init__(si)
        self._check, self._clock = check, clock

    def checkMotion(self, a: object, b: object) -> bool:
        self._clock.checks += 1
        return self._check.motion_valid(to_q(a), to_q(b))


def solve(model: RobotModel, settings: PlanningSettings, check: ValidityChecker,
          start: np.ndarray, goal: np.ndarray, cost: Callable[[np.ndarray], float],
          rng: np.random.Generator | None = None) -> np.ndarray | None:
    """A simplified valid path start -> goal, (n, 5) including both; None within the time limit.
    After the first path, fresh searches run for improve_time, and the path of least `cost` is
    kept: RRTConnect's first answer, even shortened, often takes the long way round. Then (rng
    given) settings.shortcuts tries at a faster path (shortcut.py), within simplify_time, each
    try counted as a check. The limits are seconds of a Clock(settings.checks_per_second)."""
    space = _space(model, settings, start, goal)
    setup = og.SimpleSetup(space)
    clock = Clock(settings.checks_per_second)

    def valid(state: object) -> bool:
        clock.checks += 1
        return check.valid(to_q(state))

    setup.setStateValidityChecker(valid)
    si = setup.getSpaceInformation()
    motions = _Motions(si, check, clock)
    si.setMotionValidator(motions)
    a, b = space.allocState(), space.allocState()
    _set(a, start)
    _set(b, goal)
    setup.setStartAndGoalStates(a, b)
    setup.setPlanner(_PLANNERS[settings.algorithm](si))
    best, best_cost = None, math.inf
    until, improving = clock.now() + settings.time_limit, False
    while clock.now() < until:
        status = setup.solve(clock.until(until))
        if setup.haveExactSolutionPath() and str(status) == "Exact solution":
            setup.simplifySolution(clock.until(clock.now() + settings.simplify_time))
            path = setup.getSolutionPath()
            states = np.array([to_q(path.getState(i)) for i in range(path.getStateCount())])
            states[0], states[-1] = start, goal
            value = cost(states) if check.path_valid(states) else math.inf  # the simplifier's result
            if value < best_cost:
                best, best_cost = states, value
        if best is None:
            return None
        if not improving:  # the first path: the searches go on for improve_time
            until, improving = clock.now() + settings.improve_time, True
        setup.clear()
    if rng is None or best is None:
        return best
    end = clock.now() + settings.simplify_time

    def more() -> bool:
        clock.checks += 1
        return clock.now() < end

    return shortcut(best, check, cost, settings.shortcuts, rng, settings.waypoint_spacing, more)

"""The planner in a process of its own (setpoint_node's worker): what it runs, ROS-free, so that
the spawned process imports only numpy, OMPL and the core. Started at a lower CPU priority than
the control loop that it must never slow down."""
from __future__ import annotations

import contextlib
import os

import numpy as np

from mirrax_control.model import RobotModel
from mirrax_control.params import ControllerParams
from mirrax_control.planning import repair
from mirrax_control.planning.planner import Plan, Planner
from mirrax_control.planning.settings import PlanningSettings
from mirrax_control.planning.validity import world_of

NICENESS = 10  # added to the worker's nice value

_planner: Planner | None = None  # this process's planner


def start(model: RobotModel, params: ControllerParams, settings: PlanningSettings,
          ports: np.ndarray | None = None) -> None:
    """The worker's initializer (ports: the static ones of obstacles_file, world/ports.py)."""
    global _planner
    with contextlib.suppress(OSError):
        os.nice(NICENESS)
    _planner = Planner(model, params, settings, ports)


def plan(start_q: np.ndarray, goal: np.ndarray, circles: np.ndarray, walls: np.ndarray) -> Plan:
    assert _planner is not None
    return repair.plan(_planner, start_q, goal, world_of(circles, walls))


def path_valid(path: np.ndarray, circles: np.ndarray, walls: np.ndarray) -> bool:
    """The rest of a path (the robot's q, then the waypoints) on these obstacles."""
    assert _planner is not None
    check = _planner.checker(world_of(circles, walls))
    path = np.vstack([check.measured(path[0]), path[1:]])
    check.anchors = [path[0], path[-1]]  # the robot may stand on a constraint, as at a plan's start
    return check.path_valid(path)


def ready() -> bool:
    return _planner is not None

"""A collision-free, balanced path in the robot's configuration space with OMPL.

State space SE2 x R^2: (x, y, yaw) of the base and (phi1, phi2) within the joint limits; the
leg subspace weighs `leg_weight` against SE2 in OMPL's distance (how it trades folding for
driving). The validity of states and of motions is validity.py's (OMPL's own discrete motion
validator is replaced by the batched check). After the search, OMPL's path simplifier
shortens the path, straight motions make it faster to drive (shortcut.py), and it is cut into
waypoints no more than `waypoint_spacing` of robot motion
apart: the set-points the VFI controller tracks.

A start or goal straight in a port's tube is reached through the port's passage
(port_passage.py): the search then runs to or from the passage's stand-off in the room, and the
passage's waypoints are `precise` (handed over within `port_handover`, navigator.py).
"""
from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from mirrax_control.controller import wrap_angle
from mirrax_control.kinematics import evaluate
from mirrax_control.model import RobotModel
from mirrax_control.params import ControllerParams
from mirrax_control.planning import ompl_setup
from mirrax_control.planning.port_passage import passage, port_of, way_out
from mirrax_control.planning.settings import PlanningSettings
from mirrax_control.planning.validity import ValidityChecker, World

TIME_STEP = 0.05  # m or rad of q: the steps of travel_time


class PlanStatus(str, Enum):
    PLANNED = "planned"
    NO_PLAN = "no_plan"              # none found within the time limit
    INVALID_START = "invalid_start"  # the start breaks a hard constraint
    INVALID_GOAL = "invalid_goal"    # no plan can reach it: refused


@dataclass(frozen=True)
class Plan:
    status: PlanStatus
    waypoints: np.ndarray   # (k, 5), the last exactly the goal; (0, 5) without a plan
    plan_time: float        # s of wall time (search + simplification)
    message: str = ""       # why not planned
    precise: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))  # (k,): of a port passage

    @property
    def ok(self) -> bool:
        return self.status is PlanStatus.PLANNED


class Planner:
    def __init__(self, model: RobotModel, params: ControllerParams, settings: PlanningSettings,
                 ports: np.ndarray | None = None) -> None:
        self.model, self.params, self.settings, self.ports = model, params, settings, ports
        ompl_setup.prepare(settings.seed)
        self._rng = np.random.default_rng(settings.seed)  # the shortcuts' pairs

    def checker(self, world: World) -> ValidityChecker:
        return ValidityChecker(self.model, self.params, self.settings, world, self.ports)

    def plan(self, start: np.ndarray, goal: np.ndarray, world: World) -> Plan:
        t0 = time.perf_counter()
        start, goal = np.array(start, dtype=float), np.array(goal, dtype=float)
        start[2], goal[2] = wrap_angle(float(start[2])), wrap_angle(float(goal[2]))  # SO(2)'s range
        check = self.checker(world)
        start = check.measured(start)
        for name, q, status in (("start", start, PlanStatus.INVALID_START),
                                ("goal", goal, PlanStatus.INVALID_GOAL)):
            why = check.reason(q) if np.all(np.isfinite(q)) else "not finite"
            if why:
                return Plan(status, np.zeros((0, 5)), time.perf_counter() - t0,
                            f"{name} {np.round(q, 3).tolist()}: {why}")
        check.anchors = [start, goal]
        if check.motion_valid(start, goal):  # nothing in the way: the goal is the only waypoint
            from_port = bool(check.at_port(start[None])[0])  # then every waypoint is precise
            return self._finish(check, np.array([start, goal]), t0, np.full(2, from_port))
        head, tail = self._passages(check, start, goal)
        if head is None or tail is None:
            return Plan(PlanStatus.NO_PLAN, np.zeros((0, 5)), time.perf_counter() - t0,
                        "no valid passage through the port")
        path = head[-1:] if check.motion_valid(head[-1], tail[0]) else ompl_setup.solve(
            self.model, self.settings, check, head[-1], tail[0], self.travel_time, self._rng)
        if path is None:
            return Plan(PlanStatus.NO_PLAN, np.zeros((0, 5)), time.perf_counter() - t0,
                        f"no plan found in {self.settings.time_limit:g} s")
        path = np.vstack([head[:-1], path[:-1] if len(path) > 1 else path, tail])
        precise = np.zeros(len(path), dtype=bool)
        precise[:len(head)] = len(head) > 1 or bool(check.at_port(start[None])[0])
        precise[len(path) - len(tail):] = len(tail) > 1
        return self._finish(check, path, t0, precise)

    def travel_time(self, path: np.ndarray) -> float:
        """Least time (s) to drive path (n, 5) within u_lim (Eq. 9): each straight step of
        TIME_STEP of q takes max_i |A_i(q) dq| / u_lim_i, A at its start."""
        total = 0.0
        for a, b in itertools.pairwise(path):
            d = b - a
            d[2] = wrap_angle(float(d[2]))
            n = max(1, math.ceil(float(np.max(np.abs(d))) / TIME_STEP))
            for s in np.arange(n) / n:
                total += float(np.max(np.abs(evaluate(self.model, a + s * d).a @ d) / n / self.params.u_lim))
        return total

    def _passages(self, check: ValidityChecker, start: np.ndarray, goal: np.ndarray
                  ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The path's fixed head (from the start) and tail (to the goal), (n, 5) each: a port's
        passage where the start or the goal is straight in a port (None: no valid passage), else
        the state alone. A start already on the goal's passage (a replan there) joins its
        deepest state that a valid motion reaches; a start part-way out (an egress replanned)
        the outermost one (port_passage.way_out)."""
        head, tail = start[None], goal[None]
        if port_of(check, start) is not None:
            out = passage(check, start)
            head = None if out is None else out[::-1]
        elif port_of(check, goal) is None and check.at_port(start[None])[0]:
            out = way_out(check, start)
            head = start[None] if out is None else out
        if port_of(check, goal) is not None:
            tail = passage(check, goal)
            if tail is not None and head is not None and len(head) == 1:
                for j in range(len(tail) - 2, 0, -1):
                    if check.motion_valid(start, tail[j]):
                        return head, tail[j:]
        return head, tail

    def _finish(self, check: ValidityChecker, path: np.ndarray, t0: float,
                precise: np.ndarray | None = None) -> Plan:
        """Waypoints from a valid path: cut to waypoint_spacing, the start dropped; a waypoint is
        precise where both ends of its segment are (a port passage's)."""
        spacing = self.settings.waypoint_spacing
        precise = np.zeros(len(path), dtype=bool) if precise is None else precise
        parts = [check.interpolate(path[i], path[i + 1], spacing)[1:] for i in range(len(path) - 1)]
        flags = [np.full(len(part), precise[i] and precise[i + 1]) for i, part in enumerate(parts)]
        for i, flag in enumerate(flags):
            flag[-1] = precise[i + 1]  # a passage state itself, reached from the search's path too
        waypoints = np.concatenate(parts)
        waypoints[-1] = path[-1]
        return Plan(PlanStatus.PLANNED, waypoints, time.perf_counter() - t0, precise=np.concatenate(flags))


"""From a goal to the set-point the VFI controller tracks now: plan, hand over, replan, fall back.

The plan's waypoints are set-points handed over as the paper hands over q_I: a waypoint is
passed once the robot is within handover_xy (m) of it and within handover_angle (rad) in yaw and
each leg (a port passage's `precise` waypoints within port_handover in both); the last one is
the goal itself, exact. The controller's constraints stay hard, so a
poor plan slows the robot, never makes it unsafe. The navigator only decides; who runs the
search (the simulator inline, the node on a worker thread) asks `request()` for the problem and
hands the answer to `accept()`.

States (what /diagnostics and the simulator report):
  idle        no goal
  planning    the first plan of a goal is being computed: hold still
              (no plan in time: searched again, counted as a replan, up to max_replans)
  tracking    following waypoint k of n
  replanning  a new plan from here is being computed (stalled, or the path became invalid);
              the robot keeps tracking the old waypoint meanwhile
  no_plan     none found in time: the goal itself is the set-point (the direct controller)
  refused     no plan can reach the goal (inside an obstacle, unbalanced, outside the limits):
              hold still, with the reason
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from mirrax_control.controller import wrap_angle
from mirrax_control.planning.planner import Plan, PlanStatus
from mirrax_control.planning.pursuit import SPACING, Pursuit
from mirrax_control.planning.settings import PlanningSettings

PROGRESS = 0.02  # m of robot motion towards the waypoint that counts as progress


class NavState(str, Enum):
    IDLE = "idle"
    PLANNING = "planning"
    TRACKING = "tracking"
    REPLANNING = "replanning"
    NO_PLAN = "no_plan"
    REFUSED = "refused"


@dataclass(frozen=True)
class PlanRequest:
    start: np.ndarray
    goal: np.ndarray
    goal_id: int     # the goal this request plans for (a newer goal makes its answer stale)


@dataclass
class NavLog:
    """What happened, for summaries and plots: every accepted plan with its time."""

    plans: list[tuple[float, Plan]] = field(default_factory=list)
    replans: int = 0

    @property
    def plan_time(self) -> float:
        return math.fsum(plan.plan_time for _, plan in self.plans)


class Navigator:
    def __init__(self, settings: PlanningSettings, pursuit: Pursuit | None = None) -> None:
        self.settings = settings
        self.pursuit = pursuit  # the set-point moved along the plan (pursuit.py); None: hand-over
        self._pursuing = False
        self._mark = 0  # the pursuit's place when progress was last seen
        self._hold = 0  # the pursued set-point goes no farther than this waypoint
        self.state = NavState.IDLE
        self.message = ""
        self.goal: np.ndarray | None = None
        self.waypoints = np.zeros((0, 5))
        self.precise = np.zeros(0, dtype=bool)  # (k,): hand over within port_handover
        self.index = 0
        self.log = NavLog()
        self._goal_id = 0
        self._wanted = False  # a plan should be computed from the next measured q
        self._best = math.inf
        self._since = 0.0

    def set_goal(self, goal: np.ndarray, now: float) -> None:
        """A new goal: plan for it (the robot holds still until the first plan)."""
        self.goal = np.asarray(goal, dtype=float).copy()
        self._goal_id += 1
        self.state, self.message = NavState.PLANNING, ""
        self.waypoints, self.index, self.precise = np.zeros((0, 5)), 0, np.zeros(0, dtype=bool)
        self._wanted = True
        self._since = now

    def replan(self, now: float, why: str) -> None:
        """Plan again from the robot's next measured q (stalled, or the path became invalid)."""
        if self.goal is None or self.state in (NavState.PLANNING, NavState.REPLANNING):
            return
        if self.log.replans >= self.settings.max_replans:
            self.state, self.message = NavState.NO_PLAN, f"{why}; replans exhausted: direct set-point"
            self.waypoints, self.index, self.precise = self.goal[None].copy(), 0, np.zeros(1, dtype=bool)
            return
        self.log.replans += 1
        self.state, self.message = NavState.REPLANNING, why
        self._wanted = True

    def request(self, q: np.ndarray) -> PlanRequest | None:
        """The planning problem to run now, once per plan wanted (None: nothing to plan)."""
        if not self._wanted or self.goal is None:
            return None
        self._wanted = False
        return PlanRequest(np.asarray(q, dtype=float).copy(), self.goal.copy(), self._goal_id)

    def accept(self, request: PlanRequest, plan: Plan, now: float) -> None:
        """The answer to `request`; ignored when the goal has changed since."""
        if request.goal_id != self._goal_id:
            return
        self.log.plans.append((now, plan))
        self._best, self._since, self._mark, self._hold = math.inf, now, 0, 0
        self._pursuing = plan.ok and self.pursuit is not None
        if plan.ok:
            self.state, self.message = NavState.TRACKING, ""
            self.waypoints, self.index = plan.waypoints, 0
            self.precise = plan.precise if len(plan.precise) else np.zeros(len(plan.waypoints), dtype=bool)
            if self.pursuit is not None:
                self.pursuit.reset(request.start, plan.waypoints)
        elif self.state is NavState.REPLANNING and len(self.waypoints) > 1:
            # nothing better from here: keep the old path (the next stall tries again, until
            # max_replans; then the direct set-point)
            self.state, self.message = NavState.TRACKING, f"replan failed ({plan.message}): old path kept"
        elif plan.status is PlanStatus.NO_PLAN and self.state is NavState.PLANNING \
                and self.log.replans < self.settings.max_replans:
            # the first search ran out of time: a fresh (random) search, counted as a replan
            self.log.replans += 1
            self.message, self._wanted = f"{plan.message}: trying again", True
        elif plan.status is PlanStatus.INVALID_GOAL:
            self.state, self.message = NavState.REFUSED, plan.message
            self.waypoints, self.index, self.precise = np.zeros((0, 5)), 0, np.zeros(0, dtype=bool)
        else:  # no plan in time, or a start that breaks a constraint: the direct set-point
            self.state, self.message = NavState.NO_PLAN, plan.message
            self.waypoints, self.index, self.precise = request.goal[None].copy(), 0, np.zeros(1, dtype=bool)

    def setpoint(self, q: np.ndarray, now: float) -> np.ndarray | None:
        """The set-point for the controller at measured q; None: hold still (no goal, the first
        plan not there yet, or the goal refused)."""
        if not len(self.waypoints):
            return None
        if self._pursuing and self.state in (NavState.TRACKING, NavState.REPLANNING):
            return self._pursue(q, now)
        while self.index + 1 < len(self.waypoints) and self._within(q, self.index):
            self.index += 1
            self._best, self._since = math.inf, now
        target = self.waypoints[self.index]
        last = self.index + 1 == len(self.waypoints)
        if self.state is NavState.TRACKING and not (last and self._within(q, self.index)):
            self._watch_progress(q, target, now)
        return target

    def _pursue(self, q: np.ndarray, now: float) -> np.ndarray:
        pursuit = self.pursuit
        assert pursuit is not None
        while self._hold < len(self.precise) - 1 and (not self.precise[self._hold] or self._within(q, self._hold)):
            self._hold += 1  # the next precise waypoint not yet reached: the set-point stops there
        target, self.index = pursuit.setpoint(q, self._hold)
        if pursuit.place >= self._mark + PROGRESS / SPACING:
            self._mark, self._since = pursuit.place, now
        if not pursuit.done:
            if now - self._since >= self.settings.stall_time and self.state is NavState.TRACKING:
                self.replan(now, f"stalled short of waypoint {self.index + 1}/{len(self.waypoints)}")
        elif self.state is NavState.TRACKING and not self._within(q, len(self.waypoints) - 1):
            self._watch_progress(q, target, now)
        return target

    def remaining(self, q: np.ndarray) -> np.ndarray:
        """The path still to go: q, then the waypoints from the current one (for validation)."""
        if self._pursuing and self.pursuit is not None:
            return np.vstack([q, self.pursuit.path[self.pursuit.target], self.waypoints[self.index:]])
        return np.vstack([q, self.waypoints[self.index:]])

    def _within(self, q: np.ndarray, index: int) -> bool:
        """q is within the handover tolerance of waypoint `index`."""
        d = q - self.waypoints[index]
        angle = max(abs(wrap_angle(float(d[2]))), abs(float(d[3])), abs(float(d[4])))
        s = self.settings
        if index < len(self.precise) and self.precise[index]:
            return math.hypot(d[0], d[1]) <= s.port_handover and angle <= s.port_handover
        return math.hypot(d[0], d[1]) <= s.handover_xy and angle <= s.handover_angle

    def _watch_progress(self, q: np.ndarray, target: np.ndarray, now: float) -> None:
        d = q - target
        size = (math.hypot(d[0], d[1]) + abs(wrap_angle(float(d[2]))) * 0.3
                + max(abs(float(d[3])), abs(float(d[4]))) * 0.3)  # m-like: 0.3 m lever per rad
        if size < self._best - PROGRESS:
            self._best, self._since = size, now
        elif now - self._since >= self.settings.stall_time:
            self.replan(now, f"stalled short of waypoint {self.index + 1}/{len(self.waypoints)}")

    @property
    def status(self) -> str:
        """One line: the state, the waypoint, the reason."""
        text = self.state.value
        if self.state in (NavState.TRACKING, NavState.REPLANNING) and len(self.waypoints):
            text += f" waypoint {self.index + 1} of {len(self.waypoints)}"
        return text + (f": {self.message}" if self.message else "")

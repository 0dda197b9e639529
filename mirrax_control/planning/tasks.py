"""Seeded navigation tasks that a planner must solve and a local controller mostly cannot: the
obstacles of sim/tasks.py (walls with an off-line gap, pockets open towards the robot, clutter,
and slots narrower than the 0.51 m U shape), with a goal that is balanced and clear, and each
task kept only if a plan exists that the robot can drive within the task's duration at its rate
limits (Planner.travel_time), so that every task is feasible.

    feasible_tasks(n, seed) -> list[Task]   n tasks, the kinds in turn

A slot is sim/tasks.py's narrow gap (its wall's place, radius and spacing, the gap's centre) with
the opening drawn from SLOT_WIDTH and the wall continued to SLOT_WALL on both sides: narrower than
the 0.51 m U shape and wider than the narrowest balanced fold (0.34 m at phi = 60, -90 deg, plus
the clearance), so that the robot folds to drive through instead of driving round the end. (The
contact set's narrower gaps admit only straddling the wall with the base link in the gap, a
passage too narrow for sampling to find in seconds.) A goal keeps the pose of sim/tasks.py and
gets legs drawn until it is valid with the planning margins.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mirrax_control.model import RobotModel
from mirrax_control.params import ControllerParams
from mirrax_control.planning.planner import Plan, Planner
from mirrax_control.planning.settings import PlanningSettings
from mirrax_control.planning.validity import CircleWorld
from mirrax_control.sim import tasks as contact
from mirrax_control.sim.scenario import Scenario, Setpoint

KINDS = ("wall", "pocket", "clutter", "slot")
_SOURCE = {"wall": "wall", "pocket": "pocket", "clutter": "clutter", "slot": "gap"}
SLOT_WALL = 4.0          # m, |y| to which a slot's wall is continued
SLOT_WIDTH = (0.42, 0.5)  # m, surface to surface
GOAL_DRAWS = 100         # leg draws for a valid goal
FILTER_TIME = 5.0        # s: a task is kept when a plan is found within this


@dataclass(frozen=True)
class Task:
    kind: str
    seed: int
    scenario: Scenario
    plan: Plan           # the plan that proved it feasible


def task(kind: str, seed: int, model: RobotModel, params: ControllerParams, planner: Planner,
         duration: float = contact.DURATION) -> Task | None:
    """Task `kind` number `seed`, or None when it has no valid goal, no plan, or only a plan
    that takes longer than `duration` at the rate limits."""
    base = contact.generate(_SOURCE[kind], seed, duration, model, params)
    rng = np.random.default_rng([KINDS.index(kind), seed, 7])
    obstacles = _slot(base.obstacles, rng.uniform(*SLOT_WIDTH)) if kind == "slot" else base.obstacles
    world = CircleWorld(obstacles)
    check = planner.checker(world)
    pose = base.setpoints[-1].q[:3]
    for _ in range(GOAL_DRAWS):
        goal = np.array([*pose, *rng.uniform(model.joint_lower, model.joint_upper)])
        if check.valid(goal):
            break
    else:
        return None
    plan = planner.plan(base.start, goal, world)
    if not plan.ok or planner.travel_time(np.vstack([base.start, plan.waypoints])) > duration:
        return None
    scenario = Scenario(start=base.start, setpoints=(Setpoint(q=goal),), obstacles=obstacles,
                        duration=duration, name=f"{kind}-{seed}")
    return Task(kind, seed, scenario, plan)


def feasible_tasks(n: int, seed: int, model: RobotModel, params: ControllerParams,
                   settings: PlanningSettings, duration: float = contact.DURATION) -> list[Task]:
    """n feasible tasks, the kinds in turn, each kind's seeds from `seed` on (bounded draws)."""
    planner = Planner(model, params, settings.replace(time_limit=FILTER_TIME))
    per_kind = {kind: [] for kind in KINDS}
    want = {kind: n // len(KINDS) + (i < n % len(KINDS)) for i, kind in enumerate(KINDS)}
    for kind in KINDS:
        s = seed
        while len(per_kind[kind]) < want[kind] and s < seed + 20 * want[kind] + 20:
            found = task(kind, s, model, params, planner, duration)
            if found is not None:
                per_kind[kind].append(found)
            s += 1
    return [t for i in range(max(want.values())) for kind in KINDS
            if i < len(per_kind[kind]) for t in [per_kind[kind][i]]]


def _slot(wall: np.ndarray, width: float) -> np.ndarray:
    """sim/tasks.py's gap wall rebuilt with an opening `width` wide (surface to surface) about
    the same centre, continued to |y| = SLOT_WALL."""
    x, r = float(wall[0, 0]), float(wall[0, 2])
    ys = np.sort(wall[:, 1])
    gaps = np.diff(ys)
    k = int(np.argmax(gaps))
    centre = 0.5 * (ys[k] + ys[k + 1])
    step = float(np.min(gaps)) if len(gaps) > 1 else r
    edge = centre + 0.5 * width + r
    upper = np.arange(edge, SLOT_WALL + step, step)
    lower = np.arange(2 * centre - edge, -SLOT_WALL - step, -step)
    ys = np.concatenate([lower, upper])
    return np.stack([np.full(len(ys), x), ys, np.full(len(ys), r)], axis=-1)

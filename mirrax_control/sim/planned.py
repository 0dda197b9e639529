"""The scenario's set-points reached through plans: each becomes a goal of a Navigator, whose
waypoints are what the controller tracks. Planning runs inline (robot time stands still while it
searches; the wall time is reported as plan_time)."""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from mirrax_control import config as cfg
from mirrax_control.model import RobotModel
from mirrax_control.params import ControllerParams
from mirrax_control.planning import repair
from mirrax_control.planning.navigator import Navigator, NavLog
from mirrax_control.planning.planner import Planner
from mirrax_control.planning.pursuit import Pursuit
from mirrax_control.planning.settings import PlanningSettings
from mirrax_control.planning.validity import World, world_of
from mirrax_control.sim.scenario import Scenario
from mirrax_control.sim.simulator import (
    Progress,
    Schedule,
    SimOptions,
    SimResult,
    simulate,
)


class PlannedSchedule:
    """simulator.GoalSource: the scenario's set-point sequence, each one planned for."""

    def __init__(self, scenario: Scenario, planner: Planner, world: World) -> None:
        self._schedule = Schedule(scenario)
        self._planner, self._world = planner, world
        self.navigator = Navigator(planner.settings, Pursuit(planner.model, planner.params, planner.settings))
        self._hold = scenario.start.copy()

    @property
    def index(self) -> int:
        return self._schedule.index

    @property
    def log(self) -> NavLog:
        return self.navigator.log

    def goal(self, t: float, q: np.ndarray) -> np.ndarray:
        before = self._schedule.index
        target = self._schedule.goal(t, q)
        nav = self.navigator
        if self._schedule.index != before:
            nav.set_goal(target, t)
        request = nav.request(q)
        if request is not None:
            nav.accept(request, repair.plan(self._planner, request.start, request.goal, self._world), t)
        setpoint = nav.setpoint(q, t)
        if setpoint is None:  # refused, or no goal yet: hold where the robot is
            return self._hold if self._schedule.index < 0 else q.copy()
        return setpoint


def load_planning(scenario: Scenario, overrides: dict[str, Any] | None = None) -> PlanningSettings:
    """planning.* of the packaged config (and of the scenario's robot file), then the scenario's
    `planner:` mapping, then `overrides`; ConfigError names a bad key."""
    params = cfg.read_parameters()
    if scenario.robot is not None:
        params.update(cfg.read_parameters(scenario.robot))
    values = {**cfg.section(params, "planning"), **(scenario.planner or {}), **(overrides or {})}
    return PlanningSettings.from_mapping(values)


def simulate_planned(scenario: Scenario, model: RobotModel, params: ControllerParams,
                     settings: PlanningSettings, options: SimOptions | None = None,
                     progress: Callable[[Progress], None] | None = None) -> SimResult:
    """simulate() with every set-point reached through a plan on the scenario's obstacles."""
    world = world_of(scenario.obstacles, scenario.all_walls)
    schedule = PlannedSchedule(scenario, Planner(model, params, settings, scenario.ports), world)
    return simulate(scenario, model, params, options or SimOptions(), progress, schedule)

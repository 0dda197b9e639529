"""setpoint_node's margins from uncertainty (mirrax_control/uncertainty.py): the pose's covariance,
the measured age of the pose and the rates of the recent commands, turned into the controller's
collision_margin and balance_margin on top of the configured ones, and the step that uses them.

Ages and rates are the largest of the last WINDOW seconds; the margins are rounded up to QUANTUM,
and the controller is rebuilt (about 2 ms) only when a rounded margin changes. A step whose own
command is faster than the margins assumed is solved again with the larger margins (once).
"""
from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np

from mirrax_control.controller import Controller, StepResult
from mirrax_control.kinematics import evaluate
from mirrax_control.model import RobotModel
from mirrax_control.params import ControllerParams
from mirrax_control.uncertainty import (
    STILL,
    CollisionTerms,
    Pairs,
    Rates,
    UncertaintyParams,
    balance_margin,
    collision_terms,
    delay_ok,
)
from mirrax_control.world.model import Walls

QUANTUM = 0.0005  # m
WINDOW = 1.0      # s


def quantized(value: float) -> float:
    return QUANTUM * math.ceil(value / QUANTUM - 1e-9)


class Recent:
    """The largest of the values of the last WINDOW seconds (by a monotonic clock)."""

    def __init__(self, empty: Any) -> None:
        self._items: deque[tuple[float, Any]] = deque()
        self._empty = empty

    def add(self, now: float, value: Any) -> None:
        self._items.append((now, value))
        while self._items and self._items[0][0] < now - WINDOW:
            self._items.popleft()

    def largest(self, combine: Any = max) -> Any:
        out = self._empty
        for _, value in self._items:
            out = combine(out, value)
        return out


class Margins:
    def __init__(self, model: RobotModel, unc: UncertaintyParams,
                 build: Callable[[ControllerParams], Controller] | None = None) -> None:
        self.model, self.unc = model, unc
        self.build = build or (lambda params: Controller(model, params))  # the node's controller
        self.covariance: np.ndarray | None = None  # the last pose's [x, y, yaw] (None: not given)
        self.predicted = False
        self._ages = Recent(0.0)
        self._rates = Recent(STILL)
        self.collision = self.balance = 0.0       # in use, on top of the configured margins
        self.delay_ok = True
        self.resolves = 0                          # steps solved again with larger margins
        self.terms: CollisionTerms | None = None   # of the margins in use (for /diagnostics)

    def take_pose(self, now: float, covariance: np.ndarray | None, age: float,
                  predicted: bool = False) -> None:
        """The pose's covariance and age; `predicted`: the controller's q is the pose moved on to
        the cycle's time by the commands since its stamp (latency compensation)."""
        self.covariance, self.predicted = covariance, predicted
        self._ages.add(now, age)

    def apply(self, base: ControllerParams) -> ControllerParams:
        """`base` with the margins in use added."""
        return base.replace(collision_margin=base.collision_margin + self.collision,
                            balance_margin=base.balance_margin + self.balance)

    def _required(self, q: np.ndarray, base: ControllerParams, rates: Rates,
                  world: tuple[Any, ...]) -> tuple[tuple[float, float], CollisionTerms]:
        age = self._ages.largest()
        self.delay_ok = delay_ok(base.eta_collision, age + base.dt)
        state = evaluate(self.model, q)
        obstacles, walls = (tuple(world) + (None, None))[:2]
        walls = walls.walls if isinstance(walls, Walls) else walls  # setpoint_node's: the index
        terms = collision_terms(self.model, base, self.unc, state, self.covariance, age, rates,
                                Pairs.of(self.model, base, state, obstacles, walls), self.predicted)
        return (quantized(terms.margin), quantized(balance_margin(self.model, base, self.unc, rates))), terms

    def step(self, controller: Controller, base: ControllerParams, now: float, q: np.ndarray,
             q_goal: np.ndarray, *world: Any) -> tuple[Controller, StepResult]:
        """Controller.step(q, q_goal, *world) with the margins for this estimate; the controller
        to keep (rebuilt when the margins changed)."""
        if not self.unc.enable:
            return controller, controller.step(q, q_goal, *world)
        recent = self._rates.largest(Rates.max)
        for _ in range(2):
            margins, self.terms = self._required(q, base, recent, world)
            if margins != (self.collision, self.balance):
                self.collision, self.balance = margins
                controller = self.build(self.apply(base))
            result = controller.step(q, q_goal, *world)
            if not result.status.ok:
                break
            own = Rates.of(result.q_dot, result.state)
            rates = recent.max(own)
            needed, _ = self._required(q, base, rates, world)
            if needed[0] <= self.collision and needed[1] <= self.balance:
                break
            recent = rates
            self.resolves += 1
        self._rates.add(now, Rates.of(result.q_dot, result.state) if result.status.ok else STILL)
        return controller, result

    def breakdown(self) -> dict[str, float]:
        """The largest of each collision term over the pairs that count (0: none)."""
        terms = self.terms
        if terms is None:
            return {}
        near = terms.near
        circle = near.any(axis=1)
        return {"margin_noise_m": float(np.max(terms.noise[circle], initial=0.0)),
                "margin_curvature_m": float(np.max(terms.curvature[circle], initial=0.0)),
                "margin_slip_m": float(np.max(terms.slip[near], initial=0.0)),
                "margin_near_pairs": int(np.count_nonzero(near))}

    def values(self) -> dict[str, Any]:
        """For /diagnostics."""
        cov = self.unc.pose_covariance(self.covariance)
        return {**self.breakdown(), "margin_collision_m": self.collision, "margin_balance_m": self.balance,
                "pose_sigma_xy_m": math.sqrt(max(float(np.linalg.eigvalsh(cov[:2, :2])[-1]), 0.0)),
                "pose_sigma_theta_rad": math.sqrt(max(float(cov[2, 2]), 0.0)),
                "pose_covariance": "configured" if self.covariance is None else "message",
                "pose_age_max_s": self._ages.largest(), "margin_delay_ok": self.delay_ok,
                "margin_resolves": self.resolves}

"""A plan's straight segments checked state by state, and a stretch that breaks the balance
level routed round it by a detour of the legs, so that the controller can drive every segment.

The motion check (validity.py) certifies balance between two checked states by a Lipschitz bound.
The planning value jumps where a candidate wheel enters or leaves the support line's band (its
row appears or goes); validity.py widens the band by the gap change possible over a stretch
(75225e2), but not where a port's rows give way to the open ones or the support wheel changes
inside it, so a segment can still pass with states in between where a candidate inside the band
has h > 0 (before 75225e2 this was the common case). Driving such a segment, the controller holds that h at 0
(its row does not let it grow) with the set-point straight ahead along the row's gradient: the
robot stops (v = 0 with the candidate's row active: README Planner, pocket-0). The segment's
states every SPACING of B (at most `resolution`) are checked, and FINE more between two of them
whose candidate wheels differ (the band changed between them); each broken stretch is replaced
by back-off -> detour -> resume, `precise` waypoints (the set-point stops at each until it is
reached, navigator.py), the detour the stretch shifted by a leg offset (_detour). A stretch may
span waypoints: the planner cuts its path into waypoints between its checked states.
"""
from __future__ import annotations

import dataclasses
import itertools
import math
import time

import numpy as np

from mirrax_control.constraints import Rows
from mirrax_control.constraints.balance_line import SupportLine
from mirrax_control.controller import wrap_angle
from mirrax_control.kinematics import evaluate
from mirrax_control.planning.planner import Plan, Planner
from mirrax_control.planning.pursuit import SPACING
from mirrax_control.planning.validity import (
    CANDIDATE_BAND,
    CircleWorld,
    ValidityChecker,
    World,
)

BACK_OFF = 3 * SPACING  # m of B before and after a broken stretch (waypoints between dropped)
FINE = 16  # states checked between two that jump
RADII = (0.03, 0.06, 0.1, 0.15, 0.25, 0.35)  # rad of leg offset tried for the detour, smallest first
MARGIN = 0.005  # m: a detour's candidate wheels keep h <= -MARGIN ...
RAMP = 0.05     # m of B: ... from this far from its ends on
COARSE = 8      # a detour's states are checked on every COARSE-th first
DIRECTIONS = 36  # of the leg offset in the (phi1, phi2) plane
_NO_OBSTACLES = np.zeros((0, 3))


def plan(planner: Planner, start: np.ndarray, goal: np.ndarray, world: World) -> Plan:
    """planner.plan, its broken stretches detoured (plan_time includes the repair)."""
    t0 = time.perf_counter()
    found = planner.plan(start, goal, world)
    repaired = Repair(planner.checker(world)).plan(start, found)
    return dataclasses.replace(repaired, plan_time=time.perf_counter() - t0)


def _state(q: np.ndarray) -> np.ndarray:
    q = q.copy()
    q[2] = wrap_angle(float(q[2]))
    return q


def _candidate_h(rows: Rows) -> float:
    """The largest h of the candidate wheels' rows (those not of the support wheel, the first)."""
    return max((h for h, label in zip(rows.h.tolist(), rows.labels) if label != rows.labels[0]), default=-math.inf)


class Repair:
    """check: the planner's checker on the world (motions, clearance); its balance level is
    checked state by state on a checker without obstacles. Worlds with ports are left alone
    (their passages have precise waypoints of their own, planner.py), and so is the hull (no
    candidate band)."""

    def __init__(self, check: ValidityChecker) -> None:
        self.check = check
        self.balance = ValidityChecker(check.model, check.params, check.settings, CircleWorld(_NO_OBSTACLES))
        self._rows = SupportLine(check.model, check.params, band_extra=CANDIDATE_BAND)  # the planner's band

    def plan(self, start: np.ndarray, plan: Plan) -> Plan:
        """plan (from start) with every broken stretch detoured; a stretch without a detour
        stays as planned (the navigator's stall watch then replans from where the robot is)."""
        if not plan.ok or len(self.check.ports) or self.check.params.balance_model != "support_line":
            return plan
        start = self.check.measured(start)
        self.check.anchors = self.balance.anchors = [start, plan.waypoints[-1]]
        points = np.vstack([start, plan.waypoints])
        lengths = [self.check.bound(a, b) for a, b in itertools.pairwise(points)]
        at = np.concatenate([[0.0], np.cumsum(lengths)])  # B along the path of each point
        bad = np.concatenate([at[k] + lengths[k] * self.broken(a, b)
                              for k, (a, b) in enumerate(itertools.pairwise(points))])
        if not len(bad):
            return plan
        precise = plan.precise if len(plan.precise) else np.zeros(len(plan.waypoints), dtype=bool)
        out, flags, done = [], [], 0.0  # done: B up to which the path is rebuilt
        for run in np.split(np.unique(bad), np.flatnonzero(np.diff(np.unique(bad)) > 2 * BACK_OFF) + 1):
            lo, hi = max(0.0, run[0] - BACK_OFF), min(at[-1], run[-1] + BACK_OFF)
            a, b = self._point(points, at, lo), self._point(points, at, hi)
            detour = self._detour(a, b)
            if detour is None:
                continue  # this stretch stays as planned
            keep = (at[1:] > done) & (at[1:] < lo)
            out += [*plan.waypoints[keep], *([a] if lo > 0.0 else []), *detour, b]
            flags += [*precise[keep], *([True] if lo > 0.0 else []), *[True] * len(detour), True]
            done = hi
        keep = at[1:] > done
        out += list(plan.waypoints[keep])
        flags += list(precise[keep])
        if done >= at[-1]:
            out[-1] = plan.waypoints[-1]  # the goal, exact
        return dataclasses.replace(plan, waypoints=np.array(out), precise=np.array(flags, dtype=bool))

    def _point(self, points: np.ndarray, at: np.ndarray, where: float) -> np.ndarray:
        """The state `where` m of B along the path through points (at: B of each point)."""
        k = min(int(np.searchsorted(at, where, side="right")) - 1, len(points) - 2)
        s = (where - at[k]) / max(at[k + 1] - at[k], 1e-12)
        return _state(points[k] + min(1.0, max(0.0, s)) * self.check.delta(points[k], points[k + 1]))

    def broken(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """The fractions s in [0, 1] of a -> b at which a checked state breaks the balance level
        (the state a + s (b - a), yaw the short way)."""
        d = self.check.delta(a, b)
        return np.array([t for t in self._fractions(a, b) if not self.balance.valid(a + t * d)])

    def whole(self, a: np.ndarray, b: np.ndarray, margin: float = 0.0,
              ramps: tuple[bool, bool] = (True, True)) -> bool:
        """Every checked state of a -> b valid (clearance included) and, with `margin`, every
        candidate wheel's h <= -margin, ramped from 0 over RAMP of B at the ends in `ramps`."""
        d, bound = self.check.delta(a, b), self.check.bound(a, b)
        s = self._fractions(a, b)
        for t in np.concatenate([s[::COARSE], s]):  # most detours fail on the coarse subset
            q = a + t * d
            need = margin * min(1.0, t * bound / RAMP if ramps[0] else 1.0,
                                (1.0 - t) * bound / RAMP if ramps[1] else 1.0)
            if not self.check.valid(q) or (need > 0.0 and _candidate_h(self._candidates(q)) > -need):
                return False
        return True

    def _candidates(self, q: np.ndarray) -> Rows:
        return self._rows.rows(evaluate(self.check.model, q), _NO_OBSTACLES)

    def _fractions(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """s of the states checked on a -> b: every SPACING of B (at most `resolution`), and FINE
        more between two whose candidate wheels differ."""
        n = max(1, math.ceil(self.check.bound(a, b) / min(SPACING, self.check.settings.resolution)))
        s = np.linspace(0.0, 1.0, n + 1)
        d = self.check.delta(a, b)
        labels = [self._candidates(a + t * d).labels for t in s]
        fine = [np.linspace(s[i], s[i + 1], FINE + 2)[1:-1] for i in range(n) if labels[i] != labels[i + 1]]
        return np.sort(np.concatenate([s, *fine]))

    def _detour(self, a: np.ndarray, b: np.ndarray) -> list[np.ndarray] | None:
        """The stretch a -> b shifted by a leg offset (smallest first): a -> a + o -> b + o -> b,
        every state of the three motions valid, clearance included, with every candidate wheel
        at h <= -MARGIN except within RAMP of a and b (the robot tracks the detour a little off
        it, and the controller slows a candidate's h exponentially as it nears 0), else half of
        it, else none; None: none of RADII x DIRECTIONS. States, not the motion check: from a robot held on a candidate's row
        (h = 0, a replan's start) the Lipschitz bound certifies no motion at all. The states are
        at most `resolution` apart, so the half-margin argument of validity.py holds for the
        clearance."""
        if not (self.check.valid(a) and self.check.valid(b)):
            return None
        for margin, r, k in itertools.product((MARGIN, MARGIN / 2, 0.0), RADII, range(DIRECTIONS)):
            angle = 2.0 * math.pi * k / DIRECTIONS
            offset = np.array([0.0, 0.0, 0.0, r * math.cos(angle), r * math.sin(angle)])
            m1, m2 = _state(a + offset), _state(b + offset)
            if (self.check.valid(m1) and self.check.valid(m2) and self.whole(a, m1, margin, (True, False))
                    and self.whole(m1, m2, margin, (False, False)) and self.whole(m2, b, margin, (False, True))):
                return [m1, m2]
        return None

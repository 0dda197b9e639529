"""A plan's straight segments checked state by state, and a stretch that breaks the balance
level routed round it by a detour of the legs, so that the controller can drive every segment.

The motion check (validity.py) certifies balance between two checked states by a Lipschitz bound,
but the planning value jumps where a candidate wheel enters or leaves the support line's band
(its row appears or goes), so a segment can pass the check with states in between where a
candidate inside the band has h > 0. Driving such a segment, the controller holds that h at 0
(its row does not let it grow) with the set-point straight ahead along the row's gradient: the
robot stops (v = 0 with the candidate's row active: README Planner, pocket-0). The segment's
states every SPACING of B (at most `resolution`) are checked, and FINE more between two of them
whose candidate wheels differ (the band changed between them); each broken stretch is replaced
by back-off -> detour -> resume, `precise` waypoints (the set-point stops at each until it is
reached, navigator.py), the detour a leg offset from the stretch's middle (_detour).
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

BACK_OFF = 3 * SPACING  # m of B before and after a broken stretch: its valid ends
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
        """plan (from start) with every broken stretch detoured; unchanged when none is, or
        when a stretch has no detour (the navigator's stall watch then replans)."""
        if not plan.ok or len(self.check.ports) or self.check.params.balance_model != "support_line":
            return plan
        start = self.check.measured(start)
        self.check.anchors = self.balance.anchors = [start, plan.waypoints[-1]]
        points = np.vstack([start, plan.waypoints])
        precise = plan.precise if len(plan.precise) else np.zeros(len(plan.waypoints), dtype=bool)
        out, flags = [], []
        for (a, b), flag in zip(itertools.pairwise(points), precise.tolist()):
            inserted, resume_at_b = self._segment(a, b)
            out += [*inserted, b]
            flags += [True] * len(inserted) + [flag or resume_at_b]
        if len(out) == len(plan.waypoints):
            return plan
        return dataclasses.replace(plan, waypoints=np.array(out), precise=np.array(flags))

    def broken(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """The fractions s in [0, 1] of a -> b at which a checked state breaks the balance level
        (the state a + s (b - a), yaw the short way)."""
        d = self.check.delta(a, b)
        return np.array([t for t in self._fractions(a, b) if not self.balance.valid(a + t * d)])

    def whole(self, a: np.ndarray, b: np.ndarray, margin: float = 0.0) -> bool:
        """Every checked state of a -> b valid (clearance included) and, with `margin`, every
        candidate wheel's h <= -margin, ramped from 0 at both ends over RAMP of B."""
        d, bound = self.check.delta(a, b), self.check.bound(a, b)
        s = self._fractions(a, b)
        for t in np.concatenate([s[::COARSE], s]):  # most detours fail on the coarse subset
            q = a + t * d
            need = margin * min(1.0, t * bound / RAMP, (1.0 - t) * bound / RAMP)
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

    def _segment(self, a: np.ndarray, b: np.ndarray) -> tuple[list[np.ndarray], bool]:
        """The waypoints to insert between a and b, (back-off,) detour, (resume,) per broken
        stretch (none when the segment is whole or a stretch has no detour), and whether b
        itself is the last one's resume."""
        if not (b[3] - a[3] or b[4] - a[4]):
            return [], False  # legs fixed, no port: the balance value is a's all along
        bad = self.broken(a, b)
        if not len(bad):
            return [], False
        d, back = self.check.delta(a, b), BACK_OFF / max(self.check.bound(a, b), 1e-12)
        inserted: list[np.ndarray] = []
        hi = 0.0
        for run in np.split(bad, np.flatnonzero(np.diff(bad) > 2 * back) + 1):
            lo, hi = max(0.0, float(run[0]) - back), min(1.0, float(run[-1]) + back)
            start, end = _state(a + lo * d), _state(a + hi * d)
            detour = self._detour(start, end)
            if detour is None:
                return [], False
            inserted += [start] * (lo > 0.0) + [detour] + [end] * (hi < 1.0)
        return inserted, hi == 1.0

    def _detour(self, a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
        """A state m off the middle of a -> b by a leg offset, smallest first, such that the states
        of a -> m and m -> b are all valid, clearance included, with every candidate wheel at
        h <= -MARGIN away from a and b (the robot tracks the detour a little off it, and the
        controller slows a candidate's h exponentially as it nears 0; None: none of RADII x
        DIRECTIONS). States, not the motion check: from a robot held on a candidate's row (h = 0,
        a replan's start) the Lipschitz bound certifies no motion at all. The states are at most
        `resolution` apart, so the half-margin argument of validity.py holds for the clearance."""
        if not (self.check.valid(a) and self.check.valid(b)):
            return None
        middle = a + 0.5 * self.check.delta(a, b)
        for r, k in itertools.product(RADII, range(DIRECTIONS)):
            angle = 2.0 * math.pi * k / DIRECTIONS
            m = _state(middle + np.array([0.0, 0.0, 0.0, r * math.cos(angle), r * math.sin(angle)]))
            if self.check.valid(m) and self.whole(a, m, MARGIN) and self.whole(m, b, MARGIN):
                return m
        return None

"""Which configurations q = [x, y, theta, phi1, phi2] a plan may use, checked many at a time.

A state is valid when
  - its legs are within the joint limits,
  - every robot circle clears every obstacle by `clearance` (Eq. 14-15 with that margin),
  - the controller's balance rows (constraints/balance_*.py) keep h_b (Eq. 19 or the hull)
    <= -balance_margin, and the wheels about to become the support wheel h <= 0.
Near the start and the goal (the anchors) that have less than a margin's slack themselves, the
margin grows linearly from their slack to its full value over `margin_ramp` metres of robot
motion, so that a robot that stopped on a constraint (a stall, a tight start) can still be
planned from, and the planned interior keeps its distance. Positions, CoM and wheels of N states
come from one product with the kinematic map (geometry.py); the obstacles are a World.

Motion a -> b (OMPL's interpolation: x, y, legs linear, yaw the short way): no robot point moves
more than B = |dxy| + rho |dtheta| + L max|dphi| (rho: the farthest circle from the base centre,
L: the longest leg reach), so checking every `resolution` metres of B leaves any robot point
within resolution / 2 of a checked position. h_b is Lipschitz in phi (constant lip), so between
two checked states it exceeds their mean by at most lip |dphi| / 2: the balance check bisects a
motion until that bound certifies the planning level (h_b <= -balance_margin, candidates <= 0)
everywhere on it (_balanced).
With resolution <= clearance, the segment clears every obstacle by at least half the clearance.

Ports (planning/port_zones.py): the balance rows are the controller's relaxed ones, h - R(q)
(constraints/port_support.py), and R also changes with the base pose, so the bisection's bound
adds R's Lipschitz term along the motion (zero where no wheel can reach a port's support). Where
the robot comes within `clearance` of a port's tube, whose play is below it, the clearance margin
is `port_clearance` instead, and a motion that can get there is checked every `port_clearance`
(the same half-margin argument).
"""
from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from mirrax_control.constraints import balance_value
from mirrax_control.constraints.balance_line import SupportLine, support_line
from mirrax_control.constraints.balance_polygon import SupportPolygon
from mirrax_control.controller import wrap_angle
from mirrax_control.geometry import features, features_many, kinematic_map
from mirrax_control.kinematics import KinematicState
from mirrax_control.model import RobotModel
from mirrax_control.params import ControllerParams
from mirrax_control.planning.port_zones import PortZones
from mirrax_control.planning.settings import PlanningSettings

_NO_OBSTACLES = np.zeros((0, 3))
_NO_BAND = np.zeros(0)  # the hull has no candidate band
MAX_DEPTH = 12  # bisections of a motion's balance check
COARSE = 8      # a motion's clearance is checked on every COARSE-th state first
JOINT_SLACK = 0.01  # rad: a measured leg this far past a joint limit is planned from the limit
CANDIDATE_BAND = 0.002  # m: the support line's candidate band widened by this outside ports (balance())


class World(Protocol):
    """What the planner asks of a world model: world.model.World (circles, walls, maps, scans)
    implements it, CircleWorld is a faster one for circles alone."""

    def gaps(self, points: np.ndarray, radii: np.ndarray, cutoff: float = math.inf) -> np.ndarray:
        """Smallest gap (m) of each robot circle (points (M, 2), radii (M,)) to any obstacle,
        (M,): exact where it is below `cutoff`, any value >= cutoff elsewhere; negative inside
        an obstacle, +inf when there is nothing."""


class CircleWorld:
    """Obstacle circles (n, 3) of world [x, y, r]."""

    def __init__(self, obstacles: np.ndarray) -> None:
        self.obstacles = np.asarray(obstacles, dtype=float).reshape(-1, 3)
        self._r_max = float(self.obstacles[:, 2].max()) if len(self.obstacles) else 0.0

    def gaps(self, points: np.ndarray, radii: np.ndarray, cutoff: float = math.inf) -> np.ndarray:
        obstacles = self.obstacles
        if math.isfinite(cutoff) and len(obstacles):  # only obstacles near the points' box matter
            reach = cutoff + float(radii.max()) + self._r_max
            lo, hi = points.min(axis=0) - reach, points.max(axis=0) + reach
            inside = np.all((obstacles[:, :2] >= lo) & (obstacles[:, :2] <= hi), axis=1)
            obstacles = obstacles[inside]
        if not len(obstacles):
            return np.full(len(points), math.inf)
        ox, oy, r = obstacles.T
        dist = np.hypot(points[:, 0, None] - ox, points[:, 1, None] - oy)
        return np.min(dist - r, axis=1) - radii


def world_of(circles: np.ndarray, walls: np.ndarray | None = None) -> World:
    """The planner's world of these circles (n, 3) and walls (m, 5)."""
    if walls is None or not len(walls):
        return CircleWorld(circles)
    from mirrax_control.world.model import World as FullWorld

    return FullWorld(circles, walls)


class ValidityChecker:
    def __init__(self, model: RobotModel, params: ControllerParams, settings: PlanningSettings,
                 world: World, ports: np.ndarray | None = None) -> None:
        self.model, self.params, self.settings, self.world = model, params, settings, world
        self.ports = PortZones(params, ports)
        kin = kinematic_map(model)
        self._matrix = kin.matrix
        self._cuts = kin.cuts
        start, stop, _ = kin.cuts[kin.names.index("circles")]
        self._circles = slice(start, stop)
        self._n_c = len(model.circle_radius)
        reach = np.linalg.norm(model.circle_anchor, axis=1) + model.circle_reach
        self.rho = float(np.max(reach + model.circle_radius))  # farthest robot point, yaw lever
        self.leg_reach = float(np.max(np.concatenate([model.circle_reach + model.circle_radius,
                                                      model.wheel_distance])))
        # |dh_b / dphi| <= |d p_com,y / dphi| + |d p_w,y / dphi| for the support line: the legs'
        # mass moments and the longest wheel reach (for the hull's edges, an estimate).
        family = SupportLine if params.balance_model == "support_line" else SupportPolygon
        self._balance_rows = family(model, params)
        # away from the ports (R = 0, farther than margin_ramp from a tube), the support line's
        # candidates within CANDIDATE_BAND more
        self._open_rows = SupportLine(model, params, band_extra=CANDIDATE_BAND) if family is SupportLine else None
        self.lip = float(2.0 * np.max(model.leg_moment) / model.total_mass + np.max(model.wheel_distance))
        self._anchors: list[tuple[np.ndarray, float, float]] = []

    # --- states --------------------------------------------------------------------------
    def gaps(self, q: np.ndarray, cutoff: float = math.inf) -> np.ndarray:
        """Clearance (m) of each row of q (N, 5): its nearest robot circle to any obstacle
        (exact below `cutoff`)."""
        values = features_many(q) @ self._matrix[self._circles].T      # (N, 2 n_c)
        radii = np.tile(self.model.circle_radius, len(q))
        gaps = self.world.gaps(values.reshape(-1, 2), radii, cutoff)
        return gaps.reshape(len(q), self._n_c).min(axis=1)

    def _state(self, q: np.ndarray) -> KinematicState:
        values = self._matrix @ features(q)
        return KinematicState(q, *(values[a:b].reshape(shape) for a, b, shape in self._cuts), None)

    def balance(self, q: np.ndarray) -> float:
        """The planning balance value (m) at q (5,), <= -balance_margin where valid: the largest
        h of the controller's balance rows (h_b of the configured model; with the support line
        also every wheel within one control step of becoming the support wheel), those of the
        candidate wheels less the margin; every row relaxed by R(q) in a port. The controller
        does not let a candidate's h grow, so a state where one is > 0 can hold the legs at the
        kink: a plan keeps them <= 0, and h_b itself <= -balance_margin. Away from the ports the
        candidates are those within CANDIDATE_BAND more than the controller's band: a robot a
        little off the plan must not find a wheel with h > 0 inside its band."""
        return self._value(self._rows(q))

    def _rows(self, q: np.ndarray) -> np.ndarray:
        """h - R(q) of every balance row at q (the support wheel's first)."""
        state = self._state(q)
        relaxation = self.ports.relaxation(state)
        return self._family(q, relaxation).rows(state, _NO_OBSTACLES).h - relaxation

    def _family(self, q: np.ndarray, relaxation: float) -> SupportLine | SupportPolygon:
        """The balance rows the planning value of q uses (relaxation: R(q)): the widened band's
        away from the ports."""
        open_ = (self._open_rows is not None and not relaxation
                 and not self.at_port(q[None], self.settings.margin_ramp)[0])
        return self._open_rows if open_ else self._balance_rows

    def _value(self, h: np.ndarray) -> float:
        if self.params.balance_model != "support_line":
            return float(np.max(h))
        return math.inf if h[0] > 0.0 else max(float(h[0]), float(np.max(h)) - self.settings.balance_margin)

    def balance_value(self, q: np.ndarray) -> float:
        """h_b - R(q) of the configured balance model (constraints.balance_value, relaxed where a
        port holds the robot): the hard constraint."""
        state = self._state(q)
        return balance_value(self.model, self.params, state) - self.ports.relaxation(state)

    def measured(self, q: np.ndarray) -> np.ndarray:
        """The robot's measured q as a planning state: legs within JOINT_SLACK past a joint limit
        (the discrete-time joint-limit rows and measurement noise leave a leg resting at its limit
        a hair beyond it) are put on the limit; farther out they stay, and are invalid."""
        q = np.array(q, dtype=float)
        lower, upper = self.model.joint_lower, self.model.joint_upper
        near = (q[3:5] >= lower - JOINT_SLACK) & (q[3:5] <= upper + JOINT_SLACK)
        q[3:5] = np.where(near, np.clip(q[3:5], lower, upper), q[3:5])
        return q

    def joints_ok(self, q: np.ndarray) -> np.ndarray:
        phi = q[:, 3:5]
        return np.all((phi >= self.model.joint_lower) & (phi <= self.model.joint_upper), axis=1)

    def valid(self, q: np.ndarray) -> bool:
        """Every constraint holds with its margin at q (5,)."""
        q = np.asarray(q, dtype=float)
        return bool(self.joints_ok(q[None])[0]
                    and self.gaps(q[None], self.settings.clearance)[0] >= self._clearance_needed(q[None])[0]
                    and self.balance(q) <= self._balance_level(q))

    def reason(self, q: np.ndarray) -> str:
        """Why q violates a hard constraint (margins 0), '' when it does not."""
        q = np.asarray(q, dtype=float)
        if not self.joints_ok(q[None])[0]:
            return f"legs {np.degrees(q[3:5]).round(1).tolist()} deg outside the joint limits"
        gap = float(self.gaps(q[None])[0])
        if gap < 0.0:
            return f"inside an obstacle (clearance {gap:.3f} m)"
        h_b = self.balance_value(q)
        if h_b > 0.0:
            return f"unbalanced ({self.params.balance_model} h_b - R = {h_b:+.4f} m)"
        return ""

    # --- motions -------------------------------------------------------------------------
    def bound(self, a: np.ndarray, b: np.ndarray) -> float:
        """B of the module docstring: the largest motion of any robot point from a to b (m)."""
        d = self.delta(a, b)
        return float(math.hypot(d[0], d[1]) + self.rho * abs(d[2])
                     + self.leg_reach * max(abs(d[3]), abs(d[4])))

    @staticmethod
    def delta(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        d = np.asarray(b, dtype=float) - a
        d[2] = wrap_angle(d[2])
        return d

    def interpolate(self, a: np.ndarray, b: np.ndarray, spacing: float) -> np.ndarray:
        """States from a to b (both included), B at most `spacing` between neighbours."""
        n = max(1, math.ceil(self.bound(a, b) / spacing))
        s = np.linspace(0.0, 1.0, n + 1)[:, None]
        q = a + s * self.delta(a, b)
        q[:, 2] = (q[:, 2] + math.pi) % (2 * math.pi) - math.pi
        return q

    def motion_valid(self, a: np.ndarray, b: np.ndarray) -> bool:
        """The motion a -> b (both ends included) keeps every constraint: the clearance margin at
        every `resolution`, and balance by bisection (below)."""
        a = np.asarray(a, dtype=float)
        q = self.interpolate(a, b, self._spacing(a, self.bound(a, b)))
        if not np.all(self.joints_ok(q[[0, -1]])):
            return False
        clearance = self.settings.clearance
        for part in (q[::COARSE], q):  # most invalid motions fail on the coarse subset already
            if not np.all(self.gaps(part, clearance) >= self._clearance_needed(part)):
                return False
        return self._balanced(q[0], q[-1])

    def _balanced(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Every checked state keeps its balance level (-margin, ramped near the anchors);
        between two checked states the value can exceed the mean of theirs by at most
        (lip |dphi| + |dR/ds|) / 2 per unit of s, and a stretch is bisected until that bound
        stays below the levels at its ends (at most 2^MAX_DEPTH). With the support line outside
        the ports: certifying only h_b <= 0 between the checks would let a candidate wheel's h
        reach +balance_margin there, which the controller does not let grow (the robot stalled
        at such kinks while following valid plans, README Planner). With the hull or relaxed by
        a port, the bound stays below the larger of 0 (h_b - R <= 0) and the ends' levels.

        The support line's value jumps up where a wheel enters the candidate band (its row
        appears), so the bound is applied to the ends' values with the band widened by the change
        of a wheel's gap to the nearest possible over the stretch, (L_i |dphi_i| + max_j L_j
        |dphi_j|) ds (the legs' changes): every wheel that is a candidate anywhere on the stretch
        has its row in both, and their largest row is Lipschitz. At 2^-MAX_DEPTH of the motion,
        the ends' own values."""
        d = self.delta(a, b)
        base = self.ports.relaxation_lipschitz(self._state(a), self.bound(a, b))  # R along the motion
        if not d[3] and not d[4] and not base:  # legs fixed, R = 0: the value is that of a
            return self.balance(a) <= self._balance_level(a)

        line = self.params.balance_model == "support_line"

        # value, level, band; every wheel's gap to the nearest, h (Eq. 19 through it) - R
        Check = tuple[float, float, np.ndarray, np.ndarray, np.ndarray]
        every = np.full(4, math.inf)

        def h(s: float) -> Check | None:  # None: the state at s breaks its level
            q = a + s * d
            state = self._state(q)
            relaxation = self.ports.relaxation(state)
            family, level = self._family(q, relaxation), self._balance_level(q)
            if not line:
                value = self._value(family.rows(state, _NO_OBSTACLES).h - relaxation)
                return None if value > level else (value, max(0.0, level), _NO_BAND, _NO_BAND, _NO_BAND)
            h_all, _, wheels = support_line(state, self.params.balance_margin, every)
            near = np.abs(state.wheels[:, 1])
            gap, h_wheel = near - near.min(), np.empty(4)
            h_wheel[wheels] = h_all - relaxation
            rows = np.concatenate([h_all[:1] - relaxation, h_wheel])  # the support wheel's first
            value = self._value(rows[np.concatenate([[True], gap <= family.band])])  # = balance(q)
            if value > level:
                return None
            return value, (level if not relaxation else max(0.0, level)), family.band, gap, rows

        dphi = float(max(abs(d[3]), abs(d[4])))
        span = self.lip * dphi + base
        moves = self.model.wheel_distance * np.abs(d[3 + self.model.wheel_leg])  # of each wheel's |y_b|
        drift = moves + moves.max()  # the largest change of each wheel's gap over the motion

        def upper(c0: Check, c1: Check, ds: float) -> tuple[float, float]:
            """The ends' values with every wheel that can be a candidate somewhere on the stretch."""
            if not line:
                return c0[0], c1[0]
            band = np.maximum(c0[2], c1[2]) + drift * ds
            return tuple(self._value(c[4][np.concatenate([[True], c[3] <= band])]) for c in (c0, c1))

        h0, h1 = h(0.0), h(1.0)
        if h0 is None or h1 is None:
            return False
        stack = [(0.0, h0, 1.0, h1, 0)]
        while stack:
            s0, c0, s1, c1, depth = stack.pop()
            slack = max(c0[1], c1[1]) - 0.5 * span * (s1 - s0)
            if 0.5 * (c0[0] + c1[0]) <= slack and (depth >= MAX_DEPTH or 0.5 * sum(upper(c0, c1, s1 - s0)) <= slack):
                continue
            if depth >= MAX_DEPTH:
                return False
            sm = 0.5 * (s0 + s1)
            hm = h(sm)
            if hm is None:
                return False
            stack += [(s0, c0, sm, hm, depth + 1), (sm, hm, s1, c1, depth + 1)]
        return True

    def path_valid(self, path: np.ndarray) -> bool:
        return all(self.motion_valid(path[i], path[i + 1]) for i in range(len(path) - 1))

    @property
    def anchors(self) -> list[np.ndarray]:
        """Start and goal: the margins grow from their own slack there (see the module)."""
        return [q for q, _, _ in self._anchors]

    @anchors.setter
    def anchors(self, states: list[np.ndarray]) -> None:
        m = self.settings.balance_margin
        self._anchors = []
        for q in states:
            q = np.asarray(q, dtype=float)
            c = self.settings.port_clearance if self.at_port(q[None])[0] else self.settings.clearance
            self._anchors.append((q, min(c, max(0.0, float(self.gaps(q[None])[0]))), max(-m, self.balance(q))))

    def _clearance_needed(self, q: np.ndarray) -> np.ndarray:
        """The clearance margin at each row of q: `clearance` (`port_clearance` at a port), less
        near a tight anchor."""
        c, ramp = self.settings.clearance, self.settings.margin_ramp
        need = np.where(self.at_port(q), self.settings.port_clearance, c)
        for anchor, gap, _ in self._anchors:
            if gap < c:
                d = q - anchor
                d[:, 2] = (d[:, 2] + math.pi) % (2 * math.pi) - math.pi
                b = (np.hypot(d[:, 0], d[:, 1]) + self.rho * np.abs(d[:, 2])
                     + self.leg_reach * np.abs(d[:, 3:5]).max(axis=1))
                need = np.minimum(need, gap + c * b / ramp if ramp > 0.0 else gap)
        return need

    def _circles_of(self, q: np.ndarray) -> np.ndarray:
        """Robot circle centres of each row of q (N, 5): (N, n_c, 2)."""
        return (features_many(q) @ self._matrix[self._circles].T).reshape(len(q), self._n_c, 2)

    def at_port(self, q: np.ndarray, grow: float = 0.0) -> np.ndarray:
        """Rows of q (N, 5) with a robot circle within clearance + grow of a port's tube."""
        if not len(self.ports):
            return np.zeros(len(q), dtype=bool)
        gap = self.ports.tube_gap(self._circles_of(q), self.model.circle_radius)
        return gap < self.settings.clearance + grow

    def _spacing(self, a: np.ndarray, bound: float) -> float:
        """The check spacing of a motion from a with robot-point bound `bound`: `resolution`, or
        `port_clearance` if the motion can come to a port (module docstring)."""
        if self.at_port(a[None], bound)[0]:
            return min(self.settings.resolution, self.settings.port_clearance)
        return self.settings.resolution

    def _balance_level(self, q: np.ndarray) -> float:
        """The largest planning balance value allowed at q (5,), in plain floats: -balance_margin,
        and near an anchor with a larger value (a robot stopped on a balance row) from that value
        down to -balance_margin over margin_ramp: a plan from there must not make it worse."""
        m, ramp = self.settings.balance_margin, self.settings.margin_ramp
        level = -m
        x, y, theta, p1, p2 = q.tolist()
        for anchor, _, value in self._anchors:
            if value > -m:
                ax, ay, at, a1, a2 = anchor.tolist()
                turn = abs((theta - at + math.pi) % (2 * math.pi) - math.pi)
                b = math.hypot(x - ax, y - ay) + self.rho * turn + self.leg_reach * max(abs(p1 - a1), abs(p2 - a2))
                level = max(level, value - (value + m) * min(1.0, b / ramp) if ramp > 0.0 else value)
        return level

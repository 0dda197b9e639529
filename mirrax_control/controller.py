"""The set-point controller of Eq. (3)-(4): one QP per control step.

Decision variable v = q_dot (5,) and u = A(q) v (see constraints/__init__.py): the objective
||A^+ u + eta q~||^2 + lambda ||u||^2 of Eq. (4) becomes ||v + eta q~||^2 + lambda ||A v||^2,
i.e. 0.5 v'Pv + q'v with P = I + lambda A'A and q = eta q~ (halved), where q~ = q - q_d (Eq. 3)
with its theta component wrapped to (-pi, pi]. With balance on, the QP's variable is x = (v, t)
(7,), t_j >= |phi_j_dot| for the balance rows over the period, with the same v-optimum
(constraints/balance_period.py). The solver is chosen by `backend` (solvers.py).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from functools import cached_property
from typing import NamedTuple

import numpy as np

from mirrax_control.constraints import ChainedLabels, Rows, build_families
from mirrax_control.constraints.balance_period import (
    AUX,
    LEG_SPEED,
    aux_cost,
    leg_speed_rows,
    widen,
)
from mirrax_control.constraints.held import FAMILIES as HELD_FAMILIES
from mirrax_control.constraints.held import held_rows
from mirrax_control.constraints.port_support import PortSupport
from mirrax_control.constraints.walls import WallCollision, Walls
from mirrax_control.kinematics import KinematicState, evaluate
from mirrax_control.model import RobotModel
from mirrax_control.params import ControllerParams
from mirrax_control.solvers import Backend, Solution, make_backend
from mirrax_control.world.segments import check_walls

FEASIBILITY_TOL = 1e-6  # allowed row violation of an accepted solution (relative to 1 + max |G v|)
ACTIVE_TOL = 1e-5       # a row within this of a bound is reported active (relative to 1 + max |G v|)
_EYE = np.eye(5)
_EYE.setflags(write=False)  # the same P object every undamped step: the backend skips its update
_EYE_AUX = aux_cost(_EYE)
_EYE_AUX.setflags(write=False)
_AUX_Q = np.zeros(AUX)
_NONE = np.zeros(0)
_NO_ROWS = Rows.empty()


class QP(NamedTuple):
    """min 0.5 x'Px + q'x  s.t.  lower <= g x <= upper: the problem of one step, x = v (5,) or,
    with balance on, (v, t) (7,)."""

    p: np.ndarray
    q: np.ndarray
    g: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    labels: ChainedLabels            # one per row
    h: dict[str, np.ndarray]         # h(q) of each family's rows ('rate' rows: NaN)


@dataclass(eq=False)  # not frozen: built every step, and a frozen init costs twice as much
class StepStatus:
    ok: bool                       # False: u is the safe command
    reason: str                    # why not ok ('' when ok)
    solver_status: str
    iterations: int                # of every solver the step ran
    solve_time: float              # the solver's own solve time (s)
    h: dict[str, np.ndarray]       # h(q) of every row, by family ('rate' has NaN: plain bounds)
    labels: ChainedLabels          # every row, in order
    slack: np.ndarray = field(repr=False)  # of each row: >= 0 where it holds (empty if not ok)
    tolerance: float               # a row with slack within this is at its bound
    solver_time: float = 0.0       # wall time of the solver call(s) in this step (s)
    step_time: float = 0.0         # wall time of the whole step (s)
    backend: str = ""              # the solver whose answer the step used (solvers.Solution)
    fallback: bool = False         # the backend's first solver failed and its fallback ran
    at_limit: bool = False         # the first solver stopped at its iteration or time limit

    @cached_property
    def active(self) -> tuple[str, ...]:
        """The rows at their bound (named when asked for: diagnostics, not the command); a
        constraint of several rows named once; not the leg-speed rows of the auxiliary t, which
        are at their bound at every optimum (balance_period.py)."""
        if not self.ok or not len(self.slack):
            return ()
        picked = self.labels.pick(np.flatnonzero(self.slack <= self.tolerance).tolist())
        return tuple(label for label in dict.fromkeys(picked) if label not in LEG_SPEED)

    def h_max(self, family: str) -> float:
        """Largest h of a family (-inf when it has no rows)."""
        values = self.h.get(family)
        return float(np.max(values)) if values is not None and len(values) else -math.inf


@dataclass(eq=False)  # not frozen: built every step, and a frozen init costs twice as much
class StepResult:
    u: np.ndarray        # (6,) the command
    q_dot: np.ndarray    # (5,) what it does, A^+ u
    status: StepStatus
    state: KinematicState = field(repr=False)


def wrap_angle(angle: float | np.ndarray) -> float | np.ndarray:
    """To (-pi, pi]."""
    wrapped = np.pi - np.mod(np.pi - angle, 2.0 * np.pi)
    # np.mod rounds to 2 pi for an argument just below 0 (angle just above pi): keep -pi out.
    return wrapped + 2.0 * np.pi * (wrapped <= -np.pi)


def configuration_error(q: np.ndarray, q_goal: np.ndarray) -> np.ndarray:
    """q~ = q - q_d with theta wrapped."""
    err = np.asarray(q, dtype=float) - q_goal
    wrapped = math.pi - (math.pi - float(err[2])) % (2.0 * math.pi)  # as wrap_angle, for a float
    err[2] = wrapped + 2.0 * math.pi if wrapped <= -math.pi else wrapped
    return err


def check_array(name: str, value: np.ndarray, shape: tuple[int | None, ...]) -> np.ndarray:
    """As float array of the shape (None: any length); ValueError naming the argument."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:  # ragged nesting, strings, None entries
        raise ValueError(f"{name}: expected numbers of shape {shape}, got {value!r}") from exc
    if arr.shape != shape and (arr.ndim != len(shape) or any(
            s is not None and s != n for s, n in zip(shape, arr.shape))):
        raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
    total = sum(arr.ravel().tolist()) if arr.size <= 16 else float(arr.sum())  # the fast test
    if not math.isfinite(total) and not np.isfinite(arr).all():
        raise ValueError(f"{name}: non-finite value in {arr.tolist()}")
    return arr


class Controller:
    def __init__(self, model: RobotModel, params: ControllerParams,
                 backend: Backend | None = None, ports: np.ndarray | None = None,
                 hold: float = 0.0) -> None:
        """backend: instead of params.backend's (the benchmark's OSQP without its fallback);
        ports: (k, 6) world/ports.py, where balance is relaxed (set .support.ports to change);
        hold: > 0: the safety rows also for a command held up to `hold` s past its period
        (constraints/held.py: legs position-commanded one period ahead, as over ROS)."""
        self.model = model
        self.params = params
        self.support = PortSupport(params, ports)
        self._families = build_families(model, params, self.support)
        self._backend = make_backend(params.backend) if backend is None else backend
        self._u_lim = params.u_lim.tolist()
        self._walls = WallCollision(model, params) if params.enable_collision else None
        self._names = [family.name for family in self._families] + ["walls"] * bool(self._walls)
        self._aux = params.enable_balance  # x = (v, t): the balance rows over the period
        self._hold = hold
        self.fallbacks = 0  # steps so far in which the backend's fallback ran (diagnostics)

    @property
    def capacity(self) -> int:
        """Rows the OSQP backend is set up for (0 for a dense backend)."""
        return getattr(self._backend, "capacity", 0)

    def assemble(self, q: np.ndarray, q_goal: np.ndarray, obstacles: np.ndarray | None = None,
                 walls: Walls | None = None) -> tuple[KinematicState, QP]:
        """The kinematic state at q and the QP of the step (inputs checked as in step)."""
        q = check_array("q", q, (5,))
        q_goal = check_array("q_goal", q_goal, (5,))
        obstacles = np.zeros((0, 3)) if obstacles is None else check_array("obstacles", obstacles,
                                                                           (None, 3))
        if len(obstacles) and obstacles[:, 2].min() < 0.0:
            raise ValueError(f"obstacles: negative radius in {obstacles[:, 2].tolist()}")
        state = evaluate(self.model, q)
        rows = [family.rows(state, obstacles) for family in self._families] or [Rows.empty()]
        if self._walls is not None:  # its rows last: the names above end with it
            rows.append(_NO_ROWS if walls is None else self._walls.rows(
                state, check_walls(walls) if isinstance(walls, np.ndarray) else walls))
        names = self._names
        if self._aux:
            rows = [r._replace(g=widen(r.g)) for r in rows]
        if self._hold > 0.0:
            rows.append(held_rows(state, [r for name, r in zip(names, rows) if name in HELD_FAMILIES],
                                  self.params.dt, self._hold))
            names = [*names, "held"]
        if self._aux:
            rows.append(leg_speed_rows())
            names = [*names, "leg_speed"]
        g, lower, upper, h, labels = zip(*rows)
        p = _EYE + self.params.damping * (state.a.T @ state.a) if self.params.damping else _EYE
        cost = self.params.eta * configuration_error(q, q_goal)
        if self._aux:
            p = _EYE_AUX if p is _EYE else aux_cost(p)
            cost = np.concatenate((cost, _AUX_Q))
        qp = QP(p=p, q=cost, g=np.concatenate(g),
                lower=np.concatenate(lower), upper=np.concatenate(upper), labels=ChainedLabels(labels),
                h=dict(zip(names, h)))
        return state, qp

    def step(self, q: np.ndarray, q_goal: np.ndarray, obstacles: np.ndarray | None = None,
             walls: Walls | None = None) -> StepResult:
        """One control step: the command u for configuration q and set-point q_goal.

        obstacles: (n_o, 3) world [x, y, radius]; walls: (m, 5) world [x1, y1, x2, y2, half
        thickness] or a spatial index of them (world/index.py). Bad input raises ValueError
        naming it; a solver failure returns the safe command u = 0 with status.ok False and a
        reason.
        """
        start = time.perf_counter()
        state, qp = self.assemble(q, q_goal, obstacles, walls)
        solve_start = time.perf_counter()
        solution = self._backend.solve(qp.p, qp.q, qp.g, qp.lower, qp.upper)
        solver_time = time.perf_counter() - solve_start
        x = np.asarray(solution.x, dtype=float)
        reason, slack, scale = self._check(solution, x, qp)
        v = x[:5]
        self.fallbacks += solution.fallback
        if reason:
            v = np.zeros(5)
            u = np.zeros(6)
        else:
            u = state.a @ v
            ratio = max(abs(x) / lim for x, lim in zip(u.tolist(), self._u_lim))
            if self.params.enable_rate_limits and ratio > 1.0:  # within the tolerance of _check
                v, u = v / ratio, u / ratio
        status = StepStatus(ok=not reason, reason=reason, solver_status=solution.status,
                            iterations=solution.iterations, solve_time=solution.solve_time,
                            h=qp.h, labels=qp.labels, slack=slack, tolerance=ACTIVE_TOL * scale,
                            solver_time=solver_time, step_time=time.perf_counter() - start,
                            backend=solution.backend, fallback=solution.fallback,
                            at_limit=solution.at_limit)
        return StepResult(u=u, q_dot=v, status=status, state=state)

    @staticmethod
    def _check(solution: Solution, x: np.ndarray, qp: QP) -> tuple[str, np.ndarray, float]:
        """'' when x is a usable solution, else why not; and each row's slack (>= 0 where it
        holds) and the unit of the tolerances, 1 + max |G x|."""
        if not solution.solved:
            return f"solver: {solution.status}", _NONE, 1.0
        if x.shape != qp.q.shape or not math.isfinite(sum(x.tolist())):  # NaN or inf (or overflowing)
            return "solver: non-finite solution", _NONE, 1.0
        gv = qp.g @ x
        slack = np.minimum(qp.upper - gv, gv - qp.lower)
        scale = 1.0 + float(np.abs(gv).max()) if len(gv) else 1.0
        violation = -float(slack.min()) if len(gv) else 0.0
        if not violation <= FEASIBILITY_TOL * scale:  # NaN: G v overflowed
            return f"solver: solution violates a constraint by {violation:.3g}", slack, scale
        return "", slack, scale

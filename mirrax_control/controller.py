"""The set-point controller of Eq. (3)-(4): one QP per control step, solved with OSQP.

Decision variable v = q_dot (5,) and u = A(q) v (see constraints/__init__.py): the objective
||A^+ u + eta q~||^2 + lambda ||u||^2 of Eq. (4) becomes ||v + eta q~||^2 + lambda ||A v||^2,
with q~ = q - q_d (Eq. 3) and its theta component wrapped to (-pi, pi].

One OSQP object is set up once with a dense, fixed sparsity pattern of `capacity` rows and
updated in place every step (unused rows have infinite bounds); it is rebuilt only when the
rows outgrow the capacity (many obstacles close by), which doubles it.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import osqp
import scipy.sparse as sp

from mirrax_control.constraints import Rows, build_families
from mirrax_control.kinematics import KinematicState, evaluate
from mirrax_control.model import RobotModel
from mirrax_control.params import ControllerParams

INF = 1e30  # OSQP's infinity
FEASIBILITY_TOL = 1e-6  # allowed row violation of an accepted solution
SETTINGS = dict(verbose=False, eps_abs=1e-7, eps_rel=1e-7, polishing=True, max_iter=4000,
                warm_starting=True)


@dataclass(frozen=True)
class StepStatus:
    ok: bool                       # False: u is the safe command
    reason: str                    # why not ok ('' when ok)
    solver_status: str
    iterations: int
    solve_time: float              # OSQP's own solve time (s)
    h: dict[str, np.ndarray]       # h(q) of every row, by family ('rate' has NaN: plain bounds)
    labels: tuple[str, ...]        # every row, in order
    active: tuple[str, ...]        # rows at their bound
    step_time: float = 0.0         # the whole step (s)

    def h_max(self, family: str) -> float:
        """Largest h of a family (-inf when it has no rows)."""
        values = self.h.get(family, np.zeros(0))
        return float(np.max(values)) if len(values) else -math.inf


@dataclass(frozen=True)
class StepResult:
    u: np.ndarray        # (6,) the command
    q_dot: np.ndarray    # (5,) what it does, A^+ u
    status: StepStatus
    state: KinematicState = field(repr=False)


def wrap_angle(angle: float | np.ndarray) -> float | np.ndarray:
    """To (-pi, pi]."""
    return np.pi - np.mod(np.pi - angle, 2.0 * np.pi)


def configuration_error(q: np.ndarray, q_goal: np.ndarray) -> np.ndarray:
    """q~ = q - q_d with theta wrapped."""
    err = np.asarray(q, dtype=float) - q_goal
    err[2] = wrap_angle(err[2])
    return err


def check_array(name: str, value: np.ndarray, shape: tuple[int | None, ...]) -> np.ndarray:
    """As float array of the shape (None: any length); ValueError naming the argument."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, arr.shape)):
        raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: non-finite value in {arr.tolist()}")
    return arr


class Controller:
    def __init__(self, model: RobotModel, params: ControllerParams, capacity: int = 48) -> None:
        self.model = model
        self.params = params
        self._families = build_families(model, params)
        self._capacity = 0
        self._solver: osqp.OSQP | None = None
        self._reserve(capacity)

    def _reserve(self, rows: int) -> None:
        """(Re)build the solver with at least `rows` rows."""
        capacity = max(rows, 2 * self._capacity)
        pattern = sp.csc_matrix(np.ones((capacity, 5)))
        p_pattern = sp.triu(sp.csc_matrix(np.ones((5, 5))), format="csc")
        self._solver = osqp.OSQP()
        self._solver.setup(p_pattern, np.zeros(5), pattern, np.full(capacity, -INF),
                           np.full(capacity, INF), **SETTINGS)
        self._capacity = capacity
        self._p_rows, self._p_cols = p_pattern.nonzero()  # order of P's nonzeros in CSC
        order = np.lexsort((self._p_rows, self._p_cols))
        self._p_rows, self._p_cols = self._p_rows[order], self._p_cols[order]

    @property
    def capacity(self) -> int:
        return self._capacity

    def rows(self, state: KinematicState, obstacles: np.ndarray) -> list[Rows]:
        return [family.rows(state, obstacles) for family in self._families]

    def step(self, q: np.ndarray, q_goal: np.ndarray,
             obstacles: np.ndarray | None = None) -> StepResult:
        """One control step: the command u for configuration q and set-point q_goal.

        obstacles: (n_o, 3) world [x, y, radius]. Bad input raises ValueError naming it; a
        solver failure returns the safe command u = 0 with status.ok False and a reason.
        """
        start = time.perf_counter()
        q = check_array("q", q, (5,))
        q_goal = check_array("q_goal", q_goal, (5,))
        obstacles = check_array("obstacles", np.zeros((0, 3)) if obstacles is None else obstacles,
                                (None, 3))
        if np.any(obstacles[:, 2] < 0.0):
            raise ValueError(f"obstacles: negative radius in {obstacles[:, 2].tolist()}")
        state = evaluate(self.model, q)
        parts = self.rows(state, obstacles)
        g = np.concatenate([r.g for r in parts])
        lower = np.concatenate([r.lower for r in parts])
        upper = np.concatenate([r.upper for r in parts])
        labels = tuple(label for r in parts for label in r.labels)
        h = {family.name: r.h for family, r in zip(self._families, parts)}
        m = len(lower)
        if m > self._capacity:
            self._reserve(m)
        a_full = np.zeros((self._capacity, 5))
        a_full[:m] = g
        l_full = np.full(self._capacity, -INF)
        u_full = np.full(self._capacity, INF)
        l_full[:m] = np.clip(lower, -INF, INF)
        u_full[:m] = np.clip(upper, -INF, INF)
        hessian = np.eye(5) + self.params.damping * state.a.T @ state.a
        self._solver.update(q=self.params.eta * configuration_error(q, q_goal),
                            Px=hessian[self._p_rows, self._p_cols],
                            Ax=a_full.ravel(order="F"), l=l_full, u=u_full)
        result = self._solver.solve()
        info = result.info
        v = np.asarray(result.x, dtype=float)
        reason = self._check(info.status_val, v, g, lower, upper)
        if not reason:
            v = self._within_rate_limits(state, v)
        ok = not reason
        if not ok:
            v = np.zeros(5)
        active = self._active(v, g, lower, upper, labels) if ok else ()
        status = StepStatus(ok=ok, reason=reason, solver_status=info.status,
                            iterations=int(info.iter), solve_time=float(info.solve_time), h=h,
                            labels=labels, active=active, step_time=time.perf_counter() - start)
        return StepResult(u=state.a @ v, q_dot=v, status=status, state=state)

    def _check(self, status_val: int, v: np.ndarray, g: np.ndarray, lower: np.ndarray,
               upper: np.ndarray) -> str:
        """'' when v is a usable solution, else why not."""
        if status_val not in (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE):
            return f"solver: {osqp.SolverStatus(status_val).name}"
        if not np.all(np.isfinite(v)):
            return "solver: non-finite solution"
        gv = g @ v
        violation = max(float(np.max(lower - gv, initial=0.0)), float(np.max(gv - upper, initial=0.0)))
        if violation > FEASIBILITY_TOL * (1.0 + float(np.max(np.abs(gv), initial=0.0))):
            return f"solver: solution violates a constraint by {violation:.3g}"
        return ""

    def _within_rate_limits(self, state: KinematicState, v: np.ndarray) -> np.ndarray:
        """Scale v by at most the solver tolerance so that |u_i| <= u_lim_i holds exactly."""
        if not self.params.enable_rate_limits:
            return v
        ratio = float(np.max(np.abs(state.a @ v) / self.params.u_lim))
        return v / ratio if ratio > 1.0 else v

    @staticmethod
    def _active(v: np.ndarray, g: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                labels: tuple[str, ...]) -> tuple[str, ...]:
        gv = g @ v
        tol = 1e-5 * (1.0 + np.abs(gv))
        at_bound = (np.abs(gv - upper) <= tol) | (np.abs(gv - lower) <= tol)
        return tuple(labels[i] for i in np.flatnonzero(at_bound))

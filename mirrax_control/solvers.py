"""QP backends for min 0.5 v'Pv + q'v s.t. lower <= G v <= upper, with v of size 5.

`osqp` (default): one OSQP object with a dense, fixed sparsity pattern of `capacity` rows,
updated in place and warm-started every step; unused rows get infinite bounds. It is rebuilt
only when the rows outgrow the capacity, which then doubles.
`daqp`: a dense dual active-set solver, suited to 5 variables; the problem is passed whole.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import osqp
import scipy.sparse as sp

INF = 1e30  # OSQP's infinity
SETTINGS = {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7, "polishing": True,
            "max_iter": 4000, "warm_starting": True}
# Once a solve fails: a fresh, cold OSQP with a fixed rho and more iterations. ADMM with adaptive
# rho can stall short of eps 1e-7 at max_iter on these QPs (about 3 % of the closed-loop steps of
# random scenarios, and a robot stopped by the safe command meets the same QP again).
RETRY_SETTINGS = {**SETTINGS, "adaptive_rho": False, "max_iter": 20000, "warm_starting": False}
BACKENDS = ("osqp", "daqp")
_N = 5


@dataclass(frozen=True)
class Solution:
    x: np.ndarray
    solved: bool        # the backend reports a solution (accuracy is checked by the caller)
    status: str
    iterations: int
    solve_time: float   # the backend's own solve time (s)


class OsqpBackend:
    def __init__(self, capacity: int = 48) -> None:
        self._capacity = 0
        self._reserve(capacity)

    @property
    def capacity(self) -> int:
        return self._capacity

    def _reserve(self, rows: int) -> None:
        capacity = max(rows, 2 * self._capacity)
        p_pattern = sp.triu(sp.csc_matrix(np.ones((_N, _N))), format="csc")
        self._p_index = p_pattern.nonzero()  # (rows, cols) of P's nonzeros in CSC order
        order = np.lexsort(self._p_index)  # by column, then row
        self._p_index = (self._p_index[0][order], self._p_index[1][order])
        self._solver = osqp.OSQP()
        self._solver.setup(p_pattern, np.zeros(_N), sp.csc_matrix(np.ones((capacity, _N))),
                           np.full(capacity, -INF), np.full(capacity, INF), **SETTINGS)
        self._capacity = capacity
        self._a = np.zeros((_N, capacity))  # A^T, so that ravel() is A in column-major order
        self._l = np.full(capacity, -INF)
        self._u = np.full(capacity, INF)
        self._p: np.ndarray | None = None

    def solve(self, p: np.ndarray, q: np.ndarray, g: np.ndarray, lower: np.ndarray,
              upper: np.ndarray) -> Solution:
        m = len(lower)
        if m > self._capacity:
            self._reserve(m)
        self._a[:, :m] = g.T
        self._a[:, m:] = 0.0
        np.clip(lower, -INF, INF, out=self._l[:m])
        np.clip(upper, -INF, INF, out=self._u[:m])
        self._l[m:], self._u[m:] = -INF, INF
        if self._p is None or not np.array_equal(p, self._p):
            self._solver.update(Px=p[self._p_index])
            self._p = p.copy()
        self._solver.update(q=q, Ax=self._a.ravel(), l=self._l, u=self._u)
        result = self._solver.solve(raise_error=False)
        iterations, solve_time = int(result.info.iter), float(result.info.solve_time)
        if not _solved(result):
            result = self._retry(p, q, g, lower, upper)
            iterations += int(result.info.iter)
            solve_time += float(result.info.solve_time)
        return Solution(result.x, _solved(result), result.info.status, iterations, solve_time)

    def _retry(self, p: np.ndarray, q: np.ndarray, g: np.ndarray, lower: np.ndarray,
               upper: np.ndarray) -> Any:
        """Solve again with RETRY_SETTINGS; warm-start the main solver from a solution."""
        m = len(lower)
        solver = osqp.OSQP()
        solver.setup(sp.triu(sp.csc_matrix(p), format="csc"), q, sp.csc_matrix(g), self._l[:m],
                     self._u[:m], **RETRY_SETTINGS)
        result = solver.solve(raise_error=False)
        if _solved(result):
            y = np.zeros(self._capacity)
            y[:m] = result.y
            self._solver.warm_start(x=result.x, y=y)
        return result


def _solved(result: Any) -> bool:
    return result.info.status_val in (osqp.SolverStatus.OSQP_SOLVED,
                                      osqp.SolverStatus.OSQP_SOLVED_INACCURATE)


class DaqpBackend:
    def solve(self, p: np.ndarray, q: np.ndarray, g: np.ndarray, lower: np.ndarray,
              upper: np.ndarray) -> Solution:
        import daqp

        lo = np.clip(lower, -INF, INF)
        up = np.clip(upper, -INF, INF)
        x, _, exitflag, info = daqp.solve(np.ascontiguousarray(p), np.ascontiguousarray(q),
                                          np.ascontiguousarray(g), up, lo,
                                          np.zeros(len(lo), dtype=np.int32))
        return Solution(np.asarray(x), exitflag >= 1, f"daqp exitflag {exitflag}",
                        int(info.get("iterations", 0)), float(info.get("solve_time", 0.0)))


def make_backend(name: str) -> OsqpBackend | DaqpBackend:
    if name == "osqp":
        return OsqpBackend()
    if name == "daqp":
        try:
            import daqp  # noqa: F401
        except ImportError as exc:
            raise ValueError("controller.backend: 'daqp' needs the daqp package (pip install daqp)") from exc
        return DaqpBackend()
    raise ValueError(f"controller.backend: expected one of {', '.join(BACKENDS)}, got {name!r}")

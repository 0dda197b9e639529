"""QP backends for min 0.5 v'Pv + q'v s.t. lower <= G v <= upper, with v of size 5.

`osqp` (default): one OSQP object with a dense, fixed sparsity pattern of `capacity` rows,
updated in place and warm-started every step; unused rows get infinite bounds. It is rebuilt
only when the rows outgrow the capacity, which then doubles.
`daqp`: a dense dual active-set solver, suited to 5 variables; the problem is passed whole.
"""
from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator
from typing import Any, NamedTuple

import numpy as np
import osqp
import scipy.sparse as sp

INF = 1e30  # OSQP's infinity
SETTINGS = {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7, "polishing": True,
            "max_iter": 4000, "warm_starting": True}
# Once a solve fails or is only "solved inaccurate": a fresh, cold OSQP with a fixed rho and more
# iterations. ADMM with adaptive rho can stall short of eps 1e-7 at max_iter on these QPs (about
# 3 % of the closed-loop steps of random scenarios, and a robot stopped by the safe command meets
# the same QP again).
RETRY_SETTINGS = {**SETTINGS, "adaptive_rho": False, "max_iter": 20000, "warm_starting": False}
BACKENDS = ("osqp", "daqp")
_N = 5

def _csc_upper_index(n: int) -> tuple[np.ndarray, np.ndarray]:
    """(row, col) of an n x n upper triangle in CSC order: by column, then row."""
    rows, cols = np.triu_indices(n)
    order = np.lexsort((rows, cols))
    return rows[order], cols[order]


P_INDEX = _csc_upper_index(_N)


class Solution(NamedTuple):
    x: np.ndarray
    solved: bool        # the backend reports a solution (accuracy is checked by the caller)
    status: str
    iterations: int
    solve_time: float   # the backend's own solve time (s)


class FixedOsqp:
    """One OSQP object with `capacity` dense rows, its update buffers and its warm start."""

    def __init__(self, capacity: int, p: np.ndarray, settings: dict[str, Any]) -> None:
        self.capacity = capacity
        self.solver = osqp.OSQP()
        # Dense patterns (an entry of P or A that is 0 now may not be later), values by update.
        self.solver.setup(sp.triu(sp.csc_matrix(np.ones((_N, _N))), format="csc"), np.zeros(_N),
                          sp.csc_matrix(np.ones((capacity, _N))), np.full(capacity, -INF),
                          np.full(capacity, INF), **settings)
        self.a = np.zeros((_N, capacity))  # A^T, so that ravel() is A in column-major order
        self.lower = np.full(capacity, -INF)
        self.upper = np.full(capacity, INF)
        self.rows = 0  # rows of the last problem; those beyond are free (zero, infinite bounds)
        self.p: np.ndarray | None = None
        self.use_p(p)

    def use_p(self, p: np.ndarray) -> None:
        """P's values into OSQP when they differ from the last; a read-only P (the undamped
        identity, the same object every step) is kept by reference and never compared."""
        if self.p is not None and (p is self.p or np.array_equal(p, self.p)):
            return
        self.solver.update(Px=p[P_INDEX])
        self.p = p if not p.flags.writeable else p.copy()


class OsqpBackend:
    """OSQP objects by capacity (powers of two from MIN_CAPACITY rows): a problem goes to the
    smallest that holds it, since an OSQP iteration costs in proportion to the padded rows."""

    MIN_CAPACITY = 16

    def __init__(self) -> None:
        self._fixed: dict[int, FixedOsqp] = {}
        self.capacity = 0  # of the last solve

    @classmethod
    def capacity_for(cls, rows: int) -> int:
        return max(cls.MIN_CAPACITY, 1 << max(rows - 1, 0).bit_length())

    def _for_rows(self, m: int, p: np.ndarray) -> FixedOsqp:
        capacity = self.capacity_for(m)
        fixed = self._fixed.get(capacity)
        if fixed is None:
            fixed = self._fixed[capacity] = FixedOsqp(capacity, p, SETTINGS)
        return fixed

    def solve(self, p: np.ndarray, q: np.ndarray, g: np.ndarray, lower: np.ndarray,
              upper: np.ndarray) -> Solution:
        m = len(lower)
        fixed = self._for_rows(m, p)
        self.capacity = fixed.capacity
        fixed.a[:, :m] = g.T
        fixed.lower[:m], fixed.upper[:m] = lower, upper  # update() clips +-inf to OSQP's INF
        if m < fixed.rows:  # free the rows the last problem used beyond these
            fixed.a[:, m:fixed.rows] = 0.0
            fixed.lower[m:fixed.rows], fixed.upper[m:fixed.rows] = -INF, INF
        fixed.rows = m
        fixed.use_p(p)
        fixed.solver.update(q=q, Ax=fixed.a.ravel(), l=fixed.lower, u=fixed.upper)
        result = fixed.solver.solve(raise_error=False)
        iterations, solve_time = int(result.info.iter), float(result.info.solve_time)
        if result.info.status_val != osqp.SolverStatus.OSQP_SOLVED:  # also when inaccurate
            retry = self._retry(fixed, p, q, g)
            iterations += int(retry.info.iter)
            solve_time += float(retry.info.solve_time)
            if _solved(retry) or not _solved(result):  # else keep the inaccurate first answer
                result = retry
        return Solution(result.x, _solved(result), result.info.status, iterations, solve_time)

    @staticmethod
    def _retry(fixed: FixedOsqp, p: np.ndarray, q: np.ndarray, g: np.ndarray) -> Any:
        """Solve again cold with RETRY_SETTINGS; warm-start `fixed` from a solution."""
        m = len(g)
        solver = osqp.OSQP()
        solver.setup(sp.triu(sp.csc_matrix(p), format="csc"), q, sp.csc_matrix(g),
                     np.clip(fixed.lower[:m], -INF, INF), np.clip(fixed.upper[:m], -INF, INF),
                     **RETRY_SETTINGS)
        result = solver.solve(raise_error=False)
        if _solved(result):
            y = np.zeros(fixed.capacity)
            y[:m] = result.y
            fixed.solver.warm_start(x=result.x, y=y)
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
        x, _, exitflag, info = daqp.solve(np.array(p, order="C"), np.ascontiguousarray(q),  # writable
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


@contextlib.contextmanager
def quiet_solver() -> Iterator[None]:
    """File descriptor 1 to /dev/null: OSQP 1.x prints "Polishing not needed" from C on every
    solve without an active constraint, whatever its verbose setting (osqp/osqp#785). Python's
    sys.stdout is flushed first and works again afterwards; write progress to stderr meanwhile.
    About ten system calls: cheap enough around every control step of a node."""
    sys.stdout.flush()
    saved, null = os.dup(1), os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        yield
    finally:
        sys.stdout.flush()
        _LIBC.fflush(None)  # C stdio's buffer goes to /dev/null too
        os.dup2(saved, 1)
        os.close(saved)
        os.close(null)


_LIBC = ctypes.CDLL(None)

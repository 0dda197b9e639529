"""QP backends for min 0.5 x'Px + q'x s.t. lower <= G x <= upper, with x of size 5 (v) or 7
(v and the balance rows' auxiliary t, constraints/balance_period.py).

`daqp` (default): the dense dual active-set solver DAQP, the problem passed whole each step. An
active-set method ends on the exact optimum of its final active set, in a few tens of
iterations for 5 variables whatever the rows' conditioning; in contact it needs 10-25.
`osqp`: one OSQP object (ADMM) per row capacity with a dense, fixed sparsity pattern, updated in
place and warm-started every step; unused rows get infinite bounds. ADMM converges slowly where
the robot rests against obstacles (the optimum v ~ 0 at a vertex of a few rows with multipliers
of 30-300): OSQP is therefore bounded by OSQP_TIME_LIMIT and max_iter, and a step it does not
solve exactly goes to DAQP (the fallback). "Solved" with a failed polish is not exact: ADMM's
iterate meets eps_abs 1e-7 in its residuals only, and with multipliers of 30-300 its command
was up to 7e-5 off the optimum in the contact bench (the polished ones 1e-12 off).
Each backend reports which solver's answer it returns and whether the fallback ran.
"""
from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator
from typing import Any, NamedTuple, Protocol

import daqp
import numpy as np
import osqp
import scipy.sparse as sp

INF = 1e30  # OSQP's and DAQP's infinity
OSQP_TIME_LIMIT = 0.005  # s, a tenth of the 20 Hz period: the bound on OSQP before the fallback
SETTINGS = {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7, "polishing": True,
            "max_iter": 4000, "warm_starting": True, "time_limit": OSQP_TIME_LIMIT}
# DAQP's fallback, should DAQP fail (not seen in 10^6 contact steps): a fresh, cold OSQP with a
# fixed rho (adaptive rho stalls on these QPs), bounded at 20 ms (DAQP's own bound comes first).
RETRY_SETTINGS = {**SETTINGS, "adaptive_rho": False, "max_iter": 20000, "warm_starting": False,
                  "time_limit": 0.02}
DAQP_ITER_LIMIT = 1000  # contact QPs need at most ~25; a bound on the time, not a tolerance
# DAQP accepts a row violated by its primal tolerance (default 1e-6). With the default, DAQP's
# commands were 2.5e-3 off OSQP's exact ones when the balance rows over the period were four
# nearly parallel sign rows each, and still 1.7e-6 off on x = (v, t) (balance_period.py; the
# issue's bound is 1e-6, test_contact): 1e-9 keeps them exact.
DAQP_PRIMAL_TOL = 1e-9
DAQP_OPTIMAL = (1, 2)    # exitflags of an optimum (2: soft constraints, unused here)
DAQP_AT_LIMIT = -4       # exitflag at the iteration limit
BACKENDS = ("daqp", "osqp")
_AT_LIMIT = (osqp.SolverStatus.OSQP_MAX_ITER_REACHED, osqp.SolverStatus.OSQP_TIME_LIMIT_REACHED)
POLISH_FAILED = -1  # OSQP's info.status_polish: 1 polished, 0 not needed (no row active), -1 failed


def _csc_upper_index(n: int) -> tuple[np.ndarray, np.ndarray]:
    """(row, col) of an n x n upper triangle in CSC order: by column, then row."""
    rows, cols = np.triu_indices(n)
    order = np.lexsort((rows, cols))
    return rows[order], cols[order]


P_INDEX = {n: _csc_upper_index(n) for n in (5, 7)}  # by the size of x


class Solution(NamedTuple):
    x: np.ndarray
    solved: bool        # the backend reports a solution (accuracy is checked by the caller)
    status: str         # of the solver whose answer x is
    iterations: int     # of every solver the step ran
    solve_time: float   # the solvers' own solve time (s)
    backend: str        # the solver whose answer x is: 'daqp' or 'osqp'
    fallback: bool      # the backend's first solver did not solve it and the other one ran
    at_limit: bool      # the first solver stopped at its iteration or time limit


class Backend(Protocol):
    def solve(self, p: np.ndarray, q: np.ndarray, g: np.ndarray, lower: np.ndarray,
              upper: np.ndarray) -> Solution: ...


class FixedOsqp:
    """One OSQP object with `capacity` dense rows on x of P's size, its update buffers and its
    warm start."""

    def __init__(self, capacity: int, p: np.ndarray, settings: dict[str, Any]) -> None:
        self.capacity = capacity
        self.solver = osqp.OSQP()
        n = len(p)
        self._p_index = P_INDEX[n]
        # Dense patterns (an entry of P or A that is 0 now may not be later), values by update.
        self.solver.setup(sp.triu(sp.csc_matrix(np.ones((n, n))), format="csc"), np.zeros(n),
                          sp.csc_matrix(np.ones((capacity, n))), np.full(capacity, -INF),
                          np.full(capacity, INF), **settings)
        self.a = np.zeros((n, capacity))  # A^T, so that ravel() is A in column-major order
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
        self.solver.update(Px=p[self._p_index])
        self.p = p if not p.flags.writeable else p.copy()

    def warm_start(self, x: np.ndarray, y: np.ndarray) -> None:
        """From another solver's primal x and multipliers y (OSQP's sign: > 0 at an upper bound)."""
        padded = np.zeros(self.capacity)
        padded[:len(y)] = y
        self.solver.warm_start(x=x, y=padded)


class DaqpBackend:
    """DAQP; should it fail, a cold OSQP (RETRY_SETTINGS) as the fallback."""

    def __init__(self, fallback: bool = True) -> None:
        self.fallback = fallback

    def solve(self, p: np.ndarray, q: np.ndarray, g: np.ndarray, lower: np.ndarray,
              upper: np.ndarray) -> Solution:
        x, exitflag, iterations, solve_time, _ = solve_daqp(p, q, g, lower, upper)
        solution = Solution(x, exitflag in DAQP_OPTIMAL, f"daqp exitflag {exitflag}", iterations,
                            solve_time, "daqp", False, exitflag == DAQP_AT_LIMIT)
        if solution.solved or not self.fallback:
            return solution
        result = _cold_osqp(p, q, g, lower, upper)
        return Solution(result.x, result.info.status_val == osqp.SolverStatus.OSQP_SOLVED,
                        result.info.status, iterations + int(result.info.iter),
                        solve_time + float(result.info.solve_time), "osqp", True, solution.at_limit)


def solve_daqp(p: np.ndarray, q: np.ndarray, g: np.ndarray, lower: np.ndarray, upper: np.ndarray,
               ) -> tuple[np.ndarray, int, int, float, np.ndarray]:
    """x, exitflag, iterations, solve time (s) and the multipliers (> 0 at an upper bound)."""
    lo = np.clip(lower, -INF, INF)
    up = np.clip(upper, -INF, INF)
    x, _, exitflag, info = daqp.solve(np.array(p, order="C"), np.array(q),  # copies: DAQP writes
                                      np.ascontiguousarray(g), up, lo,
                                      np.zeros(len(lo), dtype=np.int32), iter_limit=DAQP_ITER_LIMIT,
                                      primal_tol=DAQP_PRIMAL_TOL)
    return (np.asarray(x), int(exitflag), int(info.get("iterations", 0)),
            float(info.get("solve_time", 0.0)), np.asarray(info.get("lam", np.zeros(len(lo)))))


def _cold_osqp(p: np.ndarray, q: np.ndarray, g: np.ndarray, lower: np.ndarray,
               upper: np.ndarray) -> Any:
    solver = osqp.OSQP()
    solver.setup(sp.triu(sp.csc_matrix(p), format="csc"), q, sp.csc_matrix(g),
                 np.clip(lower, -INF, INF), np.clip(upper, -INF, INF), **RETRY_SETTINGS)
    return solver.solve(raise_error=False)


class OsqpBackend:
    """OSQP objects by capacity (powers of two from MIN_CAPACITY rows) and size of x: a problem
    goes to the smallest that holds it, since an OSQP iteration costs in proportion to the padded
    rows.
    A step OSQP does not solve exactly within its limits (also "solved inaccurate", and "solved"
    with a failed polish) goes to DAQP when `fallback`; OSQP is then warm-started from DAQP's
    answer."""

    MIN_CAPACITY = 16

    def __init__(self, fallback: bool = True, settings: dict[str, Any] | None = None) -> None:
        self._fixed: dict[tuple[int, int], FixedOsqp] = {}
        self.capacity = 0  # of the last solve
        self.fallback = fallback
        self.settings = SETTINGS if settings is None else {**SETTINGS, **settings}

    @classmethod
    def capacity_for(cls, rows: int) -> int:
        return max(cls.MIN_CAPACITY, 1 << max(rows - 1, 0).bit_length())

    def _for_rows(self, m: int, p: np.ndarray) -> FixedOsqp:
        key = (self.capacity_for(m), len(p))
        fixed = self._fixed.get(key)
        if fixed is None:
            fixed = self._fixed[key] = FixedOsqp(key[0], p, self.settings)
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
        info = result.info
        iterations, solve_time = int(info.iter), float(info.solve_time)
        at_limit = info.status_val in _AT_LIMIT
        exact = info.status_val == osqp.SolverStatus.OSQP_SOLVED and info.status_polish != POLISH_FAILED
        if exact or not self.fallback:
            solved = info.status_val in (osqp.SolverStatus.OSQP_SOLVED,
                                         osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
            return Solution(result.x, solved, info.status, iterations, solve_time, "osqp", False,
                            at_limit)
        x, exitflag, daqp_iterations, daqp_time, lam = solve_daqp(p, q, g, lower, upper)
        solved = exitflag in DAQP_OPTIMAL
        if solved:
            fixed.warm_start(x, lam)
        return Solution(x, solved, f"daqp exitflag {exitflag}",
                        iterations + daqp_iterations, solve_time + daqp_time, "daqp", True, at_limit)


def make_backend(name: str) -> Backend:
    if name == "osqp":
        return OsqpBackend()
    if name == "daqp":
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

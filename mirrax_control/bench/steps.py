"""The timed variants, run interleaved on the same problems.

- step_osqp / step_daqp: Controller.step as the nodes call it (assembly + solve + checks), with
  the configured backend osqp or daqp.
- raw_osqp: the floor under the step: persistent OSQP objects with the controller's fixed dense
  patterns (one per capacity, as solvers.OsqpBackend) and settings; it times
  update(q, Px, Ax, l, u) + solve() on data precomputed with Controller.assemble, and solve()
  alone.
- naive: the QP as a straightforward implementation builds it: every robot circle and obstacle
  pair a row (no culling; the same solution), dense matrices handed to a fresh OSQP object each
  step (csc_matrix, setup + solve, no warm start).
"""
from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

from mirrax_control.bench.fields import Problem
from mirrax_control.controller import QP, Controller
from mirrax_control.solvers import INF, P_INDEX, SETTINGS, FixedOsqp, OsqpBackend

WARMUP = 20  # untimed steps before timing


@dataclass(frozen=True)
class Sample:
    seconds: dict[str, float]  # timing name -> duration (s)
    u: np.ndarray | None       # the command, where the variant computes one
    ok: bool = True            # Controller.step's status.ok
    rows: int = 0              # rows of the step's QP
    iterations: int = 0        # solver iterations of the step


class ControllerStep:
    """Controller.step; also the solver calls' wall time inside the step, and the step's CPU
    time (thread_time: without the time other processes held the CPU)."""

    def __init__(self, name: str, controller: Controller) -> None:
        self.name, self.controller = name, controller

    def prepare(self, problems: Sequence[Problem]) -> None:
        """Untimed: the problem with the most rows (the OSQP capacity reaches its final size),
        then a few to warm up."""
        rows = [len(self.controller.assemble(p.q, p.q_goal, p.obstacles)[1].lower) for p in problems]
        for p in [problems[int(np.argmax(rows))], *problems[:WARMUP]]:
            self.controller.step(p.q, p.q_goal, p.obstacles)
        self._problems = problems

    def run(self, i: int) -> Sample:
        p = self._problems[i]
        cpu, start = time.thread_time(), time.perf_counter()  # the wall window excludes thread_time
        result = self.controller.step(p.q, p.q_goal, p.obstacles)
        elapsed, cpu = time.perf_counter() - start, time.thread_time() - cpu
        status = result.status
        return Sample({self.name: elapsed, self.name + "_cpu": cpu,
                       self.name + "_solver_call": status.solver_time},
                      result.u, status.ok, len(status.labels), status.iterations)


def padded(qp: QP, capacity: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Px, Ax (column-major, capacity rows), l, u of a QP in the fixed dense pattern."""
    m = len(qp.lower)
    a = np.zeros((capacity, len(qp.p)))
    a[:m] = qp.g
    lower, upper = np.full(capacity, -INF), np.full(capacity, INF)
    lower[:m], upper[:m] = np.clip(qp.lower, -INF, INF), np.clip(qp.upper, -INF, INF)
    return qp.p[P_INDEX[len(qp.p)]], a.ravel(order="F"), lower, upper


class RawOsqp:
    """update + solve of a persistent OSQP object, on precomputed data."""

    name = "raw_osqp_solve"

    def __init__(self, controller: Controller) -> None:
        self.controller = controller  # assembles the problems

    def prepare(self, problems: Sequence[Problem]) -> None:
        qps = [self.controller.assemble(p.q, p.q_goal, p.obstacles)[1] for p in problems]
        self._solvers: dict[int, osqp.OSQP] = {}
        self._data = []
        for qp in qps:
            capacity = OsqpBackend.capacity_for(len(qp.lower))
            if capacity not in self._solvers:  # the controller's pattern and settings (one size of x)
                self._solvers[capacity] = FixedOsqp(capacity, qp.p, SETTINGS).solver
            self._data.append((self._solvers[capacity], qp.q, *padded(qp, capacity)))

    def run(self, i: int) -> Sample:
        solver, q, px, ax, lower, upper = self._data[i]
        start = time.perf_counter()
        solver.update(q=q, Px=px, Ax=ax, l=lower, u=upper)
        updated = time.perf_counter()
        solver.solve(raise_error=False)
        end = time.perf_counter()
        return Sample({self.name: end - start, "raw_osqp_solve_only": end - updated}, None)


class Naive:
    """Assemble, then a fresh OSQP object from csc_matrix of the dense matrices every step; on the
    first `limit` problems only (a reference, tens of ms a step)."""

    name = "naive"

    def __init__(self, controller: Controller, limit: int) -> None:
        self.limit = limit
        self.controller = Controller(controller.model, controller.params.replace(cull_obstacles=False))
        self._settings = {**SETTINGS, "warm_starting": False}

    def prepare(self, problems: Sequence[Problem]) -> None:
        self._problems = problems

    def run(self, i: int) -> Sample:
        p = self._problems[i]
        start = time.perf_counter()
        state, qp = self.controller.assemble(p.q, p.q_goal, p.obstacles)
        solver = osqp.OSQP()
        solver.setup(sp.csc_matrix(np.triu(qp.p)), qp.q, sp.csc_matrix(qp.g),
                     np.clip(qp.lower, -INF, INF), np.clip(qp.upper, -INF, INF), **self._settings)
        result = solver.solve(raise_error=False)
        u = state.a @ result.x[:5]  # x = (v, t) with balance on
        return Sample({self.name: time.perf_counter() - start}, u)


Variant = ControllerStep | RawOsqp | Naive


def run_interleaved(variants: Sequence[Variant], problems: Sequence[Problem], seed: int = 0
                    ) -> tuple[dict[str, list[float]], dict[str, list[Sample]]]:
    """Every variant on every problem, problem by problem, in a seeded random order each time:
    slow drift of the machine cancels, and each variant follows each other equally often (a
    rotation would keep one successor per variant, whose caches it inherits). Durations by
    timing name and the samples by variant name."""
    for variant in variants:
        variant.prepare(problems)
    seconds: dict[str, list[float]] = {}
    samples: dict[str, list[Sample]] = {v.name: [] for v in variants}
    rng = np.random.default_rng(seed)
    for i in range(len(problems)):
        for k in rng.permutation(len(variants)):
            variant = variants[k]
            if i >= getattr(variant, "limit", len(problems)):
                continue
            sample = variant.run(i)
            samples[variant.name].append(sample)
            for name, value in sample.seconds.items():
                seconds.setdefault(name, []).append(value)
    return seconds, samples

"""mirrax-bench --contact: closed-loop runs of the seeded contact scenarios (sim/tasks.py), where
the robot spends most of its time pressed against obstacles, for every backend side by side.

Each variant drives its own closed loop (q += dt q_dot, as mirrax-sim) on the same scenarios
under both balance models; every Controller.step is timed. A variant is a backend as configured
(`daqp`, `osqp`: OSQP bounded by solvers.OSQP_TIME_LIMIT, DAQP as its fallback) or OSQP alone
(`osqp_alone`, no fallback: what OSQP does by itself). Per variant: step median / p99 / max,
the share of steps whose first solver stopped at its iteration or time limit, fallbacks, failed
steps (the safe command), constraint violations at the samples (sim/verify.py's tolerance), and,
where OSQP answered itself, the largest |u - u_daqp| against DAQP on the same QP.

Every step's wall time is printed beside its thread CPU time (time.thread_time), and around
every step the thread's involuntary context switches and page faults (getrusage RUSAGE_THREAD)
and its time waiting on the run queue (/proc/thread-self/schedstat): a step is `preempted` when
the OS took the core from it during the step (a switch, or run-queue wait). The bench is one
thread (numpy's and scipy's OpenBLAS workers idle: the QPs are 7 x 7) and the variants run one
after another, so the measured step competes with nothing of ours. A page fault can cost far
more than its guest-side work on this VM (freed memory is reported to the host, and a page
touched again is faulted in by the host while the step's CPU clock runs). Every step counts in
the statistics, preempted, faulting or not.
"""
from __future__ import annotations

import dataclasses
import os
import resource
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mirrax_control.bench import timing
from mirrax_control.controller import Controller, wrap_angle
from mirrax_control.kinematics import evaluate
from mirrax_control.model import RobotModel
from mirrax_control.params import BALANCE_MODELS, ControllerParams
from mirrax_control.sim import tasks
from mirrax_control.sim.scenario import Scenario, load_setup
from mirrax_control.sim.simulator import Schedule, measure
from mirrax_control.sim.verify import TOLERANCE
from mirrax_control.solvers import OsqpBackend

VARIANTS = ("daqp", "osqp", "osqp_alone")
# Scenarios per balance model; the OSQP variants (up to OSQP_TIME_LIMIT a step, most steps in
# contact) on the first osqp_runs of them (the kinds in turn), the default on all.
FULL = {"runs": 40, "osqp_runs": 8, "duration": tasks.DURATION}
QUICK = {"runs": 4, "osqp_runs": 4, "duration": 30.0}


def make_controller(variant: str, model: RobotModel, params: ControllerParams,
                    balance_model: str) -> Controller:
    """The controller with the variant's backend."""
    backend = "osqp" if variant == "osqp_alone" else variant
    params = params.replace(backend=backend, balance_model=balance_model)
    return Controller(model, params, OsqpBackend(fallback=False) if variant == "osqp_alone" else None)


@dataclass
class Tally:
    """One variant over all its runs."""

    seconds: list[float] = field(default_factory=list)   # every step's wall time
    cpu: list[float] = field(default_factory=list)       # and its thread CPU time
    steps: int = 0
    at_limit: int = 0
    fallbacks: int = 0
    failed: int = 0
    violations: int = 0          # samples with a constraint violated beyond TOLERANCE
    worst: dict[str, float] = field(default_factory=lambda: {"h_balance": -np.inf, "clearance": np.inf,
                                                             "joint_excess": 0.0, "velocity_ratio": 0.0})
    compared: int = 0            # steps OSQP answered itself, compared with DAQP
    max_du: float = 0.0
    iterations: list[int] = field(default_factory=list)
    contact_steps: int = 0       # steps within CONTACT of an obstacle
    switches: list[int] = field(default_factory=list)  # involuntary context switches in the step
    waits: list[float] = field(default_factory=list)   # its time on the run queue (s)
    faults: list[int] = field(default_factory=list)    # its page faults (minor and major)

    def report(self) -> dict[str, Any]:
        s = timing.summary(self.seconds)
        it = np.asarray(self.iterations)
        cpu = {f"cpu_{k}": v for k, v in timing.summary(self.cpu).items() if k != "n"}
        return {**s, **cpu, **self._preemption(), "steps": self.steps, "at_limit": self.at_limit,
                "at_limit_share": self.at_limit / max(self.steps, 1), "fallbacks": self.fallbacks,
                "failed_steps": self.failed, "violations": self.violations,
                "worst": {k: float(v) for k, v in self.worst.items()},
                "iterations_median": float(np.median(it)) if len(it) else 0.0,
                "iterations_max": int(it.max()) if len(it) else 0,
                "compared_with_daqp": self.compared, "max_abs_du_vs_daqp": self.max_du,
                "contact_share": self.contact_steps / max(self.steps, 1)}

    def _preemption(self) -> dict[str, Any]:
        """Steps preempted and faulting, the slowest step's CPU time, switches, wait and faults,
        the slowest step in CPU time with its faults, and the slowest steps neither preempted
        nor faulting (wall, CPU)."""
        wall, cpu = np.asarray(self.seconds), np.asarray(self.cpu)
        switches, waits = np.asarray(self.switches, dtype=int), np.asarray(self.waits)
        faults = np.asarray(self.faults, dtype=int)
        if not len(wall) or len(switches) != len(wall):
            return {"preempted": 0, "faulting": 0, "slowest": {}, "max_calm_ms": float("nan"),
                    "cpu_max_calm_ms": float("nan")}
        preempted = (switches > 0) | (waits > 0.0)
        calm = ~preempted & (faults == 0)
        k, c = int(np.argmax(wall)), int(np.argmax(cpu))
        return {"preempted": int(preempted.sum()), "faulting": int((faults > 0).sum()),
                "slowest": {"wall_ms": 1e3 * float(wall[k]), "cpu_ms": 1e3 * float(cpu[k]),
                            "switches": int(switches[k]), "wait_ms": 1e3 * float(waits[k]),
                            "faults": int(faults[k]), "cpu_slowest_faults": int(faults[c])},
                "max_calm_ms": 1e3 * float(wall[calm].max()) if calm.any() else float("nan"),
                "cpu_max_calm_ms": 1e3 * float(cpu[calm].max()) if calm.any() else float("nan")}


CONTACT = 0.01  # m: a step counts as in contact when the clearance is below this


class ThreadCounters:
    """The thread's involuntary context switches, run-queue wait (s) and page faults so far."""

    def __init__(self) -> None:
        try:
            self._fd: int | None = os.open("/proc/thread-self/schedstat", os.O_RDONLY)
        except OSError:  # not Linux, or no schedstats: switches only
            self._fd = None

    def __call__(self) -> tuple[int, float, int]:
        wait = int(os.pread(self._fd, 64, 0).split()[1]) * 1e-9 if self._fd is not None else 0.0
        usage = resource.getrusage(resource.RUSAGE_THREAD)
        return usage.ru_nivcsw, wait, usage.ru_minflt + usage.ru_majflt

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)


def closed_loop(controller: Controller, scenario: Scenario, tally: Tally,
                reference: Controller | None = None) -> None:
    """One run: every step timed and checked; with `reference` (DAQP), the commands of steps the
    backend answered with OSQP itself are compared with the reference's on the same input."""
    model, params = controller.model, controller.params
    schedule = Schedule(scenario)
    obstacles, walls = scenario.obstacles, scenario.walls if len(scenario.walls) else None
    q = scenario.start.astype(float).copy()
    held = measure(model, params, evaluate(model, q), obstacles, walls)  # what held at the start
    limit = np.array([params.u_lim])
    counters = ThreadCounters()
    for k in range(round(scenario.duration / params.dt)):
        goal = schedule.goal(k * params.dt, q)
        switches, wait, faults = counters()
        cpu, start = time.thread_time(), time.perf_counter()  # the wall window excludes thread_time
        result = controller.step(q, goal, obstacles, walls)
        end = time.perf_counter()
        tally.cpu.append(time.thread_time() - cpu)
        tally.seconds.append(end - start)
        switches_after, wait_after, faults_after = counters()
        tally.switches.append(switches_after - switches)
        tally.waits.append(wait_after - wait)
        tally.faults.append(faults_after - faults)
        status = result.status
        tally.steps += 1
        tally.at_limit += status.at_limit
        tally.fallbacks += status.fallback
        tally.failed += not status.ok
        tally.iterations.append(status.iterations)
        if reference is not None and status.solver_status == "solved":  # OSQP's own exact answer
            exact = reference.step(q, goal, obstacles, walls)
            if exact.status.ok:
                tally.compared += 1
                tally.max_du = max(tally.max_du, float(np.max(np.abs(result.u - exact.u))))
        now = measure(model, params, result.state, obstacles, walls)
        ratio = float(np.max(np.abs(result.u) / limit))
        tally.contact_steps += now.clearance < CONTACT
        bad = ((held.h_balance <= 0.0 and now.h_balance > TOLERANCE)
               or (held.clearance >= 0.0 and now.clearance < -TOLERANCE)
               or (held.joint_excess == 0.0 and now.joint_excess > TOLERANCE) or ratio > 1.0 + TOLERANCE)
        tally.violations += bad
        w = tally.worst
        w["h_balance"] = max(w["h_balance"], now.h_balance)
        w["clearance"] = min(w["clearance"], now.clearance)
        w["joint_excess"] = max(w["joint_excess"], now.joint_excess)
        w["velocity_ratio"] = max(w["velocity_ratio"], ratio)
        q = q + params.dt * result.q_dot
        q[2] = wrap_angle(q[2])
    counters.close()


def benchmark(runs: int, duration: float, variants: Sequence[str] = VARIANTS, seed: int = 0,
              progress: Callable[[str], None] | None = None, config: str | None = None,
              osqp_runs: int | None = None) -> dict[str, Any]:
    """The variants on `runs` scenarios (sim.tasks.suite) under each balance model, those but
    daqp on the first `osqp_runs` (default: all); config: a parameter file over the packaged one."""
    for name in variants:
        if name not in VARIANTS:
            raise ValueError(f"--backends: expected names from {', '.join(VARIANTS)}, got {name!r}")
    scenarios = [dataclasses.replace(s, robot=Path(config).resolve()) if config else s
                 for s in tasks.suite(runs, seed, duration)]
    model, params = load_setup(scenarios[0])  # the packaged config (and config): no overrides
    osqp_runs = runs if osqp_runs is None else min(osqp_runs, runs)
    tallies = {name: Tally() for name in variants}
    for i, scenario in enumerate(scenarios):
        for balance_model in BALANCE_MODELS:
            reference = make_controller("daqp", model, params, balance_model)
            for name in variants:  # the variants of one run back to back: the same machine state
                if name != "daqp" and i >= osqp_runs:
                    continue
                compare = reference if name != "daqp" else None
                closed_loop(make_controller(name, model, params, balance_model), scenario,
                            tallies[name], compare)
        if progress is not None:
            progress(f"contact: {i + 1}/{len(scenarios)} scenarios ({scenario.name})")
    return {"variants": {name: t.report() for name, t in tallies.items()},
            "settings": {"runs": runs, "osqp_runs": osqp_runs, "duration": duration, "seed": seed,
                         "balance_models": list(BALANCE_MODELS), "variants": list(variants),
                         "kinds": list(tasks.KINDS), "tolerance": TOLERANCE,
                         "steps_per_run": round(duration / 0.05)}}


def format_report(report: dict[str, Any]) -> str:
    s = report["settings"]
    lines = [(f"contact: {s['runs']} scenarios ({s['osqp_runs']} for the OSQP variants) x "
              f"{len(s['balance_models'])} balance models x {s['duration']:.0f} s "
              f"({', '.join(s['kinds'])}), seed {s['seed']}; step wall (cpu) ms; max|du|: OSQP's "
              "own answers against DAQP's"),
             (f"{'variant':<12}{'steps':>9}{'median':>15}{'p99':>15}{'max':>15}{'at_limit':>10}"
              f"{'fallbacks':>10}{'failed':>8}{'violations':>11}{'max|du|':>10}{'contact':>9}")]
    for name, v in report["variants"].items():
        du = f"{v['max_abs_du_vs_daqp']:.1e}" if v["compared_with_daqp"] else "-"
        times = "".join(format(f"{v[k]:.2f} ({v['cpu_' + k]:.2f})", ">15")
                        for k in ("median_ms", "p99_ms", "max_ms"))
        lines.append(f"{name:<12}{v['steps']:>9}{times}{100 * v['at_limit_share']:>9.2f}%{v['fallbacks']:>10}"
                     f"{v['failed_steps']:>8}{v['violations']:>11}{du:>10}{100 * v['contact_share']:>8.0f}%")
    for name, v in report["variants"].items():
        slow = v["slowest"]
        if slow:
            lines.append(f"{name}: {v['preempted']} steps preempted (a context switch or run-queue wait "
                         f"in the step), {v['faulting']} with a page fault; the slowest {slow['wall_ms']:.2f} ms "
                         f"wall ({slow['cpu_ms']:.2f} cpu, {slow['switches']} switches, {slow['wait_ms']:.2f} ms "
                         f"waiting, {slow['faults']} faults); the slowest in cpu had {slow['cpu_slowest_faults']} "
                         f"faults; neither preempted nor faulting: max {v['max_calm_ms']:.2f} ms wall "
                         f"({v['cpu_max_calm_ms']:.2f} cpu)")
    return "\n".join(lines)


def stderr_progress(message: str) -> None:
    print(message, file=sys.stderr, flush=True)

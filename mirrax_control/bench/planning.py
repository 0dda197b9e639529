"""mirrax-bench --planning: the planner on a seeded set of feasible tasks (planning/tasks.py),
and the same tasks run with the planner and with the local controller alone, side by side.

Per task: reached within the task's duration (summary's reached rule), constraint violations
(samples with h_b > 0, clearance < 0 or a leg outside its limits), failed steps (the safe
command), plan time. Planning time over the set: median, p99, max, and success.

The planner's limits run on validity checks, not on the wall clock (CHECKS_PER_SECOND, unless the
settings give a rate of their own): the task set, the plans and the runs are the same on a loaded
machine as on an idle one, and the wall time printed is what that search took here.
"""
from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np

from mirrax_control.model import RobotModel
from mirrax_control.params import ControllerParams
from mirrax_control.planning.settings import PlanningSettings
from mirrax_control.planning.tasks import KINDS, Task, feasible_tasks
from mirrax_control.sim.planned import simulate_planned
from mirrax_control.sim.simulator import SimResult, simulate
from mirrax_control.sim.summary import summarize
from mirrax_control.solvers import quiet_solver

VIOLATION = 1e-9  # m or rad beyond a hard constraint that counts as a violation
CHECKS_PER_SECOND = 2500.0  # validity checks per CPU second of one core of this machine (README)


def violations(result: SimResult) -> int:
    """Samples where some hard constraint does not hold."""
    bad = (result.h_balance > VIOLATION) | (result.clearance < -VIOLATION) | (result.joint_excess > VIOLATION)
    return int(np.count_nonzero(bad))


def run_task(task: Task, model: RobotModel, params: ControllerParams,
             settings: PlanningSettings | None) -> dict[str, Any]:
    """One task with the planner (settings) or the local controller alone (None)."""
    with quiet_solver():
        result = (simulate(task.scenario, model, params) if settings is None
                  else simulate_planned(task.scenario, model, params, settings))
    summary = summarize(result)
    return {"reached": summary["reached"], "time_to_reach": summary["time_to_reach"],
            "violations": violations(result), "failed_steps": summary["solver_failures"],
            "min_clearance": summary["min_clearance"], "max_h_balance": summary["max_h_balance"],
            "plan_time": summary["plan_time"], "replans": summary["replans"],
            "waypoints": summary["waypoints"], "planner_state": summary["planner_state"]}


def percentiles(values: list[float]) -> dict[str, float]:
    if not values:
        return {"median": math.nan, "p99": math.nan, "max": math.nan}
    p50, p99 = np.percentile(values, [50.0, 99.0])
    return {"median": float(p50), "p99": float(p99), "max": float(max(values))}


def benchmark(model: RobotModel, params: ControllerParams, settings: PlanningSettings, tasks: int,
              seed: int, simulate_runs: bool = True, report=print) -> dict[str, Any]:
    """The JSON-ready planning benchmark: the task set, planning times, and (simulate_runs) the
    closed-loop runs with and without the planner."""
    if settings.checks_per_second == 0.0:
        settings = settings.replace(checks_per_second=CHECKS_PER_SECOND)
    t0 = time.perf_counter()
    found = feasible_tasks(tasks, seed, model, params, settings)
    report(f"planning: {len(found)} feasible tasks in {time.perf_counter() - t0:.1f} s "
           f"(seed {seed}; kinds {', '.join(KINDS)})")
    from mirrax_control.planning.planner import Planner
    from mirrax_control.planning.validity import CircleWorld

    planner = Planner(model, params, settings)
    times, ok = [], 0
    for task in found:  # the online planner's settings (time limit), on every task once more
        plan = planner.plan(task.scenario.start, task.scenario.setpoints[-1].q,
                            CircleWorld(task.scenario.obstacles))
        times.append(plan.plan_time)
        ok += plan.ok
    out: dict[str, Any] = {"tasks": len(found), "seed": seed, "settings": dataclasses.asdict(settings),
                           "plan_time": percentiles(times),
                           "plan_success": ok / len(found) if found else math.nan, "runs": []}
    if not simulate_runs:
        return out
    for task in found:
        row = {"name": task.scenario.name, "kind": task.kind,
               "planner": run_task(task, model, params, settings),
               "local": run_task(task, model, params, None)}
        out["runs"].append(row)
        p, loc = row["planner"], row["local"]
        report(f"  {task.scenario.name:12s} planner {'reached' if p['reached'] else 'NOT reached':12s}"
               f" {_time(p['time_to_reach'])}  viol {p['violations']}  failed {p['failed_steps']}  "
               f"replans {p['replans']}  | local {'reached' if loc['reached'] else 'NOT reached':12s} "
               f"{_time(loc['time_to_reach'])}")
    out["by_kind"] = {kind: _tally([r for r in out["runs"] if r["kind"] == kind]) for kind in KINDS}
    out["total"] = _tally(out["runs"])
    return out


def _tally(rows: list[dict[str, Any]]) -> dict[str, Any]:
    def side(name: str) -> dict[str, Any]:
        runs = [r[name] for r in rows]
        return {"reached": sum(r["reached"] for r in runs), "violations": sum(r["violations"] for r in runs),
                "failed_steps": sum(r["failed_steps"] for r in runs)}
    return {"tasks": len(rows), "planner": side("planner"), "local": side("local")}


def _time(t: float | None) -> str:
    return f"{t:6.1f} s" if t is not None else "     - "


def times(out: dict[str, Any]) -> str:
    t = out["plan_time"]
    return (f"Planning time over the {out['tasks']} tasks: median {t['median']:.3f} s, p99 "
            f"{t['p99']:.3f} s, max {t['max']:.3f} s; success {100 * out['plan_success']:.0f} %.")


def table(out: dict[str, Any]) -> str:
    """The README table: reached per kind, with the planner and the local controller alone."""
    lines = ["| tasks | with the planner: reached | violations | failed steps | local controller alone: reached |",
             "| --- | --- | --- | --- | --- |"]
    for kind, tally in [*out["by_kind"].items(), ("all", out["total"])]:
        p, loc = tally["planner"], tally["local"]
        lines.append(f"| {kind} ({tally['tasks']}) | {p['reached']}/{tally['tasks']} | {p['violations']} | "
                     f"{p['failed_steps']} | {loc['reached']}/{tally['tasks']} |")
    lines.append("\n" + times(out))
    return "\n".join(lines)

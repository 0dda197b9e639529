"""One contact step repeated: how much of a step's time is the platform's.

`mirrax-bench --jitter N` drives the default controller into contact
with a wall scenario (sim/tasks.py), then repeats the same Controller.step (same q, goal and
obstacles: the same QP, the same DAQP iterations, no allocation growth) N times, each timed in
wall and thread CPU time with the thread's involuntary switches, run-queue wait and page faults
(contact.ThreadCounters), and the machine's steal time over the run (/proc/stat). The work is
identical every call, so the spread of its time, wall or CPU, is the machine's, not the step's:
run-queue waits are other processes on the core; wall above CPU without a wait is time the
hypervisor took (steal); CPU far above the median without a switch is time the vCPU stood still
while the thread's clock ran.
"""
from __future__ import annotations

import time
from typing import Any

import numpy as np

from mirrax_control.bench import timing
from mirrax_control.bench.contact import ThreadCounters
from mirrax_control.controller import Controller
from mirrax_control.sim import tasks
from mirrax_control.sim.scenario import load_setup
from mirrax_control.solvers import quiet_solver

APPROACH = 60  # steps of the closed loop first: the robot is then pressed against the wall


def steal_seconds() -> float:
    """The machine's steal time so far (s; 0 where /proc/stat has none)."""
    try:
        with open("/proc/stat") as f:
            fields = f.readline().split()
    except OSError:
        return 0.0
    return int(fields[8]) / 100.0 if len(fields) > 8 else 0.0  # USER_HZ ticks


def repeat_step(steps: int) -> dict[str, Any]:
    scenario = tasks.generate("wall", 0)
    model, params = load_setup(scenario)
    controller = Controller(model, params)
    q, goal = scenario.start.astype(float), scenario.setpoints[0].q
    with quiet_solver():
        for _ in range(APPROACH):
            q = q + params.dt * controller.step(q, goal, scenario.obstacles).q_dot
        counters = ThreadCounters()
        rows = np.zeros((steps, 6))  # wall, cpu, switches, wait, faults, iterations
        steal, start = steal_seconds(), time.perf_counter()
        for k in range(steps):
            switches, wait, faults = counters()
            cpu, begin = time.thread_time(), time.perf_counter()
            result = controller.step(q, goal, scenario.obstacles)
            end = time.perf_counter()
            rows[k, 1] = time.thread_time() - cpu
            rows[k, 0] = end - begin
            after = counters()
            rows[k, 2:5] = after[0] - switches, after[1] - wait, after[2] - faults
            rows[k, 5] = result.status.iterations
        counters.close()
    wall, cpu, switches, waits, faults, iterations = rows.T
    preempted = (switches > 0) | (waits > 0)
    calm = ~preempted & (faults == 0)
    return {"steps": steps, "seconds": time.perf_counter() - start, "steal_s": steal_seconds() - steal,
            "iterations": sorted(set(iterations.astype(int).tolist())),
            "wall": timing.summary(wall), "cpu": timing.summary(cpu),
            "preempted": int(preempted.sum()), "faulting": int((faults > 0).sum()),
            "calm_wall_max_ms": 1e3 * float(wall[calm].max()) if calm.any() else float("nan"),
            "calm_cpu_max_ms": 1e3 * float(cpu[calm].max()) if calm.any() else float("nan"),
            "stolen_steps": int((calm & (wall - cpu > 1e-3)).sum()),  # wall > cpu + 1 ms, no wait
            **{key: [{"wall_ms": 1e3 * wall[k], "cpu_ms": 1e3 * cpu[k], "switches": int(switches[k]),
                      "wait_ms": 1e3 * waits[k], "faults": int(faults[k])}
                     for k in np.argsort(order)[::-1][:3].tolist()]
               for key, order in (("slowest", wall), ("slowest_cpu", cpu))}}


def format_report(r: dict[str, Any]) -> str:
    w, c = r["wall"], r["cpu"]
    lines = [(f"{r['steps']} identical contact steps in {r['seconds']:.1f} s (DAQP iterations "
             f"{r['iterations']}); machine steal {r['steal_s']:.2f} core-s over the run"),
             (f"wall median / p99 / max {w['median_ms']:.3f} / {w['p99_ms']:.3f} / {w['max_ms']:.2f} ms; "
             f"cpu {c['median_ms']:.3f} / {c['p99_ms']:.3f} / {c['max_ms']:.2f} ms"),
             (f"preempted {r['preempted']}, faulting {r['faulting']}; neither: max {r['calm_wall_max_ms']:.2f} "
             f"ms wall, {r['calm_cpu_max_ms']:.2f} ms cpu; {r['stolen_steps']} of them > 1 ms above their cpu")]
    for key in ("slowest", "slowest_cpu"):
        lines += [f"  {key}: {s['wall_ms']:.2f} ms wall, {s['cpu_ms']:.2f} cpu, {s['switches']} switches, "
                  f"{s['wait_ms']:.2f} ms waiting, {s['faults']} faults" for s in r[key]]
    return "\n".join(lines)

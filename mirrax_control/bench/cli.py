"""mirrax-bench: time the control step, the raw OSQP solve under it, a naive rebuild-every-step
reference and the daqp backend on the same seeded problems, then the closed loop in contact for
every backend (--contact: that part alone); optionally the ROS loop (--ros).

Prints a table (median, p99, max in ms) and, with --json, writes every number to a file.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from mirrax_control.bench import contact, fields, memory, steps, timing
from mirrax_control.controller import Controller
from mirrax_control.model import RobotModel, load_model
from mirrax_control.params import ControllerParams, load_params
from mirrax_control.solvers import quiet_solver

COUNTS = (0, 10, 50, 200, 1000)
FULL = {"samples": 1000, "memory_steps": 100_000, "duration": 120.0, "wall_samples": 40, "world_steps": 600}
QUICK = {"samples": 100, "memory_steps": 10_000, "duration": 15.0, "wall_samples": 10, "world_steps": 200}
MEMORY_OBSTACLES = 50
SEGMENT = 40  # closed-loop steps from each problem's state (2 s at 20 Hz)


def machine() -> dict[str, Any]:
    cpu = ""
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), "")
    except OSError:
        pass
    versions = {}
    for package in ("numpy", "scipy", "osqp", "daqp"):
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = None
    return {"nproc": os.cpu_count(), "cpu": cpu or platform.processor(),
            "python": platform.python_version(), "platform": platform.platform(),
            "loadavg_1min": os.getloadavg()[0], **versions}  # load: other work during the run


def field_report(samples: dict[str, list[steps.Sample]]) -> tuple[dict[str, Any], float]:
    """Rows, iterations and failures of the field, and max |u_daqp - u_osqp| where both are ok."""
    osqp_runs, daqp_runs = samples["step_osqp"], samples["step_daqp"]
    both = [(a.u, b.u) for a, b in zip(osqp_runs, daqp_runs) if a.ok and b.ok]
    diff = max((float(np.max(np.abs(a - b))) for a, b in both), default=0.0)
    rows = [s.rows for s in osqp_runs]
    return {"rows_median": float(np.median(rows)), "rows_max": int(max(rows)),
            "osqp_iterations_median": float(np.median([s.iterations for s in osqp_runs])),
            "osqp_iterations_max": int(max(s.iterations for s in osqp_runs)),
            "not_ok_osqp": sum(not s.ok for s in osqp_runs),
            "not_ok_daqp": sum(not s.ok for s in daqp_runs),
            "ok_mismatch": sum(a.ok != b.ok for a, b in zip(osqp_runs, daqp_runs))}, diff


NAIVE_MAX_OBSTACLES = 50  # beyond, the naive n_c x n_o rows (2 200 at 200) take ~0.2 s a step


def benchmark(model: RobotModel, params: ControllerParams, counts: Sequence[int], samples: int,
              memory_steps: int, seed: int = 0) -> dict[str, Any]:
    """The whole core benchmark as one JSON-ready dict."""
    problems = fields.problems(model, params, tuple(counts), samples, seed)
    results: dict[str, dict[str, dict[str, float]]] = {}
    report: dict[str, Any] = {"results": results, "fields": {}, "daqp_max_abs_diff": {}}
    for n in counts:
        osqp_controller = Controller(model, params.replace(backend="osqp"))
        variants = [steps.ControllerStep("step_osqp", osqp_controller),
                    steps.RawOsqp(osqp_controller),
                    steps.ControllerStep("step_daqp", Controller(model, params.replace(backend="daqp")))]
        if n <= NAIVE_MAX_OBSTACLES:
            variants.append(steps.Naive(osqp_controller, max(samples // 5, 20)))
        seconds, by_variant = steps.run_interleaved(variants, problems[n], seed)
        for name, values in seconds.items():
            results.setdefault(name, {})[str(n)] = timing.summary(values)
        report["fields"][str(n)], report["daqp_max_abs_diff"][str(n)] = field_report(by_variant)
    report["ratios"] = ratios(results)
    loop = problems[MEMORY_OBSTACLES if MEMORY_OBSTACLES in problems else counts[-1]]
    report["memory"], durations = memory_growth(model, params, loop, memory_steps)
    results["step_osqp_closed_loop"] = {str(len(loop[0].obstacles)): timing.summary(durations)}
    report["machine"] = machine()
    report["settings"] = {"counts": list(counts), "samples": samples, "seed": seed,
                          "memory_steps": memory_steps}
    return report


def ratios(results: dict[str, dict[str, dict[str, float]]]) -> dict[str, float]:
    """The issue's targets: naive / step and step / raw solve (medians at 50 obstacles), step p99
    at 50 as a fraction of the 50 ms period, step at 1000 / step at 10 obstacles."""
    step, out = results["step_osqp"], {}
    if "50" in step:
        out["naive_over_step_50"] = timing.ratio(results["naive"]["50"], step["50"])
        out["step_over_solve_50"] = timing.ratio(step["50"], results["raw_osqp_solve"]["50"])
        out["step_p99_50_over_period"] = step["50"]["p99_ms"] / 50.0
    if "1000" in step and "10" in step:
        out["step_1000_over_step_10"] = timing.ratio(step["1000"], step["10"])
    return out


def memory_growth(model: RobotModel, params: ControllerParams, problems: Sequence[fields.Problem],
                  steps_count: int) -> tuple[dict[str, float], np.ndarray]:
    """Memory over closed-loop runs as the nodes make them: from each problem's state towards its
    goal for SEGMENT steps (q += dt q_dot), then the next. Also the steps' durations."""
    controller = Controller(model, params)
    q = problems[0].q

    def step(i: int) -> float:
        nonlocal q
        p = problems[(i // SEGMENT) % len(problems)]
        if i % SEGMENT == 0:
            q = p.q
        start = time.perf_counter()
        result = controller.step(q, p.q_goal, p.obstacles)
        elapsed = time.perf_counter() - start
        q = q + params.dt * result.q_dot
        return elapsed

    report, durations = memory.growth(step, steps_count)
    return {"obstacles": len(problems[0].obstacles), **report}, durations


def format_report(report: dict[str, Any]) -> str:
    lines = [f"{'variant':<26}{'obstacles':>10}{'median_ms':>11}{'p99_ms':>9}{'max_ms':>9}"]
    for name, by_count in report["results"].items():
        for n, s in by_count.items():
            lines.append(f"{name:<26}{n:>10}{s['median_ms']:>11.4f}{s['p99_ms']:>9.4f}{s['max_ms']:>9.3f}")
    lines.append("")
    lines.append(f"{'obstacles':>9}{'rows med/max':>14}{'osqp iter med/max':>19}{'not ok osqp/daqp':>18}"
                 f"{'max|du| daqp':>14}")
    for n, f in report["fields"].items():
        lines.append(f"{n:>9}{f['rows_median']:>9.0f}/{f['rows_max']:<4}"
                     f"{f['osqp_iterations_median']:>13.0f}/{f['osqp_iterations_max']:<5}"
                     f"{f['not_ok_osqp']:>12}/{f['not_ok_daqp']:<5}{report['daqp_max_abs_diff'][n]:>14.2e}")
    lines.append("")
    lines.extend(f"{k} = {v:.3f}" for k, v in report["ratios"].items())
    mem = report["memory"]
    lines.append(f"memory over {mem['steps']} steps ({mem['obstacles']} obstacles): RSS "
                 f"{mem['rss_before_kib']:.0f} -> {mem['rss_after_kib']:.0f} KiB, maxrss "
                 f"{mem['maxrss_before_kib']:.0f} -> {mem['maxrss_after_kib']:.0f} KiB, second half "
                 f"{mem['rss_growth_second_half_kib']:+.0f} KiB; tracemalloc "
                 f"{mem['traced_growth_kib']:+.1f} KiB over {mem['traced_steps']} steps")
    return "\n".join(lines)


def machine_line(m: dict[str, Any]) -> str:
    return (f"machine: {m['nproc']} CPUs, {m['cpu']}, Python {m['python']}, osqp {m['osqp']}, "
            f"daqp {m['daqp']}, numpy {m['numpy']}, load average {m['loadavg_1min']:.2f}")


def main(args: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="mirrax-bench", description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", metavar="OUT.json", help="write all results to this file")
    parser.add_argument("--quick", action="store_true", help="fewer samples and steps (~20 s)")
    parser.add_argument("--ros", action="store_true",
                        help="time the ROS loop (setpoint_node + mock_driver_node) instead")
    parser.add_argument("--world", action="store_true",
                        help="time walls (segments vs circles), a 400 x 400 map and 1080-beam scans instead")
    parser.add_argument("--planning", action="store_true",
                        help="the planner on a seeded set of feasible tasks, with and without it")
    parser.add_argument("--tasks", type=int, default=40, help="tasks with --planning (default 40)")
    parser.add_argument("--ros-noise", action="store_true",
                        help="true clearance and balance over ROS under pose noise, latency and "
                             "slip, margins on and off (bench/ros_noise.py; real time, ~1 h)")
    parser.add_argument("--noise-tasks", type=int, default=10, help="walls/clutter tasks with --ros-noise")
    parser.add_argument("--margins", choices=("both", "on", "off"), default="both",
                        help="with --ros-noise: runs with the margins on, off or both")
    parser.add_argument("--duration", type=float, help="seconds per rate with --ros "
                        f"(default {FULL['duration']:.0f}, {QUICK['duration']:.0f} with --quick)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random problems")
    parser.add_argument("--config", help="parameter file (default: the packaged config/mirrax.yaml)")
    parser.add_argument("--contact", action="store_true",
                        help="only the closed-loop contact runs (sim/tasks.py scenarios), every backend")
    parser.add_argument("--runs", type=int, help="contact scenarios per balance model (default "
                        f"{contact.FULL['runs']}, {contact.QUICK['runs']} with --quick)")
    parser.add_argument("--osqp-runs", type=int, help="of those, the ones the OSQP variants run "
                        f"(default {contact.FULL['osqp_runs']}, all with --quick)")
    parser.add_argument("--backends", default=",".join(contact.VARIANTS),
                        help="contact variants, comma-separated (default: all of them)")
    parser.add_argument("--jitter", type=int, metavar="STEPS",
                        help="instead: one contact step repeated STEPS times, timed (bench/jitter.py)")
    ns = parser.parse_args(args)
    size = QUICK if ns.quick else FULL
    contact_size = contact.QUICK if ns.quick else contact.FULL
    start, cpu_start = time.perf_counter(), time.process_time()
    if ns.ros_noise:
        from mirrax_control.bench import ros_noise

        modes = {"both": (True, False), "on": (True,), "off": (False,)}[ns.margins]
        report = ros_noise.benchmark(ns.noise_tasks, ns.seed, modes, Path(ns.json) if ns.json else None)
        text = ros_noise.table(report) + "\n" + ros_noise.summary(report)
    elif ns.ros:
        from mirrax_control.bench import ros_loop

        report = ros_loop.benchmark(ns.duration or size["duration"], ns.config)
        text = ros_loop.format_report(report)
    elif ns.jitter:
        from mirrax_control.bench import jitter

        report = jitter.repeat_step(ns.jitter)
        report["machine"] = machine()
        text = jitter.format_report(report) + "\n" + machine_line(report["machine"])
    elif ns.world:
        from mirrax_control.bench import world

        with quiet_solver():
            report = world.benchmark(load_model(ns.config), load_params(ns.config), size["wall_samples"],
                                     size["world_steps"], ns.seed)
        report["machine"] = machine()
        text = world.format_report(report)
    elif ns.planning:
        from mirrax_control.bench import planning
        from mirrax_control.planning.settings import load_settings

        report = planning.benchmark(load_model(ns.config), load_params(ns.config), load_settings(ns.config),
                                    ns.tasks, ns.seed, simulate_runs=not ns.quick)
        report["machine"] = machine()
        text = planning.table(report) if not ns.quick else planning.times(report)
    else:
        with quiet_solver():
            report = {} if ns.contact else benchmark(load_model(ns.config), load_params(ns.config),
                                                     COUNTS, size["samples"], size["memory_steps"], ns.seed)
            report["contact"] = contact.benchmark(
                ns.runs or contact_size["runs"], contact_size["duration"],
                [name for name in ns.backends.split(",") if name], ns.seed, contact.stderr_progress,
                ns.config, ns.osqp_runs or contact_size["osqp_runs"])
        report["machine"] = machine()
        text = "\n".join(([] if ns.contact else [format_report(report), ""])
                         + [contact.format_report(report["contact"]), machine_line(report["machine"])])
    report["wall_s"] = time.perf_counter() - start
    # Below ~0.95 (core benchmark) other processes took the CPU: p99 and max then measure them.
    report["cpu_share"] = (time.process_time() - cpu_start) / report["wall_s"]
    print(text)
    print(f"total {report['wall_s']:.1f} s, this process on the CPU {100 * report['cpu_share']:.0f} % of it")
    if ns.json:
        with open(ns.json, "w") as f:
            json.dump(report, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())

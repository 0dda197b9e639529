"""A ROS-free replica of `mirrax-bench --ros-noise`'s loop, faster than real time, to take the
margins apart: setpoint_node's step with its margins (nodes/margins.py) on a pose `latency`
(+ `extra_age`, what a busy machine adds) old with white noise on x, y and yaw, and the mock's
kinematics (nodes/mock_driver_node.true_rate: wheel slip, legs as stiff position servos), 10
substeps a period. Every substep's true pose is measured (clearance, h_b), and the margins'
terms (noise, curvature, slip) of every cycle are kept.

The leg command is the node's, phi_cmd = phi_measured + T u_legs (`legs="measured"`: the angle
as old as the pose), or from the true angle (`legs="predicted"`: what a perfect latency
compensation of the leg angle gives).

    python -m mirrax_control.bench.noise_replica [--effects] [--legs predicted] [--extra-age 0.1]
"""
from __future__ import annotations

import argparse
import math
from collections import deque
from dataclasses import replace
from typing import Any

import numpy as np

from mirrax_control.bench.ros_noise import LEVELS, task_list
from mirrax_control.config import read_parameters
from mirrax_control.kinematics import evaluate
from mirrax_control.model import load_model
from mirrax_control.nodes.margins import Margins
from mirrax_control.nodes.mock_driver_node import true_rate
from mirrax_control.params import load_params
from mirrax_control.sim.scenario import Scenario
from mirrax_control.sim.simulator import Schedule, measure
from mirrax_control.sim.summary import is_reached
from mirrax_control.uncertainty import UncertaintyParams

SUBSTEPS = 10
SERVO_TIME_CONSTANT = 0.01  # s, the mock's default
RATE_LIMIT = 1.6            # rad/s, the mock's default for every actuator


def run(scenario: Scenario, level: tuple[float, float, float], margins: bool, extra_age: float = 0.0,
        legs: str = "measured", duration: float | None = None, seed: int = 0) -> dict[str, Any]:
    """One task at one level: min true clearance, max true h_b, time to reach (None), and the
    margins' terms (max over the cycles of each term's largest over the pairs that count)."""
    noise, latency, slip = level
    model, params = load_model(), load_params()
    unc = replace(UncertaintyParams.from_params(read_parameters()), enable=margins,
                  correlation_time=0.0, slip=slip)  # as the bench's -p overrides
    keeper = Margins(model, unc)
    controller = keeper.build(keeper.apply(params))
    rng = np.random.default_rng(seed)
    dt, delay = params.dt, latency + extra_age
    lag = round(delay / dt)  # the pose of `lag` periods ago
    q = scenario.start.astype(float).copy()
    past: deque[np.ndarray] = deque(maxlen=lag + 1)
    schedule = Schedule(scenario)
    covariance = np.eye(3) * noise ** 2 if noise else None
    clearance, h_b, reached = math.inf, -math.inf, None
    terms: list[tuple[float, float, float, float]] = []
    steps = round((duration or scenario.duration) / dt)
    for k in range(steps):
        t = k * dt
        past.append(q.copy())
        measured = past[0].copy()
        if noise:
            measured[:3] += noise * rng.standard_normal(3)
        keeper.take_pose(t, covariance, delay)
        goal = schedule.goal(t, measured)
        controller, result = keeper.step(controller, params, t, measured, goal, scenario.obstacles, None)
        u = result.u if result.status.ok else np.zeros(6)
        leg_cmd = (q[3:5] if legs == "predicted" else measured[3:5]) + dt * u[4:]
        part = keeper.breakdown()
        terms.append((keeper.collision, part.get("margin_noise_m", 0.0),
                      part.get("margin_curvature_m", 0.0), part.get("margin_slip_m", 0.0)))
        h = dt / SUBSTEPS
        wheels = (1.0 - slip) * np.clip(u[:4], -RATE_LIMIT, RATE_LIMIT)
        for _ in range(SUBSTEPS):
            rates = np.clip((leg_cmd - q[3:5]) / max(SERVO_TIME_CONSTANT, h), -RATE_LIMIT, RATE_LIMIT)
            mid = q + 0.5 * h * true_rate(model, q, wheels, rates)
            q = q + h * true_rate(model, mid, wheels, rates)
            values = measure(model, params, evaluate(model, q), scenario.obstacles)
            clearance, h_b = min(clearance, values.clearance), max(h_b, values.h_balance)
        last = len(scenario.setpoints) - 1
        if reached is None and schedule.index == last and is_reached(q, scenario.setpoints[last].q):
            reached = t + dt
    table = np.array(terms)
    return {"task": scenario.name, "level": level, "margins": margins, "extra_age": extra_age,
            "legs": legs, "min_clearance": clearance, "max_h_balance": h_b, "reached_at": reached,
            "max_margin": float(table[:, 0].max()), "mean_margin": float(table[:, 0].mean()),
            **{f"max_{name}": float(table[:, i + 1].max()) for i, name in enumerate(("noise", "curvature", "slip"))}}


def format_run(r: dict[str, Any]) -> str:
    noise, latency, slip = r["level"]
    reached = f"{r['reached_at']:.1f} s" if r["reached_at"] is not None else "-"
    return (f"{r['task']:<11} {1e3 * noise:3.0f} mm {1e3 * latency:3.0f}+{1e3 * r['extra_age']:.0f} ms "
            f"{100 * slip:3.0f} % margins {'on ' if r['margins'] else 'off'}: clearance "
            f"{1e3 * r['min_clearance']:+6.1f} mm, h_b {1e3 * r['max_h_balance']:+6.1f} mm, reached {reached}; "
            f"margin max {1e3 * r['max_margin']:.1f} (mean {1e3 * r['mean_margin']:.1f}): noise "
            f"{1e3 * r['max_noise']:.1f}, curvature {1e3 * r['max_curvature']:.1f}, slip {1e3 * r['max_slip']:.1f} mm")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--effects", action="store_true",
                        help="each level's noise, latency and slip alone, margins off (what each term covers)")
    parser.add_argument("--legs", choices=("measured", "predicted"), default="measured")
    parser.add_argument("--extra-age", type=float, default=0.0, help="s added to every pose's age")
    parser.add_argument("--tasks", type=int, default=10)
    ns = parser.parse_args(argv)
    for level in LEVELS:
        if ns.effects:  # each effect alone (at level 0 they are one case)
            alone = dict.fromkeys([(level[0], 0.0, 0.0), (0.0, level[1], 0.0), (0.0, 0.0, level[2])])
            cases = [(case, False) for case in alone]
        else:
            cases = [(level, True), (level, False)]
        for case, margins in cases:
            for scenario in task_list(ns.tasks, 0):
                print(format_run(run(scenario, case, margins, ns.extra_age, ns.legs)), flush=True)


if __name__ == "__main__":
    main()

"""mirrax-bench --ros-noise: the true robot's clearance and balance over ROS under pose noise,
latency and wheel slip, with and without the margins from uncertainty.

Tasks: the paper's narrow gap (config/scenarios/narrow_gap.yaml) and a seeded suite of
walls/clutter tasks (sim/tasks.py: wall, pocket, clutter and gap kinds, goals behind the
obstacles, so the robot is pressed against them). Levels: LEVELS (pose noise std on x, y, yaw and
the leg angles; latency of every measurement; wheel slip), all three at once. Each run starts
setpoint_node and mock_driver_node as their own processes (as `ros2 run` does), with the packaged
config/mirrax.yaml and -p overrides: the task's obstacles_file, pose_source pose_cov (the mock's
pose with the covariance of its noise), uncertainty.enable, uncertainty.correlation_time 0
(the mock's noise is white) and uncertainty.slip = the level's slip (a known floor). The noise is the pose's (noise_std); the leg encoders are exact
(joint_noise_std 0).
A probe node sends the set-points (the next once within the current one's tolerance) and
measures, on every true pose the mock publishes (~/true_q, 50 Hz), the clearance to the
obstacles and h_b with the configured d_b; a task is reached when the true pose is within the one
reached rule (sim/summary.is_reached) of the last set-point. Real time: about a minute a task;
run it in the background.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from mirrax_control import config as cfg
from mirrax_control.bench.ros_loop import stop_nodes
from mirrax_control.kinematics import evaluate
from mirrax_control.model import load_model
from mirrax_control.nodes.conversions import quaternion_from_yaw
from mirrax_control.params import load_params
from mirrax_control.sim import tasks
from mirrax_control.sim.scenario import Scenario, load_scenario
from mirrax_control.sim.simulator import Schedule, measure
from mirrax_control.sim.summary import is_reached

LEVELS = ((0.0, 0.0, 0.0), (0.005, 0.05, 0.10), (0.010, 0.10, 0.20))  # noise (m, rad), latency (s), slip
TASK_DURATION = 30.0     # s per walls/clutter task (pressed against the obstacles after ~15 s)
GAP_DURATION = 120.0     # s for the narrow gap (reached at ~40 s without noise)
# at the top level: the pose's age on a busy machine (0.1-0.25 s on top of the 100 ms) grows the
# margins, and a ROS run at load 18 reached the gap at 117 s (README, Measured over ROS)
TOP_GAP_DURATION = 180.0
OFF_TASKS = 3            # walls/clutter tasks also run with the margins off
STARTUP_TIMEOUT = 30.0   # s for both nodes to start, discover each other and load the obstacles
NODES = ("setpoint_node", "mock_driver_node")
STATUS = "setpoint_node: controller"
MARGIN_KEYS = ("collision", "balance", "noise", "curvature", "slip")  # margin_<key>_m of /diagnostics


def task_list(count: int, seed: int) -> list[Scenario]:
    gap = load_scenario(cfg.default_config_path().parent / "scenarios" / "narrow_gap.yaml")
    return [replace(gap, duration=GAP_DURATION), *tasks.suite(count, seed, TASK_DURATION)]


def _env(domain: int) -> dict[str, str]:
    root = str(Path(__file__).resolve().parents[2])
    return {**os.environ, "ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
            "PYTHONUNBUFFERED": "1",
            "PYTHONPATH": os.pathsep.join(filter(None, (root, os.environ.get("PYTHONPATH"))))}


def _p(name: str, value: Any) -> list[str]:
    return ["-p", f"{name}:={yaml.safe_dump(value, default_flow_style=True).strip().removesuffix(chr(10) + '...')}"]


def node_arguments(scenario_file: Path, start: np.ndarray, level: tuple[float, float, float],
                   margins: bool, seed: int) -> tuple[list[str], list[str]]:
    """The -p overrides of setpoint_node and of mock_driver_node after the packaged file."""
    noise, latency, slip = level
    setpoint = {"obstacles_file": str(scenario_file), "pose_source": "pose_cov",
                "initial_goal_legs": [float(v) for v in start[3:5]], "diagnostics_period": 0.2,
                "uncertainty.enable": margins, "uncertainty.correlation_time": 0.0, "uncertainty.slip": slip}
    mock = {"initial_q": [float(v) for v in start], "noise_std": noise, "latency": latency,
            "wheel_slip": slip, "publish_pose": True, "seed": seed}
    return ([a for k, v in setpoint.items() for a in _p(k, v)], [a for k, v in mock.items() for a in _p(k, v)])


class Probe(Node):
    """Sends the set-points, measures every true pose, keeps setpoint_node's diagnostics."""

    def __init__(self, scenario: Scenario, context: Context) -> None:
        super().__init__("noise_probe", context=context)
        self.scenario, self.model, self.params = scenario, load_model(), load_params()
        self.schedule = Schedule(scenario)
        self.status: dict[str, str] = {}
        self.start: float | None = None
        self.reached_at: float | None = None
        self.sent: np.ndarray | None = None
        self.clearance, self.h_balance, self.samples = math.inf, -math.inf, 0
        self.contacts = 0
        self.margin = dict.fromkeys(MARGIN_KEYS, 0.0)
        self.trace: list[tuple[float, ...]] = []  # (t, clearance, h_b) of every true pose
        self.diagnostics: list[tuple[float, dict[str, str]]] = []
        self.create_subscription(Float64MultiArray, "/mock_driver_node/true_q", self._on_q, 100)
        self.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 10)
        self.goal_pub = self.create_publisher(PoseStamped, "goal_pose", 10)
        self.legs_pub = self.create_publisher(JointState, "goal_legs", 10)

    @property
    def ready(self) -> bool:
        return (self.status.get("mode") == "waiting"
                and self.status.get("obstacles") == str(len(self.scenario.obstacles)))

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == STATUS:
                self.status = {kv.key: kv.value for kv in status.values}
                if self.start is not None:
                    self.diagnostics.append((time.monotonic() - self.start, self.status))
                for name in self.margin:
                    value = float(self.status.get(f"margin_{name}_m", "nan"))
                    if math.isfinite(value):
                        self.margin[name] = max(self.margin[name], value)

    def _send(self, goal: np.ndarray) -> None:
        self.legs_pub.publish(JointState(name=["phi1", "phi2"], position=[float(v) for v in goal[3:5]]))
        msg = PoseStamped()
        msg.header.frame_id = "odom"
        msg.pose.position.x, msg.pose.position.y = float(goal[0]), float(goal[1])
        msg.pose.orientation = quaternion_from_yaw(float(goal[2]))
        self.goal_pub.publish(msg)
        self.sent = goal.copy()

    def _on_q(self, msg: Float64MultiArray) -> None:
        q = np.array(msg.data)
        if self.start is None:
            if not self.ready:
                return
            self.start = time.monotonic()
        t = time.monotonic() - self.start
        goal = self.schedule.goal(t, q)
        if self.sent is None or not np.array_equal(goal, self.sent):
            self._send(goal)
        values = measure(self.model, self.params, evaluate(self.model, q), self.scenario.obstacles)
        self.samples += 1
        self.trace.append((t, values.clearance, values.h_balance, *q.tolist()))
        self.contacts += values.clearance < 0.0
        self.clearance = min(self.clearance, values.clearance)
        self.h_balance = max(self.h_balance, values.h_balance)
        last = len(self.scenario.setpoints) - 1
        if (self.reached_at is None and self.schedule.index == last
                and is_reached(q, self.scenario.setpoints[last].q)):  # the one reached rule, true pose
            self.reached_at = t


def run_task(scenario: Scenario, level: tuple[float, float, float], margins: bool, domain: int,
             logs: Path, seed: int) -> dict[str, Any]:
    name = f"{scenario.name}_{level[0]:g}_{'on' if margins else 'off'}"
    scenario_file = logs / f"{scenario.name}.yaml"
    scenario_file.write_text(yaml.safe_dump(tasks.to_document(scenario)))
    config = str(cfg.default_config_path())
    procs = []
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    executor = SingleThreadedExecutor(context=context)
    try:
        for node, args in zip(NODES, node_arguments(scenario_file, scenario.start, level, margins, seed)):
            with open(logs / f"{name}_{node}.log", "w") as log:  # the child keeps its own fd
                procs.append(subprocess.Popen(
                    [sys.executable, "-m", f"mirrax_control.nodes.{node}", "--ros-args",
                     "--params-file", config, *args], stdout=log, stderr=subprocess.STDOUT, env=_env(domain)))
        probe = Probe(scenario, context)
        executor.add_node(probe)
        end = time.monotonic() + STARTUP_TIMEOUT
        while probe.start is None and time.monotonic() < end and all(p.poll() is None for p in procs):
            executor.spin_once(timeout_sec=0.05)
        if probe.start is None:
            return {"task": scenario.name, "error": f"not started; see {logs}/{name}_*.log"}
        end = probe.start + scenario.duration
        while time.monotonic() < end and probe.reached_at is None and all(p.poll() is None for p in procs):
            executor.spin_once(timeout_sec=0.05)
        keys = ("mode", *(f"margin_{k}_m" for k in MARGIN_KEYS), "margin_near_pairs", "pose_age_max_s",
                "min_clearance", "active", "margin_resolves")
        (logs / f"{name}_trace.json").write_text(json.dumps({
            "true": probe.trace, "diagnostics": [(t, {k: d.get(k) for k in keys}) for t, d in probe.diagnostics]}))
        return {"task": scenario.name, "noise": level[0], "latency": level[1], "slip": level[2],
                "margins": margins, "reached_at": probe.reached_at, "min_clearance": probe.clearance,
                "max_h_balance": probe.h_balance, "samples": probe.samples, "contacts": probe.contacts,
                **{f"max_margin_{k}": v for k, v in probe.margin.items()},
                "exited": [p.returncode for p in procs if p.poll() is not None]}
    finally:
        stop_nodes(procs)
        executor.shutdown(timeout_sec=1.0)
        context.try_shutdown()


def benchmark(count: int = 10, seed: int = 0, margin_modes: tuple[bool, ...] = (True, False),
              out: Path | None = None, domain: int | None = None) -> dict[str, Any]:
    """Every task at every level, margins on and off; written to `out` after each run."""
    domain = domain if domain is not None else 100 + os.getpid() % 100
    logs = Path(tempfile.mkdtemp(prefix="mirrax-ros-noise-"))
    report: dict[str, Any] = {"domain_id": domain, "logs": str(logs), "levels": LEVELS,
                              "seed": seed, "runs": []}
    for k, level in enumerate(LEVELS):
        for margins in margin_modes:
            # margins off: the narrow gap (reached: the time the margins cost) and OFF_TASKS more
            for scenario in task_list(count, seed)[:None if margins else 1 + OFF_TASKS]:
                if scenario.name == "narrow_gap" and level == LEVELS[-1]:
                    scenario = replace(scenario, duration=TOP_GAP_DURATION)
                run = run_task(scenario, level, margins, domain, logs, seed + k)
                run["loadavg_1min"] = os.getloadavg()[0]
                report["runs"].append(run)
                print(format_run(run), flush=True)
                if out is not None:
                    out.write_text(json.dumps(report, indent=1))
    return report


def format_run(run: dict[str, Any]) -> str:
    if "error" in run:
        return f"{run['task']}: FAILED: {run['error']}"
    reached = f"reached at {run['reached_at']:.1f} s" if run["reached_at"] is not None else "not reached"
    return (f"{run['task']:<12} noise {1e3 * run['noise']:4.0f} mm latency {1e3 * run['latency']:4.0f} ms "
            f"slip {100 * run['slip']:3.0f} % margins {'on ' if run['margins'] else 'off'}: {reached}, "
            f"min clearance {run['min_clearance']:+.4f} m ({run['contacts']} of {run['samples']} "
            f"poses in contact), max h_b {run['max_h_balance']:+.4f} m, margins up to "
            f"{1e3 * run['max_margin_collision']:.1f} / {1e3 * run['max_margin_balance']:.1f} mm "
            f"(noise {1e3 * run.get('max_margin_noise', 0.0):.1f}, curvature "
            f"{1e3 * run.get('max_margin_curvature', 0.0):.1f}, slip {1e3 * run.get('max_margin_slip', 0.0):.1f})")


def table(report: dict[str, Any]) -> str:
    """The README table: a row a task, the three levels side by side (margins on; off in brackets)."""
    runs = [r for r in report["runs"] if "error" not in r]
    names = list(dict.fromkeys(r["task"] for r in report["runs"]))
    levels = [tuple(level) for level in report["levels"]]

    def cell(task: str, level: tuple, margins: bool) -> dict[str, Any] | None:
        return next((r for r in runs if r["task"] == task and (r["noise"], r["latency"], r["slip"]) == level
                     and r["margins"] == margins), None)

    def text(r: dict[str, Any] | None) -> str:
        if r is None:
            return "n/a"
        reached = f"{r['reached_at']:.1f} s" if r["reached_at"] is not None else "-"
        return f"{1e3 * r['min_clearance']:+.1f} / {1e3 * r['max_h_balance']:+.1f} / {reached}"

    head = " | ".join(f"{1e3 * n:g} mm, {1e3 * lat:g} ms, {100 * s:g} %" for n, lat, s in levels)
    lines = [f"| task | {head} |", "| --- |" + " --- |" * len(levels)]
    for task in names:
        cells = []
        for level in levels:
            on, off = cell(task, level, True), cell(task, level, False)
            cells.append(text(on) + (f" (off: {text(off)})" if off is not None else ""))
        lines.append(f"| {task} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def summary(report: dict[str, Any]) -> str:
    """Per level and margins setting: tasks with contact or h_b > 0, and the reached tasks' times."""
    runs = [r for r in report["runs"] if "error" not in r]
    lines = []
    for level in [tuple(level) for level in report["levels"]]:
        for margins in (True, False):
            these = [r for r in runs if (r["noise"], r["latency"], r["slip"]) == level
                     and r["margins"] == margins]
            if not these:
                continue
            contact = [r["task"] for r in these if r["min_clearance"] < 0.0]
            tipped = [r["task"] for r in these if r["max_h_balance"] > 0.0]
            reached = {r["task"]: round(r["reached_at"], 1) for r in these if r["reached_at"] is not None}
            load = np.mean([r["loadavg_1min"] for r in these])
            lines.append(f"{1e3 * level[0]:g} mm, {1e3 * level[1]:g} ms, {100 * level[2]:g} %, margins "
                         f"{'on' if margins else 'off'}: {len(these)} tasks, contact in {contact or 'none'}, "
                         f"h_b > 0 in {tipped or 'none'}, reached {reached or 'none'}, "
                         f"min clearance {1e3 * min(r['min_clearance'] for r in these):+.1f} mm, "
                         f"load average {load:.1f}")
    return "\n".join(lines)

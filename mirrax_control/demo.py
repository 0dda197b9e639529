"""mirrax-demo: the narrow-gap mission over real ROS 2 in one process.

setpoint_node and mock_driver_node (standing in for the robot) run in one SingleThreadedExecutor
on a private ROS_DOMAIN_ID with localhost-only discovery (rclpy's MultiThreadedExecutor costs more
CPU for these short callbacks and, driven by spin_once, could not hold 20 Hz on a loaded machine); a mission node sends the scenario's obstacles
(MarkerArray on `obstacles`) and set-points (goal_legs + goal_pose, the next one once within the
current one's tolerance) as messages, prints a line a second, and writes a plot. Exit status 0
when setpoint_node reports the final set-point reached, 1 on timeout, 2 on a bad option or file.
The timeout counts control time, the mission's timer periods that ran (a busy machine that runs
fewer of them a second slows the run, it does not fail it), bounded by HANG_FACTOR x in wall time.
With --bag DIR a recorder process (record/live.py) writes every topic into a bag, as `ros2 bag
record` would; the mission starts once it listens.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import random
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import MarkerArray

from mirrax_control import config as cfg
from mirrax_control.config import ConfigError
from mirrax_control.constraints.port_support import PortSupport
from mirrax_control.kinematics import evaluate
from mirrax_control.model import RobotModel
from mirrax_control.modes import SAFE_MODES
from mirrax_control.nodes.mock_driver_node import MockDriverNode
from mirrax_control.nodes.planning_adapter import PlanRecorder
from mirrax_control.nodes.setpoint_node import LEG_TOPIC, WHEEL_TOPIC, SetpointNode
from mirrax_control.params import ControllerParams
from mirrax_control.record.bag import run_custom
from mirrax_control.record.sim_messages import goal_messages, obstacle_markers
from mirrax_control.sim.plot import plot_result
from mirrax_control.sim.scenario import Scenario, load_scenario, load_setup
from mirrax_control.sim.simulator import Measures, Schedule, SimResult, measure
from mirrax_control.sim.summary import format_summary, is_reached, summarize

LATCHED = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
CONTROLLER_STATUS = "setpoint_node: controller"
RECORDER_EXIT = 10.0  # s for the bag recorder process to close its bag
HANG_FACTOR = 20  # a run gives up after HANG_FACTOR x --timeout in wall time, whatever ran
XY_TOLERANCE = 0.05  # m, setpoint_node's default goal_tolerance_xy


MISSIONS = {"narrow_gap": "narrow_gap.yaml", "port": "port_mission.yaml",  # --mission: its scenario
            "planned": "narrow_gap_planned.yaml"}


def default_scenario(mission: str = "narrow_gap") -> Path:
    return cfg.default_config_path().parent / "scenarios" / MISSIONS[mission]


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="mirrax-demo", description=__doc__.splitlines()[0])
    p.add_argument("--scenario", type=Path, default=None,
                   help="scenario YAML (default: the packaged one of --mission); one with a "
                        "planner: key runs setpoint_node with planner: ompl")
    p.add_argument("--mission", choices=MISSIONS, default="narrow_gap",
                   help="narrow_gap (the paper's), or port: out of an access port, a loop in the "
                        "room, back in (config/scenarios/port_mission.yaml), or planned: the narrow gap "
                        "with q_f alone, reached through setpoint_node's planner")
    p.add_argument("--plot", type=Path, default=Path("demo.png"), help="plot file (default demo.png)")
    p.add_argument("--bag", type=Path, metavar="DIR",
                   help="record the run's topics as a ROS 2 bag (MCAP) into the new directory DIR")
    p.add_argument("--timeout", type=float, default=None,
                   help="give up after this much control time (s, timer periods that ran; default "
                        f"180, 600 for --mission port; at most {HANG_FACTOR}x as long in wall time)")
    p.add_argument("--domain-id", type=int, default=None,
                   help="ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID, else random in 100-199)")
    return p


class Mission(Node):
    """Sends obstacles and set-points, records the true state, reports progress."""

    def __init__(self, scenario: Scenario, model: RobotModel, params: ControllerParams,
                 context: Context, listeners: int = 1,
                 leg_rates: Callable[[], np.ndarray] | None = None) -> None:
        """leg_rates: the commanded leg rates (rad/s) now; default: from the leg command, as
        (phi_cmd - phi_true) / dt."""
        super().__init__("mirrax_demo", context=context)
        self._leg_rates = leg_rates
        self.scenario, self.model, self.params = scenario, model, params
        self.listeners = listeners  # of the goals: setpoint_node (and the bag recorder)
        self.schedule = Schedule(scenario)
        self.support = PortSupport(params, scenario.ports)  # the enforced h_b - R(q) of samples
        self.q: np.ndarray | None = None
        self.status: dict[str, str] = {}
        self.message = "no diagnostics yet"
        self.wheels, self.leg_cmd = np.zeros(4), None
        self.start: float | None = None
        self.ticks = 0  # timer periods that ran: control time ticks * dt
        self.reached_at: float | None = None
        self._sent: np.ndarray | None = None
        self._next_print = 0.0
        self.samples: list[tuple[float, np.ndarray, np.ndarray, int, Measures, np.ndarray]] = []
        self.create_subscription(Float64MultiArray, "/mock_driver_node/true_q", self._on_q, 10)
        self.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 10)
        self.create_subscription(Float64MultiArray, WHEEL_TOPIC, self._on_wheels, 10)
        self.create_subscription(Float64MultiArray, LEG_TOPIC, self._on_legs, 10)
        self.plans = PlanRecorder(self, lambda: None if self.start is None else time.monotonic() - self.start)
        self.goal_pub = self.create_publisher(PoseStamped, "goal_pose", 10)
        self.legs_pub = self.create_publisher(JointState, "goal_legs", 10)
        self.obstacle_pub = self.create_publisher(MarkerArray, "obstacles", LATCHED)
        self.obstacle_pub.publish(obstacle_markers(scenario.obstacles, scenario.name))
        self.create_timer(params.dt, self._on_timer)

    def _on_q(self, msg: Float64MultiArray) -> None:
        self.q = np.array(msg.data)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == CONTROLLER_STATUS:
                self.status = {kv.key: kv.value for kv in status.values}
                self.message = status.message

    def _on_wheels(self, msg: Float64MultiArray) -> None:
        self.wheels = np.array(msg.data)

    def _on_legs(self, msg: Float64MultiArray) -> None:
        self.leg_cmd = np.array(msg.data)

    @property
    def ready(self) -> bool:
        """The robot reports its state and setpoint_node waits for a goal, with every obstacle;
        every listener of the goals is there."""
        return (self.q is not None and self.status.get("mode") == "waiting"
                and self.status.get("obstacles") == str(len(self.scenario.obstacles))
                and min(self.goal_pub.get_subscription_count(),
                        self.legs_pub.get_subscription_count()) >= self.listeners)

    def _send(self, goal: np.ndarray) -> None:
        for pub, msg in zip((self.legs_pub, self.goal_pub),
                            goal_messages(goal, self.get_clock().now().nanoseconds)):
            pub.publish(msg)
        self._sent = goal.copy()

    def _final_reached(self, q: np.ndarray) -> bool:
        """The last set-point is the goal and the true q is within it by the summary's reached
        rule: the run's one verdict (summary, plot title and exit status)."""
        last = len(self.scenario.setpoints) - 1
        return self.schedule.index == last and is_reached(q, self.scenario.setpoints[last].q)

    @property
    def control_time(self) -> float:
        return self.ticks * self.params.dt

    def _on_timer(self) -> None:
        self.ticks += 1
        now = time.monotonic()
        if self.start is None:
            if not self.ready:
                return
            self.start = now
            print(f"mirrax-demo: nodes up, {len(self.scenario.obstacles)} obstacles received; "
                  f"sending set-point 1 of {len(self.scenario.setpoints)}", flush=True)
        if self.reached_at is not None:
            return
        t, q = now - self.start, self.q.copy()
        goal = self.schedule.goal(t, q)
        if self._sent is None or not np.array_equal(goal, self._sent):
            if self.schedule.index > 0:
                print(f"mirrax-demo: t = {t:5.1f} s  sending set-point {self.schedule.index + 1}", flush=True)
            self._send(goal)
        values = measure(self.model, self.params, evaluate(self.model, q), self.scenario.obstacles,
                         self.scenario.all_walls, self.support)
        legs = (self._leg_rates() if self._leg_rates is not None else np.zeros(2)
                if self.leg_cmd is None else (self.leg_cmd - q[3:5]) / self.params.dt)
        self.samples.append((t, q, goal.copy(), self.schedule.index, values,
                             np.concatenate([self.wheels, legs])))
        if t >= self._next_print:
            self._next_print += 1.0
            print(progress_line(t, q, self.status.get("mode", "?"), values), flush=True)
        if self._final_reached(q):
            self.reached_at = t

    def result(self) -> SimResult:
        """The run in the simulator's form, for its summary and plot."""
        t, q, goal, index, values, u = zip(*self.samples)
        u_array = np.array(u[:-1]).reshape(-1, 6)
        return SimResult(
            scenario=self.scenario, params=self.params, t=np.array(t), q=np.array(q),
            goal=np.array(goal), setpoint=np.array(index),
            h_balance=np.array([v.h_balance for v in values]),
            clearance=np.array([v.clearance for v in values]),
            joint_excess=np.array([v.joint_excess for v in values]), u=u_array,
            velocity_ratio=np.max(np.abs(u_array) / self.params.u_lim, axis=1, initial=0.0),
            ok=np.ones(len(u_array), dtype=bool), between=None,
            h_relaxed=np.array([v.h_relaxed for v in values]),
            in_port=np.array([v.in_port for v in values], dtype=bool),
            in_port_wholly=np.array([v.in_port_wholly for v in values], dtype=bool),
            port_depth=np.array([v.port_depth for v in values]),
            planning=self.plans.log(self.status) if self.scenario.planner is not None else None)


def commanded_leg_rates(node: SetpointNode) -> np.ndarray:
    """u[4:] of setpoint_node's last command (zero for the safe command)."""
    moving = node.result is not None and node.mode not in SAFE_MODES
    return node.result.u[4:].copy() if moving else np.zeros(2)


def progress_line(t: float, q: np.ndarray, mode: str, values: Measures) -> str:
    clearance = f"{values.clearance:.3f} m" if math.isfinite(values.clearance) else "n/a"
    return (f"t = {t:5.1f} s  x = {q[0]:6.3f}  y = {q[1]:6.3f}  phi1 = {math.degrees(q[3]):7.1f}  "
            f"phi2 = {math.degrees(q[4]):7.1f} deg  mode {mode:<15} h_b = {values.h_balance:8.4f} m  "
            f"clearance {clearance}")


def node_overrides(scenario: Scenario, params: ControllerParams, world_file: Path | None = None,
                   ) -> tuple[list[Parameter], list[Parameter]]:
    """Parameters of setpoint_node and mock_driver_node for the scenario's robot and controller;
    a scenario with ports is setpoint_node's obstacles_file (ports are configuration)."""
    robot = {k: v for k, v in cfg.read_parameters(scenario.robot).items() if k.startswith("robot.")} \
        if scenario.robot is not None else {}
    common = [Parameter(k, value=v) for k, v in robot.items()]
    controller = [Parameter(k, value=v) for k, v in params.to_params().items()]
    # The mock's true pose as the node's pose (a motion-capture set-up): its wheel odometry drifts
    # when this process is starved of CPU (long integration steps) or while the legs move, and the
    # verdict is taken on the true pose; on odometry the node could stop "reached" where the robot
    # is not.
    setpoint = common + controller + [Parameter("rate_hz", value=1.0 / params.dt),
                                      Parameter("pose_source", value="pose"),
                                      # the paper's controller: no margins from uncertainty (README)
                                      Parameter("uncertainty.enable", value=False)]
    mock = common + [Parameter("initial_q", value=[float(v) for v in scenario.start]),
                     Parameter("publish_pose", value=True)]
    if scenario.planner is not None:
        setpoint += [Parameter("planner", value="ompl"),
                     *(Parameter(f"planning.{k}", value=v) for k, v in scenario.planner.items())]
    if len(scenario.ports) and world_file is not None:
        setpoint.append(Parameter("obstacles_file", value=str(world_file)))
    handovers = [sp.tolerance for sp in scenario.setpoints if sp.tolerance is not None]
    if handovers and min(handovers) <= XY_TOLERANCE:  # else the node holds before the hand-over
        setpoint.append(Parameter("goal_tolerance_xy", value=min(handovers) / 2.0))
    return setpoint, mock


def run(scenario: Scenario, model: RobotModel, params: ControllerParams, domain_id: int,
        timeout: float, bag: Path | None = None, world_file: Path | None = None) -> Mission:
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    executor = SingleThreadedExecutor(context=context)
    nodes: list[Node] = []
    recorder = None if bag is None else subprocess.Popen(
        [sys.executable, "-m", "mirrax_control.record.live", str(bag),
         "--custom", json.dumps(run_custom(scenario.name, params))],
        env={**os.environ, "ROS_DOMAIN_ID": str(domain_id)})
    try:
        setpoint_params, mock_params = node_overrides(scenario, params, world_file)
        nodes.append(SetpointNode(context=context, parameter_overrides=setpoint_params))
        nodes.append(MockDriverNode(context=context, parameter_overrides=mock_params))
        # the leg rates setpoint_node commanded: its leg command phi + dt u is built on the leg
        # predicted to now, which a true q sampled at another time does not show
        mission = Mission(scenario, model, params, context, 1 if recorder is None else 2,
                          lambda: commanded_leg_rates(nodes[0]))
        nodes.append(mission)
        for node in nodes:
            executor.add_node(node)
        hang = time.monotonic() + HANG_FACTOR * timeout
        while (mission.reached_at is None and mission.control_time < timeout and time.monotonic() < hang
               and (recorder is None or recorder.poll() is None)):
            executor.spin_once(timeout_sec=0.1)
        return mission
    finally:
        executor.shutdown(timeout_sec=2.0)
        for node in reversed(nodes):
            node.destroy_node()
        context.try_shutdown()
        if recorder is not None:
            recorder.send_signal(signal.SIGINT)  # it closes the bag
            try:
                recorder.wait(RECORDER_EXIT)
            except subprocess.TimeoutExpired:  # never leave it running (the bag may lack its index)
                recorder.kill()
                recorder.wait(RECORDER_EXIT)


def main(argv: list[str] | None = None) -> int:
    try:
        args = parser().parse_args(argv)
    except SystemExit as exc:  # argparse has printed the message
        return int(exc.code or 0)
    try:
        path = args.scenario or default_scenario(args.mission)
        scenario = load_scenario(path)
        model, params = load_setup(scenario)
        if args.timeout is None:
            args.timeout = 600.0 if args.mission == "port" else 180.0
        if args.bag is not None and args.bag.exists():
            raise ConfigError(f"--bag {args.bag}: exists (a bag is written into a new directory)")
        if args.timeout <= 0.0:
            raise ConfigError(f"--timeout: must be > 0, got {args.timeout}")
    except ConfigError as exc:
        print(f"mirrax-demo: error: {exc}", file=sys.stderr)
        return 2
    domain_id = args.domain_id if args.domain_id is not None else \
        int(os.environ.get("ROS_DOMAIN_ID") or random.randint(100, 199))
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    print(f"mirrax-demo: scenario {scenario.name}: {len(scenario.setpoints)} set-points, "
          f"{len(scenario.obstacles)} obstacles; ROS_DOMAIN_ID={domain_id}, discovery "
          f"{os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']} (watch: ROS_DOMAIN_ID={domain_id} rviz2, "
          "Fixed Frame odom, MarkerArray /setpoint_node/markers)", flush=True)
    try:
        mission = run(scenario, model, params, domain_id, args.timeout, args.bag, path.resolve())
    except KeyboardInterrupt:
        print("mirrax-demo: interrupted", file=sys.stderr)
        return 130
    if not mission.samples:
        print(f"mirrax-demo: error: the nodes were not ready within {args.timeout:g} s of control time "
              f"(setpoint_node: {mission.message})", file=sys.stderr)
        return 1
    result = mission.result()
    summary = summarize(result)
    print(format_summary(summary, scenario.name))
    plot_result(result, model, args.plot)
    print(f"mirrax-demo: plot written to {args.plot}")
    if args.bag is not None:
        print(f"mirrax-demo: bag written to {args.bag} (mirrax-replay {args.bag})")
    if not summary["reached"]:
        print(f"mirrax-demo: error: final set-point not reached within {args.timeout:g} s of control time "
              f"(setpoint_node: {mission.message})", file=sys.stderr)
        return 1
    clearance = summary["min_clearance"]
    print(f"mirrax-demo: final set-point reached at t = {summary['time_to_reach']:.1f} s; min clearance "
          + ("n/a" if clearance is None else f"{clearance:.4f} m")
          + f", max h_b = {summary['max_h_balance']:.4f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())

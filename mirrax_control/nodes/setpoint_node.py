"""setpoint_node: the set-point controller (one OSQP QP per cycle) between a pose, the leg joints
and the actuator command topics of ros2_control's forward command controllers.

Each cycle (by default run by a pose's arrival, at most at rate_hz, with the rate_hz timer as a
watchdog; `trigger`): q = [x, y, yaw (odom or pose), phi1, phi2 (joint_states)], q_goal from
goal_pose and goal_legs, obstacles from markers and an optional file; u = Controller.step(...).
Wheels get u[:4]; the legs get positions phi_cmd = phi_measured + dt * u[4:], the paper's
experiment. The base is the measured angle, not the previous command: the command then never
runs ahead of a leg that lags or is blocked (no wind-up) and stays within one rate-limited step of
the real leg; the price is that measurement noise passes into the command. Topics, QoS, units and
parameters: msg_docs/setpoint_node.md.
"""
from __future__ import annotations

import math
import signal
import sys
import time
from collections import deque
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Pose, PoseStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import SetParametersResult
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (
    DurabilityPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import Marker, MarkerArray

from mirrax_control import config as cfg
from mirrax_control.config import ConfigError
from mirrax_control.constraints import balance_value
from mirrax_control.controller import Controller, StepResult
from mirrax_control.kinematics import KinematicState, evaluate
from mirrax_control.model import RobotModel
from mirrax_control.modes import (
    SAFE_MODES,
    SEVERITY,
    GoalError,
    Mode,
    ModeLogic,
    Tolerances,
    blocking_mode,
    is_fresh,
)
from mirrax_control.nodes import markers, ros_params
from mirrax_control.nodes.conversions import (
    InvalidField,
    Throttle,
    float_array_msg,
    joint_positions,
    marker_circle,
    pose2d,
)
from mirrax_control.nodes.ros_params import Spec
from mirrax_control.obstacles import ObstacleStore, clearance, load_obstacles_file
from mirrax_control.params import ControllerParams
from mirrax_control.solvers import quiet_solver

WHEEL_TOPIC = "wheel_velocity_controller/commands"
LEG_TOPIC = "leg_position_controller/commands"
POSE_SOURCES = ("odom", "pose")
TRIGGERS = ("input", "timer")
WATCHDOG_PERIODS = 1.5  # trigger input: the timer runs a cycle when no pose ran one for this long
LEVEL = {"ok": DiagnosticStatus.OK, "warn": DiagnosticStatus.WARN, "error": DiagnosticStatus.ERROR}
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)

# name: (default, spec); config/mirrax.yaml's setpoint_node section repeats these defaults.
NODE_PARAMETERS: dict[str, tuple[Any, Spec]] = {
    "rate_hz": (20.0, Spec("control rate (Hz); controller.dt must equal 1 / rate_hz", 1.0, 200.0,
                           read_only=True)),
    "trigger": ("input", Spec("what runs the control cycle", read_only=True,
                              constraints="input (a pose, at most at rate_hz; the rate_hz timer as "
                                          "a watchdog) | timer (the rate_hz timer)")),
    "input_timeout": (0.25, Spec("pose or joint_states older than this (s): safe command",
                                 0.01, 10.0)),
    "pose_source": ("odom", Spec("where the base pose comes from", read_only=True,
                                 constraints="odom (nav_msgs/Odometry) | pose (PoseStamped)")),
    "joint_names": (["phi1", "phi2"], Spec("joint_states names of leg joints 1 and 2",
                                           read_only=True, constraints="2 distinct names")),
    "world_frame": ("odom", Spec("frame of the pose, goals and obstacles", read_only=True)),
    "obstacles_file": ("", Spec("scenario YAML whose `obstacles: [{x, y, r}]` are static obstacles "
                                "('' = none)", read_only=True)),
    "initial_goal_legs": ([0.0, 0.0], Spec("leg set-point [phi1, phi2] (rad) until goal_legs",
                                           read_only=True, constraints="within the joint limits")),
    "goal_tolerance_xy": (0.05, Spec("reached: position error (m) at most", 0.001, 1.0)),
    "goal_tolerance_theta": (0.05, Spec("reached: |yaw error| (rad) at most", 0.001, math.pi)),
    "goal_tolerance_legs": (0.05, Spec("reached: each |leg error| (rad) at most", 0.001, 1.0)),
    "stall_time": (10.0, Spec("stalled: no progress to the goal for this long (s)", 0.1, 3600.0)),
    "still_speed": (0.005, Spec("balance_limited: every |q_dot| below this (m/s, rad/s)", 0.0, 1.0)),
    "u_lim_max": ([1.6] * 6, Spec("hardware rate limits (rad/s): wheel1..wheel4, phi1, phi2; "
                                  "controller.u_lim may not exceed them", read_only=True,
                                  constraints="6 values > 0")),
    "diagnostics_period": (0.5, Spec("s between /diagnostics (0: every cycle); a mode change "
                                     "publishes at once", 0.0, 60.0)),
    "markers_period": (0.2, Spec("s between ~/markers (0: every cycle)", 0.0, 60.0)),
    "stats_window": (200, Spec("cycles of the latency and lateness percentiles on /diagnostics",
                               10, 1_000_000, read_only=True, integer=True)),
}


class Window:
    """The last `size` samples, for p50 / p99."""

    def __init__(self, size: int) -> None:
        self._values: deque[float] = deque(maxlen=size)

    def add(self, value: float) -> None:
        self._values.append(value)

    def percentiles_ms(self) -> tuple[float, float]:
        if not self._values:
            return math.nan, math.nan
        p50, p99 = np.percentile(np.fromiter(self._values, float), [50.0, 99.0])
        return 1e3 * float(p50), 1e3 * float(p99)


def validate(values: dict[str, Any]) -> tuple[RobotModel, ControllerParams, np.ndarray]:
    """The model, the controller parameters and the static obstacles; ConfigError names the key."""
    model = RobotModel.from_params(values)
    params = ControllerParams.from_params(values)
    if abs(params.dt * cfg.number(values, "rate_hz", low=0.0, low_open=True) - 1.0) > 1e-6:
        raise ConfigError(f"controller.dt: must equal 1 / rate_hz = {1.0 / values['rate_hz']:.6g} s, "
                          f"got {params.dt}")
    check_u_lim(params, values)
    cfg.choice(values, "pose_source", POSE_SOURCES)
    cfg.choice(values, "trigger", TRIGGERS)
    names = values["joint_names"]
    if len(names) != 2 or len(set(names)) != 2 or not all(names):
        raise ConfigError(f"joint_names: expected 2 distinct names, got {names!r}")
    if not values["world_frame"]:
        raise ConfigError("world_frame: must not be empty")
    legs = cfg.array(values, "initial_goal_legs", 2)
    if np.any(legs < model.joint_lower) or np.any(legs > model.joint_upper):
        raise ConfigError(f"initial_goal_legs: {legs.tolist()} is outside the joint limits "
                          f"{model.joint_lower.tolist()}..{model.joint_upper.tolist()}")
    path = values["obstacles_file"]
    return model, params, load_obstacles_file(path) if path else np.zeros((0, 3))


def check_u_lim(params: ControllerParams, values: dict[str, Any]) -> None:
    limit = cfg.array(values, "u_lim_max", 6, low=0.0, low_open=True)
    if np.any(params.u_lim > limit):
        raise ConfigError(f"controller.u_lim: {params.u_lim.tolist()} exceeds the hardware limits "
                          f"u_lim_max {limit.tolist()}")


class SetpointNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("setpoint_node", **kwargs)
        defaults = {**ros_params.core_defaults("robot", "controller"),
                    **{name: default for name, (default, _) in NODE_PARAMETERS.items()}}
        specs = {name: spec for name, (_, spec) in NODE_PARAMETERS.items()}
        self._values = ros_params.declare(self, defaults, specs)
        self.model, self.params, static = validate(self._values)
        self.controller = Controller(self.model, self.params)
        self.obstacles = ObstacleStore(static)
        self._frame = self._values["world_frame"]
        self._names = list(self._values["joint_names"])
        self._dt = self.params.dt
        self.logic = ModeLogic(*self._logic_settings())
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        self._pose: np.ndarray | None = None
        self._pose_time: float | None = None
        self._legs: np.ndarray | None = None
        self._legs_time: float | None = None
        self._missing: tuple[list[str], list[str]] | None = None  # (missing, present) joints
        self._goal_pose: np.ndarray | None = None
        self._goal_legs = np.asarray(self._values["initial_goal_legs"], dtype=float)
        self.mode = Mode.STALE_INPUT
        self.detail = "no input yet"
        self.result: StepResult | None = None
        self._latency, self._lateness = (Window(self._values["stats_window"]) for _ in range(2))
        self._throttle = Throttle()
        self._last_diag = self._last_markers = -math.inf
        self._diag_mode: Mode | None = None
        self.cycles_by = {"input": 0, "timer": 0}  # what ran them (timer: the watchdog in input mode)
        self._u_lim_max = np.asarray(self._values["u_lim_max"], dtype=float)  # read-only parameter
        self._trigger = self._values["trigger"]
        self._due: float | None = None  # trigger input: ideal time of the next cycle (None: the next pose)
        self._last_input_cycle = -math.inf

        pose_type, on_pose = ((Odometry, self._on_odom) if self._values["pose_source"] == "odom"
                              else (PoseStamped, self._on_pose))
        # joint_states first: the executor takes ready subscriptions in creation order, so a
        # pose-triggered cycle sees the legs that arrived with it
        self._joint_sub = self.create_subscription(JointState, "joint_states", self._on_joints,
                                                   qos_profile_sensor_data)
        self._pose_sub = self.create_subscription(pose_type, self._values["pose_source"], on_pose,
                                                  qos_profile_sensor_data)
        self.create_subscription(MarkerArray, "obstacles", self._on_obstacles, LATCHED)
        self.create_subscription(PoseStamped, "goal_pose", self._on_goal_pose, RELIABLE)
        self.create_subscription(JointState, "goal_legs", self._on_goal_legs, RELIABLE)
        self.wheel_pub = self.create_publisher(Float64MultiArray, WHEEL_TOPIC, RELIABLE)
        self.leg_pub = self.create_publisher(Float64MultiArray, LEG_TOPIC, RELIABLE)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", RELIABLE)
        self.marker_pub = self.create_publisher(MarkerArray, "~/markers", RELIABLE)
        self._period = 1.0 / self._values["rate_hz"]
        self._timer = self.create_timer(self._period, self._on_timer)
        self.get_logger().info(
            f"{self._values['rate_hz']:g} Hz (trigger {self._trigger}), pose from "
            f"{self._pose_sub.topic_name}, legs {self._names} from {self._joint_sub.topic_name}, "
            f"world frame {self._frame}, {len(static)} static obstacles; waiting for a goal on goal_pose")

    # -- parameters --------------------------------------------------------------------------

    def _logic_settings(self) -> tuple[Tolerances, float, float]:
        v = self._values
        return (Tolerances(v["goal_tolerance_xy"], v["goal_tolerance_theta"], v["goal_tolerance_legs"]),
                v["stall_time"], v["still_speed"])

    def _check_parameters(self, changed: list[Parameter]) -> SetParametersResult:
        """Validate a change of the run-time parameters (ranges are checked before this)."""
        changes = {p.name.removeprefix("controller."): ros_params.plain(p.value)
                   for p in changed if p.name.startswith("controller.")}
        try:
            check_u_lim(self.params.replace(**changes), self._values)
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, changed: list[Parameter]) -> None:
        self._values.update({p.name: ros_params.plain(p.value) for p in changed})
        if any(p.name.startswith("controller.") for p in changed):
            self.params = ControllerParams.from_params(self._values)
            self.controller = Controller(self.model, self.params)
        self.logic.tolerances, self.logic.stall_time, self.logic.still_speed = self._logic_settings()
        self.get_logger().info("parameters changed: " + ", ".join(
            f"{p.name}={ros_params.plain(p.value)}" for p in changed))

    # -- inputs ------------------------------------------------------------------------------

    def _report(self, key: str, message: str, level: str = "error") -> None:
        """Log a dropped input, throttled per key (rclpy wants one severity per call site)."""
        if not self._throttle.ready(key):
            return
        if level == "warn":
            self.get_logger().warning(message)
        else:
            self.get_logger().error(message)

    def _on_odom(self, msg: Odometry) -> None:
        self._take_pose(msg.header.frame_id, msg.pose.pose, "pose.pose")

    def _on_pose(self, msg: PoseStamped) -> None:
        self._take_pose(msg.header.frame_id, msg.pose, "pose")

    def _take_pose(self, frame: str, pose: Pose, field: str) -> None:
        topic = self._pose_sub.topic_name
        if frame != self._frame:
            self._report(topic + ":frame", f"{topic}: dropped: frame '{frame}', expected "
                         f"'{self._frame}' (world_frame)", "warn")
            return
        try:
            self._pose = pose2d(pose, field)
        except InvalidField as exc:
            self._report(topic + ":invalid", f"{topic}: dropped a message: {exc}")
            return
        self._pose_time = time.monotonic()
        if self._trigger == "input":
            self._on_input(self._pose_time)

    def _on_joints(self, msg: JointState) -> None:
        topic = self._joint_sub.topic_name
        try:
            values, missing = joint_positions(msg, self._names)
        except InvalidField as exc:
            self._report(topic + ":invalid", f"{topic}: dropped a message: {exc}")
            return
        if missing:
            self._missing = (missing, list(msg.name))
            self._report(topic + ":missing", f"{topic}: no position for joints "
                         f"{', '.join(missing)} (message has {', '.join(msg.name) or 'none'})", "warn")
            return
        self._missing = None
        self._legs, self._legs_time = values, time.monotonic()

    def _on_goal_pose(self, msg: PoseStamped) -> None:
        if msg.header.frame_id != self._frame:
            self._report("goal_pose:frame", f"goal_pose: rejected: frame '{msg.header.frame_id}', "
                         f"expected '{self._frame}'", "warn")
            return
        try:
            self._goal_pose = pose2d(msg.pose)
        except InvalidField as exc:
            self._report("goal_pose:invalid", f"goal_pose: rejected: {exc}")
            return
        self.logic.reset()
        self.get_logger().info(f"goal pose x={self._goal_pose[0]:.3f} y={self._goal_pose[1]:.3f} "
                               f"yaw={self._goal_pose[2]:.3f}")

    def _on_goal_legs(self, msg: JointState) -> None:
        try:
            values, missing = joint_positions(msg, self._names)
        except InvalidField as exc:
            self._report("goal_legs:invalid", f"goal_legs: rejected: {exc}")
            return
        if len(missing) == len(self._names):
            self._report("goal_legs:missing", f"goal_legs: rejected: none of {self._names} in "
                         f"{list(msg.name)}", "warn")
            return
        legs = np.where(np.isnan(values), self._goal_legs, values)
        if np.any(legs < self.model.joint_lower) or np.any(legs > self.model.joint_upper):
            self._report("goal_legs:limits", f"goal_legs: rejected: {legs.tolist()} is outside the "
                         f"joint limits {self.model.joint_lower.tolist()}..{self.model.joint_upper.tolist()}")
            return
        self._goal_legs = legs
        self.logic.reset()
        self.get_logger().info(f"goal legs {self._names[0]}={legs[0]:.3f} {self._names[1]}={legs[1]:.3f}")

    def _on_obstacles(self, msg: MarkerArray) -> None:
        now = time.monotonic()
        for i, m in enumerate(msg.markers):
            key = (m.ns, m.id)
            if m.action == Marker.DELETEALL:
                self.obstacles.delete_all()
            elif m.action == Marker.DELETE:
                self.obstacles.delete(key)
            elif m.header.frame_id != self._frame:
                self._report("obstacles:frame", f"obstacles: marker {key} rejected: frame "
                             f"'{m.header.frame_id}', expected '{self._frame}'", "warn")
            elif m.type not in (Marker.CYLINDER, Marker.SPHERE):
                self._report("obstacles:type", f"obstacles: marker {key} rejected: type {m.type} "
                             "is not CYLINDER (3) or SPHERE (2)", "warn")
            else:
                try:
                    x, y, r = marker_circle(m, f"markers[{i}]")
                except InvalidField as exc:
                    self._report("obstacles:invalid", f"obstacles: marker {key} dropped: {exc}")
                    continue
                life = m.lifetime.sec + 1e-9 * m.lifetime.nanosec
                self.obstacles.add(key, x, y, r, now + life if life > 0.0 else math.inf)

    # -- the cycle ---------------------------------------------------------------------------

    def _stale_detail(self, now: float, timeout: float) -> str:
        parts = []
        for topic, stamp in ((self._pose_sub.topic_name, self._pose_time),
                             (self._joint_sub.topic_name, self._legs_time)):
            if stamp is None:
                parts.append(f"no valid {topic} yet")
            elif now - stamp > timeout:
                parts.append(f"{topic} {now - stamp:.2f} s old (input_timeout {timeout:g} s)")
        if self._missing is not None:
            missing, present = self._missing
            parts.append(f"joint_states lacks joints {', '.join(missing)} "
                         f"(has {', '.join(present) or 'none'})")
        return "; ".join(parts)

    @property
    def cycles(self) -> int:
        """Control cycles run so far, by a pose or by the timer."""
        return sum(self.cycles_by.values())

    def _on_input(self, now: float) -> None:
        """A valid pose arrived at `now`: run the cycle if one is due within half a period; the
        next is due a period later, or a period after `now` when late (cycles stay half a period
        apart). The first pose, or the first after a watchdog cycle, runs at once."""
        due = self._due
        if due is not None and now < due - 0.5 * self._period:
            return
        self._due = due + self._period if due is not None and now <= due else now + self._period
        self._last_input_cycle = now
        self._cycle(now, None if due is None else max(0.0, now - due), "input")

    def _on_timer(self) -> None:
        """Trigger timer: every tick runs the cycle; input: only as the watchdog, when no pose
        ran one for WATCHDOG_PERIODS."""
        now = time.monotonic()
        if self._trigger == "input":
            if now - self._last_input_cycle < WATCHDOG_PERIODS * self._period:
                return
            self._due = None  # the next pose runs a cycle at once and restarts the schedule
        until = self._timer.time_until_next_call()
        self._cycle(now, None if until is None else max(0.0, self._period - 1e-9 * until), "timer")

    def _cycle(self, now: float, lateness: float | None, source: str) -> None:
        """One control cycle at `now`, run by `source` (input or timer) `lateness` s late."""
        if lateness is not None:
            self._lateness.add(lateness)
        self.cycles_by[source] += 1
        self.obstacles.expire(now)
        obstacles = self.obstacles.array()
        timeout = self._values["input_timeout"]
        fresh = is_fresh(now, self._pose_time, timeout) and is_fresh(now, self._legs_time, timeout)
        mode = blocking_mode(fresh, self._goal_pose is not None)
        self.result = None
        if mode is None:
            q = np.concatenate([self._pose, self._legs])
            q_goal = np.concatenate([self._goal_pose, self._goal_legs])
            with quiet_solver():  # OSQP prints from C on some solves
                self.result = self.controller.step(q, q_goal, obstacles)
            status = self.result.status
            balance_active = any(label.startswith("balance") for label in status.active)
            mode = self.logic.update(now, GoalError.of(q, q_goal), status.ok, self.result.q_dot,
                                     balance_active)
            self.detail = {Mode.SOLVER_FAILURE: status.reason,
                           Mode.BALANCE_LIMITED: ", ".join(a for a in status.active
                                                           if a.startswith("balance"))}.get(mode, "")
        else:
            self.logic.reset()
            self.detail = self._stale_detail(now, timeout) if mode is Mode.STALE_INPUT else \
                "no goal yet: publish one on goal_pose"
        self.mode = mode
        if mode in SAFE_MODES:
            self.publish_safe()
        else:
            u = self._within_hardware(self.result.u)
            self.wheel_pub.publish(float_array_msg(u[:4]))
            self.leg_pub.publish(float_array_msg(self._legs + self._dt * u[4:]))
        if self._pose_time is not None:
            self._latency.add(time.monotonic() - self._pose_time)
        self._publish_status(now, obstacles)

    def _within_hardware(self, u: np.ndarray) -> np.ndarray:
        """u scaled down uniformly (keeping it kinematically feasible) to u_lim_max; only binds
        when controller.enable_rate_limits is off."""
        ratio = float(np.max(np.abs(u) / self._u_lim_max))
        return u / ratio if ratio > 1.0 else u

    def publish_safe(self) -> None:
        """Wheels zero; legs held at their measured position (no leg command if never measured)."""
        self.wheel_pub.publish(float_array_msg(np.zeros(4)))
        if self._legs is not None:
            self.leg_pub.publish(float_array_msg(self._legs))

    # -- diagnostics and markers -------------------------------------------------------------

    def _state(self) -> KinematicState | None:
        if self.result is not None:
            return self.result.state
        if self._pose is None or self._legs is None:
            return None
        return evaluate(self.model, np.concatenate([self._pose, self._legs]))

    def _publish_status(self, now: float, obstacles: np.ndarray) -> None:
        diag_due = now - self._last_diag >= self._values["diagnostics_period"] or self.mode != self._diag_mode
        markers_due = now - self._last_markers >= self._values["markers_period"]
        if not (diag_due or markers_due):
            return
        state = self._state()
        h_b = balance_value(self.model, self.params, state) if state is not None else math.nan
        if diag_due:
            self._last_diag, self._diag_mode = now, self.mode
            self.diag_pub.publish(self._diagnostics(now, state, h_b, obstacles))
        if markers_due and state is not None:
            self._last_markers = now
            goal = None if self._goal_pose is None else np.concatenate([self._goal_pose, self._goal_legs])
            self.marker_pub.publish(markers.build(state, self.params, self.model.circle_radius, obstacles,
                                                  goal, h_b, self._frame, self.get_clock().now().to_msg()))

    def _diagnostics(self, now: float, state: KinematicState | None, h_b: float,
                     obstacles: np.ndarray) -> DiagnosticArray:
        values: dict[str, Any] = {"mode": self.mode.value, "h_balance": h_b,
                                  "min_clearance": clearance(self.model, state.q, obstacles)
                                  if state is not None else math.nan,
                                  "obstacles": len(obstacles)}
        if self._goal_pose is not None:
            q_goal = np.concatenate([self._goal_pose, self._goal_legs])
            values["goal"] = " ".join(f"{v:.4f}" for v in q_goal)
            if state is not None:
                error = GoalError.of(state.q, q_goal)
                values.update(error_xy=error.xy, error_theta=error.theta, error_legs=error.legs)
        if self.result is not None:
            status = self.result.status
            values.update(solve_time_ms=1e3 * status.solve_time, step_time_ms=1e3 * status.step_time,
                          solver_status=status.solver_status, iterations=status.iterations,
                          active=", ".join(status.active) or "none")
        for name, stamp in (("pose_age_s", self._pose_time), ("joint_states_age_s", self._legs_time)):
            values[name] = now - stamp if stamp is not None else math.inf
        for name, window in (("latency", self._latency), ("lateness", self._lateness)):
            p50, p99 = window.percentiles_ms()
            values.update({f"{name}_p50_ms": p50, f"{name}_p99_ms": p99})
        values.update(cycles=self.cycles, trigger=self._trigger, input_cycles=self.cycles_by["input"],
                      timer_cycles=self.cycles_by["timer"])
        message = self.mode.value + (f": {self.detail}" if self.detail else "")
        status_msg = DiagnosticStatus(
            level=LEVEL[SEVERITY[self.mode]], name=f"{self.get_name()}: controller",
            message=message, hardware_id="mirrax",
            values=[KeyValue(key=k, value=f"{v:.6g}" if isinstance(v, float) else str(v))
                    for k, v in values.items()])
        array = DiagnosticArray(status=[status_msg])
        array.header.stamp = self.get_clock().now().to_msg()
        return array


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def main(args: list[str] | None = None) -> int:
    # Own SIGINT/SIGTERM handling: rclpy's would shut the context down before the last command.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        node = SetpointNode()
    except ConfigError as exc:
        rclpy.logging.get_logger("setpoint_node").fatal(f"bad parameter: {exc}")
        rclpy.try_shutdown()
        return 2
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        node.publish_safe()
        for pub in (node.wheel_pub, node.leg_pub):
            pub.wait_for_all_acked(Duration(seconds=0.5))
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())

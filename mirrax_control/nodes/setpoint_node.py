"""setpoint_node: the set-point controller (one QP per cycle) between a pose, the leg joints
and the actuator command topics of ros2_control's forward command controllers.

Each cycle (by default run by a pose's arrival, at most at rate_hz, with the rate_hz timer as a
watchdog; `trigger`, nodes/schedule.py): q = [x, y, yaw (odom or pose), phi1, phi2
(joint_states)], q_goal from goal_pose and goal_legs, the world (circles and walls) from a file,
markers, a map and a scan; u = Controller.step(...). Wheels get u[:4]; the legs get positions
phi_cmd = phi + dt * u[4:] (the paper's experiment), q the measurement moved on to now by the
commands since its stamps (compensation.py), not the previous command: a blocked leg winds the
command up by at most an input age of motion. This node only wires ROS to the core: parameters
(setpoint_params.py), inputs (inputs.py), goals (goals.py), the world's sources (world_inputs.py:
obstacle markers, map, scan), markers (markers.py, world_markers.py) and diagnostics
(diagnostics.py) live in their own modules. Topics, QoS, units, parameters: msg_docs/setpoint_node.md.
"""
from __future__ import annotations

import math
import signal
import sys
import time
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import MarkerArray

from mirrax_control.config import ConfigError
from mirrax_control.constraints import balance_value
from mirrax_control.controller import Controller, StepResult
from mirrax_control.kinematics import KinematicState, evaluate
from mirrax_control.modes import (
    SAFE_MODES,
    SEVERITY,
    GoalError,
    Mode,
    ModeLogic,
    Tolerances,
    blocking_mode,
)
from mirrax_control.nodes import diagnostics, markers, ros_params, world_markers
from mirrax_control.nodes.compensation import Compensation, hold_time
from mirrax_control.nodes.conversions import (
    InvalidField,
    Throttle,
    float_array_msg,
    joint_positions,
)
from mirrax_control.nodes.goals import Rejected, goal_legs, goal_pose
from mirrax_control.nodes.inputs import Inputs, measured_at
from mirrax_control.nodes.margins import Margins
from mirrax_control.nodes.operator import OperatorInterface
from mirrax_control.nodes.planning_adapter import PlanningAdapter
from mirrax_control.nodes.pose_sources import SOURCES, read_pose
from mirrax_control.nodes.qos import COMMANDS, LATEST, RELIABLE
from mirrax_control.nodes.schedule import CycleSchedule
from mirrax_control.nodes.setpoint_params import NODE_PARAMETERS, check_u_lim, validate
from mirrax_control.nodes.world_inputs import WorldInputs
from mirrax_control.params import ControllerParams
from mirrax_control.planning.settings import PlanningSettings
from mirrax_control.solvers import quiet_solver
from mirrax_control.uncertainty import UncertaintyParams
from mirrax_control.world.clearance import clearance

WHEEL_TOPIC = "wheel_velocity_controller/commands"
LEG_TOPIC = "leg_position_controller/commands"


class SetpointNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("setpoint_node", **kwargs)
        defaults = {**ros_params.core_defaults("robot", "controller", "planning", "uncertainty"),
                    **{name: default for name, (default, _) in NODE_PARAMETERS.items()}}
        specs = {name: spec for name, (_, spec) in NODE_PARAMETERS.items()}
        self._values = ros_params.declare(self, defaults, specs)
        self.model, self.params, static, self._ports = validate(self._values)
        self.margins = Margins(self.model, UncertaintyParams.from_params(self._values),
                               lambda params: Controller(self.model, params, ports=self._ports,
                                                         hold=hold_time(self._values, params.dt)))
        self.controller = self.margins.build(self.margins.apply(self.params))
        self._frame = self._values["world_frame"]
        self._names = list(self._values["joint_names"])
        self._dt = self.params.dt
        self.logic = ModeLogic(*self._logic_settings())
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        self._goal_pose: np.ndarray | None = None
        self._goal_legs = np.asarray(self._values["initial_goal_legs"], dtype=float)
        self.mode = Mode.STALE_INPUT
        self.detail = "no input yet"
        self.result: StepResult | None = None
        self._windows = {name: diagnostics.Window(self._values["stats_window"])
                         for name in ("latency", "lateness")}
        self._throttle = Throttle()
        self._last_diag = self._last_markers = -math.inf
        self._diag_mode: Mode | None = None
        self.cycles_by = {"input": 0, "timer": 0}  # what ran them (timer: the watchdog in input mode)
        self._u_lim_max = np.asarray(self._values["u_lim_max"], dtype=float)  # read-only parameter
        self._trigger = self._values["trigger"]
        self._period = 1.0 / self._values["rate_hz"]
        self._schedule = CycleSchedule(self._period)
        self.planning = (None if self._values["planner"] == "none" else PlanningAdapter(
            self, self.model, self.params, PlanningSettings.from_params(self._values), self._frame, self._ports))

        # joint_states first: the executor takes ready subscriptions in creation order, so a
        # pose-triggered cycle sees the legs that arrived with it
        self._joint_sub = self.create_subscription(JointState, "joint_states", self._on_joints, LATEST)
        source = self._values["pose_source"]
        self._pose_sub = self.create_subscription(SOURCES[source], source, self._on_pose, LATEST)
        self.inputs = Inputs(self._pose_sub.topic_name, self._joint_sub.topic_name)
        self.compensation = Compensation(self.model, self.inputs, self._values)
        self.world_inputs = WorldInputs(self, self.model, self._values, static,
                                        lambda *report: self._report(*report))  # as the node's own
        self.world = self.world_inputs.world
        self.create_subscription(PoseStamped, "goal_pose", self._on_goal_pose, RELIABLE)
        self.create_subscription(JointState, "goal_legs", self._on_goal_legs, RELIABLE)
        self.wheel_pub = self.create_publisher(Float64MultiArray, WHEEL_TOPIC, COMMANDS)
        self.leg_pub = self.create_publisher(Float64MultiArray, LEG_TOPIC, COMMANDS)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", RELIABLE)
        self.marker_pub = self.create_publisher(MarkerArray, "~/markers", RELIABLE)
        self.operator = OperatorInterface(self, self.publish_safe, self._drop_goal)
        self._timer = self.create_timer(self._period, self._on_timer)
        self.get_logger().info(
            f"{self._values['rate_hz']:g} Hz (trigger {self._trigger}), pose from "
            f"{self._pose_sub.topic_name}, legs {self._names} from {self._joint_sub.topic_name}, "
            f"world frame {self._frame}, {len(static[0])} static obstacles and {len(static[1])} walls; "
            "waiting for a goal on goal_pose")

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
            self.controller = self.margins.build(self.margins.apply(self.params))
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

    def _seconds(self) -> float:  # the node's clock (s), that of the stamps
        return 1e-9 * self.get_clock().now().nanoseconds

    def _on_pose(self, msg: Any) -> None:
        """Odometry, PoseStamped or PoseWithCovarianceStamped (pose_sources.py)."""
        frame, topic = msg.header.frame_id, self._pose_sub.topic_name
        if frame != self._frame:
            self._report(topic + ":frame", f"{topic}: dropped: frame '{frame}', expected "
                         f"'{self._frame}' (world_frame)", "warn")
            return
        try:
            reading, stamp = read_pose(msg), measured_at(msg.header, self._seconds())
        except InvalidField as exc:
            self._report(topic + ":invalid", f"{topic}: dropped a message: {exc}")
            return
        now, age = time.monotonic(), min(self._seconds() - stamp, self._values["input_timeout"])
        self.inputs.take_pose(reading.pose, stamp)
        self.margins.take_pose(now, reading.covariance, age, self.compensation.enable)
        if self.inputs.legs is not None:
            self.world_inputs.take_pose(msg.header.stamp, np.concatenate([reading.pose, self.inputs.legs]))
        if self._trigger == "input":
            run, lateness = self._schedule.on_input(now)
            if run:
                self._cycle(now, lateness, "input")

    def _on_joints(self, msg: JointState) -> None:
        topic = self._joint_sub.topic_name
        try:
            values, missing = joint_positions(msg, self._names)
            stamp = measured_at(msg.header, self._seconds())
        except InvalidField as exc:
            self._report(topic + ":invalid", f"{topic}: dropped a message: {exc}")
            return
        if missing:
            self.inputs.lack_joints(missing, list(msg.name))
            self._report(topic + ":missing", f"{topic}: no position for joints "
                         f"{', '.join(missing)} (message has {', '.join(msg.name) or 'none'})", "warn")
            return
        self.inputs.take_legs(values, stamp)

    def _on_goal_pose(self, msg: PoseStamped) -> None:
        try:
            self._goal_pose = goal_pose(msg, self._frame)
        except Rejected as exc:
            self._report(exc.key, str(exc), exc.level)
            return
        self._new_goal()
        self.get_logger().info(f"goal pose x={self._goal_pose[0]:.3f} y={self._goal_pose[1]:.3f} "
                               f"yaw={self._goal_pose[2]:.3f}")

    def _on_goal_legs(self, msg: JointState) -> None:
        try:
            legs = goal_legs(msg, self._names, self._goal_legs, self.model.joint_lower,
                             self.model.joint_upper)
        except Rejected as exc:
            self._report(exc.key, str(exc), exc.level)
            return
        self._goal_legs = legs
        self._new_goal()
        self.get_logger().info(f"goal legs {self._names[0]}={legs[0]:.3f} {self._names[1]}={legs[1]:.3f}")

    def _drop_goal(self) -> bool:
        """~/cancel_goal: forget the goal pose (the node waits and holds); whether there was one."""
        had, self._goal_pose = self._goal_pose is not None, None
        return had

    def _new_goal(self) -> None:
        self.logic.reset()
        q_goal = self._q_goal()
        if self.planning is not None and q_goal is not None:
            self.planning.set_goal(q_goal, time.monotonic())

    # -- the cycle ---------------------------------------------------------------------------

    @property
    def cycles(self) -> int:
        """Control cycles run so far, by a pose or by the timer."""
        return sum(self.cycles_by.values())

    def _on_timer(self) -> None:
        """Trigger timer: every tick runs the cycle; input: only as the watchdog."""
        now = time.monotonic()
        if self._trigger == "input" and not self._schedule.watchdog_due(now):
            return
        until = self._timer.time_until_next_call()
        self._cycle(now, None if until is None else max(0.0, self._period - 1e-9 * until), "timer")

    def _cycle(self, now: float, lateness: float | None, source: str) -> None:
        """One control cycle at `now`, run by `source` (input or timer) `lateness` s late."""
        if lateness is not None:
            self._windows["lateness"].add(lateness)
        self.cycles_by[source] += 1
        self.world.expire(now)
        obstacles, walls = self.world.circles(), self.world.walls()
        timeout, clock = self._values["input_timeout"], self._seconds()
        mode = blocking_mode(self.inputs.fresh(clock, timeout), self._goal_pose is not None,
                             self.operator.stopped)
        self.result = None
        if mode is None:
            q = self.compensation.q(clock)
            q_goal = np.concatenate([self._goal_pose, self._goal_legs])
            target = q_goal if self.planning is None else self.planning.setpoint(q, now, obstacles, walls)
            if target is None:  # the planner's first plan not there yet, or the goal refused
                mode, self.detail = self.planning.hold()
                self.logic.reset()
        if mode is None:
            with quiet_solver():  # OSQP prints from C on some solves
                self.controller, self.result = self.margins.step(self.controller, self.params, now, q,
                                                                 target, obstacles, walls)
            status = self.result.status
            balance_active = any(label.startswith("balance") for label in status.active)
            mode = self.logic.update(now, GoalError.of(self.inputs.q(), q_goal), status.ok, self.result.q_dot,
                                     balance_active)  # reached by the measurement, not the prediction
            self.detail = {Mode.SOLVER_FAILURE: status.reason,
                           Mode.BALANCE_LIMITED: ", ".join(a for a in status.active
                                                           if a.startswith("balance"))}.get(mode, "")
        elif mode not in (Mode.PLANNING, Mode.GOAL_REFUSED):  # those have their detail
            self.logic.reset()
            self.detail = (self.inputs.stale_detail(clock, timeout) if mode is Mode.STALE_INPUT
                           else self.operator.detail if mode is Mode.STOPPED
                           else "no goal yet: publish one on goal_pose")
        self.mode = mode
        if mode in SAFE_MODES:
            self.publish_safe()
        else:
            u = self._within_hardware(self.result.u)
            self.wheel_pub.publish(float_array_msg(u[:4]))
            self.leg_pub.publish(float_array_msg(self.compensation.command(clock, q, u, self._dt)))
        if self.inputs.pose_time is not None:
            self._windows["latency"].add(self._seconds() - self.inputs.pose_time)
        self._publish_status(now, obstacles)

    def _within_hardware(self, u: np.ndarray) -> np.ndarray:
        """u scaled down uniformly (keeping it kinematically feasible) to u_lim_max; only binds
        when controller.enable_rate_limits is off."""
        ratio = float(np.max(np.abs(u) / self._u_lim_max))
        return u / ratio if ratio > 1.0 else u

    def publish_safe(self) -> None:
        """Wheels zero; legs held where they are (no leg command if never measured)."""
        legs = self.compensation.hold(self._seconds())
        self.wheel_pub.publish(float_array_msg(np.zeros(4)))
        if legs is not None:
            self.leg_pub.publish(float_array_msg(legs))

    # -- diagnostics and markers -------------------------------------------------------------

    def _state(self) -> KinematicState | None:
        if self.result is not None:
            return self.result.state
        if self.inputs.pose is None or self.inputs.legs is None:
            return None
        return evaluate(self.model, self.inputs.q())

    def _q_goal(self) -> np.ndarray | None:
        return None if self._goal_pose is None else np.concatenate([self._goal_pose, self._goal_legs])

    def _publish_status(self, now: float, obstacles: np.ndarray) -> None:
        diag_due = now - self._last_diag >= self._values["diagnostics_period"] or self.mode != self._diag_mode
        markers_due = now - self._last_markers >= self._values["markers_period"]
        if not (diag_due or markers_due):
            return
        state = self._state()
        h_b = balance_value(self.model, self.params, state) if state is not None else math.nan
        stamp = self.get_clock().now().to_msg()
        if diag_due:
            self._last_diag, self._diag_mode = now, self.mode
            self.diag_pub.publish(self._diagnostics(now, state, h_b, obstacles, stamp))
        if markers_due and state is not None:
            self._last_markers = now
            world = world_markers.build(self.world.sources(), state.q[:2], self._frame, stamp)
            self.marker_pub.publish(markers.build(state, self.params, self.model.circle_radius, world,
                                                  self._q_goal(), h_b, self._frame, stamp))

    def _diagnostics(self, now: float, state: KinematicState | None, h_b: float,
                     obstacles: np.ndarray, stamp: Any) -> DiagnosticArray:
        q = state.q if state is not None else None
        walls = self.world.walls().walls
        values: dict[str, Any] = {"mode": self.mode.value, "h_balance": h_b, "obstacles": len(obstacles),
                                  "min_clearance": clearance(self.model, q, obstacles, walls)
                                  if q is not None else math.nan}
        q_goal = self._q_goal()
        if q_goal is not None:
            values.update(diagnostics.goal_values(q, q_goal))
        if self.result is not None:
            values.update(diagnostics.step_values(self.result, self.controller))
        values.update(**self.inputs.ages(self._seconds()), **self.compensation.values())
        values.update(self.operator.values())
        if self.planning is not None:
            values.update(self.planning.values())
        values.update(self.margins.values())
        values.update(diagnostics.window_values(self._windows))
        values.update(cycles=self.cycles, trigger=self._trigger, input_cycles=self.cycles_by["input"],
                      timer_cycles=self.cycles_by["timer"])
        message = self.mode.value + (f": {self.detail}" if self.detail else "")
        array = diagnostics.status_array(f"{self.get_name()}: controller", SEVERITY[self.mode],
                                         message, values, stamp)
        array.status.append(self.world_inputs.status(f"{self.get_name()}: world", stamp))
        return array

    def destroy_node(self) -> None:
        if self.planning is not None:
            self.planning.close()
        super().destroy_node()


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def main(args: list[str] | None = None) -> int:
    # Own SIGINT/SIGTERM handling: rclpy's would shut the context down before the last command.
    # Both set here: a process started in the background of a script inherits SIGINT ignored.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _interrupt)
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

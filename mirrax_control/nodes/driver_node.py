"""driver_node: the six XM430-W350 servos of MIRRAX on one Dynamixel bus (Protocol 2.0).

Subscribes wheel_velocity_controller/commands and leg_position_controller/commands
(std_msgs/Float64MultiArray, ros2_control forward-command style); publishes joint_states, odom
and /diagnostics. A managed (lifecycle) node: nodes/driver_lifecycle.py. Topics, units, QoS
and parameters: msg_docs/driver_node.md.
"""
from __future__ import annotations

import math
import sys
import time
from collections import deque
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from mirrax_control.config import ConfigError
from mirrax_control.dynamixel import control_table as ct
from mirrax_control.dynamixel.bus import BusError, PortLost
from mirrax_control.dynamixel.chain import (
    HARDWARE_ERROR_ACTIONS,
    JOINT_NAMES,
    LEGS,
    ChainConfig,
    ServoChain,
)
from mirrax_control.dynamixel.units import JointScale
from mirrax_control.model import load_model
from mirrax_control.nodes.conversions import InvalidField, float_array
from mirrax_control.nodes.driver_commands import LEG_VALUES, WHEEL_VALUES, Commands
from mirrax_control.nodes.driver_lifecycle import DriverLifecycle
from mirrax_control.nodes.qos import COMMANDS, RELIABLE, published_at
from mirrax_control.odometry import WheelOdometry, encoder_rates

WHEEL_TOPIC = "wheel_velocity_controller/commands"
LEG_TOPIC = "leg_position_controller/commands"
BAUDRATES = (9600, 57600, 115200, 1000000, 2000000, 3000000, 4000000)
RUNTIME_PARAMETERS = ("torque_enabled", "command_timeout", "on_hardware_error")


def _float_range(lo: float, hi: float) -> list[FloatingPointRange]:
    return [FloatingPointRange(from_value=lo, to_value=hi)]


def _int_range(lo: int, hi: int, step: int = 1) -> list[IntegerRange]:
    return [IntegerRange(from_value=lo, to_value=hi, step=step)]


# name: (default, description, extra descriptor fields)
PARAMETERS: dict[str, tuple[Any, str, dict[str, Any]]] = {
    "port": ("/dev/ttyUSB0", "serial device of the U2D2 (or the emulator's link)", {}),
    "autostart": (True, "configure and activate at start (false: wait for lifecycle transitions)", {}),
    "baudrate": (1000000, f"bus baud rate, one of {BAUDRATES}", {}),
    "ids": ([1, 2, 3, 4, 5, 6], "servo IDs in the order wheel1..wheel4, phi1, phi2", {}),
    "direction_sign": ([1, 1, 1, 1, 1, 1], "+1/-1 per servo: joint direction vs servo CCW", {}),
    "position_offset": ([0.0] * 6, "joint angle (rad) at servo position 0, per servo", {}),
    "rate_hz": (50.0, "control cycle rate (Hz)", {"floating_point_range": _float_range(1.0, 500.0)}),
    "command_timeout": (0.2, "commands older than this (s): wheels stop, legs hold",
                        {"floating_point_range": _float_range(0.01, 10.0)}),
    "on_hardware_error": ("torque_off", f"on a servo hardware error: {' | '.join(HARDWARE_ERROR_ACTIONS)}", {}),
    "torque_enabled": (True, "torque of all servos (set false to make them limp)", {}),
    "keep_leg_torque_on_shutdown": (False, "on shutdown keep the legs' torque on", {}),
    "publish_odom": (True, "integrate and publish wheel odometry on odom", {}),
    "odom_frame": ("odom", "frame of the odometry pose", {}),
    "base_frame": ("base_link", "child frame of the odometry", {}),
    "robot_config": ("", ("robot parameter file: robot.gear_ratio per servo and the kinematics of "
                          "odom ('' = packaged config/mirrax.yaml)"), {}),
    "wheel_velocity_limit": (1.6, "wheel rate limit (rad/s at the wheel); also the servo Velocity Limit",
                             {"floating_point_range": _float_range(0.01, 10.0)}),
    "leg_velocity": (0.5, "leg joint speed (rad/s), written as the legs' Profile Velocity",
                     {"floating_point_range": _float_range(0.01, 5.0)}),
    "leg_position_min": ([-0.1, -3.2], "lower limits of phi1, phi2 (rad)", {}),
    "leg_position_max": ([3.2, 0.1], "upper limits of phi1, phi2 (rad)", {}),
    "leg_range_margin": (0.1, ("how far (rad) beyond leg_position_min/max a limp leg can be at power-up: "
                               "the range in which a reading must have one angle"),
                         {"floating_point_range": _float_range(0.0, 1.0)}),
    "leg_operating_mode": (4, "legs' Operating Mode: 3 position (one motor turn) or 4 extended position",
                           {"integer_range": _int_range(3, 4)}),
    "bus_watchdog_ms": (100, "servo bus watchdog (ms, multiple of 20): wheels stop if the bus is silent",
                        {"integer_range": _int_range(20, 2540, 20)}),
    "health_rate_hz": (5.0, "rate of the hardware error and current/voltage/temperature reads (Hz)",
                       {"floating_point_range": _float_range(0.1, 50.0)}),
    "diagnostics_rate_hz": (1.0, "rate of /diagnostics (Hz)", {"floating_point_range": _float_range(0.1, 10.0)}),
    "max_missed_reads": (3, "consecutive failed reads before a servo counts as not responding",
                         {"integer_range": _int_range(1, 100)}),
    "timeout_margin_ms": (4.0, "status packet timeout beyond wire time and USB latency (ms)",
                          {"floating_point_range": _float_range(0.5, 100.0)}),
    "init_timeout_margin_ms": (250.0, "status packet timeout margin while connecting (ms; at least timeout_margin_ms)",
                               {"floating_point_range": _float_range(0.5, 10000.0)}),
    "reconnect_backoff_max": (2.0, "longest wait between reconnection attempts (s)",
                              {"floating_point_range": _float_range(0.1, 60.0)}),
}


class DriverNode(DriverLifecycle):
    def __init__(self) -> None:
        super().__init__("driver_node")
        for name, (default, text, extra) in PARAMETERS.items():
            self.declare_parameter(name, default, ParameterDescriptor(
                description=text, read_only=name not in RUNTIME_PARAMETERS, **extra))
        p = {name: self.get_parameter(name).value for name in PARAMETERS}
        self.p = p
        model = load_model(p["robot_config"] or None)  # the one source of the gear ratios
        self.chain = ServoChain(self._chain_config(p, model.gear_ratio.tolist()), self._log)
        self.chain.torque_enabled = p["torque_enabled"]
        self.chain.hardware_error_action = p["on_hardware_error"]
        self.command_timeout = p["command_timeout"]
        self.period = 1.0 / p["rate_hz"]
        self.odometry = WheelOdometry(model) if p["publish_odom"] else None
        self._health_every = max(2, round(p["rate_hz"] / p["health_rate_hz"]))
        self._odom_dt_max = p["bus_watchdog_ms"] / 1000.0 + self.period
        self._torque_request: bool | None = None
        cfg = self.chain.cfg
        self.commands = Commands(cfg.wheel_velocity_limit, cfg.leg_min, cfg.leg_max)
        self._cycle_times: deque[float] = deque(maxlen=max(100, int(10 * p["rate_hz"])))
        self._cycles = self._overruns = self._rejected = self._reconnects = 0
        self._reject_logged: dict[str, float] = {}
        self._backoff, self._next_attempt = 0.1, 0.0
        self._last_error = ""
        self._last_read: float | None = None
        self._last_wheels = np.zeros(4)  # each wheel's last angle read (rad) and its time (s)
        self._wheel_times = np.zeros(4)
        self._next_recover = self._next_diag = 0.0

        self.add_on_set_parameters_callback(self._on_set_parameters)
        # keep last 1: a backlog of old commands is never executed one by one (nodes/qos.py)
        self.create_subscription(Float64MultiArray, WHEEL_TOPIC, self._on_wheel_command, COMMANDS)
        self.create_subscription(Float64MultiArray, LEG_TOPIC, self._on_leg_command, COMMANDS)
        self.joint_pub = self.create_publisher(JointState, "joint_states", qos_profile_sensor_data)
        self.odom_pub = self.create_publisher(Odometry, "odom", qos_profile_sensor_data)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", RELIABLE)

    # --- configuration ---------------------------------------------------------------------
    def _chain_config(self, p: dict[str, Any], gears: list[float]) -> ChainConfig:
        """The bus setup from the parameters; gears: motor turns per output turn (robot.gear_ratio,
        validated > 0 by the model)."""
        def vector(name: str, length: int) -> list[float]:
            value = list(p[name])
            if len(value) != length or not all(math.isfinite(v) for v in value):
                raise ConfigError(f"parameter {name}: expected {length} finite numbers, got {value}")
            return value

        ids = [int(i) for i in vector("ids", 6)]
        if len(set(ids)) != 6 or not all(0 <= i <= 252 for i in ids):
            raise ConfigError(f"parameter ids: expected 6 distinct IDs in 0..252, got {ids}")
        signs = vector("direction_sign", 6)
        if any(s not in (1, -1) for s in signs):
            raise ConfigError(f"parameter direction_sign: each entry must be 1 or -1, got {signs}")
        if p["baudrate"] not in BAUDRATES:
            raise ConfigError(f"parameter baudrate: {p['baudrate']} is not one of {BAUDRATES}")
        if p["on_hardware_error"] not in HARDWARE_ERROR_ACTIONS:
            raise ConfigError(f"parameter on_hardware_error: {p['on_hardware_error']!r} is not one of "
                              f"{HARDWARE_ERROR_ACTIONS}")
        lo, hi = vector("leg_position_min", 2), vector("leg_position_max", 2)
        if any(a >= b for a, b in zip(lo, hi, strict=True)):
            raise ConfigError(f"parameters leg_position_min {lo} / leg_position_max {hi}: min must be below max")
        if p["bus_watchdog_ms"] < 2000.0 / p["rate_hz"]:
            raise ConfigError(f"parameter bus_watchdog_ms: {p['bus_watchdog_ms']} ms is shorter than two "
                              f"cycles at rate_hz {p['rate_hz']}")
        scales = tuple(JointScale(int(s), g, o) for s, g, o in
                       zip(signs, gears, vector("position_offset", 6), strict=True))
        cfg = ChainConfig(
            port=p["port"], baudrate=p["baudrate"], ids=tuple(ids), scales=scales,
            leg_mode=p["leg_operating_mode"], wheel_velocity_limit=p["wheel_velocity_limit"],
            leg_velocity=p["leg_velocity"], leg_min=(lo[0], lo[1]), leg_max=(hi[0], hi[1]),
            watchdog_ms=p["bus_watchdog_ms"], max_missed=p["max_missed_reads"],
            timeout_margin_ms=p["timeout_margin_ms"],
            init_margin_ms=p["init_timeout_margin_ms"], leg_margin=p["leg_range_margin"])
        limit_raw = max(abs(scales[j].velocity_to_raw(cfg.wheel_velocity_limit)) for j in range(4))
        if limit_raw > 1023:
            raise ConfigError(f"parameter wheel_velocity_limit: {cfg.wheel_velocity_limit} rad/s needs "
                              f"{limit_raw} velocity units at the motor, above the servo's 1023")
        if cfg.leg_mode == ct.MODE_POSITION:
            for leg, j in enumerate(LEGS):
                ticks = sorted(scales[j].position_to_raw(v) for v in (lo[leg], hi[leg]))
                if ticks[0] < 0 or ticks[1] >= ct.TICKS_PER_TURN:
                    raise ConfigError(
                        f"parameters leg_position_min/max of {JOINT_NAMES[j]} ({lo[leg]}..{hi[leg]} rad) "
                        f"map to servo ticks {ticks}, outside one motor turn (0..4095) of "
                        "leg_operating_mode 3: use mode 4 or change position_offset")
        return cfg

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for param in params:
            if param.name == "on_hardware_error" and param.value not in HARDWARE_ERROR_ACTIONS:
                return SetParametersResult(successful=False, reason=(
                    f"on_hardware_error must be one of {HARDWARE_ERROR_ACTIONS}, got {param.value!r}"))
        for param in params:
            if param.name == "torque_enabled":
                self._torque_request = bool(param.value)
            elif param.name == "command_timeout":
                self.command_timeout = float(param.value)
            elif param.name == "on_hardware_error":
                self.chain.hardware_error_action = param.value
        return SetParametersResult(successful=True)

    def _log(self, level: str, message: str) -> None:
        # one call site per severity: rclpy's logger refuses a severity change at one site
        if level == "error":
            self.get_logger().error(message)
        elif level == "warn":
            self.get_logger().warning(message)
        else:
            self.get_logger().info(message)

    # --- commands --------------------------------------------------------------------------
    def _checked(self, msg: Float64MultiArray, topic: str, names: str, length: int) -> np.ndarray | None:
        try:
            return float_array(msg, length, names)
        except InvalidField as problem:
            self._rejected += 1
            now = time.monotonic()
            if now - self._reject_logged.get(topic, -math.inf) >= 1.0:  # throttled per topic
                self._reject_logged[topic] = now
                self.get_logger().error(f"{topic}: {problem}; command rejected")
            return None

    def _on_wheel_command(self, msg: Float64MultiArray, info: dict[str, int]) -> None:
        values = self._checked(msg, WHEEL_TOPIC, WHEEL_VALUES, 4)
        # aged since it was published (command_timeout)
        if values is not None and self.commands.take_wheels(values, published_at(self, info)):
            self.get_logger().warning(f"{WHEEL_TOPIC}: {values.tolist()} clamped to wheel_velocity_limit "
                                      f"{self.commands.wheel_limit} rad/s", throttle_duration_sec=1.0)

    def _on_leg_command(self, msg: Float64MultiArray, info: dict[str, int]) -> None:
        values = self._checked(msg, LEG_TOPIC, LEG_VALUES, 2)
        if values is not None and self.commands.take_legs(values, published_at(self, info)):
            cfg = self.chain.cfg
            self.get_logger().warning(f"{LEG_TOPIC}: {values.tolist()} clamped to the limits "
                                      f"{cfg.leg_min}..{cfg.leg_max}", throttle_duration_sec=1.0)

    # --- cycle -----------------------------------------------------------------------------
    def _cycle(self) -> None:
        now = time.monotonic()
        if not self.chain.connected:
            self._reconnect(now)
        else:
            try:
                self._io_cycle(now)
            except PortLost as exc:
                self._last_error = str(exc)
                self.get_logger().error(f"{exc}: reconnecting")
                self.chain.disconnect()
                self._backoff, self._next_attempt = 0.1, now + 0.1
            except BusError as exc:  # one failed transfer: the next cycle writes the goals again
                self._last_error = str(exc)
                self.get_logger().error(f"cycle failed: {exc}", throttle_duration_sec=1.0)
        if now >= self._next_diag:
            self._next_diag = now + 1.0 / self.p["diagnostics_rate_hz"]
            self._publish_diagnostics()

    def _io_cycle(self, now: float) -> None:
        if self._torque_request is not None:
            self.chain.set_torque(self._torque_request)
            self._log("info", f"torque {'enabled' if self._torque_request else 'disabled'}")
            self._torque_request = None
        if now >= self._next_recover:
            self._next_recover = now + 1.0
            self.chain.recover()
        wheels, legs, just_stale = self.commands.goals(now, self.command_timeout, self.chain.position[4:6])
        if just_stale:
            self.get_logger().warning(f"{WHEEL_TOPIC}: no command for {self.command_timeout} s, wheels stopped")
        phase = self._cycles % self._health_every
        health = 1 if phase == 0 else 2 if phase == self._health_every // 2 else 0
        t0 = time.perf_counter()
        self.chain.cycle(wheels, legs, health)
        elapsed = time.perf_counter() - t0
        self._cycle_times.append(elapsed)
        self._cycles += 1
        self._overruns += elapsed > self.period
        self._publish_state(now)

    def _reconnect(self, now: float) -> None:
        if now < self._next_attempt:
            return
        try:
            self.chain.connect(strict=False)
        except BusError as exc:
            self._last_error = str(exc)
            self.get_logger().warning(f"reconnect failed ({exc}); next try in {self._backoff:.1f} s",
                                      throttle_duration_sec=2.0)
            self._next_attempt = now + self._backoff
            self._backoff = min(2.0 * self._backoff, self.p["reconnect_backoff_max"])
            return
        self._reconnects += 1
        self.commands.release_hold()
        self._last_read = None
        self.get_logger().info(f"reconnected to {self.p['port']}: servos re-initialised, resuming")

    # --- output ----------------------------------------------------------------------------
    def _publish_state(self, now: float) -> None:
        stamp = self.get_clock().now().to_msg()
        js = JointState()
        js.header.stamp = stamp
        js.name = list(JOINT_NAMES)
        js.position = self.chain.position.tolist()
        js.velocity = self.chain.velocity.tolist()
        self.joint_pub.publish(js)
        if self.odometry is None:
            return
        # the wheels' angle increments since their last reading (a stalled cycle's whole dt
        # counts; a servo that missed reads adds its increment when it answers again); a wheel
        # whose count restarted: the rate it reads, for at most the time the bus watchdog lets
        # the wheels run unattended
        wheels = self.chain.position[:4].copy()
        answered = np.array([self.chain.status[j].responding for j in range(4)])
        dt = 0.0 if self._last_read is None else now - self._last_read
        rates = np.zeros(4)
        if dt > 0.0:
            read = self.chain.velocity[:4] * min(1.0, self._odom_dt_max / dt)
            rates = np.where(answered, encoder_rates(
                self._last_wheels, wheels, dt, 2.0 * self.chain.cfg.wheel_velocity_limit, read,
                now - self._wheel_times), 0.0)
        else:
            self._last_wheels, self._wheel_times = wheels, np.full(4, now)
        self._last_read = now
        self._last_wheels = np.where(answered, wheels, self._last_wheels)
        self._wheel_times = np.where(answered, now, self._wheel_times)
        self.odometry.update(np.concatenate([rates, self.chain.velocity[4:6]]), dt, self.chain.position[4:6])
        x, y, theta = self.odometry.pose
        vx, vy, wz = self.odometry.twist
        odom = Odometry()
        odom.header.stamp = stamp
        odom.header.frame_id = self.p["odom_frame"]
        odom.child_frame_id = self.p["base_frame"]
        odom.pose.pose.position.x, odom.pose.pose.position.y = x, y
        odom.pose.pose.orientation.z, odom.pose.pose.orientation.w = math.sin(theta / 2), math.cos(theta / 2)
        odom.twist.twist.linear.x, odom.twist.twist.linear.y = vx, vy
        odom.twist.twist.angular.z = wz
        self.odom_pub.publish(odom)

    def _publish_diagnostics(self) -> None:
        chain = self.chain
        times = np.array(self._cycle_times) * 1000.0
        missing = [st.name for st in chain.status if not st.responding]
        faulty = [st.name for st in chain.status if st.hardware_error]
        bus = DiagnosticStatus(name="driver_node: bus", hardware_id=self.p["port"])
        if not chain.connected:
            bus.level, bus.message = DiagnosticStatus.ERROR, f"port lost, reconnecting: {self._last_error}"
        elif missing or faulty:
            bus.level = DiagnosticStatus.WARN
            bus.message = f"not responding: {missing}; hardware error: {faulty}"
        else:
            bus.level, bus.message = DiagnosticStatus.OK, "all servos responding"
        stats = {
            "connected": chain.connected, "baudrate": self.p["baudrate"],
            "cycle_time_median_ms": f"{np.median(times):.3f}" if len(times) else "nan",
            "cycle_time_p99_ms": f"{np.percentile(times, 99):.3f}" if len(times) else "nan",
            "cycle_time_max_ms": f"{times.max():.3f}" if len(times) else "nan",
            "cycle_period_ms": f"{self.period * 1000.0:.3f}", "cycles": self._cycles,
            "cycle_overruns": self._overruns, "sync_read_retries": chain.retries,
            "packet_errors": sum(st.packet_errors for st in chain.status),
            "reconnects": self._reconnects, "rejected_commands": self._rejected,
            "latency_timer": chain.latency_message,
        }
        bus.values = [KeyValue(key=k, value=str(v)) for k, v in stats.items()]
        array = DiagnosticArray(status=[bus])
        array.header.stamp = self.get_clock().now().to_msg()
        for st in chain.status:
            s = DiagnosticStatus(name=f"driver_node: {st.name} (ID {st.dxl_id})",
                                 hardware_id=f"dynamixel ID {st.dxl_id}")
            if st.hardware_error:
                s.level = DiagnosticStatus.ERROR
                s.message = "hardware error: " + ", ".join(ct.hardware_error_names(st.hardware_error))
            elif not st.responding:
                s.level, s.message = DiagnosticStatus.ERROR, st.message
            else:
                s.level, s.message = DiagnosticStatus.OK, "OK"
            s.values = [KeyValue(key=k, value=str(v)) for k, v in {
                "responding": st.responding, "voltage_V": f"{st.voltage:.1f}",
                "temperature_C": f"{st.temperature:.0f}", "current_A": f"{st.current:.3f}",
                "hardware_error_bits": f"0x{st.hardware_error:02x}", "packet_errors": st.packet_errors,
                "reboots": st.reboots}.items()]
            array.status.append(s)
        self.diag_pub.publish(array)

    def shutdown_hardware(self) -> None:
        self.chain.shutdown(self.p["keep_leg_torque_on_shutdown"])


def main(args: list[str] | None = None) -> None:
    rclpy.init(args=args)
    try:
        node = DriverNode()
    except (ConfigError, ParameterException) as exc:
        print(f"driver_node: invalid parameter: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        sys.exit(2)
    code = 0
    try:
        if node.p["autostart"] and not node.autostart():
            code = 1  # configure or activate failed (logged; the cycle survives bus errors)
        else:
            rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:  # rclpy's RCLError "context is invalid": SIGINT came amid a callback
        if node.context.ok():
            raise
    finally:  # whatever stopped the node, even mid-transfer: wheels zero, torque off
        node.shutdown_hardware()
        node.destroy_node()
        rclpy.try_shutdown()
    if code:
        sys.exit(code)


if __name__ == "__main__":
    main()

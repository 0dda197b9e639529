"""driver_node (subprocess, real DDS) against the emulated servo chain through dynamixel_sdk.

Expected servo values are worked by hand from the e-Manual's units (0.229 rpm a velocity unit,
4096 ticks a turn), not with the driver's own scaling. Waits are on conditions, bounded.
"""
import math
import os
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from dxl_fixtures import DriverProcess, emulated_bus, wait_for
from nav_msgs.msg import Odometry
from rcl_interfaces.srv import SetParameters
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from mirrax_control.dynamixel import control_table as ct
from mirrax_control.dynamixel.emulator import Emulator
from mirrax_control.kinematics import configuration_rate
from mirrax_control.model import load_model

DOMAIN = 62
SIGNS = [1, -1, 1, -1, 1, -1]
OFFSETS = [0.0, 0.0, 0.0, 0.0, 0.5, -0.5]
GEARS = [2.5, 2.5, 2.5, 2.5, 3.0, 2.0]  # robot.gear_ratio of the rig's robot_config (not the default 3)
# The emulated servos power up at shaft 2048 ticks (half a turn): phi1 = pi / 3 + 0.5 = 1.547 rad,
# phi2 = -pi / 2 - 0.5 = -2.071 rad, both angles the leg_angle rule reads unambiguously.
WHEEL_IDS, LEG_IDS = [1, 2, 3, 4], [5, 6]
CONFIG = Path(__file__).resolve().parents[1] / "config" / "mirrax.yaml"
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"


class Probe:
    """A test node in its own context: command publishers, state/diagnostics subscribers."""

    def __init__(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=DOMAIN)
        self.node = rclpy.create_node("driver_test_probe", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.joint_state: JointState | None = None
        self.odom: Odometry | None = None
        self.diag: dict[str, DiagnosticStatus] = {}
        self.joint_count = 0
        self.node.create_subscription(JointState, "joint_states", self._on_joint, qos_profile_sensor_data)
        self.node.create_subscription(Odometry, "odom", self._on_odom, qos_profile_sensor_data)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, QoSProfile(depth=10))
        self.wheel_pub = self.node.create_publisher(
            Float64MultiArray, "wheel_velocity_controller/commands", QoSProfile(depth=10))
        self.leg_pub = self.node.create_publisher(
            Float64MultiArray, "leg_position_controller/commands", QoSProfile(depth=10))
        self.params = self.node.create_client(SetParameters, "/driver_node/set_parameters")

    def _on_joint(self, msg: JointState) -> None:
        self.joint_state, self.joint_count = msg, self.joint_count + 1

    def _on_odom(self, msg: Odometry) -> None:
        self.odom = msg

    def _on_diag(self, msg: DiagnosticArray) -> None:
        self.diag.update({s.name: s for s in msg.status})

    def spin(self, timeout: float) -> None:
        self.executor.spin_once(timeout_sec=timeout)

    def wait(self, predicate: Callable[[], object], timeout: float) -> object:
        return wait_for(predicate, timeout, poll=0.01, spin=self.spin)

    def drive(self, wheels: list[float] | None, legs: list[float] | None,
              until: Callable[[], object], timeout: float) -> object:
        """Publish the commands at 20 Hz (fresh for the driver) until `until` holds."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if wheels is not None:
                self.wheel_pub.publish(Float64MultiArray(data=wheels))
            if legs is not None:
                self.leg_pub.publish(Float64MultiArray(data=legs))
            end = time.monotonic() + 0.05
            while time.monotonic() < end:
                self.spin(0.01)
            if until():
                return True
        return until()

    def value(self, name: str, key: str) -> str | None:
        status = self.diag.get(name)
        return next((kv.value for kv in status.values if kv.key == key), None) if status else None

    def set_param(self, name: str, value: object) -> bool:
        assert self.params.wait_for_service(timeout_sec=5.0)
        future = self.params.call_async(SetParameters.Request(
            parameters=[Parameter(name, value=value).to_parameter_msg()]))
        self.executor.spin_until_future_complete(future, timeout_sec=5.0)
        return bool(future.done() and future.result().results[0].successful)

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Emulator, DriverProcess, Probe]]:
    tmp = tmp_path_factory.mktemp("driver")
    robot = tmp / "robot.yaml"  # the packaged file with other gear ratios: the driver's only source
    robot.write_text(CONFIG.read_text().replace("gear_ratio: [3.0, 3.0, 3.0, 3.0, 3.0, 3.0]",
                                                f"gear_ratio: {GEARS}"))
    assert f"gear_ratio: {GEARS}" in robot.read_text()
    with emulated_bus(tmp) as emulator:
        # in-process emulator thread: allow for GIL hand-over delays in the status timeout
        driver = DriverProcess(emulator.port, tmp / "driver.log", DOMAIN, direction_sign=SIGNS,
                               position_offset=OFFSETS, timeout_margin_ms=100.0,
                               init_timeout_margin_ms=2000.0, robot_config=robot)
        probe = Probe()
        try:
            if not probe.wait(lambda: probe.joint_count > 2 and probe.diag, 30.0):
                pytest.fail("driver_node did not start:\n" + driver.output())
            yield emulator, driver, probe
        finally:
            probe.close()
            driver.stop()


def bus_value(probe: Probe, key: str) -> str | None:
    return probe.value("driver_node: bus", key)


def test_startup_configures_servos(rig) -> None:
    emulator, driver, _ = rig
    for dxl_id in WHEEL_IDS + LEG_IDS:
        mode = ct.MODE_VELOCITY if dxl_id in WHEEL_IDS else ct.MODE_EXTENDED_POSITION
        assert emulator.value(dxl_id, ct.OPERATING_MODE) == mode
        assert emulator.value(dxl_id, ct.RETURN_DELAY_TIME) == 0
        # 100 ms in 20 ms units: 5 armed, -1 once it ran out (the driver process stalled 100 ms
        # between two cycles on a busy machine); a watchdog never armed reads 0
        assert emulator.value(dxl_id, ct.BUS_WATCHDOG) in (5, -1)
        assert emulator.value(dxl_id, ct.TORQUE_ENABLE) == 1
        assert emulator.value(dxl_id, ct.DRIVE_MODE) == 0
    # 1.6 rad/s x 2.5 = 4 rad/s = 38.2 rpm = 166.8 units; legs 0.5 rad/s x 3 = 62.5, x 2 = 41.7
    assert [emulator.value(i, ct.VELOCITY_LIMIT) for i in range(1, 7)] == [167] * 4 + [63, 42]
    assert [emulator.value(i, ct.PROFILE_VELOCITY) for i in LEG_IDS] == [63, 42]
    # EEPROM written with torque off only (a goal refused in a bus watchdog error is another matter)
    assert [w for w in emulator.rejected_writes if w[2] == ct.ERROR_ACCESS] == []
    assert "not a USB serial device" in driver.output()


def test_commands_reach_goals_in_servo_units(rig) -> None:
    emulator, _, probe = rig
    wheels, legs = [0.5, -0.8, 1.2, 0.3], [0.3, -0.4]
    # motor rad/s = omega x 2.5 x sign = 1.25, 2.0, 3.0, -0.75 -> rpm x 60 / 2 pi / 0.229 units
    want_v = [52, 83, 125, -31]
    # ticks = (phi - offset) x gear x sign x 4096 / 2 pi: (0.3 - 0.5) x 3 = -0.6 rad -> -391.1;
    # (-0.4 + 0.5) x 2 x -1 = -0.2 rad -> -130.4
    want_p = [-391, -130]

    def goals_reached() -> bool:
        return ([emulator.value(i, ct.GOAL_VELOCITY) for i in WHEEL_IDS] == want_v
                and [emulator.value(i, ct.GOAL_POSITION) for i in LEG_IDS] == want_p)

    def state_follows() -> bool:
        js = probe.joint_state
        return (js is not None and np.allclose(js.velocity[:4], wheels, atol=0.01)
                and np.allclose(js.position[4:], legs, atol=0.01))

    assert probe.drive(wheels, legs, goals_reached, 10.0)
    assert probe.drive(wheels, legs, state_follows, 10.0), probe.joint_state
    assert probe.joint_state.name == ["wheel1", "wheel2", "wheel3", "wheel4", "phi1", "phi2"]
    p0 = np.array(probe.joint_state.position[:4])
    probe.drive(wheels, legs, lambda: False, 0.5)
    moved = np.array(probe.joint_state.position[:4]) - p0
    assert np.all(np.sign(moved) == np.sign(wheels))


def test_invalid_commands_are_rejected(rig) -> None:
    emulator, driver, probe = rig
    before = [emulator.value(i, ct.GOAL_VELOCITY) for i in WHEEL_IDS]
    probe.drive([9.0, 9.0, 9.0], [0.1, math.nan], lambda: False, 0.3)
    assert probe.wait(lambda: "data has 3 values" in driver.output() and "data[1] = nan" in driver.output(), 10.0)
    out = driver.output()
    assert "wheel_velocity_controller/commands: field data has 3 values, expected 4" in out
    assert "leg_position_controller/commands: field data[1] = nan is not finite" in out
    assert all(abs(v) < 938 for v in before)  # 9 rad/s x 2.5 = 214.9 rpm = 938.4 units
    # each wheel keeps its last valid goal or is stopped by the stale-command rule (per wheel: a
    # servo re-initialised on a busy machine skips a cycle's write, seen as [52, 0, 0, 0])
    after = [emulator.value(i, ct.GOAL_VELOCITY) for i in WHEEL_IDS]
    assert all(v in (b, 0) for v, b in zip(after, before, strict=True)), (before, after)
    assert probe.wait(lambda: int(bus_value(probe, "rejected_commands") or 0) >= 2, 10.0)


def test_out_of_limit_leg_commands_are_clamped(rig) -> None:
    emulator, driver, probe = rig

    def goals() -> list[int]:
        return [emulator.value(i, ct.GOAL_POSITION) for i in LEG_IDS]

    # phi1 max 3.2: (3.2 - 0.5) x 3 = 8.1 rad = 5280.4 ticks; phi2 min -3.2: (-3.2 + 0.5) x 2 x -1
    # = 5.4 rad = 3520.3 ticks
    assert probe.drive(None, [5.0, -5.0], lambda: goals() == [5280, 3520], 10.0), goals()
    # phi1 min -0.1: -0.6 x 3 = -1.8 rad = -1173.4; phi2 max 0.1: 0.6 x 2 x -1 = -1.2 rad = -782.3
    assert probe.drive(None, [-5.0, 5.0], lambda: goals() == [-1173, -782], 10.0), goals()
    assert "[5.0, -5.0] clamped to the limits" in driver.output()


def test_out_of_limit_wheel_commands_are_clamped(rig) -> None:
    emulator, driver, probe = rig

    def goals() -> list[int]:
        return [emulator.value(i, ct.GOAL_VELOCITY) for i in WHEEL_IDS]

    # clamped to wheel_velocity_limit 1.6 rad/s before the conversion (1e308 x 2.5 is inf, which
    # no unit holds): 1.6 x 2.5 = 4 rad/s = 166.8 units, times the sign [1, -1, 1, -1]; the last,
    # in the limit: -0.5 x 2.5 x -1 = 1.25 rad/s = 52.1 units
    assert probe.drive([1e308, -1e308, 5.0, -0.5], None, lambda: goals() == [167, 167, 167, 52], 10.0), goals()
    assert driver.proc.poll() is None, driver.output()[-2000:]
    assert "clamped to wheel_velocity_limit 1.6 rad/s" in driver.output()


def test_stale_commands_stop_wheels(rig) -> None:
    """One command alone, so that the stop can only be its own timeout's: not before
    command_timeout (0.2 s) after it was published (the driver ages it from its publish stamp),
    whatever the load. A stall that lets it go stale before the driver writes it leaves the wheels
    at zero: then another (bounded)."""
    emulator, _, probe = rig

    def still() -> bool:
        return all(emulator.value(i, ct.GOAL_VELOCITY) == 0 for i in WHEEL_IDS)

    moved = False
    for _ in range(5):
        assert probe.wait(still, 10.0)
        sent = time.monotonic()
        probe.wheel_pub.publish(Float64MultiArray(data=[1.0] * 4))
        moved = probe.wait(lambda: emulator.value(1, ct.GOAL_VELOCITY) != 0, 2.0)
        if moved:
            break
    assert moved
    stopped = probe.wait(still, 10.0)
    elapsed = time.monotonic() - sent
    print(f"\nwheels stopped {elapsed * 1000:.0f} ms after the command (timeout 200 ms + 20 ms cycle)")
    # 5 ms: the driver's conversion of the publish stamp to its monotonic clock
    assert stopped and elapsed >= 0.2 - 0.005


def test_lost_and_corrupt_status_packets_are_retried(rig) -> None:
    emulator, _, probe = rig
    for inject in (lambda: emulator.drop_status(1, dxl_id=3), lambda: emulator.corrupt_status(1, dxl_id=2)):
        retries = int(bus_value(probe, "sync_read_retries"))
        inject()
        assert probe.wait(lambda r=retries: int(bus_value(probe, "sync_read_retries")) > r, 10.0)
    assert int(probe.value("driver_node: wheel3 (ID 3)", "packet_errors")) >= 1
    assert int(probe.value("driver_node: wheel2 (ID 2)", "packet_errors")) >= 1
    count = probe.joint_count
    assert probe.wait(lambda: probe.joint_count > count + 10, 10.0)
    assert probe.diag["driver_node: wheel3 (ID 3)"].level == DiagnosticStatus.OK


def test_silent_servo_is_reported_and_recovered(rig) -> None:
    emulator, _, probe = rig
    name = "driver_node: wheel3 (ID 3)"
    emulator.silence(3)
    assert probe.wait(lambda: probe.diag[name].level == DiagnosticStatus.ERROR
                      and probe.value(name, "responding") == "False", 10.0)
    count = probe.joint_count
    assert probe.wait(lambda: probe.joint_count > count + 10, 10.0)  # the others go on
    emulator.silence(3, False)
    assert probe.wait(lambda: probe.value(name, "responding") == "True"
                      and probe.diag[name].level == DiagnosticStatus.OK, 10.0)
    assert emulator.value(3, ct.TORQUE_ENABLE) == 1


def test_hardware_errors_torque_off_then_reboot(rig) -> None:
    emulator, _, probe = rig
    name = "driver_node: phi1 (ID 5)"
    emulator.set_hardware_error(5, 0x04)
    assert probe.wait(lambda: probe.diag[name].level == DiagnosticStatus.ERROR
                      and "overheating" in probe.diag[name].message, 10.0)
    assert probe.value(name, "hardware_error_bits") == "0x04"
    assert emulator.value(5, ct.TORQUE_ENABLE) == 0
    assert probe.set_param("on_hardware_error", "reboot")
    assert not probe.set_param("on_hardware_error", "explode")
    assert probe.wait(lambda: probe.diag[name].level == DiagnosticStatus.OK
                      and int(probe.value(name, "reboots")) >= 1, 10.0)
    assert emulator.value(5, ct.HARDWARE_ERROR_STATUS) == 0
    assert emulator.value(5, ct.TORQUE_ENABLE) == 1


def test_torque_parameter(rig) -> None:
    emulator, _, probe = rig
    assert probe.set_param("torque_enabled", False)
    assert probe.wait(lambda: all(emulator.value(i, ct.TORQUE_ENABLE) == 0 for i in range(1, 7)), 10.0)
    assert probe.set_param("torque_enabled", True)
    assert probe.wait(lambda: all(emulator.value(i, ct.TORQUE_ENABLE) == 1 for i in range(1, 7)), 10.0)


def test_reconnects_after_port_closes_and_reopens(rig) -> None:
    emulator, _, probe = rig
    emulator.close_port()
    assert probe.wait(lambda: bus_value(probe, "connected") == "False", 10.0)
    assert probe.diag["driver_node: bus"].level == DiagnosticStatus.ERROR
    emulator.reopen_port()
    assert probe.wait(lambda: bus_value(probe, "connected") == "True"
                      and int(bus_value(probe, "reconnects")) >= 1, 20.0)
    want = 73  # 0.7 rad/s x 2.5 = 1.75 rad/s = 16.71 rpm = 72.97 units
    assert probe.drive([0.7] * 4, None, lambda: emulator.value(1, ct.GOAL_VELOCITY) == want, 10.0)


def test_cycle_time_reported(rig) -> None:
    _, _, probe = rig
    assert probe.wait(lambda: bus_value(probe, "cycle_time_p99_ms") not in (None, "nan"), 10.0)
    median, p99 = float(bus_value(probe, "cycle_time_median_ms")), float(bus_value(probe, "cycle_time_p99_ms"))
    print(f"\ncycle time (write + read of 6 servos, emulator): median {median:.2f} ms, p99 {p99:.2f} ms")
    assert 0.0 < median <= p99 <= float(bus_value(probe, "cycle_time_max_ms"))  # mirrax-dxl-bench times it


def test_odometry_follows_emulated_wheels(rig) -> None:
    _, _, probe = rig
    model = load_model()
    legs = [0.3, -0.4]

    def settled() -> bool:  # standing, every servo answering (a missed read leaves a stale angle)
        bus = probe.diag.get("driver_node: bus")
        return (bus is not None and bus.message == "all servos responding"
                and bool(np.all(np.abs(probe.joint_state.velocity[:4]) < 1e-6)))

    assert probe.drive([0.0] * 4, legs, lambda: np.allclose(probe.joint_state.position[4:], legs, atol=0.01), 30.0)
    assert probe.drive([0.0] * 4, legs, settled, 30.0)
    q0 = _odom_q(probe, legs)
    wheels = [0.6, 0.2, -0.3, 0.5]
    w0 = np.array(probe.joint_state.position[:4])
    # until each wheel has turned 0.15 rad (1 s unloaded; a busy machine runs fewer cycles a
    # second, and a command gone stale stops the wheels meanwhile): a turn, not a time
    assert probe.drive(wheels, legs, lambda: bool(np.all(np.abs(np.array(probe.joint_state.position[:4]) - w0)
                                                         > 0.15)), 60.0)
    probe.diag.clear()  # the next bus status is from after the stop
    assert probe.drive([0.0] * 4, legs, settled, 30.0)
    probe.drive([0.0] * 4, legs, lambda: False, 0.1)
    # the reference: the kinematics driven by each wheel's true rotation (Present Position), in
    # equal parts: on a busy machine the wheels do not start and stop together (a stalled cycle,
    # a command gone stale, a servo that missed reads), so not the commanded rates times a time
    turned = np.array(probe.joint_state.position[:4]) - w0
    assert np.all(np.abs(turned) > 0.15), turned  # each wheel did turn
    q = q0.copy()
    for _ in range(200):
        q = q + configuration_rate(model, q, np.concatenate([turned / 200, [0.0, 0.0]]))
    got = _odom_q(probe, legs)
    print(f"\nodometry {got[:3].round(4)} vs kinematics {q[:3].round(4)} after wheel turns {turned.round(3)}")
    assert np.allclose(got[:2], q[:2], atol=0.01)
    assert got[2] == pytest.approx(q[2], abs=0.02)


def _odom_q(probe: Probe, legs: list[float]) -> np.ndarray:
    o = probe.odom
    assert o.header.frame_id == "odom" and o.child_frame_id == "base_link"
    theta = 2.0 * math.atan2(o.pose.pose.orientation.z, o.pose.pose.orientation.w)
    return np.array([o.pose.pose.position.x, o.pose.pose.position.y, theta, *legs])


def test_shutdown_stops_wheels_and_releases_torque(rig) -> None:
    emulator, driver, probe = rig
    probe.drive([0.5] * 4, None, lambda: emulator.value(1, ct.GOAL_VELOCITY) != 0, 10.0)
    assert driver.stop() == 0, driver.output()
    assert [emulator.value(i, ct.GOAL_VELOCITY) for i in WHEEL_IDS] == [0, 0, 0, 0]
    assert [emulator.value(i, ct.TORQUE_ENABLE) for i in range(1, 7)] == [0] * 6


def test_bad_parameters_and_port_exit_with_a_clear_message(tmp_path: Path) -> None:
    cases = {
        "ids": ({"ids": [1, 2, 3, 4, 5]}, 2, "parameter ids"),
        "mode3": ({"leg_operating_mode": 3}, 2, "leg_operating_mode 3"),
        "port": ({}, 1, str(tmp_path / "missing")),
    }
    procs = {k: DriverProcess(str(tmp_path / "missing"), tmp_path / f"{k}.log", DOMAIN + 1, **p)
             for k, (p, _, _) in cases.items()}
    for key, (_, code, text) in cases.items():
        proc = procs[key]
        proc.proc.wait(timeout=20)
        assert proc.stop() == code, proc.output()
        assert text in proc.output(), proc.output()


def test_ambiguous_leg_at_power_up_refuses_torque(tmp_path: Path) -> None:
    """Packaged parameters (gear 3, offset 0), servos powered up at 2048 ticks: phi1 reads
    pi / 3 = 1.047 rad, and 1.047 + 2 pi / 3 = 3.142 rad is within the limits too."""
    with emulated_bus(tmp_path) as emulator:
        driver = DriverProcess(emulator.port, tmp_path / "driver.log", DOMAIN + 2, timeout_margin_ms=100.0,
                               init_timeout_margin_ms=2000.0)
        driver.proc.wait(timeout=60)
        assert driver.stop() == 1, driver.output()
        out = driver.output()
        assert "phi1 (servo ID 5) reads Present Position 2048, which means 1.047 or 3.142 rad" in out, out
        assert "torque stays off: move phi1 by hand to between 1.206 and 1.894 rad" in out, out
        assert [emulator.value(i, ct.TORQUE_ENABLE) for i in range(1, 7)] == [0] * 6
        assert [emulator.value(i, ct.GOAL_VELOCITY) for i in WHEEL_IDS] == [0] * 4

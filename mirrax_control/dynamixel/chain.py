"""The six-servo chain of MIRRAX: start-up sequence, one control cycle, fault handling. ROS-free.

Joint order: wheel1..wheel4 (velocity mode), phi1, phi2 (position mode). Commands and
measurements are in joint units (rad, rad/s at the output); `units.JointScale` converts.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from mirrax_control.dynamixel import control_table as ct
from mirrax_control.dynamixel import leg_angle
from mirrax_control.dynamixel.bus import (
    BusError,
    DxlBus,
    PortLost,
    SyncReadError,
    usb_latency_timer,
)
from mirrax_control.dynamixel.units import JointScale

JOINT_NAMES = ("wheel1", "wheel2", "wheel3", "wheel4", "phi1", "phi2")
WHEELS = (0, 1, 2, 3)
LEGS = (4, 5)
HARDWARE_ERROR_ACTIONS = ("reboot", "torque_off", "report")
INIT_ATTEMPTS = 3  # a start-up transaction may lose a packet like any other
Log = Callable[[str, str], None]  # (level "info" | "warn" | "error", message)


class ModelMismatch(BusError):
    """A servo answered with another model number than the XM430-W350's."""


@dataclass(frozen=True)
class ChainConfig:
    port: str
    baudrate: int
    ids: tuple[int, ...]
    scales: tuple[JointScale, ...]
    leg_mode: int                      # ct.MODE_POSITION or ct.MODE_EXTENDED_POSITION
    wheel_velocity_limit: float        # rad/s at the wheel
    leg_velocity: float                # rad/s at the leg joint (profile velocity)
    leg_min: tuple[float, float]       # rad
    leg_max: tuple[float, float]
    watchdog_ms: int
    max_missed: int = 3
    timeout_margin_ms: float = 4.0
    init_margin_ms: float = 250.0      # the margin while connecting: not time-critical, and a
                                       # busy computer (or emulator) must not fail the start
    leg_margin: float = 0.1            # rad a limp leg may be beyond leg_min/max (leg_angle)


@dataclass
class ServoStatus:
    dxl_id: int
    name: str
    responding: bool = False
    packet_errors: int = 0
    misses: int = 0
    hardware_error: int = 0
    voltage: float = math.nan
    temperature: float = math.nan
    current: float = math.nan
    reboots: int = 0
    last_reboot: float = -math.inf
    message: str = "not initialised"


class ServoChain:
    def __init__(self, cfg: ChainConfig, log: Log) -> None:
        self.cfg = cfg
        self.log = log
        self.bus: DxlBus | None = None
        self.connected = False
        self.torque_enabled = True
        self.hardware_error_action = "torque_off"
        self.position = np.zeros(6)
        self.velocity = np.zeros(6)
        self.status = [ServoStatus(i, n) for i, n in zip(cfg.ids, JOINT_NAMES, strict=True)]
        self.retries = 0
        self.latency_message = ""
        self.last_io = time.monotonic()
        self._wheel_limit_raw = [abs(cfg.scales[j].velocity_to_raw(cfg.wheel_velocity_limit))
                                 for j in WHEELS]
        self._leg_profile_raw = [max(1, abs(cfg.scales[j].velocity_to_raw(cfg.leg_velocity)))
                                 for j in LEGS]
        self._leg_resolved = [False, False]  # position[leg] is a resolved angle (a reference)

    # --- connection ------------------------------------------------------------------------
    def connect(self, strict: bool) -> None:
        """Open the port and initialise every servo. strict: any servo failure raises."""
        latency, self.latency_message, _ = usb_latency_timer(self.cfg.port)
        bus = DxlBus(self.cfg.port, self.cfg.baudrate, float(latency or 0),
                     max(self.cfg.timeout_margin_ms, self.cfg.init_margin_ms))
        bus.open()
        self.bus = bus
        try:
            for joint in range(6):
                for attempt in range(INIT_ATTEMPTS):
                    try:
                        self.init_servo(joint)
                        break
                    except PortLost:
                        raise
                    except BusError as exc:
                        retry = not isinstance(exc, leg_angle.LegAngleUnknown)
                        if retry and attempt + 1 < INIT_ATTEMPTS:
                            bus.drain()  # a late status must not answer the retry
                            continue
                        if strict:
                            raise
                        self._mark_missing(joint, str(exc))
                        break
        except BusError:
            self.shutdown(keep_leg_torque=False)  # no torque left on where the start failed
            raise
        bus.set_timeout_margin(self.cfg.timeout_margin_ms)
        self._rearm_watchdog()  # the first servos' watchdogs may have run out while the last initialised
        self.connected = True
        self.last_io = time.monotonic()

    def disconnect(self) -> None:
        if self.bus is not None:
            self.bus.close()
        self.bus = None
        self.connected = False
        for st in self.status:
            st.responding = False

    def init_servo(self, joint: int) -> None:
        """Ping, check the model, write EEPROM with torque off, then goals, torque, watchdog.
        A leg whose angle the leg_angle rule cannot decide raises LegAngleUnknown, torque off."""
        bus, st, cfg = self._bus(), self.status[joint], self.cfg
        dxl_id = st.dxl_id
        model = bus.ping(dxl_id)
        if model != ct.MODEL_NUMBER_XM430_W350:
            raise ModelMismatch(f"servo ID {dxl_id} ({st.name}) on {cfg.port} is model {model}, "
                                f"expected {ct.MODEL_NUMBER_XM430_W350} (XM430-W350)")
        bus.write(dxl_id, ct.TORQUE_ENABLE, 0)  # EEPROM is writable only with torque off
        wheel = joint in WHEELS
        self._ensure(dxl_id, ct.RETURN_DELAY_TIME, 0)
        self._ensure(dxl_id, ct.DRIVE_MODE, 0)  # CCW positive, velocity-based profile, no auto torque
        self._ensure(dxl_id, ct.OPERATING_MODE, ct.MODE_VELOCITY if wheel else cfg.leg_mode)
        if wheel:
            self._ensure(dxl_id, ct.VELOCITY_LIMIT, self._wheel_limit_raw[joint])
        else:
            leg = joint - LEGS[0]
            self._ensure(dxl_id, ct.VELOCITY_LIMIT, self._leg_profile_raw[leg])
            if cfg.leg_mode == ct.MODE_POSITION:
                lo, hi = sorted(self._leg_raw_limits(leg))
                self._ensure(dxl_id, ct.MIN_POSITION_LIMIT, lo)
                self._ensure(dxl_id, ct.MAX_POSITION_LIMIT, hi)
        bus.write(dxl_id, ct.BUS_WATCHDOG, 0)  # clears a bus watchdog error
        if wheel:
            bus.write(dxl_id, ct.GOAL_VELOCITY, 0)
        else:
            present = self._leg_angle(joint)
            bus.write(dxl_id, ct.PROFILE_VELOCITY, self._leg_profile_raw[joint - LEGS[0]])
            self.position[joint] = present
            bus.write(dxl_id, ct.GOAL_POSITION, self._leg_goal_raw(joint, present))
        st.hardware_error = bus.read(dxl_id, ct.HARDWARE_ERROR_STATUS)
        bus.write(dxl_id, ct.INDIRECT_ADDRESS_1, leg_angle.TURN_COUNT_MARKER)  # gone if it restarts
        if self.torque_enabled:
            bus.write(dxl_id, ct.TORQUE_ENABLE, 1)
        bus.write(dxl_id, ct.BUS_WATCHDOG, self._watchdog_raw())
        st.responding, st.misses, st.message = True, 0, "OK"

    def _ensure(self, dxl_id: int, reg: ct.Register, value: int) -> None:
        """Write an EEPROM value only if it differs (limits flash wear on every reconnect) and
        read it back."""
        bus = self._bus()
        before = bus.read(dxl_id, reg)
        if before == value:
            return
        bus.write(dxl_id, reg, value)
        after = bus.read(dxl_id, reg)
        if after != value:
            raise BusError(f"servo ID {dxl_id}: {reg.name} ({reg.address}) reads {after} after "
                           f"writing {value}")
        self.log("info", f"servo ID {dxl_id}: {reg.name} ({reg.address}) was {before}, set to {value}")

    def _leg_angle(self, joint: int) -> float:
        """The leg's angle with its turn count restored by the leg_angle rule: Homing Offset
        corrected so that Present Position is absolute (the marker is set after init)."""
        bus, cfg, leg = self._bus(), self.cfg, joint - LEGS[0]
        dxl_id, scale = cfg.ids[joint], cfg.scales[joint]
        kept = bus.read(dxl_id, ct.INDIRECT_ADDRESS_1) == leg_angle.TURN_COUNT_MARKER
        reading = bus.read(dxl_id, ct.PRESENT_POSITION)
        turns = leg_angle.resolve(
            JOINT_NAMES[joint], dxl_id, scale, reading, (cfg.leg_min[leg], cfg.leg_max[leg]),
            cfg.leg_margin, kept, self.position[joint] if self._leg_resolved[leg] else None,
            cfg.leg_mode == ct.MODE_EXTENDED_POSITION)
        if turns:
            homing = bus.read(dxl_id, ct.HOMING_OFFSET)
            self._ensure(dxl_id, ct.HOMING_OFFSET, homing + turns * ct.TICKS_PER_TURN)
            reading = bus.read(dxl_id, ct.PRESENT_POSITION)
        self._leg_resolved[leg] = True
        return scale.raw_to_position(reading)

    def _watchdog_raw(self) -> int:
        return math.ceil(self.cfg.watchdog_ms / (ct.WATCHDOG_UNIT_S * 1000.0))

    def _leg_raw_limits(self, leg: int) -> tuple[int, int]:
        scale = self.cfg.scales[LEGS[leg]]
        return scale.position_to_raw(self.cfg.leg_min[leg]), scale.position_to_raw(self.cfg.leg_max[leg])

    def _leg_goal_raw(self, joint: int, angle: float) -> int:
        leg = joint - LEGS[0]
        angle = min(max(angle, self.cfg.leg_min[leg]), self.cfg.leg_max[leg])
        return self.cfg.scales[joint].position_to_raw(angle)

    def _bus(self) -> DxlBus:
        if self.bus is None:
            raise PortLost(f"port {self.cfg.port} is not open")
        return self.bus

    def _responding(self, joints: Sequence[int]) -> list[int]:
        return [j for j in joints if self.status[j].responding]

    def _mark_missing(self, joint: int, reason: str) -> None:
        st = self.status[joint]
        if st.responding or st.message == "not initialised":
            self.log("error", f"servo ID {st.dxl_id} ({st.name}) not responding: {reason}")
        st.responding, st.message = False, f"not responding: {reason}"

    # --- cycle -----------------------------------------------------------------------------
    def cycle(self, wheel_omega: Sequence[float], leg_phi: Sequence[float] | None,
              health: int = 0) -> None:
        """Write goals (legs unchanged if leg_phi is None), read state; health 1: hardware
        error status, 2: current/voltage/temperature. Raises PortLost."""
        bus, cfg = self._bus(), self.cfg
        if time.monotonic() - self.last_io > 0.5 * cfg.watchdog_ms / 1000.0:
            self._rearm_watchdog()
        if self.torque_enabled:
            wheels = {}
            for j in self._responding(WHEELS):
                limit = self._wheel_limit_raw[j]
                raw = cfg.scales[j].velocity_to_raw(float(wheel_omega[j]))
                wheels[cfg.ids[j]] = min(max(raw, -limit), limit)
            bus.sync_write(ct.GOAL_VELOCITY, wheels)
            if leg_phi is not None:
                legs = {cfg.ids[j]: self._leg_goal_raw(j, float(leg_phi[j - LEGS[0]]))
                        for j in self._responding(LEGS)}
                bus.sync_write(ct.GOAL_POSITION, legs)
        data = self._sync_read(ct.FAST_READ_ADDRESS, ct.FAST_READ_LENGTH)
        for j, block in data.items():
            scale = cfg.scales[j]
            position = scale.raw_to_position(ct.decode(ct.PRESENT_POSITION, block, ct.FAST_READ_ADDRESS))
            if j in LEGS and abs(position - self.position[j]) > leg_angle.period(scale) / 4:
                self._reinit(j, f"its reading jumped from {self.position[j]:.3f} to {position:.3f} rad")
                continue
            self.velocity[j] = scale.raw_to_velocity(ct.decode(ct.PRESENT_VELOCITY, block, ct.FAST_READ_ADDRESS))
            self.position[j] = position
        for j, st in enumerate(self.status):
            if not st.responding:
                self.velocity[j] = 0.0
        if health == 1:
            for j, block in self._sync_read(ct.HARDWARE_ERROR_STATUS.address, 1).items():
                self._on_hardware_error(j, block[0])
            marker, watchdog = ct.INDIRECT_ADDRESS_1, ct.BUS_WATCHDOG
            for j, block in self._sync_read(marker.address, marker.size).items():
                if self.status[j].responding and ct.decode(marker, block, marker.address) != leg_angle.TURN_COUNT_MARKER:
                    self._reinit(j, "its RAM was reset (power loss)")
            # a stall of this process inside a cycle can let a watchdog run out unnoticed by the
            # gap check above: goals would then be refused until re-armed
            tripped = [j for j, block in self._sync_read(watchdog.address, watchdog.size).items()
                       if ct.decode(watchdog, block, watchdog.address) == -1]
            if tripped:
                self.log("warn", f"bus watchdog ran out on {[self.status[j].name for j in tripped]}: re-armed")
                self._rearm_watchdog(tripped)
        elif health == 2:
            for j, block in self._sync_read(ct.HEALTH_READ_ADDRESS, ct.HEALTH_READ_LENGTH).items():
                st, start = self.status[j], ct.HEALTH_READ_ADDRESS
                st.current = ct.decode(ct.PRESENT_CURRENT, block, start) * ct.CURRENT_UNIT_A
                st.voltage = ct.decode(ct.PRESENT_INPUT_VOLTAGE, block, start) * ct.VOLTAGE_UNIT_V
                st.temperature = float(ct.decode(ct.PRESENT_TEMPERATURE, block, start))
        self.last_io = time.monotonic()

    def _sync_read(self, address: int, length: int) -> dict[int, bytes]:
        """Sync read of the responding servos: retry once, then find the culprit one by one."""
        joints = self._responding(range(6))
        ids = [self.cfg.ids[j] for j in joints]
        bus = self._bus()
        for _ in range(2):
            try:
                data = bus.sync_read(address, length, ids)
                return {self.cfg.ids.index(i): block for i, block in data.items()}
            except SyncReadError as exc:
                self.retries += 1
                if exc.dxl_id in self.cfg.ids:
                    self.status[self.cfg.ids.index(exc.dxl_id)].packet_errors += 1
        result = {}
        for j in joints:
            st = self.status[j]
            try:
                result[j] = bus.read_block(st.dxl_id, address, length)
                st.misses = 0
            except PortLost:
                raise
            except BusError as exc:
                st.packet_errors += 1
                st.misses += 1
                if st.misses >= self.cfg.max_missed:
                    self._mark_missing(j, str(exc))
        return result

    def _on_hardware_error(self, joint: int, bits: int) -> None:
        st = self.status[joint]
        new = bits != st.hardware_error
        if new:
            names = ", ".join(ct.hardware_error_names(bits)) or "cleared"
            self.log("error" if bits else "info",
                     f"servo ID {st.dxl_id} ({st.name}) hardware error 0x{bits:02x}: {names}")
        st.hardware_error = bits
        if not bits:
            return
        bus = self._bus()
        now = time.monotonic()
        if self.hardware_error_action == "reboot" and now - st.last_reboot > 1.0:
            st.last_reboot, st.reboots = now, st.reboots + 1
            self.log("warn", f"rebooting servo ID {st.dxl_id} ({st.name}) after hardware error")
            try:
                bus.reboot(st.dxl_id)
                self.init_servo(joint)
            except PortLost:
                raise
            except BusError as exc:
                self._mark_missing(joint, f"re-initialisation after reboot failed: {exc}")
        elif self.hardware_error_action == "torque_off" and new:
            try:
                bus.write(st.dxl_id, ct.TORQUE_ENABLE, 0)
            except PortLost:
                raise
            except BusError as exc:
                st.packet_errors += 1
                self.log("warn", str(exc))

    def _reinit(self, joint: int, why: str) -> None:
        """A servo restarted on its own (torque off, turn count lost): initialise it again."""
        st = self.status[joint]
        self.log("warn", f"servo ID {st.dxl_id} ({st.name}) restarted: {why}; re-initialising")
        try:
            self.init_servo(joint)
        except PortLost:
            raise
        except BusError as exc:
            self._mark_missing(joint, f"re-initialisation after a restart failed: {exc}")

    # --- recovery and torque ---------------------------------------------------------------
    def _rearm_watchdog(self, joints: Sequence[int] = range(6)) -> None:
        """After a silence long enough to trip it: clear (0) and set the bus watchdog again."""
        bus = self._bus()
        for j in self._responding(joints):
            try:
                bus.write(self.cfg.ids[j], ct.BUS_WATCHDOG, 0)
                bus.write(self.cfg.ids[j], ct.BUS_WATCHDOG, self._watchdog_raw())
            except PortLost:
                raise
            except BusError as exc:
                self.status[j].packet_errors += 1
                self.log("warn", str(exc))

    def recover(self) -> None:
        """Ping the servos that stopped answering; re-initialise those that are back."""
        for joint, st in enumerate(self.status):
            if not st.responding:
                try:
                    self.init_servo(joint)
                    self.log("info", f"servo ID {st.dxl_id} ({st.name}) answers again: re-initialised")
                except PortLost:
                    raise
                except BusError as exc:
                    st.message = f"not responding: {exc}"

    def set_torque(self, enabled: bool) -> None:
        self.torque_enabled = enabled
        for joint in self._responding(range(6)):
            try:
                if enabled:
                    self.init_servo(joint)
                else:
                    self._bus().write(self.cfg.ids[joint], ct.TORQUE_ENABLE, 0)
            except PortLost:
                raise
            except BusError as exc:
                self.status[joint].packet_errors += 1
                if enabled:  # recover() initialises it again within a second
                    self._mark_missing(joint, f"initialisation for torque on failed: {exc}")
                else:
                    self.log("warn", str(exc))

    def shutdown(self, keep_leg_torque: bool) -> None:
        """Wheels to zero, then torque off (legs keep torque, watchdog off, if asked).

        Every step is tried whatever the step before raised (a lost port, a servo that does not
        answer, a transfer cut short by SIGINT): the wheels must not keep turning."""
        bus = self.bus
        if bus is None:
            return
        wheel_ids = {self.cfg.ids[j]: 0 for j in WHEELS}
        steps: list[tuple[str, Callable[[], None]]] = [
            ("wheels to zero", lambda: bus.sync_write(ct.GOAL_VELOCITY, wheel_ids))]
        for joint in range(6):
            dxl_id = self.cfg.ids[joint]
            if joint in LEGS and keep_leg_torque:
                steps.append((f"watchdog off of ID {dxl_id}",
                              lambda i=dxl_id: bus.write(i, ct.BUS_WATCHDOG, 0)))
            else:
                steps.append((f"torque off of ID {dxl_id}",
                              lambda i=dxl_id: bus.write(i, ct.TORQUE_ENABLE, 0)))
        for what, step in steps:
            for attempt in range(INIT_ATTEMPTS):
                try:
                    bus.recover_from_interrupt()
                    step()
                    break
                except Exception as exc:  # noqa: BLE001 (any failure: try again, then the next step)
                    if attempt + 1 == INIT_ATTEMPTS or isinstance(exc, PortLost):
                        self.log("warn", f"shutdown: {what} failed: {exc}")
                        break
        self.disconnect()

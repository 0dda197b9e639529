"""One emulated XM430-W350: its control table and what the e-Manual says it does with it.

Modelled: the EEPROM lock while torque is on, value ranges, the bus watchdog (its error
cleared by writing 0 only), Drive Mode
(reverse direction, time-based profile), Homing Offset, the turn count lost at power-up and
reboot, the profile reset on a mode change, and simple dynamics (velocity mode at Goal
Velocity, position modes at the profile's speed).
"""
from __future__ import annotations

import math
import time

from mirrax_control.dynamixel import control_table as ct

_BY_BYTE: dict[int, ct.Register] = {
    a: r for r in ct.REGISTERS for a in range(r.address, r.end)}
_TICKS_PER_S_PER_UNIT = ct.VELOCITY_UNIT_RPM / 60.0 * ct.TICKS_PER_TURN
_EXTENDED_RANGE = 1_048_575
_GOALS = (ct.GOAL_VELOCITY, ct.GOAL_POSITION)


class Servo:
    """Control table and simple dynamics of one servo. Not thread-safe: the Emulator locks.

    `shaft` is the true motor angle (ticks, CCW positive, any number of turns) that the
    encoder sees within one turn only. Present Position = direction * shaft - turn base +
    Homing Offset, where the turn base is a whole number of turns chosen, at power-up, at a
    reboot and where the e-Manual says so, to put the first two terms within 0..4095.
    """

    def __init__(self, dxl_id: int, shaft: float = 2048.0) -> None:
        self.table = bytearray(ct.TABLE_SIZE)
        self._set(ct.ID, dxl_id)
        self.shaft = float(shaft)
        self.silent = False
        self.power_up()

    @property
    def dxl_id(self) -> int:
        return self.get(ct.ID)

    def get(self, reg: ct.Register) -> int:
        return ct.decode(reg, self.table, 0)

    def _set(self, reg: ct.Register, value: int) -> None:
        self.table[reg.address:reg.end] = ct.to_unsigned(value, reg.size).to_bytes(reg.size, "little")

    def power_up(self, first: bool = True) -> None:
        """Power-on (first: EEPROM at factory values too) or Reboot: RAM at initial values,
        hardware errors cleared, the turn count lost."""
        for reg in ct.REGISTERS:
            ram = reg.writable and not reg.eeprom
            if reg is not ct.ID and (ram or reg is ct.HARDWARE_ERROR_STATUS or first):
                self._set(reg, reg.initial)
        self.last_instruction = time.monotonic()
        self._move_speed = 0.0  # ticks/s of the time-based profile's current move
        self._lose_turns()

    def reboot(self) -> None:
        self.power_up(first=False)

    def _direction(self) -> int:
        return -1 if self.get(ct.DRIVE_MODE) & ct.DRIVE_REVERSE else 1

    def _lose_turns(self) -> None:
        self._base = math.floor(self._direction() * self.shaft / ct.TICKS_PER_TURN) * ct.TICKS_PER_TURN
        self._update_present(0)

    def _actual(self) -> float:
        """Position without Homing Offset, in the servo's (possibly reversed) direction."""
        return self._direction() * self.shaft - self._base

    def error_byte(self, error: int = 0) -> int:
        return error | (ct.ERROR_ALERT if self.get(ct.HARDWARE_ERROR_STATUS) else 0)

    def set_hardware_error(self, bits: int) -> None:
        self._set(ct.HARDWARE_ERROR_STATUS, bits)
        if bits & self.get(ct.SHUTDOWN):
            self._set(ct.TORQUE_ENABLE, 0)

    def read(self, address: int, length: int) -> tuple[int, bytes]:
        if length < 1 or address + length > ct.TABLE_SIZE:
            return ct.ERROR_ACCESS, b""
        return 0, bytes(self.table[address:address + length])

    def write(self, address: int, data: bytes) -> int:
        """Apply a write atomically; return the Protocol 2.0 error number (0 = accepted)."""
        values: dict[ct.Register, int] = {}
        for a in range(address, address + len(data)):
            reg = _BY_BYTE.get(a)
            if reg is None or not reg.writable:
                return ct.ERROR_ACCESS
            if reg.address < address or reg.end > address + len(data):
                return ct.ERROR_DATA_LENGTH
            if reg.eeprom and self.get(ct.TORQUE_ENABLE):
                return ct.ERROR_ACCESS  # EEPROM lock while torque is on
            raw = int.from_bytes(data[reg.address - address:reg.end - address], "little")
            values[reg] = ct.to_signed(raw, reg.size) if reg.signed else raw
        for reg, value in values.items():
            error = self._check(reg, value)
            if error:
                return error
        for reg, value in values.items():
            self._apply(reg, value)
        return 0

    def _check(self, reg: ct.Register, value: int) -> int:
        if reg in _GOALS and self.get(ct.BUS_WATCHDOG) == -1:
            return ct.ERROR_DATA_RANGE  # goals are read-only in bus watchdog error
        if reg is ct.GOAL_VELOCITY and abs(value) > self.get(ct.VELOCITY_LIMIT):
            return ct.ERROR_DATA_LIMIT
        if reg is ct.GOAL_POSITION:
            if self.get(ct.OPERATING_MODE) == ct.MODE_POSITION:
                inside = self.get(ct.MIN_POSITION_LIMIT) <= value <= self.get(ct.MAX_POSITION_LIMIT)
                return 0 if inside else ct.ERROR_DATA_LIMIT
            return 0 if abs(value) <= _EXTENDED_RANGE else ct.ERROR_DATA_RANGE
        if reg is ct.DRIVE_MODE:
            return ct.ERROR_DATA_RANGE if value & ~ct.DRIVE_MODE_BITS else 0
        ranges = {
            ct.OPERATING_MODE: ct.OPERATING_MODES, ct.TORQUE_ENABLE: (0, 1), ct.LED: (0, 1),
            ct.STATUS_RETURN_LEVEL: (0, 1, 2), ct.BUS_WATCHDOG: range(128),
            ct.RETURN_DELAY_TIME: range(255), ct.VELOCITY_LIMIT: range(1024),
            ct.MAX_POSITION_LIMIT: range(4096), ct.MIN_POSITION_LIMIT: range(4096),
            ct.HOMING_OFFSET: range(-ct.HOMING_OFFSET_RANGE, ct.HOMING_OFFSET_RANGE + 1),
            ct.INDIRECT_ADDRESS_1: range(64, 662),
        }
        allowed = ranges.get(reg)
        return ct.ERROR_DATA_RANGE if allowed is not None and value not in allowed else 0

    def _apply(self, reg: ct.Register, value: int) -> None:
        if reg is ct.TORQUE_ENABLE and value and self.get(ct.HARDWARE_ERROR_STATUS):
            return  # after a shutdown only a reboot lets torque back on
        if reg is ct.BUS_WATCHDOG and value and self.get(ct.BUS_WATCHDOG) == -1:
            return  # e-Manual, Bus Watchdog(98): only writing 0 clears the Bus Watchdog Error
        changed = self.get(reg) != value
        self._set(reg, value)
        if reg is ct.OPERATING_MODE and changed:  # a mode change resets the profile
            self._set(ct.PROFILE_VELOCITY, 0)
            self._set(ct.PROFILE_ACCELERATION, 0)
        position_mode = self.get(ct.OPERATING_MODE) == ct.MODE_POSITION
        if (reg is ct.DRIVE_MODE and changed) or (position_mode and (
                reg is ct.OPERATING_MODE or (reg is ct.TORQUE_ENABLE and value))):
            self._lose_turns()  # e-Manual: Present Position reset to within one turn
        if reg is ct.HOMING_OFFSET:
            self._update_present(self.get(ct.PRESENT_VELOCITY))
        if reg is ct.GOAL_POSITION and self.get(ct.DRIVE_MODE) & ct.DRIVE_TIME_BASED:
            span_s = self.get(ct.PROFILE_VELOCITY) / 1000.0  # time-based: the move's duration
            distance = abs(value - self.get(ct.HOMING_OFFSET) - self._actual())
            self._move_speed = distance / span_s if span_s > 0 else 0.0
        if reg is ct.BUS_WATCHDOG:
            self.last_instruction = time.monotonic()

    def profile_speed(self) -> float:
        """Speed (ticks/s) of a position move under the present profile registers."""
        limit = self.get(ct.VELOCITY_LIMIT) * _TICKS_PER_S_PER_UNIT
        if self.get(ct.DRIVE_MODE) & ct.DRIVE_TIME_BASED:
            return self._move_speed or limit
        return (self.get(ct.PROFILE_VELOCITY) * _TICKS_PER_S_PER_UNIT) or limit

    def advance(self, dt: float, now: float) -> None:
        """Integrate dt seconds of motion and run the bus watchdog."""
        watchdog = self.get(ct.BUS_WATCHDOG)
        torque = self.get(ct.TORQUE_ENABLE)
        if torque and watchdog > 0 and now - self.last_instruction > watchdog * ct.WATCHDOG_UNIT_S:
            self._set(ct.BUS_WATCHDOG, -1)
            self._set(ct.GOAL_VELOCITY, 0)
            self._set(ct.GOAL_POSITION, self.get(ct.PRESENT_POSITION))
        velocity = 0.0
        if torque and self.get(ct.OPERATING_MODE) == ct.MODE_VELOCITY:
            velocity = self.get(ct.GOAL_VELOCITY) * _TICKS_PER_S_PER_UNIT
            step = velocity * dt
        elif torque:
            error = self.get(ct.GOAL_POSITION) - self.get(ct.HOMING_OFFSET) - self._actual()
            speed = self.profile_speed()
            step = math.copysign(min(abs(error), speed * dt), error)
            velocity = math.copysign(speed, error) if abs(step) < abs(error) else 0.0
        else:
            step = 0.0
        self.shaft += self._direction() * step
        self._update_present(round(velocity / _TICKS_PER_S_PER_UNIT))

    def _update_present(self, velocity: int) -> None:
        self._set(ct.PRESENT_VELOCITY, velocity)
        self._set(ct.PRESENT_POSITION, round(self._actual()) + self.get(ct.HOMING_OFFSET))
        self._set(ct.PRESENT_CURRENT, velocity // 4)

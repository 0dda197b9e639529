"""Joint <-> servo unit conversion through direction sign, gear ratio and position offset.

Joint side: rad and rad/s at the output (wheel or leg joint). Servo side: Goal/Present Velocity
units (0.229 rpm of the motor horn) and position ticks (4096 a turn of the horn).
joint_angle = sign * motor_angle / gear + offset.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from mirrax_control.dynamixel import control_table as ct

_RAD_PER_TICK = 2.0 * math.pi / ct.TICKS_PER_TURN
_RAD_S_PER_VELOCITY_UNIT = ct.VELOCITY_UNIT_RPM * 2.0 * math.pi / 60.0


@dataclass(frozen=True)
class JointScale:
    sign: int        # +1 or -1: joint direction relative to the servo's CCW-positive direction
    gear: float      # motor turns per output turn
    offset: float    # joint angle (rad) when the servo reads 0 ticks

    def velocity_to_raw(self, omega: float) -> int:
        return round(omega * self.gear * self.sign / _RAD_S_PER_VELOCITY_UNIT)

    def raw_to_velocity(self, raw: int) -> float:
        return raw * _RAD_S_PER_VELOCITY_UNIT * self.sign / self.gear

    def position_to_raw(self, angle: float) -> int:
        return round((angle - self.offset) * self.gear * self.sign / _RAD_PER_TICK)

    def raw_to_position(self, ticks: int) -> float:
        return ticks * _RAD_PER_TICK * self.sign / self.gear + self.offset

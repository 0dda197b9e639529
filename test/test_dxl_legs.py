"""Leg angles in extended position mode after power-up and reboot, Drive Mode, the leg clamp:
the driver's ServoChain against the emulator through dynamixel_sdk.

A leg at true angle phi has its motor shaft at (phi - offset) * gear * sign * 4096 / (2 pi) ticks
(the calibration's frame: Homing Offset 0, Drive Mode 0). With the packaged limits phi1 in
[-0.1, 3.2] rad, margin 0.1 rad, gear 3 (one motor turn P = 2 pi / 3 = 2.0944 rad of leg), a
reading is ambiguous exactly when phi - P >= -0.2 or phi + P <= 3.3 (another angle one motor
turn away is reachable too): only (1.2056, 1.8944) rad is unambiguous. phi2 is the mirror image.
"""
import math
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from dxl_fixtures import IDS, chain_config, emulated_bus

from mirrax_control.dynamixel import control_table as ct
from mirrax_control.dynamixel.chain import ServoChain
from mirrax_control.dynamixel.emulator import Emulator
from mirrax_control.dynamixel.units import JointScale

P = 2 * math.pi / 3
SIGNS = (1, 1, 1, 1, 1, -1)  # phi2's servo mounted the other way round
SCALES = tuple(JointScale(s, 3.0, 0.0) for s in SIGNS)
REACH = ((-0.2, 3.3), (-3.3, 0.2))  # limits +- margin
TICK = 2 * math.pi / 4096 / 3  # rad of leg a tick
# phi1 at power-up: just below 0, near both limits, inside and at the edges of the window
PHI1 = [-0.15, -0.05, 0.0, 0.6, 1.1, 1.25, 1.55, 1.85, 1.95, 2.6, 3.15, 3.25]


def shaft_ticks(phi: float, leg: int) -> float:
    return phi * 3.0 * SIGNS[4 + leg] * 4096 / (2 * math.pi)


def ambiguous(phi: float, leg: int) -> bool:
    lo, hi = REACH[leg]
    return phi - P >= lo or phi + P <= hi


@pytest.fixture
def bus(tmp_path: Path) -> Iterator[Emulator]:
    start = {5: shaft_ticks(1.55, 0), 6: shaft_ticks(-1.55, 1)}  # inside the windows
    with emulated_bus(tmp_path, shafts=start) as emulator:
        yield emulator


def new_chain(emulator: Emulator, logs: list[str], **changes: object) -> ServoChain:
    cfg = chain_config(emulator.port, scales=SCALES, **changes)
    return ServoChain(cfg, lambda level, msg: logs.append(f"[{level}] {msg}"))


def drive(chain: ServoChain, legs: list[float] | None, until: Callable[[], object],
          seconds: float = 10.0, health: int = 0, wheels: list[float] | None = None) -> bool:
    """Cycle at about 100 Hz until `until()` (bounded in time and count); recover() once a
    second and the health reads, as driver_node does."""
    deadline = time.monotonic() + seconds
    next_recover = time.monotonic() + 1.0
    for k in range(int(seconds * 200)):
        if time.monotonic() > next_recover:
            chain.recover()
            next_recover += 1.0
        # the health reads every 10th cycle at least, as in driver_node (they re-arm a watchdog
        # that a stall of this busy test process let run out)
        chain.cycle(np.array(wheels or [0.0] * 4), legs, health or (1 if k % 10 == 0 else 0))
        if until() or time.monotonic() > deadline:
            break
        time.sleep(0.005)
    return bool(until())


def test_power_up_across_the_leg_range(bus: Emulator) -> None:
    """Read right or refuse torque with a message, never a wrong angle with torque on."""
    window = (REACH[0][1] - P, REACH[0][0] + P)  # (1.2056, 1.8944)
    read = refused = 0
    for phi1 in PHI1:
        phis = (phi1, -phi1)
        for leg in (0, 1):
            bus.power_cycle(5 + leg, shaft_ticks(phis[leg], leg))
        logs: list[str] = []
        # a fresh driver: no angle from before; a status margin no scheduling delay of the
        # in-process emulator reaches (no packet is lost here: under --load 2 a ping timed out
        # at 200 ms and phi1 was "not responding" instead of refused)
        chain = new_chain(bus, logs, timeout_margin_ms=2000.0)
        chain.connect(strict=False)
        for leg, name in enumerate(("phi1", "phi2")):
            joint, dxl_id = 4 + leg, 5 + leg
            st = chain.status[joint]
            if ambiguous(phis[leg], leg):
                refused += 1
                assert not st.responding, (name, phis[leg], chain.position[joint])
                assert bus.value(dxl_id, ct.TORQUE_ENABLE) == 0
                reading = bus.value(dxl_id, ct.PRESENT_POSITION)
                lo, hi = sorted(SIGNS[joint] * w for w in window)
                assert f"{name} (servo ID {dxl_id}) reads Present Position {reading}" in st.message
                assert f"torque stays off: move {name} by hand to between {lo:.3f} and {hi:.3f} rad" \
                    in st.message, st.message
            else:
                read += 1
                assert st.responding, st.message
                assert chain.position[joint] == pytest.approx(phis[leg], abs=TICK)
                assert bus.value(dxl_id, ct.TORQUE_ENABLE) == 1
                # Present Position is now in the calibration's frame: the shaft itself
                assert bus.value(dxl_id, ct.PRESENT_POSITION) == round(shaft_ticks(phis[leg], leg))
        chain.shutdown(keep_leg_torque=False)
    assert (read, refused) == (6, 18)


def test_driver_restart_with_servos_powered_reads_the_kept_turn_count(bus: Emulator) -> None:
    logs: list[str] = []
    chain = new_chain(bus, logs, leg_velocity=3.0)
    chain.connect(strict=True)
    targets = [3.1, -3.1]  # angles a power-up could not read
    assert drive(chain, targets, lambda: np.allclose(chain.position[4:], targets, atol=0.01))
    chain.shutdown(keep_leg_torque=False)
    restarted = new_chain(bus, logs)
    restarted.connect(strict=True)
    assert restarted.position[4:] == pytest.approx(targets, abs=0.01)
    restarted.shutdown(keep_leg_torque=False)


def test_hardware_error_reboot_across_the_leg_range(bus: Emulator) -> None:
    logs: list[str] = []
    chain = new_chain(bus, logs, leg_velocity=3.0)
    chain.hardware_error_action = "reboot"
    chain.connect(strict=True)
    for phi1 in (3.15, -0.05, 2.6):
        targets = [phi1, -phi1]
        assert drive(chain, targets, lambda t=targets: np.allclose(chain.position[4:], t, atol=2 * TICK))
        reboots = [chain.status[j].reboots for j in (4, 5)]
        for dxl_id in (5, 6):
            bus.set_hardware_error(dxl_id, 0x20)  # overload: torque off; the driver reboots
        assert drive(chain, targets, lambda r=reboots: all(
            chain.status[j].reboots > r[k] and chain.status[j].responding for k, j in enumerate((4, 5))),
            health=1), "\n".join(logs[-6:])
        for leg, dxl_id in enumerate((5, 6)):
            assert bus.value(dxl_id, ct.TORQUE_ENABLE) == 1
            assert chain.position[4 + leg] == pytest.approx(targets[leg], abs=0.01)
            assert bus.value(dxl_id, ct.PRESENT_POSITION) == pytest.approx(bus.shaft(dxl_id), abs=1.0)
            assert bus.shaft(dxl_id) == pytest.approx(shaft_ticks(targets[leg], leg), abs=3.0)
    chain.shutdown(keep_leg_torque=False)


def test_power_loss_while_running(bus: Emulator) -> None:
    """A servo that restarts on its own: torque back on if its angle is clear, refused if it
    was turned more than P/4 meanwhile."""
    logs: list[str] = []
    chain = new_chain(bus, logs, leg_velocity=3.0)
    chain.connect(strict=True)
    targets = [0.3, -1.5]
    assert drive(chain, targets, lambda: np.allclose(chain.position[4:], targets, atol=0.005))
    bus.power_cycle(5)  # same place: only the RAM marker tells
    assert drive(chain, targets, lambda: bus.value(5, ct.TORQUE_ENABLE) == 1, health=1)
    assert "[warn] servo ID 5 (phi1) restarted: its RAM was reset (power loss); re-initialising" in logs
    assert chain.position[4] == pytest.approx(0.3, abs=0.005) and chain.status[4].responding
    bus.power_cycle(5, shaft_ticks(0.9, 0))  # turned by hand 0.6 rad (> P/4) while off
    assert drive(chain, targets, lambda: not chain.status[4].responding, health=1), logs[-5:]
    assert "none within 0.524 rad of the 0.30" in chain.status[4].message
    assert bus.value(5, ct.TORQUE_ENABLE) == 0
    assert chain.status[5].responding and bus.value(6, ct.TORQUE_ENABLE) == 1
    chain.shutdown(keep_leg_torque=False)


def test_drive_mode_reverse_and_time_based_bits_are_cleared(bus: Emulator) -> None:
    stray = ct.DRIVE_REVERSE | ct.DRIVE_TIME_BASED
    for dxl_id in (1, 5):
        bus.poke(dxl_id, ct.DRIVE_MODE, stray)  # as Dynamixel Wizard may have left them
    logs: list[str] = []
    chain = new_chain(bus, logs)
    chain.connect(strict=True)
    assert [bus.value(i, ct.DRIVE_MODE) for i in IDS] == [0] * 6
    assert any("servo ID 1: drive_mode (10) was 5, set to 0" in line for line in logs)
    # wheel1 +1 rad/s: its shaft turns CCW (positive), as direction_sign +1 and the kinematics say
    start = bus.shaft(1)
    assert drive(chain, None, lambda: bus.shaft(1) > start + 100, wheels=[1.0, 0.0, 0.0, 0.0])
    assert bus.value(1, ct.GOAL_VELOCITY) == 125  # 1 rad/s x 3 = 28.65 rpm / 0.229
    # phi1 +0.2 rad: the shaft goes to the calibrated ticks, at the leg_velocity profile speed
    goal = chain.position[4] + 0.2
    chain.cycle(np.zeros(4), [goal, chain.position[5]])
    # 0.5 rad/s x 3 = 1.5 rad/s = 14.32 rpm = 62.55 units -> 63 units = 984.9 ticks/s
    assert bus.value(5, ct.PROFILE_VELOCITY) == 63
    with bus.lock:
        assert bus.servos[5].profile_speed() == pytest.approx(0.5 * 3 / (2 * math.pi) * 4096, abs=8.0)
    assert drive(chain, [goal, chain.position[5]],
                 lambda: abs(bus.shaft(5) - shaft_ticks(goal, 0)) < 1.0), bus.shaft(5)
    chain.shutdown(keep_leg_torque=False)


def test_out_of_limit_leg_commands_are_clamped_in_the_chain(bus: Emulator) -> None:
    chain = new_chain(bus, [])
    chain.connect(strict=True)

    def goals() -> list[int]:
        return [bus.value(5, ct.GOAL_POSITION), bus.value(6, ct.GOAL_POSITION)]

    # cycles until written: a stall of this busy process between the re-arm and the write can
    # trip the bus watchdog, and the servos refuse goals until a health read re-arms them
    # 3.2 rad x 3 = 9.6 rad = 6258.2 ticks; phi2: -3.2 rad x 3 x (-1) = 6258.2 ticks
    assert drive(chain, [5.0, -5.0], lambda: goals() == [6258, 6258]), goals()
    # -0.1 rad x 3 = -0.3 rad = -195.6 ticks; phi2: 0.1 x 3 x (-1) = -195.6
    assert drive(chain, [-5.0, 5.0], lambda: goals() == [-196, -196]), goals()
    chain.shutdown(keep_leg_torque=False)


def test_a_bus_watchdog_that_ran_out_unnoticed_is_rearmed(bus: Emulator) -> None:
    """A stall inside a cycle can trip a servo's watchdog while the driver's own gap check sees
    nothing; the servo then refuses every goal until the 5 Hz health read re-arms it."""
    logs: list[str] = []
    chain = new_chain(bus, logs, watchdog_ms=2500)  # no trip or gap re-arm but the planted one
    chain.connect(strict=True)
    bus.set_register(1, ct.BUS_WATCHDOG, -1)  # wheel1 in bus watchdog error (goals refused)
    assert bus.value(1, ct.BUS_WATCHDOG) == -1
    assert drive(chain, None, lambda: bus.value(1, ct.GOAL_VELOCITY) == 125, wheels=[1.0, 0.0, 0.0, 0.0],
                 health=1), logs[-3:]
    assert "[warn] bus watchdog ran out on ['wheel1']: re-armed" in logs
    assert bus.value(1, ct.BUS_WATCHDOG) == 125  # re-armed: 2500 ms in 20 ms units
    chain.shutdown(keep_leg_torque=False)


def test_position_mode_legs_get_their_joint_limits_as_position_limits(tmp_path: Path) -> None:
    """Operating Mode 3 (position, one turn: 0..4095 ticks): the servo itself clamps to Min/Max
    Position Limit, which the chain writes from leg_min/leg_max. Gear 1 and the range [0.5, 2.5]
    rad for phi1, [-2.4, -0.5] for phi2, keep the legs within one turn: 0.5 rad = 325.9 ticks,
    2.5 rad = 1629.7 ticks, 2.4 rad = 1564.5 (4096 / 2 pi a rad); phi2 on a servo mounted the
    other way round is at 326..1565 (each leg its own limits)."""
    scales = (*(JointScale(1, 3.0, 0.0) for _ in range(4)), JointScale(1, 1.0, 0.0), JointScale(-1, 1.0, 0.0))
    at_1_5_rad = 1.5 * 4096 / (2 * math.pi)  # both legs start at |phi| = 1.5 rad: 977.8 ticks
    with emulated_bus(tmp_path, shafts={5: at_1_5_rad, 6: at_1_5_rad}) as emulator:
        chain = ServoChain(chain_config(emulator.port, scales=scales, leg_mode=ct.MODE_POSITION,
                                        leg_min=(0.5, -2.4), leg_max=(2.5, -0.5)), lambda *_: None)
        chain.connect(strict=True)
        for i, limits in ((5, (326, 1630)), (6, (326, 1565))):
            assert emulator.value(i, ct.OPERATING_MODE) == ct.MODE_POSITION
            assert (emulator.value(i, ct.MIN_POSITION_LIMIT), emulator.value(i, ct.MAX_POSITION_LIMIT)) == limits
        np.testing.assert_allclose(chain.position[4:6], [1.5, -1.5], atol=TICK * 3)
        # clamped by the chain too: 1630 and 1565 ticks. Cycles (with the health read that re-arms a
        # bus watchdog) until written: a stall of this busy process can trip the watchdog first
        def goals() -> list[int]:
            return [emulator.value(5, ct.GOAL_POSITION), emulator.value(6, ct.GOAL_POSITION)]
        for _ in range(50):
            chain.cycle(np.zeros(4), [9.0, -9.0], health=1)
            if goals() == [1630, 1565]:
                break
        assert goals() == [1630, 1565]
        chain.shutdown(keep_leg_torque=False)

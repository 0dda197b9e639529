"""The servo chain's fault handling against the emulator through dynamixel_sdk: a servo that stops
answering and comes back, torque off and on, hardware errors by action. ROS-free.

Hand values (XM430-W350 e-Manual, config/driver.yaml's gear 3): a wheel at 1 rad/s turns its
motor at 3 rad/s = 28.648 rpm = 125.1 units of Goal Velocity (0.229 rpm): 125. Bus Watchdog
100 ms = 5 units of 20 ms; armed, it reads 5, or -1 once it ran out (a stall of this busy test
process between two packets). Shutdown's default 0x34 (overload, electrical shock, overheating)
turns the torque off by itself; an input voltage error (0x01) does not: then only the driver's
"torque_off" action does.
"""
import re
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from dxl_fixtures import LEG_SHAFTS, chain_config, emulated_bus, wait_for

from mirrax_control.dynamixel import control_table as ct
from mirrax_control.dynamixel.bus import BusError, PortLost
from mirrax_control.dynamixel.chain import ServoChain
from mirrax_control.dynamixel.emulator import Emulator
from mirrax_control.dynamixel.units import JointScale

WHEEL_1_RAD_S = 125
ARMED = (5, -1)  # Bus Watchdog 100 ms, or run out since
WHEELS = [1.0, 1.0, 1.0, 1.0]


@pytest.fixture
def bus(tmp_path: Path) -> Iterator[Emulator]:
    with emulated_bus(tmp_path, shafts=LEG_SHAFTS) as emulator:  # legs where one reading is one angle
        yield emulator


def new_chain(emulator: Emulator, logs: list[str] | None = None, **changes: object) -> ServoChain:
    """A chain on the emulator (chain_config with `changes`), connected; its log into `logs`."""
    sink = [] if logs is None else logs
    chain = ServoChain(chain_config(emulator.port, **changes), lambda level, msg: sink.append(f"[{level}] {msg}"))
    chain.connect(strict=True)
    return chain


def cycle_until(chain: ServoChain, until: Callable[[], object], health: int | None = None,
                recover: bool = False, cycles: int = 400) -> bool:
    """Cycle (bounded in count; each cycle waits for its packets) until `until()`; the health
    reads every 10th cycle unless `health` is given, as in driver_node (they re-arm a bus
    watchdog that a stall of this busy test process let run out)."""
    for k in range(cycles):
        if recover:
            chain.recover()
        chain.cycle(np.array(WHEELS), None, (1 if k % 10 == 0 else 0) if health is None else health)
        if until():
            return True
    return bool(until())


def test_a_servo_that_stops_answering_is_marked_missing_and_reinitialised_when_back(bus: Emulator) -> None:
    logs: list[str] = []
    chain = new_chain(bus, logs)
    # 125 units x 0.229 rpm = 28.6 rpm = 3.0 rad/s of motor, 0.9995 rad/s of wheel
    assert cycle_until(chain, lambda: np.allclose(chain.velocity[:4], 0.9995, atol=1e-3)), chain.velocity
    bus.silence(2)
    assert cycle_until(chain, lambda: not chain.status[1].responding)
    chain.cycle(np.array(WHEELS), None)
    assert chain.status[1].message.startswith("not responding: ")
    assert chain.status[1].packet_errors >= chain.cfg.max_missed
    assert chain.velocity[1] == 0.0  # not its last reading, 0.9995
    missing = [m for m in logs if m.startswith("[error] servo ID 2 (wheel2) not responding")]
    chain.recover()  # still silent: no second error, the reason kept
    chain.cycle(np.array(WHEELS), None)
    assert len(missing) == 1 and len([m for m in logs if "servo ID 2 (wheel2) not responding" in m]) == 1
    assert chain.status[1].message.startswith("not responding: ")
    bus.silence(2, False)  # a restart meanwhile: torque off, watchdog off
    bus.power_cycle(2)
    assert cycle_until(chain, lambda: bus.value(2, ct.GOAL_VELOCITY) == WHEEL_1_RAD_S, recover=True), logs[-3:]
    assert chain.status[1].responding and chain.status[1].message == "OK"
    assert "[info] servo ID 2 (wheel2) answers again: re-initialised" in logs
    assert bus.value(2, ct.TORQUE_ENABLE) == 1 and bus.value(2, ct.BUS_WATCHDOG) in ARMED
    chain.shutdown(keep_leg_torque=False)


def test_torque_off_and_on(bus: Emulator) -> None:
    logs: list[str] = []
    chain = new_chain(bus, logs)
    chain.set_torque(False)
    # bounded wait: at load 20 a status can time out and its write be served just after
    assert wait_for(lambda: [bus.value(i, ct.TORQUE_ENABLE) for i in range(1, 7)] == [0] * 6, 10.0), logs[-3:]
    for _ in range(3):  # torque off: no goals written
        chain.cycle(np.array(WHEELS), [1.0, -1.0])
    assert [bus.value(i, ct.GOAL_VELOCITY) for i in range(1, 5)] == [0] * 4
    chain.set_torque(True)  # a servo whose init lost a status at load 20: recover() brings it back
    assert cycle_until(chain, lambda: [bus.value(i, ct.TORQUE_ENABLE) for i in range(1, 7)] == [1] * 6,
                       recover=True, cycles=20)
    assert all(bus.value(i, ct.BUS_WATCHDOG) in ARMED for i in range(1, 7))
    assert cycle_until(chain, lambda: [bus.value(i, ct.GOAL_VELOCITY) for i in range(1, 5)] == [WHEEL_1_RAD_S] * 4)
    bus.silence(3)  # torque on with a servo that does not answer: marked missing, the rest on
    errors = chain.status[2].packet_errors
    chain.set_torque(True)
    assert not chain.status[2].responding and chain.status[2].packet_errors == errors + 1
    assert chain.status[2].message.startswith("not responding: initialisation for torque on failed: ")
    assert cycle_until(chain, lambda: all(chain.status[j].responding for j in (0, 1, 3, 4, 5)),
                       recover=True, cycles=20)
    bus.silence(3, False)
    bus.silence(4)  # torque off with a servo that does not answer: the others still off
    errors, warnings = chain.status[3].packet_errors, len(logs)
    chain.set_torque(False)
    assert chain.status[3].packet_errors == errors + 1
    assert [m for m in logs[warnings:] if m.startswith("[warn] ") and "ID 4" in m], logs[warnings:]
    assert wait_for(lambda: [bus.value(i, ct.TORQUE_ENABLE) for i in (1, 2, 5, 6)] == [0] * 4, 10.0)
    chain.shutdown(keep_leg_torque=False)


@pytest.mark.parametrize(("action", "torque"), [("torque_off", 0), ("report", 1), (None, 0)])
def test_an_input_voltage_error_turns_the_torque_off_only_by_the_torque_off_action(
        bus: Emulator, action: str | None, torque: int) -> None:
    """None: the chain's default action, torque_off (driver.yaml's on_hardware_error too)."""
    logs: list[str] = []
    chain = new_chain(bus, logs)
    if action is not None:
        chain.hardware_error_action = action
    bus.set_hardware_error(3, 0x01)
    assert bus.value(3, ct.TORQUE_ENABLE) == 1  # not in Shutdown 0x34: the servo keeps its torque
    assert cycle_until(chain, lambda: chain.status[2].hardware_error == 0x01, health=1)
    assert bus.value(3, ct.TORQUE_ENABLE) == torque
    assert logs.count("[error] servo ID 3 (wheel3) hardware error 0x01: input voltage") == 1
    for _ in range(3):  # the same bits again: no second log, no second torque-off
        chain.cycle(np.array(WHEELS), None, 1)
    assert sum("hardware error" in m for m in logs) == 1
    bus.set_hardware_error(3, 0)
    assert cycle_until(chain, lambda: chain.status[2].hardware_error == 0, health=1)
    assert "[info] servo ID 3 (wheel3) hardware error 0x00: cleared" in logs
    assert all(st.reboots == 0 for st in chain.status)
    chain.shutdown(keep_leg_torque=False)


def test_a_silence_of_over_half_the_bus_watchdog_is_rearmed_before_the_next_goals(bus: Emulator) -> None:
    """The chain silent for 0.6 of its 100 ms watchdog (its last_io set back: no wall-clock
    wait) while the servos' watchdogs ran out (a stall of this process; Bus Watchdog -1, goals
    read-only): the next cycle clears and re-arms them before its goals (the chain re-arms after
    half a period of silence), with no health read."""
    chain = new_chain(bus, [])
    written = False
    for _ in range(5):  # bounded; a cycle that loses its core for 100 ms after the re-arm trips again
        chain.cycle(np.zeros(4), None)
        for dxl_id in range(1, 7):
            bus.set_register(dxl_id, ct.BUS_WATCHDOG, -1)  # ran out
        chain.last_io -= 0.6 * chain.cfg.watchdog_ms / 1000.0
        chain.cycle(np.array(WHEELS), None, health=0)
        if bus.value(1, ct.GOAL_VELOCITY) == WHEEL_1_RAD_S:
            written = True
            break
    assert written, bus.rejected_writes[-3:]
    assert all(bus.value(i, ct.BUS_WATCHDOG) in ARMED for i in range(1, 7))
    chain.shutdown(keep_leg_torque=False)


def test_a_servo_missing_at_a_lenient_start_is_logged_once_by_name(tmp_path: Path) -> None:
    """connect(strict=False) with servo ID 3 absent: the others start, ID 3 is marked missing with
    one error that names it (an operator must learn it at start-up), and a recover() while it is
    still absent does not log it again."""
    with emulated_bus(tmp_path, ids=[1, 2, 4, 5, 6], shafts=LEG_SHAFTS) as emulator:
        logs: list[str] = []
        chain = ServoChain(chain_config(emulator.port), lambda level, msg: logs.append(f"[{level}] {msg}"))
        chain.connect(strict=False)
        assert [st.responding for st in chain.status] == [True, True, False, True, True, True]
        assert chain.status[2].message.startswith("not responding: ")
        missing = [m for m in logs if "servo ID 3 (wheel3) not responding" in m]
        assert len(missing) == 1 and missing[0].startswith("[error] "), logs
        chain.recover()
        assert len([m for m in logs if "servo ID 3 (wheel3) not responding" in m]) == 1
        chain.shutdown(keep_leg_torque=False)


def test_a_lasting_hardware_error_is_rebooted_again_after_a_second(bus: Emulator) -> None:
    """The reboot action reboots a servo with a hardware error at most once a second: an error
    that comes back 1.5 s after the last reboot (last_reboot set back: no wall-clock wait) is
    rebooted again, each reboot counted once and logged as a warning."""
    logs: list[str] = []
    chain = new_chain(bus, logs)
    chain.hardware_error_action = "reboot"
    st = chain.status[2]
    for reboots in (1, 2):
        bus.set_hardware_error(3, 0x20)  # overload: the servo turns its torque off
        st.last_reboot = min(st.last_reboot, time.monotonic() - 1.5)
        assert cycle_until(chain, lambda r=reboots: st.reboots >= r, health=1, cycles=20), logs[-3:]
        assert st.reboots == reboots and st.responding
        assert logs.count("[warn] rebooting servo ID 3 (wheel3) after hardware error") == reboots
    assert bus.value(3, ct.HARDWARE_ERROR_STATUS) == 0 and bus.value(3, ct.TORQUE_ENABLE) == 1
    chain.shutdown(keep_leg_torque=False)


def test_a_reboot_whose_reinitialisation_fails_marks_the_servo_missing(bus: Emulator) -> None:
    """After the reboot the servo answers as another model (its Model Number poked): the
    re-initialisation fails, the cycle does not raise, and the servo is marked missing with the
    reason, logged once as an error."""
    logs: list[str] = []
    chain = new_chain(bus, logs)
    chain.hardware_error_action = "reboot"
    bus.set_register(3, ct.MODEL_NUMBER, 1060)  # XL430-W250's
    bus.set_hardware_error(3, 0x20)
    assert cycle_until(chain, lambda: not chain.status[2].responding, health=1, cycles=20), logs[-3:]
    assert chain.status[2].reboots == 1
    assert chain.status[2].message.startswith("not responding: re-initialisation after reboot failed: ")
    assert "is model 1060" in chain.status[2].message
    errors = [m for m in logs if m.startswith("[error] servo ID 3 (wheel3) not responding: re-init")]
    assert len(errors) == 1, logs[-3:]
    assert all(chain.status[j].responding for j in (0, 1, 3, 4, 5))
    chain.shutdown(keep_leg_torque=False)


def test_a_torque_off_without_a_status_is_counted_and_logged(bus: Emulator) -> None:
    """The torque_off action on a servo that answers reads but not writes (Status Return Level 1,
    e-Manual 68: the status of a read only): its torque goes off, and the lost status adds one to
    its packet errors (one already, from a dropped status) and is logged as a warning. The
    watchdog is 2.5 s so that no re-arm (a write) runs unless the cycles are 1.25 s apart."""
    logs: list[str] = []
    chain = new_chain(bus, logs, watchdog_ms=2500)
    st = chain.status[2]
    bus.drop_status(1, 3)  # the next cycle's sync read loses servo 3's status: retried
    chain.cycle(np.array(WHEELS), None)
    assert st.packet_errors == 1 and st.responding
    bus.set_register(3, ct.STATUS_RETURN_LEVEL, 1)
    bus.set_hardware_error(3, 0x01)  # input voltage: not in Shutdown, the driver turns it off
    assert cycle_until(chain, lambda: st.hardware_error == 0x01, health=1, cycles=20)
    assert wait_for(lambda: bus.value(3, ct.TORQUE_ENABLE) == 0, 10.0)
    assert st.packet_errors == 2
    assert [m for m in logs if m.startswith("[warn] ") and "ID 3" in m], logs[-3:]
    bus.set_register(3, ct.STATUS_RETURN_LEVEL, 2)
    chain.shutdown(keep_leg_torque=False)


def test_the_health_read_in_e_manual_units_only_when_asked(bus: Emulator) -> None:
    """health 2 reads Present Current (2.69 mA), Present Input Voltage (0.1 V) and Present
    Temperature (1 deg C), e-Manual 126, 144, 146; health 0 and 1 do not. 2.5 s watchdog: a stall
    of this process must not stop the wheel (and its current) before the read."""
    chain = new_chain(bus, watchdog_ms=2500)
    bus.set_register(1, ct.PRESENT_INPUT_VOLTAGE, 118)
    bus.set_register(1, ct.PRESENT_TEMPERATURE, 47)
    assert cycle_until(chain, lambda: bus.value(1, ct.PRESENT_VELOCITY) == WHEEL_1_RAD_S, health=0)
    chain.cycle(np.array(WHEELS), None, 1)
    st = chain.status[0]
    assert np.isnan([st.voltage, st.temperature, st.current]).all()
    chain.cycle(np.array(WHEELS), None, 2)
    assert st.voltage == pytest.approx(11.8) and st.temperature == 47.0
    current = bus.value(1, ct.PRESENT_CURRENT)  # the emulator's load model: Present Velocity // 4
    assert current == WHEEL_1_RAD_S // 4 and st.current == pytest.approx(current * 2.69e-3)
    assert chain.status[4].voltage == pytest.approx(12.0) and chain.status[4].temperature == 35.0  # initial values
    chain.shutdown(keep_leg_torque=False)


def test_a_silent_servo_is_missing_after_exactly_max_missed_cycles(bus: Emulator) -> None:
    """Each cycle with servo ID 3 silent: the sync read fails twice (retries 2, two packet errors),
    then its own read fails (one more, one miss); missing after max_missed = 3 such cycles, not
    2. A miss followed by an answer resets the count. 2.5 s watchdog: no re-arm writes in between."""
    chain = new_chain(bus, watchdog_ms=2500)
    st = chain.status[2]
    assert chain.retries == 0 and st.packet_errors == 0 and st.misses == 0
    bus.drop_status(3, 3)  # both sync reads and its own read
    chain.cycle(np.array(WHEELS), None)
    assert chain.retries == 2 and st.packet_errors == 3 and st.misses == 1
    bus.drop_status(2, 3)  # both sync reads; its own read answers
    chain.cycle(np.array(WHEELS), None)
    assert chain.retries == 4 and st.packet_errors == 5 and st.misses == 0 and st.responding
    bus.silence(3)
    for cycle in (1, 2, 3):
        chain.cycle(np.array(WHEELS), None)
        assert st.misses == cycle and st.packet_errors == 5 + 3 * cycle
        assert st.responding == (cycle < 3)
    # the reason: the last read's error, as the SDK words it
    assert st.message.startswith("not responding: read of ") and "from servo ID 3: " in st.message, st.message
    bus.silence(3, False)
    chain.shutdown(keep_leg_torque=False)


def test_lost_start_up_statuses_are_retried_then_fail_naming_the_servo(tmp_path: Path) -> None:
    """connect retries a servo's initialisation INIT_ATTEMPTS = 3 times: two lost statuses of
    servo ID 3 cost nothing; a servo that never answers fails a strict start naming it, and no
    torque is left on (the legs' included: ID 6 is the last to start)."""
    with emulated_bus(tmp_path, shafts=LEG_SHAFTS) as emulator:
        chain = ServoChain(chain_config(emulator.port), lambda level, msg: None)
        emulator.drop_status(2, 3)
        chain.connect(strict=True)
        assert all(st.responding and st.message == "OK" for st in chain.status)
        chain.shutdown(keep_leg_torque=False)
        emulator.silence(6)
        chain = ServoChain(chain_config(emulator.port), lambda level, msg: None)
        with pytest.raises(BusError, match="servo ID 6"):
            chain.connect(strict=True)
        assert [emulator.value(i, ct.TORQUE_ENABLE) for i in (1, 2, 3, 4, 5)] == [0] * 5
        assert chain.bus is None and not chain.connected


def test_a_chain_before_connect_and_after_disconnect(bus: Emulator) -> None:
    """Before connect: not connected, a cycle raises PortLost naming the port, shutdown does
    nothing; connected, the servos answer at once and a status is waited for as long as the
    cycle's margin says; six joints; a config without six ids is refused."""
    logs: list[str] = []
    chain = ServoChain(chain_config(bus.port), lambda level, msg: logs.append(msg))
    assert chain.connected is False and chain.retries == 0
    with pytest.raises(PortLost, match=re.escape(f"port {bus.port} is not open")):
        chain.cycle(np.array(WHEELS), None)
    chain.shutdown(keep_leg_torque=False)
    assert logs == []
    chain.connect(strict=True)
    assert chain.connected is True
    # the status timeout of every cycle after the start: 10 bits a byte at 1 Mbaud = 0.01 ms a
    # byte, no USB latency on a pty, the 200 ms margin (not the start's init margin)
    assert chain.bus.status_timeout_ms(11) == pytest.approx(11 * 0.01 + 0.0 + 200.0)
    # Return Delay Time 0: the status at once (the factory's 250 is 500 us of every transfer)
    assert [bus.value(i, ct.RETURN_DELAY_TIME) for i in range(1, 7)] == [0] * 6
    chain.cycle(np.array(WHEELS), None)
    assert chain.position.shape == chain.velocity.shape == (6,)
    chain.shutdown(keep_leg_torque=False)
    assert chain.connected is False and chain.bus is None
    with pytest.raises(ValueError):
        ServoChain(chain_config(bus.port, ids=(1, 2, 3, 4, 5)), lambda level, msg: None)


def test_a_leg_profile_velocity_never_rounds_to_zero(bus: Emulator) -> None:
    """Profile Velocity 0 is no limit at all (e-Manual 112): a leg velocity of 0.001 rad/s
    (0.003 rad/s of motor, 0.125 units of 0.229 rpm) is sent as 1, the slowest profile."""
    chain = new_chain(bus, leg_velocity=0.001)
    assert [bus.value(i, ct.PROFILE_VELOCITY) for i in (5, 6)] == [1, 1]
    assert [bus.value(i, ct.VELOCITY_LIMIT) for i in (5, 6)] == [1, 1]
    chain.shutdown(keep_leg_torque=False)


def test_a_failed_watchdog_rearm_is_counted_and_logged(bus: Emulator) -> None:
    """The re-arm after a silence (last_io set back past half the watchdog) on a servo that does
    not answer writes (Status Return Level 1): one packet error more (one already, from a dropped
    status) and a warning; the cycle goes on."""
    logs: list[str] = []
    chain = new_chain(bus, logs)
    st = chain.status[2]
    bus.drop_status(1, 3)
    chain.cycle(np.array(WHEELS), None)
    assert st.packet_errors == 1
    bus.set_register(3, ct.STATUS_RETURN_LEVEL, 1)
    chain.last_io -= chain.cfg.watchdog_ms / 1000.0
    warnings = len(logs)
    chain.cycle(np.array(WHEELS), None)
    assert st.packet_errors == 2 and st.responding
    assert [m for m in logs[warnings:] if m.startswith("[warn] ") and "servo ID 3" in m], logs[warnings:]
    bus.set_register(3, ct.STATUS_RETURN_LEVEL, 2)
    chain.shutdown(keep_leg_torque=False)


def test_each_leg_gets_the_profile_velocity_of_its_own_gear(bus: Emulator) -> None:
    """leg_velocity 0.5 rad/s: gear 3 turns the motor at 1.5 rad/s = 14.32 rpm = 62.5 units of
    0.229 rpm (63), gear 2 at 1.0 rad/s = 9.55 rpm = 41.7 units (42), as test_driver_node's rig."""
    scales = (*(JointScale(1, 3.0, 0.0) for _ in range(5)), JointScale(1, 2.0, 0.0))
    chain = new_chain(bus, scales=scales)
    assert [bus.value(i, ct.PROFILE_VELOCITY) for i in (5, 6)] == [63, 42]
    assert [bus.value(i, ct.VELOCITY_LIMIT) for i in (5, 6)] == [63, 42]
    chain.shutdown(keep_leg_torque=False)

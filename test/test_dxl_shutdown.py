"""Shutdown after a SIGINT that lands inside a bus transfer: the wheels stop, torque goes off.
And shutdown's own steps: legs that keep their torque, lost statuses retried, a servo that does
not answer.

The KeyboardInterrupt is raised the way SIGINT raises it in driver_node (a Python signal handler
in the main thread, between two bytecodes of whatever runs), here from SIGALRM at a random
moment of back-to-back bus cycles against the emulator. MIRRAX_INTERRUPT_RUNS sets the count
(the default keeps CI fast; the report's 200 runs: MIRRAX_INTERRUPT_RUNS=200).
"""
import os
import random
import signal
import traceback
from pathlib import Path

import numpy as np
import pytest
from dxl_fixtures import IDS, LEG_SHAFTS, chain_config, emulated_bus, slave_fds

from mirrax_control.dynamixel import control_table as ct
from mirrax_control.dynamixel.bus import BusError
from mirrax_control.dynamixel.chain import ServoChain

RUNS = int(os.environ.get("MIRRAX_INTERRUPT_RUNS", "30"))
CYCLES = 200  # bound: the alarm fires long before (its delay is at most a few cycles)


def _interrupt(_signum: int, _frame: object) -> None:
    raise KeyboardInterrupt


def test_shutdown_after_an_interrupted_transfer_stops_wheels_and_releases_torque(tmp_path: Path) -> None:
    rng = random.Random(16)
    logs: list[str] = []
    inside_sdk = 0
    previous = signal.signal(signal.SIGALRM, _interrupt)
    try:
        with emulated_bus(tmp_path, shafts=LEG_SHAFTS) as emulator:
            emulator.latency_s = 0.001  # the status packets take a while: most time is in transfers
            # a margin no scheduling delay reaches (the emulator is a thread of this process:
            # under --load 2 a 300 ms margin ran out on three attempts of one reconnect); it
            # costs nothing here, every packet is answered: this test is about shutdown
            chain = ServoChain(chain_config(emulator.port, timeout_margin_ms=2000.0),
                               lambda level, msg: logs.append(msg))
            for run in range(RUNS):
                try:
                    chain.connect(strict=True)
                except BusError as exc:
                    raise AssertionError(f"run {run}: reconnect failed: {exc}; log: {logs}") from exc
                legs = chain.position[4:6].copy()
                # the wheels turning first (a stall of this process may trip the servos' bus
                # watchdog; the driver re-arms it at its next health read)
                for _ in range(CYCLES):
                    chain.cycle(np.full(4, 1.0), legs, health=1)
                    if all(emulator.value(i, ct.GOAL_VELOCITY) != 0 for i in IDS[:4]):
                        break
                assert all(emulator.value(i, ct.GOAL_VELOCITY) != 0 for i in IDS[:4]), (
                    run, [emulator.value(i, ct.BUS_WATCHDOG) for i in IDS], logs[-3:])
                try:
                    signal.setitimer(signal.ITIMER_REAL, rng.uniform(0.0005, 0.02))
                    for _ in range(CYCLES):
                        chain.cycle(np.full(4, 1.0), legs, health=rng.choice((0, 1, 2)))
                    raise AssertionError("the alarm never fired")
                except KeyboardInterrupt as exc:
                    frames = traceback.extract_tb(exc.__traceback__)
                    inside_sdk += any("dynamixel_sdk" in f.filename for f in frames)
                finally:
                    signal.setitimer(signal.ITIMER_REAL, 0.0)
                chain.shutdown(keep_leg_torque=False)
                goals = [emulator.value(i, ct.GOAL_VELOCITY) for i in IDS[:4]]
                torque = [emulator.value(i, ct.TORQUE_ENABLE) for i in IDS]
                assert goals == [0] * 4 and torque == [0] * 6, (run, goals, torque, logs)
    finally:
        signal.signal(signal.SIGALRM, previous)
    print(f"\n{RUNS} of {RUNS} interrupted runs shut down cleanly; {inside_sdk} interrupts landed "
          "inside a dynamixel_sdk transfer")
    assert inside_sdk >= RUNS // 2  # the test exercises what it claims


@pytest.fixture
def chain_on_bus(tmp_path: Path):
    with emulated_bus(tmp_path, shafts=LEG_SHAFTS) as emulator:
        logs: list[str] = []
        chain = ServoChain(chain_config(emulator.port), lambda level, msg: logs.append(f"[{level}] {msg}"))
        chain.connect(strict=True)
        for _ in range(3):
            chain.cycle(np.ones(4), None)
        yield emulator, chain, logs


def test_shutdown_keeping_the_legs_torque_turns_only_their_watchdog_off(chain_on_bus) -> None:
    """keep_leg_torque: wheels zero and limp; the legs hold (torque on) with Bus Watchdog 0, so
    that the silence after the driver's exit does not trip it; the port closed."""
    emulator, chain, logs = chain_on_bus
    held = slave_fds(emulator.slave_name)
    chain.shutdown(keep_leg_torque=True)
    assert [emulator.value(i, ct.GOAL_VELOCITY) for i in (1, 2, 3, 4)] == [0] * 4
    assert [emulator.value(i, ct.TORQUE_ENABLE) for i in IDS] == [0, 0, 0, 0, 1, 1]
    assert [emulator.value(i, ct.BUS_WATCHDOG) for i in (5, 6)] == [0, 0]
    assert [emulator.value(i, ct.BUS_WATCHDOG) for i in (1, 2, 3, 4)] != [0] * 4  # left armed
    assert chain.bus is None and not chain.connected and not any(st.responding for st in chain.status)
    assert slave_fds(emulator.slave_name) == held - 1 and not [m for m in logs if m.startswith("[warn]")]


def test_shutdown_retries_a_lost_status_and_goes_on_past_a_silent_servo(chain_on_bus) -> None:
    """Each step is tried up to 3 times: two lost statuses of servo 2's torque-off cost nothing
    (no warning); servo 3 silent fails its step once, logged, and every other servo is still
    released and the port closed."""
    emulator, chain, logs = chain_on_bus
    held = slave_fds(emulator.slave_name)
    emulator.drop_status(2, 2)
    emulator.silence(3)
    chain.shutdown(keep_leg_torque=False)
    warnings = [m for m in logs if m.startswith("[warn]")]
    assert len(warnings) == 1 and warnings[0].startswith("[warn] shutdown: torque off of ID 3 failed: "), warnings
    assert [emulator.value(i, ct.TORQUE_ENABLE) for i in (1, 2, 4, 5, 6)] == [0] * 5
    assert [emulator.value(i, ct.GOAL_VELOCITY) for i in (1, 2, 4)] == [0] * 3
    assert chain.bus is None and not chain.connected and slave_fds(emulator.slave_name) == held - 1

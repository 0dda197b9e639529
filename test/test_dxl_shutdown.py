"""Shutdown after a SIGINT that lands inside a bus transfer: the wheels stop, torque goes off.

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
from dxl_fixtures import IDS, LEG_SHAFTS, chain_config, emulated_bus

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

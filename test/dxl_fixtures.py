"""Helpers for the Dynamixel tests: emulator on a temp link, driver_node subprocess, ROS probe.

The lead's chain test can reuse them: `with emulated_bus(tmp_path) as emu, DriverProcess(...)`.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any, Self

from mirrax_control.dynamixel.chain import ChainConfig
from mirrax_control.dynamixel.emulator import Emulator
from mirrax_control.dynamixel.units import JointScale

IDS = [1, 2, 3, 4, 5, 6]
# Leg shafts (ticks) at power-up that chain_config reads unambiguously: phi1 = 2800 ticks / 3
# = 1.432 rad, phi2 = 1000 ticks / 3 - 120 deg = -1.583 rad, inside the windows (1.206, 1.894)
# and (-1.894, -1.206) rad of the leg_angle rule (README: leg angles at power-up).
LEG_SHAFTS = {5: 2800.0, 6: 1000.0}


def chain_config(port: str, **changes: Any) -> ChainConfig:
    """The driver's default bus setup (config/driver.yaml, gear 3) on `port`; the status timeout
    margin is long because the emulator thread shares the test's GIL and cores (a busy machine
    must not time a status packet out)."""
    default = ChainConfig(
        port=port, baudrate=1000000, ids=tuple(IDS),
        scales=tuple(JointScale(1, 3.0, 0.0) for _ in IDS), leg_mode=4,
        wheel_velocity_limit=1.6, leg_velocity=0.5, leg_min=(-0.1, -3.2), leg_max=(3.2, 0.1),
        watchdog_ms=100, timeout_margin_ms=200.0)
    return replace(default, **changes)


def slave_fds(path: str, pid: int | str = "self") -> int:
    """How many file descriptors of process `pid` hold `path` (the emulator's pty slave) open."""
    count = 0
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            count += os.readlink(fd) == path
        except OSError:  # closed meanwhile
            continue
    return count


def wait_for(predicate: Callable[[], Any], timeout: float, poll: float = 0.01,
             spin: Callable[[float], None] | None = None) -> Any:
    """Poll `predicate` until truthy (returned) or `timeout` s pass (returns the last value)."""
    deadline = time.monotonic() + timeout
    value = predicate()
    while not value and time.monotonic() < deadline:
        if spin is not None:
            spin(poll)
        else:
            time.sleep(poll)
        value = predicate()
    return value


@contextmanager
def emulated_bus(tmp_path: Path, ids: list[int] | None = None,
                 shafts: dict[int, float] | None = None) -> Iterator[Emulator]:
    """Emulator serving on a pty with a symlink at tmp_path/dxl (shafts: Emulator's)."""
    emulator = Emulator(ids or IDS, tmp_path / "dxl", shafts)
    emulator.start()
    try:
        yield emulator
    finally:
        emulator.stop()


def ros_env(domain_id: int) -> dict[str, str]:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")
    return env


class DriverProcess:
    """`python -m mirrax_control.nodes.driver_node` with parameters, output in a log file."""

    def __init__(self, port: str, log_path: Path, domain_id: int, **params: Any) -> None:
        args = [sys.executable, "-m", "mirrax_control.nodes.driver_node", "--ros-args",
                "-p", f"port:={port}"]
        for name, value in params.items():
            text = str(value).replace(" ", "").lower() if isinstance(value, (bool, list)) else str(value)
            args += ["-p", f"{name}:={text}"]
        self.log_path = log_path
        self._log = open(log_path, "w")  # noqa: SIM115 (closed in stop)
        self.proc = subprocess.Popen(args, stdout=self._log, stderr=subprocess.STDOUT,
                                     env=ros_env(domain_id), cwd=Path(__file__).resolve().parents[1])

    def output(self) -> str:
        return self.log_path.read_text()

    def stop(self, timeout: float = 10.0) -> int:
        """SIGINT (as Ctrl-C), wait; kill if it does not stop. Returns the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout)
        self._log.close()
        return self.proc.returncode

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

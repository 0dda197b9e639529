"""`-p` after `--params-file` takes effect for every node parameter: each node started as
`ros2 run` starts it (its own process, the packaged parameter file, then `-p` overrides of every
parameter the file sets for it), its values read back over its parameter service
(rcl_interfaces/GetParameters). The reference is the override itself, chosen to differ from
the file's value."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml
from dxl_fixtures import emulated_bus, ros_env
from rcl_interfaces.srv import GetParameters
from rclpy.parameter import parameter_value_to_python
from ros_helpers import ros

from mirrax_control.config import flatten
from mirrax_control.nodes import driver_node, mock_driver_node, setpoint_params

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config" / "mirrax.yaml"
DRIVER_CONFIG = ROOT / "config" / "driver.yaml"
GAP = ROOT / "config" / "scenarios" / "narrow_gap.yaml"
DOMAIN = 44
START_TIMEOUT = 30.0  # s: process start, discovery, service ready (a loaded 2-core machine)
ATTEMPTS = 3
# A parameter the table below leaves out gets one from its default (`derived`).
EXPLICIT: dict[str, dict[str, Any]] = {
    "setpoint_node": {
        "rate_hz": 10.0, "controller.dt": 0.1,  # validated together
        "trigger": "timer", "pose_source": "pose", "joint_names": ["leg_a", "leg_b"],
        "world_frame": "map", "obstacles_file": str(GAP), "initial_goal_legs": [0.5, -0.5],
        "u_lim_max": [1.7] * 6,
        "controller.eta": 5.0, "controller.balance_model": "support_polygon",
        "controller.enable_collision": False, "robot.wheel_radius": 0.07,
        "planner": "ompl", "planning.time_limit": 3.0, "planning.max_replans": 5,
    },
    "mock_driver_node": {
        "initial_q": [0.1, 0.2, 0.3, 0.4, -0.5], "odom_frame": "map", "base_frame": "base",
        "robot.base_mass": 3.5, "world_file": str(GAP),
    },
    "driver_node": {
        "ids": [11, 12, 13, 14, 15, 16], "baudrate": 2000000, "direction_sign": [1, -1, 1, -1, 1, -1],
        "position_offset": [0.1, 0.1, 0.1, 0.1, -0.01, 0.01], "rate_hz": 25.0,
        "on_hardware_error": "report", "odom_frame": "map", "base_frame": "base",
        "robot_config": str(CONFIG), "leg_operating_mode": 3,  # legs within one motor turn:
        "leg_position_min": [0.0, -2.0], "leg_position_max": [2.0, 0.0],
        "bus_watchdog_ms": 200, "max_missed_reads": 5,
        "timeout_margin_ms": 40.0,  # the emulator answers from this loaded test process
        "init_timeout_margin_ms": 2000.0,
    },
}


def derived(name: str, default: Any) -> Any:
    """A valid value unlike `default`: flipped, or a number or list a little larger."""
    if isinstance(default, bool):
        return not default
    if isinstance(default, int):
        return default + 1
    if isinstance(default, float):
        return round(default * 1.5 + 0.01, 6)
    if isinstance(default, list) and all(isinstance(v, float) for v in default):
        return [round(v * 1.05 + 0.01, 6) for v in default]
    raise AssertionError(f"{name}: give an override in EXPLICIT (default {default!r})")


def file_values(node: str) -> dict[str, Any]:
    """What the packaged files set for a node's own parameters."""
    if node == "driver_node":
        return dict(yaml.safe_load(DRIVER_CONFIG.read_text())["driver_node"]["ros__parameters"])
    block = flatten(yaml.safe_load(CONFIG.read_text())["/**"]["ros__parameters"])
    own = setpoint_params.NODE_PARAMETERS if node == "setpoint_node" else mock_driver_node.NODE_PARAMETERS
    return {k: v for k, v in block.items() if k in own}


def overrides(node: str, **known: Any) -> dict[str, Any]:
    explicit = {**EXPLICIT[node], **known}
    values = {name: derived(name, value) for name, value in file_values(node).items()
              if name not in explicit}
    values.update(explicit)
    for name, value in values.items():
        assert file_values(node).get(name) != value, f"{name}: the override must differ from the file"
    return values


def arg(name: str, value: Any) -> list[str]:
    text = yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("\n...")
    return ["-p", f"{name}:={text}"]


def start(node: str, params_file: Path, values: dict[str, Any], log: Path) -> subprocess.Popen:
    args = [sys.executable, "-m", f"mirrax_control.nodes.{node}", "--ros-args",
            "--params-file", str(params_file)]
    for name, value in values.items():
        args += arg(name, value)
    with open(log, "w") as out:  # the child keeps its own descriptor
        return subprocess.Popen(args, stdout=out, stderr=subprocess.STDOUT, env=ros_env(DOMAIN), cwd=ROOT)


def read_back(node: str, names: list[str], proc: subprocess.Popen, log: Path) -> dict[str, Any]:
    """The node's values of `names`, over /<node>/get_parameters."""
    with ros(DOMAIN) as r:
        client = r.probe.create_client(GetParameters, f"/{node}/get_parameters")
        assert r.spin_until(lambda: client.service_is_ready() or proc.poll() is not None, START_TIMEOUT), \
            f"{node}: no parameter service: {log.read_text()}"
        assert proc.poll() is None, f"{node} exited {proc.returncode}: {log.read_text()}"
        # A request sent as the service turns ready can be lost while DDS still matches the
        # reply path (or wait while the node finishes starting): ask again, a bounded number of times.
        for _ in range(ATTEMPTS):
            future = client.call_async(GetParameters.Request(names=names))
            if r.spin_until(future.done, 10.0):
                return {n: parameter_value_to_python(v) for n, v in zip(names, future.result().values)}
        raise AssertionError(f"{node}: no answer to {ATTEMPTS} requests: {log.read_text()}")


def stop(proc: subprocess.Popen) -> None:
    proc.terminate()
    try:
        proc.wait(10.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(10.0)


def plain(value: Any) -> Any:
    return list(value) if not isinstance(value, (bool, int, float, str)) else value


@pytest.mark.parametrize("node", ["setpoint_node", "mock_driver_node", "driver_node"])
def test_command_line_overrides_beat_the_packaged_file(node: str, tmp_path: Path) -> None:
    log = tmp_path / f"{node}.log"
    if node == "driver_node":
        assert driver_node.PARAMETERS.keys() == file_values(node).keys()
        with emulated_bus(tmp_path, EXPLICIT[node]["ids"]) as emulator:
            values = overrides(node, port=str(emulator.port))
            assert set(file_values(node)) <= set(values)  # every parameter the file sets
            proc = start(node, DRIVER_CONFIG, values, log)
            try:
                got = read_back(node, list(values), proc, log)
            finally:
                stop(proc)
    else:
        values = overrides(node)
        assert set(file_values(node)) <= set(values)  # every parameter the file sets
        proc = start(node, CONFIG, values, log)
        try:
            got = read_back(node, list(values), proc, log)
        finally:
            stop(proc)
    assert {name: plain(v) for name, v in got.items()} == values

"""`colcon build` of the package in a scratch workspace installs what ROS 2 tools look for."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
IGNORE = shutil.ignore_patterns(".venv", "venv", "build", "install", "log", ".git", "*.egg-info",
                                "__pycache__", ".pytest_cache", ".ruff_cache", "out")


def find_colcon() -> str | None:
    for candidate in (Path(sys.executable).parent / "colcon", Path("/tmp/venv/bin/colcon")):
        if candidate.is_file() and os.access(candidate, os.X_OK):
            return str(candidate)
    return shutil.which("colcon")


@pytest.fixture(scope="module")
def install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    colcon = find_colcon()
    if colcon is None:
        pytest.skip("colcon is not installed (pip install colcon-core colcon-ros ...)")
    ws = tmp_path_factory.mktemp("ws")
    shutil.copytree(ROOT, ws / "src" / "mirrax_control", ignore=IGNORE)  # a copy: the tree stays clean
    env = {k: v for k, v in os.environ.items() if not k.startswith(("COLCON", "AMENT_PREFIX", "PYTHONPATH"))}
    cmd = [colcon, "--log-base", str(ws / "log"), "build", "--base-paths", str(ws / "src"),
           "--build-base", str(ws / "build"), "--install-base", str(ws / "install"),
           "--event-handlers", "console_direct+"]  # the build output, for the failure message
    proc = subprocess.run(cmd, cwd=ws, env=env, capture_output=True, text=True, timeout=300, check=False)
    if proc.returncode != 0:
        output = proc.stdout[-3000:] + proc.stderr[-3000:]
        pytest.fail(f"colcon build failed (exit {proc.returncode}):\n{output}")
    return ws / "install" / "mirrax_control"


@pytest.mark.parametrize("relative", [
    "share/mirrax_control/package.xml",
    "share/ament_index/resource_index/packages/mirrax_control",
    "share/mirrax_control/config/mirrax.yaml",
    "lib/mirrax_control/setpoint_node",
    "lib/mirrax_control/mock_driver_node",
    "lib/mirrax_control/driver_node",
])
def test_installed_file(install: Path, relative: str) -> None:
    path = install / relative
    assert path.is_file(), f"{relative} missing from the install space"
    if relative.startswith("lib/"):
        assert os.access(path, os.X_OK)


def test_installed_package_finds_its_config(install: Path) -> None:
    # Through the ament index, as `ros2 run` would: the share directory's config/mirrax.yaml.
    site = next(install.glob("lib/python*/site-packages"))
    env = dict(os.environ, AMENT_PREFIX_PATH=str(install), PYTHONPATH=str(site))
    code = ("import mirrax_control, mirrax_control.config as c, mirrax_control.model as m; "
            "m.load_model(); print(mirrax_control.__file__); print(c.default_config_path())")
    proc = subprocess.run([sys.executable, "-c", code], env=env, cwd=install, capture_output=True,
                          text=True, timeout=60, check=False)
    assert proc.returncode == 0, proc.stderr
    module, config = proc.stdout.split()
    assert Path(module).is_relative_to(install)
    if not (Path(sys.prefix) / "share" / "mirrax_control" / "config" / "mirrax.yaml").is_file():
        # (a non-editable pip install into this interpreter would be found first)
        assert Path(config) == install / "share" / "mirrax_control" / "config" / "mirrax.yaml"

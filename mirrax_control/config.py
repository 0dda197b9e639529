"""Read config/mirrax.yaml (ROS 2 parameter-file form) and validate its values.

The file's `/**: ros__parameters:` block is shared by every node and by the ROS-free core;
`robot.*` describes the robot (model.RobotModel) and `controller.*` the QP (params.ControllerParams).
"""
from __future__ import annotations

import contextlib
import math
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml


class ConfigError(ValueError):
    """A configuration value is missing or invalid; the message names the key and the value."""


def default_config_path() -> Path:
    """The packaged config/mirrax.yaml (source tree, wheel or colcon install)."""
    candidates = [
        Path(__file__).resolve().parents[1] / "config" / "mirrax.yaml",  # source tree, pip -e
        Path(sys.prefix) / "share" / "mirrax_control" / "config" / "mirrax.yaml",  # pip install
    ]
    # Installed in a ROS workspace (colcon): share/mirrax_control. No ROS (no AMENT_PREFIX_PATH:
    # OSError), or not in its index: skip.
    with contextlib.suppress(ImportError, LookupError, ValueError, OSError):
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory("mirrax_control")) / "config" / "mirrax.yaml")
    for path in candidates:
        if path.is_file():
            return path
    raise ConfigError(f"config/mirrax.yaml not found (looked in {[str(p) for p in candidates]})")


def read_parameters(path: str | Path | None = None) -> dict[str, Any]:
    """The `/**` ros__parameters block of a parameter file, flattened to dotted keys."""
    path = Path(path) if path is not None else default_config_path()
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"cannot read parameter file {path}: {exc}") from exc
    if not isinstance(doc, Mapping):
        raise ConfigError(f"{path}: expected a mapping at the top level")
    block = doc.get("/**", {})
    if not isinstance(block, Mapping) or not isinstance(block.get("ros__parameters"), Mapping):
        raise ConfigError(f"{path}: expected '/**: ros__parameters:' with the robot and controller")
    return flatten(block["ros__parameters"])


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested mappings to dotted keys, as ROS 2 names parameters ({'a': {'b': 1}} -> {'a.b': 1})."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(flatten(value, name + "."))
        else:
            flat[name] = value
    return flat


def section(params: Mapping[str, Any], name: str) -> dict[str, Any]:
    """The keys under `name.` with the prefix removed."""
    prefix = name + "."
    return {k[len(prefix):]: v for k, v in params.items() if k.startswith(prefix)}


def number(params: Mapping[str, Any], key: str, *, low: float = -math.inf,
           high: float = math.inf, low_open: bool = False) -> float:
    """A finite number in [low, high] (or (low, high] with low_open)."""
    value = _get(params, key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{key}: expected a finite number, got {value!r}")
    if value < low or value > high or (low_open and value == low):
        bracket = "(" if low_open else "["
        raise ConfigError(f"{key}: must be in {bracket}{low}, {high}], got {value!r}")
    return float(value)


def array(params: Mapping[str, Any], key: str, length: int | None = None, *,
          low: float = -math.inf, low_open: bool = False, min_length: int = 1) -> np.ndarray:
    """A list of finite numbers, of a given length, each >= low (> low with low_open)."""
    value = _get(params, key)
    if not isinstance(value, (list, tuple, np.ndarray)):
        raise ConfigError(f"{key}: expected a list of numbers, got {value!r}")
    if length is not None and len(value) != length:
        raise ConfigError(f"{key}: expected {length} numbers, got {len(value)}: {list(value)!r}")
    if len(value) < min_length:
        raise ConfigError(f"{key}: expected at least {min_length} numbers, got {list(value)!r}")
    for item in value:
        if isinstance(item, bool) or not isinstance(item, (int, float, np.number)) \
                or not math.isfinite(item):
            raise ConfigError(f"{key}: expected finite numbers, got {item!r} in {list(value)!r}")
        if item < low or (low_open and item == low):
            relation = ">" if low_open else ">="
            raise ConfigError(f"{key}: every value must be {relation} {low}, got {item!r}")
    return np.asarray(value, dtype=float)


def flag(params: Mapping[str, Any], key: str) -> bool:
    value = _get(params, key)
    if not isinstance(value, bool):
        raise ConfigError(f"{key}: expected true or false, got {value!r}")
    return value


def choice(params: Mapping[str, Any], key: str, options: tuple[str, ...]) -> str:
    value = _get(params, key)
    if value not in options:
        raise ConfigError(f"{key}: expected one of {', '.join(options)}, got {value!r}")
    return str(value)


def _get(params: Mapping[str, Any], key: str) -> Any:
    if key not in params:
        raise ConfigError(f"{key}: missing")
    return params[key]

"""Planner settings (planning.* of config/mirrax.yaml, a scenario's `planner:` mapping), validated;
the values and their meaning are in config/mirrax.yaml."""
from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mirrax_control import config as cfg

# Others measured (README Planner): KPIECE needs a projection; BIT*, informed RRT* and AORRTC with
# OMPL's path-length objective need its direct informed sampler, which takes RealVector, SE2 or
# SE3 but not SE2 x R^2; with a travel-time objective in Python they run, no better in the budget.
ALGORITHMS = ("rrtconnect", "rrt", "prm")


@dataclass(frozen=True)
class PlanningSettings:
    clearance: float        # m added to every robot circle against the obstacles
    port_clearance: float   # m instead, where the robot comes within `clearance` of a port's tube
    balance_margin: float   # m: a planned state has h_b <= -balance_margin
    margin_ramp: float      # m of robot motion over which both margins grow from 0 at start and goal
    resolution: float       # m: largest motion of any robot point between two checked states
    leg_weight: float       # weight of the leg subspace R^2 against SE2 in the distance
    algorithm: str          # one of ALGORITHMS
    time_limit: float       # s of planning before no_plan
    simplify_time: float    # s of path simplification (each path), then as long for the shortcuts
    improve_time: float     # s after the first path: more searches, the fastest path kept
    checks_per_second: float  # 0: the limits above are wall time; > 0: validity checks / this
    shortcuts: int          # tries to shorten the path's travel time by a straight motion
    bounds_margin: float    # m: the x-y box is start and goal widened by this
    waypoint_spacing: float  # m: longest robot-point motion between two waypoints
    handover_xy: float      # m: a waypoint hands over within this (the paper's q_I: 0.1 m)
    handover_angle: float   # rad: ... and within this in yaw and each leg
    port_handover: float    # m and rad: the same for the waypoints of a port passage
    stall_time: float       # s without progress towards a waypoint: replan
    max_replans: int        # then the direct set-point
    seed: int               # OMPL's RNG, set once per process

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], where: str = "planning") -> PlanningSettings:
        """From {name: value} (names without the prefix); ConfigError names the bad key."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(map(str, values)) - names)
        if unknown:
            raise cfg.ConfigError(f"{where}: unknown key {', '.join(unknown)} "
                                  f"(expected {', '.join(sorted(names))})")
        flat = {f"{where}.{k}": v for k, v in values.items()}
        out: dict[str, Any] = {}
        for field in dataclasses.fields(cls):
            key = f"{where}.{field.name}"
            if key not in flat:
                raise cfg.ConfigError(f"{key}: missing")
            if field.name == "algorithm":
                out["algorithm"] = cfg.choice(flat, key, ALGORITHMS)
            elif field.name in ("max_replans", "seed", "shortcuts"):
                value = flat[key]  # ROS declares numbers as doubles: 3.0 is 3
                if (isinstance(value, bool) or not isinstance(value, (int, float))
                        or value != int(value) or value < 0):
                    raise cfg.ConfigError(f"{key}: expected an integer >= 0, got {value!r}")
                out[field.name] = int(value)
            else:
                positive = field.name not in ("clearance", "balance_margin", "margin_ramp", "improve_time",
                                                  "checks_per_second")
                out[field.name] = cfg.number(flat, key, low=0.0, low_open=positive)
        return cls(**out)

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> PlanningSettings:
        """From flattened parameters (keys 'planning.*')."""
        return cls.from_mapping(cfg.section(params, "planning"))

    def replace(self, **changes: Any) -> PlanningSettings:
        """A validated copy with some values changed."""
        return PlanningSettings.from_mapping({**dataclasses.asdict(self), **changes})


def load_settings(path: str | Path | None = None) -> PlanningSettings:
    """planning.* of a parameter file (default: the packaged config/mirrax.yaml)."""
    return PlanningSettings.from_params(cfg.read_parameters(path))

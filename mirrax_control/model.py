"""The robot description: geometry, masses, collision circles and joint limits.

Every number comes from config (robot.* of config/mirrax.yaml); nothing robot-specific is
hard-coded in the kinematics or the constraints.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from mirrax_control import config as cfg


@dataclass(frozen=True)
class RobotModel:
    """A two-leg reconfigurable Mecanum robot. Arrays are indexed by wheel (4) or leg (2)."""

    joint_x: np.ndarray            # (2,) leg joint positions on x_b (m)
    wheel_leg: np.ndarray          # (4,) leg index 0 or 1 of each wheel
    wheel_distance: np.ndarray     # (4,) wheel centre distance from its leg joint (m)
    wheel_radius: float            # r (m)
    roller_angle: np.ndarray       # (4,) gamma_i (rad)
    base_mass: float
    leg_mass: float
    leg_com_distance: float
    wheel_mass: float
    circle_leg: np.ndarray         # (n_c,) -1 for a base circle, else the leg index 0 or 1
    circle_offset: np.ndarray      # (n_c,) x_b of a base circle, or distance along the leg
    circle_radius: np.ndarray      # (n_c,)
    joint_lower: np.ndarray        # (2,) phi lower limits (rad)
    joint_upper: np.ndarray        # (2,) phi upper limits (rad)
    gear_ratio: np.ndarray         # (6,) motor turns per output turn, u order
    # what other modules derive once per model (geometry.kinematic_map); a model made by
    # dataclasses.replace starts empty, so a changed description never keeps an old one
    derived: dict[str, Any] = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def total_mass(self) -> float:
        return self.base_mass + 2 * self.leg_mass + len(self.wheel_leg) * self.wheel_mass

    @cached_property
    def tan_roller(self) -> np.ndarray:
        return np.tan(self.roller_angle)

    @cached_property
    def wheel_joint(self) -> np.ndarray:
        """(4, 2) the base-frame position of each wheel's leg joint."""
        return np.stack([self.joint_x[self.wheel_leg], np.zeros(len(self.wheel_leg))], axis=-1)

    @cached_property
    def circle_anchor(self) -> np.ndarray:
        """(n_c, 2) base-frame centre of a base circle, or the joint of a leg circle."""
        on_leg = self.circle_leg >= 0
        x = np.where(on_leg, self.joint_x[np.maximum(self.circle_leg, 0)], self.circle_offset)
        return np.stack([x, np.zeros(len(x))], axis=-1)

    @cached_property
    def circle_leg_index(self) -> np.ndarray:
        """(n_c,) the leg of a leg circle, 0 for a base circle (whose reach is 0)."""
        return np.maximum(self.circle_leg, 0)

    @cached_property
    def leg_moment(self) -> np.ndarray:
        """(2,) per leg, the first mass moment of its link and wheels along the leg (kg m)."""
        wheels = np.bincount(self.wheel_leg, self.wheel_distance, minlength=2)
        return self.leg_mass * self.leg_com_distance + self.wheel_mass * wheels

    @cached_property
    def joint_moment_x(self) -> float:
        """x_b of the CoM part that does not move with the legs (links and wheels at their joints)."""
        moment = self.leg_mass * self.joint_x.sum() + self.wheel_mass * self.wheel_joint[:, 0].sum()
        return float(moment / self.total_mass)

    @cached_property
    def actuation_template(self) -> np.ndarray:
        """A(q) without its base columns: the leg columns -L_i / r and the identity rows."""
        a = np.zeros((6, 5))
        a[np.arange(4), 3 + self.wheel_leg] = -self.wheel_distance / self.wheel_radius
        a[4, 3] = a[5, 4] = 1.0
        return a

    @cached_property
    def circle_reach(self) -> np.ndarray:
        """(n_c,) distance along the leg of a leg circle, 0 for a base circle."""
        return np.where(self.circle_leg >= 0, self.circle_offset, 0.0)

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> RobotModel:
        """Build from flattened parameters (keys 'robot.*'); raises ConfigError naming the key."""
        def arr(key: str, length: int | None = None, **kw: Any) -> np.ndarray:
            return cfg.array(params, "robot." + key, length, **kw)

        def num(key: str, **kw: Any) -> float:
            return cfg.number(params, "robot." + key, **kw)

        wheel_leg = arr("wheel_leg", 4)
        if not set(wheel_leg.tolist()) <= {1.0, 2.0}:
            raise cfg.ConfigError(f"robot.wheel_leg: each entry must be 1 or 2, got {wheel_leg.tolist()}")
        base_x = arr("base_circle_x")
        base_r = arr("base_circle_radius", len(base_x), low=0.0, low_open=True)
        leg_d = arr("leg_circle_distance", low=0.0)
        leg_r = arr("leg_circle_radius", len(leg_d), low=0.0, low_open=True)
        lower, upper = arr("joint_lower", 2), arr("joint_upper", 2)
        if np.any(lower >= upper):
            raise cfg.ConfigError(
                f"robot.joint_lower/joint_upper: lower must be below upper, got {lower.tolist()} "
                f"and {upper.tolist()}")
        return cls(
            joint_x=arr("joint_x", 2),
            wheel_leg=wheel_leg.astype(int) - 1,
            wheel_distance=arr("wheel_distance", 4, low=0.0, low_open=True),
            wheel_radius=num("wheel_radius", low=0.0, low_open=True),
            roller_angle=_roller_angles(arr("roller_angle", 4)),
            base_mass=num("base_mass", low=0.0),
            leg_mass=num("leg_mass", low=0.0),
            leg_com_distance=num("leg_com_distance", low=0.0),
            wheel_mass=num("wheel_mass", low=0.0, low_open=True),
            circle_leg=np.concatenate([np.full(len(base_x), -1), np.repeat([0, 1], len(leg_d))]),
            circle_offset=np.concatenate([base_x, leg_d, leg_d]),
            circle_radius=np.concatenate([base_r, leg_r, leg_r]),
            joint_lower=lower,
            joint_upper=upper,
            gear_ratio=arr("gear_ratio", 6, low=0.0, low_open=True),
        )


def _roller_angles(gamma: np.ndarray) -> np.ndarray:
    if np.any(np.abs(gamma) >= np.pi / 2 - 1e-3):
        raise cfg.ConfigError(f"robot.roller_angle: each |gamma| must be below pi/2, got {gamma.tolist()}")
    return gamma


def load_model(path: str | Path | None = None) -> RobotModel:
    """The robot model of a parameter file (default: the packaged config/mirrax.yaml)."""
    return RobotModel.from_params(cfg.read_parameters(path))

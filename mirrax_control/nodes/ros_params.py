"""Flat config keys as ROS 2 parameters: descriptors (description, range, read-only), declaration
with the packaged config's values as defaults, and reading back to the flat dict of the core.

Ranges are the descriptor's coarse bounds (what rqt_reconfigure shows); the core's validation
(RobotModel.from_params, ControllerParams.from_params) stays the authority. robot.* is read-only:
the robot does not change while a node runs.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, ParameterException
from rclpy.node import Node

from mirrax_control import config as cfg
from mirrax_control.config import ConfigError


@dataclass(frozen=True)
class Spec:
    description: str
    low: float | None = None     # range of a number (both or neither)
    high: float | None = None
    read_only: bool = False
    constraints: str = ""        # additional_constraints: what the range cannot say
    integer: bool = False        # an integer (array); other numbers are declared as doubles


def _robot(description: str, constraints: str = "", **kw: Any) -> Spec:
    return Spec(description, read_only=True, constraints=constraints, **kw)


ROBOT_SPECS: dict[str, Spec] = {
    "robot.joint_x": _robot("leg joints 1 and 2 on x_b (m)", "2 values"),
    "robot.wheel_leg": _robot("leg (1 or 2) of wheel1..wheel4", "4 values, each 1 or 2", integer=True),
    "robot.wheel_distance": _robot("wheel centre distance from its leg joint (m)", "4 values > 0"),
    "robot.wheel_radius": _robot("wheel radius (m)", low=0.001, high=1.0),
    "robot.roller_angle": _robot("Mecanum roller angle gamma of wheel1..wheel4 (rad)",
                                 "4 values, |gamma| < pi/2"),
    "robot.base_mass": _robot("base link mass (kg), at the base centre", low=0.0, high=1000.0),
    "robot.leg_mass": _robot("mass of each leg link (kg)", low=0.0, high=1000.0),
    "robot.leg_com_distance": _robot("leg link CoM distance along the leg (m)", low=0.0, high=10.0),
    "robot.wheel_mass": _robot("mass of each wheel assembly (kg)", low=0.0, high=1000.0),
    "robot.base_circle_x": _robot("collision circles on the base link: x_b (m)"),
    "robot.base_circle_radius": _robot("radii of the base circles (m)", "one per base_circle_x, > 0"),
    "robot.leg_circle_distance": _robot("collision circles on each leg: distance from the joint (m)"),
    "robot.leg_circle_radius": _robot("radii of the leg circles (m)", "one per leg_circle_distance, > 0"),
    "robot.joint_lower": _robot("lower limits of phi1, phi2 (rad)", "2 values, below joint_upper"),
    "robot.joint_upper": _robot("upper limits of phi1, phi2 (rad)", "2 values"),
    "robot.gear_ratio": _robot("motor turns per output turn: wheel1..wheel4, phi1, phi2", "6 values > 0"),
}

CONTROLLER_SPECS: dict[str, Spec] = {
    "controller.dt": Spec("control period (s); must equal 1 / rate_hz", 0.001, 1.0, read_only=True),
    "controller.eta": Spec("error gain eta of Eq. (3)", 0.0, 100.0),
    "controller.damping": Spec("damping lambda of Eq. (4)", 0.0, 100.0),
    "controller.u_lim": Spec("rate limits u_lim of Eq. (9): wheel1..wheel4 (rad/s at the wheel), "
                             "phi1, phi2 (rad/s)", constraints="6 values in (0, u_lim_max]"),
    "controller.eta_joint": Spec("joint limit gain eta_phi of Eq. (13)", 0.0, 100.0),
    "controller.eta_collision": Spec("collision gain eta_o of Eq. (17)", 0.0, 100.0),
    "controller.collision_margin": Spec("added to r_robot + r_obstacle in Eq. (14) (m)", 0.0, 1.0),
    "controller.eta_balance": Spec("balance gain eta_b of Eq. (20)", 0.0, 100.0),
    "controller.balance_margin": Spec("balance margin d_b of Eq. (19) (m)", 0.0, 0.5),
    "controller.balance_model": Spec("balance model", constraints="support_line | support_polygon"),
    "controller.enable_rate_limits": Spec("rate limit rows (off is unsafe)", read_only=True),
    "controller.enable_joint_limits": Spec("joint limit rows (off is unsafe)", read_only=True),
    "controller.enable_collision": Spec("collision rows"),
    "controller.enable_balance": Spec("balance rows"),
    "controller.cull_obstacles": Spec("drop obstacle rows that provably cannot bind"),
    "controller.backend": Spec("QP solver", read_only=True, constraints="osqp | daqp"),
    "controller.enable_port_support": Spec("relax balance where a port's tube holds the robot"),
    "controller.port_relaxation": Spec("balance relaxation R_max when a port holds the robot (m)",
                                       0.0, 1.0),
    "controller.port_support_depth": Spec("wheel depth in a port where its hold starts (m)", 0.0, 1.0),
    "controller.port_support_ramp": Spec("further depth to a full hold (m)", 0.001, 1.0),
}


def _planning(description: str, low: float | None = None, high: float | None = None,
              **kw: Any) -> Spec:
    return Spec(description, low, high, read_only=True, **kw)  # read at start (the worker's copy)


PLANNING_SPECS: dict[str, Spec] = {
    "planning.clearance": _planning("planner: margin added to every robot circle (m)", 0.0, 1.0),
    "planning.port_clearance": _planning("planner: the margin instead where the robot comes within "
                                         "clearance of a port's tube (m)", 0.0001, 0.1),
    "planning.balance_margin": _planning("planner: planned states have h_b <= -this (m)", 0.0, 0.5),
    "planning.margin_ramp": _planning("planner: robot motion over which the margins grow near a "
                                      "tight start or goal (m)", 0.0, 10.0),
    "planning.resolution": _planning("planner: largest robot-point motion between checked states (m)",
                                     0.001, 1.0),
    "planning.leg_weight": _planning("planner: weight of the legs against SE2 in OMPL's distance",
                                     0.001, 100.0),
    "planning.algorithm": _planning("planner: OMPL planner", constraints="rrtconnect | rrt | prm"),
    "planning.time_limit": _planning("planner: search time before no_plan (s)", 0.01, 600.0),
    "planning.simplify_time": _planning("planner: path simplification time, then as long for the shortcuts (s)", 0.001, 60.0),
    "planning.improve_time": _planning("planner: after the first path, more searches for this long; "
                                       "the fastest path is kept (s)", 0.0, 600.0),
    "planning.checks_per_second": _planning("planner: 0: the limits are wall time; > 0: validity "
                                            "checks / this (load-independent, the benches)", 0.0, 1e9),
    "planning.shortcuts": _planning("planner: tries to make the path faster to drive with a "
                                    "straight motion", 0, 100000, integer=True),
    "planning.bounds_margin": _planning("planner: the x-y search box is start and goal widened by "
                                        "this (m)", 0.01, 100.0),
    "planning.waypoint_spacing": _planning("planner: longest robot-point motion between waypoints (m)",
                                           0.001, 10.0),
    "planning.handover_xy": _planning("planner: a waypoint hands over within this (m)", 0.001, 10.0),
    "planning.handover_angle": _planning("planner: ... and within this in yaw and each leg (rad)",
                                         0.001, 3.2),
    "planning.port_handover": _planning("planner: the same for a port passage's waypoints (m, rad)",
                                        0.001, 1.0),
    "planning.stall_time": _planning("planner: no progress to a waypoint for this long: replan (s)",
                                     0.1, 3600.0),
    "planning.max_replans": _planning("planner: replans of a goal before the direct set-point", 0, 1000,
                                      integer=True),
    "planning.seed": _planning("planner: OMPL's random seed (once per process)", 0, 2**31 - 1,
                               integer=True),
}


UNCERTAINTY_SPECS: dict[str, Spec] = {
    "uncertainty.enable": Spec("margins from the pose's and legs' uncertainty and the input age "
                               "(README, Margins from uncertainty)", read_only=True),
    "uncertainty.confidence": Spec("k: sigmas of the estimate's error the margins cover", 0.0, 10.0, read_only=True),
    "uncertainty.sigma_xy": Spec("std of x and y (m) when the pose has no covariance", 0.0, 10.0, read_only=True),
    "uncertainty.sigma_theta": Spec("std of yaw (rad) when the pose has no covariance", 0.0, math.pi, read_only=True),
    "uncertainty.sigma_legs": Spec("std of the measured leg angles (rad)", 0.0, 1.0, read_only=True),
    "uncertainty.correlation_time": Spec("correlation time of the pose error (s): 0 white, large "
                                         "a bias", 0.0, 1e6, read_only=True),
    "uncertainty.slip": Spec("fraction of the wheel rates lost to slip: the margin w / ((1 - s) "
                             "eta_o) for the motion it takes away", 0.0, 0.99, read_only=True),
}


def core_spec(name: str) -> Spec:
    """The spec of a robot.*, controller.*, planning.* or uncertainty.* key; a key new to the
    config gets a generic one."""
    known = (ROBOT_SPECS.get(name) or CONTROLLER_SPECS.get(name) or PLANNING_SPECS.get(name)
             or UNCERTAINTY_SPECS.get(name))
    return known or Spec("see config/mirrax.yaml", read_only=name.startswith(("robot.", "planning.")))


def core_defaults(*sections: str) -> dict[str, Any]:
    """The packaged config's values of the given sections ('robot', 'controller', 'uncertainty')."""
    return {k: v for k, v in cfg.read_parameters().items() if k.split(".", 1)[0] in sections}


def descriptor(spec: Spec) -> ParameterDescriptor:
    desc = ParameterDescriptor(description=spec.description, read_only=spec.read_only,
                               additional_constraints=spec.constraints)
    if spec.low is not None and spec.high is not None:
        if spec.integer:
            desc.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high), step=1)]
        else:
            desc.floating_point_range = [FloatingPointRange(from_value=float(spec.low),
                                                            to_value=float(spec.high), step=0.0)]
    return desc


def typed_default(spec: Spec, value: Any) -> Any:
    """Numbers as doubles (lists too) unless the spec says integer, so that a file value 1 and
    1.0 declare the same type."""
    if spec.integer or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (list, tuple)):
        return [float(v) if isinstance(v, int) and not isinstance(v, bool) else v for v in value]
    return float(value) if isinstance(value, int) else value


def declare(node: Node, defaults: Mapping[str, Any],
            specs: Mapping[str, Spec] | None = None) -> dict[str, Any]:
    """Declare every key of `defaults` (overrides from --ros-args apply) with its spec (else the
    core's) and return the values; ConfigError naming the parameter when an override has the
    wrong type or is out of range."""
    values = {}
    for name, default in defaults.items():
        spec = (specs or {}).get(name) or core_spec(name)
        value = typed_default(spec, default)
        try:
            param = node.declare_parameter(name, value, descriptor(spec))
        except InvalidParameterTypeException as exc:
            kind = "integer" if spec.integer else type(value).__name__
            raise ConfigError(f"{name}: wrong type, expected {kind} like {value!r} "
                              f"(write 1.0, not 1, for a double) ({exc})") from exc
        except ParameterException as exc:
            raise ConfigError(f"{name}: {exc}") from exc
        values[name] = plain(param.value)
    return values


def plain(value: Any) -> Any:
    """A parameter value as the core expects it (arrays as lists)."""
    return value if isinstance(value, (bool, int, float, str)) else list(value)

"""setpoint_node's own ROS parameters (beside the core's robot.* and controller.*) and the check
of the whole set at start; ConfigError names the key and the value."""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from mirrax_control import config as cfg
from mirrax_control.config import ConfigError
from mirrax_control.model import RobotModel
from mirrax_control.nodes.ros_params import Spec
from mirrax_control.params import ControllerParams
from mirrax_control.planning.settings import PlanningSettings
from mirrax_control.world.circles import load_world_file
from mirrax_control.world.ports import N_PORT, load_ports_file, port_walls

POSE_SOURCES = ("odom", "pose", "pose_cov")
TRIGGERS = ("input", "timer")
PLANNERS = ("none", "ompl")

# name: (default, spec); config/mirrax.yaml's `/**` block repeats these defaults.
NODE_PARAMETERS: dict[str, tuple[Any, Spec]] = {
    "rate_hz": (20.0, Spec("control rate (Hz); controller.dt must equal 1 / rate_hz", 1.0, 200.0,
                           read_only=True)),
    "trigger": ("input", Spec("what runs the control cycle", read_only=True,
                              constraints="input (a pose, at most at rate_hz; the rate_hz timer as "
                                          "a watchdog) | timer (the rate_hz timer)")),
    "input_timeout": (0.25, Spec("pose or joint_states older than this (s): safe command",
                                 0.01, 10.0)),
    "latency_compensation": (True, Spec("solve at q predicted to the cycle's time: the measurement "
                                        "moved on by the commands sent since its stamp "
                                        "(nodes/compensation.py); false: at the measured q")),
    "hold_safe": (True, Spec("the collision, wall and balance rows also for the command held "
                             "past its period (the next one late: legs stopped at their targets, "
                             "wheels on; constraints/held.py); false: the paper's QP",
                             read_only=True)),
    "command_timeout": (0.2, Spec("the robot's command timeout (s; driver_node's, "
                                  "mock_driver_node's): the prediction stops the wheels of an older "
                                  "command and holds the legs", 0.01, 10.0)),
    "pose_source": ("odom", Spec("where the base pose comes from (also the topic name)", read_only=True,
                                 constraints="odom (nav_msgs/Odometry) | pose (PoseStamped) | "
                                             "pose_cov (PoseWithCovarianceStamped, e.g. amcl_pose)")),
    "joint_names": (["phi1", "phi2"], Spec("joint_states names of leg joints 1 and 2",
                                           read_only=True, constraints="2 distinct names")),
    "world_frame": ("odom", Spec("frame of the pose, goals and obstacles", read_only=True)),
    "obstacles_file": ("", Spec("scenario YAML whose `obstacles: [{x, y, r}]`, `walls: [{x1, y1, "
                                "x2, y2, thickness?}]` and `ports: [{x, y, yaw, width?, depth?, "
                                "wall_half_length?}]` (with their walls) are static ('' = none)",
                                read_only=True)),
    "initial_goal_legs": ([0.0, 0.0], Spec("leg set-point [phi1, phi2] (rad) until goal_legs",
                                           read_only=True, constraints="within the joint limits")),
    "goal_tolerance_xy": (0.05, Spec("reached: position error (m) at most", 0.001, 1.0)),
    "goal_tolerance_theta": (0.05, Spec("reached: |yaw error| (rad) at most", 0.001, math.pi)),
    "goal_tolerance_legs": (0.05, Spec("reached: each |leg error| (rad) at most", 0.001, 1.0)),
    "stall_time": (10.0, Spec("stalled: no progress to the goal for this long (s)", 0.1, 3600.0)),
    "still_speed": (0.005, Spec("balance_limited: every |q_dot| below this (m/s, rad/s)", 0.0, 1.0)),
    "u_lim_max": ([1.6] * 6, Spec("hardware rate limits (rad/s): wheel1..wheel4, phi1, phi2; "
                                  "controller.u_lim may not exceed them", read_only=True,
                                  constraints="6 values > 0")),
    "diagnostics_period": (0.5, Spec("s between /diagnostics (0: every cycle); a mode change "
                                     "publishes at once", 0.0, 60.0)),
    "markers_period": (0.2, Spec("s between ~/markers (0: every cycle)", 0.0, 60.0)),
    "planner": ("none", Spec("how a goal is reached", read_only=True,
                             constraints="none (the set-point directly) | ompl (through an OMPL plan "
                                         "with the planning.* settings, nodes/planning_adapter.py)")),
    "stats_window": (200, Spec("cycles of the latency and lateness percentiles on /diagnostics",
                               10, 1_000_000, read_only=True, integer=True)),
    "map_occupied_threshold": (65, Spec("map cells at or above this value are obstacles", 0, 100,
                                        integer=True)),
    "scan_enabled": (True, Spec("take obstacles from the scan topic", read_only=True)),
    "scan_point_radius": (0.02, Spec("radius of each scan point obstacle (m)", 0.0, 1.0)),
    "scan_voxel": (0.05, Spec("scan points decimated to one per square of this side (m); 0: all",
                              0.0, 1.0)),
    "scan_offset": ([0.0, 0.0, 0.0], Spec("lidar mount [x, y, yaw] in base_link (m, rad); no TF",
                                          constraints="3 values")),
    "scan_join": (0.1, Spec("scan points at most this apart (in beam order) are chained into walls "
                            "(m); 0: none. Below the robot's smallest circle diameter", 0.0, 1.0)),
    "scan_tolerance": (0.01, Spec("the chains' polylines are within this of every point (m); "
                                  "their walls are this much thicker", 0.0, 0.2)),
    "scan_timeout": (0.5, Spec("scan points vanish this long after their scan arrived (s)",
                               0.01, 10.0)),
}


def validate(values: dict[str, Any]) -> tuple[RobotModel, ControllerParams,
                                              tuple[np.ndarray, np.ndarray], np.ndarray]:
    """The model, the controller parameters, the static circles and walls (the ports' walls
    included) and the ports of obstacles_file; ConfigError names the key."""
    model = RobotModel.from_params(values)
    params = ControllerParams.from_params(values)
    if abs(params.dt * cfg.number(values, "rate_hz", low=0.0, low_open=True) - 1.0) > 1e-6:
        raise ConfigError(f"controller.dt: must equal 1 / rate_hz = {1.0 / values['rate_hz']:.6g} s, "
                          f"got {params.dt}")
    check_u_lim(params, values)
    cfg.choice(values, "pose_source", POSE_SOURCES)
    cfg.choice(values, "trigger", TRIGGERS)
    if cfg.choice(values, "planner", PLANNERS) == "ompl":
        PlanningSettings.from_params(values)
    names = values["joint_names"]
    if len(names) != 2 or len(set(names)) != 2 or not all(names):
        raise ConfigError(f"joint_names: expected 2 distinct names, got {names!r}")
    if not values["world_frame"]:
        raise ConfigError("world_frame: must not be empty")
    legs = cfg.array(values, "initial_goal_legs", 2)
    if np.any(legs < model.joint_lower) or np.any(legs > model.joint_upper):
        raise ConfigError(f"initial_goal_legs: {legs.tolist()} is outside the joint limits "
                          f"{model.joint_lower.tolist()}..{model.joint_upper.tolist()}")
    cfg.array(values, "scan_offset", 3)
    path = values["obstacles_file"]
    if not path:
        return model, params, (np.zeros((0, 3)), np.zeros((0, 5))), np.zeros((0, N_PORT))
    (circles, walls), ports = load_world_file(path), load_ports_file(path)
    return model, params, (circles, np.vstack([walls, port_walls(ports)])), ports


def check_u_lim(params: ControllerParams, values: dict[str, Any]) -> None:
    limit = cfg.array(values, "u_lim_max", 6, low=0.0, low_open=True)
    if np.any(params.u_lim > limit):
        raise ConfigError(f"controller.u_lim: {params.u_lim.tolist()} exceeds the hardware limits "
                          f"u_lim_max {limit.tolist()}")

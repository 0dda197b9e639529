"""q at a later time: the measured q moved forward by the commands in effect since its stamps.

The robot model is the actuators': wheel rates are velocity commands, held until the next command
or until the robot's command timeout stops them; leg commands are position targets, which a leg
approaches at the command's rate |u_phi| and holds once there (phi_cmd = phi + dt u_phi: the
target is one period of motion away). The base moves at the rate that best fits the wheels given
the legs' rates (kinematics.actuated_rate, Eq. 1), integrated by the midpoint rule in steps of at
most MAX_STEP. The pose and the legs may be stamped at different times: each moves only after
its own stamp (the legs' rates still enter the base's fit before theirs).
"""
from __future__ import annotations

import itertools
import math

import numpy as np

from mirrax_control.controller import wrap_angle
from mirrax_control.kinematics import actuated_rate
from mirrax_control.latency.commands import Command, CommandLog
from mirrax_control.model import RobotModel

MAX_STEP = 0.05  # s: a control period (the midpoint rule errs by ~v omega^2 h^2 t / 12 < 1 um)


def leg_rates(command: Command | None, phi: np.ndarray, h: float, fresh: bool) -> np.ndarray:
    """The legs' rates over a step of h s: towards the target at the command's rate, without
    passing it; zero without a fresh leg command (the robot holds its legs)."""
    if command is None or command.leg_target is None or not fresh:
        return np.zeros(2)
    error = command.leg_target - phi
    return np.sign(error) * np.minimum(command.leg_rate, np.abs(error) / h)


def predict(model: RobotModel, log: CommandLog, pose: np.ndarray, pose_time: float,
            legs: np.ndarray, legs_time: float, until: float, timeout: float) -> np.ndarray:
    """q = [x, y, theta, phi1, phi2] at `until` from the pose measured at `pose_time` and the legs
    at `legs_time` under the commands of `log`; commands older than `timeout` s (the robot's
    command timeout) stop the wheels and hold the legs."""
    q = np.concatenate([pose, legs]).astype(float)
    start = min(pose_time, legs_time)
    if not until > start:
        return q
    commands = log.since(start)
    edges = {start, until, pose_time, legs_time}
    edges.update(t for c in commands for t in (c.time, c.time + timeout))
    edges = sorted(t for t in edges if start <= t <= until)
    k = 0
    for a, b in itertools.pairwise(edges):
        while k + 1 < len(commands) and commands[k + 1].time <= a:
            k += 1
        command = commands[k] if commands and commands[k].time <= a else None
        fresh = command is not None and a - command.time < timeout
        wheels = command.wheels if fresh else np.zeros(4)
        base_moves, legs_move = float(a >= pose_time), float(a >= legs_time)
        n = max(1, math.ceil((b - a) / MAX_STEP - 1e-9))
        h = (b - a) / n
        for _ in range(n):
            rates = leg_rates(command, q[3:5], h, fresh)
            mid = q.copy()
            mid[:3] += 0.5 * h * base_moves * actuated_rate(model, q, wheels, rates)[:3]
            mid[3:5] += 0.5 * h * legs_move * rates
            q[:3] += h * base_moves * actuated_rate(model, mid, wheels, rates)[:3]
            q[3:5] += h * legs_move * rates
    q[2] = wrap_angle(q[2])
    return q

"""setpoint_node's latency compensation (mirrax_control/latency/): the commands it publishes,
logged with the node's clock, and the controller's q predicted from the latest inputs to the
cycle's time. Off (`latency_compensation: false`) q is the measurement, as in the paper."""
from __future__ import annotations

from typing import Any

import numpy as np

from mirrax_control.latency.commands import CommandLog
from mirrax_control.latency.predict import predict
from mirrax_control.model import RobotModel
from mirrax_control.nodes.inputs import Inputs

KEEP = 20.0  # s of commands kept: more than input_timeout's range (at most 10 s)


def hold_time(values: dict[str, Any], dt: float) -> float:
    """How long past its period dt a command may be held (the Controller's `hold`): until the
    robot's command_timeout stops the wheels; 0 with hold_safe off (the paper's QP)."""
    return max(values["command_timeout"] - dt, 0.0) if values["hold_safe"] else 0.0


class Compensation:
    def __init__(self, model: RobotModel, inputs: Inputs, values: dict[str, Any]) -> None:
        """`values`: the node's parameters (latency_compensation, command_timeout, input_timeout),
        read at every use, so that a change at run time applies."""
        self.model, self.inputs, self._values = model, inputs, values
        self.log = CommandLog(keep=KEEP)
        self.shift = np.zeros(5)  # the last prediction minus its measurement

    @property
    def enable(self) -> bool:
        return bool(self._values["latency_compensation"])

    def q(self, now: float) -> np.ndarray:
        """q at `now` (both inputs present): the measurement moved forward by the commands since
        its stamps, at most input_timeout past the older stamp; the measurement itself when off
        or when the prediction is not finite."""
        inputs, measured = self.inputs, self.inputs.q()
        if not self.enable:
            return measured
        until = min(now, min(inputs.pose_time, inputs.legs_time) + self._values["input_timeout"])
        q = predict(self.model, self.log, inputs.pose, inputs.pose_time, inputs.legs,
                    inputs.legs_time, until, self._values["command_timeout"])
        if not np.all(np.isfinite(q)):
            return measured
        self.shift = q - measured
        return q

    def command(self, now: float, q: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        """The leg command phi + dt u[4:] from the q the step was solved at; u is logged as sent
        at `now`."""
        legs = q[3:5] + dt * u[4:]
        self.log.add(now, u[:4], legs, u[4:])
        return legs

    def hold(self, now: float) -> np.ndarray | None:
        """The safe command's legs, where they are at `now` (None before any joint_states), logged
        with the wheels zero."""
        legs = self.inputs.legs
        if legs is not None and self.inputs.pose is not None and self.enable:
            legs = self.q(now)[3:5]
        self.log.add(now, np.zeros(4), legs)
        return legs

    def values(self) -> dict[str, Any]:
        """For /diagnostics."""
        return {"latency_compensation": self.enable,
                "prediction_shift_xy_m": float(np.hypot(*self.shift[:2])),
                "prediction_shift_legs_rad": float(np.max(np.abs(self.shift[3:5])))}

"""Held rows: the safety rows (collision, walls, balance) also for the command held past its period.

Over ROS the legs are position-commanded one period ahead (phi_cmd = phi + dt u_phi) and the
wheels velocity-commanded until the next command. When the next command is late (a busy
machine) the legs stop at their targets after dt while the wheels turn on at the rates that
were to carry the legs' motion too, and the base moves at the least-squares rate of the wheels
with the legs still (kinematics.actuated_rate): with A_b the base columns of the wheel rows A_w
of Eq. (1),

    q_dot_held = M v,   M = [A_b^+ A_w; 0],   i.e. base  v_b + A_b^+ A_phi v_phi,  legs 0.

Held for T >= dt the robot moves dt v + (T - dt) M v, linear in T; the robot's command timeout
ends it (the wheels stop) at T = dt + hold at the latest. Each safety row lower <= G v <= upper
(Eq. 6: dh/dq v <= -eta h, the rate over the first period) is repeated for the average rate over
the longest hold, w = (dt v + hold M v) / (dt + hold): both ends of the hold are then safe, and
so, to first order, is every hold in between. (Requiring M v itself to be safe deadlocks a leg
motion against a wall, as in a port's tube.) A leg-only row (balance: h_b depends on phi alone)
gives G M = 0; on x = (v, t) the t columns are scaled as the legs' (hold_average).
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mirrax_control.constraints import ChainedLabels, Rows
from mirrax_control.kinematics import KinematicState

FAMILIES = ("collision", "walls", "balance")  # the rows repeated; joint and rate rows are not


class HeldLabels(Sequence[str]):
    """'held:' + the label of each repeated row, named when asked for."""

    def __init__(self, labels: Sequence[str]) -> None:
        self._labels = labels

    def __len__(self) -> int:
        return len(self._labels)

    def __getitem__(self, k: int) -> str:  # type: ignore[override]  # no slices
        return "held:" + self._labels[k]


def held_rate_map(state: KinematicState) -> np.ndarray:
    """M (5, 5): the rate q_dot_held = M v of the command u = A v once the legs have stopped."""
    wheels = state.a[:4]
    m = np.zeros((5, 5))
    m[:3] = np.linalg.pinv(wheels[:, :3]) @ wheels
    return m


def hold_average(state: KinematicState, dt: float, hold: float, n: int = 5) -> np.ndarray:
    """(dt I + hold M) / (dt + hold) (5, 5): the average rate over a command held `hold` s past
    its period dt; n = 7: on x = (v, t) (balance_period.py), whose t_j >= |phi_j_dot| become
    dt / (dt + hold) t_j >= |average phi_j_dot| (the legs stop after dt)."""
    average = np.eye(n) * (dt / (dt + hold))
    average[:5, :5] += hold * held_rate_map(state) / (dt + hold)
    return average


def held_rows(state: KinematicState, rows: Sequence[Rows], dt: float, hold: float) -> Rows:
    """The rows of `rows` (the safety families') for the average rate over the longest hold, in
    one block."""
    if not rows:
        return Rows.empty()
    g, lower, upper, h, labels = (np.concatenate(part) if k < 4 else part
                                  for k, part in enumerate(zip(*rows)))
    if not len(g):
        return Rows.empty()
    return Rows(g @ hold_average(state, dt, hold, g.shape[1]), lower, upper, h,
                HeldLabels(ChainedLabels(labels)))

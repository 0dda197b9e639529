"""The commands sent to the robot, with their times (the clock of the measurement stamps)."""
from __future__ import annotations

from collections import deque
from typing import NamedTuple

import numpy as np

MAX_COMMANDS = 512  # a bound on the log whatever its time window (20 Hz x 25 s)


class Command(NamedTuple):
    time: float                     # s, when it was sent
    wheels: np.ndarray              # (4,) rad/s, velocity commands: in effect until the next
    leg_target: np.ndarray | None   # (2,) rad, position commands (None: no leg command)
    leg_rate: np.ndarray            # (2,) rad/s >= 0, the rate the legs move at towards the target


class CommandLog:
    """The commands of the last `keep` s, and the one in effect before them."""

    def __init__(self, keep: float) -> None:
        self.keep = keep
        self._items: deque[Command] = deque(maxlen=MAX_COMMANDS)

    def add(self, time: float, wheels: np.ndarray, leg_target: np.ndarray | None,
            leg_rate: np.ndarray | None = None) -> None:
        """A command sent at `time`; an earlier-timed log (a clock stepped back) is dropped."""
        if self._items and time < self._items[-1].time:
            self._items.clear()
        rate = np.zeros(2) if leg_rate is None else np.abs(np.asarray(leg_rate, dtype=float))
        target = None if leg_target is None else np.array(leg_target, dtype=float)
        self._items.append(Command(time, np.array(wheels, dtype=float), target, rate))
        while len(self._items) > 1 and self._items[1].time < time - self.keep:
            self._items.popleft()

    def since(self, start: float) -> list[Command]:
        """The command in effect at `start` (if any) and every later one, in time order."""
        items = list(self._items)
        first = next((k for k in range(len(items) - 1, -1, -1) if items[k].time <= start), 0)
        return items[first:]

    def __len__(self) -> int:
        return len(self._items)

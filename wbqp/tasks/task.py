"""The base of the task objects: a name and a strict priority (lower first)."""

from __future__ import annotations

import math

from wbqp.errors import ArgumentError

MAX_PRIORITY = 1000


class Task:
    """A task of the stack. `priority` is an integer in [0, MAX_PRIORITY): levels are solved
    in increasing order, each in what the levels above leave free (wbqp.solvers.hierarchy.qp_stack).
    Tasks of equal priority share a level. FSEM has no priorities: it meets every task."""

    kind = "task"
    default_priority = 0

    def __init__(self, priority: int | None = None) -> None:
        self.priority = self.default_priority if priority is None else priority

    @property
    def priority(self) -> int:
        return self._priority

    @priority.setter
    def priority(self, value: int) -> None:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ArgumentError(
                f"{self.kind}.priority", repr(value), f"an integer in [0, {MAX_PRIORITY})"
            )
        if not 0 <= value < MAX_PRIORITY:
            raise ArgumentError(f"{self.kind}.priority", str(value), f"[0, {MAX_PRIORITY})")
        self._priority = value


def check_gain(owner: str, gain: float) -> float:
    """A finite gain >= 0 [1/s]."""
    if isinstance(gain, bool) or not isinstance(gain, int | float) or not math.isfinite(gain):
        raise ArgumentError(f"{owner}.gain", repr(gain), "a finite number [1/s]")
    if gain < 0:
        raise ArgumentError(f"{owner}.gain", str(gain), "a gain >= 0 [1/s]")
    return float(gain)

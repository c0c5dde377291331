"""The posture task: the QP's last level, x = gain (q_nominal - q) in what is left free."""

from __future__ import annotations

from wbqp.tasks.task import check_gain


class PostureTask:
    """A weak pull towards the nominal posture [1/s]; always the lowest level (it makes the
    QP's solution unique). FSEM has no posture level: it leaves nothing free."""

    kind = "posture"

    def __init__(self, gain: float = 1.0) -> None:
        self.gain = check_gain(self.kind, gain)

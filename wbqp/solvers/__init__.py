"""Resolutions of a tick's `Command` into joint rates: fsem (the paper), qp, placo (the peer)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

from wbqp.command import Command
from wbqp.kinematics import Kinematics
from wbqp.types import FloatArray


@dataclass
class Solution:
    """Joint rates v (reduced model, pinocchio's convention) and what the solver has to say."""

    v: FloatArray
    ok: bool = True
    message: str = ""
    unmet: dict[str, float] = field(default_factory=dict)  # task name -> residual norm
    active: list[str] = field(default_factory=list)  # joints whose rate sits on a limit
    cascade: bool = False  # the QP cascade ran (the bounds mattered)


class Solver(Protocol):
    name: str

    def solve(self, kin: Kinematics, cmd: Command, dt: float) -> Solution: ...

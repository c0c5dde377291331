"""References over time from a task file's phases (the semantics of docs/task-files.md).

Each motion follows a minimum-jerk (quintic) profile from its value at the phase start to
its target at the phase end, then holds. Values "at the phase start" are those of the
robot as it is when the phase begins. The CoM reference c_d feeds the posture controller;
the ZMP reference is p_d = c_d - c_d'' / w_n^2 (Eq. 26) with w_n = sqrt(g / c_d,z).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from wbqp.kinematics import Kinematics
from wbqp.robot import FEET, HANDS, FloatArray, LimbName, Robot
from wbqp.taskfile import MotionPhase, TaskFile

GRAVITY = 9.81  # [m/s^2]


def min_jerk(tau: float, duration: float) -> tuple[float, float, float]:
    """s, s', s'' of the quintic 10 t^3 - 15 t^4 + 6 t^5 at tau in [0, 1] (time derivatives)."""
    tau = min(max(tau, 0.0), 1.0)
    s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)
    ds = 30.0 * tau**2 * (1.0 - tau) ** 2 / duration
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / duration**2
    return s, ds, dds


@dataclass
class PoseReference:
    placement: pin.SE3
    twist: FloatArray  # [v; w] world frame [m/s, rad/s]


@dataclass
class References:
    """What the task file asks for at one tick."""

    phase: int
    support: tuple[LimbName, ...]
    base_limb: LimbName
    com: FloatArray  # c_d [m]
    com_velocity: FloatArray  # c_d' [m/s]
    com_acceleration: FloatArray  # c_d'' [m/s^2]
    zmp: FloatArray  # p_d (2,) [m], Eq. (26)
    body_rotation: FloatArray  # R_d (3, 3)
    body_angular_velocity: FloatArray  # w_d [rad/s]
    poses: dict[LimbName, PoseReference]  # support feet, targets and held feet
    targeted: tuple[LimbName, ...]  # limbs with a target in this phase
    still: tuple[LimbName, ...]  # hands with no target: joints held
    com_goal: FloatArray = field(default_factory=lambda: np.zeros(3))  # c_d at the phase end
    target_ends: dict[LimbName, pin.SE3] = field(default_factory=dict)  # where the phase puts them


@dataclass
class _PhaseStart:
    com: FloatArray
    com_goal: FloatArray
    body: FloatArray
    body_rotvec: FloatArray
    limbs: dict[LimbName, pin.SE3]


class Scenario:
    """Phase timing on the tick grid, and `References` at each tick."""

    def __init__(self, task: TaskFile, robot: Robot) -> None:
        self.task = task
        self.robot = robot
        self.dt = task.dt
        self.phases: list[MotionPhase] = [p for p in task.phases if isinstance(p, MotionPhase)]
        ticks = [max(1, round(p.duration / self.dt)) for p in self.phases]
        self.phase_ticks = ticks
        self.phase_starts = np.concatenate([[0], np.cumsum(ticks)]).astype(int)
        self.n_ticks = int(self.phase_starts[-1])
        self._start: _PhaseStart | None = None
        self._start_phase = -1
        self._support_since: dict[LimbName, pin.SE3] = {}

    def phase_at(self, tick: int) -> int:
        """Index of the phase running at `tick` (the last phase holds at the final tick)."""
        index = int(np.searchsorted(self.phase_starts, tick, side="right")) - 1
        return min(index, len(self.phases) - 1)

    def _begin(self, index: int, kin: Kinematics) -> _PhaseStart:
        phase = self.phases[index]
        limbs = {name: pin.SE3(kin.placement(name)) for name in kin.limbs}
        com = kin.c.copy()
        goal = com.copy()
        if phase.com is not None:
            if phase.com.offset is not None:
                goal += np.asarray(phase.com.offset)
            else:
                assert phase.com.over is not None
                goal[:2] = limbs[phase.com.over].translation[:2]
        rotvec = np.asarray(phase.body.rotation if phase.body else (0.0, 0.0, 0.0), dtype=float)
        supports = phase.support_feet()
        self._support_since = {
            foot: self._support_since.get(foot, limbs[foot]) for foot in supports
        }
        return _PhaseStart(com, goal, kin.R_o.copy(), rotvec, limbs)

    def at(self, tick: int, kin: Kinematics) -> References:
        index = self.phase_at(tick)
        if index != self._start_phase:
            self._start = self._begin(index, kin)
            self._start_phase = index
        start = self._start
        assert start is not None
        phase = self.phases[index]
        duration = self.phase_ticks[index] * self.dt
        s, ds, dds = min_jerk((tick - self.phase_starts[index]) * self.dt / duration, duration)

        delta = start.com_goal - start.com
        com, com_v, com_a = start.com + s * delta, ds * delta, dds * delta
        omega_n2 = GRAVITY / com[2]
        zmp = com[:2] - com_a[:2] / omega_n2
        body = pin.exp3(s * start.body_rotvec) @ start.body

        supports = phase.support_feet()
        base = self.task.base_limb if len(supports) == 2 else supports[0]
        poses: dict[LimbName, PoseReference] = {
            foot: PoseReference(self._support_since[foot], np.zeros(6)) for foot in supports
        }
        ends: dict[LimbName, pin.SE3] = {}
        for target in phase.targets:
            begin = start.limbs[target.limb]
            offset = np.asarray(target.offset, dtype=float)
            rotvec = np.asarray(
                target.rotation if target.rotation else (0.0, 0.0, 0.0), dtype=float
            )
            placement = pin.SE3(
                pin.exp3(s * rotvec) @ begin.rotation, begin.translation + s * offset
            )
            poses[target.limb] = PoseReference(
                placement, np.concatenate([ds * offset, ds * rotvec])
            )
            ends[target.limb] = pin.SE3(
                pin.exp3(rotvec) @ begin.rotation, begin.translation + offset
            )
        for foot in FEET:
            if foot not in poses:  # a free foot with no target holds its world pose
                poses[foot] = PoseReference(start.limbs[foot], np.zeros(6))
        targeted = tuple(t.limb for t in phase.targets)
        return References(
            phase=index,
            support=supports,
            base_limb=base,
            com=com,
            com_velocity=com_v,
            com_acceleration=com_a,
            zmp=zmp,
            body_rotation=body,
            body_angular_velocity=ds * start.body_rotvec,
            poses=poses,
            targeted=targeted,
            still=tuple(h for h in HANDS if h not in targeted),
            com_goal=start.com_goal,
            target_ends=ends,
        )

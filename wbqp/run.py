"""The kinematic run: a loop of `Controller.step` (wbqp.controller) fed its own q_next,
recorded tick by tick.

`tick_time` is each step's `tick_s`: the kinematics and the tick (controller, solver,
integration and contacts), not the references, the ZMP estimate (which stands in for
sensing) nor the recording. A tick whose configuration is not finite, or whose base has
run off, ends the run: the record keeps the ticks before and says why (`abort_reason`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, fields

import numpy as np

from wbqp.controller import Controller
from wbqp.robot import FEET, LIMBS, FloatArray, Robot
from wbqp.scenario import References, Scenario
from wbqp.signals import raise_if_interrupted
from wbqp.solvers import Solution, Solver
from wbqp.taskfile import TaskFile

MAX_BASE_DISTANCE_M = 1000.0  # a base farther from the origin than this: the run diverged


@dataclass
class RunRecord:
    """Everything a run produced, per tick, in the reduced model (see wbqp.record)."""

    robot: Robot
    scenario: Scenario
    solver: str
    q: FloatArray  # (T, nq) reduced
    com_ref: FloatArray  # (T, 3)
    zmp_ref: FloatArray  # (T, 2)
    support: FloatArray  # (T, 2) bool: left, right foot in support
    target_ref: FloatArray  # (T, 4, 3) target position per limb, NaN where none
    tick_time: FloatArray  # (T,) [s]
    eps: FloatArray  # (T, 2) disturbance on the CoM velocity [m/s]
    failures: int = 0
    aborted: bool = False
    unmet: dict[str, float] = field(default_factory=dict)  # task -> largest residual seen
    unmet_ticks: dict[str, int] = field(default_factory=dict)  # task -> ticks it was not met
    active_limits: dict[str, int] = field(default_factory=dict)  # joint -> ticks on a limit
    cascade_ticks: int = 0  # ticks where the QP cascade ran
    failure: str = ""  # what the solver said at the first failed tick
    abort_reason: str = ""  # why the run stopped early, with the tick

    def record_references(self, k: int, refs: References) -> None:
        """Tick k's references, and each phase's goals the first time it is seen."""
        self.com_ref[k] = refs.com
        self.zmp_ref[k] = refs.zmp
        self.support[k] = [foot in refs.support for foot in FEET]
        for i, limb in enumerate(LIMBS):
            if limb in refs.targeted:
                self.target_ref[k, i] = refs.poses[limb].placement.translation
        if refs.phase not in self.target_goals:
            self.com_goals[refs.phase] = refs.com_goal.copy()
            self.target_goals[refs.phase] = {
                LIMBS.index(limb): end.translation.copy() for limb, end in refs.target_ends.items()
            }

    def record_solution(self, k: int, sol: Solution) -> None:
        """What the solver said at tick k: failures, unmet tasks, active limits."""
        if not sol.ok:
            self.failures += 1
            self.failure = self.failure or f"tick {k}: {sol.message}"
        for name, residual in sol.unmet.items():
            self.unmet[name] = max(self.unmet.get(name, 0.0), residual)
            self.unmet_ticks[name] = self.unmet_ticks.get(name, 0) + 1
        self.cascade_ticks += sol.cascade
        for joint in sol.active:
            self.active_limits[joint] = self.active_limits.get(joint, 0) + 1

    def abort(self, tick: int, cause: str) -> None:
        """Stop the run at `tick` for `cause`: the ticks before it are kept."""
        self.aborted = True
        self.abort_reason = f"tick {tick} (t = {tick * self.scenario.dt:.3f} s): {cause}"

    def truncate(self, n: int) -> None:
        """Keep the first n samples of every per-tick array."""
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, np.ndarray):
                setattr(self, f.name, value[:n])

    target_goals: dict[int, dict[int, FloatArray]] = field(
        default_factory=dict
    )  # phase -> limb -> end
    com_goals: dict[int, FloatArray] = field(default_factory=dict)  # phase -> c_d at its end
    ticks_done: int = 0


def run(
    task: TaskFile,
    robot: Robot,
    solver_name: str,
    progress: Callable[[int, int], None] | None = None,
    solver: Solver | None = None,
) -> RunRecord:
    """Run `task` with solver `solver_name` (or the given `solver`): a loop of
    `Controller.step` fed its own q_next (see the module docstring)."""
    ctl = Controller.of_task(task, robot, solver_name, solver)
    scenario = ctl.scenario
    assert isinstance(scenario, Scenario)
    T = scenario.n_ticks + 1
    rec = RunRecord(
        robot=robot,
        scenario=scenario,
        solver=solver_name,
        q=np.zeros((T, robot.model.nq)),
        com_ref=np.zeros((T, 3)),
        zmp_ref=np.zeros((T, 2)),
        support=np.zeros((T, 2), dtype=bool),
        target_ref=np.full((T, len(LIMBS), 3), np.nan),
        tick_time=np.zeros(T),
        eps=np.zeros((T, 2)),
    )
    q = ctl.q0
    rec.q[0] = q
    for k in range(T):
        raise_if_interrupted()
        if k == T - 1:  # the final state's references, for the record
            rec.record_references(k, ctl.references(q))
            break
        try:
            step = ctl.step(q)
        except ZeroDivisionError:  # a compiled kernel met a singular matrix
            rec.abort(k, "a division by zero in a compiled kernel (a singular configuration)")
            break
        rec.record_references(k, step.references)
        rec.eps[k] = step.eps
        rec.tick_time[k + 1] = step.tick_s
        rec.record_solution(k, step.solution)
        q_next = step.q_next
        if not np.all(np.isfinite(q_next)):
            rec.abort(k, "a non-finite configuration (a support leg or the solver singular)")
            break
        if np.max(np.abs(q_next[:3])) > MAX_BASE_DISTANCE_M:
            rec.abort(k, f"the base more than {MAX_BASE_DISTANCE_M:g} m away (the run diverged)")
            break
        q = q_next
        rec.q[k + 1] = q
        rec.ticks_done = k + 1
        if progress is not None:
            progress(k + 1, T - 1)
    if rec.aborted:
        rec.truncate(rec.ticks_done + 1)
    return rec

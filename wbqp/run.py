"""The kinematic run: a loop of `Controller.step` (wbqp.controller) fed its own q_next,
recorded tick by tick.

`tick_time` is each step's `tick_s`: the kinematics and the tick (controller, solver,
integration and contacts), not the references, the ZMP estimate (which stands in for
sensing) nor the recording. A tick whose configuration is not finite, or whose base has
run off, ends the run: the record keeps the ticks before and says why (`abort_reason`).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from wbqp.controller import Controller
from wbqp.errors import InputError
from wbqp.record import Measures, RunRecord, summary
from wbqp.robot import Robot
from wbqp.scenario import Scenario
from wbqp.signals import raise_if_interrupted
from wbqp.solvers import Solver
from wbqp.solvers.backends import qp_backends
from wbqp.taskfile import TaskFile, load_task
from wbqp.types import LIMBS

MAX_BASE_DISTANCE_M = 1000.0  # a base farther from the origin than this: the run diverged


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
        active_bounds=np.zeros(T, dtype=np.int64),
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


def run_task(
    path: Path,
    solver: str,
    qp_backend: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[RunRecord, Measures, dict[str, Any]]:
    """A task file run with `solver` (and `qp_backend` for the cascade, overriding the
    file's): the record, its measures, and the summary of docs/run-output.md."""
    task, robot = load_task(path)
    if qp_backend is not None:
        if qp_backend not in qp_backends():
            choices = ", ".join(qp_backends())
            raise InputError(None, "--qp-backend", repr(qp_backend), f"one of {choices}")
        task = task.model_copy(update={"qp": task.qp.model_copy(update={"backend": qp_backend})})
    rec = run(task, robot, solver, progress)
    measures = Measures(rec)
    return rec, measures, summary(rec, measures)

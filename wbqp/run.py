"""The run loop: one pass through a task file's phases with one solver.

Per tick k (period dt):
  1. kinematics at q_k (computed at the end of tick k-1, wbqp.tick);
  2. references of the phase (wbqp.scenario);
  3. the posture controller's u (Eq. 30) from the CoM and the multibody ZMP measured one
     tick earlier (the ZMP needs the acceleration, hence the delay);
  4. the solver turns the tick's Command into joint rates v;
  5. q_{k+1} = q_k (+) v dt, then the contacts are held exactly (wbqp.contacts): the base
     pose re-anchored on the base limb, the other support foot put back by Newton steps.
`tick_time` covers 1, 3, 4 and 5 (not the ZMP measurement, which stands in for sensing,
nor logging): tick k's time holds the kinematics at q_{k+1}, the first one those at q_0.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, fields

import numpy as np

from wbqp.contacts import ContactKeeper
from wbqp.control.disturbance import Disturbance
from wbqp.control.posture import PostureController
from wbqp.errors import InputError
from wbqp.fast import damped_hierarchy
from wbqp.kinematics import Kinematics
from wbqp.robot import FEET, LIMBS, FloatArray, Robot
from wbqp.scenario import Scenario
from wbqp.solvers import Solver
from wbqp.solvers.fsem import FsemSolver
from wbqp.solvers.qp import QpSolver
from wbqp.taskfile import TaskFile
from wbqp.tasks import build_command
from wbqp.tick import make_tick
from wbqp.zmp import ZmpMeter

SOLVERS = ("qp", "fsem", "placo")
MAX_BASE_DISTANCE_M = 1000.0  # a base farther from the origin than this: the run diverged


def make_solver(name: str, robot: Robot, task: TaskFile) -> Solver:
    if name == "fsem":
        return FsemSolver(robot)
    if name == "qp":
        return QpSolver(
            robot,
            backend=task.qp.backend,
            position_limits=task.limits.position,
            velocity_limits=task.limits.velocity,
            posture_gain=task.qp.posture_gain,
            unconstrained_first=task.qp.unconstrained_first,
            warm_start=task.qp.warm_start,
        )
    if name == "placo":
        from wbqp.solvers.placo_peer import PlacoSolver

        return PlacoSolver(robot, task)
    raise InputError(None, "--solver", repr(name), " | ".join(SOLVERS))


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
    """Run `task` with solver `solver_name` (or the given `solver`); see the module docstring."""
    scenario = Scenario(task, robot)
    solver = solver or make_solver(solver_name, robot, task)
    kin = Kinematics(robot)
    meter = ZmpMeter(robot, task.dt)
    controller = PostureController(task.controller.kp, task.controller.kc, task.dt)
    d = task.disturbance
    disturbance = Disturbance(d.amplitude, d.rate, d.seed, d.stop_at)
    model, dt = robot.model, task.dt
    contacts = ContactKeeper(robot)
    T = scenario.n_ticks + 1
    rec = RunRecord(
        robot=robot,
        scenario=scenario,
        solver=solver_name,
        q=np.zeros((T, model.nq)),
        com_ref=np.zeros((T, 3)),
        zmp_ref=np.zeros((T, 2)),
        support=np.zeros((T, 2), dtype=bool),
        target_ref=np.full((T, len(LIMBS), 3), np.nan),
        tick_time=np.zeros(T),
        eps=np.zeros((T, 2)),
    )
    q = robot.q_nominal.copy()
    rec.q[0] = q
    tick = make_tick(robot, solver, controller, contacts, dt)
    _warm_up(task, robot, kin, scenario, solver, contacts)
    start = time.perf_counter()
    kin.update(q)  # later ticks end with the kinematics of the next one
    elapsed = time.perf_counter() - start
    for k in range(T):
        refs = scenario.at(k, kin)
        rec.com_ref[k] = refs.com
        rec.zmp_ref[k] = refs.zmp
        rec.support[k] = [foot in refs.support for foot in FEET]
        for i, limb in enumerate(LIMBS):
            if limb in refs.targeted:
                rec.target_ref[k, i] = refs.poses[limb].placement.translation
        if refs.phase not in rec.target_goals:
            rec.com_goals[refs.phase] = refs.com_goal.copy()
            rec.target_goals[refs.phase] = {
                LIMBS.index(limb): end.translation.copy() for limb, end in refs.target_ends.items()
            }
        # the ZMP of tick k-1, from q_{k-2}, q_{k-1}, q_k (at rest before the start)
        if k == 0:
            p, c_ddot = kin.c[:2].copy(), np.zeros(3)
        else:
            p, c_ddot = meter.at(rec.q[max(k - 2, 0)], rec.q[k - 1], q)
        if k == T - 1:
            break
        eps = disturbance.at(k * dt)
        rec.eps[k] = eps
        start = time.perf_counter()
        try:
            q_next, sol = tick(kin, refs, p, c_ddot, eps)
        except ZeroDivisionError:  # a compiled kernel met a singular matrix
            rec.abort(k, "a division by zero in a compiled kernel (a singular configuration)")
            break
        rec.tick_time[k + 1] = elapsed + time.perf_counter() - start
        elapsed = 0.0
        if not sol.ok:
            rec.failures += 1
            rec.failure = rec.failure or f"tick {k}: {sol.message}"
        for name, residual in sol.unmet.items():
            rec.unmet[name] = max(rec.unmet.get(name, 0.0), residual)
            rec.unmet_ticks[name] = rec.unmet_ticks.get(name, 0) + 1
        rec.cascade_ticks += sol.cascade
        for joint in sol.active:
            rec.active_limits[joint] = rec.active_limits.get(joint, 0) + 1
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


def _warm_up(
    task: TaskFile,
    robot: Robot,
    kin: Kinematics,
    scenario: Scenario,
    solver: Solver,
    contacts: ContactKeeper,
) -> None:
    """One untimed tick on the initial state, with a controller of its own, so compiling (or
    loading) the numba kernels does not land in the first timed tick (0.2 s from the cache);
    for the QP also what finishes a tick near a singularity or on its bounds (the first such
    tick would otherwise pay 10-20 ms)."""
    controller = PostureController(task.controller.kp, task.controller.kc, task.dt)
    refs = scenario.at(0, kin)
    if isinstance(solver, QpSolver):  # both parts of QpSolver.finish
        lb, ub = solver.limits.bounds(kin.q, task.dt)
        cmd = build_command(refs, kin, np.zeros(3))
        solver.finish(kin, cmd, lb, ub)
        solver.resolve(kin, cmd, lb, ub)
        n = len(lb)  # and the damped hierarchy's SVD, which loads LAPACK on its first call
        damped_hierarchy(np.eye(1, n), np.zeros(1), np.ones(4, dtype=np.int64), np.zeros(n))
    tick = make_tick(robot, solver, controller, contacts, task.dt)
    tick(kin, refs, kin.c[:2].copy(), np.zeros(3), np.zeros(2))

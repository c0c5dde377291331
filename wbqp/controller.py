"""The Controller: one tick of the balance controller, called in the user's loop.

    ctl = wbqp.Controller.from_task("tasks/stretch_arms.yaml", solver="qp")
    q = ctl.q0.copy()
    for k in range(ctl.n_ticks):
        step = ctl.step(q)            # or ctl.step(q, zmp=measured_zmp)
        q = step.q_next

Each `step(q, zmp)` at tick k (period dt):
  1. the kinematics at the measured q (skipped when q is the previous step's q_next, whose
     kinematics the compiled tick already computed);
  2. the task file's references at tick k (wbqp.scenario). The contact tasks' feedback:
     on the controller's own configuration (q is the last q_next) a support foot's
     placement error is corrected in one tick (gain 1/dt), which holds the feet exactly in
     a kinematic run; on a measured q a support foot is where it lies, and its error is
     corrected slowly (MEASURED_CONTACT_GAIN, 1/s): correcting a measured placement in one
     tick through servos that lag makes the double-support chain fight itself (on MuJoCo,
     docs/physics.md: the CoP 33 mm RMS off p_d instead of 0.4). With `foot_forces`
     measured in double support, the foot force difference control (an addition, after
     Kajita et al., IROS 2010): the support foot that is not the base limb moves
     vertically at -force_gain (F_d - F), F its measured vertical force and F_d its share
     of the total that p_d asks for (p_d projected on the line between the soles'
     centres), so that the load goes where the plan puts the ZMP and a foot is unloaded
     before it lifts off (position-controlled legs split the load by their compliance);
  3. the ZMP p and CoM acceleration c'' of Eq. (30): `zmp` as measured (a force plate, the
     feet's sensors, a simulator's contacts), with c'' by central differences of the CoM of
     the last three measured q; without `zmp`, the multibody ZMP of those three q
     (wbqp.zmp.ZmpMeter), as `wbqp run` does: the ZMP of tick k-1, at rest before tick 0.
     (c'' as commanded, (u_{k-1} - u_{k-2}) / dt, is smoother but not what the measured
     ZMP holds: on MuJoCo it let k_p = 1 walk but made k_p >= 2 fall; docs/physics.md.)
     With a measured ZMP and `lean_time` > 0, the lean (an addition): delta, the CoP's
     offset from the ZMP of the measured CoM's own motion, p - (c - c'' c_z / g) (c'' by
     central differences of the measured CoM; a steady external force f at height h makes
     it f h / (m g)), low-passed with time constant `lean_time`, is taken off c_d, so that
     the robot leans against the force and the CoP comes back to p_d. Eq. (30) alone
     settles with e_p = k_c delta / (k_c - k_p): further off than standing stiff. The
     references are made from the unleaned CoM (at a phase start), and `Step.com_ref`
     stays c_d. Off by default: on walks it costs CoP accuracy (docs/physics.md);
  4. the posture law u (Eq. 30) with the disturbance eps of Eq. (27), the solver, and
     q_next = q (+) v dt with the contacts held (wbqp.tick).
`Step.tick_s` is the wall time of 1 and 4 (not the argument checks), the figure `wbqp run`
records as `tick_time`.
"""

from __future__ import annotations

import math
import reprlib
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from wbqp.command import build_command
from wbqp.contacts import ContactKeeper
from wbqp.control.disturbance import Disturbance
from wbqp.control.posture import PostureController
from wbqp.control.stability import discrete_instability, omega_n
from wbqp.errors import ArgumentError, ScenarioEndedError
from wbqp.kinematics import Kinematics
from wbqp.limits import JointLimits, Limit, PositionLimit, VelocityLimit
from wbqp.planning.walk import sole_centre
from wbqp.robot import Robot
from wbqp.roles import N_SLOTS
from wbqp.scenario import GRAVITY, References, Scenario
from wbqp.solvers import Solution, Solver
from wbqp.solvers.active_set import bounded_hierarchy, stages
from wbqp.solvers.fsem import FsemSolver
from wbqp.solvers.hierarchy import damped_hierarchy
from wbqp.solvers.qp import QpSolver
from wbqp.taskfile import ControllerConfig, TaskFile, load_task
from wbqp.tasks import ComTask, PostureTask, Task, TaskStack
from wbqp.tick import Tick, make_tick
from wbqp.types import FEET, FloatArray
from wbqp.zmp import ZmpMeter

SOLVERS = ("qp", "fsem", "placo")
MEASURED_CONTACT_GAIN = 1.0  # [1/s]: a measured support foot's placement error, corrected slowly
FORCE_GAIN = ControllerConfig().force_gain  # [m/(s N)]: the task files' default


@dataclass
class Step:
    """What one tick gives (reduced model, pinocchio's conventions)."""

    v: FloatArray  # (nv,) joint rates [m/s, rad/s]
    q_next: FloatArray  # (nq,) q integrated over dt, contacts held
    ok: bool  # False where the solver failed and held the robot still
    unmet: dict[str, float]  # task name -> residual, for the tasks not met this tick
    t: float  # the tick's time [s]
    com_ref: FloatArray  # (3,) c_d [m]
    zmp_ref: FloatArray  # (2,) p_d [m]
    # additions
    zmp: FloatArray  # (2,) the ZMP fed to Eq. (30): measured, or estimated [m]
    eps: FloatArray  # (2,) the disturbance of Eq. (27) added to u [m/s]
    tick_s: float  # wall time of the kinematics and the tick [s]
    references: References = field(repr=False)  # valid until the next step (reused)
    solution: Solution = field(repr=False)


def _check_number(
    name: str, value: object, lo: float, hi: float, what: str, lo_open: bool = False
) -> None:
    """A real number (not a bool) in [lo, hi] ((lo, hi] if lo_open); else ArgumentError."""
    if (
        isinstance(value, bool)
        or not isinstance(value, float | int)
        or not (lo < value <= hi if lo_open else lo <= value <= hi)
    ):
        bounds = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"
        raise ArgumentError(name, repr(value), f"{what} in {bounds}")


def qp_options(task: TaskFile) -> dict[str, Any]:
    """`QpSolver`'s keyword arguments from the task file's `limits` and `qp`."""
    return {
        "backend": task.qp.backend,
        "position_limits": task.limits.position,
        "velocity_limits": task.limits.velocity,
        "acceleration_limit": task.limits.acceleration,
        "jerk_limit": task.limits.jerk,
        "braking": task.limits.braking,
        "posture_gain": task.qp.posture_gain,
        "unconstrained_first": task.qp.unconstrained_first,
        "warm_start": task.qp.warm_start,
    }


def make_solver(name: str, robot: Robot, task: TaskFile) -> Solver:
    """The solver `name` (qp, fsem, placo) configured by the task file."""
    if name == "fsem":
        return FsemSolver(robot)
    if name == "qp":
        return QpSolver(robot, **qp_options(task))
    if name == "placo":
        from wbqp.solvers.placo_peer import PlacoSolver

        return PlacoSolver(robot, task)
    raise ArgumentError("solver", repr(name), " | ".join(SOLVERS))


class Controller:
    """The balance controller, one `step` per tick (module docstring). Made from a task file
    (`from_task`) or from task objects (`from_tasks`)."""

    def __init__(
        self,
        robot: Robot,
        dt: float,
        source: Callable[[], Scenario | TaskStack],
        solver: Solver,
        solver_name: str,
        gains: tuple[float, float],
        disturbance: Disturbance | None = None,
        lean_time_s: float = 0.0,
        force_gain: float = FORCE_GAIN,
    ) -> None:
        """`source` makes the references anew (at reset); `gains` are k_p, k_c of Eq. (30);
        `lean_time_s` the lean's time constant, `force_gain` the foot force difference
        control's gain [m/(s N)] (module docstring; 0: none). Use `from_task` or
        `from_tasks`."""
        self.robot, self.dt, self.solver, self.solver_name = robot, dt, solver, solver_name
        self._source, self.gains, self.disturbance = source, gains, disturbance
        self.lean_time_s = lean_time_s
        self.force_gain = force_gain
        self.kin = Kinematics(robot)
        self.meter = ZmpMeter(robot, dt)
        self.contacts = ContactKeeper(robot)
        self.q0 = robot.q_nominal.copy()
        self._warm_up()
        self.reset()

    @classmethod
    def from_task(cls, task: str | Path | TaskFile, solver: str = "qp") -> Controller:
        """The controller of a task file (a path, or a TaskFile whose robot is loaded)."""
        if solver not in SOLVERS:
            raise ArgumentError("solver", repr(solver), " | ".join(SOLVERS))
        if isinstance(task, TaskFile):
            from wbqp.robot import load_robot

            return cls.of_task(task, load_robot(task.robot, tuple(task.lock_joints)), solver)
        loaded, robot = load_task(task)
        return cls.of_task(loaded, robot, solver)

    @classmethod
    def of_task(
        cls, task: TaskFile, robot: Robot, solver: str = "qp", backend: Solver | None = None
    ) -> Controller:
        """The controller of a loaded task file; `backend`, if given, is the solver object."""
        d = task.disturbance
        ctl = cls(
            robot,
            task.dt,
            lambda: Scenario(task, robot),
            backend or make_solver(solver, robot, task),
            solver,
            (task.controller.kp, task.controller.kc),
            Disturbance(d.amplitude, d.rate, d.seed, d.stop_at),
            task.controller.lean_time,
            task.controller.force_gain,
        )
        for _ in range(task.controller.dynamics_filter):
            ctl._filter_phases(task)
        return ctl

    @classmethod
    def from_tasks(
        cls,
        robot: Robot,
        tasks: Sequence[Task | PostureTask],
        dt: float,
        solver: str = "qp",
        limits: Sequence[Limit] = (PositionLimit(), VelocityLimit()),
        qp_backend: str = "active-set",
        lean_time_s: float = 0.0,
        force_gain: float = FORCE_GAIN,
    ) -> Controller:
        """The controller of task objects (wbqp.tasks): their targets, set in code between
        steps, are each tick's references; `limits` bound the QP's joint rates;
        `lean_time_s` as in the module docstring."""
        _check_number("dt", dt, 0.0, 0.1, "a control period [s]", lo_open=True)
        _check_number("lean_time_s", lean_time_s, 0.0, 3600.0, "a time constant [s]")
        _check_number("force_gain", force_gain, 0.0, 0.01, "a gain [m/(s N)]")
        stack = TaskStack(tasks, float(dt))
        com = stack.com or ComTask()
        if solver == "qp":
            posture = stack.posture.gain if stack.posture is not None else 0.0
            limit = JointLimits.of(robot, limits)
            engine: Solver = QpSolver(robot, backend=qp_backend, posture_gain=posture, limits=limit)
        elif solver == "fsem":
            if stack.com is None or stack.body is None:
                raise ArgumentError("tasks", "no ComTask or BodyOrientationTask", "both for fsem")
            engine = FsemSolver(robot)
        else:
            raise ArgumentError("solver", repr(solver), "qp | fsem with task objects")
        why = discrete_instability(com.kp, com.kc, omega_n(robot.nominal_com[2]), float(dt))
        if why is not None:
            raise ArgumentError("ComTask gains", f"unstable at dt = {dt} s: {why}", "stable gains")
        gains = (com.kp, com.kc)
        return cls(
            robot, float(dt), lambda: stack, engine, solver, gains, None, lean_time_s, force_gain
        )

    @property
    def n_ticks(self) -> int | None:
        """The task file's ticks; None for task objects (no end)."""
        return self.scenario.n_ticks if isinstance(self.scenario, Scenario) else None

    @property
    def tick(self) -> int:
        """The index of the next step's tick."""
        return self._k

    def reset(self) -> None:
        """Back to tick 0: new references, controller state and ZMP history."""
        self.scenario = self._source()
        if isinstance(self.scenario, TaskStack):
            self.scenario.reset()
        self.posture = PostureController(*self.gains, self.dt)
        self._tick: Tick = make_tick(self.robot, self.solver, self.posture, self.contacts, self.dt)
        self._k = 0
        self._history: list[FloatArray] = []  # the last three measured q
        self._history_tick = -1  # the tick of the last of them
        self._fresh = False  # the kinematics hold the last q_next
        self._q_next = self.q0
        self.lean = np.zeros(2)  # the low-passed delta taken off c_d [m]
        self._com_before: FloatArray | None = None  # the CoM at the last measured tick [m]

    def references(self, q: FloatArray) -> References:
        """The references of the next tick at configuration q, without stepping."""
        self._kinematics_at(self._measure(q))
        return self.scenario.at(self._k, self.kin)

    def step(
        self, q: FloatArray, zmp: FloatArray | None = None, foot_forces: FloatArray | None = None
    ) -> Step:
        """One tick from the measured configuration q (robot.model) and, optionally, the
        measured ZMP [x, y] in the world frame [m] and the measured vertical forces on the
        left and right foot [N]; see the module docstring."""
        if self.n_ticks is not None and self._k >= self.n_ticks:
            raise ScenarioEndedError(
                f"the task has {self.n_ticks} ticks and all were stepped; reset() starts again"
            )
        measured = None if zmp is None else self._check(zmp, "zmp", 2)
        forces = None if foot_forces is None else self._check(foot_forces, "foot_forces", 2)
        q = self._measure(q)
        start = time.perf_counter()
        own = self._kinematics_at(q)
        kinematics_s = time.perf_counter() - start
        k = self._k
        self.kin.c[:2] += self.lean  # the references see the robot as it would be unleaned
        refs = self.scenario.at(k, self.kin)
        self.kin.c[:2] -= self.lean
        contact_gain = 1.0 / self.dt if own else MEASURED_CONTACT_GAIN
        for i, role in enumerate(refs.roles):
            if role == "contact":
                refs.gains[i] = contact_gain
        history = self._history
        if k == 0 and measured is None:
            p, c_ddot = self.kin.c[:2].copy(), np.zeros(3)
        else:
            a, b = history[max(len(history) - 3, 0)], history[max(len(history) - 2, 0)]
            p, c_ddot = self.meter.at(a, b, q)
            if measured is not None:
                p = measured
        eps = np.zeros(2) if self.disturbance is None else self.disturbance.at(k * self.dt)
        com_ref, other = refs.com.copy(), refs.foot_index
        if measured is not None and self.lean_time_s > 0.0:
            self._lean(measured, c_ddot)
            refs.com[:2] -= self.lean  # for this tick only: restored below
        pressing = forces is not None and other >= 0 and self.force_gain > 0.0
        if pressing:
            assert forces is not None
            support_rate = refs.ref_twist[other, 2]
            refs.ref_twist[other, 2] += self._force_difference(refs, forces)
        start = time.perf_counter()
        q_next, sol = self._tick(self.kin, refs, p, c_ddot, eps)
        tick_s = kinematics_s + time.perf_counter() - start
        refs.com[:] = com_ref
        if pressing:
            refs.ref_twist[other, 2] = support_rate
        self._k += 1
        self._fresh, self._q_next = True, q_next
        return Step(
            v=sol.v.copy(),  # the compiled tick's buffer, refilled next tick
            q_next=q_next,
            ok=sol.ok,
            unmet=sol.unmet,
            t=k * self.dt,
            com_ref=com_ref,
            zmp_ref=refs.zmp.copy(),
            zmp=p,
            eps=eps,
            tick_s=tick_s,
            references=refs,
            solution=sol,
        )

    def _filter_phases(self, task: TaskFile) -> None:
        """One pass of the dynamics filter: the task run kinematically from q0 (fed its own
        q_next), the multibody ZMP's departure from the LIPM over each phase (at the
        phase's LIPM height, `Scenario.heights`), and from the next reset on, the CoM
        references of every phase corrected by it (wbqp.planning.dynamics_filter). A run
        that breaks down leaves the references as they were: the run proper reports why."""
        self.reset()
        scenario = self.scenario
        assert isinstance(scenario, Scenario)
        qs = [self.q0]
        try:
            for _ in range(scenario.n_ticks):
                qs.append(self.step(qs[-1]).q_next)
        except (ZeroDivisionError, ArgumentError):  # a singular kernel, a non-finite q
            self.reset()
            return
        motion = np.array(qs)
        starts, heights = scenario.phase_starts, scenario.heights
        deltas = self.meter.departure(motion, np.array(list(heights.values())))
        departures = {
            i: delta[starts[i] : starts[i + 1] + 1]
            for i, delta in zip(heights, deltas, strict=True)
        }
        robot = self.robot
        self._source = lambda: Scenario(task, robot, departures)
        self.reset()

    def _force_difference(self, refs: References, forces: FloatArray) -> float:
        """The vertical velocity [m/s] of the support foot that is not the base limb which
        moves the load split towards the one p_d asks for (module docstring)."""
        centres = [sole_centre(self.robot, foot, self.kin.placement(foot)) for foot in FEET]
        axis = centres[0][:2] - centres[1][:2]
        share = float(np.clip((refs.zmp - centres[1][:2]) @ axis / (axis @ axis), 0.0, 1.0))
        total = forces[0] + forces[1]
        wanted = np.array([share * total, (1.0 - share) * total])
        i = refs.foot_index
        return -self.force_gain * float(wanted[i] - forces[i])

    def _lean(self, p: FloatArray, c_ddot: FloatArray) -> None:
        """The lean (module docstring) after measuring the CoP p: delta is p less the ZMP
        of the measured CoM's own motion at the last tick, c - c'' c_z / g (c'' by central
        differences of the last three measured q), so that the controller's moves do not
        feed it."""
        c, self._com_before = self._com_before, self.kin.c.copy()
        if c is None:
            return
        delta = p - (c[:2] - c_ddot[:2] * c[2] / GRAVITY)
        self.lean += min(self.dt / self.lean_time_s, 1.0) * (delta - self.lean)

    def _measure(self, q: FloatArray) -> FloatArray:
        """Check q and keep it in the history (what reading a sensor costs, untimed)."""
        q = self._check(q, "q", self.robot.model.nq)
        quaternion = q[3:7]
        norm2 = quaternion @ quaternion
        if abs(norm2 - 1.0) > 2e-6:
            found = f"a base quaternion of norm {np.sqrt(norm2):.6g}"
            raise ArgumentError("q", found, "a unit quaternion")
        if self._history_tick == self._k:  # measured again at the same tick
            self._history[-1] = q
        else:
            self._history = [*self._history[-2:], q]
            self._history_tick = self._k
        return q

    def _kinematics_at(self, q: FloatArray) -> bool:
        """The kinematics at q: already there when q is the last step's q_next. Whether it
        is (the controller's own configuration, not a measurement)."""
        own = self._fresh and (q is self._q_next or np.array_equal(q, self._q_next))
        if not own:
            self.kin.update(q)
        self._fresh = False
        return own

    @staticmethod
    def _check(x: FloatArray, name: str, n: int) -> FloatArray:
        if isinstance(x, np.ndarray) and x.dtype == np.float64:
            a = x
        else:
            try:
                a = np.asarray(x, float)
            except (TypeError, ValueError):
                raise ArgumentError(name, reprlib.repr(x), "an array of numbers") from None
        if a.shape != (n,):
            raise ArgumentError(name, f"an array of shape {a.shape}", f"shape ({n},)")
        if not math.isfinite(a @ a) and not np.all(np.isfinite(a)):  # a @ a: the fast test
            bad = int(np.flatnonzero(~np.isfinite(a))[0])
            raise ArgumentError(name, f"{a[bad]} at index {bad}", "finite values")
        return a

    def _warm_up(self) -> None:
        """One untimed tick at q0 with state of its own, so compiling (or loading) the numba
        kernels does not land in the first timed tick (0.2 s from the cache); for the QP
        also what finishes a tick near a singularity or on its bounds (the first such tick
        would otherwise pay 10-20 ms)."""
        kin, scenario = self.kin, self._source()
        kin.update(self.q0)
        refs = scenario.at(0, kin)
        solver = self.solver
        if isinstance(solver, QpSolver):  # both parts of QpSolver.finish
            lb, ub = solver.limits.bounds(kin.q, self.dt)
            cmd = build_command(refs, kin, np.zeros(3))
            solver.finish(kin, cmd, lb, ub)
            solver.resolve(kin, cmd, lb, ub)
            A, b, _, _, index = solver.stack(kin, cmd)  # the active set's kernels
            tight = np.full(A.shape[1], 1e-3)
            warm = np.zeros((stages(N_SLOTS), A.shape[1]), dtype=np.int64)
            zero = np.zeros(A.shape[1])  # (every argument given, as the tick gives them)
            bounded_hierarchy(A, b, index[:N_SLOTS], zero, -tight, tight, warm, False, False)
            n = len(lb)  # and the damped hierarchy's SVD, which loads LAPACK on its first call
            damped_hierarchy(np.eye(1, n), np.zeros(1), np.ones(4, dtype=np.int64), np.zeros(n))
        if isinstance(scenario, TaskStack):
            scenario.reset()
        posture = PostureController(*self.gains, self.dt)
        tick = make_tick(self.robot, solver, posture, self.contacts, self.dt)
        tick(kin, refs, kin.c[:2].copy(), np.zeros(3), np.zeros(2))

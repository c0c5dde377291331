"""One control tick after the kinematics, as one compiled call: the run loop's fast path.

In order, each step the kernel of its own module:
  1. u by the posture law, Eq. (30) (`wbqp.control.posture.posture_law`), plus the
     disturbance of Eq. (27);
  2. the Command's feedback twists (`wbqp.command.command_twists`, see wbqp.command);
  3. the resolution: FSEM (`wbqp.solvers.fsem.fsem_rates`) or the QP: where the tick before
     held no bound and was not damped, the hierarchy without bounds as one projection, kept
     where it applies and is inside the joint bounds (`wbqp.limits.joint_bounds`); else the
     active set (`wbqp.solvers.active_set.bounded_hierarchy`: damped near singularities as
     the hierarchy without bounds is, and the same as it where no bound binds), warm-started
     from the trail (both `wbqp.solvers.active_set.projection_first`, as `QpSolver.finish`);
  4. q (+) v dt with the contacts held (`wbqp.contacts.advance`);
  5. the kinematics at the new configuration, for the next tick (`wbqp.tree`).
It is the same sequence as the Python path (PostureController, build_command,
Solver.solve, ContactKeeper.step) in one call instead of a dozen, which at these sizes is
most of the time of a tick. Where the QP runs the cascade instead (a cascade `qp.backend`,
or an active set that did not settle), the kernel stops after step 2 and
`QpSolver.finish` ends the tick in Python.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit
from numba.experimental import structref

from wbqp.command import MAX_FEEDBACK, Command, build_command, command_twists
from wbqp.contacts import ContactKeeper, advance
from wbqp.control.posture import PostureController, posture_law
from wbqp.kernels.record import Record
from wbqp.kinematics import Kinematics
from wbqp.limits import at_bounds, joint_bounds
from wbqp.robot import Robot
from wbqp.roles import N_SLOTS
from wbqp.scenario import GRAVITY, References
from wbqp.solvers import Solution, Solver
from wbqp.solvers.active_set import SETTLED, bounded_hierarchy, projection_first, stages
from wbqp.solvers.fsem import FsemSolver, fsem_rates
from wbqp.solvers.hierarchy import bounded_velocity, qp_stack, slot_residuals
from wbqp.solvers.qp import QpSolver, unmet_tasks
from wbqp.tree import tree_kinematics
from wbqp.types import LIMBS, FloatArray

DONE, NON_FINITE, CASCADE, SOLVED = 0, 1, 2, 3  # what `compiled_tick` reports (SOLVED: done
# by the active set, with the task residuals in k.residuals)
CONSTANTS = (
    # the kinematics (wbqp.kinematics.Kinematics' arrays, updated in place)
    *("oR", "op", "oa", "positions", "rotations", "Jf", "c", "Jcom"),
    # the posture controller: gains, period, state u_{k-1}, c_{k-1}
    *("kp", "kc", "dt", "u_prev", "c_prev"),
    # the resolution: which one, the limbs' columns, posture and joint limits (full model)
    *("qp", "shortcut", "active_set", "cols", "ncols", "posture_gain", "q_nominal"),
    *("q_min", "q_max"),
    *("v_max", "position_limits", "velocity_limits", "braking", "acceleration", "jerk"),
    # the tree (wbqp.tree.Tree)
    *("joints", "axes", "placements", "inertias", "frame_joints", "frame_placements"),
    # the outputs
    *("v", "u", "twists", "w_d", "bounds", "residuals", "trail", "damped", "on_bounds"),
    # the joint rates two ticks before (the jerk limits'; k.v holds the tick before's)
    "rates_before",
)


@structref.register
class TickConstantsType(Record):
    pass


class TickConstants(structref.StructRefProxy):
    """What `compiled_tick` reads that stays the same objects through a run (the arrays are
    updated in place): one argument instead of one for each of CONSTANTS, a microsecond less
    per call."""


structref.define_proxy(TickConstants, TickConstantsType, list(CONSTANTS))  # type: ignore[no-untyped-call]


@njit(cache=True)
def compiled_tick(
    q: np.ndarray,
    r: Any,
    p_prev: np.ndarray,
    c_ddot_prev: np.ndarray,
    eps: np.ndarray,
    k: Any,
) -> tuple[int, np.ndarray, int]:
    """The module docstring's steps, then the kinematics at q_next (`tree_kinematics`, into
    k.oR ... k.Jcom, which held those at q). `r` is the tick's references
    (`wbqp.scenario.PackedReferences`), `k` a `TickConstants` (CONSTANTS). Returns
    (status, q_next, the number of joint rates on a bound: `at_bounds`, where the kernel
    solved the QP, else 0) and fills k.v, k.u (u + eps), k.twists, k.w_d, k.bounds (lb; ub),
    k.on_bounds[:that number] (those rates) and, on SOLVED, k.residuals (each task slot's);
    the controller's state k.u_prev, k.c_prev is updated in place, and with jerk limits
    k.rates_before becomes the rates of the tick before (the next tick's). r.indices holds
    the base limb and the other support foot (-1: none), k.q_min/k.q_max the full model's.
    On CASCADE the kinematics are left at q."""
    R_o, r_o = k.oR[1], k.op[1]
    base, foot = r.indices[0], r.indices[1]
    k.u[:] = posture_law(
        r.com,
        r.com_velocity,
        r.zmp,
        k.c,
        p_prev,
        c_ddot_prev,
        GRAVITY / k.c[2],
        k.kp,
        k.kc,
        k.dt,
        k.u_prev,
        k.c_prev,
    )
    k.u_prev[:] = k.u
    k.c_prev[:] = k.c
    k.u[:2] += eps  # Eq. (27): the CoM moves at u + eps
    k.twists[:], k.w_d[:] = command_twists(
        k.positions,
        k.rotations,
        r.ref_pos,
        r.ref_rot,
        r.ref_twist,
        r.gains,
        R_o,
        r.body_rotation,
        r.body_angular_velocity,
        r.body_gain[0],
        MAX_FEEDBACK[0],
        MAX_FEEDBACK[1],
    )
    status, on_bounds = DONE, 0
    if k.qp:
        k.bounds[0], k.bounds[1] = joint_bounds(
            q[7:],
            k.dt,
            k.q_min[7:],
            k.q_max[7:],
            k.v_max,
            k.position_limits,
            k.velocity_limits,
            k.braking,
            k.v[6:],  # the rates of the tick before (the output buffer, not yet refilled)
            k.acceleration,
            k.rates_before,
            k.jerk,
        )
        if k.jerk > 0:
            k.rates_before[:] = k.v[6:]
        if not k.shortcut and not k.active_set:
            return CASCADE, q, 0
        x_posture = k.posture_gain * (k.q_nominal - q[7:])
        A, b, B, c1, index = qp_stack(
            k.Jf,
            k.Jcom,
            k.positions,
            r_o,
            R_o,
            k.cols,
            k.ncols,
            base,
            r.priorities,
            k.twists,
            k.u,
            k.w_d,
        )
        lb, ub = k.bounds[0], k.bounds[1]
        solved = k.shortcut and projection_first(
            A, b, index[:N_SLOTS], B, c1, x_posture, lb, ub, k.trail, k.damped, k.v
        )
        if not solved:  # near a singularity (damped, level by level), or the bounds bind
            if not k.active_set:
                k.trail[:] = 0  # the cascade leaves no warm start
                return CASCADE, q, 0
            by_levels = bool(False)  # noqa: UP018 (the Python callers' type: a literal False
            x, trail, settled, damped = bounded_hierarchy(  # would compile the search again)
                A, b, index[:N_SLOTS], x_posture, lb, ub, k.trail, by_levels, k.damped[0]
            )
            k.trail[:] = trail  # the next tick's warm start, and whether it was damped
            k.damped[0] = damped and settled == SETTLED
            if settled != SETTLED:
                k.trail[:] = 0
                return CASCADE, q, 0
            bounded_velocity(x, lb, ub, B, c1, k.v)
            status = SOLVED
            k.residuals[:] = slot_residuals(A, b, x, index)
        on_bounds = at_bounds(k.v[6:], lb, ub, k.on_bounds)
    else:
        k.v[:] = fsem_rates(
            k.Jf,
            k.Jcom,
            k.positions,
            r_o,
            R_o,
            k.c,
            k.cols,
            k.ncols,
            base,
            r.roles,
            k.twists,
            k.u,
            k.w_d,
        )
    result = status
    if not np.all(np.isfinite(k.v)):
        result = NON_FINITE
        k.v[:] = 0.0  # the robot holds still for this tick
    q_next = advance(
        k.joints,
        k.axes,
        k.placements,
        k.frame_joints,
        k.frame_placements,
        q,
        k.v,
        k.dt,
        base,
        foot,
        r.ref_rot,
        r.ref_pos,
        k.Jf,
        k.cols,
        k.ncols,
        k.q_min,
        k.q_max,
    )
    tree_kinematics(
        k.joints,
        k.axes,
        k.placements,
        k.inertias,
        k.frame_joints,
        k.frame_placements,
        q_next,
        k.oR,
        k.op,
        k.oa,
        k.positions,
        k.rotations,
        k.Jf,
        k.c,
        k.Jcom,
    )
    return result, q_next, on_bounds


class Tick:
    """One tick from the kinematics at q (`kin`) to the kinematics at q_next: (q_next, what
    the solver said) from the references, the ZMP p_{k-1} and CoM acceleration c''_{k-1}
    measured one tick earlier, and eps. `kin` is left at q_next."""

    def __init__(
        self, solver: Solver, controller: PostureController, contacts: ContactKeeper, dt: float
    ) -> None:
        self.solver, self.controller, self.contacts, self.dt = solver, controller, contacts, dt

    def __call__(
        self,
        kin: Kinematics,
        refs: References,
        p_prev: FloatArray,
        c_ddot_prev: FloatArray,
        eps: FloatArray,
    ) -> tuple[FloatArray, Solution]:
        """The Python composition: PostureController, build_command, Solver.solve, advance."""
        u = self.controller.command(
            refs.com, refs.com_velocity, refs.zmp, kin.c, p_prev, c_ddot_prev, GRAVITY / kin.c[2]
        )
        executed = u.copy()
        executed[:2] += eps  # Eq. (27): the CoM moves at u + eps
        return self.advance(
            kin, refs, self.solver.solve(kin, build_command(refs, kin, executed), self.dt)
        )

    def advance(
        self, kin: Kinematics, refs: References, sol: Solution
    ) -> tuple[FloatArray, Solution]:
        """q (+) v dt with the contacts held, and `kin` updated there; a failed or non-finite
        v holds the robot still for this tick, which keeps its limits and contacts."""
        if not sol.ok or not np.all(np.isfinite(sol.v)):
            sol = Solution(
                np.zeros(kin.model.nv), ok=False, message=sol.message or "non-finite rates"
            )
        q_next = self.contacts.step(kin.q, sol.v, self.dt, refs, kin)
        kin.update(q_next)
        return q_next, sol


class CompiledTick(Tick):
    """`compiled_tick` bound to one robot, solver (FSEM or QP) and controller."""

    def __init__(
        self,
        robot: Robot,
        solver: FsemSolver | QpSolver,
        controller: PostureController,
        contacts: ContactKeeper,
        dt: float,
    ) -> None:
        super().__init__(solver, controller, contacts, dt)
        model = robot.model
        nj = model.nv - 6
        self.qp = solver if isinstance(solver, QpSolver) else None
        if self.qp is not None:
            lim = self.qp.limits
            limits: tuple[Any, ...] = (
                lim.v_max,
                lim.position,
                lim.velocity,
                lim.braking,
                lim.acceleration,
                lim.jerk,
            )
            posture: tuple[Any, ...] = (self.qp.posture_gain, self.qp.q_nominal)
            shortcut, active_set = self.qp.unconstrained_first, self.qp.active_set
        else:
            limits = (np.full(nj, np.inf), False, False, 0.0, 0.0, 0.0)
            posture = (0.0, np.zeros(nj))
            shortcut = active_set = False
        self._solver_args: tuple[Any, ...] = (
            self.qp is not None,
            shortcut,
            active_set,
            robot.limb_cols,
            robot.limb_ncols,
            *posture,
            model.lowerPositionLimit,
            model.upperPositionLimit,
            *limits,
        )
        self.v = np.zeros(model.nv)  # the kernel's outputs, valid until the next tick
        self.u = np.zeros(3)
        self.twists = np.zeros((len(LIMBS), 6))
        self.w_d = np.zeros(3)
        self.bounds = np.zeros((2, nj))
        self.residuals = np.zeros(N_SLOTS)
        self.trail = np.zeros((stages(N_SLOTS), nj), dtype=np.int64)  # the active set's warm start
        self.damped = np.zeros(1, dtype=np.bool_)  # whether the tick before was damped
        self.on_bounds = np.zeros(nj, dtype=np.int64)  # the joint rates on a bound
        self.rates_before = np.zeros(nj)  # the joint rates two ticks before (jerk limits)
        self._kin: Kinematics | None = None
        self._constants: TickConstants | None = None

    def _bind(self, kin: Kinematics) -> None:
        """The static arguments of `compiled_tick`, for this `kin` (its arrays are updated in
        place) and controller (its state too)."""
        ctl, t = self.controller, kin.tree
        if ctl.c_prev is None:
            ctl.c_prev = kin.c.copy()
        self._kin = kin
        self._constants = TickConstants(  # type: ignore[no-untyped-call]
            *(kin.oR, kin.op, kin.oa, kin.positions, kin.rotations, kin.Jf, kin.c, kin.Jcom),
            *(ctl.kp, ctl.kc, ctl.dt, ctl.u_prev, ctl.c_prev),
            *self._solver_args,
            *(t.joints, t.axes, t.placements, t.inertias, t.frame_joints, t.frame_placements),
            *(self.v, self.u, self.twists, self.w_d, self.bounds, self.residuals),
            *(self.trail, self.damped, self.on_bounds, self.rates_before),
        )

    def __call__(
        self,
        kin: Kinematics,
        refs: References,
        p_prev: FloatArray,
        c_ddot_prev: FloatArray,
        eps: FloatArray,
    ) -> tuple[FloatArray, Solution]:
        """`compiled_tick`, finished by `QpSolver.finish` where its projection stops."""
        if kin is not self._kin:
            self._bind(kin)
        status, q_next, on_bounds = compiled_tick(
            kin.q, refs.packed, p_prev, c_ddot_prev, eps, self._constants
        )
        if status == DONE and self.qp is None:  # FSEM's tick, the common case, first
            kin.q = q_next  # the kernel left the rest of kin there
            return q_next, Solution(self.v)
        if status == NON_FINITE:
            kin.q = q_next
            return q_next, Solution(self.v, ok=False, message="non-finite rates")
        qp = self.qp
        assert qp is not None  # FSEM's tick is DONE or NON_FINITE
        if status == CASCADE:
            lb, ub = self.bounds
            cmd = Command(
                refs.base_index,
                refs.roles,
                self.twists.copy(),
                self.u.copy(),
                self.w_d.copy(),
                refs.priorities,
            )
            sol = qp.finish(kin, cmd, lb, ub)
            self.v[:] = sol.v  # the next tick's acceleration limits start from these rates
            return self.advance(kin, refs, sol)
        kin.q = q_next
        active = qp.limits.named(self.on_bounds[:on_bounds]) if on_bounds else []
        if status == SOLVED:
            return q_next, Solution(
                self.v, unmet=unmet_tasks(self.residuals, refs.roles), active=active
            )
        return q_next, Solution(self.v, active=active)


SOLVING = ("solve", "finish", "search")  # the methods the compiled tick does instead


def make_tick(
    robot: Robot, solver: Solver, controller: PostureController, contacts: ContactKeeper, dt: float
) -> Tick:
    """The compiled tick for wbqp's solvers, the Python one for the others (placo) and for a
    subclass of wbqp's that overrides how they solve (SOLVING), so that its methods run."""
    for base in (FsemSolver, QpSolver):
        if isinstance(solver, base) and all(
            getattr(type(solver), name) is getattr(base, name)
            for name in SOLVING
            if hasattr(base, name)
        ):
            return CompiledTick(robot, solver, controller, contacts, dt)
    return Tick(solver, controller, contacts, dt)

"""The strict-priority QP: the stack of wbqp.stack solved level by level with joint limits.

Cascade (lexicographic least squares with bounds): level k solves

    min ||A_k x - b_k||^2   s.t.  A_j x = A_j x_j*  (j < k),   lb <= x <= ub,

so a lower level never degrades a higher one; a feasible level is met exactly (A_j x = b_j),
an infeasible one in the least-squares sense, and the levels below do what they still can.
The last level (posture, A = I) makes the solution unique. Every level's problem is feasible
by construction (the level above's solution satisfies it), so when a backend fails on level
k > 0 the solution of level k - 1 is kept: it honours every higher level and the limits.

Shortcut (exact): the same hierarchy without bounds is solved first. If its solution is
inside the bounds it is the cascade's solution too (each level's bounded optimum can be no
better than the unbounded one, and that one is feasible), and no QP is needed; otherwise
the cascade's problem is solved by the active set (`qp.backend: active-set`, the default,
wbqp.solvers.active_set, compiled), or by the cascade of QPs on a backend (the reference,
`QpSolver.resolve`). When the stacked equalities have full row rank and no
singular value under SIGMA_SAFE (the common case), every level is met and the hierarchy's
solution is one projection, `wbqp.solvers.hierarchy.qp_equality_solution`; otherwise it is found by
nullspace projections level by level, damped near singularities (`wbqp.solvers.hierarchy.
damped_hierarchy`, compiled; `lexicographic_lstsq` is the same in Python, for the cascade's
damping). `wbqp.solvers.hierarchy.qp_resolution` does all that in one compiled call. With
the active set, the projection is tried only where the tick before held no bound (else the
bounds likely bind again) and was not damped (else this one likely is, and the projection
does not apply), and the active set starts from the trail of the tick before, or
from the bounds the projection crosses (`wbqp.solvers.active_set.projection_first`, the
compiled tick's policy too). Set `qp.unconstrained_first: false` to always run the active
set (or the cascade).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from wbqp.command import Command
from wbqp.kernels.linalg import singular_damping
from wbqp.kinematics import Kinematics
from wbqp.limits import JointLimits
from wbqp.robot import Robot
from wbqp.roles import N_SLOTS, SLOT_BODY, SLOT_COM, SLOT_STILL
from wbqp.solvers import Solution
from wbqp.solvers.active_set import SETTLED, bounded_hierarchy, projection_first, stages
from wbqp.solvers.backends import ACTIVE_SET, CASCADE_FALLBACK, Backend, make_backend
from wbqp.solvers.hierarchy import INSIDE, RANK_TOL, qp_resolution, qp_stack, slot_residuals
from wbqp.types import LIMBS, FloatArray, IntArray

MET = 1e-7  # a level whose residual norm is below this is met exactly


@dataclass
class Level:
    """One priority level: stacked rows A x = b, and which rows belong to which task."""

    name: str
    A: FloatArray
    b: FloatArray
    tasks: list[tuple[str, slice]] = field(default_factory=list)


def slot_label(slot: int, roles: tuple[str, ...]) -> str:
    """The name of a task slot of `qp_stack` (as `unmet_tasks` reports it)."""
    if slot < len(LIMBS):
        return f"{roles[slot]} {LIMBS[slot]}"
    if slot in (SLOT_COM, SLOT_BODY):
        return "com" if slot == SLOT_COM else "body orientation"
    return f"still {LIMBS[slot - SLOT_STILL]}"


def levels_of(
    A: FloatArray, b: FloatArray, index: IntArray, roles: tuple[str, ...], x_posture: FloatArray
) -> list[Level]:
    """The levels of a `qp_stack`, then the posture level x = x_posture."""
    ends, spans = index[:N_SLOTS], index[N_SLOTS:].reshape(N_SLOTS, 2)
    levels: list[Level] = []
    start = 0
    for end in ends:
        if end == start:
            continue
        tasks = [
            (slot_label(slot, roles), slice(s0 - start, s1 - start))
            for slot, (s0, s1) in enumerate(spans)
            if start <= s0 < s1 <= end
        ]
        tasks.sort(key=lambda task: task[1].start)
        levels.append(Level(f"level {len(levels)}", A[start:end], b[start:end], tasks))
        start = int(end)
    n = A.shape[1]
    levels.append(Level("posture", np.eye(n), x_posture, [("posture", slice(0, n))]))
    return levels


def lexicographic_lstsq(levels: list[Level], n: int) -> tuple[FloatArray, list[float]]:
    """The strict-priority least-squares solution without bounds (nullspace projections), and
    each level's damping lambda^2: `wbqp.kernels.linalg.singular_damping` of the level's smallest
    singular value in what the levels above leave free, zero away from singularities."""
    x = np.zeros(n)
    Z = np.eye(n)  # orthonormal basis of what the levels so far leave free
    damping = []
    for level in levels:
        if Z.shape[1] == 0:
            damping.append(0.0)
            continue
        M = level.A @ Z
        U, s, Vt = np.linalg.svd(M, full_matrices=True)
        rank = int(np.sum(s > RANK_TOL * max(1.0, s[0] if len(s) else 0.0)))
        lam2 = singular_damping(float(s[rank - 1])) if rank else 0.0
        damping.append(lam2)
        s = s[:rank]
        residual = level.b - level.A @ x
        x = x + Z @ (Vt[:rank].T @ ((U[:, :rank].T @ residual) * (s / (s * s + lam2))))
        Z = Z @ Vt[rank:].T
    return x, damping


class QpSolver:
    name = "qp"

    def __init__(
        self,
        robot: Robot,
        backend: str = ACTIVE_SET,
        position_limits: bool = True,
        velocity_limits: bool = True,
        acceleration_limit: float = 0.0,
        jerk_limit: float = 0.0,
        braking: float = 20.0,
        posture_gain: float = 1.0,
        unconstrained_first: bool = True,
        warm_start: bool = False,
        regularization: float = 1e-10,
        limits: JointLimits | None = None,
    ) -> None:
        """`backend`: ACTIVE_SET (wbqp.solvers.active_set; the cascade on CASCADE_FALLBACK
        where it does not settle) or the cascade's QP backend; `acceleration_limit` a_max
        [rad/s^2] (0: none), `jerk_limit` j_max [rad/s^3] (0: none), `braking` the
        deceleration before a stop [rad/s^2]; `limits` replaces the position, velocity,
        acceleration, jerk and braking settings when given."""
        self.robot = robot
        self.active_set = backend == ACTIVE_SET
        self.backend: Backend = make_backend(
            CASCADE_FALLBACK if self.active_set else backend, warm_start
        )
        self.limits = limits or JointLimits(
            robot, position_limits, velocity_limits, braking, acceleration_limit, jerk_limit
        )
        self.rates: FloatArray | None = None  # the last `solve`'s joint rates (acceleration limits)
        self.rates_before: FloatArray | None = None  # the `solve` before's (jerk limits)
        self.trail = np.zeros((stages(N_SLOTS), robot.model.nv - 6), dtype=np.int64)  # warm start
        self.damped = np.zeros(1, dtype=np.bool_)  # whether the tick before was damped
        self.posture_gain = posture_gain
        self.unconstrained_first = unconstrained_first
        self.regularization = regularization
        self.q_nominal = robot.q_nominal[7:].copy()
        self.cols, self.ncols = robot.limb_cols, robot.limb_ncols

    def solve(self, kin: Kinematics, cmd: Command, dt: float) -> Solution:
        lb, ub = self.limits.bounds(kin.q, dt, self.rates, self.rates_before)
        sol = self.finish(kin, cmd, lb, ub)
        self.rates, self.rates_before = sol.v[6:].copy(), self.rates
        return sol

    def finish(self, kin: Kinematics, cmd: Command, lb: FloatArray, ub: FloatArray) -> Solution:
        """The tick within the bounds [lb, ub] as the compiled tick does it: the hierarchy
        without them where the tick before held none and was not damped (`projection_first`),
        else the active set from the trail (`search`); else, or on a cascade backend, the
        cascade (after the hierarchy without bounds damped near singularities, which may be
        inside them)."""
        x_posture = self.posture_gain * (self.q_nominal - kin.q[7:])
        A, b, B, c1, index = self.stack(kin, cmd)
        v = np.zeros(A.shape[1] + 6)
        if self.unconstrained_first and projection_first(
            A, b, index[:N_SLOTS], B, c1, x_posture, lb, ub, self.trail, self.damped, v
        ):
            return Solution(v, active=self.limits.active(v[6:], lb, ub))
        if self.active_set:
            x, settled = self.search(A, b, index[:N_SLOTS], x_posture, lb, ub)
            if settled:
                residuals = slot_residuals(A, b, x, index)
                return Solution(
                    np.concatenate([B @ x[c1 - 6], x]),
                    unmet=unmet_tasks(residuals, cmd.roles),
                    active=self.limits.active(x, lb, ub),
                )
        self.trail[:] = 0  # the cascade leaves no warm start
        self.damped[0] = False
        if self.unconstrained_first:
            v, status, residuals = qp_resolution(A, b, B, c1, index, x_posture, lb, ub)
            if status == INSIDE:
                return Solution(
                    v,
                    unmet=unmet_tasks(residuals, cmd.roles),
                    active=self.limits.active(v[6:], lb, ub),
                )
        return self.resolve(kin, cmd, lb, ub)

    def search(
        self,
        A: FloatArray,
        b: FloatArray,
        ends: IntArray,
        x_posture: FloatArray,
        lb: FloatArray,
        ub: FloatArray,
        /,
    ) -> tuple[FloatArray, bool]:
        """The active set (`bounded_hierarchy`) warm-started from the trail, which it
        replaces (and `damped`): the joint rates, and whether it settled."""
        x, self.trail, settled, damped = bounded_hierarchy(
            A, b, ends, x_posture, lb, ub, self.trail, False, self.damped[0]
        )
        self.damped[0] = damped
        return x, settled == SETTLED

    def resolve(self, kin: Kinematics, cmd: Command, lb: FloatArray, ub: FloatArray) -> Solution:
        """The tick in Python: the hierarchy without bounds by nullspace projections, then the
        cascade if that leaves the bounds [lb, ub] (always, with unconstrained_first off)."""
        x_posture = self.posture_gain * (self.q_nominal - kin.q[7:])
        A, b, B, c1, index = self.stack(kin, cmd)
        levels = levels_of(A, b, index, cmd.roles, x_posture)
        x: FloatArray | None
        cascade = False
        x, damping = lexicographic_lstsq(levels, A.shape[1])
        if not self.unconstrained_first or np.any(x < lb - 1e-12) or np.any(x > ub + 1e-12):
            cascade = True
            x = self._cascade(levels, damping, lb, ub)
            if x is None:
                return Solution(
                    np.zeros(kin.model.nv),
                    ok=False,
                    message=f"{self.backend.name} found no solution",
                )
        np.clip(x, lb, ub, out=x)  # solver tolerance must not cross a limit
        unmet = {}
        for level in levels[:-1]:
            r = level.A @ x - level.b
            for label, rows in level.tasks:
                norm = float(np.linalg.norm(r[rows]))
                if norm > MET:
                    unmet[label] = norm
        v = np.concatenate([B @ x[c1 - 6], x])
        return Solution(v, unmet=unmet, active=self.limits.active(x, lb, ub), cascade=cascade)

    def stack(
        self, kin: Kinematics, cmd: Command
    ) -> tuple[FloatArray, FloatArray, FloatArray, IntArray, IntArray]:
        """`qp_stack` on this tick: A, b, B, c1 and the index of levels and slots."""
        assert cmd.priorities is not None
        return qp_stack(
            kin.Jf,
            kin.Jcom,
            kin.positions,
            kin.r_o,
            kin.R_o,
            self.cols,
            self.ncols,
            cmd.base_index,
            cmd.priorities,
            cmd.twists,
            cmd.com_velocity,
            cmd.body_angular_velocity,
        )

    def resolution(
        self, kin: Kinematics, cmd: Command, x_posture: FloatArray, lb: FloatArray, ub: FloatArray
    ) -> tuple[FloatArray, int, FloatArray]:
        """`wbqp.solvers.hierarchy.qp_resolution` on this tick: velocity, status, task residuals."""
        return qp_resolution(*self.stack(kin, cmd), x_posture, lb, ub)

    def _cascade(
        self, levels: list[Level], damping: list[float], lb: FloatArray, ub: FloatArray
    ) -> FloatArray | None:
        """Level k: min ||A_k x - b_k||^2 + lambda_k^2 ||x||^2 under the levels above and the
        bounds, as wbqp.solvers.active_set does (without bounds, the damping of
        `lexicographic_lstsq`'s steps)."""
        n = levels[0].A.shape[1]
        eq_A: list[FloatArray] = []
        eq_b: list[FloatArray] = []
        x: FloatArray | None = None
        for k, level in enumerate(levels):
            lam2 = damping[k] + self.regularization
            H = level.A.T @ level.A + lam2 * np.eye(n)
            g = -level.A.T @ level.b
            A = np.vstack(eq_A) if eq_A else None
            b = np.concatenate(eq_b) if eq_b else None
            solved = self.backend.solve(k, H, g, A, b, lb, ub)
            if solved is None:
                return x  # None on the first level: a real failure
            x = solved
            achieved = level.A @ x
            met = np.linalg.norm(achieved - level.b) <= MET
            eq_A.append(level.A)
            eq_b.append(level.b if met else achieved)
        return x


def unmet_tasks(residuals: FloatArray, roles: tuple[str, ...]) -> dict[str, float]:
    """Task label -> residual norm, for the task slots of `qp_resolution` over MET."""
    return {slot_label(i, roles): r for i, r in enumerate(residuals.tolist()) if r > MET}

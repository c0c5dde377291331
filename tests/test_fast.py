"""The compiled kernels against numpy and pinocchio."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from wbqp.command import build_command
from wbqp.kernels.linalg import (
    SIGMA2,
    SIGMA_SAFE,
    cholesky_into,
    cholesky_solve,
    gram,
    least_norm_solve,
    smallest_eigenvalue,
    symmetric_eigen,
    well_conditioned,
)
from wbqp.kernels.so3 import log3, log3_error
from wbqp.kinematics import Kinematics
from wbqp.limits import JointLimits
from wbqp.robot import Robot
from wbqp.roles import N_SLOTS
from wbqp.run import run
from wbqp.scenario import Scenario
from wbqp.solvers.active_set import level_projection
from wbqp.solvers.hierarchy import INSIDE, damped_hierarchy, qp_equality_solution, qp_stack
from wbqp.solvers.qp import Level, QpSolver, lexicographic_lstsq, unmet_tasks
from wbqp.taskfile import load_task

from .conftest import TASKS, random_configuration
from .oracles import StackBuilder


def test_cholesky_solve_and_the_conditioning_test() -> None:
    rng = np.random.default_rng(0)
    for n in (3, 6, 26):
        A = rng.normal(size=(n, n + 2))
        G = A @ A.T
        L = np.zeros((n, n))
        ok = cholesky_into(G, 0.0, L)
        assert ok and np.allclose(L @ L.T, G)
        B = rng.normal(size=(n, 3))
        assert np.allclose(cholesky_solve(L, B), np.linalg.solve(G, B))
        for s_min in (0.5 * SIGMA_SAFE, 0.99 * SIGMA_SAFE, 1.01 * SIGMA_SAFE, 2 * SIGMA_SAFE):
            U, _, Vt = np.linalg.svd(A, full_matrices=False)
            s = np.linspace(s_min, 1.0, n)
            J = U @ np.diag(s) @ Vt
            L, safe = well_conditioned(J @ J.T)
            assert safe == (s_min >= SIGMA_SAFE)
            assert not safe or np.allclose(L @ L.T, J @ J.T)  # the factor of G, not G - s^2 I
    assert not cholesky_into(np.diag([1.0, -1.0]), 0.0, np.zeros((2, 2)))


def test_smallest_eigenvalue_is_lapacks() -> None:
    """Against numpy's eigvalsh, clipped to [0, upper]: spectra over 30 decades, clusters
    of up to n equal or nearly equal eigenvalues at the bottom (where the step converges
    linearly and the kernel bisects), exactly singular ones, 1 x 1 to 13 x 13."""
    rng = np.random.default_rng(3)
    for case in range(4000):
        n = int(rng.integers(1, 14))
        Q = np.linalg.qr(rng.normal(size=(n, n)))[0]
        lam = np.exp(rng.uniform(-30.0, 1.0, n))
        m = int(rng.integers(1, n + 1))
        lam[:m] = lam[0] * (1.0 + (case % 2) * rng.uniform(0.0, 1e-6, m))
        if case % 5 == 0:
            lam[:m] = 0.0
        G = (Q * lam) @ Q.T
        G = 0.5 * (G + G.T)
        upper = SIGMA2 if case % 3 else 10.0
        expected = min(max(np.linalg.eigvalsh(G)[0], 0.0), upper)
        got = smallest_eigenvalue(G, upper)
        assert abs(got - expected) <= 1e-14 * max(lam.max(), upper), (case, got, expected)
    assert smallest_eigenvalue(np.diag([3.0, 1e-7, 2.0]), SIGMA2) == 1e-7
    assert smallest_eigenvalue(np.zeros((3, 3)), SIGMA2) == 0.0
    assert smallest_eigenvalue(np.eye(2), SIGMA2) == SIGMA2


def test_log3_matches_pinocchio_at_all_angles() -> None:
    rng = np.random.default_rng(1)
    for theta in (0.0, 1e-9, 1e-4, 0.5, 2.0, np.pi - 1e-3, np.pi - 1e-7, np.pi):
        axis = rng.normal(size=3)
        R = pin.exp3(axis / np.linalg.norm(axis) * theta)
        w, ref = log3(R), pin.log3(R)
        assert np.allclose(pin.exp3(w), R, atol=1e-8), theta
        if theta < np.pi - 1e-3:
            assert np.allclose(w, ref, atol=1e-9)
        B = pin.exp3(rng.normal(size=3))  # log3_error(A, B) = log3(A B^T)
        assert np.allclose(pin.exp3(log3_error(R @ B, B)), R, atol=1e-8), theta


def test_equality_solution_is_the_lexicographic_one(robot: Robot) -> None:
    """Every level met at once: the one projection equals the level-by-level solution."""
    task, _ = load_task(
        TASKS / ("stretch_arms.yaml" if robot.name == "talos" else "g1_stretch_arms.yaml")
    )
    rng = np.random.default_rng(2)
    kin = Kinematics(robot)
    scenario = Scenario(task, robot)
    refs = scenario.at(0, kin)
    for _ in range(5):
        kin.update(random_configuration(robot, rng, spread=0.1))
        cmd = build_command(refs, kin, rng.normal(0, 0.05, 3))
        x_post = rng.normal(0, 0.1, robot.model.nv - 6)
        inf = np.full(len(x_post), np.inf)
        v, status, residuals = QpSolver(robot).resolution(kin, cmd, x_post, -inf, inf)
        assert status == INSIDE and residuals.max() < 1e-9  # every task met
        stack = StackBuilder(kin, 1.0)
        levels = stack.build(cmd)
        levels[-1].b[:] = x_post
        x_ref, damping = lexicographic_lstsq(levels, stack.n)
        assert damping == [0.0] * len(levels)
        assert np.allclose(v, stack.velocity(x_ref), atol=1e-9)


def test_damped_hierarchy_is_the_lexicographic_one_near_singularities() -> None:
    """Talos stretching its arms to full reach: where the stack's smallest singular value is
    under SIGMA_SAFE the one projection declines, and the compiled damped hierarchy equals
    `lexicographic_lstsq` (damping included); the task residuals are the Python path's. On
    some of those ticks no level is damped: `level_projection` applies there, with the same
    rates."""
    task, robot = load_task(TASKS / "stretch_arms.yaml")
    rec = run(task, robot, "qp")
    kin, scenario = Kinematics(robot), Scenario(task, robot)
    solver, declined, by_levels = QpSolver(robot), 0, 0
    for k in range(len(rec.q) - 1):
        kin.update(rec.q[k])
        refs = scenario.at(k, kin)
        if not 300 <= k < 420:
            continue
        cmd = build_command(refs, kin, np.zeros(3))
        x_post = solver.q_nominal - kin.q[7:]
        A, b, _, _, index = qp_stack(
            kin.Jf, kin.Jcom, kin.positions, kin.r_o, kin.R_o, robot.limb_cols, robot.limb_ncols,
            cmd.base_index, cmd.priorities, cmd.twists, cmd.com_velocity, cmd.body_angular_velocity,
        )  # fmt: skip
        stack = StackBuilder(kin, 1.0)
        levels = stack.build(cmd)
        levels[-1].b[:] = x_post
        x_ref, _ = lexicographic_lstsq(levels, stack.n)
        x_damped, G = damped_hierarchy(A, b, index[:N_SLOTS], x_post), gram(A)
        if not qp_equality_solution(A, b, x_post, G)[1]:
            declined += 1
            x_levels, applies = level_projection(A, b, index[:N_SLOTS], x_post, G)
            if applies:  # no level damped: the same rates by the LQ factor by levels
                assert np.allclose(x_levels, x_damped, atol=1e-9)
                by_levels += 1
        assert np.allclose(x_damped, x_ref, atol=1e-9)
        inf = np.full(len(x_post), np.inf)
        v, _, residuals = solver.resolution(kin, cmd, x_post, -inf, inf)
        assert np.allclose(v, stack.velocity(x_ref), atol=1e-9)
        python = solver.resolve(kin, cmd, -inf, inf).unmet
        assert unmet_tasks(residuals, cmd.roles).keys() == python.keys()
    assert declined > 10 and by_levels > 10


def test_damped_hierarchy_damps_as_lexicographic_lstsq() -> None:
    """A second level nearly dependent on the first (singular value 1e-3 in what the first
    leaves free): both damp it by the same rule and agree; x = posture fills the rest."""
    rng = np.random.default_rng(5)
    n = 12
    A1, A2 = rng.normal(size=(4, n)), rng.normal(size=(3, n))
    A2[0] = A1[0] + 1e-3 * rng.normal(size=n) / np.sqrt(n)
    A, b = np.vstack([A1, A2]), rng.normal(size=7)
    x_post = rng.normal(size=n)
    ends = np.array([4, 4, 7, 7])  # contacts, (no balance), held, (no targets)
    levels = [Level("1", A1, b[:4]), Level("2", A2, b[4:]), Level("posture", np.eye(n), x_post)]
    x_ref, damping = lexicographic_lstsq(levels, n)
    assert damping[1] > 0.0
    assert np.allclose(damped_hierarchy(A, b, ends, x_post), x_ref, atol=1e-12)


def test_level_projection_declines_where_a_level_is_damped_or_unmet() -> None:
    """`level_projection` applies only where every level is met exactly with no singular
    value under SIGMA_SAFE, and then has the hierarchy's rates. Random stacks whose own
    smallest singular value is under SIGMA_SAFE: a second level nearly dependent on the
    first (1e-3: damped; 0.1: not), or with a row repeated and its target not (unmet)."""
    rng = np.random.default_rng(11)
    n, ends = 12, np.array([4, 4, 7, 7])
    outcomes = set()
    for trial in range(24):
        A1, A2 = rng.normal(size=(4, n)), rng.normal(size=(3, n))
        kind = trial % 3
        if kind < 2:  # row 0 of level 2 near row 0 of level 1
            A2[0] = A1[0] + (1e-3, 0.1)[kind] * rng.normal(size=n) / np.sqrt(n)
        else:  # a row of level 2 twice, with two targets
            A2[1] = A2[0]
        A, b = np.vstack([A1, A2]), rng.normal(size=7)
        x_post = rng.normal(size=n)
        levels = [Level("1", A1, b[:4]), Level("2", A2, b[4:]), Level("posture", np.eye(n), x_post)]
        x_ref, damping = lexicographic_lstsq(levels, n)
        met = all(np.linalg.norm(L.A @ x_ref - L.b) < 1e-9 for L in levels[:2])
        expected = met and max(damping) == 0.0
        x, applies = level_projection(A, b, ends, x_post, gram(A))
        assert applies == expected, (trial, damping, met)
        assert not applies or np.allclose(x, x_ref, atol=1e-9)
        outcomes.add((kind, applies))
    assert outcomes == {(0, False), (1, True), (2, False)}  # each case as it should be


def test_joint_bounds_keep_every_joint_in_range(talos: Robot) -> None:
    limits = JointLimits(talos)
    rng = np.random.default_rng(3)
    q = talos.q_nominal.copy()
    dt = 0.005
    for _ in range(300):
        lb, ub = limits.bounds(q, dt)
        assert np.all(lb <= ub)
        q[7:] += rng.uniform(lb, ub) * dt
        assert np.all(q[7:] >= limits.q_min - 1e-12) and np.all(q[7:] <= limits.q_max + 1e-12)
    for i, sign in ((0, 1.0), (3, -1.0)):  # a joint 0.5 rad past a stop may only come back,
        outside = talos.q_nominal.copy()  # at most as fast as its velocity limit allows
        outside[7 + i] = (limits.q_max if sign > 0 else limits.q_min)[i] + sign * 0.5
        lb, ub = limits.bounds(outside, dt)
        assert np.isfinite(limits.v_max[i]) and lb[i] == ub[i] == -sign * limits.v_max[i]


def test_symmetric_eigen_and_the_least_norm_solve_are_lapacks() -> None:
    """`symmetric_eigen` against LAPACK's eigh (eigenvalues to 1e-13 of the norm, V
    orthonormal, S = V diag(w) V^T) on random symmetric and rank-deficient positive
    semidefinite matrices of 1-12 rows; `least_norm_solve` equals the pseudoinverse with the
    same cut (the solution of least norm: none of it along the null directions)."""
    rng = np.random.default_rng(11)
    for trial in range(200):
        n = int(rng.integers(1, 13))
        if trial % 2:
            Y = rng.standard_normal((n, int(rng.integers(0, n + 1))))
            S = Y @ Y.T
        else:
            M = rng.standard_normal((n, n))
            S = M + M.T
        w, V = symmetric_eigen(S)
        scale = max(1.0, float(np.max(np.abs(S))))
        np.testing.assert_allclose(np.sort(w), np.linalg.eigvalsh(S), atol=1e-13 * scale)
        np.testing.assert_allclose(V.T @ V, np.eye(n), atol=1e-13)
        np.testing.assert_allclose(V @ np.diag(w) @ V.T, S, atol=1e-13 * scale)
        if trial % 2:
            r = S @ rng.standard_normal(n) + rng.standard_normal(n)
            x = least_norm_solve(S, r, 1e-10)
            np.testing.assert_allclose(x, np.linalg.pinv(S, rcond=1e-10) @ r, atol=1e-9)

"""The active set (wbqp.solvers.active_set) against the reference cascade (proxsuite at
1e-10, and daqp) on random hierarchies and on ticks recorded from the shipped tasks where
bounds bind: every level's residual to 1e-6, no bound crossed by more than 1e-9."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from wbqp.controller import Controller
from wbqp.kernels.linalg import lq_columns, reflect
from wbqp.roles import N_SLOTS
from wbqp.solvers.active_set import SETTLED, UNSURE, _lq_search, _spans, bounded_hierarchy
from wbqp.solvers.backends import make_backend
from wbqp.solvers.hierarchy import INSIDE, damped_hierarchy
from wbqp.solvers.qp import Level, QpSolver, lexicographic_lstsq
from wbqp.taskfile import load_task

from .conftest import TASKS

Problem = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
COLD = np.zeros(0, dtype=np.int64)  # no warm start


class Reference:
    """The cascade of QpSolver on a backend (proxsuite at 1e-10, or daqp), on levels given
    as arrays."""

    def __init__(self, backend: str = "proxsuite") -> None:
        self.backend = make_backend(backend)
        self.regularization = 0.0

    def levels(self, A: np.ndarray, b: np.ndarray, ends: np.ndarray, xp: np.ndarray) -> list[Level]:
        out, start = [], 0
        for end in ends:
            if end > start:
                out.append(Level(f"level {len(out)}", A[start:end], b[start:end]))
            start = int(end)
        return [*out, Level("posture", np.eye(A.shape[1]), xp)]

    def solve(self, problem: Problem) -> tuple[np.ndarray | None, list[Level], list[float]]:
        A, b, ends, xp, lb, ub = problem
        levels = self.levels(A, b, ends, xp)
        damping = lexicographic_lstsq(levels, A.shape[1])[1]
        return QpSolver._cascade(self, levels, damping, lb, ub), levels, damping  # type: ignore[arg-type]


def random_problem(rng: np.random.Generator) -> Problem:
    """Up to four levels of 1-7 rows on 4-13 rates, feasible or not (more rows than the
    rates left), sometimes rank-deficient (a repeated row), bounds around the unbounded
    solution, sometimes one exactly at it (degenerate)."""
    n = int(rng.integers(4, 14))
    sizes = rng.integers(1, 8, size=int(rng.integers(1, 5)))
    A = rng.normal(size=(int(sizes.sum()), n))
    if rng.random() < 0.3:
        A[-1] = A[0]
    b = rng.normal(size=len(A))
    ends = np.cumsum(sizes).astype(np.int64)
    xp = 0.3 * rng.normal(size=n)
    free = damped_hierarchy(A, b, ends, xp)
    width = rng.uniform(0.1, 1.0, n)
    centre = free + 0.5 * rng.normal(size=n)
    lb, ub = centre - width, centre + width
    if rng.random() < 0.3:
        i = int(rng.integers(n))
        ub[i] = free[i]
        lb[i] = min(lb[i], free[i] - 0.1)
    return A, b, ends, xp, lb, ub


def lexicographically_no_worse(x: np.ndarray, reference: np.ndarray, levels: list[Level]) -> bool:
    """Level by level from the top: x's residual equals the reference's r to 1e-6 (1 + r)
    until, if ever, it is smaller by over 1e-9 (the reference is short of that level's
    optimum, which is unique, and the levels below are no longer comparable)."""
    for level in levels:
        theirs = np.linalg.norm(level.A @ reference - level.b)
        gap = np.linalg.norm(level.A @ x - level.b) - theirs
        if gap < -1e-9:
            return True
        if gap > 1e-6 * (1.0 + theirs):
            return False
    return True


def assert_equal_to_the_cascade(problem: Problem, x: np.ndarray) -> None:
    """x within the bounds to 1e-9, and lexicographically no worse than the cascade on
    proxsuite (1e-10) and on daqp: every level's residual equal to 1e-6, unless a backend
    left a level above short of its optimum (proxsuite by its tolerance, 2e-8, which frees
    the levels below by up to 1e-5; daqp on some near-degenerate ticks)."""
    _, _, _, _, lb, ub = problem
    assert np.all(x >= lb - 1e-9) and np.all(x <= ub + 1e-9)
    compared = 0
    for backend in ("proxsuite", "daqp"):
        reference, levels, _ = Reference(backend).solve(problem)
        if reference is not None:
            assert lexicographically_no_worse(x, reference, levels), backend
            compared += 1
    assert compared


@pytest.mark.parametrize("seed", range(4))
def test_random_hierarchies_equal_the_cascade(seed: int) -> None:
    """Random problems whose levels need no damping (damped ones are near-singular: their
    optimum is ill-conditioned and the backends disagree among themselves)."""
    rng = np.random.default_rng(seed)
    checked = 0
    for _ in range(150):
        problem = random_problem(rng)
        reference, _, damping = Reference().solve(problem)
        if any(damping) or reference is None:
            continue
        x, _, status = bounded_hierarchy(*problem, COLD)
        assert status == SETTLED
        assert_equal_to_the_cascade(problem, x)
        checked += 1
    assert checked > 100


def recorded(path: Path) -> list[Problem]:
    """The problems of every tick of a task file where the shortcut left the bounds (run on
    the cascade, so that each such tick reaches `QpSolver.finish` in Python)."""
    task, robot = load_task(path)
    solver = QpSolver(robot, backend="daqp")
    ctl = Controller.of_task(task, robot, "qp", backend=solver)
    problems: list[Problem] = []
    finish = solver.finish

    def capture(kin, cmd, lb, ub):  # type: ignore[no-untyped-def]
        A, b, _, _, index = solver.stack(kin, cmd)
        xp = solver.posture_gain * (solver.q_nominal - kin.q[7:])
        if solver.resolution(kin, cmd, xp, lb, ub)[1] != INSIDE:
            problems.append((A, b, index[:N_SLOTS].copy(), xp, lb.copy(), ub.copy()))
        return finish(kin, cmd, lb, ub)

    solver.finish = capture  # type: ignore[method-assign]
    q = ctl.q0
    for _ in range(ctl.n_ticks or 0):
        q = ctl.step(q).q_next
    return problems


@pytest.mark.parametrize("name", ["hands_out_of_reach", "deep_squat"])
def test_recorded_ticks_equal_the_cascade_cold_and_warm(name: str) -> None:
    """Every third tick, cold and warm-started from the tick before's sides: both equal the
    cascade; where no level is damped (the optimum unique) they are the same rates."""
    problems = recorded(TASKS / f"{name}.yaml")
    assert len(problems) > 20
    warm = COLD
    warmed = 0
    for before, problem in zip(problems[::3], problems[1::3], strict=False):
        warm = bounded_hierarchy(*before, warm)[1]
        x, side, status = bounded_hierarchy(*problem, warm)
        cold, _, cold_status = bounded_hierarchy(*problem, COLD)
        assert status == cold_status == SETTLED
        assert_equal_to_the_cascade(problem, x)
        assert_equal_to_the_cascade(problem, cold)
        _, _, _, _, lb, ub = problem
        assert np.all(x[side < 0] == lb[side < 0]) and np.all(x[side > 0] == ub[side > 0])
        if not any(Reference().solve(problem)[2]) and np.any(warm):
            np.testing.assert_allclose(x, cold, atol=1e-9)
            warmed += 1
    assert warmed > 3


@pytest.mark.parametrize("seed", range(3))
def test_lq_columns_factorises_the_chosen_columns(seed: int) -> None:
    """A[:, cols] = L Q^T with Q orthogonal (from the reflections, both ways) and L lower
    trapezoidal, more rows than columns included; dependent rows are refused (-1)."""
    rng = np.random.default_rng(seed)
    for m, n in ((5, 9), (9, 9), (12, 7)):
        A = rng.normal(size=(m, n))
        cols = np.sort(rng.choice(n, size=n - 2, replace=False))
        L, V, beta, rank = lq_columns(A, cols)
        f = len(cols)
        assert rank == min(m, f)
        Qt = np.column_stack([reflect(V, beta, rank, np.eye(f)[:, j], True) for j in range(f)])
        Q = np.column_stack([reflect(V, beta, rank, np.eye(f)[:, j], False) for j in range(f)])
        np.testing.assert_allclose(Q @ Qt, np.eye(f), atol=1e-12)
        np.testing.assert_allclose(Q, Qt.T, atol=1e-12)
        np.testing.assert_allclose(L @ Q.T, A[:, cols], atol=1e-12)
        assert np.all(np.triu(L[:rank, :rank], 1) == 0.0) and np.all(L[:rank, rank:] == 0.0)
    A = rng.normal(size=(4, 8))
    A[2] = 2.0 * A[0] - A[1]
    assert lq_columns(A, np.arange(8))[3] == -1


def test_the_two_searches_agree() -> None:
    """The LQ search (part 1) decides most random problems, damped ones among them, and its
    rates equal the level-by-level search's (part 2) to 1e-9; it leaves the rank-deficient
    ones (a repeated row) to part 2."""
    rng = np.random.default_rng(7)
    decided = damped = 0
    for trial in range(400):
        A, b, ends, xp, lb, ub = problem = random_problem(rng)
        if trial % 2 and ends[0] > 1:  # two rows of the first level nearly parallel: damped
            A[1] = A[0] + 3e-3 * rng.normal(size=A.shape[1])
        x, _, status = _lq_search(A, b, _spans(ends), xp, lb, ub, COLD)
        if np.linalg.matrix_rank(A[: ends[-1]]) < min(ends[-1], A.shape[1]):
            assert status == UNSURE
        if status == UNSURE:
            continue
        reference, _, reference_status = bounded_hierarchy(*problem, COLD, True)
        assert status == reference_status == SETTLED
        np.testing.assert_allclose(np.clip(x, lb, ub), reference, atol=1e-9)
        decided += 1
        damped += any(Reference().solve(problem)[2])
    assert decided > 250 and damped > 10

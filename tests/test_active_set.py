"""The active set (wbqp.solvers.active_set) against the reference cascade (proxsuite at
1e-12, and daqp) on random hierarchies and on ticks recorded from the shipped tasks where
bounds bind: every level's residual to 1e-6, no bound crossed by more than 1e-9."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numba.typed import List

from wbqp.bench import bound_ticks, reach_task, recorded_calls
from wbqp.kernels.linalg import gram, gram_cholesky, level_lq, lq_by_levels
from wbqp.run import run
from wbqp.solvers.active_set import (
    SETTLED,
    UNSURE,
    _factor,
    _factor_at,
    _gram_search,
    _held_key,
    _held_multipliers,
    _jump,
    _released,
    _spans,
    _stage,
    _start,
    _unheld,
    _within,
    bounded_hierarchy,
    cold_start,
    projection_first,
    stages,
)
from wbqp.solvers.backends import Backend, ProxsuiteBackend, make_backend
from wbqp.solvers.hierarchy import damped_hierarchy, qp_equality_solution
from wbqp.solvers.qp import Level, QpSolver, lexicographic_lstsq
from wbqp.taskfile import load_task

from .conftest import TASKS

Problem = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
COLD = np.zeros((0, 0), dtype=np.int64)  # no warm start


# proxsuite's eps_abs in the reference. At the product's 1e-10, on one random hierarchy (seed
# 0's trial 17: a damped first level of two nearly parallel rows, then infeasible levels) one
# solve in ten to twenty ends with the first level's A x 1.3e-10 off, which frees the third
# level's residual by 3.8e-5, where part 1, part 2 and daqp agree to 2e-8; at 1e-12, none in 40.
REFERENCE_TOLERANCE = 1e-12


class Reference:
    """The cascade of QpSolver on a backend (proxsuite at REFERENCE_TOLERANCE, or daqp), on
    levels given as arrays."""

    def __init__(self, backend: str = "proxsuite") -> None:
        tight = backend == "proxsuite"
        self.backend: Backend = (
            ProxsuiteBackend(tolerance=REFERENCE_TOLERANCE) if tight else make_backend(backend)
        )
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


def random_problem(rng: np.random.Generator, damped: bool = False) -> Problem:
    """Up to four levels of 1-7 rows on 4-13 rates, feasible or not (more rows than the
    rates left), sometimes rank-deficient (a repeated row), bounds around the unbounded
    solution, sometimes one exactly at it (degenerate). `damped`: two rows of the first
    level nearly parallel, where it has two (its smallest singular value ~1e-3)."""
    n = int(rng.integers(4, 14))
    sizes = rng.integers(1, 8, size=int(rng.integers(1, 5)))
    A = rng.normal(size=(int(sizes.sum()), n))
    if rng.random() < 0.3:
        A[-1] = A[0]
    if damped and sizes[0] > 1:
        A[1] = A[0] + 3e-3 * rng.normal(size=n)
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


def assert_equal_to_the_cascade(problem: Problem, x: np.ndarray, daqp: bool = True) -> None:
    """x within the bounds to 1e-9, and lexicographically no worse than the cascade on
    proxsuite (1e-12) and on daqp: every level's residual equal to 1e-6, unless a backend
    left a level above short of its optimum (proxsuite by its tolerance, 2e-8, which frees
    the levels below by up to 1e-5; daqp on some near-degenerate ticks). proxsuite's answer
    is always compared; daqp's is not where it solved another problem: where it crosses a
    bound by over 1e-9 (by up to 1e-6 on some random damped ones), or where its residual
    on a damped level differs from proxsuite's by over 1e-9 (that level's optimum is
    unique; on some random damped ones, by 1e-8, which moves the levels below by 1e-6),
    nor where `daqp` is False."""
    _, _, _, _, lb, ub = problem
    assert np.all(x >= lb - 1e-9) and np.all(x <= ub + 1e-9)
    tight, levels, damping = Reference("proxsuite").solve(problem)
    assert tight is not None and np.all(tight >= lb - 1e-9) and np.all(tight <= ub + 1e-9)
    assert lexicographically_no_worse(x, tight, levels), "proxsuite"
    if not daqp:
        return
    loose = Reference("daqp").solve(problem)[0]
    if loose is None or np.any(loose < lb - 1e-9) or np.any(loose > ub + 1e-9):
        return
    for level, lam2 in zip(levels, damping, strict=True):
        theirs, tights = (np.linalg.norm(level.A @ v - level.b) for v in (loose, tight))
        if lam2 > 0.0 and abs(theirs - tights) > 1e-9 * (1.0 + tights):
            return
    assert lexicographically_no_worse(x, loose, levels), "daqp"


def solve(
    problem: Problem, warm: np.ndarray, level_by_level: bool = False
) -> tuple[np.ndarray, np.ndarray, int, bool]:
    """`bounded_hierarchy` with every argument, the form the tick and the controller's
    warm-up call (each form of the call compiles a wrapper of its own)."""
    return bounded_hierarchy(*problem, warm, level_by_level, False)


def assert_rates_of_part_2(problem: Problem, warm: np.ndarray, x: np.ndarray) -> None:
    """x equals part 2's rates (`bounded_hierarchy` level by level) to 1e-7 of its size:
    residuals alone can miss a rate off along a row that nearly depends on the others."""
    by_levels = solve(problem, warm, True)[0]
    np.testing.assert_allclose(x, by_levels, atol=1e-7 * (1.0 + np.max(np.abs(x))))


@pytest.mark.parametrize("seed", range(4))
def test_random_hierarchies_equal_the_cascade(seed: int) -> None:
    """Random problems, half of them damped, cold and warm-started from a random trail (a
    random side at the end of each stage)."""
    rng = np.random.default_rng(seed)
    checked = damped = 0
    for trial in range(150):
        problem = random_problem(rng, damped=trial % 2 == 1)
        reference, _, damping = Reference().solve(problem)
        if reference is None:
            continue
        x, _, status, _ = solve(problem, COLD)
        warm = rng.integers(-1, 2, size=(stages(len(problem[2])), len(x)))
        x_warm, _, warm_status, _ = solve(problem, warm)
        assert status == warm_status == SETTLED
        assert_equal_to_the_cascade(problem, x)
        assert_equal_to_the_cascade(problem, x_warm)
        checked += 1
        damped += any(damping)
    assert checked > 100 and damped > 30


def test_fixed_rates_stay_fixed_and_the_search_settles() -> None:
    """Random problems with one to three rates fixed (lb = ub, as a joint past its stop or an
    acceleration window at one makes), 0.3 from the unbounded solution: both searches
    settle, cold and warm, with those rates on their value, equal to the cascade."""
    rng = np.random.default_rng(17)
    checked = 0
    for trial in range(120):
        A, b, ends, xp, lb, ub = random_problem(rng, damped=trial % 2 == 1)
        free = damped_hierarchy(A, b, ends, xp)
        fixed = rng.choice(len(xp), size=int(rng.integers(1, 4)), replace=False)
        lb[fixed] = ub[fixed] = free[fixed] + rng.choice([-1.0, 1.0], len(fixed)) * 0.3
        problem = (A, b, ends, xp, lb, ub)
        if Reference().solve(problem)[0] is None:
            continue
        warm = rng.integers(-1, 2, size=(stages(len(ends)), len(xp)))
        for start in (COLD, warm):
            for by_levels in (False, True):
                x, _, status, _ = solve(problem, start, by_levels)
                assert status == SETTLED and np.array_equal(x[fixed], lb[fixed])
                assert_equal_to_the_cascade(problem, x)
        checked += 1
    assert checked > 100


@pytest.mark.parametrize("name", ["hands_out_of_reach", "deep_squat"])
def test_recorded_ticks_equal_the_cascade_cold_and_warm(name: str) -> None:
    """Every third of the compiled tick's calls, from its warm start and cold: both equal
    the cascade, and they are the same rates, damped ticks included (a damped level's
    optimum is unique, wherever the search starts), and part 2's to
    1e-7 of their size (the residuals alone can miss a rate off along a row that nearly
    depends on the others)."""
    calls = bound_ticks(TASKS / f"{name}.yaml")
    assert len(calls) > 20
    warmed = damped = 0
    for problem, warm in calls[1::3]:
        x, trail, status, _ = solve(problem, warm)
        cold, _, cold_status, _ = solve(problem, COLD)
        assert status == cold_status == SETTLED
        assert_equal_to_the_cascade(problem, x)
        assert_equal_to_the_cascade(problem, cold)
        assert_rates_of_part_2(problem, warm, x)
        _, _, _, _, lb, ub = problem
        side = trail[-1]
        assert np.all(x[side < 0] == lb[side < 0]) and np.all(x[side > 0] == ub[side > 0])
        if np.any(warm):
            np.testing.assert_allclose(x, cold, atol=1e-9)
            warmed += 1
            damped += any(Reference().solve(problem)[2])
    assert warmed > 3 and (damped > 0 or name == "deep_squat")


def test_the_search_starts_inside_a_window_that_excludes_0() -> None:
    """`_start`: a rate the warm start holds starts on that bound; another at 0 where its
    bounds allow, else midway between them and free (an acceleration window); a fixed
    rate (lb = ub) on its bound."""
    lb = np.array([-1.0, 0.2, -0.9, -1.0, 0.5, -0.3, 0.0])
    ub = np.array([1.0, 0.6, -0.1, 1.0, 0.5, -0.3, 1.0])
    warm = np.array([1, 0, 0, -1, 0, 0, 0])
    x, side = _start(lb, ub, warm)
    np.testing.assert_array_equal(x, [1.0, 0.4, -0.5, -1.0, 0.5, -0.3, 0.0])
    np.testing.assert_array_equal(side, [1, 0, 0, -1, -1, 1, 0])
    x, side = _start(lb, ub, np.zeros(0, dtype=np.int64))
    np.testing.assert_array_equal(x, [0.0, 0.4, -0.5, 0.0, 0.5, -0.3, 0.0])
    np.testing.assert_array_equal(side, [0, 0, 0, 0, -1, 1, 0])


def test_acceleration_windows_stay_in_the_gram_search() -> None:
    """The hands out of reach with limits.acceleration 20 and braking 2 rad/s^2 (the limits
    that keep the ZMP on p_d): most rates' windows exclude 0 there. Started inside them,
    not on their bounds (where the contacts' levels lose rank on the free rates), every
    call settles in the Gram search, none left to part 2's SVDs; every third equals the
    cascade and part 2's rates to 1e-7 of their size."""
    calls = bound_ticks(TASKS / "hands_out_of_reach.yaml", 20.0, 2.0)
    excluding = 0
    for j, (problem, warm) in enumerate(calls):
        A, b, ends, xp, lb, ub = problem
        excluding += int(np.sum((lb > 0.0) | (ub < 0.0)))
        trail = np.zeros((stages(len(ends)), len(xp)), dtype=np.int64)
        x, _, status, _ = _gram_search(A, b, _spans(ends), xp, lb, ub, warm, trail, False)
        assert status == SETTLED
        if j % 3 == 0:
            x = np.clip(x, lb, ub)
            assert_equal_to_the_cascade(problem, x)
            assert_rates_of_part_2(problem, warm, x)
    assert len(calls) > 200 and excluding > 5 * len(calls)


UNSEEN_REACHES = {  # drawn at random (bench/random_reaches.py), no code tuned on them
    "reach_17": ([0.68, 0.01, 0.32], [0.48, -0.04, 0.13], True),
    "reach_10": ([0.613, 0.159, 0.316], [0.527, 0.084, 0.179], False),
}


def pivot_unclear(A: np.ndarray, side: np.ndarray, spans: np.ndarray) -> bool:
    """Whether `gram_cholesky` of the free rates' Gram matrix at `side` cannot call a pivot."""
    AF = np.ascontiguousarray(A[:, side == 0])
    return bool(gram_cholesky(AF @ AF.T, AF.shape[1], spans)[2] < 0)


@pytest.mark.parametrize("name", sorted(UNSEEN_REACHES))
def test_an_unseen_reach_settles_in_the_gram_search_and_equals_part_2(
    name: str, tmp_path: Path
) -> None:
    """Reaches drawn at random: an arm stretched near its singularity, damped levels (whose
    damping pulls towards 0, outside many acceleration windows, with limits), and factors
    whose Gram matrix cannot call a pivot (a hand's row within 1e-6 of depending on the
    others on the free rates), there factored by reflections (`level_lq`). Every call
    settles in the Gram search, with the rates of part 2's SVDs to 1e-7: on reach_10's
    call 97 a damped level's row off the others by 2e-7 of its norm was dropped by the
    Gram's cut, 0.039 rad/s from the exact cascade, each residual the same to 1e-8. The
    calls with such a factor and every fifth other equal the cascade on proxsuite, warm
    and cold. (daqp is not compared: on some of these calls it stops 5e-11 short of a
    level's optimum, under what the comparison can tell, which frees the posture level.)"""
    left, right, limited = UNSEEN_REACHES[name]
    task = tmp_path / f"{name}.yaml"
    task.write_text(reach_task(name, np.array(left), np.array(right), limited))
    calls = bound_ticks(task)  # (the task file's limits)
    windows = any(np.any(p[4] > 0.0) or np.any(p[5] < 0.0) for p, _ in calls)
    assert windows == limited  # (only acceleration limits make a window that excludes 0)
    unclear = damped = 0
    for j, (problem, warm) in enumerate(calls):
        A, b, ends, xp, lb, ub = problem
        spans = _spans(ends)
        trail = np.zeros((stages(len(ends)), len(xp)), dtype=np.int64)
        x, final, status, _ = _gram_search(A, b, spans, xp, lb, ub, warm, trail, False)
        assert status == SETTLED
        np.testing.assert_array_equal(trail[-1], final)  # (the next tick's warm start)
        by_levels, _, by_levels_status, _ = solve(problem, warm, True)
        assert by_levels_status == SETTLED
        np.testing.assert_allclose(np.clip(x, lb, ub), by_levels, atol=1e-7)
        hard = any(pivot_unclear(A, side, spans) for side in [*warm[-1:], final])
        if hard or j % 5 == 0:
            cold, _, cold_status, _ = solve(problem, COLD)
            assert cold_status == SETTLED
            np.testing.assert_allclose(np.clip(x, lb, ub), cold, atol=1e-7)
            assert_equal_to_the_cascade(problem, cold, daqp=False)
            unclear += hard
            damped += any(Reference().solve(problem)[2])
    assert len(calls) > 200 and unclear > 0 and damped > 10


@pytest.mark.parametrize("name", ["hands_out_of_reach", "deep_squat"])
def test_the_recorded_calls_start_where_the_compiled_tick_starts(name: str) -> None:
    """`bound_ticks`' warm starts are the compiled tick's (`projection_first`): each the trail
    the call before left (the bounds held since), or, after a tick the projection ended,
    `cold_start`'s from the projection, or none where the hierarchy is damped."""
    calls = bound_ticks(TASKS / f"{name}.yaml")
    chained = cold = none = 0
    left = COLD
    for problem, warm in calls:
        A, b, _, xp, lb, ub = problem
        x_free, exact = qp_equality_solution(A, b, xp, gram(A))
        if len(left) and np.array_equal(warm, left):
            chained += 1
        elif exact:
            start = np.zeros_like(warm)
            cold_start(x_free, lb, ub, start)
            assert np.array_equal(warm, start)
            cold += 1
        else:
            assert not np.any(warm)
            none += 1
        left = solve(problem, warm)[1]
    assert chained > 20 and cold > 0 and chained + cold + none == len(calls)


def test_the_recorded_calls_carry_the_ticks_of_the_run() -> None:
    """`recorded_calls`' tick of each call is the run's sample it leads to: every tick whose
    solution holds a bound (`RunRecord.active_bounds`) made a call, each tick at most one,
    and the first call's tick is the first with a bound held."""
    task, robot = load_task(TASKS / "hands_out_of_reach.yaml")
    rec = run(task, robot, "qp")
    calls, ticks = recorded_calls(TASKS / "hands_out_of_reach.yaml")
    bound = np.flatnonzero(rec.active_bounds > 0)
    assert len(ticks) == len(calls) and np.all(np.diff(ticks) > 0)
    assert set(bound.tolist()) <= set(ticks) and ticks[0] == bound[0] > 100


def assert_lq_factor(
    J: np.ndarray, L: np.ndarray, rows: np.ndarray, rank: int, orthonormal: float = 1e-10
) -> None:
    """J = L Q^T on the pivots, Q orthonormal to `orthonormal` (Q = J_P^T L_P^-T: to EPS over
    the smallest pivot's share of its row), L_P lower triangular with a positive diagonal."""
    Q = np.linalg.solve(L[rows, :rank], J[rows]).T  # J[rows] = L[rows, :rank] Q^T
    np.testing.assert_allclose(Q.T @ Q, np.eye(rank), atol=orthonormal)
    np.testing.assert_allclose(L[:, :rank] @ Q.T, J, atol=1e-10)
    assert np.all(np.triu(L[rows, :rank], 1) == 0.0) and np.all(np.diag(L[rows, :rank]) > 0.0)


@pytest.mark.parametrize("seed", range(3))
def test_gram_cholesky_and_level_lq_are_the_lq_factor(seed: int) -> None:
    """gram_cholesky(J J^T) and level_lq(J) are J's LQ factor (J = L Q^T, Q orthonormal),
    pivoting within blocks of rows, the same one where both call every pivot. A row off
    the others by s of its norm: the Gram matrix calls it a pivot above s = 1e-6 and
    refuses it below (-1: its rounding cannot tell a small pivot from none); reflections
    call it one above 1e-8, none under 1e-10 (the SVD's rank), and refuse it between."""
    rng = np.random.default_rng(seed)
    for m, f in ((5, 9), (9, 9), (12, 7), (24, 26)):
        J = rng.normal(size=(m, f))
        spans = np.array([[0, 3], [3, m]])
        L, rows, rank = gram_cholesky(J @ J.T, f, spans)
        assert rank == min(m, f)
        assert_lq_factor(J, L, rows, rank)
        assert np.all(rows[:3] < 3) and np.all(rows[3:] >= 3)  # each block's pivots in turn
        by_reflections = level_lq(J, spans)
        assert by_reflections[2] == rank and np.array_equal(by_reflections[1], rows)
        np.testing.assert_allclose(by_reflections[0], L, atol=1e-12)
    J = rng.normal(size=(5, 8))
    J[2] = 2.0 * J[0] - J[1]
    spans = np.array([[0, 5]])
    others = J[[0, 1, 3, 4]]
    u = rng.normal(size=8)
    u -= others.T @ np.linalg.lstsq(others.T, u, rcond=None)[0]
    u *= np.linalg.norm(J[2]) / np.linalg.norm(u)
    for s, gram_rank, lq_rank in (
        (0.0, -1, 4),
        (1e-11, -1, 4),
        (1e-9, -1, -1),
        (1e-7, -1, 5),
        (1e-5, 5, 5),
    ):
        K = J.copy()
        K[2] += s * u
        assert gram_cholesky(K @ K.T, 8, spans)[2] == gram_rank
        L, rows, rank = level_lq(K, spans)
        assert rank == lq_rank
        if rank == 4:
            assert 2 not in rows
            np.testing.assert_allclose(
                L[:, :4] @ np.linalg.solve(L[rows, :4], K[rows]), K, atol=1e-10
            )
        elif rank == 5:
            assert_lq_factor(K, L, rows, rank, 1e-15 / s)
        assert lq_by_levels(K, K @ K.T, 8, spans)[2] == (gram_rank if gram_rank > 0 else lq_rank)


def made(A: np.ndarray, side: np.ndarray, spans: np.ndarray) -> tuple[List, List]:
    """`_factor_at`'s lists of the factors made and of their keys, with the one at `side`."""
    factors, keys = List(), List()
    factors.append((side.copy(), *_factor(A, side, spans, len(spans))))
    keys.append((_held_key(side), len(spans)))
    return factors, keys


@pytest.mark.parametrize("seed", range(3))
def test_part_2_keeps_d_through_blocks_and_releases(seed: int) -> None:
    """Part 2's D = Z N (N the nullspace of Z's rows W), kept from step to step: a rate that
    joins W takes its row out of D by one reflection, one that leaves adds the direction
    it frees (`_released`). Either way D is orthonormal, zero on W's rows, and spans what
    a D made anew from Z and W spans."""
    rng = np.random.default_rng(seed)
    n, d = 12, 9
    Z = np.linalg.qr(rng.normal(size=(n, d)))[0]  # orthonormal columns, as the chain's
    side = np.zeros(n, dtype=np.int64)
    side[rng.choice(n, size=4, replace=False)] = 1
    D = _within(Z, np.ascontiguousarray(Z[side != 0]))
    for _ in range(6):
        held, free = np.flatnonzero(side != 0), np.flatnonzero(side == 0)
        if rng.random() < 0.5 and len(held) > 1:
            i = int(rng.choice(held))
            side[i] = 0
            D, kept = _released(Z, D, side, i)
            assert kept
        else:
            i = int(rng.choice(free))
            side[i] = -1
            D = _within(D, np.ascontiguousarray(D[i : i + 1]))
        anew = _within(Z, np.ascontiguousarray(Z[side != 0]))
        assert D.shape == anew.shape
        np.testing.assert_allclose(D.T @ D, np.eye(D.shape[1]), atol=1e-12)
        np.testing.assert_allclose(D[side != 0], 0.0, atol=1e-12)
        np.testing.assert_allclose(D @ D.T, anew @ anew.T, atol=1e-12)  # the same span


def test_a_factor_is_made_once_for_each_set_of_held_rates() -> None:
    """`_factor_at` makes `_factor`'s factor at a W the first time and returns that one
    (the same arrays) the next, also where the same rates are held on their other bounds
    (F is the same); the entry for no rate held (`_unheld`, from all the columns' Gram
    matrix) is that factor too."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        A, _, ends, _, _, _ = random_problem(rng)
        n, spans = A.shape[1], _spans(ends)
        start = np.where(rng.random(n) < 0.3, -1, 0)
        factors, keys = made(A, start, spans)
        side = np.where(rng.random(n) < 0.3, 1, 0)
        levels = len(spans)
        first = _factor_at(A, side, spans, factors, keys, levels)
        again = _factor_at(A, side.copy(), spans, factors, keys, levels)
        fresh = _factor(A, side, spans, levels)
        # each held rate on its other bound:
        flipped = _factor_at(A, -side, spans, factors, keys, levels)
        assert len(factors) == (1 if np.array_equal(side != 0, start != 0) else 2)
        for other in (again, flipped):
            assert all(
                np.shares_memory(u, v) for u, v in zip(first[:5], other[:5], strict=True) if u.size
            )
        for u, v in zip(first, fresh, strict=True):
            np.testing.assert_array_equal(u, v)
        free, _, AF, L, rows, rank = _factor(A, np.zeros(n, dtype=np.int64), spans, levels)
        unheld = _unheld(A, *lq_by_levels(A, A @ A.T, n, spans))
        assert np.all(unheld[0] == 0) and np.array_equal(unheld[1], free) and len(unheld[2]) == 0
        np.testing.assert_array_equal(unheld[3], AF)
        assert unheld[6] == rank and np.array_equal(unheld[5], rows)
        np.testing.assert_allclose(unheld[4], L, atol=1e-12)


def test_held_rates_with_the_same_key_get_their_own_factors() -> None:
    """`_held_key` is bit i % 64 of each held rate: past 64 rates two sets of held rates
    can share it (rate 1 held, or rate 65), and `_factor_at` then compares their sides, so
    that each gets its own factor (not the other's, with its other free columns)."""
    rng = np.random.default_rng(5)
    n = 70
    A = rng.normal(size=(6, n))
    spans = _spans(np.array([3, 6]))
    one, other = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
    one[1], other[65] = -1, 1
    assert _held_key(one) == _held_key(other) and _held_key(one) != _held_key(0 * one)
    factors, keys = made(A, one, spans)
    free = _factor_at(A, other, spans, factors, keys, 2)[0]
    assert len(factors) == 2 and 1 in free and 65 not in free
    np.testing.assert_array_equal(free, _factor(A, other, spans, 2)[0])
    assert 65 in _factor_at(A, one, spans, factors, keys, 2)[0] and len(factors) == 2


def test_a_factor_of_the_levels_a_stage_reads_is_the_whole_factor_there() -> None:
    """`_factor` of the first k levels (what a stage at level k reads): the whole factor's
    pivots on those levels' rows, in its order, and its L there; `_factor_at` returns it
    where k levels or fewer are asked, and makes the whole one where more are."""
    rng = np.random.default_rng(13)
    partial = 0
    for _ in range(60):
        A, _, ends, _, _, _ = random_problem(rng)
        n, spans = A.shape[1], _spans(ends)
        levels = len(spans)
        side = np.where(rng.random(n) < 0.3, -1, 0)
        whole = _factor(A, side, spans, levels)
        if whole[5] < 0:
            continue
        for k in range(levels + 1):
            top = spans[k - 1, 1] if k else 0
            free, held, AF, L, rows, rank = _factor(A, side, spans, k)
            for u, v in zip((free, held, AF), whole[:3], strict=True):
                np.testing.assert_array_equal(u, v)
            assert L.shape == (top, top) and rank == np.count_nonzero(whole[4] < top)
            np.testing.assert_array_equal(rows, whole[4][:rank])
            np.testing.assert_allclose(L[:, :rank], whole[3][:top, :rank], atol=1e-12)
            partial += 0 < k < levels
        if not np.any(side):
            continue
        factors, keys = made(A, np.zeros(n, dtype=np.int64), spans)
        first = _factor_at(A, side, spans, factors, keys, 1)
        assert np.shares_memory(_factor_at(A, side, spans, factors, keys, 1)[3], first[3])
        assert len(factors) == 2
        more = _factor_at(A, side, spans, factors, keys, levels)
        assert len(factors) == (2 if levels == 1 else 3)
        np.testing.assert_array_equal(more[3], whole[3])
        assert np.shares_memory(_factor_at(A, side, spans, factors, keys, levels)[3], more[3])
    assert partial > 20


def test_the_held_multipliers_are_the_kkt_ones_above_rows_unique_or_not() -> None:
    """`_held_multipliers` at any x: mu (signed by each rate's side) with Z^T g = Z_W^T mu in
    least squares, Z an orthonormal basis of what the rows above leave free (by the SVD), g
    the stage's gradient (3 rates of 12 held, 7 rows: mu is unique). Both of its ways: every
    row above a pivot on the free rates (c = s, nu from the triangle), and two rows above
    equal there (c < s: they differ only on a held rate), where nu is not unique and
    P = Z Z^T gives mu (that rate's is not unique either, its unit row being in the rows
    above's span: the least-norm one, 0)."""
    rng = np.random.default_rng(23)
    ways = set()
    for trial in range(80):
        n, c_less = 12, trial % 2 == 1
        A = rng.normal(size=(7, n))
        chosen = rng.choice(n, size=3, replace=False)
        if c_less:
            A[1] = A[0]
            A[1, chosen[0]] += 1.0  # independent on all columns, equal on the free ones
        b, x, target = rng.normal(size=7), rng.normal(size=n), rng.normal(size=n)
        spans = _spans(np.array([3, 5, 7]))  # levels of 3, 2 and 2 rows
        side = np.zeros(n, dtype=np.int64)
        side[chosen] = rng.choice([-1, 1], size=3)
        L0, rows0, _ = lq_by_levels(A, gram(A), n, spans)
        for k in (1, 2, 3):  # the levels below the first, then the posture level
            free, held, AF, L, rows, _ = _factor(A, side, spans, min(k + 1, 3))
            stage = _stage(rows, spans, k, 7)
            s, e, c, _, norm = stage
            lam2 = 0.0 if norm or trial % 4 < 2 else 0.05
            mu, _ = _held_multipliers(
                A, b, AF, L, rows, L0, rows0, free, held, side, x, stage, lam2, target
            )
            g = x - target if norm else A[s:e].T @ (A[s:e] @ x - b[s:e]) + lam2 * x
            _, sv, Vt = np.linalg.svd(A[:s])
            Z = Vt[np.count_nonzero(sv > 1e-10) :].T
            expected = np.linalg.lstsq(Z[held].T, Z.T @ g, rcond=1e-10)[0] * side[held]
            np.testing.assert_allclose(mu, expected, atol=1e-9 * (1.0 + np.abs(g).max()))
            ways.add(c == s)
    assert ways == {True, False}


def test_a_jump_refused_before_its_factor_would_be_refused_after_it() -> None:
    """`_jump`'s shortcut: a guess that leaves fewer free rates than the rows above have
    pivots (some held rates freed, or none) is refused without a factor; with the factor
    (c = 0: no shortcut) the same guess is refused too, its rows above not coming back.
    Any other guess is tried as without the shortcut."""
    rng = np.random.default_rng(7)
    shortcut = tried = 0
    for _ in range(300):
        A, b, ends, xp, lb, ub = random_problem(rng)
        n, spans = A.shape[1], _spans(ends)
        side = np.zeros(n, dtype=np.int64)
        side[rng.random(n) < 0.2] = -1
        x = rng.uniform(lb, ub)
        x[side < 0] = lb[side < 0]
        free, _, _, _, rows, rank = _factor(A, side, spans, len(spans))
        if rank < 0:
            continue
        k = len(spans)  # the posture level: every row above
        c = _stage(rows, spans, k, A.shape[0])[2]
        guess = side.copy()
        guess[rng.permutation(free)[: int(rng.integers(1, len(free) // 2 + 2))]] = 1
        held = np.flatnonzero(side)
        if len(held) and rng.random() < 0.5:
            guess[rng.choice(held)] = 0  # one freed
        args = (A, b, spans, k, 0.0, xp, x, side, lb >= ub, lb, ub, guess)
        quick, factored = (
            _jump(*args, c, *made(A, side, spans)),
            _jump(*args, 0, *made(A, side, spans)),
        )
        if np.sum(guess == 0) < c:
            assert not quick[0] and quick[-1] == -1  # no factor made
            assert not factored[0] and factored[-1] >= 0
            shortcut += 1
        else:
            assert quick[0] == factored[0] and np.array_equal(quick[1], factored[1])
            tried += 1
    assert shortcut > 50 and tried > 50


def test_the_two_searches_agree() -> None:
    """The Gram search (part 1) decides most random problems, damped ones among them, and its
    rates equal the level-by-level search's (part 2): to 1e-9 where no level is damped,
    to the conditioning where one is; both say whether one is, as the cascade's damping
    does; it leaves the rank-deficient ones (a repeated row) to part 2."""
    rng = np.random.default_rng(7)
    decided = damped = 0
    for trial in range(400):
        A, b, ends, xp, lb, ub = problem = random_problem(rng, damped=trial % 2 == 1)
        trail = np.zeros((stages(len(ends)), len(xp)), dtype=np.int64)
        x, _, status, damps = _gram_search(A, b, _spans(ends), xp, lb, ub, COLD, trail, False)
        if np.linalg.matrix_rank(A[: ends[-1]]) < min(ends[-1], A.shape[1]):
            assert status == UNSURE
        if status == UNSURE:
            continue
        reference, _, reference_status, reference_damps = solve(problem, COLD, True)
        assert status == reference_status == SETTLED
        x = np.clip(x, lb, ub)
        _, levels, damping = Reference().solve(problem)
        assert damps == reference_damps == any(damping)  # (the next tick's projection skipped)
        if any(damping):  # near-singular: the rates to 1e-7, each level's residual to 1e-6
            np.testing.assert_allclose(x, reference, atol=1e-7 * (1.0 + np.max(np.abs(x))))
            for level in levels:
                r = np.linalg.norm(level.A @ reference - level.b)
                assert abs(np.linalg.norm(level.A @ x - level.b) - r) <= 1e-6 * (1.0 + r)
            damped += 1
        else:
            np.testing.assert_allclose(x, reference, atol=1e-9)
        decided += 1
    assert decided > 250 and damped > 100


@pytest.mark.parametrize("name", ["hands_out_of_reach", "deep_squat"])
def test_a_cold_start_from_the_crossed_bounds_changes_nothing_but_the_path(name: str) -> None:
    """`cold_start` (the compiled tick's warm start after a tick without bounds): every
    stage's row holds the bounds the hierarchy without bounds crosses, and the search from
    it ends where the one from nowhere does, on every recorded tick where that hierarchy is
    one projection."""
    seen = 0
    for problem, _ in bound_ticks(TASKS / f"{name}.yaml"):
        A, b, ends, xp, lb, ub = problem
        x_free, exact = qp_equality_solution(A, b, xp, gram(A))
        if not exact or np.all((lb <= x_free) & (x_free <= ub)):  # (a tick after bounds)
            continue
        trail = np.zeros((stages(len(ends)), len(xp)), dtype=np.int64)
        cold_start(x_free, lb, ub, trail)
        crossed = np.where(x_free < lb, -1, 0) + np.where(x_free > ub, 1, 0)
        assert np.all(trail == crossed) and np.any(crossed)
        x, _, status, _ = solve(problem, trail)
        cold, _, cold_status, _ = solve(problem, COLD)
        assert status == cold_status == SETTLED
        np.testing.assert_allclose(x, cold, atol=1e-9)
        seen += 1
    assert seen > 10


def test_the_projection_is_not_tried_after_a_damped_tick() -> None:
    """`projection_first`: on a stack the projection solves inside the bounds, it does so,
    zeroes the trail and fills v, unless the tick before was damped (`damped[0]`, from
    `bounded_hierarchy`): then it tries nothing and leaves trail and v as they were, for
    the active set, which gives the same rates."""
    rng = np.random.default_rng(11)
    n = 10
    A, b, xp = rng.normal(size=(6, n)), rng.normal(size=6), rng.normal(size=n)
    ends = np.array([3, 6])
    lb, ub = np.full(n, -1e3), np.full(n, 1e3)
    B, c1 = np.zeros((6, 0)), np.zeros(0, dtype=np.int64)
    x, trail, status, damped = solve((A, b, ends, xp, lb, ub), COLD)
    assert status == SETTLED and not damped
    for before in (False, True):
        kept = trail.copy()
        kept[1, 0] = 1  # a stage's row that holds a bound, the last one none
        v = np.full(n + 6, np.nan)
        done = projection_first(A, b, ends, B, c1, xp, lb, ub, kept, np.array([before]), v)
        assert done is not before
        if before:
            assert np.isnan(v).all() and kept[1, 0] == 1
        else:
            np.testing.assert_allclose(v[6:], x, atol=1e-9)
            assert not np.any(kept)


def test_a_projection_past_a_bound_is_left_to_the_active_set() -> None:
    """`projection_first` keeps the projection only where it is inside the bounds to 1e-12
    (`bounded_velocity`): one rate 1e-13 past either bound is kept, put on it; 1e-8 or 1e-5
    past, it is left to the active set, which holds the rate there and still meets the first
    level exactly (clipping the projection there would leave that level off)."""
    rng = np.random.default_rng(13)
    n = 10
    A, b, xp = rng.normal(size=(6, n)), rng.normal(size=6), rng.normal(size=n)
    ends = np.array([3, 6])
    B, c1 = np.zeros((6, 0)), np.zeros(0, dtype=np.int64)
    wide = np.full(n, 1e3)
    x0 = solve((A, b, ends, xp, -wide, wide), COLD)[0]
    for i, side in ((2, 1), (7, -1)):
        for past in (1e-13, 1e-8, 1e-5):
            lb, ub = -wide.copy(), wide.copy()
            (ub if side > 0 else lb)[i] = x0[i] - side * past
            trail = np.zeros((stages(len(ends)), n), dtype=np.int64)
            v = np.zeros(n + 6)
            done = projection_first(A, b, ends, B, c1, xp, lb, ub, trail, np.array([False]), v)
            assert done == (past < 1e-12), (i, side, past)
            x = v[6:] if done else solve((A, b, ends, xp, lb, ub), trail)[0]
            assert x[i] == (ub[i] if side > 0 else lb[i])
            if not done:
                assert trail[-1, i] == side  # the cold start holds the rate it crossed
                assert np.abs(A[:3] @ x - b[:3]).max() < 1e-11


def test_the_tick_after_a_damped_one_gets_the_same_rates_bit_for_bit() -> None:
    """`was_damped` (the dampings computed at once, not after the tests that no level is
    damped) changes nothing but the path: the same rates, trail, status and damping, bit
    for bit, on damped and undamped problems warm-started where their bounds are held."""
    rng = np.random.default_rng(5)
    damped = undamped = 0
    for j in range(300):
        problem = random_problem(rng, damped=j % 2 == 0)
        warm = solve(problem, COLD)[1]
        if not np.any(warm[-1]):  # (no rate held at the start: no test to skip)
            continue
        first = solve(problem, warm)
        after = bounded_hierarchy(*problem, warm, False, True)
        assert first[2] == after[2] and first[3] == after[3]
        assert np.array_equal(first[0], after[0]) and np.array_equal(first[1], after[1])
        damped += first[3]
        undamped += not first[3]
    assert damped > 20 and undamped > 20


def test_a_damped_level_below_a_free_one_is_damped_towards_zero() -> None:
    """A first level with freedom left, then a damped one (two rows nearly parallel). With
    bounds that bind, both searches equal the cascade on proxsuite (which damps towards
    x = 0), level by level to 1e-6. With bounds that do not, both are the nullspace
    projections' (`damped_hierarchy`, which damps the level's step from the level above's
    least-norm optimum) to 1e-9: the same damping without bounds."""
    rng = np.random.default_rng(11)
    checked = 0
    for _ in range(60):
        n, m0, m1 = int(rng.integers(6, 12)), int(rng.integers(1, 4)), int(rng.integers(2, 4))
        A = rng.normal(size=(m0 + m1, n))
        A[m0 + 1] = A[m0] + 3e-3 * rng.normal(size=n)
        b, ends, xp = rng.normal(size=m0 + m1), np.array([m0, m0 + m1]), 0.3 * rng.normal(size=n)
        free = damped_hierarchy(A, b, ends, xp)
        centre, width = 0.5 * free, rng.uniform(0.05, 0.5, n)
        lb, ub = np.minimum(centre - width, -0.01), np.maximum(centre + width, 0.01)  # 0 inside
        problem = (A, b, ends, xp, lb, ub)
        reference, levels, damping = Reference().solve(problem)
        if reference is None or not np.all(np.isfinite(reference)):
            continue
        assert damping[1] > 0.0
        wide = (A, b, ends, xp, free - 1.0, free + 1.0)
        for level_by_level in (False, True):
            x, _, status, _ = solve(problem, COLD, level_by_level)
            assert status == SETTLED
            assert lexicographically_no_worse(x, reference, levels)
            x, _, status, _ = solve(wide, COLD, level_by_level)
            assert status == SETTLED
            np.testing.assert_allclose(x, free, atol=1e-9)
        checked += 1
    assert checked > 40

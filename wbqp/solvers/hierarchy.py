"""The strict-priority hierarchy without bounds, compiled: the task stack of a tick
(`qp_stack`, task slots by priority), its solution as one projection when that is exact
(`qp_equality_solution`), else level by level with damping near singularities
(`damped_hierarchy`), and the QP's tick without its cascade (`qp_resolution`); the
cascade with bounds is wbqp.solvers.qp."""

from __future__ import annotations

import numpy as np
from numba import njit

from wbqp.kernels.linalg import (
    cholesky_solve_into,
    columns,
    gram,
    mm,
    mv,
    singular_damping,
    well_conditioned,
)
from wbqp.roles import ABSENT, N_SLOTS, SLOT_BODY, SLOT_COM, SLOT_STILL
from wbqp.solvers.fsem import base_map


@njit(cache=True)
def _reduce_into(A: np.ndarray, row: int, J: np.ndarray, B: np.ndarray, c1: np.ndarray) -> None:
    """A[row : row + m] = J E, the whole-body Jacobian J (m rows) with the base eliminated
    (wbqp.stack)."""
    JB = mm(J[:, :6], B)
    for i in range(J.shape[0]):  # (element by element: a slice in a loop is a view to count)
        for h in range(A.shape[1]):
            A[row + i, h] = J[i, 6 + h]
        for k in range(len(c1)):
            A[row + i, c1[k] - 6] += JB[i, k]


OUTSIDE, INSIDE = 1, 2  # qp_resolution's status


RANK_TOL = 1e-9  # relative singular-value cut of the nullspace projections


@njit(cache=True)
def svd_rank(s: np.ndarray) -> int:
    """The number of singular values s (descending) over RANK_TOL relative."""
    rank = 0
    for value in s:
        if value > RANK_TOL * max(1.0, s[0]):
            rank += 1
    return rank


@njit(cache=True)
def qp_stack(
    Jf: np.ndarray,
    Jcom: np.ndarray,
    r: np.ndarray,
    r_o: np.ndarray,
    R_o: np.ndarray,
    cols: np.ndarray,
    ncols: np.ndarray,
    base: int,
    priorities: np.ndarray,
    twists: np.ndarray,
    u: np.ndarray,
    w_d: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The task slots with a priority (ABSENT: none), stacked by increasing priority and in
    slot order within one: (A, b) on the joint rates x, the base map B (v[:6] = B x[c1 - 6]),
    the base limb's columns c1, and an index array: each level's end row (N_SLOTS entries;
    past the last level they repeat its end), then each slot's start and end rows (N_SLOTS
    pairs; an absent slot has start = end). Slots: a limb's twist (J_i v = x_i,d', Eq. 23),
    the CoM (Eq. 39), the body's angular velocity (Eq. 22), a limb's joints held still."""
    nv = Jcom.shape[1]
    n = nv - 6
    c1 = cols[base, : ncols[base]]
    J1 = columns(Jf[base], c1, len(c1))
    B = base_map(J1, r[base], r_o, R_o)
    sizes = np.zeros(N_SLOTS, dtype=np.int64)
    for i in range(N_SLOTS):
        if priorities[i] != ABSENT:
            sizes[i] = 6 if i < SLOT_COM else 3 if i < SLOT_STILL else ncols[i - SLOT_STILL]
    rows = int(np.sum(sizes))
    A = np.zeros((rows, n))
    b = np.zeros(rows)
    ends = np.zeros(N_SLOTS, dtype=np.int64)
    slots = np.zeros((N_SLOTS, 2), dtype=np.int64)
    row, level, last = 0, 0, ABSENT
    order = np.argsort(priorities, kind="mergesort")  # stable: slot order within a level
    for slot in order:
        p = priorities[slot]
        if p == ABSENT:
            continue
        if last != ABSENT and p != last:
            ends[level] = row
            level += 1
        last = p
        slots[slot, 0] = row
        if slot < SLOT_COM:
            _reduce_into(A, row, Jf[slot], B, c1)
            b[row : row + 6] = twists[slot]
        elif slot == SLOT_COM:
            _reduce_into(A, row, Jcom, B, c1)
            b[row : row + 3] = u
        elif slot == SLOT_BODY:  # w_o = -J_w1 q_1' (Eq. 22)
            for k in range(len(c1)):
                for i in range(3):
                    A[row + i, c1[k] - 6] = -J1[3 + i, k]
            b[row : row + 3] = w_d
        else:
            limb = slot - SLOT_STILL
            for k in range(ncols[limb]):
                A[row + k, cols[limb, k] - 6] = 1.0
        row += sizes[slot]
        slots[slot, 1] = row
    ends[level:] = row
    return A, b, B, c1, np.concatenate((ends, slots.ravel()))


@njit(cache=True)
def qp_equality_solution(
    A: np.ndarray, b: np.ndarray, x_posture: np.ndarray, G: np.ndarray
) -> tuple[np.ndarray, bool]:
    """The hierarchy of A x = b (by levels) over the posture x = x_posture at once, and whether
    that applies: with full row rank and no singular value under SIGMA_SAFE every level is
    met exactly, every level's damping is zero (a level's singular values in what the levels
    above leave free are no smaller than the stack's), and the strict hierarchy's solution
    is x_posture's projection, x = x_p + A^T (A A^T)^-1 (b - A x_p). G: A A^T (`gram`)."""
    if A.shape[0] > A.shape[1]:
        return x_posture, False
    L, safe = well_conditioned(G)
    if not safe:
        return x_posture, False
    residual = (b - mv(A, x_posture)).reshape(-1, 1)
    cholesky_solve_into(L, residual)
    return x_posture + mv(A.T, residual[:, 0]), True


@njit(cache=True)
def damped_hierarchy(
    A: np.ndarray, b: np.ndarray, ends: np.ndarray, x_posture: np.ndarray
) -> np.ndarray:
    """The levels A[ends[k-1]:ends[k]] x = b, then x = x_posture, by nullspace projections
    with each level damped by `wbqp.kernels.linalg.singular_damping` of its smallest singular value
    in what the levels above leave free: `wbqp.solvers.qp.lexicographic_lstsq`, compiled."""
    n = A.shape[1]
    x = np.zeros(n)
    Z = np.eye(n)  # orthonormal basis of what the levels so far leave free
    start = 0
    for k in range(len(ends) + 1):
        end = ends[k] if k < len(ends) else start + n
        if end == start or Z.shape[1] == 0:
            continue
        if k < len(ends):
            Ak, bk = A[start:end], b[start:end]
        else:  # the posture level
            Ak, bk = np.eye(n), x_posture
        start = end
        U, s, Vt = np.linalg.svd(np.ascontiguousarray(Ak) @ Z)
        rank = svd_rank(s)
        lam2 = singular_damping(s[rank - 1]) if rank else 0.0
        coef = np.ascontiguousarray(U[:, :rank].T) @ (bk - mv(Ak, x))
        for i in range(rank):
            coef[i] *= s[i] / (s[i] * s[i] + lam2)
        x = x + Z @ (np.ascontiguousarray(Vt[:rank].T) @ coef)
        Z = Z @ np.ascontiguousarray(Vt[rank:].T)
    return x


@njit(cache=True)
def qp_resolution(
    A: np.ndarray,
    b: np.ndarray,
    B: np.ndarray,
    c1: np.ndarray,
    index: np.ndarray,
    x_posture: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
) -> tuple[np.ndarray, int, np.ndarray]:
    """The QP's tick without its cascade (wbqp.solvers.qp) on the stack of `qp_stack`: the
    hierarchy without bounds, as one projection when it applies, else level by level with
    damping. Returns the full velocity v, a status (INSIDE: x is the QP's answer, clipped to
    the bounds; OUTSIDE: it leaves [lb, ub] and the cascade must run) and each task slot's
    residual norm (zero when the one projection applied: it meets every task)."""
    x, exact = qp_equality_solution(A, b, x_posture, gram(A))
    if not exact:
        x = damped_hierarchy(A, b, index[:N_SLOTS], x_posture)
    residuals = np.zeros(N_SLOTS)
    v = np.zeros(A.shape[1] + 6)
    if not bounded_velocity(x, lb, ub, B, c1, v):
        return v, OUTSIDE, residuals
    if not exact:  # the one projection meets every task by construction
        residuals = slot_residuals(A, b, x, index)
    return v, INSIDE, residuals


@njit(cache=True)
def slot_residuals(A: np.ndarray, b: np.ndarray, x: np.ndarray, index: np.ndarray) -> np.ndarray:
    """Each task slot's residual norm ||A_slot x - b_slot|| on the stack of `qp_stack`."""
    error = mv(A, x) - b
    residuals = np.zeros(N_SLOTS)
    for slot in range(N_SLOTS):
        for row in range(index[N_SLOTS + 2 * slot], index[N_SLOTS + 1 + 2 * slot]):
            residuals[slot] += error[row] * error[row]
        residuals[slot] = np.sqrt(residuals[slot])
    return residuals


@njit(cache=True)
def bounded_velocity(
    x: np.ndarray, lb: np.ndarray, ub: np.ndarray, B: np.ndarray, c1: np.ndarray, v: np.ndarray
) -> bool:
    """Whether the joint rates x are inside [lb, ub] (to 1e-12); if so x clipped to them
    (solver tolerance must not cross a limit) and v = E x, the full velocity, in place."""
    for i in range(len(x)):
        if x[i] < lb[i] - 1e-12 or x[i] > ub[i] + 1e-12:
            return False
    for i in range(len(x)):
        x[i] = min(max(x[i], lb[i]), ub[i])
    v[:6] = mv(B, x[c1 - 6])
    v[6:] = x
    return True

"""The hot path's dense linear algebra, compiled with numba (one call per tick and solver).

Small matrices (6 x 6 Gram matrices of limb Jacobians, a 26-row task stack) are handled by
hand-written Cholesky factorisations: at these sizes LAPACK's call overhead dominates.
Everything here is checked against numpy in tests/test_fast.py.

Pseudoinverse of a full-row-rank J (m x n, m <= n): J^+ = J^T (J J^T)^-1, exact. Damping
follows `wbqp.linalg.singular_damping` of the smallest singular value s_min; to avoid an
eigen-decomposition every tick, s_min >= SIGMA_SAFE is first tested exactly by a Cholesky
factorisation of J J^T - SIGMA_SAFE^2 I; only when that fails is s_min computed.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit
from numba.core import types

from wbqp.linalg import SIGMA_SAFE, singular_damping

SIGMA2 = SIGMA_SAFE * SIGMA_SAFE
# Role codes of the limbs in a tick (wbqp.scenario.ROLES, in that order).
BASE, CONTACT, HOLD, TARGET, STILL = 0, 1, 2, 3, 4


class Record(types.StructRef):
    """A numba structref type whose fields take their values' types (not literal ones): the
    base of the records the compiled tick reads (wbqp.tick, wbqp.scenario)."""

    def preprocess_fields(self, fields: Any) -> Any:
        return tuple((name, types.unliteral(typ)) for name, typ in fields)  # type: ignore[no-untyped-call]


FAST = {"reassoc", "contract"}  # let LLVM vectorise the dot products (no nan/inf assumptions)


@njit(cache=True, fastmath=FAST)
def cholesky_into(G: np.ndarray, shift: float, L: np.ndarray) -> bool:
    """L (lower triangular, in place) with L L^T = G + shift I; whether that is positive
    definite."""
    n = G.shape[0]
    for j in range(n):
        s = G[j, j] + shift
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if s <= 1e-300:
            return False
        d = np.sqrt(s)
        L[j, j] = d
        for i in range(j):
            L[i, j] = 0.0
        for i in range(j + 1, n):
            t = G[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / d
    return True


@njit(cache=True, fastmath=FAST)
def cholesky_solve_into(L: np.ndarray, X: np.ndarray) -> None:
    """X <- (L L^T)^-1 X in place, X of shape (n, k)."""
    n, k = X.shape
    for c in range(k):
        for i in range(n):
            t = X[i, c]
            for j in range(i):
                t -= L[i, j] * X[j, c]
            X[i, c] = t / L[i, i]
        for i in range(n - 1, -1, -1):
            t = X[i, c]
            for j in range(i + 1, n):
                t -= L[j, i] * X[j, c]
            X[i, c] = t / L[i, i]


@njit(cache=True)
def cholesky_solve(L: np.ndarray, B: np.ndarray) -> np.ndarray:
    """X with (L L^T) X = B, B of shape (n, k)."""
    X = B.copy()
    cholesky_solve_into(L, X)
    return X


@njit(cache=True)
def well_conditioned(G: np.ndarray) -> tuple[np.ndarray, bool]:
    """The Cholesky factor of the Gram matrix G = J J^T, and whether s_min(J) >= SIGMA_SAFE:
    exactly when G - SIGMA_SAFE^2 I is positive definite, i.e. when its Cholesky works."""
    L = np.zeros(G.shape)
    safe = cholesky_into(G, -SIGMA2, L)
    return L, cholesky_into(G, 0.0, L) and safe


@njit(cache=True)
def damped_factor_into(G: np.ndarray, L: np.ndarray) -> float:
    """lambda^2 for the Gram matrix G = J J^T (module docstring), and L (in place) the
    Cholesky factor of G + lambda^2 I."""
    if cholesky_into(G, -SIGMA2, L):
        cholesky_into(G, 0.0, L)
        return 0.0
    lam2 = singular_damping(np.sqrt(max(np.linalg.eigvalsh(G)[0], 0.0)))
    cholesky_into(G, lam2, L)
    return lam2


# Products written out: numba's `@` calls BLAS, whose overhead is several times the
# arithmetic of the small products here; above SMALL multiply-adds BLAS is used.
SMALL = 4096


@njit(cache=True, fastmath=FAST)
def mm(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """A @ B."""
    m, k = A.shape
    n = B.shape[1]
    if m * n * k > SMALL:
        return np.ascontiguousarray(A) @ np.ascontiguousarray(B)
    C = np.zeros((m, n))
    for i in range(m):
        for h in range(k):
            a = A[i, h]
            for j in range(n):
                C[i, j] += a * B[h, j]
    return C


@njit(cache=True, fastmath=FAST)
def mv(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A @ x."""
    m, k = A.shape
    y = np.zeros(m)
    for i in range(m):
        t = 0.0
        for h in range(k):
            t += A[i, h] * x[h]
        y[i] = t
    return y


@njit(cache=True, fastmath=FAST)
def gram(J: np.ndarray) -> np.ndarray:
    """J @ J.T."""
    m, k = J.shape
    if m * m * k > SMALL:
        Jc = np.ascontiguousarray(J)
        return Jc @ Jc.T
    G = np.empty((m, m))
    for i in range(m):
        for j in range(i + 1):
            t = 0.0
            for h in range(k):
                t += J[i, h] * J[j, h]
            G[i, j] = G[j, i] = t
    return G


@njit(cache=True)
def columns(J: np.ndarray, cols: np.ndarray, n: int) -> np.ndarray:
    """J[:, cols[:n]] (a copy)."""
    out = np.empty((J.shape[0], n))
    for k in range(n):
        for i in range(J.shape[0]):
            out[i, k] = J[i, cols[k]]
    return out


@njit(cache=True)
def lu_solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x with A x = b for a small square A, by Gaussian elimination with partial pivoting;
    NaN where A is singular to working precision (a pivot under 1e-13 of A's largest entry)."""
    n = len(b)
    M, x = A.copy(), b.copy()
    tiny = 1e-13 * np.max(np.abs(A)) if n else 0.0
    for k in range(n):
        pivot = k
        for i in range(k + 1, n):
            if abs(M[i, k]) > abs(M[pivot, k]):
                pivot = i
        if not abs(M[pivot, k]) > tiny:  # also NaN
            x[:] = np.nan
            return x
        if pivot != k:
            for j in range(n):
                M[k, j], M[pivot, j] = M[pivot, j], M[k, j]
            x[k], x[pivot] = x[pivot], x[k]
        for i in range(k + 1, n):
            f = M[i, k] / M[k, k]
            for j in range(k, n):
                M[i, j] -= f * M[k, j]
            x[i] -= f * x[k]
    for k in range(n - 1, -1, -1):
        for j in range(k + 1, n):
            x[k] -= M[k, j] * x[j]
        x[k] /= M[k, k]
    return x


@njit(cache=True)
def log3(R: np.ndarray) -> np.ndarray:
    """Rotation vector of R (the inverse of Rodrigues' formula)."""
    theta = _angle(R[0, 0] + R[1, 1] + R[2, 2])
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if np.pi - theta > 1e-5:
        return _rotation_vector(theta, w)
    # near pi: from the diagonal of R = 2 a a^T - I
    a = np.sqrt(np.maximum(0.5 * (np.diag(R) + 1.0), 0.0))
    k = int(np.argmax(a))
    for i in range(3):
        if i != k:
            a[i] = np.copysign(a[i], R[k, i] + R[i, k])
    if w[k] < 0.0:
        a = -a
    return theta * a


@njit(cache=True)
def log3_error(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """log3(A B^T): the rotation from B to A in the world frame, without forming A B^T
    (but near pi)."""
    w = np.empty(3)
    for i in range(3):  # (A B^T)[j, k] - (A B^T)[k, j] for (j, k) = (2, 1), (0, 2), (1, 0)
        j, k = (i + 2) % 3, (i + 1) % 3
        w[i] = (A[j, 0] * B[k, 0] + A[j, 1] * B[k, 1] + A[j, 2] * B[k, 2]) - (
            A[k, 0] * B[j, 0] + A[k, 1] * B[j, 1] + A[k, 2] * B[j, 2]
        )
    trace = 0.0
    for i in range(3):
        trace += A[i, 0] * B[i, 0] + A[i, 1] * B[i, 1] + A[i, 2] * B[i, 2]
    theta = _angle(trace)
    if np.pi - theta > 1e-5:
        return _rotation_vector(theta, w)
    return log3(mm(A, B.T))


@njit(cache=True)
def _angle(trace: float) -> float:
    """The rotation angle [rad] of a rotation matrix of this trace."""
    return float(np.arccos(min(max(0.5 * (trace - 1.0), -1.0), 1.0)))


@njit(cache=True)
def _rotation_vector(theta: float, w: np.ndarray) -> np.ndarray:
    """theta a from w = R - R^T's axial vector (2 sin(theta) a), theta away from pi."""
    if theta < 1e-5:
        return 0.5 * (1.0 + theta * theta / 6.0) * w
    return theta / (2.0 * np.sin(theta)) * w


@njit(cache=True)
def _add_saturated(
    out: np.ndarray, row: int, start: int, e: np.ndarray, gain: float, limit: float
) -> None:
    """out[row, start:start + 3] += sat(gain e): gain e scaled down to norm `limit`."""
    scale = gain
    norm = gain * np.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    if norm > limit:
        scale *= limit / norm
    for k in range(3):
        out[row, start + k] += scale * e[k]


@njit(cache=True)
def command_twists(
    positions: np.ndarray,
    rotations: np.ndarray,
    ref_pos: np.ndarray,
    ref_rot: np.ndarray,
    ref_twist: np.ndarray,
    gains: np.ndarray,
    R_o: np.ndarray,
    body_rot: np.ndarray,
    body_w: np.ndarray,
    body_gain: float,
    max_v: float,
    max_w: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Every limb's feedback twist ff + sat(gain [p_ref - p; log(R_ref R^T)]) [m/s, rad/s]
    (gain 0: none) and the body's (wbqp.command.build_command)."""
    n = positions.shape[0]
    twists = np.zeros((n, 6))
    for i in range(n):
        if gains[i] > 0.0:
            twists[i] = ref_twist[i]
            _add_saturated(twists, i, 0, ref_pos[i] - positions[i], gains[i], max_v)
            _add_saturated(twists, i, 3, log3_error(ref_rot[i], rotations[i]), gains[i], max_w)
    w_d = body_w.copy().reshape(1, 3)
    _add_saturated(w_d, 0, 0, log3_error(body_rot, R_o), body_gain, max_w)
    return twists, w_d[0]


@njit(cache=True)
def base_map(J1: np.ndarray, r1: np.ndarray, r_o: np.ndarray, R_o: np.ndarray) -> np.ndarray:
    """Eq. (16) with x_1' = 0: v[:6] = B q_1' (wbqp.kinematics.base_limb_body_map), column by
    column: [R_o^T (-J_v1 - (r_1 - r_o) x J_w1); -R_o^T J_w1]."""
    d0, d1, d2 = r1[0] - r_o[0], r1[1] - r_o[1], r1[2] - r_o[2]
    B = np.empty((6, J1.shape[1]))
    for k in range(J1.shape[1]):
        wx, wy, wz = J1[3, k], J1[4, k], J1[5, k]
        lx = -J1[0, k] - (d1 * wz - d2 * wy)
        ly = -J1[1, k] - (d2 * wx - d0 * wz)
        lz = -J1[2, k] - (d0 * wy - d1 * wx)
        for e in range(3):
            B[e, k] = R_o[0, e] * lx + R_o[1, e] * ly + R_o[2, e] * lz
            B[3 + e, k] = -(R_o[0, e] * wx + R_o[1, e] * wy + R_o[2, e] * wz)
    return B


@njit(cache=True)
def fsem_rates(
    Jf: np.ndarray,
    Jcom: np.ndarray,
    r: np.ndarray,
    r_o: np.ndarray,
    R_o: np.ndarray,
    c: np.ndarray,
    cols: np.ndarray,
    ncols: np.ndarray,
    base: int,
    roles: np.ndarray,
    twists: np.ndarray,
    u: np.ndarray,
    w_d: np.ndarray,
) -> np.ndarray:
    """Eq. (16)-(24) (wbqp.solvers.fsem): the full velocity v (nv,).

    Jf (L, 6, nv) world-aligned frame Jacobians, Jcom (3, nv), r (L, 3) end positions,
    cols (L, k) each limb's velocity indices (ncols of them), roles (L,) the limbs' role
    codes: CONTACT, HOLD and TARGET limbs are embedded with twists (L, 6), STILL ones keep
    their joints still.
    Written out in loops over the limbs' columns: no temporary per limb."""
    nv, n_limbs, n1 = Jcom.shape[1], Jf.shape[0], ncols[base]
    r1 = r[base]
    J1 = np.empty((6, n1))
    A = np.empty((6, n1))  # [J_fsem; -J_w1] (Eq. 19-22)
    b = np.empty(6)  # [u - sum_i J_ci J_i^+ x_i,d'; w_o,d]
    for k in range(n1):
        col = cols[base, k]
        for e in range(6):
            J1[e, k] = Jf[base, e, col]
        wx, wy, wz = J1[3, k], J1[4, k], J1[5, k]
        dx, dy, dz = c[0] - r1[0], c[1] - r1[1], c[2] - r1[2]  # r_c1 = c - r_1
        A[0, k] = -J1[0, k] + dy * wz - dz * wy + Jcom[0, col]
        A[1, k] = -J1[1, k] + dz * wx - dx * wz + Jcom[1, col]
        A[2, k] = -J1[2, k] + dx * wy - dy * wx + Jcom[2, col]
        A[3, k], A[4, k], A[5, k] = -wx, -wy, -wz
    for e in range(3):
        b[e], b[3 + e] = u[e], w_d[e]
    G = np.empty((6, 6))
    Ls = np.zeros((n_limbs, 6, 6))  # Cholesky factors of J_i J_i^T (+ lambda^2 I)
    KT = np.empty((6, 3))  # (J_ci J_i^+)^T = (J_i J_i^T)^-1 J_i J_ci^T
    for i in range(n_limbs):
        if roles[i] not in (CONTACT, HOLD, TARGET):
            continue
        ni = ncols[i]
        for a in range(6):
            for e in range(a + 1):
                t = 0.0
                for k in range(ni):
                    t += Jf[i, a, cols[i, k]] * Jf[i, e, cols[i, k]]
                G[a, e] = G[e, a] = t
            for e in range(3):
                t = 0.0
                for k in range(ni):
                    t += Jf[i, a, cols[i, k]] * Jcom[e, cols[i, k]]
                KT[a, e] = t
        damped_factor_into(G, Ls[i])
        cholesky_solve_into(Ls[i], KT)
        d = r1 - r[i]  # X_i1 (Eq. 11) moves J_1's twists from r_1 to r_i
        for k in range(n1):
            x0 = J1[0, k] + d[1] * J1[5, k] - d[2] * J1[4, k]
            x1 = J1[1, k] + d[2] * J1[3, k] - d[0] * J1[5, k]
            x2 = J1[2, k] + d[0] * J1[4, k] - d[1] * J1[3, k]
            for e in range(3):  # J_fsem += J_ci J_i^+ X_i1 J_1 (Eq. 21)
                A[e, k] += (
                    KT[0, e] * x0
                    + KT[1, e] * x1
                    + KT[2, e] * x2
                    + KT[3, e] * J1[3, k]
                    + KT[4, e] * J1[4, k]
                    + KT[5, e] * J1[5, k]
                )
        for e in range(3):  # u - J_ci J_i^+ x_i,d' (Eq. 23)
            for a in range(6):
                b[e] -= KT[a, e] * twists[i, a]
    L1 = np.zeros((6, 6))
    damped_factor_into(gram(A), L1)
    y = b.reshape(6, 1)
    cholesky_solve_into(L1, y)
    q1 = mv(A.T, y[:, 0])  # Eq. (22)
    v = np.zeros(nv)
    t1 = mv(J1, q1)  # J_1 q_1', the base limb's twist from its own joints
    for k in range(n1):
        v[cols[base, k]] = q1[k]
    x = np.empty((6, 1))
    for i in range(n_limbs):
        if roles[i] not in (CONTACT, HOLD, TARGET):
            continue
        d = r1 - r[i]  # q_i' = J_i^+ (x_i,d' + X_i1 J_1 q_1') (Eq. 24)
        x[0, 0] = twists[i, 0] + t1[0] + d[1] * t1[5] - d[2] * t1[4]
        x[1, 0] = twists[i, 1] + t1[1] + d[2] * t1[3] - d[0] * t1[5]
        x[2, 0] = twists[i, 2] + t1[2] + d[0] * t1[4] - d[1] * t1[3]
        for a in range(3, 6):
            x[a, 0] = twists[i, a] + t1[a]
        cholesky_solve_into(Ls[i], x)
        for k in range(ncols[i]):
            col = cols[i, k]
            v[col] = (
                Jf[i, 0, col] * x[0, 0]
                + Jf[i, 1, col] * x[1, 0]
                + Jf[i, 2, col] * x[2, 0]
                + Jf[i, 3, col] * x[3, 0]
                + Jf[i, 4, col] * x[4, 0]
                + Jf[i, 5, col] * x[5, 0]
            )
    v[:6] = mv(base_map(J1, r1, r_o, R_o), q1)  # Eq. (16)
    return v


@njit(cache=True)
def _reduce_into(A: np.ndarray, row: int, J: np.ndarray, B: np.ndarray, c1: np.ndarray) -> None:
    """A[row : row + m] = J E, the whole-body Jacobian J with the base eliminated (wbqp.stack)."""
    m = J.shape[0]
    A[row : row + m] = J[:, 6:]
    JB = mm(J[:, :6], B)
    for k in range(len(c1)):
        A[row : row + m, c1[k] - 6] += JB[:, k]


N_SLOTS = 10  # tasks of a stack: a twist per limb (4), CoM, body orientation, still per limb (4)
SLOT_COM, SLOT_BODY, SLOT_STILL = 4, 5, 6
ABSENT = -1  # the priority of a slot with no task
OUTSIDE, INSIDE = 1, 2  # qp_resolution's status
RANK_TOL = 1e-9  # relative singular-value cut of the nullspace projections


@njit(cache=True)
def default_priorities(roles: np.ndarray) -> np.ndarray:
    """The paper's stack as priorities per slot (wbqp.stack): contacts 0, CoM and body
    orientation 1, held limbs and still joints 2, targets 3."""
    p = np.full(N_SLOTS, ABSENT, dtype=np.int64)
    for i in range(len(roles)):
        if roles[i] == CONTACT:
            p[i] = 0
        elif roles[i] == HOLD:
            p[i] = 2
        elif roles[i] == TARGET:
            p[i] = 3
        elif roles[i] == STILL:
            p[SLOT_STILL + i] = 2
    p[SLOT_COM] = 1
    p[SLOT_BODY] = 1
    return p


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
                A[row : row + 3, c1[k] - 6] = -J1[3:, k]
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
    A: np.ndarray, b: np.ndarray, x_posture: np.ndarray
) -> tuple[np.ndarray, bool]:
    """The hierarchy of A x = b (by levels) over the posture x = x_posture at once, and whether
    that applies: with full row rank and no singular value under SIGMA_SAFE every level is
    met exactly, every level's damping is zero (a level's singular values in what the levels
    above leave free are no smaller than the stack's), and the strict hierarchy's solution
    is x_posture's projection, x = x_p + A^T (A A^T)^-1 (b - A x_p)."""
    if A.shape[0] > A.shape[1]:
        return x_posture, False
    L, safe = well_conditioned(gram(A))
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
    with each level damped by `wbqp.linalg.singular_damping` of its smallest singular value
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
        rank = 0
        for value in s:
            if value > RANK_TOL * max(1.0, s[0]):
                rank += 1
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
    x, exact = qp_equality_solution(A, b, x_posture)
    if not exact:
        x = damped_hierarchy(A, b, index[:N_SLOTS], x_posture)
    residuals = np.zeros(N_SLOTS)
    v = np.zeros(A.shape[1] + 6)
    if not bounded_velocity(x, lb, ub, B, c1, v):
        return v, OUTSIDE, residuals
    if not exact:  # the one projection meets every task by construction
        error = mv(A, x) - b
        for slot in range(N_SLOTS):
            for row in range(index[N_SLOTS + 2 * slot], index[N_SLOTS + 1 + 2 * slot]):
                residuals[slot] += error[row] * error[row]
            residuals[slot] = np.sqrt(residuals[slot])
    return v, INSIDE, residuals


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


@njit(cache=True)
def quat_to_rotation(x: float, y: float, z: float, w: float) -> np.ndarray:
    n = np.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


@njit(cache=True)
def rotation_to_quat(R: np.ndarray) -> np.ndarray:
    """(x, y, z, w) with w >= 0 (Shepperd's method)."""
    trace = R[0, 0] + R[1, 1] + R[2, 2]
    if trace > 0.0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = np.array(
            [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s]
        )
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = np.array(
            [0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s]
        )
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = np.array(
            [(R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s]
        )
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = np.array(
            [(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s, (R[1, 0] - R[0, 1]) / s]
        )
    return q if q[3] >= 0.0 else -q

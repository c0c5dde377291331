"""The strict-priority hierarchy with bounds on the joint rates, exact and compiled: the
cascade of wbqp.solvers.qp, each level solved by a primal active set on the bounds inside
the nullspace of the levels above.

Level k minimises ||A_k x - b_k||^2 + lambda_k^2 ||x||^2 (lambda_k the damping of
wbqp.solvers.hierarchy, zero away from singularities) with the levels above held at what
they achieved and lb <= x <= ub; the posture level x = x_posture is last. The level moves
x, from x_{k-1}, which is feasible, within D: the directions the levels above leave free
that keep the rates W held on a bound there:

  1. the step p = D y, y the damped least-squares solution of A_k D y = b_k - A_k x;
  2. a step that would cross the bound of a free rate is cut there, and that rate joins W;
  3. at the optimum on D, the multipliers mu of the held rates (g = A_<k^T nu + E_W mu, g
     the level's gradient): a held rate whose multiplier has the wrong sign (mu_i < 0 on a
     lower bound, > 0 on an upper) leaves W, the largest first (in part 1 with those at
     least RELEASE_SHARE of it, and where D is empty all of them at once); none: the
     level is done. (In part 1 an undamped level with a pivot for each row is done once a
     step or a jump ends on D's optimum: the level is met there, g = 0, so mu = 0.)

Each level's objective falls at every step after at most one jump (below), except steps
of length 0, each putting back one of several rates that left W together (fewer than
left), so the search ends; W passes from level to level. A search that exceeds
MAX_ITERATIONS steps on a level says so (NOT_SETTLED) and the caller runs the cascade on
a QP backend instead. D is represented in one of two ways:

  - part 1, `_gram_search`: the LQ factor L of A's columns of the free rates F,
    A[:, F] = L Q^T, from the Cholesky factor of their Gram matrix A_F A_F^T pivoting
    within each level (`wbqp.kernels.linalg.gram_cholesky`; where a row is within 1e-6 of
    depending on the others there, Householder reflections of A_F's rows, `level_lq`, which
    tell a small pivot from none), made once for each set of held rates (`_factor_at`),
    of the rows a stage reads: its level's and those above (a quarter of the work where
    they are half the rows); Q stays implicit, Q[:, :t] =
    A_F[pivot rows]^T L_P^-T). With c the pivots above level k and r its own, D = Q[:, c:],
    A_k D = L[s:e, c:c+r] (zero beyond), and where every row above has a pivot nu solves
    L_P^T nu = (Q^T g_F)[:c], a triangular system. A held rate
    whose multiplier at an undamped level's optimum has the right sign stays held below
    (every point that keeps that level's optimum has it on its bound), so its multiplier
    is not needed again. Where rows above depend on others on F, nu is not unique and the
    multipliers are part 2's (through the projection P = Z_k Z_k^T, from the factor of
    all the columns). Where a level is rank-deficient without bounds (the damping is then
    the SVD's) or a row is off the others by 1e-10 to 1e-8 of its norm (neither clearly a
    pivot nor clearly none), it leaves the tick to part 2 (but for the warm start's W: the
    search then starts cold, as the result does not depend on the start);
  - part 2, `_level_by_level`: the nullspace chain Z_k of `damped_hierarchy` (SVD where a
    level is rank-deficient), D = Z_k times the nullspace of Z_k's rows W (kept from step
    to step: one reflection more for each rate that joins W, one direction more for each
    that leaves), and the multipliers from Z_k[W]^T mu = Z_k^T g in least squares.

Damping (the cascade's): a damped level is damped towards x = 0, as damped least squares
is. Without bounds that is the nullspace projections' damping of the level's step
(`wbqp.solvers.hierarchy.damped_hierarchy`): x_{k-1} there is orthogonal to what the
levels above leave free, so ||x||^2 = ||x_{k-1}||^2 + ||x - x_{k-1}||^2 on it. (Towards
the levels above's least-norm optimum instead, the same without bounds, takes that optimum
as a stage of its own, a QP: docs/performance-log.md, "Damped towards zero".) A damped level's
optimum is unique (its objective is strictly convex), as is the posture level's, so the
result does not depend on where the search starts, and a warm start changes only how many
steps it takes. The warm start is the previous tick's trail, W
at the end of each level: the search starts on the bounds the previous tick's solution
held (the other rates at 0, or inside a window that excludes 0, as acceleration limits
make: on its bounds they would hold rates the previous tick did not), and it tries the W a
stage ended with on the previous tick (`_jump`: the stage's optimum with those rates held,
the levels above kept at what they achieve) at the stage's start where its optimum is
unique (a damped level, the posture level), else where the stage would first change W (a
bound joins or leaves; where a level has freedom left, the W it ends with depends on the
path), but for a release from that W itself (its optimum on D is x). Where that point is
within the bounds (after at most JUMP_TRIES tries, each holding the rates the one before
crossed), the search goes on from it, at step 3 (it is the stage's optimum on D: step 1
there is nil); else from where it was. One jump replaces the bound-by-bound steps of a
stage whose active set moved little since the previous tick (on acceleration windows, 17
factors a tick -> 3).

The helpers of a few lines, and the large one called from one place (`_held_multipliers`),
are compiled into their callers (`inline="always"`): a call counts a
reference to each array it passes, and numba's reference counts take about a third of a
damped call's time (`perf` on one G1 call repeated: 36% in NRT_incref and NRT_decref).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from wbqp.kernels.linalg import (
    SIGMA2,
    cholesky_into,
    cholesky_solve_into,
    columns,
    gram,
    gram_damping,
    least_norm_solve,
    lq_by_levels,
    mv,
    mv_rows,
    nullspace_qr,
    singular_damping,
    tmv,
)
from wbqp.solvers.hierarchy import bounded_velocity, qp_equality_solution, svd_rank

SETTLED, NOT_SETTLED = 0, 1  # bounded_hierarchy's status
UNSURE = 2  # _gram_search's: `_level_by_level` decides
MAX_ITERATIONS = 100  # steps on one level
MULTIPLIER_TOL = 1e-10  # relative to the level's gradient
PIVOT_TOL = 1e-10  # a Cholesky pivot^2 under this, relative to the diagonal: use the SVD
JUMP_TOL = 1e-10  # a jump's change of the rows above, relative to their largest value
BOUND_TOL = 1e-12  # [rad/s] a jump's rate past its bound (then put on it)
RELEASE_TOL = 1e-8  # part 2: a released row's part off W's other rows, relative (squared)
ORTHO_TOL = 1e-12  # part 2: that direction's products with W's rows and D's columns
RELEASE_SHARE = 0.5  # a wrong multiplier at least this share of the worst's leaves with it
JUMP_TRIES = 2  # a jump's points tried, each with the rates the one before crossed held
Stage = tuple[int, int, int, int, int]  # `_stage`'s (s, e, c, r, norm)


@njit(cache=True)
def _cholesky(G: np.ndarray, shift: float) -> tuple[np.ndarray, bool]:
    """The Cholesky factor of G + shift I, and whether it is well defined (every pivot^2
    over PIVOT_TOL of the largest diagonal entry)."""
    L = np.zeros(G.shape)
    if not cholesky_into(G, shift, L):
        return L, False
    scale = 0.0
    for j in range(G.shape[0]):
        scale = max(scale, G[j, j] + shift)
    for j in range(G.shape[0]):
        if L[j, j] * L[j, j] <= PIVOT_TOL * scale:
            return L, False
    return L, True


@njit(cache=True)
def _solve(L: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """(L L^T)^-1 rhs for a vector rhs: rhs itself, overwritten (every caller passes a
    temporary)."""
    cholesky_solve_into(L, rhs.reshape(-1, 1))
    return rhs


@njit(cache=True)
def _within(Z: np.ndarray, M: np.ndarray) -> np.ndarray:
    """Z N, N an orthonormal basis (columns) of the nullspace of M: Householder reflections
    when M has full row rank, else its SVD."""
    if M.shape[0] == 0:
        return Z
    if M.shape[0] <= M.shape[1]:
        ZN, full = nullspace_qr(M, Z)
        if full:
            return ZN
    _, s, Vt = np.linalg.svd(M)
    return np.ascontiguousarray(Z @ np.ascontiguousarray(Vt[svd_rank(s) :].T))


@njit(cache=True)
def _damping(M: np.ndarray, Z: np.ndarray) -> tuple[float, np.ndarray]:
    """The level's damping lambda^2 (`damped_hierarchy`'s: singular_damping of the smallest
    nonzero singular value of M = A_k Z) and Z N, N the nullspace of M: what the level
    leaves free."""
    m, d = M.shape
    if 0 < m <= d:
        ZN, full = nullspace_qr(M, Z)
        if full:
            return gram_damping(gram(M), np.zeros((m, m))), ZN
    _, s, Vt = np.linalg.svd(M)
    rank = svd_rank(s)
    lam2 = singular_damping(s[rank - 1]) if rank else 0.0
    return lam2, np.ascontiguousarray(Z @ np.ascontiguousarray(Vt[rank:].T))


@njit(cache=True)
def _step(M: np.ndarray, r: np.ndarray, lam2: float, y0: np.ndarray) -> np.ndarray:
    """y minimising ||M y - r||^2 + lam2 ||y + y0||^2 (least norm where lam2 = 0): by a
    Cholesky factorisation (of M M^T, or of M^T M + lam2 I) where it is well defined, else by
    the SVD of M."""
    m, d = M.shape
    if d == 0 or m == 0:
        return -y0 if lam2 > 0.0 else np.zeros(d)
    Mt = np.ascontiguousarray(M.T)
    if lam2 == 0.0 and m <= d:
        L, ok = _cholesky(gram(M), 0.0)
        if ok:
            return mv(Mt, _solve(L, r))
    else:
        L, ok = _cholesky(gram(Mt), lam2)
        if ok:
            return _solve(L, mv(Mt, r) - lam2 * y0)
    _, s, Vt = np.linalg.svd(M)
    rank = svd_rank(s)
    coef = mv(Vt, mv(Mt, r) - lam2 * y0)
    y = np.zeros(d)
    for i in range(len(coef)):
        sigma2 = s[i] * s[i] if i < rank else 0.0
        if sigma2 + lam2 > 0.0:
            y += Vt[i] * (coef[i] / (sigma2 + lam2))
    return y


@njit(cache=True)
def _multipliers(ZW: np.ndarray, gZ: np.ndarray) -> np.ndarray:
    """mu with ZW^T mu = gZ in least squares: by Cholesky of ZW ZW^T where it is well
    defined (ZW's rows are rows of an orthonormal basis: independent unless degenerate),
    else by lstsq."""
    L, ok = _cholesky(gram(ZW), 0.0)
    if ok:
        return _solve(L, mv(ZW, gZ))
    return np.asarray(np.linalg.lstsq(np.ascontiguousarray(ZW.T), gZ)[0])


@njit(cache=True)
def _released(Z: np.ndarray, D: np.ndarray, side: np.ndarray, i: int) -> tuple[np.ndarray, bool]:
    """D (= Z N) with the direction that rate i's release from W frees: Z u, u the part of
    Z's row i off the rows W still holds (unit; it lies in the rows of W with i, so it is
    orthogonal to N); and whether that part is well defined (over RELEASE_TOL of the row,
    and orthogonal to those rows and to D to ORTHO_TOL, as a D made anew is), else D is to
    be made anew (and where W is left empty: D is then Z, whose A_k Z the caller has)."""
    held = np.flatnonzero(side != 0)
    if len(held) == 0:
        return D, False
    ZW = np.ascontiguousarray(Z[held, :])
    L, ok = _cholesky(gram(ZW), 0.0)
    if not ok:
        return D, False
    u = Z[i] - tmv(ZW, _solve(L, mv(ZW, Z[i])))
    norm2 = np.dot(u, u)
    if norm2 <= RELEASE_TOL * np.dot(Z[i], Z[i]):
        return D, False
    u /= np.sqrt(norm2)
    column = mv(Z, u)
    if np.max(np.abs(mv(ZW, u))) > ORTHO_TOL or (
        D.shape[1] and np.max(np.abs(tmv(D, column))) > ORTHO_TOL
    ):
        return D, False
    grown = np.empty((D.shape[0], D.shape[1] + 1))
    grown[:, : D.shape[1]] = D
    grown[:, D.shape[1]] = column
    return grown, True


@njit(cache=True)
def _level(
    Ak: np.ndarray,
    bk: np.ndarray,
    lam2: float,
    x: np.ndarray,
    Z: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    side: np.ndarray,
    posture: bool,
    AZ: np.ndarray,
) -> bool:
    """Steps 1-3 of the module docstring on one level: x and side updated in place; whether
    the level settled. `posture`: A_k = I (the step is then D D^T r: D is orthonormal and
    the level undamped); AZ: A_k Z, the chain's (D = Z while no rate is held). D is made
    from Z at the start; a rate that joins W takes its row out of D, one reflection (D N, N
    the nullspace of D's row), and one that leaves adds the direction it frees
    (`_released`; where that is unclear, D is made anew)."""
    n = len(x)
    D = Z
    fresh = True  # D to be made from Z and W
    for _ in range(MAX_ITERATIONS):
        held = np.flatnonzero(side != 0)
        ZW = np.ascontiguousarray(Z[held, :])
        if fresh:
            D = _within(Z, ZW) if len(held) else Z
            fresh = False
        if D.shape[1] > 0:  # step 1, damped towards x = 0, as the cascade is
            Dt = np.ascontiguousarray(D.T)
            if posture:
                p = mv(D, mv(Dt, bk - x))
            else:
                M = np.ascontiguousarray(Ak @ D) if len(held) else AZ
                p = mv(D, _step(M, bk - mv(Ak, x), lam2, mv(Dt, x)))
            alpha, block, to = 1.0, -1, 0  # step 2
            for i in range(n):
                if side[i] == 0 and p[i] < 0.0 and x[i] + p[i] < lb[i]:
                    a = (lb[i] - x[i]) / p[i]
                    if a < alpha:
                        alpha, block, to = a, i, -1
                elif side[i] == 0 and p[i] > 0.0 and x[i] + p[i] > ub[i]:
                    a = (ub[i] - x[i]) / p[i]
                    if a < alpha:
                        alpha, block, to = a, i, 1
            x += max(alpha, 0.0) * p
            if block >= 0:
                side[block] = to
                D = _within(D, np.ascontiguousarray(D[block : block + 1, :]))
            for i in range(n):  # the held rates exactly on their bounds (D's rows are ~1e-17)
                if side[i] != 0:
                    x[i] = lb[i] if side[i] < 0 else ub[i]
            if block >= 0:
                continue
        if len(held) == 0:
            return True
        g = x - bk if posture else tmv(Ak, mv(Ak, x) - bk) + lam2 * x  # step 3
        mu = _multipliers(ZW, tmv(Z, g))
        tol = MULTIPLIER_TOL * (1.0 + np.max(np.abs(g)))
        worst, most = -1, tol
        for j in range(len(held)):
            i = held[j]
            if lb[i] < ub[i] and side[i] * mu[j] > most:
                worst, most = i, side[i] * mu[j]
        if worst < 0:
            return True
        side[worst] = 0
        D, kept = _released(Z, D, side, worst)
        fresh = not kept
    return False


@njit(cache=True)
def _spans(ends: np.ndarray) -> np.ndarray:
    """The row spans (start, end) of the nonempty levels of `ends`."""
    spans = np.zeros((len(ends), 2), dtype=np.int64)
    count, start = 0, 0
    for end in ends:
        if end > start:
            spans[count, 0], spans[count, 1] = start, end
            count += 1
            start = end
    return spans[:count]


@njit(cache=True)
def _start(lb: np.ndarray, ub: np.ndarray, warm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The searches' first point: each rate on the bound `warm` (when given) holds it on,
    else at 0 where its bounds allow, else midway between them, free (a window that
    excludes 0, as acceleration limits make, holds no rate that the warm start does not);
    a fixed rate (lb = ub) on its bound; and the side of each."""
    n = len(lb)
    x = np.zeros(n)
    side = np.zeros(n, dtype=np.int64)
    for i in range(n):
        if len(warm) == n and warm[i] != 0 and lb[i] < ub[i]:
            side[i] = warm[i]
            x[i] = lb[i] if warm[i] < 0 else ub[i]
        elif lb[i] < ub[i] and (lb[i] > 0.0 or ub[i] < 0.0):
            x[i] = 0.5 * (lb[i] + ub[i])
        else:
            x[i] = min(max(0.0, lb[i]), ub[i])
            if lb[i] > 0.0:
                side[i] = -1
            elif ub[i] < 0.0:
                side[i] = 1
    return x, side


@njit(cache=True)
def _pivots(rows: np.ndarray, spans: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For `gram_cholesky`'s pivot rows: each level's first pivot and number of pivots
    (then the posture level's: all of them, none)."""
    first = np.zeros(len(spans) + 1, dtype=np.int64)
    count = np.zeros(len(spans) + 1, dtype=np.int64)
    for k in range(len(spans)):
        for row in rows:
            if row < spans[k, 0]:
                first[k] += 1
            elif row < spans[k, 1]:
                count[k] += 1
    first[-1] = len(rows)
    return first, count


@njit(cache=True)
def _damping_of(
    L: np.ndarray, rows: np.ndarray, spans: np.ndarray, n: int
) -> tuple[np.ndarray, bool]:
    """Each level's damping lambda^2 (then the posture level's, 0), -1 for a level with no
    freedom left, from `gram_cholesky` of A A^T (A with n columns): those of
    `damped_hierarchy` (a level's singular values in what the levels above leave free are
    those of its block L[s:e, c:c+r] on its pivots, A = L Q^T); and whether no level with
    freedom left is rank-deficient (else the SVD's rank decides: part 2)."""
    first, count = _pivots(rows, spans)
    damping = np.zeros(len(spans) + 1)
    for k in range(len(spans)):
        s, e = spans[k, 0], spans[k, 1]
        c, r = first[k], count[k]
        if c == n:
            damping[k] = -1.0
            continue
        if c != s or (r < e - s and c + r < n):
            return damping, False
        G = gram(np.ascontiguousarray(L[s:e, c : c + r].T))
        damping[k] = gram_damping(G, np.zeros(G.shape))
    if len(rows) == n:
        damping[-1] = -1.0
    return damping, True


@njit(cache=True)
def _safe(L: np.ndarray, rows: np.ndarray, spans: np.ndarray) -> bool:
    """Whether every level of `gram_cholesky` of A[:, F] A[:, F]^T is met exactly (a pivot
    for each row) with no singular value under SIGMA_SAFE. Then no level of A (all columns)
    is damped: its singular values are no smaller (a level's directions on the columns F
    are some of those on all)."""
    if len(spans) and len(rows) < spans[-1, 1]:  # fewer pivots than rows
        return False
    first, count = _pivots(rows, spans)
    for k in range(len(spans)):
        s, e = spans[k, 0], spans[k, 1]
        if count[k] < e - s:
            return False
        G = gram(np.ascontiguousarray(L[s:e, first[k] : first[k] + count[k]].T))
        if not cholesky_into(G, -SIGMA2, np.zeros(G.shape)):
            return False
    return True


@njit(cache=True)
def _conditioned(G: np.ndarray, n: int) -> bool:
    """Whether the m rows (on n columns) of Gram matrix G have full row rank with no singular
    value under SIGMA_SAFE (m <= n and G - SIGMA_SAFE^2 I positive definite). Then no level
    of them is damped: a level's singular values in what the levels above leave free are no
    smaller than the stack's (as in `wbqp.solvers.hierarchy.qp_equality_solution`)."""
    return G.shape[0] <= n and cholesky_into(G, -SIGMA2, np.zeros(G.shape))


@njit(cache=True)
def _back_substitute(L: np.ndarray, rows: np.ndarray, c: np.ndarray) -> np.ndarray:
    """nu with L_P^T nu = c, L_P[i, j] = L[rows[i], j] (lower triangular), i, j < len(c):
    c itself, overwritten (every caller passes a temporary)."""
    for i in range(len(c) - 1, -1, -1):  # (by L's rows: each nu[i] found, taken from those
        nu = c[i] / L[rows[i], i]  # before it, which reads L_P row by row as it is stored;
        c[i] = nu  # nu held apart from c, so that the loop below is one of vector operations)
        row = rows[i]
        for j in range(i):
            c[j] -= L[row, j] * nu
    return c


@njit(cache=True)
def _forward(L: np.ndarray, rows: np.ndarray, z: np.ndarray) -> np.ndarray:
    """y with L_P y = z, L_P[i, j] = L[rows[i], j] (lower triangular), i, j < len(z): z
    itself, overwritten (every caller passes a temporary)."""
    for i in range(len(z)):
        t = z[i]
        for j in range(i):
            t -= L[rows[i], j] * z[j]
        z[i] = t / L[rows[i], i]
    return z


@njit(cache=True)
def _coordinates(
    AF: np.ndarray, L: np.ndarray, rows: np.ndarray, v: np.ndarray, t: int
) -> np.ndarray:
    """(Q^T v)[:t] = L_P^-1 A_F[rows[:t]] v, for A_F = L Q^T (t at most the pivots)."""
    z = np.empty(t)
    for i in range(t):
        total = 0.0
        for h in range(len(v)):
            total += AF[rows[i], h] * v[h]
        z[i] = total
    return _forward(L, rows, z)


@njit(cache=True)
def _along(AF: np.ndarray, L: np.ndarray, rows: np.ndarray, w: np.ndarray, t0: int) -> np.ndarray:
    """Q[:, t0:t1] w = A_F[rows[:t1]]^T L_P^-T (0, w), t1 = t0 + len(w)."""
    nu = np.zeros(t0 + len(w))
    nu[t0:] = w
    _back_substitute(L, rows, nu)
    p = np.zeros(AF.shape[1])
    for i in range(len(nu)):
        a, row = nu[i], rows[i]  # (apart from p: the loop below is one of vector operations)
        for h in range(len(p)):
            p[h] += a * AF[row, h]
    return p


@njit(cache=True)
def _off(AF: np.ndarray, L: np.ndarray, rows: np.ndarray, v: np.ndarray, t: int) -> np.ndarray:
    """v less its part on Q[:, :t]: its projection on what the first t pivots leave free."""
    off = _along(AF, L, rows, _coordinates(AF, L, rows, v, t), 0)
    for h in range(len(v)):
        off[h] = v[h] - off[h]
    return off


@njit(cache=True)
def _split(A: np.ndarray, side: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The free rates F, the held ones, and A_F = A[:, F]."""
    n = len(side)
    f = n - _held_count(side)
    free, held = np.empty(f, dtype=np.int64), np.empty(n - f, dtype=np.int64)
    a = h = 0
    for i in range(n):
        if side[i] == 0:
            free[a], a = i, a + 1
        else:
            held[h], h = i, h + 1
    return free, held, columns(A, free, f)


@njit(cache=True, inline="always")
def _difference(u: np.ndarray, v: np.ndarray, free: np.ndarray) -> np.ndarray:
    """(u - v)[free]."""
    d = np.empty(len(free))
    for h in range(len(free)):
        d[h] = u[free[h]] - v[free[h]]
    return d


@njit(cache=True)
def _factor(
    A: np.ndarray, side: np.ndarray, spans: np.ndarray, levels: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """`_split`'s free rates F, held ones and A_F, and the LQ factor by levels
    (`lq_by_levels`) of the rows of A_F's first `levels` levels: (L, pivot rows, rank); a
    stage reads only those of its level and above (the levels below it add rows to the
    Gram matrix and to its factor, not to what the stage reads of them). (The Gram matrix
    is formed anew: all the columns' less the held ones', its rounding would blur which
    rows depend on others.)"""
    free, held, AF = _split(A, side)
    top = AF[: spans[levels - 1, 1]] if levels else AF[:0]
    L, rows, rank = lq_by_levels(top, gram(top), len(free), spans[:levels])
    return free, held, AF, L, rows, rank


@njit(cache=True, inline="always")
def _levels(k: int, nlev: int) -> int:
    """The levels whose rows the stage of level k (k = nlev: the posture level) reads of a
    factor: those above it, and its own."""
    return min(k + 1, nlev)


@njit(cache=True)
def _with_held(GF: np.ndarray, A: np.ndarray, held: np.ndarray) -> np.ndarray:
    """All the columns' Gram matrix A A^T from the free ones', GF: plus the held columns'
    (adding is exact; removing them would blur which rows depend on others)."""
    G0: np.ndarray = GF + gram(columns(A, held, len(held)))
    return G0


@njit(cache=True, inline="always")
def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """np.all(a == b) for two sides, without the array of comparisons."""
    for i in range(len(a)):  # noqa: SIM110 (numba compiles no generator expression)
        if a[i] != b[i]:
            return False
    return True


@njit(cache=True, inline="always")
def _same_held(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two sides hold the same rates, on either of their bounds."""
    for i in range(len(a)):  # noqa: SIM110 (numba compiles no generator expression)
        if (a[i] == 0) != (b[i] == 0):
            return False
    return True


@njit(cache=True, inline="always")
def _held_count(side: np.ndarray) -> int:
    """np.count_nonzero(side), without its array of comparisons."""
    count = 0
    for i in range(len(side)):
        if side[i] != 0:
            count += 1
    return count


@njit(cache=True, inline="always")
def _set_row(trail: np.ndarray, row: int, side: np.ndarray) -> None:
    """trail[row] = side, entry by entry (without the views numba's row assignment
    makes)."""
    for i in range(len(side)):
        trail[row, i] = side[i]


@njit(cache=True, inline="always")
def _all(decided: np.ndarray, held: np.ndarray) -> bool:
    """np.all(decided[held]), without the copy."""
    for i in held:  # noqa: SIM110 (numba compiles no generator expression)
        if not decided[i]:
            return False
    return True


@njit(cache=True)
def _factor_at(
    A: np.ndarray,
    side: np.ndarray,
    spans: np.ndarray,
    made: list[Any],
    keys: list[Any],
    levels: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """`_factor` at `side` of the first `levels` levels, or the one made earlier in the
    search with the same rates held and at least those levels (`made`: (sides, `_factor`)
    of each, and `keys`: (`_held_key`, levels) of each, read first, so that the search does
    not go through the entries' arrays; both appended to by `_keep`; which bound a rate is
    on does not change F): a search that comes back to a W, or to its rates with one on its
    other bound (a rate that leaves its lower bound for its upper, as acceleration windows
    make), or a stage that guesses one already seen (the W the tick started on, or none
    held), factors it once (twice where a stage below needs more levels of it)."""
    key = _held_key(side)
    for j in range(len(keys)):
        if keys[j][0] == key and keys[j][1] >= levels:
            entry = made[j]
            if _same_held(entry[0], side):
                return entry[1], entry[2], entry[3], entry[4], entry[5], entry[6]
    free, held, AF, L, rows, rank = _factor(A, side, spans, levels)
    _keep(made, keys, (side.copy(), free, held, AF, L, rows, rank), key, levels)
    return free, held, AF, L, rows, rank


@njit(cache=True, inline="always")
def _keep(made: list[Any], keys: list[Any], entry: Any, key: int, levels: int) -> None:
    """`_factor_at`'s lists with the entry (sides, `_factor`) of a factor of the first
    `levels` levels, whose sides' `_held_key` is `key`."""
    made.append(entry)
    keys.append((key, levels))


@njit(cache=True, inline="always")
def _held_key(side: np.ndarray) -> int:
    """A key of the rates `side` holds: bit i % 64 set for each (the same key for the same
    rates; `_factor_at` compares the sides of entries whose keys are equal)."""
    key = 0
    for i in range(len(side)):
        if side[i] != 0:
            key |= 1 << (i % 64)
    return key


@njit(cache=True)
def _unheld(
    A: np.ndarray, L0: np.ndarray, rows0: np.ndarray, rank0: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """`_factor_at`'s entry for no rate held, from all the columns' factor L0 (of all the
    levels)."""
    n = A.shape[1]
    return (
        np.zeros(n, dtype=np.int64),
        np.arange(n),
        np.zeros(0, dtype=np.int64),
        np.ascontiguousarray(A),  # (A_F is A: no copy)
        L0,
        rows0,
        rank0,
    )


@njit(cache=True)
def _direction(
    A: np.ndarray,
    b: np.ndarray,
    AF: np.ndarray,
    L: np.ndarray,
    rows: np.ndarray,
    free: np.ndarray,
    x: np.ndarray,
    stage: Stage,
    lam2: float,
    target: np.ndarray,
) -> tuple[np.ndarray, bool]:
    """Step 1 of part 1: the step of the free rates from x to the stage's optimum in
    D = Q[:, c:], damped by lam2 towards x = 0, for `stage` = (s, e, c, r, norm): the
    level's rows s:e, its r pivots from c, and norm = 1 for min ||x - target||^2 (A = I);
    and whether it is well defined (else part 2 decides)."""
    s, e, c, r, norm = stage
    if norm:
        return _off(AF, L, rows, _difference(target, x, free), c), True
    if lam2 == 0.0 and r == e - s:  # a pivot each row: met, by substitution
        z = mv_rows(A, rows[c : c + r], x)
        for i in range(r):
            z[i] = b[rows[c + i]] - z[i]
        return _along(AF, L, rows, _forward(L[:, c:], rows[c:], z), c), True
    residual = mv(A[s:e], x)
    for i in range(e - s):
        residual[i] = b[s + i] - residual[i]
    Mt = np.ascontiguousarray(L[s:e, c : c + r].T)
    rhs = mv(Mt, residual)
    drift = x[free]
    y = _coordinates(AF, L, rows, drift, c + r) if lam2 > 0.0 else drift[:0]
    if lam2 > 0.0:
        for i in range(r):
            rhs[i] -= lam2 * y[c + i]
    F, ok = _cholesky(gram(Mt), lam2)
    if not ok:
        return drift, False
    if lam2 > 0.0:  # where the level does not reach: back to 0
        y[c:] += _solve(F, rhs)  # p = Q[:, c:c+r] z - (drift's part off Q[:, :c+r])
        p = _along(AF, L, rows, y, 0)
        for h in range(len(p)):
            p[h] -= drift[h]
        return p, True
    return _along(AF, L, rows, _solve(F, rhs), c), True


@njit(cache=True, inline="always")
def _stage(rows: np.ndarray, spans: np.ndarray, k: int, m: int) -> Stage:
    """`_direction`'s (s, e, c, r, norm) of level k (k = len(spans): the posture level), on
    `gram_cholesky`'s pivot rows (those of a level after those above)."""
    s, e = (spans[k, 0], spans[k, 1]) if k < len(spans) else (m, m)
    c = r = 0  # the pivots above level k, and its own
    for row in rows:
        if row < s:
            c += 1
        elif row < e:
            r += 1
    return s, e, c, r, 1 if k == len(spans) else 0


@njit(cache=True, inline="always")
def _unfactored(
    x: np.ndarray, side: np.ndarray
) -> tuple[
    bool, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int
]:
    """`_jump`'s answer where it makes no factor."""
    none = np.zeros(0, dtype=np.int64)
    return False, x, side, none, none, np.zeros((0, 0)), np.zeros((0, 0)), none, -1


@njit(cache=True)
def _jump(
    A: np.ndarray,
    b: np.ndarray,
    spans: np.ndarray,
    k: int,
    lam2: float,
    target: np.ndarray,
    x: np.ndarray,
    side: np.ndarray,
    decided: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    guess: np.ndarray,
    c: int,
    made: list[Any],
    keys: list[Any],
) -> tuple[
    bool, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int
]:
    """The stage's optimum with the rates `guess` holds (the decided rates and the fixed
    ones as in `side`), the levels above kept at what they achieve at x: x' on the held
    bounds, then Q[:, :c] y with L_P y = A_P (x - x') puts the pivot rows above back, then
    step 1 in D. Where that point leaves some free rates' bounds, they join the held ones
    and it is tried again, up to JUMP_TRIES times. Returns whether a point
    was found (not where the guess is `side`) within the bounds with every row above back
    to JUMP_TOL, it, its sides and `_factor`'s free rates, held ones, A_F, L, pivot rows
    and rank there. c is at most the rank of the rows above on x's free rates F. A try
    that leaves fewer than c rates free is refused before its factor: F lies within its
    free rates and the rates it moves onto a bound, so those moves span a direction of the
    rows above that its free rates cannot, and the rows cannot come back unless the moves
    cancel along it."""
    new = guess.copy()
    for i in range(len(new)):
        if decided[i] or lb[i] >= ub[i]:
            new[i] = side[i]
    if _same(new, side):
        return _unfactored(x, side)
    s = spans[k, 0] if k < len(spans) else A.shape[0]  # the stage's rows above: [:s]
    above = mv(A[:s], x)
    for _ in range(JUMP_TRIES):
        if len(new) - _held_count(new) < c:
            return _unfactored(x, side)
        free, held, AF, L, rows, rank = _factor_at(
            A, new, spans, made, keys, _levels(k, len(spans))
        )
        refused = (False, x, side, free, held, AF, L, rows, rank)
        if rank < 0:
            return refused
        x_new = x.copy()
        for i in held:
            x_new[i] = lb[i] if new[i] < 0 else ub[i]
        stage = _stage(rows, spans, k, A.shape[0])
        c = stage[2]
        back = _along(AF, L, rows, _forward(L, rows, mv_rows(A, rows[:c], x - x_new)), 0)
        for h in range(len(free)):
            x_new[free[h]] += back[h]
        if c < len(free):
            p, ok = _direction(A, b, AF, L, rows, free, x_new, stage, lam2, target)
            if not ok:
                return refused
            for h in range(len(free)):
                x_new[free[h]] += p[h]
        if s:
            now, most, moved = mv(A[:s], x_new), 0.0, 0.0
            for i in range(s):
                most, moved = max(most, abs(above[i])), max(moved, abs(now[i] - above[i]))
            if moved > JUMP_TOL * (1.0 + most):
                return refused
        within = True
        for i in free:
            if x_new[i] < lb[i] - BOUND_TOL or x_new[i] > ub[i] + BOUND_TOL:
                new[i] = -1 if x_new[i] < lb[i] else 1
                within = False
        if within:
            for i in free:
                x_new[i] = min(max(x_new[i], lb[i]), ub[i])
            return True, x_new, new, free, held, AF, L, rows, rank
    return refused


@njit(cache=True, inline="always")
def _signed(side: np.ndarray, held: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """side[held] * mu, in place in mu: each multiplier signed so that over tol is wrong."""
    for j in range(len(held)):
        mu[j] *= side[held[j]]
    return mu


@njit(cache=True, inline="always")
def _held_multipliers(
    A: np.ndarray,
    b: np.ndarray,
    AF: np.ndarray,
    L: np.ndarray,
    rows: np.ndarray,
    L0: np.ndarray,
    rows0: np.ndarray,
    free: np.ndarray,
    held: np.ndarray,
    side: np.ndarray,
    x: np.ndarray,
    stage: Stage,
    lam2: float,
    target: np.ndarray,
) -> tuple[np.ndarray, float]:
    """Step 3 of part 1: the held rates' multipliers at the stage's optimum on D, signed so
    that over tol is wrong (g = A_<k^T nu + E_W mu, g the stage's gradient), and tol. Where
    every row above has a pivot (c = s), nu solves L_P^T nu = (Q^T g_F)[:s]; else the
    multipliers are part 2's, P_WW mu = (P g)_W with P = Z_k Z_k^T the projection on what
    A[:s] leaves free, from all the columns' factor L0 (pivot rows rows0)."""
    s, e, c, _, norm = stage
    if norm:
        g = x - target
        error = g[:0]
    else:
        error = mv(A[s:e], x)
        for i in range(e - s):
            error[i] -= b[s + i]
        g = tmv(A[s:e], error)
        if lam2 > 0.0:
            for h in range(len(g)):
                g[h] += lam2 * x[h]
    most = 0.0
    for h in range(len(g)):
        most = max(most, abs(g[h]))
    tol = MULTIPLIER_TOL * (1.0 + most)
    if c == s:
        if norm:
            q = _coordinates(AF, L, rows, g[free], s)
        else:
            q = tmv(L[s:e, :s], error)
            if lam2 > 0.0:
                drift = _coordinates(AF, L, rows, x[free], s)
                for j in range(s):
                    q[j] += lam2 * drift[j]
        nu = _back_substitute(L, rows, q)
        mu = np.empty(len(held))
        for h in range(len(held)):
            t = g[held[h]]
            for j in range(s):
                t -= A[rows[j], held[h]] * nu[j]
            mu[h] = t
        return _signed(side, held, mu), tol
    Yt = np.empty((len(held), s))  # (L0_P^-1 A[:s, W])^T, a column at a time: P_WW = I - Y^T Y
    for h in range(len(held)):
        for j in range(s):
            Yt[h, j] = A[rows0[j], held[h]]
        _forward(L0, rows0, Yt[h])
    P = gram(Yt)
    for i in range(len(held)):
        for j in range(len(held)):
            P[i, j] = (1.0 if i == j else 0.0) - P[i, j]
    Pg = mv(Yt, _coordinates(A, L0, rows0, g, s))  # (part 2's normal equations;
    for h in range(len(held)):
        Pg[h] = g[held[h]] - Pg[h]
    F, ok = _cholesky(P, 0.0)  # else their least-norm solution, as unclear as the pivots
    return _signed(side, held, _solve(F, Pg) if ok else least_norm_solve(P, Pg, PIVOT_TOL)), tol


@njit(cache=True)
def _gram_search(
    A: np.ndarray,
    b: np.ndarray,
    spans: np.ndarray,
    x_posture: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    warm: np.ndarray,
    trail: np.ndarray,
    was_damped: bool,
) -> tuple[np.ndarray, np.ndarray, int, bool]:
    """`bounded_hierarchy` on the Cholesky factor of the free rates' Gram matrix (module
    docstring, part 1); `warm`: the previous tick's `trail`, or empty; `trail` (filled): the
    sides at the end of each stage; `was_damped`: `bounded_hierarchy`'s. Returns x, the
    sides, SETTLED, NOT_SETTLED or UNSURE (a level rank-deficient without bounds, or a
    pivot unclear: `_level_by_level` decides) and whether a level is damped (False where
    UNSURE)."""
    n, m = A.shape[1], A.shape[0]
    nlev = len(spans)
    stages = len(trail)
    start = warm[-1] if len(warm) == stages else np.zeros(0, dtype=np.int64)
    while True:
        x, side = _start(lb, ub, start)
        free, held, AF = _split(A, side)
        GF = gram(AF)
        L, rows, rank = lq_by_levels(AF, GF, len(free), spans)
        if rank >= 0 or len(start) == 0:
            break
        start = np.zeros(0, dtype=np.int64)  # a pivot unclear on the warm start's W: cold
    made = [(side.copy(), free, held, AF, L, rows, rank)]  # the factors of the W seen
    keys = [(_held_key(side), nlev)]
    L0, rows0, rank0 = L, rows, rank  # all the columns' factor, once made
    tests = len(free) < n and not was_damped  # (where the tick before was damped, this
    safe = tests and rank >= 0 and _safe(L, rows, spans)  # one likely is: no test passes)
    held0 = held  # (the start's held rates: all the columns' Gram matrix is GF plus theirs)
    G0 = np.zeros((0, 0)) if safe else _with_held(GF, A, held0)  # (not needed where safe)
    if safe or (tests and _conditioned(G0, n)):  # no level damped; the posture level has
        damping = np.zeros(nlev + 1)  # no freedom left where the stack (then of rank n)
        if m == n:  # has n rows
            damping[-1] = -1.0
        rank0 = -1
    else:  # the dampings are those without bounds
        if len(free) < n:
            L0, rows0, rank0 = lq_by_levels(A, G0, n, spans)
            _keep(made, keys, _unheld(A, L0, rows0, rank0), 0, nlev)
        if rank0 < 0:
            return x, side, UNSURE, False
        damping, regular = _damping_of(L0, rows0, spans, n)
        if not regular:
            return x, side, UNSURE, False
    decided = lb >= ub  # a held rate whose multiplier has the right sign on a level above
    status = SETTLED
    covered = nlev  # the levels of the factor at hand
    for k in range(nlev + 1):  # the levels, then the posture level
        lam2 = damping[k]
        row = k if k < nlev else stages - 1  # its row of the trail (the posture level's,
        # written whether or not it is solved, is the last: the final sides)
        if lam2 < 0.0:  # a level with no freedom left is not solved
            _set_row(trail, row, side)
            continue
        norm = k == nlev  # min ||x - x_posture||^2: A = I, undamped
        s = spans[k, 0] if k < nlev else m  # the level's first row
        settled = False
        needed = _levels(k, nlev)  # the levels of a factor the stage reads
        landed = False  # x is the stage's optimum on D (a jump's point): step 1 is nil
        guessing = len(warm) == stages  # try the previous tick's W at the stage's end instead
        if guessing and (norm or lam2 > 0.0):  # (`_jump`): at once where the stage's optimum
            guessing = False  # is unique (so is its W, but for degeneracy), else at the
            c = _stage(rows, spans, k, m)[2] if rank >= 0 else 0  # stage's first
            guess = warm[row]  # change of W; c: the pivots above, for `_jump`'s shortcut
            # (`_jump`'s arguments and results one by one: a tuple of them costs reference
            # counts, 2.5% of the search)
            jumped, xj, sj, fj, hj, AFj, Lj, rj, kj = _jump(
                A, b, spans, k, lam2, x_posture,  # (the stage's)
                x, side, decided, lb, ub, guess, c, made, keys,
            )  # fmt: skip
            if jumped:
                x, side, free, held, AF, L, rows, rank = xj, sj, fj, hj, AFj, Lj, rj, kj
                landed, covered = True, needed
        if covered < needed:
            free, held, AF, L, rows, rank = _factor_at(A, side, spans, made, keys, needed)
            covered = needed
        for _ in range(MAX_ITERATIONS):
            if rank < 0:
                return x, side, UNSURE, False
            f = len(free)
            stage = _stage(rows, spans, k, m)
            c, block = stage[2], -1  # (block: the free rate the step stops on)
            # an undamped level with a pivot for each row is met at D's optimum (a step that
            # no bound stops, or a jump): its gradient is then 0, and so are its multipliers
            met = lam2 == 0.0 and not norm and stage[3] == stage[1] - stage[0]
            if c < f and not landed:  # step 1 in D = Q[:, c:], damped towards x = 0
                p, ok = _direction(A, b, AF, L, rows, free, x, stage, lam2, x_posture)
                if not ok:
                    return x, side, UNSURE, False
                alpha, to = 1.0, 0  # step 2
                for h in range(f):
                    i = free[h]
                    if p[h] < 0.0 and x[i] + p[h] < lb[i]:
                        a = (lb[i] - x[i]) / p[h]
                        if a < alpha:
                            alpha, block, to = a, i, -1
                    elif p[h] > 0.0 and x[i] + p[h] > ub[i]:
                        a = (ub[i] - x[i]) / p[h]
                        if a < alpha:
                            alpha, block, to = a, i, 1
                alpha = max(alpha, 0.0)
                for h in range(f):
                    x[free[h]] += alpha * p[h]
                if block >= 0:
                    side[block] = to
                    x[block] = lb[block] if to < 0 else ub[block]
            landed = False
            if block < 0:  # step 3: the multipliers at the optimum on D
                if met or _all(decided, held):
                    settled = True
                    break
                unique = c == s  # every row above has a pivot: nu from the triangle
                if not unique and rank0 < 0:  # else part 2's multipliers, from all columns
                    if safe:
                        G0 = _with_held(GF, A, held0)
                    L0, rows0, rank0 = lq_by_levels(A, G0, n, spans)
                    _keep(made, keys, _unheld(A, L0, rows0, rank0), 0, nlev)
                    if rank0 < 0 or not _damping_of(L0, rows0, spans, n)[1]:
                        return x, side, UNSURE, False
                mu, tol = _held_multipliers(
                    A, b, AF, L, rows, L0, rows0, free, held, side, x, stage, lam2, x_posture
                )
                if guessing and _same(warm[row], side):  # (no jump back to the W a release
                    guessing = False  # leaves: its optimum on D is x, its multipliers these)
                worst, most = -1, tol  # the held rate whose multiplier has the most wrong sign
                for j in range(len(held)):
                    if not decided[held[j]] and mu[j] > most:
                        worst, most = held[j], mu[j]
                if worst >= 0:  # it leaves, with those nearly as wrong (a symmetric task's
                    share = 0.0 if c >= f else RELEASE_SHARE  # mirrored joints: one factor,
                    for j in range(len(held)):  # not one each); where D is empty, all
                        if not decided[held[j]] and mu[j] > tol and mu[j] >= share * most:
                            side[held[j]] = 0
                else:  # the level's optimum: its strictly held rates stay held below
                    for j in range(len(held)):  # (not where damped: that term leaves A_k x)
                        decided[held[j]] |= unique and lam2 == 0.0 and not norm and mu[j] < -tol
                    settled = True
                    break
            if guessing:
                guessing = False
                fewer = c - 1 if block >= 0 else c  # (a rate joined W: rank down 1 at most)
                jumped, xj, sj, fj, hj, AFj, Lj, rj, kj = _jump(
                    A, b, spans, k, lam2, x_posture,  # (the stage's)
                    x, side, decided, lb, ub, warm[row], fewer, made, keys,
                )  # fmt: skip
                if jumped:
                    x, side, free, held, AF, L, rows, rank = xj, sj, fj, hj, AFj, Lj, rj, kj
                    landed, covered = True, needed
                    continue
            free, held, AF, L, rows, rank = _factor_at(A, side, spans, made, keys, needed)
            covered = needed
        if not settled:
            status = NOT_SETTLED
        _set_row(trail, row, side)
    return x, side, status, bool(np.any(damping > 0.0))


@njit(cache=True)
def _level_by_level(
    A: np.ndarray,
    b: np.ndarray,
    ends: np.ndarray,
    x_posture: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    warm: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, int, bool]:
    """`bounded_hierarchy` level by level (module docstring, part 2); returns x, the sides,
    the status and whether a level is damped."""
    n = A.shape[1]
    Z = np.eye(n)  # the nullspace chain first: each level's rows, damping and directions
    chain, damping, spans = [Z], [0.0], [(0, 0)]  # (a first entry that types the lists)
    products = [Z]
    start = 0
    for end in ends:
        if end == start or Z.shape[1] == 0:
            continue
        AZ = np.ascontiguousarray(A[start:end] @ Z)
        lam2, ZN = _damping(AZ, Z)
        chain.append(Z)
        products.append(AZ)
        damping.append(lam2)
        spans.append((start, end))
        start = end
        Z = ZN
    x, side = _start(lb, ub, warm)
    status = SETTLED
    norm = bool(True)  # noqa: UP018 (`_level`'s flag not a literal: compiled once, not twice)
    for k in range(1, len(chain)):
        start, end = spans[k]
        Ak = np.ascontiguousarray(A[start:end])
        lam2 = damping[k]
        if not _level(Ak, b[start:end], lam2, x, chain[k], lb, ub, side, not norm, products[k]):
            status = NOT_SETTLED
    if Z.shape[1] > 0 and not _level(np.eye(0), x_posture, 0.0, x, Z, lb, ub, side, norm, Z):
        status = NOT_SETTLED  # the posture level: A = I, undamped, the last
    return x, side, status, max(damping) > 0.0


@njit(cache=True)
def cold_start(x: np.ndarray, lb: np.ndarray, ub: np.ndarray, trail: np.ndarray) -> None:
    """`trail` (in place) a warm start for a tick that has none: at the end of every stage,
    the bounds that x, the hierarchy's solution without bounds, crosses held (-1 below lb,
    +1 above ub). The result does not depend on it; the search starts nearer its end."""
    for i in range(len(x)):
        side = -1 if x[i] < lb[i] else (1 if x[i] > ub[i] else 0)
        for row in range(len(trail)):
            trail[row, i] = side


@njit(cache=True)
def level_projection(
    A: np.ndarray, b: np.ndarray, ends: np.ndarray, x_posture: np.ndarray, G: np.ndarray
) -> tuple[np.ndarray, bool]:
    """`qp_equality_solution` where its test of the whole stack declines (a singular value
    under SIGMA_SAFE) but no level is damped: every level met exactly with none under
    SIGMA_SAFE in what the levels above leave free (`_safe`, on all the columns' LQ factor
    by levels; the stack's own singular values also mix the levels' couplings). Then the
    hierarchy's solution is still x_posture's projection, x = x_p + Q L_P^-1 (b - A x_p)_P.
    G: A A^T (`gram`). Returns it and whether that applies."""
    spans = _spans(ends)
    L, rows, rank = lq_by_levels(A, G, A.shape[1], spans)
    if rank < 0 or not _safe(L, rows, spans):
        return x_posture, False
    residual = mv_rows(A, rows, x_posture)
    for i in range(rank):
        residual[i] = b[rows[i]] - residual[i]
    step = _along(A, L, rows, _forward(L, rows, residual), 0)
    return x_posture + step, True


@njit(cache=True)
def projection_first(
    A: np.ndarray,
    b: np.ndarray,
    ends: np.ndarray,
    B: np.ndarray,
    c1: np.ndarray,
    x_posture: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    trail: np.ndarray,
    damped: np.ndarray,
    v: np.ndarray,
) -> bool:
    """The warm-start policy of the QP's tick (`wbqp.tick.compiled_tick`, `QpSolver.finish`):
    where `trail` (the tick before's) holds no bound and the tick before was not damped
    (`damped[0]`, `bounded_hierarchy`'s), the hierarchy without bounds as one projection
    (`qp_equality_solution`, else `level_projection`). Returns whether that applies and is
    inside [lb, ub]: then v = its full velocity (`bounded_velocity`) and the trail is zeroed
    (the next warm start is cold). Where it applies and leaves the bounds, `trail` becomes
    `cold_start`'s for the active set. Where the trail holds bounds they likely bind again,
    and where the tick before was damped this one likely is (the projection then does not
    apply): nothing is tried, and the active set starts from the trail."""
    if damped[0] or np.any(trail[-1]):
        return False
    G = gram(A)  # (one Gram matrix for both)
    x, exact = qp_equality_solution(A, b, x_posture, G)
    if not exact:
        x, exact = level_projection(A, b, ends, x_posture, G)
    if exact and bounded_velocity(x, lb, ub, B, c1, v):
        trail[:] = 0
        return True
    if exact:
        cold_start(x, lb, ub, trail)
    return False


@njit(cache=True)
def stages(levels: int) -> int:
    """The rows of `bounded_hierarchy`'s trail for `levels` levels (len(ends)): each level's,
    then the posture level's."""
    return levels + 1


@njit(cache=True)
def bounded_hierarchy(
    A: np.ndarray,
    b: np.ndarray,
    ends: np.ndarray,
    x_posture: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    warm: np.ndarray,
    level_by_level: bool = False,
    was_damped: bool = False,
) -> tuple[np.ndarray, np.ndarray, int, bool]:
    """The levels A[ends[k-1]:ends[k]] x = b, then x = x_posture, in strict priority within
    lb <= x <= ub (module docstring). `warm`: an earlier solution's trail (below), or an
    empty 2-d array; `level_by_level`: skip the search over all levels at once;
    `was_damped`: whether that solution was damped (it returned True), then the dampings
    are computed at once, without first testing that no level is damped (`_safe`,
    `_conditioned`: they seldom pass on the tick after a damped one); the result is the
    same. Returns x, the trail, the status and whether a level is damped
    (`projection_first`'s `damped` for the next tick, and that tick's `was_damped`). The
    trail (`stages(len(ends))` rows, n columns) holds the side of each rate (-1 on its
    lower bound, +1 on its upper, 0 free) at the end of each stage of the search; its last
    row, those at the optimum."""
    n = len(x_posture)
    trail = np.zeros((stages(len(ends)), n), dtype=np.int64)
    status = UNSURE
    if not level_by_level:  # (bool(): where was_damped is omitted, its literal default
        x, side, status, damped = _gram_search(  # would compile the search once more)
            A, b, _spans(ends), x_posture, lb, ub, warm, trail, bool(was_damped)
        )
    if status == UNSURE:
        final = warm[-1] if len(warm) == len(trail) else np.zeros(0, dtype=np.int64)
        x, side, status, damped = _level_by_level(A, b, ends, x_posture, lb, ub, final)
        trail[:] = side
    for i in range(len(x)):
        x[i] = min(max(x[i], lb[i]), ub[i])
    return x, trail, status, damped

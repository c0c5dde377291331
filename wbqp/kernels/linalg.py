"""Small dense linear algebra for the hot path, compiled with numba.

Small matrices (6 x 6 Gram matrices of limb Jacobians, a 26-row task stack) are handled by
hand-written Cholesky factorisations: at these sizes LAPACK's call overhead dominates.

Pseudoinverse of a full-row-rank J (m x n, m <= n): J^+ = J^T (J J^T)^-1, exact. Damping
follows `singular_damping` of the smallest singular value s_min; to avoid an
eigen-decomposition every tick, s_min >= SIGMA_SAFE is first tested exactly by a Cholesky
factorisation of J J^T - SIGMA_SAFE^2 I; only when that fails is s_min computed, as the
square root of J J^T's smallest eigenvalue (`smallest_eigenvalue`: a Householder reduction
to tridiagonal form and a monotone step on it, 2 us on a 12 x 12 against LAPACK's 8).
"""

from __future__ import annotations

import numpy as np
from numba import njit

# Numerical filtering of the pseudoinverse (Maciejewski & Klein 1988; Nakamura's damped
# least squares): no damping while the smallest singular value is above SIGMA_SAFE, then a
# damping that grows smoothly to LAMBDA_MAX as it reaches zero.
SIGMA_SAFE = 0.01
LAMBDA_MAX = 0.03


@njit(cache=True)
def singular_damping(s_min: float) -> float:
    """lambda^2 = (1 - (s_min / SIGMA_SAFE)^2) LAMBDA_MAX^2 when s_min < SIGMA_SAFE, else 0."""
    return 0.0 if s_min >= SIGMA_SAFE else (1.0 - (s_min / SIGMA_SAFE) ** 2) * LAMBDA_MAX**2


SIGMA2 = SIGMA_SAFE * SIGMA_SAFE
RANK_TOL_QR = 1e-9  # relative pivot under which `nullspace_qr` calls a matrix rank-deficient
GRAM_PIVOT_TOL = 1e-12  # `gram_cholesky`: a pivot^2 under this, relative to its diagonal, is
# not clearly one (its rounding, about EPS of the diagonal, cannot tell a small pivot from none)
LQ_PIVOT_TOL = 1e-8  # `level_lq`: a row's remaining norm over this, relative to its own, pivots;
LQ_ZERO_TOL = 1e-10  # under this it is none (under the SVD's RANK_TOL); between, not clear
EPS = float(np.finfo(np.float64).eps)
NEWTON_STEPS = 12  # `smallest_eigenvalue`'s steps before it bisects
JACOBI_SWEEPS = 30  # `symmetric_eigen`'s most sweeps (it converges quadratically: a few)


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
    """The Cholesky factor L of the Gram matrix G = J J^T, and whether s_min(J) >=
    SIGMA_SAFE: exactly when G - SIGMA_SAFE^2 I is positive definite, i.e. when its
    Cholesky works. Where it does not, G is not factored and L is scratch."""
    L = np.zeros(G.shape)
    safe = cholesky_into(G, -SIGMA2, L) and cholesky_into(G, 0.0, L)
    return L, safe


@njit(cache=True)
def gram_damping(G: np.ndarray, L: np.ndarray) -> float:
    """lambda^2 for the Gram matrix G = J J^T (module docstring); L is scratch (it is left
    holding the factor of G - SIGMA_SAFE^2 I when that exists)."""
    if cholesky_into(G, -SIGMA2, L):
        return 0.0
    return singular_damping(np.sqrt(smallest_eigenvalue(G, SIGMA2)))


@njit(cache=True)
def symmetric_eigen(S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The eigenvalues w and orthonormal eigenvectors V (columns) of a symmetric S, S = V
    diag(w) V^T, by cyclic Jacobi rotations until the part off the diagonal is under EPS of
    S's norm. For the active set's few rows, where LAPACK's call, and its code when cold
    (tens of us on this VM), cost more than the work."""
    n = S.shape[0]
    A = S.copy()
    V = np.eye(n)
    norm2 = 0.0
    for i in range(n):
        for j in range(n):
            norm2 += A[i, j] * A[i, j]
    for _ in range(JACOBI_SWEEPS):
        off = 0.0
        for p in range(n):
            for q in range(p + 1, n):
                off += 2.0 * A[p, q] * A[p, q]
        if off <= EPS * EPS * norm2:
            break
        for p in range(n):
            for q in range(p + 1, n):
                if A[p, q] == 0.0:
                    continue
                theta = (A[q, q] - A[p, p]) / (2.0 * A[p, q])  # the rotation that zeroes
                t = 1.0 / (abs(theta) + np.sqrt(theta * theta + 1.0))  # A[p, q]: t = tan,
                if theta < 0.0:  # the smaller root of t^2 + 2 theta t - 1 = 0
                    t = -t
                c = 1.0 / np.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):  # A J, then J^T (A J), then V J
                    a, b = A[k, p], A[k, q]
                    A[k, p], A[k, q] = c * a - s * b, s * a + c * b
                for k in range(n):
                    a, b = A[p, k], A[q, k]
                    A[p, k], A[q, k] = c * a - s * b, s * a + c * b
                for k in range(n):
                    a, b = V[k, p], V[k, q]
                    V[k, p], V[k, q] = c * a - s * b, s * a + c * b
    w = np.empty(n)
    for i in range(n):
        w[i] = A[i, i]
    return w, V


@njit(cache=True)
def least_norm_solve(S: np.ndarray, r: np.ndarray, tol: float) -> np.ndarray:
    """S^+ r for a symmetric positive semidefinite S, its eigenvalues under tol times the
    largest taken as zero: the least-norm least-squares solution of S x = r."""
    w, V = symmetric_eigen(S)
    top = np.max(w) if len(w) else 0.0
    c = tmv(V, r)
    for i in range(len(c)):
        c[i] = c[i] / w[i] if w[i] > tol * top else 0.0
    return mv(V, c)


@njit(cache=True, fastmath=FAST)
def _tridiagonal(G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The diagonal d and subdiagonal e (e[k] = T[k+1, k]) of T = H^T G H, G symmetric, by
    Householder reflections (Golub & Van Loan, Algorithm 8.3.1): T has G's eigenvalues."""
    n = G.shape[0]
    A = G.copy()
    e = np.zeros(max(n - 1, 0))
    v, p = np.zeros(n), np.zeros(n)
    for k in range(n - 2):
        norm2 = 0.0
        for i in range(k + 1, n):
            norm2 += A[i, k] * A[i, k]
        if norm2 == 0.0:
            continue
        x0 = A[k + 1, k]
        alpha = -np.sqrt(norm2) if x0 >= 0.0 else np.sqrt(norm2)
        for i in range(k + 1, n):
            v[i] = A[i, k]
        v[k + 1] = x0 - alpha
        beta = 1.0 / (norm2 - x0 * alpha)  # 2 / (v^T v)
        vp = 0.0
        for i in range(k + 1, n):
            t = 0.0
            for j in range(k + 1, n):
                t += A[i, j] * v[j]
            p[i] = beta * t
            vp += v[i] * p[i]
        half = 0.5 * beta * vp
        for i in range(k + 1, n):
            p[i] -= half * v[i]
        for i in range(k + 1, n):
            for j in range(k + 1, n):
                A[i, j] -= v[i] * p[j] + p[i] * v[j]
        e[k] = alpha
    if n >= 2:
        e[n - 2] = A[n - 1, n - 2]
    d = np.empty(n)
    for k in range(n):
        d[k] = A[k, k]
    return d, e


@njit(cache=True, fastmath=FAST)
def _inverse_trace(d: np.ndarray, e: np.ndarray, x: float) -> float:
    """tr((T - x I)^-1) for T tridiagonal (diagonal d, subdiagonal e) from the pivots q_k of
    T - x I = L D L^T and their derivatives in x (tr = -sum_k q_k' / q_k), or -1 where a
    pivot is <= 0: by Sylvester's law, where x >= lambda_min(T)."""
    trace, q, dq = 0.0, 1.0, 0.0
    for k in range(len(d)):
        if k == 0:
            q, dq = d[0] - x, -1.0
        else:
            t = e[k - 1] * e[k - 1] / q
            dq = -1.0 + t * dq / q
            q = d[k] - x - t
        if q <= 0.0:
            return -1.0
        trace -= dq / q
    return trace


@njit(cache=True)
def smallest_eigenvalue(G: np.ndarray, upper: float) -> float:
    """min(max(lambda_min(G), 0), upper) for G symmetric, on `_tridiagonal`'s T. From x = 0,
    x <- x + 1 / tr((T - x I)^-1): a step s is at most lambda_min - x (each term of the trace
    is positive) and at least (lambda_min - x) / n, so x rises to lambda_min without
    crossing it, quadratically where lambda_min is isolated; after NEWTON_STEPS steps
    (a cluster at lambda_min), bisection on the bracket [x + s, x + n s] by `_inverse_trace`'s
    sign. To eps ||G||, the accuracy of LAPACK's eigensolvers (which also reduce G to T),
    without their call's cost."""
    d, e = _tridiagonal(G)
    n = len(d)
    scale = upper
    for k in range(n):
        radius = (abs(e[k - 1]) if k > 0 else 0.0) + (abs(e[k]) if k < n - 1 else 0.0)
        scale = max(scale, abs(d[k]) + radius)
    tol = EPS * scale
    x = 0.0
    for _ in range(NEWTON_STEPS):
        trace = _inverse_trace(d, e, x)
        if trace < 0.0:  # x = 0: G singular to rounding; else x reached lambda_min
            return x
        step = 1.0 / trace
        if x + step >= upper:
            return upper
        if step <= tol:
            return x + step
        x += step
    lo, hi = x, min(x + (n - 1) * step, upper)  # (x now the old x + s)
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if _inverse_trace(d, e, mid) < 0.0:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


@njit(cache=True)
def damped_factor_into(G: np.ndarray, L: np.ndarray) -> float:
    """lambda^2 for the Gram matrix G = J J^T (module docstring), and L (in place) the
    Cholesky factor of G + lambda^2 I."""
    lam2 = gram_damping(G, L)
    cholesky_into(G, lam2, L)
    return lam2


# Products written out: numba's `@` calls BLAS, whose overhead is several times the
# arithmetic of the small products here; above SMALL multiply-adds (`mm`; GRAM_BLAS for
# `gram`) BLAS is used.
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
def mv_rows(A: np.ndarray, rows: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A[rows] @ x, without the copy of those rows."""
    k = A.shape[1]
    y = np.zeros(len(rows))
    for i in range(len(rows)):
        t = 0.0
        for h in range(k):
            t += A[rows[i], h] * x[h]
        y[i] = t
    return y


GRAM_BLAS = 300_000  # `gram`'s multiply-adds above which BLAS is used (slower at 64 x 70)


@njit(cache=True, fastmath=FAST)
def tmv(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A.T @ x, by A's rows (no transposed copy)."""
    m, k = A.shape
    y = np.zeros(k)
    for i in range(m):
        a = x[i]
        for h in range(k):
            y[h] += A[i, h] * a
    return y


@njit(cache=True, fastmath=FAST)
def gram(J: np.ndarray) -> np.ndarray:
    """J @ J.T: its lower triangle four entries of a row at a time (each of J[i]'s entries
    loaded once for four products), mirrored; by BLAS above GRAM_BLAS multiply-adds."""
    m, k = J.shape
    if m * m * k > GRAM_BLAS:
        Jc = np.ascontiguousarray(J)
        return Jc @ Jc.T
    G = np.empty((m, m))
    for i in range(m):
        j = 0
        while j + 4 <= i + 1:
            t0 = t1 = t2 = t3 = 0.0
            for h in range(k):
                a = J[i, h]
                t0 += a * J[j, h]
                t1 += a * J[j + 1, h]
                t2 += a * J[j + 2, h]
                t3 += a * J[j + 3, h]
            G[i, j] = G[j, i] = t0
            G[i, j + 1] = G[j + 1, i] = t1
            G[i, j + 2] = G[j + 2, i] = t2
            G[i, j + 3] = G[j + 3, i] = t3
            j += 4
        while j <= i:
            t = 0.0
            for h in range(k):
                t += J[i, h] * J[j, h]
            G[i, j] = G[j, i] = t
            j += 1
    return G


@njit(cache=True)
def columns(J: np.ndarray, cols: np.ndarray, n: int) -> np.ndarray:
    """J[:, cols[:n]] (a copy)."""
    out = np.empty((J.shape[0], n))
    for i in range(J.shape[0]):  # (by rows: both arrays are row-major)
        for k in range(n):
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


@njit(cache=True, fastmath=FAST)
def _reflect(W: np.ndarray, r: int, v: np.ndarray, start: int, scale: float) -> None:
    """Row r of W times the reflection I - scale v v^T (scale = 2 / |v|^2; v zero before
    `start`), in place."""
    t = 0.0
    for i in range(start, len(v)):
        t += W[r, i] * v[i]
    t *= scale
    for i in range(start, len(v)):
        W[r, i] -= t * v[i]


@njit(cache=True, fastmath=FAST)
def nullspace_qr(B: np.ndarray, Z: np.ndarray) -> tuple[np.ndarray, bool]:
    """Z N, N an orthonormal basis (d x (d - m) columns) of the nullspace of B (m x d,
    m <= d), by Householder reflections of B^T applied to Z (n x d) from the right; and
    whether B has full row rank (a pivot over RANK_TOL_QR relative; otherwise Z N is not
    that nullspace's and the caller uses an SVD)."""
    m, d = B.shape
    n = Z.shape[0]
    C = np.ascontiguousarray(B.T).copy()  # d x m, reduced to R in place
    W = Z.copy()  # Z (I - 2 v v^T / |v|^2) ... for each reflector
    v = np.zeros(d)
    pivots = np.zeros(m)
    for j in range(m):
        norm = 0.0
        for i in range(j, d):
            norm += C[i, j] * C[i, j]
        norm = np.sqrt(norm)
        alpha = -norm if C[j, j] >= 0.0 else norm
        pivots[j] = abs(alpha)
        if norm == 0.0:
            continue
        for i in range(j, d):
            v[i] = C[i, j]
        v[j] -= alpha
        vnorm2 = 0.0
        for i in range(j, d):
            vnorm2 += v[i] * v[i]
        if vnorm2 == 0.0:
            continue
        scale = 2.0 / vnorm2
        for c in range(j, m):
            t = 0.0
            for i in range(j, d):
                t += v[i] * C[i, c]
            t *= scale
            for i in range(j, d):
                C[i, c] -= t * v[i]
        for r in range(n):
            _reflect(W, r, v, j, scale)
    largest = pivots.max() if m else 0.0
    full = True
    for j in range(m):
        if pivots[j] <= RANK_TOL_QR * max(1.0, largest):
            full = False
    return np.ascontiguousarray(W[:, m:]), full


@njit(cache=True, fastmath=FAST)
def gram_cholesky(G: np.ndarray, f: int, spans: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """The L of J's LQ factorisation J = L Q^T (Q orthonormal, f columns) from the Gram
    matrix G = J J^T, pivoting within each block of rows spans[k] = (start, end): the row
    of a block least explained by the pivots so far takes the next pivot, until f pivots
    or the block's rows are all pivoted or zero. L[j, c] is row j's entry on pivot c (every
    row, pivoted or not); returns L, each pivot's row, and the number of pivots, or -1
    where a block's best row is not clearly a pivot (its remaining diagonal under
    GRAM_PIVOT_TOL of its own: `level_lq` decides)."""
    m = G.shape[0]
    L = np.zeros((m, m))
    rows = np.full(m, -1)
    remaining = np.zeros(m)  # each row's diagonal less its part on the pivots so far
    pivoted = np.zeros(m, dtype=np.bool_)
    for j in range(m):
        remaining[j] = G[j, j]
    rank = 0
    for k in range(len(spans)):
        while rank < f:
            best, left, whole = -1, -1.0, 1.0  # the best row's share, left / whole, compared
            for j in range(spans[k, 0], spans[k, 1]):  # by products (no division per row)
                if not pivoted[j] and G[j, j] > 0.0 and remaining[j] * whole > left * G[j, j]:
                    best, left, whole = j, remaining[j], G[j, j]
            if best < 0:
                break
            if left <= GRAM_PIVOT_TOL * whole:
                return L, rows, -1
            d = np.sqrt(remaining[best])
            inverse = 1.0 / d
            L[best, rank] = d
            pivoted[best] = True
            rows[rank] = best
            for i in range(m):
                if not pivoted[i]:
                    t = G[i, best]
                    for c in range(rank):
                        t -= L[i, c] * L[best, c]
                    L[i, rank] = t * inverse
                    remaining[i] -= L[i, rank] * L[i, rank]
            rank += 1
    return L, rows[:rank].copy(), rank


@njit(cache=True, fastmath=FAST)
def level_lq(J: np.ndarray, spans: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """`gram_cholesky`'s (L, pivot rows, rank) of J J^T from J (m x f) itself, by Householder
    reflections of its rows from the right: the same pivoting, each row's remaining norm
    from its reflected entries (a sum of squares, not a difference: exact to about EPS of
    the row), so that a pivot is taken down to LQ_PIVOT_TOL of its row and a row under
    LQ_ZERO_TOL is none, as the SVD has it; -1 where a block's best row lies between.
    L's pivots are positive, as the Cholesky factor's."""
    m, f = J.shape
    W = np.ascontiguousarray(J).copy()  # row i's entries on Q's columns from `rank` on
    L = np.zeros((m, m))
    rows = np.full(m, -1)
    pivoted = np.zeros(m, dtype=np.bool_)
    whole = np.zeros(m)  # each row's squared norm
    for j in range(m):
        for h in range(f):
            whole[j] += J[j, h] * J[j, h]
    v = np.zeros(f)
    rank = 0
    for k in range(len(spans)):
        while rank < f:
            best, left, own = -1, -1.0, 1.0  # the best row's share, left / own (squared)
            for j in range(spans[k, 0], spans[k, 1]):
                if not pivoted[j] and whole[j] > 0.0:
                    # before the first pivot W is J: every share is exactly 1, a tie the
                    # lowest row wins, as in `gram_cholesky` (not a second sum's rounding)
                    rest = whole[j]
                    if rank > 0:
                        rest = 0.0
                        for h in range(rank, f):
                            rest += W[j, h] * W[j, h]
                    if rest * own > left * whole[j]:
                        best, left, own = j, rest, whole[j]
            if best < 0 or left <= LQ_ZERO_TOL * LQ_ZERO_TOL * own:
                break
            if left <= LQ_PIVOT_TOL * LQ_PIVOT_TOL * own:
                return L, rows, -1
            d = np.sqrt(left)  # the reflection taking W[best, rank:] to (-+d, 0, ...)
            alpha = -d if W[best, rank] >= 0.0 else d
            for h in range(rank, f):
                v[h] = W[best, h]
            v[rank] -= alpha
            scale = 2.0 / (2.0 * d * d - 2.0 * alpha * W[best, rank])  # 2 / |v|^2
            sign = -1.0 if alpha < 0.0 else 1.0  # L's pivot positive: Q's column negated
            for i in range(m):
                if pivoted[i]:  # (its rows of W are not read again)
                    continue
                if i == best:
                    L[i, rank] = d
                    continue
                _reflect(W, i, v, rank, scale)
                L[i, rank] = sign * W[i, rank]
            pivoted[best] = True
            rows[rank] = best
            rank += 1
    return L, rows[:rank].copy(), rank


@njit(cache=True)
def lq_by_levels(
    J: np.ndarray, G: np.ndarray, f: int, spans: np.ndarray
) -> tuple[np.ndarray, np.ndarray, int]:
    """J's LQ factor pivoting within levels, (L, pivot rows, rank; -1: not clear):
    `gram_cholesky` of its Gram matrix G = J J^T, or, where that cannot call a pivot,
    `level_lq` of J."""
    L, rows, rank = gram_cholesky(G, f, spans)
    if rank < 0:
        return level_lq(J, spans)
    return L, rows, rank

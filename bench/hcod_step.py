"""What a step of the active set would cost with an explicit orthogonal factor, against part
1's, at the sizes of tasks/hands_out_of_reach.yaml (docs/performance.md, "What it would
take"). Nothing here is in wbqp: the pieces of a search on the QR factorisation of A_F^T
(A_F the stack's columns of the free rates), kept with its whole Q and updated by Givens
rotations when W changes (the HCOD's idea, Escande, Mansard and Wieber), timed hot in
compiled loops (each the best of 5 x 20,000) on tick 234's call, and checked:

- part 1: `_factor` at a W (the split, the Gram matrix, `lq_by_levels`) and `_direction`;
- the QR of A_F^T made anew (Householder, Q accumulated), and Q[:, :t] from part 1's
  factor, A_F[pivots]^T L_P^-T;
- a rate that joins W: a row of A_F^T deleted (Golub and Van Loan's row deletion);
- a rate that leaves W: a row inserted;
- the hands level's direction in D = Q[:, c:], from the normal equations of its block of R,
  checked against part 1's `_direction` at the same W and point;
- the held rates' multipliers from R's triangle above the level.

    python bench/hcod_step.py
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

import wbqp.solvers.active_set as active_set
from wbqp.bench import recorded_calls
from wbqp.kernels.linalg import cholesky_into, cholesky_solve_into, gram, mv

ROOT = Path(__file__).resolve().parent.parent
FAST = {"reassoc", "contract"}
REPS = 20_000
TICK = 234  # the hands' slowest transition tick (docs/performance.md)
SIDE = {15: 1, 16: -1, 17: -1, 22: 1, 23: -1}  # a W of its search (bench/tail_ticks.py)
JOINS, LEAVES = 5, 16  # a free rate's place in F that joins W; a held rate that leaves


@njit(cache=True, fastmath=FAST)
def householder_qr(AT: np.ndarray, Q: np.ndarray, R: np.ndarray, v: np.ndarray) -> None:
    """AT (n x m) = Q R, Q (n x n) orthogonal, R (n x m) upper trapezoidal."""
    n, m = AT.shape
    w = np.empty(m)
    for i in range(n):
        for j in range(m):
            R[i, j] = AT[i, j]
        for j in range(n):
            Q[i, j] = 1.0 if i == j else 0.0
    for k in range(min(n - 1, m)):
        norm2 = 0.0
        for i in range(k, n):
            norm2 += R[i, k] * R[i, k]
        if norm2 == 0.0:
            continue
        alpha = -np.sqrt(norm2) if R[k, k] > 0 else np.sqrt(norm2)
        for i in range(k, n):
            v[i] = R[i, k]
        v[k] -= alpha
        beta = 2.0 / (norm2 - R[k, k] * R[k, k] + v[k] * v[k])
        w[k:] = 0.0
        for i in range(k, n):
            for j in range(k, m):
                w[j] += v[i] * R[i, j]
        for i in range(k, n):
            for j in range(k, m):
                R[i, j] -= beta * v[i] * w[j]
        R[k, k] = alpha  # (what the reflection leaves there, to rounding)
        R[k + 1 :, k] = 0.0
        for h in range(n):
            t = 0.0
            for i in range(k, n):
                t += Q[h, i] * v[i]
            for i in range(k, n):
                Q[h, i] -= beta * t * v[i]


@njit(cache=True)
def thin_q(AF: np.ndarray, L: np.ndarray, rows: np.ndarray, t: int, Q: np.ndarray) -> None:
    """Q[:, :t] = A_F[rows[:t]]^T L_P^-T (part 1's implicit Q, made explicit): row h solves
    L_P q = A_F[rows[:t], h] (active_set._forward)."""
    for h in range(AF.shape[1]):
        column = np.empty(t)
        for i in range(t):
            column[i] = AF[rows[i], h]
        Q[h, :t] = active_set._forward(L, rows, column)


@njit(cache=True, fastmath=FAST)
def delete_row(Q: np.ndarray, R: np.ndarray, k: int, Qo: np.ndarray, Ro: np.ndarray) -> None:
    """A^T = Q R (n x n, n x m) with row k of A^T deleted: Qo (n-1 x n-1), Ro (n-1 x m).
    Rotations in planes (i-1, i), i from the last, take Q's row k to e_0; G^T R is then
    upper Hessenberg, and without its first row upper trapezoidal. Q and R are overwritten."""
    n, m = R.shape
    for i in range(n - 1, 0, -1):
        a, b = Q[k, i - 1], Q[k, i]
        if b == 0.0:
            continue
        r = np.sqrt(a * a + b * b)
        c, s = a / r, b / r
        for h in range(n):
            x, y = Q[h, i - 1], Q[h, i]
            Q[h, i - 1], Q[h, i] = c * x + s * y, c * y - s * x
        for j in range(i - 1, m):
            x, y = R[i - 1, j], R[i, j]
            R[i - 1, j], R[i, j] = c * x + s * y, c * y - s * x
    for h in range(n):
        if h != k:
            for i in range(1, n):
                Qo[h if h < k else h - 1, i - 1] = Q[h, i]
    for i in range(1, n):
        for j in range(m):
            Ro[i - 1, j] = R[i, j]


@njit(cache=True, fastmath=FAST)
def insert_row(Q: np.ndarray, R: np.ndarray, a: np.ndarray, Qo: np.ndarray, Ro: np.ndarray) -> None:
    """A^T = Q R (n x n, n x m) with the row a appended to A^T: Qo (n+1 x n+1), Ro (n+1 x
    m). Rotations take a's entries into R's diagonal, one plane (i, n) each."""
    n, m = R.shape
    Qo[:, :] = 0.0
    Qo[:n, :n] = Q
    Qo[n, n] = 1.0
    Ro[:n] = R
    Ro[n] = a
    for i in range(min(n, m)):
        x, y = Ro[i, i], Ro[n, i]
        if y == 0.0:
            continue
        r = np.sqrt(x * x + y * y)
        c, s = x / r, y / r
        for j in range(i, m):
            u, v = Ro[i, j], Ro[n, j]
            Ro[i, j], Ro[n, j] = c * u + s * v, c * v - s * u
        for h in range(n + 1):
            u, v = Qo[h, i], Qo[h, n]
            Qo[h, i], Qo[h, n] = c * u + s * v, c * v - s * u


@njit(cache=True)
def direction(
    Q: np.ndarray, R: np.ndarray, c: int, s: int, e: int, residual: np.ndarray, p: np.ndarray
) -> None:
    """p = Q[:, c:] y, y minimising ||R[c:, s:e]^T y - residual|| (full column rank: the
    Cholesky factor of R[c:, s:e] R[c:, s:e]^T, wbqp.kernels.linalg's)."""
    block = R[c:, s:e]
    G = gram(block)
    F = np.empty(G.shape)
    cholesky_into(G, 0.0, F)
    y = mv(block, residual)
    cholesky_solve_into(F, y.reshape(-1, 1))
    p[:] = mv(Q[:, c:], y)


@njit(cache=True, fastmath=FAST)
def multipliers(
    Q: np.ndarray,
    R: np.ndarray,
    c: int,
    g_free: np.ndarray,
    A_held: np.ndarray,
    g_held: np.ndarray,
    mu: np.ndarray,
) -> None:
    """mu = g_W - A[:c, W]^T nu, nu solving R[:c, :c]^T nu = (Q^T g_F)[:c] (the rows above
    the level, their triangle of R)."""
    nu = np.empty(c)
    for i in range(c):
        t = 0.0
        for h in range(Q.shape[0]):
            t += Q[h, i] * g_free[h]
        for h in range(i):
            t -= R[h, i] * nu[h]
        nu[i] = t / R[i, i]
    for w in range(len(mu)):
        t = g_held[w]
        for i in range(c):
            t -= A_held[i, w] * nu[i]
        mu[w] = t


@njit(cache=False)
def _loop(piece: Any, args: tuple[Any, ...], reps: int) -> None:
    """piece(*args), reps times."""
    for _ in range(reps):
        piece(*args)


def best_us(piece: Any, *args: Any) -> float:
    """The compiled function piece's best time [us] on args, over 5 compiled loops of REPS
    calls."""
    _loop(piece, args, 10)
    best = np.inf
    for _ in range(5):
        start = time.perf_counter()
        _loop(piece, args, REPS)
        best = min(best, (time.perf_counter() - start) / REPS)
    return best * 1e6


@njit(cache=True)
def _delete_copy(Q: np.ndarray, R: np.ndarray, k: int, Qo: np.ndarray, Ro: np.ndarray) -> None:
    """delete_row on copies of Q and R (so that each call starts from the same factor)."""
    delete_row(Q.copy(), R.copy(), k, Qo, Ro)


@njit(cache=True)
def _copies(Q: np.ndarray, R: np.ndarray) -> None:
    """The copies `_delete_copy` makes, alone."""
    Q.copy()
    R.copy()


def main() -> None:
    calls, ticks = recorded_calls(ROOT / "tasks" / "hands_out_of_reach.yaml")
    (A, b, ends, _, _, _), _ = calls[ticks.index(TICK)]
    spans = active_set._spans(ends)
    n = A.shape[1]
    side = np.zeros(n, dtype=np.int64)
    for i, to in SIDE.items():
        side[i] = to
    free, _, AF, L, rows, rank = active_set._factor(A, side, spans, len(spans))
    AT = np.ascontiguousarray(AF.T)
    f, m = AT.shape
    s, e = spans[-1]  # the hands' rows
    c = s  # every row above has a pivot (as on tick 234)
    print(f"tick {TICK}: A_F {m} x {f} (W {sorted(SIDE)}), pivots {rank}, the hands' rows {s}:{e}")

    Q, R, v = np.empty((f, f)), np.empty((f, m)), np.empty(f)
    householder_qr(AT, Q, R, v)
    assert np.abs(Q @ R - AT).max() < 1e-12 and np.abs(Q.T @ Q - np.eye(f)).max() < 1e-12
    Qt = np.empty((f, rank))
    thin_q(AF, L, rows, rank, Qt)
    gap = np.abs(Qt.T @ Qt - np.eye(rank)).max()

    Qd, Rd = np.empty((f - 1, f - 1)), np.empty((f - 1, m))
    Qc, Rc = Q.copy(), R.copy()
    delete_row(Qc, Rc, JOINS, Qd, Rd)
    joined = np.delete(AT, JOINS, axis=0)
    assert (
        np.abs(Qd @ Rd - joined).max() < 1e-12 and np.abs(Qd.T @ Qd - np.eye(f - 1)).max() < 1e-12
    )
    assert np.abs(np.tril(Rd[:, : f - 1], -1)).max() == 0.0
    Qi, Ri = np.empty((f, f)), np.empty((f, m))
    column = np.ascontiguousarray(A[:, LEAVES])
    insert_row(Qd, Rd, column, Qi, Ri)
    assert np.abs(Qi @ Ri - np.vstack([joined, column])).max() < 1e-12

    # the direction at the W after the deletion, against part 1's there
    side2 = side.copy()
    side2[free[JOINS]] = 1
    x = np.zeros(n)
    for i in np.flatnonzero(side2):
        x[i] = 0.1 * side2[i]
    free2, _, AF2, L2, rows2, _ = active_set._factor(A, side2, spans, len(spans))
    stage = active_set._stage(rows2, spans, len(spans) - 1, m)
    p1, ok = active_set._direction(A, b, AF2, L2, rows2, free2, x, stage, 0.0, np.zeros(n))
    residual = b[s:e] - A[s:e] @ x
    p = np.empty(f - 1)
    Rd2 = Rd.copy()
    Qd2 = Qd.copy()
    direction(Qd2, Rd2, c, s, e, residual, p)
    agree = np.abs(p - p1).max() / np.abs(p1).max()
    assert ok and stage[2] == c and stage[3] == f - 1 - c and agree < 1e-9, agree
    g = np.random.default_rng(0).standard_normal(n)
    held = np.flatnonzero(side2)
    A_held = np.ascontiguousarray(A[:c][:, held])
    g_free, g_held, mu = (
        np.ascontiguousarray(g[free2]),
        np.ascontiguousarray(g[held]),
        np.empty(len(held)),
    )

    zero = np.zeros(n)
    timed: dict[str, tuple[Any, ...]] = {
        "part 1: a factor (`_factor`: the split, the Gram matrix, lq_by_levels)": (
            active_set._factor,
            A,
            side2,
            spans,
            len(spans),
        ),
        "part 1: the hands' direction (`_direction`)": (
            active_set._direction,
            A,
            b,
            AF2,
            L2,
            rows2,
            free2,
            x,
            stage,
            0.0,
            zero,
        ),
        f"the QR of A_F^T ({f} x {m}) made anew, Q accumulated": (householder_qr, AT, Q, R, v),
        f"Q[:, :{rank}] from part 1's factor": (thin_q, AF, L, rows, rank, Qt),
        "a rate joins W: a row deleted (with two copies)": (_delete_copy, Q, R, JOINS, Qd, Rd),
        "  the two copies alone": (_copies, Q, R),
        "a rate leaves W: a row inserted": (insert_row, Qd2, Rd2, column, Qi, Ri),
        f"the hands' direction with Q (d = {f - 1 - c})": (
            direction,
            Qd2,
            Rd2,
            c,
            s,
            e,
            residual,
            p,
        ),
        f"the multipliers of {len(held)} held rates": (
            multipliers,
            Qd2,
            Rd2,
            c,
            g_free,
            A_held,
            g_held,
            mu,
        ),
    }
    print(
        "checks: Q R = A_F^T and Q^T Q = I to 1e-12 after a deletion and an insertion; the\n"
        f"direction {agree:.1e} from part 1's (relative); Q[:, :t] from part 1's factor "
        f"{gap:.1e} off orthonormal"
    )
    print("| piece | us, hot |")
    for name, (piece, *args) in timed.items():
        print(f"| {name} | {best_us(piece, *args):.2f} |")


if __name__ == "__main__":
    main()

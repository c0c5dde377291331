"""ZMP planner and CoM planner: references that satisfy Eq. (26) exactly.

ZMP planner. The ZMP reference p_d sits at the centre of the stance foot's sole in single
support and moves between sole centres by a minimum-jerk (quintic) profile in double
support: it is inside the support polygon at every instant (a segment between two points
of the double-support hull lies in it) and twice continuously differentiable.

CoM planner: the analytic solution of the linear inverted pendulum, with the CoM on the
plane z = c_z, w_n^2 = g / c_z. On a segment where p_d is a polynomial P, every solution of
c - c''/w_n^2 = p_d (Eq. 26) is

    c(tau) = sum_k P^(2k)(tau) / w_n^(2k) + A e^(w_n (tau - T)) + B e^(-w_n tau),

so each segment satisfies (26) to rounding. The A, B of all segments follow from the CoM
and its velocity being continuous, the CoM starting at rest where it is, and no divergent
term on the last segment (the CoM converges over the last support). That is one condition
more than unknowns: the ZMP reference gets a smooth bump delta phi(tau) on the first double
support (phi = 64 s^3 (1 - s)^3, zero with two derivatives at both ends), the short move
against the first step that starts the CoM moving; delta is the extra unknown.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.polynomial import Polynomial

from wbqp.types import FloatArray

GRAVITY = 9.81  # [m/s^2]


def min_jerk_poly(a: FloatArray, b: FloatArray, duration: float) -> list[Polynomial]:
    """Per axis: a + (b - a) s(tau / T), s = 10 s^3 - 15 s^4 + 6 s^5."""
    s = Polynomial([0, 0, 0, 10, -15, 6]) if duration > 0 else Polynomial([1.0])
    scale = Polynomial([0, 1.0 / duration]) if duration > 0 else Polynomial([0.0])
    shape = s(scale)
    return [Polynomial([a[i]]) + (b[i] - a[i]) * shape for i in range(len(a))]


def _bump(duration: float) -> Polynomial:
    s = Polynomial([0, 1.0 / duration])
    return 64.0 * (s**3) * ((1 - s) ** 3)


def _particular(P: Polynomial, omega2: float) -> Polynomial:
    """sum_k P^(2k) / w^(2k): a polynomial solution of c - c''/w^2 = P."""
    out, term, k = P.copy(), P, 0
    while term.degree() >= 2:
        term, k = term.deriv(2), k + 1
        out = out + term / omega2**k
    return out


def _coef(P: Polynomial) -> FloatArray:
    """Coefficients for np.polyval (highest power first)."""
    return np.asarray(P.coef[::-1], dtype=float)


@dataclass
class LipmPlan:
    """Piecewise ZMP reference and CoM reference over segments starting at `t0` (2 axes)."""

    t0: FloatArray  # (N,) segment starts [s]
    durations: FloatArray  # (N,)
    zmp: list[list[Polynomial]]  # [segment][axis] p_d(tau)
    com: list[list[Polynomial]]  # [segment][axis] particular part of c(tau)
    A: FloatArray  # (N, 2)
    B: FloatArray  # (N, 2)
    omega: float
    c_z: float  # [m]

    def __post_init__(self) -> None:
        # coefficients (highest power first) of c_p, c_p', c_p'' and p_d per segment and axis,
        # for np.polyval: Polynomial objects are slow to evaluate tick after tick
        self._c = [
            [[_coef(P), _coef(P.deriv(1)), _coef(P.deriv(2))] for P in seg] for seg in self.com
        ]
        self._p = [[_coef(P) for P in seg] for seg in self.zmp]

    def _segment(self, t: float) -> tuple[int, float]:
        j = int(np.searchsorted(self.t0, t, side="right")) - 1
        j = min(max(j, 0), len(self.t0) - 1)
        return j, t - self.t0[j]

    def zmp_at(self, t: float) -> FloatArray:
        j, tau = self._segment(t)
        return np.array([np.polyval(self._p[j][i], tau) for i in range(2)])

    def com_at(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """c_d, c_d', c_d'' (3,) at time t [s]; z constant at c_z."""
        j, tau = self._segment(t)
        w, T = self.omega, self.durations[j]
        ea, eb = np.exp(w * (tau - T)), np.exp(-w * tau)
        c, v, a = np.zeros(3), np.zeros(3), np.zeros(3)
        for i in range(2):
            P, dP, ddP = self._c[j][i]
            A, B = self.A[j, i], self.B[j, i]
            c[i] = np.polyval(P, tau) + A * ea + B * eb
            v[i] = np.polyval(dP, tau) + w * (A * ea - B * eb)
            a[i] = np.polyval(ddP, tau) + w * w * (A * ea + B * eb)
        c[2] = self.c_z
        return c, v, a

    def tabulate(self, times: np.ndarray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """c_d (n, 3), c_d'' (n, 3) and p_d (n, 2) at every time of `times` at once: the
        values of `com_at` and `zmp_at`, segment by segment (a walk's references are
        known when it is planned)."""
        t = np.asarray(times, dtype=float)
        j = np.clip(np.searchsorted(self.t0, t, side="right") - 1, 0, len(self.t0) - 1)
        c, a, p = np.zeros((len(t), 3)), np.zeros((len(t), 3)), np.zeros((len(t), 2))
        c[:, 2] = self.c_z
        w = self.omega
        for seg in np.unique(j):
            mask = j == seg
            tau = t[mask] - self.t0[seg]
            ea, eb = np.exp(w * (tau - self.durations[seg])), np.exp(-w * tau)
            for i in range(2):
                P, _, ddP = self._c[seg][i]
                A, B = self.A[seg, i], self.B[seg, i]
                c[mask, i] = np.polyval(P, tau) + A * ea + B * eb
                a[mask, i] = np.polyval(ddP, tau) + w * w * (A * ea + B * eb)
                p[mask, i] = np.polyval(self._p[seg][i], tau)
        return c, a, p


def plan_com(
    zmp_segments: list[list[Polynomial]], durations: FloatArray, c0: FloatArray, c_z: float
) -> LipmPlan:
    """Solve for the CoM reference of the module docstring; c0 (3,) is the CoM at rest."""
    omega2 = GRAVITY / c_z
    w = float(np.sqrt(omega2))
    N = len(durations)
    t0 = np.concatenate([[0.0], np.cumsum(durations)[:-1]])
    bump = _bump(float(durations[0]))
    bump_p = _particular(bump, omega2)
    A_out, B_out = np.zeros((N, 2)), np.zeros((N, 2))
    zmp_out = [list(seg) for seg in zmp_segments]
    com_out: list[list[Polynomial]] = [[Polynomial([0.0])] * 2 for _ in range(N)]
    for i in range(2):
        parts = [_particular(zmp_segments[j][i], omega2) for j in range(N)]
        n_unknown = 2 * N + 1  # A_j, B_j, delta
        M = np.zeros((n_unknown, n_unknown))
        rhs = np.zeros(n_unknown)
        row = 0

        def homogeneous(j: int, tau: float, order: int) -> tuple[float, float]:
            T = durations[j]
            ea, eb = np.exp(w * (tau - T)), np.exp(-w * tau)
            return (w**order) * ea, ((-w) ** order) * eb

        # start at rest at c0
        for order, value in ((0, c0[i]), (1, 0.0)):
            a, b = homogeneous(0, 0.0, order)
            M[row, 0], M[row, 1] = a, b
            M[row, -1] = bump_p.deriv(order)(0.0) if order else bump_p(0.0)
            rhs[row] = value - (parts[0].deriv(order)(0.0) if order else parts[0](0.0))
            row += 1
        # continuity of c and c' between segments
        for j in range(N - 1):
            T = durations[j]
            for order in (0, 1):
                a, b = homogeneous(j, T, order)
                a1, b1 = homogeneous(j + 1, 0.0, order)
                M[row, 2 * j], M[row, 2 * j + 1] = a, b
                M[row, 2 * j + 2], M[row, 2 * j + 3] = -a1, -b1
                left = parts[j].deriv(order)(T) if order else parts[j](T)
                right = parts[j + 1].deriv(order)(0.0) if order else parts[j + 1](0.0)
                if j == 0:
                    M[row, -1] = bump_p.deriv(order)(T) if order else bump_p(T)
                rhs[row] = right - left
                row += 1
        # no divergent term on the last segment
        M[row, 2 * (N - 1)] = 1.0
        solution = np.linalg.solve(M, rhs)
        delta = solution[-1]
        A_out[:, i], B_out[:, i] = solution[0:-1:2], solution[1:-1:2]
        zmp_out[0][i] = zmp_segments[0][i] + delta * bump
        for j in range(N):
            com_out[j][i] = parts[j] + (delta * bump_p if j == 0 else 0.0)
    return LipmPlan(t0, np.asarray(durations, dtype=float), zmp_out, com_out, A_out, B_out, w, c_z)

"""The posture controller, Eq. (30), on the paper's simplified model (27)."""

from __future__ import annotations

import numpy as np
import pytest

from wbqp.control.posture import PostureController


def simulate(
    kp: float, kc: float, dt: float = 0.005, ticks: int = 2000
) -> tuple[np.ndarray, list[float]]:
    """Point mass: c' = u, p = c - c''/w^2 with c'' the change of u over one tick. The
    controller sees the ZMP and CoM acceleration one tick late. Returns the final error and,
    per tick, the residual of Eq. (30) written with the ZMP of the current tick."""
    omega_n2 = 9.81 / 0.88
    ctrl = PostureController(kp, kc, dt)
    c = np.array([0.02, -0.01, 0.88])  # 2 cm off the reference in x
    c_d, c_d_dot, p_d = np.array([0.0, 0.0, 0.88]), np.zeros(3), np.zeros(2)
    u_prev, p_prev, a_prev = np.zeros(3), c[:2].copy(), np.zeros(3)
    residuals = []
    for _ in range(ticks):
        u = ctrl.command(c_d, c_d_dot, p_d, c, p_prev, a_prev, omega_n2)
        a = (u - u_prev) / dt
        p = c[:2] - a[:2] / omega_n2  # the ZMP this tick's command produces
        law = c_d_dot[:2] - kp * (p_d - p) + kc * (c_d - c)[:2]
        residuals.append(float(np.max(np.abs(u[:2] - law))))
        c = c + u * dt
        u_prev, p_prev, a_prev = u, p, a
    return c_d - c, residuals


@pytest.mark.parametrize("kp, kc", [(1.0, 6.0), (3.0, 6.0), (5.5, 6.0), (0.0, 4.0)])
def test_eq30_holds_with_the_current_zmp_and_errors_decay(kp: float, kc: float) -> None:
    error, residuals = simulate(kp, kc)
    assert max(residuals) < 1e-12
    assert np.max(np.abs(error)) < 2e-5  # from 2 cm: decayed by 1000


def test_kp_above_kc_diverges() -> None:
    """The exact stability condition of (33)-(35) is k_c > k_p (docs/stability.md)."""
    error, _ = simulate(7.0, 6.0, ticks=3000)
    assert np.max(np.abs(error)) > 0.1

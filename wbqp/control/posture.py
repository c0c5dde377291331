"""Posture/walking controller, Eq. (28)-(30).

    e_p = p_d - p,    e_c = c_d - c,    u = c_d' - k_p e_p + k_c e_c        (horizontal x, y)

and u_z = c_d,z' + k_c e_c,z vertically (no ZMP term). u is the CoM velocity the resolution
must realise (Eq. 39); p is the measured multibody ZMP (wbqp.zmp).

Discrete time. The ZMP feeds through the CoM acceleration, p = c - c''/w_n^2 (Eq. 4), and
c'' is the change of u itself, so using the ZMP measured one tick late closes an explicit
loop of gain k_p / (w_n^2 dt) (18 for Talos at 200 Hz and k_p = 1): unstable. The law is
therefore solved for the ZMP of the current tick, predicted from the last measurement p_{k-1}
by the CoM's move since then and the change of CoM acceleration the command makes,

    p_k(u) = p_{k-1} + (c_k - c_{k-1}) - (c''_k(u) - c''_{k-1}) / w_n^2,
    c''_k(u) = (u - u_{k-1}) / dt,

and Eq. (30) with p = p_k(u) is linear in u. For a point mass this is Eq. (30) exactly (the
implicit Euler step of its continuous-time loop); the multibody parts of the ZMP enter
through the measurement.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from wbqp.types import FloatArray


@njit(cache=True)
def posture_law(
    c_d: np.ndarray,
    c_d_dot: np.ndarray,
    p_d: np.ndarray,
    c: np.ndarray,
    p_prev: np.ndarray,
    c_ddot_prev: np.ndarray,
    omega_n2: float,
    kp: float,
    kc: float,
    dt: float,
    u_prev: np.ndarray,
    c_prev: np.ndarray,
) -> np.ndarray:
    """u = c_d' + k_c e_c - k_p (p_d - p_k(u)), solved for u (module docstring)."""
    u = np.empty(3)  # (element by element: no temporary arrays)
    for i in range(3):
        u[i] = c_d_dot[i] + kc * (c_d[i] - c[i])
    beta = kp / (omega_n2 * dt)
    for i in range(2):
        p_free = p_prev[i] + (c[i] - c_prev[i]) + (c_ddot_prev[i] + u_prev[i] / dt) / omega_n2
        u[i] = (u[i] - kp * (p_d[i] - p_free)) / (1.0 + beta)
    return u


@dataclass
class PostureController:
    kp: float  # ZMP gain k_p [1/s]
    kc: float  # CoM gain k_c [1/s]
    dt: float  # control period [s]
    u_prev: FloatArray = field(default_factory=lambda: np.zeros(3))  # u_{k-1} [m/s]
    c_prev: FloatArray | None = None  # c_{k-1} [m]

    def command(
        self,
        c_d: FloatArray,
        c_d_dot: FloatArray,
        p_d: FloatArray,
        c: FloatArray,
        p_prev: FloatArray,
        c_ddot_prev: FloatArray,
        omega_n2: float,
    ) -> FloatArray:
        """u (3,) [m/s] from the references, the CoM c, and the ZMP p_{k-1} and CoM
        acceleration c''_{k-1} measured one tick earlier; omega_n2 = g / c_z [1/s^2]."""
        c_prev = c if self.c_prev is None else self.c_prev
        u = posture_law(
            c_d,
            c_d_dot,
            p_d,
            c,
            p_prev,
            c_ddot_prev,
            omega_n2,
            self.kp,
            self.kc,
            self.dt,
            self.u_prev,
            c_prev,
        )
        self.u_prev, self.c_prev = u, c.copy()
        return np.asarray(u)

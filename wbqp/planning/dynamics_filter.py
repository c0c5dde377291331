"""The dynamics filter (an addition, after Kajita et al., ICRA 2003): the CoM reference
corrected for the ZMP's departure from the linear inverted pendulum.

The CoM planner (wbqp.planning.lipm) makes c_d, p_d with c_d - c_d''/w_n^2 = p_d (Eq. 26).
A multibody robot that tracks c_d puts its ZMP at p = c_d - c_d''/w_n^2 + delta: its swing
leg, vertical motion and angular momentum move the ZMP by delta (wbqp.zmp.ZmpMeter.departure,
measured on a kinematic run of the plan). The corrected reference c_d + dc, with

    dc - dc''/w_n^2 = -delta,    dc = 0 a tick before the walk and a tick after it,

puts the ZMP back on p_d to first order (delta barely changes with a CoM shift of a few
millimetres: a second pass changes the kinematic ZMP error by 0.2 mm RMS on the Talos
walk). On the tick grid, dc'' is the central second difference: a tridiagonal system.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_banded

from wbqp.planning.lipm import GRAVITY
from wbqp.types import FloatArray


def com_offset(
    delta: FloatArray, dt: float, c_z: float, free_end: bool = False
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """dc, its secant rate over the next tick (0 on the last row) and dc'' (each (n, 2)) for
    the departure delta (n, 2) [m] at ticks of period dt [s], CoM height c_z [m]; with
    `free_end`, dc a tick after the last row is the last row's (nothing follows to start
    from dc = 0: the task's last phase) instead of 0."""
    delta = np.asarray(delta, dtype=float)
    n = len(delta)
    r = c_z / (GRAVITY * dt * dt)  # 1 / (w_n^2 dt^2)
    bands = np.zeros((3, n))
    bands[0, 1:] = -r
    bands[1] = 1.0 + 2.0 * r
    bands[2, :-1] = -r
    if free_end:
        bands[1, -1] = 1.0 + r
    dc = np.asarray(solve_banded((1, 1), bands, -delta))
    rate = np.zeros_like(dc)
    rate[:-1] = (dc[1:] - dc[:-1]) / dt
    return dc, rate, (dc + delta) * GRAVITY / c_z

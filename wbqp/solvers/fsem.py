"""The paper's analytic resolution: CoM Jacobian with fully specified embedded motions.

Base limb 1 is the stance foot (x_1' = 0). Every other limb i with a desired twist x_i,d'
is embedded (Eq. 10): its joints follow q_i' = J_i^+ (x_i' + X_i1 J_1 q_1'). The CoM rate
then depends on q_1' alone (Eq. 19-21),

    J_fsem = -J_v1 + [r_c1 x] J_w1 + J_c1 + sum_i J_ci J_i^+ X_i1 J_1,    r_c1 = c - r_1,

and with the body orientation row w_o = -J_w1 q_1' (Eq. 22) the base limb's rates are

    q_1,d' = [J_fsem; -J_w1]^+ [u - sum_i J_ci J_i^+ x_i,d'; w_o,d]     (Eq. 22, 23, 39),

the other limbs' by Eq. (24), and the body twist by Eq. (16). Limbs held still keep
q_i' = 0 and so move with the body. Pseudoinverses are damped only near singularities
(`wbqp.kernels.linalg.singular_damping`). The arithmetic is `fsem_rates`, compiled.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from wbqp.command import Command
from wbqp.kernels.linalg import (
    cholesky_solve_into,
    damped_factor_into,
    gram,
    mv,
)
from wbqp.kinematics import Kinematics
from wbqp.robot import Robot
from wbqp.roles import CONTACT, HOLD, TARGET
from wbqp.solvers import Solution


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


class FsemSolver:
    name = "fsem"

    def __init__(self, robot: Robot) -> None:
        self.cols, self.ncols = robot.limb_cols, robot.limb_ncols

    def solve(self, kin: Kinematics, cmd: Command, dt: float) -> Solution:
        v = fsem_rates(
            kin.Jf,
            kin.Jcom,
            kin.positions,
            kin.r_o,
            kin.R_o,
            kin.c,
            self.cols,
            self.ncols,
            cmd.base_index,
            cmd.role_codes,
            cmd.twists,
            cmd.com_velocity,
            cmd.body_angular_velocity,
        )
        return Solution(v)

"""The paper's analytic resolution: CoM Jacobian with fully specified embedded motions.

Base limb 1 is the stance foot (x_1' = 0). Every other limb i with a desired twist x_i,d'
is embedded (Eq. 10): its joints follow q_i' = J_i^+ (x_i' + X_i1 J_1 q_1'). The CoM rate
then depends on q_1' alone (Eq. 19-21),

    J_fsem = -J_v1 + [r_c1 x] J_w1 + J_c1 + sum_i J_ci J_i^+ X_i1 J_1,    r_c1 = c - r_1,

and with the body orientation row w_o = -J_w1 q_1' (Eq. 22) the base limb's rates are

    q_1,d' = [J_fsem; -J_w1]^+ [u - sum_i J_ci J_i^+ x_i,d'; w_o,d]     (Eq. 22, 23, 39),

the other limbs' by Eq. (24), and the body twist by Eq. (16). Limbs held still keep
q_i' = 0 and so move with the body. Pseudoinverses are damped only near singularities
(`wbqp.linalg.damped_pinv`).
"""

from __future__ import annotations

import numpy as np

from wbqp.kinematics import Kinematics, skew
from wbqp.linalg import damped_pinv
from wbqp.robot import Robot
from wbqp.solvers import Solution
from wbqp.tasks import Command


class FsemSolver:
    name = "fsem"

    def __init__(self, robot: Robot) -> None:
        self.nv = robot.model.nv

    def solve(self, kin: Kinematics, cmd: Command, dt: float) -> Solution:
        base = cmd.base_limb
        J_1 = kin.J(base)
        J_v1, J_w1 = J_1[:3], J_1[3:]
        r_c1 = kin.c - kin.r(base)
        J_fsem = -J_v1 + skew(r_c1) @ J_w1 + kin.Jc(base)  # Eq. (21), base-limb terms
        c_fsem_d = cmd.com_velocity.copy()  # Eq. (39): u takes the place of c_d'
        embedded = []
        for limb, x_d in cmd.embedded.items():
            J_plus = damped_pinv(kin.J(limb))
            X_i1 = kin.X_i1(limb, base)
            Jc_Jplus = kin.Jc(limb) @ J_plus
            J_fsem += Jc_Jplus @ X_i1 @ J_1  # Eq. (21), embedded terms
            c_fsem_d -= Jc_Jplus @ x_d  # Eq. (23)
            embedded.append((limb, J_plus, X_i1, x_d))
        A = np.vstack([J_fsem, -J_w1])
        b = np.concatenate([c_fsem_d, cmd.body_angular_velocity])
        q1_dot = damped_pinv(A) @ b  # Eq. (22)
        v = np.zeros(self.nv)
        v[kin.limbs[base].idx_v] = q1_dot
        J1_q1 = J_1 @ q1_dot
        for limb, J_plus, X_i1, x_d in embedded:
            v[kin.limbs[limb].idx_v] = J_plus @ (x_d + X_i1 @ J1_q1)  # Eq. (24)
        v[:6] = kin.base_limb_body_map(base) @ q1_dot  # Eq. (16), x_1' = 0
        return Solution(v)

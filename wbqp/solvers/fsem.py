"""The paper's analytic resolution: CoM Jacobian with fully specified embedded motions.

Base limb 1 is the stance foot (x_1' = 0). Every other limb i with a desired twist x_i,d'
is embedded (Eq. 10): its joints follow q_i' = J_i^+ (x_i' + X_i1 J_1 q_1'). The CoM rate
then depends on q_1' alone (Eq. 19-21),

    J_fsem = -J_v1 + [r_c1 x] J_w1 + J_c1 + sum_i J_ci J_i^+ X_i1 J_1,    r_c1 = c - r_1,

and with the body orientation row w_o = -J_w1 q_1' (Eq. 22) the base limb's rates are

    q_1,d' = [J_fsem; -J_w1]^+ [u - sum_i J_ci J_i^+ x_i,d'; w_o,d]     (Eq. 22, 23, 39),

the other limbs' by Eq. (24), and the body twist by Eq. (16). Limbs held still keep
q_i' = 0 and so move with the body. Pseudoinverses are damped only near singularities
(`wbqp.linalg.singular_damping`). The arithmetic is `wbqp.fast.fsem_rates`, compiled.
"""

from __future__ import annotations

from wbqp.command import Command
from wbqp.fast import fsem_rates
from wbqp.kinematics import Kinematics
from wbqp.robot import Robot
from wbqp.solvers import Solution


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

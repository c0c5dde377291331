"""Integrating one tick and holding the contacts exactly.

Integrating q (+) v dt follows the contact constraints to first order only. After each
step the free-flyer is moved so that the base limb's end frame is exactly on its reference
placement (re-anchoring: joints unchanged), and the other support foot is brought back
onto its placement by one Newton step on its own leg's joints (the correction is of the
order of the integration error, 1e-6 rad; it is clipped to the joint limits).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from wbqp.kernels.linalg import lu_solve, mm, mv
from wbqp.kernels.so3 import log3_error, quat_to_rotation, rotation_to_quat
from wbqp.kinematics import Kinematics
from wbqp.robot import Robot
from wbqp.scenario import References
from wbqp.tree import chain_placement, integrate
from wbqp.types import FloatArray


class ContactKeeper:
    def __init__(self, robot: Robot) -> None:
        self.q_min = robot.model.lowerPositionLimit
        self.q_max = robot.model.upperPositionLimit
        self.cols, self.ncols = robot.limb_cols, robot.limb_ncols

    def step(
        self, q: FloatArray, v: FloatArray, dt: float, refs: References, kin: Kinematics
    ) -> FloatArray:
        """q (+) v dt with the base limb re-anchored and the other support foot back in place.

        Re-anchoring moves the whole robot by one rigid transform C, so the other foot then
        sits at C M. One Newton step on its leg, with the leg's world-aligned Jacobian of this
        tick (`kin`, one step of 1e-3 rad away), brings an integration error of 1e-6 m under
        1e-10 m."""
        t = kin.tree
        return advance(
            t.joints,
            t.axes,
            t.placements,
            t.frame_joints,
            t.frame_placements,
            q,
            v,
            dt,
            refs.base_index,
            refs.foot_index,
            refs.ref_rot,
            refs.ref_pos,
            kin.Jf,
            self.cols,
            self.ncols,
            self.q_min,
            self.q_max,
        )


@njit(cache=True)
def advance(
    joints: np.ndarray,
    axes: np.ndarray,
    placements: np.ndarray,
    frame_joints: np.ndarray,
    frame_placements: np.ndarray,
    q: np.ndarray,
    v: np.ndarray,
    dt: float,
    base: int,
    foot: int,
    ref_R: np.ndarray,
    ref_p: np.ndarray,
    Jf: np.ndarray,
    cols: np.ndarray,
    ncols: np.ndarray,
    q_min: np.ndarray,
    q_max: np.ndarray,
) -> np.ndarray:
    """`ContactKeeper.step`: limb frames `base` (re-anchored) and `foot` (-1: none, single
    support) of wbqp.tree's frames; `Jf` this tick's frame Jacobians, `cols` the limbs'
    velocity columns."""
    out = integrate(joints, q, v, dt)
    R, p = chain_placement(
        joints, axes, placements, out, frame_joints[base], frame_placements[base]
    )
    R_C = mm(ref_R[base], R.T)  # C = M_ref M^-1
    p_C = ref_p[base] - mv(R_C, p)
    R_b = quat_to_rotation(out[3], out[4], out[5], out[6])
    if foot >= 0:
        R_f, p_f = chain_placement(
            joints, axes, placements, out, frame_joints[foot], frame_placements[foot]
        )
        error = np.empty(6)
        error[:3] = ref_p[foot] - (mv(R_C, p_f) + p_C)
        error[3:] = log3_error(ref_R[foot], mm(R_C, R_f))
        n = ncols[foot]
        J = np.empty((6, n))
        for k in range(n):
            for e in range(6):
                J[e, k] = Jf[foot, e, cols[foot, k]]
        step = lu_solve(J, error)
        for k in range(n):
            i = cols[foot, k] + 1  # revolute joints: q index = v index + 1 (the quaternion)
            out[i] = min(max(out[i] + step[k], q_min[i]), q_max[i])
    x, y, z = out[0], out[1], out[2]
    for i in range(3):
        out[i] = R_C[i, 0] * x + R_C[i, 1] * y + R_C[i, 2] * z + p_C[i]
    out[3:7] = rotation_to_quat(mm(R_C, R_b))
    return out

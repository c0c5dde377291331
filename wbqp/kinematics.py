"""Limb kinematics of the floating-base humanoid, Eq. (5)-(15), as one per-tick snapshot.

Paper symbol -> code name (all world-frame quantities are expressed in the world frame):

==================  ==========================================================================
 r_o, R_o            `r_o`, `R_o`: body (base) position and orientation
 x_i', J_i           limb end twist [v; w] at the end frame origin, `J(i)` = X_o ^oJ_i (6 x n_i)
 q_i'                the limb's columns `Limb.idx_v` of the velocity vector
 X_i, X_o, X_i1      `X_i(i)`, `X_o()`, `X_i1(i, base)` (Eq. 7, 8, 11)
 c                   `c`: the CoM (Eq. 12)
 mu_ik               `mass_influence()` (Eq. 15)
 ^oc_i               `limb_com(i)`: sum_k mu_ik ^oc_ik in the body frame (Eq. 12)
 J_ci                `Jc(i)` = R_o ^oJ_ci (3 x n_i, Eq. 14)
==================  ==========================================================================

The free-flyer velocity is pinocchio's: v[:6] = [R_o^T r_o'; R_o^T w_o] (body frame); the
paper's body twist is x_o' = [r_o'; w_o] in the world frame (`body_twist_to_v`).
Eq. (12) as written omits the body link's own mass: here c = r_o + R_o (mu_o ^oc_o + sum_i ^oc_i),
where mu_o ^oc_o is the (constant) contribution of the body and everything welded to it.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from wbqp.robot import Limb, Robot
from wbqp.tree import Tree, tree_kinematics
from wbqp.types import LIMBS, FloatArray, LimbName

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def skew(r: FloatArray) -> FloatArray:
    """[r x]: the cross-product matrix, [r x] a = r x a."""
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def motion_transform(r: FloatArray) -> FloatArray:
    """[[I, [r x]], [0, I]]: the shape of X_i (Eq. 7) and X_i1 (Eq. 11)."""
    X = np.eye(6)
    X[:3, 3:] = skew(r)
    return X


class Kinematics:
    """Everything the resolutions need about configuration `q`, computed once per tick by
    one compiled call (`wbqp.tree.tree_kinematics`, checked against pinocchio)."""

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        self.model = robot.model
        self.limbs: dict[LimbName, Limb] = robot.limbs
        self.q: FloatArray = robot.q_nominal.copy()
        self._index = {name: i for i, name in enumerate(LIMBS)}
        self.tree = Tree.of(self.model, [self.limbs[name].frame_id for name in LIMBS])
        nj, nf, nv = self.model.njoints, len(self.limbs), self.model.nv
        self.oR = np.zeros((nj, 3, 3))  # joint frames in the world
        self.op = np.zeros((nj, 3))
        self.oa = np.zeros((nj, 3))  # revolute axes in the world
        self.Jf = np.zeros((nf, 6, nv))  # frame Jacobians, LIMBS order
        self.positions = np.zeros((nf, 3))  # end-frame positions, LIMBS order
        self.rotations = np.zeros((nf, 3, 3))  # end-frame orientations
        self.c = np.zeros(3)  # CoM [m], Eq. (12)
        self.Jcom = np.zeros((3, nv))  # whole-body CoM Jacobian, c' = Jcom v
        self.R_o = self.oR[1]  # body orientation and position (views)
        self.r_o = self.op[1]
        self.update(self.q)

    def update(self, q: FloatArray) -> None:
        """Forward kinematics, frame Jacobians, CoM and CoM Jacobian at `q`."""
        self.q = q
        t = self.tree
        tree_kinematics(
            t.joints,
            t.axes,
            t.placements,
            t.inertias,
            t.frame_joints,
            t.frame_placements,
            q,
            self.oR,
            self.op,
            self.oa,
            self.positions,
            self.rotations,
            self.Jf,
            self.c,
            self.Jcom,
        )

    def base_limb_body_map(self, base: LimbName) -> FloatArray:
        """Eq. (16) with x_1' = 0 as a matrix (6 x n_1): v[:6] = B q_1', the free-flyer
        velocity that keeps the base limb's end frame still while its joints move."""
        J_1 = self.J(base)
        x_o = -motion_transform(self.r(base) - self.r_o) @ J_1
        R_T = self.R_o.T
        return np.vstack([R_T @ x_o[:3], R_T @ x_o[3:]])

    def body_twist_to_v(self, x_o_dot: FloatArray) -> FloatArray:
        """World twist [r_o'; w_o] of the body -> pinocchio's free-flyer velocity v[:6]."""
        R = self.R_o
        return np.concatenate([R.T @ x_o_dot[:3], R.T @ x_o_dot[3:]])

    # ---------------------------------------------------------------- limbs
    def placement(self, limb: LimbName) -> pin.SE3:
        """World placement of the limb's end frame (a copy)."""
        i = self._index[limb]
        return pin.SE3(self.rotations[i], self.positions[i])

    def r(self, limb: LimbName) -> FloatArray:
        """World position of the limb's end point, r_o + R_o ^or_i."""
        return np.asarray(self.positions[self._index[limb]])

    def frame_jacobian(self, limb: LimbName) -> FloatArray:
        """Whole-body Jacobian (6 x nv) of the end frame's world twist, x_i' = J v (Eq. 6)."""
        return np.asarray(self.Jf[self._index[limb]])

    def J(self, limb: LimbName) -> FloatArray:
        """J_i = X_o ^oJ_i (6 x n_i): the end twist due to the limb's own joints (Eq. 5, 8)."""
        return np.asarray(self.Jf[self._index[limb]][:, self.limbs[limb].idx_v])

    def Jc(self, limb: LimbName) -> FloatArray:
        """J_ci = R_o ^oJ_ci (3 x n_i): the CoM rate due to the limb's joints (Eq. 13, 14)."""
        return self.Jcom[:, self.limbs[limb].idx_v]

    def X_o(self) -> FloatArray:
        """Eq. (8)."""
        X = np.zeros((6, 6))
        X[:3, :3] = X[3:, 3:] = self.R_o
        return X

    def X_i(self, limb: LimbName) -> FloatArray:
        """Eq. (7): x_o' = X_i (x_i' - J_i q_i')."""
        return motion_transform(self.r(limb) - self.r_o)

    def X_i1(self, limb: LimbName, base: LimbName) -> FloatArray:
        """Eq. (11): X_i^-1 X_1 = [[I, [(r_1 - r_i) x]], [0, I]]."""
        return motion_transform(self.r(base) - self.r(limb))

    # ---------------------------------------------------------------- Eq. (12)-(15)
    def mass_influence(self) -> FloatArray:
        """mu_k = m_k / m for every body of the reduced model (Eq. 15); index 0 is the world."""
        masses = np.array([inertia.mass for inertia in self.model.inertias])
        return np.asarray(masses / masses.sum())

    def _bodies(self, limb: Limb) -> list[int]:
        first = self.model.getJointId(limb.joint_names[0])
        return list(self.model.subtrees[first])

    def limb_com(self, limb: LimbName) -> FloatArray:
        """^oc_i = sum_k mu_ik ^oc_ik: the limb's mass-weighted CoM in the body frame (Eq. 12)."""
        mu = self.mass_influence()
        total = np.zeros(3)
        for k in self._bodies(self.limbs[limb]):
            c_k = self.op[k] + self.oR[k] @ self.model.inertias[k].lever
            total += mu[k] * self.R_o.T @ (c_k - self.r_o)
        return total

    def body_com(self) -> FloatArray:
        """mu_o ^oc_o: the body's own (constant) term of Eq. (12), in the body frame."""
        mu = self.mass_influence()
        return np.asarray(mu[1] * self.model.inertias[1].lever)

    def com_rate(self, x_o_dot: FloatArray, q_dot: dict[LimbName, FloatArray]) -> FloatArray:
        """Eq. (13): c' = r_o' + w_o x (c - r_o) + sum_i J_ci q_i'."""
        rate = x_o_dot[:3] + np.cross(x_o_dot[3:], self.c - self.r_o)
        for limb, qd in q_dot.items():
            rate = rate + self.Jc(limb) @ qd
        return np.asarray(rate)

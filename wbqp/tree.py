"""The reduced model's kinematic tree as arrays, and its compiled kinematics.

pinocchio builds the model and stays the reference (tests/test_tree.py checks every output
against it to 1e-12); the tick computes with these kernels, which fill preallocated arrays
in one call instead of a dozen pinocchio calls and copies.

Joints are in pinocchio's order (a parent before its children): 0 the universe, 1 the
free-flyer, then revolute joints (about a unit axis of their frame). Per joint j:

    oM_j = oM_parent(j) * M_j * exp(q_j)      (M_j: placement in the parent joint's frame)

with exp(q_j) the rotation by q_j about the axis, and for the free-flyer the pose
(x, y, z, qx, qy, qz, qw) itself. Frame Jacobians are LOCAL_WORLD_ALIGNED: the rows are the
world-frame linear velocity of the frame origin and the angular velocity, and the
free-flyer's columns take pinocchio's body-frame velocity v[:6] = [R^T r'; R^T w].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numba import njit

from wbqp.kernels.linalg import mm, mv
from wbqp.kernels.so3 import log3, quat_to_rotation
from wbqp.robot import REVOLUTE_JOINTS
from wbqp.types import FloatArray, IntArray


@dataclass(frozen=True)
class Tree:
    """Joint and frame data of a pinocchio model whose joint 1 is a free-flyer and whose
    other joints are revolute (`wbqp.robot.REVOLUTE_JOINTS`)."""

    joints: IntArray  # (nj, 3): parent joint, first index in q, first index in v
    axes: FloatArray  # (nj, 3): revolute axis in the joint frame (unit)
    placements: FloatArray  # (nj, 3, 4): [R | p] of M_j
    inertias: FloatArray  # (nj, 4): body mass [kg], its CoM in the joint frame [m]
    rotational: FloatArray  # (nj, 3, 3): body inertia about its CoM, joint frame [kg m^2]
    frame_joints: IntArray  # (nf,): parent joint of each frame
    frame_placements: FloatArray  # (nf, 3, 4): frame placement in its parent joint's frame

    @classmethod
    def of(cls, model: pin.Model, frames: list[int]) -> Tree:
        """The tree of `model`, with the frames `frames` (pinocchio frame ids)."""
        nj = model.njoints
        joints = np.zeros((nj, 3), dtype=np.int64)
        axes = np.zeros((nj, 3))
        for j in range(1, nj):
            joint = model.joints[j]
            joints[j] = model.parents[j], joint.idx_q, joint.idx_v
            if j > 1:  # Robot has checked the kinds (REVOLUTE_JOINTS)
                axis = REVOLUTE_JOINTS[joint.shortname()]
                axes[j] = joint.extract().axis if axis is None else axis
        return cls(
            joints=joints,
            axes=axes,
            placements=np.array([_rt(M) for M in model.jointPlacements]),
            inertias=np.array([[body.mass, *body.lever] for body in model.inertias]),
            rotational=np.array([body.inertia for body in model.inertias]),
            frame_joints=np.array([model.frames[f].parentJoint for f in frames], dtype=np.int64),
            frame_placements=np.array([_rt(model.frames[f].placement) for f in frames]),
        )


def _rt(M: pin.SE3) -> FloatArray:
    return np.hstack([M.rotation, M.translation[:, None]])


# The kernels index whole arrays instead of slicing them: a slice is a new array object in
# numba, and at a few nanoseconds of reference counting each they cost more than the maths.


@njit(cache=True)
def forward_kinematics(
    joints: np.ndarray,
    axes: np.ndarray,
    placements: np.ndarray,
    q: np.ndarray,
    oR: np.ndarray,
    op: np.ndarray,
    oa: np.ndarray,
) -> None:
    """(oR[j], op[j]): every joint frame's world pose, and oa[j] its revolute axis in the
    world (module docstring)."""
    iq = joints[1, 1]
    oR[1] = quat_to_rotation(q[iq + 3], q[iq + 4], q[iq + 5], q[iq + 6])
    for i in range(3):
        op[1, i] = q[iq + i]
    A = np.empty((3, 3))
    for j in range(2, len(joints)):
        parent = joints[j, 0]
        _joint_rotation(axes, placements, j, q[joints[j, 1]], A)
        for r in range(3):
            for k in range(3):
                oR[j, r, k] = (
                    oR[parent, r, 0] * A[0, k]
                    + oR[parent, r, 1] * A[1, k]
                    + oR[parent, r, 2] * A[2, k]
                )
            op[j, r] = (
                op[parent, r]
                + oR[parent, r, 0] * placements[j, 0, 3]
                + oR[parent, r, 1] * placements[j, 1, 3]
                + oR[parent, r, 2] * placements[j, 2, 3]
            )
        for r in range(3):
            oa[j, r] = (
                oR[j, r, 0] * axes[j, 0] + oR[j, r, 1] * axes[j, 1] + oR[j, r, 2] * axes[j, 2]
            )


@njit(cache=True)
def _joint_rotation(
    axes: np.ndarray, placements: np.ndarray, j: int, angle: float, A: np.ndarray
) -> None:
    """A = R_M Rot(axis, angle): revolute joint j's rotation in its parent's frame, by
    Rodrigues' formula (angle [rad])."""
    x, y, z = axes[j, 0], axes[j, 1], axes[j, 2]
    c, s = np.cos(angle), np.sin(angle)
    t = 1.0 - c
    r00, r01, r02 = c + t * x * x, t * x * y - s * z, t * x * z + s * y
    r10, r11, r12 = t * x * y + s * z, c + t * y * y, t * y * z - s * x
    r20, r21, r22 = t * x * z - s * y, t * y * z + s * x, c + t * z * z
    for i in range(3):
        a, b, d = placements[j, i, 0], placements[j, i, 1], placements[j, i, 2]
        A[i, 0] = a * r00 + b * r10 + d * r20
        A[i, 1] = a * r01 + b * r11 + d * r21
        A[i, 2] = a * r02 + b * r12 + d * r22


@njit(cache=True)
def chain_placement(
    joints: np.ndarray,
    axes: np.ndarray,
    placements: np.ndarray,
    q: np.ndarray,
    joint: int,
    M: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """World (R, p) of the frame placed at M (3, 4) on `joint`, from its chain alone:
    oM_1 M_2(q_2) ... M_j(q_j) M, composed from the frame up to the free-flyer."""
    R, p = M[:, :3].copy(), M[:, 3].copy()
    A = np.empty((3, 3))
    j = joint
    while j > 1:
        _joint_rotation(axes, placements, j, q[joints[j, 1]], A)
        _premultiply(A, R, p)
        for i in range(3):
            p[i] += placements[j, i, 3]
        j = joints[j, 0]
    iq = joints[1, 1]
    _premultiply(quat_to_rotation(q[iq + 3], q[iq + 4], q[iq + 5], q[iq + 6]), R, p)
    for i in range(3):
        p[i] += q[iq + i]
    return R, p


@njit(cache=True)
def _premultiply(A: np.ndarray, R: np.ndarray, p: np.ndarray) -> None:
    """(R, p) <- (A R, A p) in place, 3 x 3."""
    for k in range(3):
        r0, r1, r2 = R[0, k], R[1, k], R[2, k]
        for i in range(3):
            R[i, k] = A[i, 0] * r0 + A[i, 1] * r1 + A[i, 2] * r2
    p0, p1, p2 = p[0], p[1], p[2]
    for i in range(3):
        p[i] = A[i, 0] * p0 + A[i, 1] * p1 + A[i, 2] * p2


@njit(cache=True)
def integrate(joints: np.ndarray, q: np.ndarray, v: np.ndarray, dt: float) -> np.ndarray:
    """q (+) v dt: the free-flyer moved by exp6 of its body twist v[:6] dt, revolute joints
    by v dt (pinocchio's integrate)."""
    out = q.copy()
    iq, iv = joints[1, 1], joints[1, 2]
    wx, wy, wz = v[iv + 3] * dt, v[iv + 4] * dt, v[iv + 5] * dt  # body-frame rotation [rad]
    ux, uy, uz = v[iv] * dt, v[iv + 1] * dt, v[iv + 2] * dt  # and translation [m]
    theta2 = wx * wx + wy * wy + wz * wz
    if theta2 < 1e-8:  # series of (1 - cos t)/t^2, (t - sin t)/t^3, sin(t/2)/t
        b, c, h = 0.5 - theta2 / 24.0, 1.0 / 6.0 - theta2 / 120.0, 0.5 - theta2 / 48.0
    else:
        theta = np.sqrt(theta2)
        b = (1.0 - np.cos(theta)) / theta2
        c = (theta - np.sin(theta)) / (theta2 * theta)
        h = np.sin(0.5 * theta) / theta
    # d = V(w) u = u + b w x u + c w x (w x u): the translation of exp6 (no array: a list
    # would be built for it)
    ax, ay, az = wy * uz - wz * uy, wz * ux - wx * uz, wx * uy - wy * ux
    bx, by, bz = wy * az - wz * ay, wz * ax - wx * az, wx * ay - wy * ax
    dx, dy, dz = ux + b * ax + c * bx, uy + b * ay + c * by, uz + b * az + c * bz
    R_b = quat_to_rotation(q[iq + 3], q[iq + 4], q[iq + 5], q[iq + 6])
    for i in range(3):
        out[iq + i] += R_b[i, 0] * dx + R_b[i, 1] * dy + R_b[i, 2] * dz
    # quaternion of R_b exp3(w): q_b (x) (h w, cos(theta / 2)), normalised
    x1, y1, z1, w1 = q[iq + 3], q[iq + 4], q[iq + 5], q[iq + 6]
    x2, y2, z2, w2 = h * wx, h * wy, h * wz, np.cos(0.5 * np.sqrt(theta2))
    x = w1 * x2 + w2 * x1 + y1 * z2 - z1 * y2
    y = w1 * y2 + w2 * y1 + z1 * x2 - x1 * z2
    z = w1 * z2 + w2 * z1 + x1 * y2 - y1 * x2
    w = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2
    norm = np.sqrt(x * x + y * y + z * z + w * w)
    out[iq + 3], out[iq + 4], out[iq + 5], out[iq + 6] = x / norm, y / norm, z / norm, w / norm
    for j in range(2, len(joints)):
        out[joints[j, 1]] += v[joints[j, 2]] * dt
    return out


@njit(cache=True)
def _cross_column(
    J: np.ndarray, col: int, a: np.ndarray, j: int, d0: float, d1: float, d2: float, scale: float
) -> None:
    """J[:3, col] = scale (a[j] x d)."""
    J[0, col] = scale * (a[j, 1] * d2 - a[j, 2] * d1)
    J[1, col] = scale * (a[j, 2] * d0 - a[j, 0] * d2)
    J[2, col] = scale * (a[j, 0] * d1 - a[j, 1] * d0)


@njit(cache=True)
def _free_flyer_columns(
    J: np.ndarray, col: int, oR: np.ndarray, d0: float, d1: float, d2: float
) -> None:
    """Linear rows of the free-flyer's six columns, for a point at d [m] from its origin:
    R v_b + (R w_b) x d, R = oR[1] taken column by column."""
    for k in range(3):
        for i in range(3):
            J[i, col + k] = oR[1, i, k]
        J[0, col + 3 + k] = oR[1, 1, k] * d2 - oR[1, 2, k] * d1
        J[1, col + 3 + k] = oR[1, 2, k] * d0 - oR[1, 0, k] * d2
        J[2, col + 3 + k] = oR[1, 0, k] * d1 - oR[1, 1, k] * d0


@njit(cache=True)
def tree_kinematics(
    joints: np.ndarray,
    axes: np.ndarray,
    placements: np.ndarray,
    inertias: np.ndarray,
    frame_joints: np.ndarray,
    frame_placements: np.ndarray,
    q: np.ndarray,
    oR: np.ndarray,
    op: np.ndarray,
    oa: np.ndarray,
    positions: np.ndarray,
    rotations: np.ndarray,
    Jf: np.ndarray,
    com: np.ndarray,
    Jcom: np.ndarray,
) -> None:
    """Everything `wbqp.kinematics.Kinematics.update` gives at q: the joint poses, the
    frames' positions, rotations and LOCAL_WORLD_ALIGNED Jacobians Jf (nf, 6, nv), the CoM
    and its Jacobian Jcom (3, nv) = sum_k m_k J_k(c_k) / m over the bodies k."""
    forward_kinematics(joints, axes, placements, q, oR, op, oa)
    Jf[:] = 0.0
    for f in range(len(frame_joints)):
        joint, M = frame_joints[f], frame_placements
        for r in range(3):
            for k in range(3):
                rotations[f, r, k] = (
                    oR[joint, r, 0] * M[f, 0, k]
                    + oR[joint, r, 1] * M[f, 1, k]
                    + oR[joint, r, 2] * M[f, 2, k]
                )
            positions[f, r] = (
                op[joint, r]
                + oR[joint, r, 0] * M[f, 0, 3]
                + oR[joint, r, 1] * M[f, 1, 3]
                + oR[joint, r, 2] * M[f, 2, 3]
            )
        x, y, z = positions[f, 0], positions[f, 1], positions[f, 2]
        J = Jf[f]  # (one view for the chain, not one a joint)
        j = joint
        while j > 1:  # revolute joints up the chain: [a x (r - p_j); a]
            col = joints[j, 2]
            _cross_column(J, col, oa, j, x - op[j, 0], y - op[j, 1], z - op[j, 2], 1.0)
            for i in range(3):
                J[3 + i, col] = oa[j, i]
            j = joints[j, 0]
        col = joints[1, 2]
        _free_flyer_columns(J, col, oR, x - op[1, 0], y - op[1, 1], z - op[1, 2])
        for i in range(3):
            for k in range(3):
                J[3 + i, col + 3 + k] = oR[1, i, k]
    nj = len(joints)
    mass = np.zeros(nj)  # subtree masses [kg] and first moments sum m_k c_k [kg m]
    moment = np.zeros((nj, 3))
    for j in range(nj - 1, 0, -1):
        m = inertias[j, 0]
        mass[j] += m
        parent = joints[j, 0]
        mass[parent] += mass[j]
        for i in range(3):
            moment[j, i] += m * (
                op[j, i]
                + oR[j, i, 0] * inertias[j, 1]
                + oR[j, i, 1] * inertias[j, 2]
                + oR[j, i, 2] * inertias[j, 3]
            )
            moment[parent, i] += moment[j, i]
    total = mass[1]
    for i in range(3):
        com[i] = moment[1, i] / total
    for j in range(2, nj):  # a x (sum_k m_k (c_k - p_j)) / m over the subtree of j
        d0 = moment[j, 0] - mass[j] * op[j, 0]
        d1 = moment[j, 1] - mass[j] * op[j, 1]
        d2 = moment[j, 2] - mass[j] * op[j, 2]
        _cross_column(Jcom, joints[j, 2], oa, j, d0, d1, d2, 1.0 / total)
    _free_flyer_columns(
        Jcom, joints[1, 2], oR, com[0] - op[1, 0], com[1] - op[1, 1], com[2] - op[1, 2]
    )


@njit(cache=True)
def configuration_difference(joints: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """pinocchio's difference(q0, q1): log6(M0^-1 M1) for the free-flyer (body frame of M0),
    q1 - q0 for revolute joints. nv = the last joint's v index + 1."""
    nv = joints[len(joints) - 1, 2] + 1
    out = np.zeros(nv)
    iq, iv = joints[1, 1], joints[1, 2]
    R0 = quat_to_rotation(q0[iq + 3], q0[iq + 4], q0[iq + 5], q0[iq + 6])
    R1 = quat_to_rotation(q1[iq + 3], q1[iq + 4], q1[iq + 5], q1[iq + 6])
    R = mm(R0.T, R1)
    p = mv(R0.T, q1[iq : iq + 3] - q0[iq : iq + 3])
    w = log3(R)
    theta2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
    theta = np.sqrt(theta2)
    if theta < 1e-4:  # series of (1 - (t sin t) / (2 (1 - cos t))) / t^2
        alpha = 1.0 / 12.0 + theta2 / 720.0
    else:
        alpha = (1.0 - theta * np.sin(theta) / (2.0 * (1.0 - np.cos(theta)))) / theta2
    # V^-1 p = p - w x p / 2 + alpha w x (w x p)
    a = np.array([w[1] * p[2] - w[2] * p[1], w[2] * p[0] - w[0] * p[2], w[0] * p[1] - w[1] * p[0]])
    b = np.array([w[1] * a[2] - w[2] * a[1], w[2] * a[0] - w[0] * a[2], w[0] * a[1] - w[1] * a[0]])
    for i in range(3):
        out[iv + i] = p[i] - 0.5 * a[i] + alpha * b[i]
        out[iv + 3 + i] = w[i]
    for j in range(2, len(joints)):
        out[joints[j, 2]] = q1[joints[j, 1]] - q0[joints[j, 1]]
    return out


@njit(cache=True)
def _cross_add(
    out: np.ndarray, i: int, a: np.ndarray, k: int, b: np.ndarray, m: int, s: float
) -> None:
    """out[i] += s (a[k] x b[m]) for rows of (n, 3) arrays, without temporaries."""
    out[i, 0] += s * (a[k, 1] * b[m, 2] - a[k, 2] * b[m, 1])
    out[i, 1] += s * (a[k, 2] * b[m, 0] - a[k, 0] * b[m, 2])
    out[i, 2] += s * (a[k, 0] * b[m, 1] - a[k, 1] * b[m, 0])


@njit(cache=True)
def _rotate_add(out: np.ndarray, i: int, R: np.ndarray, j: int, x: np.ndarray, m: int) -> None:
    """out[i] += R[j] x[m] (3 x 3 by a row of x)."""
    for r in range(3):
        out[i, r] += R[j, r, 0] * x[m, 0] + R[j, r, 1] * x[m, 1] + R[j, r, 2] * x[m, 2]


@njit(cache=True)
def centroidal_rate(
    joints: np.ndarray,
    axes: np.ndarray,
    placements: np.ndarray,
    inertias: np.ndarray,
    rotational: np.ndarray,
    q: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The CoM c, the rate of linear momentum f = m c'' and of angular momentum about the CoM
    L' at (q, v, a) in pinocchio's conventions (the free-flyer's v[:6], a[:6] in its body
    frame): pinocchio's computeCentroidalMomentumTimeVariation. Per body, world frame:
    w, w' and the velocity v_O, acceleration a_O of the body point at the world origin,

        w_j = w_p + a_j qd_j,                v_O,j = v_O,p + (p_j x a_j) qd_j,
        w'_j = w'_p + a_j qdd_j + w_j x a_j qd_j,
        a_O,j = a_O,p + (p_j x a_j) qdd_j + (w_j x (p_j x a_j) + v_O,j x a_j) qd_j,

    then the CoM acceleration c''_j = a_O + w' x c_j + w x (v_O + w x c_j) and
    L' = sum (c_j - c) x m_j c''_j + I_j w'_j + w_j x I_j w_j (I_j about c_j, world).
    Written without temporaries: small allocations cost more than this arithmetic."""
    nj = len(joints)
    oR, op, oa = np.zeros((nj, 3, 3)), np.zeros((nj, 3)), np.zeros((nj, 3))
    forward_kinematics(joints, axes, placements, q, oR, op, oa)
    w, wd, vO, aO = np.zeros((nj, 3)), np.zeros((nj, 3)), np.zeros((nj, 3)), np.zeros((nj, 3))
    s_lin, c, cdot, cdd = np.zeros((nj, 3)), np.zeros((nj, 3)), np.zeros((nj, 3)), np.zeros((nj, 3))
    iv = joints[1, 2]
    base = np.zeros((4, 3))  # v_b, w_b, a_b, w'_b (body frame)
    for i in range(3):
        base[0, i], base[1, i] = v[iv + i], v[iv + 3 + i]
        base[2, i], base[3, i] = a[iv + i], a[iv + 3 + i]
    tmp = np.zeros((4, 3))  # R v_b, R w_b, R a_b, R w'_b
    for r in range(4):
        _rotate_add(tmp, r, oR, 1, base, r)
    for i in range(3):
        w[1, i], wd[1, i] = tmp[1, i], tmp[3, i]
        vO[1, i], aO[1, i] = tmp[0, i], tmp[2, i]
    _cross_add(vO, 1, op, 1, w, 1, 1.0)  # + r x w
    _cross_add(aO, 1, op, 1, wd, 1, 1.0)  # + r x w'
    for j in range(2, nj):
        parent, col = joints[j, 0], joints[j, 2]
        qd, qdd = v[col], a[col]
        _cross_add(s_lin, j, op, j, oa, j, 1.0)  # p_j x a_j
        for i in range(3):
            w[j, i] = w[parent, i] + oa[j, i] * qd
            vO[j, i] = vO[parent, i] + s_lin[j, i] * qd
            wd[j, i] = wd[parent, i] + oa[j, i] * qdd
            aO[j, i] = aO[parent, i] + s_lin[j, i] * qdd
        _cross_add(wd, j, w, j, oa, j, qd)
        _cross_add(aO, j, w, j, s_lin, j, qd)
        _cross_add(aO, j, vO, j, oa, j, qd)
    mass = 0.0
    com, f, dL = np.zeros(3), np.zeros(3), np.zeros(3)
    lever = inertias[:, 1:4]
    Iw = np.zeros(3)
    Iwd = np.zeros(3)
    for j in range(1, nj):
        m = inertias[j, 0]
        for i in range(3):
            c[j, i] = op[j, i]
        _rotate_add(c, j, oR, j, lever, j)  # c_j = p_j + R_j lever_j
        for i in range(3):
            cdot[j, i] = vO[j, i]
            cdd[j, i] = aO[j, i]
        _cross_add(cdot, j, w, j, c, j, 1.0)
        _cross_add(cdd, j, wd, j, c, j, 1.0)
        _cross_add(cdd, j, w, j, cdot, j, 1.0)
        mass += m
        for i in range(3):
            com[i] += m * c[j, i]
            f[i] += m * cdd[j, i]
        # I_j w and I_j w' with I_j = R_j I_body R_j^T: rotate to the body, apply, rotate back
        for r in range(3):
            bw, bwd = 0.0, 0.0
            for k in range(3):
                bw += oR[j, k, r] * w[j, k]
                bwd += oR[j, k, r] * wd[j, k]
            tmp[0, r], tmp[1, r] = bw, bwd
        for r in range(3):
            Iw[r], Iwd[r] = 0.0, 0.0
        for r in range(3):
            x, y = 0.0, 0.0
            for k in range(3):
                x += rotational[j, r, k] * tmp[0, k]
                y += rotational[j, r, k] * tmp[1, k]
            tmp[2, r], tmp[3, r] = x, y
        for r in range(3):
            for k in range(3):
                Iw[r] += oR[j, r, k] * tmp[2, k]
                Iwd[r] += oR[j, r, k] * tmp[3, k]
        dL[0] += Iwd[0] + w[j, 1] * Iw[2] - w[j, 2] * Iw[1]
        dL[1] += Iwd[1] + w[j, 2] * Iw[0] - w[j, 0] * Iw[2]
        dL[2] += Iwd[2] + w[j, 0] * Iw[1] - w[j, 1] * Iw[0]
    for i in range(3):
        com[i] /= mass
    for j in range(1, nj):
        m = inertias[j, 0]
        d0, d1, d2 = c[j, 0] - com[0], c[j, 1] - com[1], c[j, 2] - com[2]
        dL[0] += m * (d1 * cdd[j, 2] - d2 * cdd[j, 1])
        dL[1] += m * (d2 * cdd[j, 0] - d0 * cdd[j, 2])
        dL[2] += m * (d0 * cdd[j, 1] - d1 * cdd[j, 0])
    return com, f, dL

"""Rotations, compiled: the rotation vector of a matrix (log3), the error between two
rotations, and quaternions (x, y, z, w) to matrices and back."""

from __future__ import annotations

import numpy as np
from numba import njit

from wbqp.kernels.linalg import mm


@njit(cache=True)
def log3(R: np.ndarray) -> np.ndarray:
    """Rotation vector of R (the inverse of Rodrigues' formula)."""
    theta = _angle(R[0, 0] + R[1, 1] + R[2, 2])
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if np.pi - theta > 1e-5:
        return _rotation_vector(theta, w)
    # near pi: from the diagonal of R = 2 a a^T - I
    a = np.sqrt(np.maximum(0.5 * (np.diag(R) + 1.0), 0.0))
    k = int(np.argmax(a))
    for i in range(3):
        if i != k:
            a[i] = np.copysign(a[i], R[k, i] + R[i, k])
    if w[k] < 0.0:
        a = -a
    return theta * a


@njit(cache=True)
def log3_error(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """log3(A B^T): the rotation from B to A in the world frame, without forming A B^T
    (but near pi)."""
    w = np.empty(3)
    for i in range(3):  # (A B^T)[j, k] - (A B^T)[k, j] for (j, k) = (2, 1), (0, 2), (1, 0)
        j, k = (i + 2) % 3, (i + 1) % 3
        w[i] = (A[j, 0] * B[k, 0] + A[j, 1] * B[k, 1] + A[j, 2] * B[k, 2]) - (
            A[k, 0] * B[j, 0] + A[k, 1] * B[j, 1] + A[k, 2] * B[j, 2]
        )
    trace = 0.0
    for i in range(3):
        trace += A[i, 0] * B[i, 0] + A[i, 1] * B[i, 1] + A[i, 2] * B[i, 2]
    theta = _angle(trace)
    if np.pi - theta > 1e-5:
        return _rotation_vector(theta, w)
    return log3(mm(A, B.T))


@njit(cache=True)
def _angle(trace: float) -> float:
    """The rotation angle [rad] of a rotation matrix of this trace."""
    return float(np.arccos(min(max(0.5 * (trace - 1.0), -1.0), 1.0)))


@njit(cache=True)
def _rotation_vector(theta: float, w: np.ndarray) -> np.ndarray:
    """theta a from w = R - R^T's axial vector (2 sin(theta) a), theta away from pi."""
    if theta < 1e-5:
        return 0.5 * (1.0 + theta * theta / 6.0) * w
    return theta / (2.0 * np.sin(theta)) * w


@njit(cache=True)
def quat_to_rotation(x: float, y: float, z: float, w: float) -> np.ndarray:
    n = np.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    R = np.empty((3, 3))  # (entry by entry: np.array of nested lists builds three lists)
    R[0, 0], R[0, 1], R[0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)
    R[1, 0], R[1, 1], R[1, 2] = 2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)
    R[2, 0], R[2, 1], R[2, 2] = 2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)
    return R


@njit(cache=True)
def rotation_to_quat(R: np.ndarray) -> np.ndarray:
    """(x, y, z, w) with w >= 0 (Shepperd's method)."""
    trace = R[0, 0] + R[1, 1] + R[2, 2]
    if trace > 0.0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = np.array(
            [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s]
        )
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = np.array(
            [0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s]
        )
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = np.array(
            [(R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s]
        )
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = np.array(
            [(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s, (R[1, 0] - R[0, 1]) / s]
        )
    return q if q[3] >= 0.0 else -q

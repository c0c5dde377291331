"""Multibody ZMP on flat ground z = 0, support polygons and margins.

With total mass m, CoM c, f = m c'' and L' the rate of angular momentum about the CoM
(pinocchio's centroidal momentum rate), the ground reaction's centre of pressure is

    p_x = c_x - (c_z f_x + L'_y) / (f_z + m g),   p_y = c_y - (c_z f_y - L'_x) / (f_z + m g),

which is Eq. (4) for a point mass. Velocities and accelerations come from the configuration
sequence by central differences on the configuration manifold.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numba import njit
from scipy.spatial import ConvexHull

from wbqp.robot import Robot
from wbqp.tree import Tree, centroidal_rate, configuration_difference
from wbqp.types import FloatArray

GRAVITY = 9.81  # [m/s^2]


class ZmpMeter:
    """Multibody ZMP of a motion sampled every `dt` seconds (compiled: `multibody_zmp`;
    tests/test_zmp.py holds it to pinocchio's centroidal momentum rate)."""

    def __init__(self, robot: Robot, dt: float) -> None:
        self.model = robot.model
        self.tree = Tree.of(robot.model, [])
        self.dt = dt

    def at(
        self, q_prev: FloatArray, q: FloatArray, q_next: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """ZMP (2,) [m] and CoM acceleration (3,) [m/s^2] at the middle of three samples."""
        t = self.tree
        return multibody_zmp(
            t.joints, t.axes, t.placements, t.inertias, t.rotational, q_prev, q, q_next, self.dt
        )

    def trajectory(self, qs: FloatArray) -> FloatArray:
        """ZMP (T, 2) of a configuration sequence; at rest before the first sample, at constant
        velocity after the last."""
        return self._along(qs)[0]

    def departure(self, qs: FloatArray, c_z: float | FloatArray) -> FloatArray:
        """delta (T, 2) [m]: the multibody ZMP of a configuration sequence (`trajectory`) less
        the linear inverted pendulum's, c - c'' c_z / g, at CoM height c_z [m]
        (wbqp.planning.dynamics_filter); for heights c_z (H,), one delta each (H, T, 2),
        from one pass of the meter."""
        p, c_ddot = self._along(qs)
        data = self.model.createData()
        c = np.array([pin.centerOfMass(self.model, data, q)[:2] for q in qs])
        heights = np.asarray(c_z, dtype=float)[..., None, None]
        return np.asarray(p - (c - c_ddot[:, :2] * heights / GRAVITY))

    def _along(self, qs: FloatArray) -> tuple[FloatArray, FloatArray]:
        """ZMP (T, 2) and CoM acceleration (T, 3) along qs (`trajectory`'s padding)."""
        before = qs[0]
        after = (
            pin.integrate(self.model, qs[-1], pin.difference(self.model, qs[-2], qs[-1]))
            if len(qs) > 1
            else qs[-1]
        )
        padded = [before, *qs, after]
        samples = [self.at(padded[k], padded[k + 1], padded[k + 2]) for k in range(len(qs))]
        return np.array([p for p, _ in samples]), np.array([a for _, a in samples])


@njit(cache=True, error_model="numpy")  # a robot in free fall (f_z + m g = 0): inf, not a raise
def multibody_zmp(
    joints: np.ndarray,
    axes: np.ndarray,
    placements: np.ndarray,
    inertias: np.ndarray,
    rotational: np.ndarray,
    q_prev: np.ndarray,
    q: np.ndarray,
    q_next: np.ndarray,
    dt: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The module docstring's ZMP at q, with v and a by central differences on the
    configuration manifold (wbqp.tree.configuration_difference), and c''."""
    before = configuration_difference(joints, q_prev, q) / dt
    after = configuration_difference(joints, q, q_next) / dt
    c, f, dL = centroidal_rate(
        joints,
        axes,
        placements,
        inertias,
        rotational,
        q,
        0.5 * (before + after),
        (after - before) / dt,
    )
    mass = 0.0
    for j in range(1, len(joints)):
        mass += inertias[j, 0]
    fz = f[2] + mass * GRAVITY
    p = np.array([c[0] - (c[2] * f[0] + dL[1]) / fz, c[1] - (c[2] * f[1] - dL[0]) / fz])
    return p, f / mass


def support_polygon(corners: FloatArray) -> FloatArray:
    """Convex hull (counter-clockwise vertices, (k, 2)) of sole corners (n, 2 or 3)."""
    points = np.asarray(corners)[:, :2]
    hull = ConvexHull(points)
    return np.asarray(points[hull.vertices])


def signed_margin(point: FloatArray, polygon: FloatArray) -> float:
    """Signed distance [m] from `point` to the edge of a convex CCW polygon, > 0 inside."""
    p = np.asarray(point)[:2]
    a = polygon
    b = np.roll(polygon, -1, axis=0)
    edge = b - a
    length = np.linalg.norm(edge, axis=1)
    rel = p - a
    inside_dist = (edge[:, 0] * rel[:, 1] - edge[:, 1] * rel[:, 0]) / length  # left of edge > 0
    if np.all(inside_dist >= 0.0):
        return float(np.min(inside_dist))
    t = np.clip(np.sum(rel * edge, axis=1) / length**2, 0.0, 1.0)
    closest = a + t[:, None] * edge
    return -float(np.min(np.linalg.norm(closest - p, axis=1)))

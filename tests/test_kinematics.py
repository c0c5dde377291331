"""Eq. (5)-(15): every Jacobian against finite differences, the CoM composition, X_i1."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from wbqp.kinematics import Kinematics, motion_transform, skew
from wbqp.robot import Robot
from wbqp.types import LIMBS

from .conftest import random_configuration

EPS = 1e-6


def pose_difference(after: pin.SE3, before: pin.SE3) -> np.ndarray:
    """World-frame [dp; dtheta] from `before` to `after`."""
    return np.concatenate(
        [after.translation - before.translation, pin.log3(after.rotation @ before.rotation.T)]
    )


def test_skew_is_the_cross_product() -> None:
    a, b = np.array([0.3, -1.2, 2.0]), np.array([-0.7, 0.1, 0.4])
    assert np.allclose(skew(a) @ b, np.cross(a, b))
    assert np.allclose(
        motion_transform(a) @ np.concatenate([b, b]), np.concatenate([b + np.cross(a, b), b])
    )


def limb_motion(robot: Robot, limb: str, seed: int) -> tuple[Kinematics, np.ndarray, np.ndarray]:
    """Kinematics at a random configuration, and a random rate qd of the limb's joints."""
    rng = np.random.default_rng(seed)
    kin = Kinematics(robot)
    kin.update(random_configuration(robot, rng))
    return kin, kin.q, rng.normal(size=len(robot.limbs[limb].idx_v))


def moved(robot: Robot, q: np.ndarray, limb: str, qd: np.ndarray) -> tuple[Kinematics, Kinematics]:
    """Kinematics at q moved by +-EPS qd on the limb's joints."""
    v = np.zeros(robot.model.nv)
    v[robot.limbs[limb].idx_v] = qd
    plus, minus = Kinematics(robot), Kinematics(robot)
    plus.update(pin.integrate(robot.model, q, EPS * v))
    minus.update(pin.integrate(robot.model, q, -EPS * v))
    return plus, minus


@pytest.mark.parametrize("limb", LIMBS)
def test_limb_jacobian_J_i_matches_finite_differences(robot: Robot, limb: str) -> None:
    kin, q, qd = limb_motion(robot, limb, 1)
    plus, minus = moved(robot, q, limb, qd)
    fd = pose_difference(plus.placement(limb), minus.placement(limb)) / (2 * EPS)
    assert np.allclose(kin.J(limb) @ qd, fd, atol=1e-7)


@pytest.mark.parametrize("limb", LIMBS)
def test_limb_com_jacobian_J_ci_matches_finite_differences(robot: Robot, limb: str) -> None:
    kin, q, qd = limb_motion(robot, limb, 2)
    plus, minus = moved(robot, q, limb, qd)
    assert np.allclose(kin.Jc(limb) @ qd, (plus.c - minus.c) / (2 * EPS), atol=1e-8)
    # Eq. (14): J_ci is the mass-weighted sum of the limb's link CoM Jacobians: FD of ^oc_i
    d_oc = (plus.limb_com(limb) - minus.limb_com(limb)) / (2 * EPS)
    assert np.allclose(kin.Jc(limb) @ qd, kin.R_o @ d_oc, atol=1e-8)


def test_whole_body_com_jacobian_matches_finite_differences(robot: Robot) -> None:
    rng = np.random.default_rng(3)
    kin = Kinematics(robot)
    q = random_configuration(robot, rng)
    kin.update(q)
    v = rng.normal(size=robot.model.nv)
    data = robot.model.createData()
    c_plus = pin.centerOfMass(robot.model, data, pin.integrate(robot.model, q, EPS * v)).copy()
    c_minus = pin.centerOfMass(robot.model, data, pin.integrate(robot.model, q, -EPS * v)).copy()
    assert np.allclose(kin.Jcom @ v, (c_plus - c_minus) / (2 * EPS), atol=1e-8)


def test_com_is_the_sum_of_limb_coms_eq12_and_mu_sums_to_one(robot: Robot) -> None:
    rng = np.random.default_rng(4)
    kin = Kinematics(robot)
    kin.update(random_configuration(robot, rng))
    mu = kin.mass_influence()
    assert mu.sum() == pytest.approx(1.0, abs=1e-14)
    c = kin.r_o + kin.R_o @ (kin.body_com() + sum(kin.limb_com(limb) for limb in LIMBS))
    assert np.allclose(c, kin.c, atol=1e-12)


def test_com_rate_eq13_matches_finite_differences(robot: Robot) -> None:
    """c' = r_o' + w_o x (c - r_o) + sum J_ci q_i', with a moving body."""
    rng = np.random.default_rng(5)
    kin = Kinematics(robot)
    q = random_configuration(robot, rng)
    kin.update(q)
    x_o = rng.normal(size=6)
    q_dot = {limb: rng.normal(size=len(robot.limbs[limb].idx_v)) for limb in LIMBS}
    v = np.zeros(robot.model.nv)
    v[:6] = kin.body_twist_to_v(x_o)
    for limb, qd in q_dot.items():
        v[robot.limbs[limb].idx_v] = qd
    data = robot.model.createData()
    c_plus = pin.centerOfMass(robot.model, data, pin.integrate(robot.model, q, EPS * v)).copy()
    c_minus = pin.centerOfMass(robot.model, data, pin.integrate(robot.model, q, -EPS * v)).copy()
    assert np.allclose(kin.com_rate(x_o, q_dot), (c_plus - c_minus) / (2 * EPS), atol=1e-8)


def test_eq6_and_compatibility_eq9(robot: Robot) -> None:
    """x_i' = X_i^-1 x_o' + J_i q_i' for every limb; hence X_i (x_i' - J_i q_i') is the same
    body twist for all limbs (Eq. 9), and X_i1 = X_i^-1 X_1 (Eq. 11)."""
    rng = np.random.default_rng(6)
    kin = Kinematics(robot)
    kin.update(random_configuration(robot, rng))
    x_o = rng.normal(size=6)
    v = np.zeros(robot.model.nv)
    v[:6] = kin.body_twist_to_v(x_o)
    q_dot = {}
    for limb in LIMBS:
        q_dot[limb] = rng.normal(size=len(robot.limbs[limb].idx_v))
        v[robot.limbs[limb].idx_v] = q_dot[limb]
    for limb in LIMBS:
        x_i = kin.frame_jacobian(limb) @ v
        assert np.allclose(
            x_i, np.linalg.solve(kin.X_i(limb), x_o) + kin.J(limb) @ q_dot[limb], atol=1e-12
        )
        assert np.allclose(kin.X_i(limb) @ (x_i - kin.J(limb) @ q_dot[limb]), x_o, atol=1e-12)
        base = "left_foot"
        assert np.allclose(
            kin.X_i1(limb, base), np.linalg.solve(kin.X_i(limb), kin.X_i(base)), atol=1e-12
        )
    assert np.allclose(kin.X_o()[:3, :3], kin.R_o)

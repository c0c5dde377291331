"""FSEM (Eq. 16-24): J_fsem against finite differences of the embedded motion, exactness of
every commanded velocity, and the damped pseudoinverse."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from wbqp.command import Command
from wbqp.kernels.linalg import SIGMA_SAFE, cholesky_solve, damped_factor_into, gram
from wbqp.kinematics import Kinematics, skew
from wbqp.robot import Robot
from wbqp.solvers.fsem import FsemSolver
from wbqp.types import HANDS, LIMBS

from .conftest import random_configuration


def hold_limb(robot: Robot, q: np.ndarray, limb: str, target: pin.SE3) -> np.ndarray:
    """Newton steps on the limb's own joints until its end frame is back at `target`."""
    data = robot.model.createData()
    lb = robot.limbs[limb]
    q = q.copy()
    for _ in range(30):
        pin.framesForwardKinematics(robot.model, data, q)
        current = data.oMf[lb.frame_id]
        err = np.concatenate(
            [
                target.translation - current.translation,
                pin.log3(target.rotation @ current.rotation.T),
            ]
        )
        if np.max(np.abs(err)) < 1e-14:
            break
        J = pin.computeFrameJacobian(robot.model, data, q, lb.frame_id, pin.LOCAL_WORLD_ALIGNED)[
            :, lb.idx_v
        ]
        q[lb.idx_q] += np.linalg.pinv(J) @ err
    return q


def anchor(robot: Robot, q: np.ndarray, limb: str, target: pin.SE3) -> np.ndarray:
    """Move the free-flyer so `limb`'s end frame is at `target`, joints unchanged."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    base = target * data.oMf[robot.limbs[limb].frame_id].inverse() * pin.XYZQUATToSE3(q[:7])
    q = q.copy()
    q[:7] = pin.SE3ToXYZQUAT(base)
    return q


def embedded_motion(
    robot: Robot, q: np.ndarray, q1_step: np.ndarray, base: str, fixed: list[str]
) -> np.ndarray:
    """The configuration after moving the base limb's joints by `q1_step` with its foot and
    every limb in `fixed` held where they are in the world: no Eq. (10) or (16) involved."""
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    held = {limb: pin.SE3(data.oMf[robot.limbs[limb].frame_id]) for limb in [base, *fixed]}
    q = q.copy()
    q[robot.limbs[base].idx_q] += q1_step
    q = anchor(robot, q, base, held[base])
    for limb in fixed:
        q = hold_limb(robot, q, limb, held[limb])
    return q


@pytest.mark.parametrize("base", ["left_foot", "right_foot"])
def test_J_fsem_matches_finite_differences_of_the_embedded_motion(robot: Robot, base: str) -> None:
    """c(q_1 + eps q_1') with every other limb kept in place, against J_fsem q_1' (Eq. 19),
    and the body rotation against -J_w1 q_1' (Eq. 22)."""
    rng = np.random.default_rng(11)
    q = random_configuration(robot, rng, spread=0.1)
    kin = Kinematics(robot)
    kin.update(q)
    others = [limb for limb in LIMBS if limb != base]
    J_1 = kin.J(base)
    J_fsem = -J_1[:3] + skew(kin.c - kin.r(base)) @ J_1[3:] + kin.Jc(base)
    for limb in others:
        J_fsem += kin.Jc(limb) @ np.linalg.pinv(kin.J(limb)) @ kin.X_i1(limb, base) @ J_1
    q1_dot = rng.normal(size=len(robot.limbs[base].idx_v))
    eps = 1e-6
    data = robot.model.createData()
    q_plus = embedded_motion(robot, q, eps * q1_dot, base, others)
    q_minus = embedded_motion(robot, q, -eps * q1_dot, base, others)
    c_plus = pin.centerOfMass(robot.model, data, q_plus).copy()
    c_minus = pin.centerOfMass(robot.model, data, q_minus).copy()
    assert np.allclose(J_fsem @ q1_dot, (c_plus - c_minus) / (2 * eps), atol=1e-7)
    R_plus, R_minus = pin.XYZQUATToSE3(q_plus[:7]).rotation, pin.XYZQUATToSE3(q_minus[:7]).rotation
    w = pin.log3(R_plus @ R_minus.T) / (2 * eps)
    assert np.allclose(-J_1[3:] @ q1_dot, w, atol=1e-7)
    # and the solver builds the same J_fsem: its q_1' realises J_fsem q_1' = c_fsem,d
    cmd = Command.of(
        base,
        (base,),
        {limb: np.zeros(6) for limb in others},
        (),
        J_fsem @ q1_dot,
        -J_1[3:] @ q1_dot,
    )
    v = FsemSolver(robot).solve(kin, cmd, 0.005).v
    assert np.allclose(v[robot.limbs[base].idx_v], q1_dot, atol=1e-9)


@pytest.mark.parametrize("support", ["double", "single"])
@pytest.mark.parametrize("seed", range(4))
def test_fsem_meets_every_commanded_velocity_exactly(robot: Robot, support: str, seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    kin = Kinematics(robot)
    q = random_configuration(robot, rng)
    kin.update(q)
    base = ("left_foot", "right_foot")[seed % 2]
    other = "right_foot" if base == "left_foot" else "left_foot"
    for limb in LIMBS:
        assert np.linalg.svd(kin.J(limb), compute_uv=False)[-1] > 1.5 * SIGMA_SAFE, (
            "test configuration is near singular"
        )
    embedded = {other: np.zeros(6) if support == "double" else rng.normal(0, 0.1, 6)}
    still: tuple[str, ...] = ()
    if seed < 2:
        embedded |= {hand: rng.normal(0, 0.2, 6) for hand in HANDS}
    else:  # one hand moves, the other is held still
        embedded["left_hand"] = rng.normal(0, 0.2, 6)
        still = ("right_hand",)
    contacts = (base, other) if support == "double" else (base,)
    cmd = Command.of(base, contacts, embedded, still, rng.normal(0, 0.05, 3), rng.normal(0, 0.2, 3))  # type: ignore[arg-type]
    v = FsemSolver(robot).solve(kin, cmd, 0.005).v
    assert np.abs(kin.Jcom @ v - cmd.com_velocity).max() < 1e-9
    assert np.abs(kin.R_o @ v[3:6] - cmd.body_angular_velocity).max() < 1e-9
    assert np.abs(kin.frame_jacobian(base) @ v).max() < 1e-9
    for limb, x_d in embedded.items():
        assert np.abs(kin.frame_jacobian(limb) @ v - x_d).max() < 1e-9, limb
    for limb in still:
        assert np.all(v[robot.limbs[limb].idx_v] == 0.0)


def damped_pinv(J: np.ndarray) -> np.ndarray:
    """J^T (J J^T + lambda^2 I)^-1 with the kernels' damping rule (wbqp.kernels.linalg)."""
    L = np.zeros((J.shape[0], J.shape[0]))
    damped_factor_into(gram(J), L)
    return np.asarray(cholesky_solve(L, J).T)


def test_damped_pinv_is_exact_away_from_singularities_and_bounded_near_them() -> None:
    rng = np.random.default_rng(7)
    J = rng.normal(size=(6, 7))
    assert np.allclose(damped_pinv(J), np.linalg.pinv(J), atol=1e-12)
    U, _, Vt = np.linalg.svd(J, full_matrices=False)
    for s_min in [1e-3, 1e-6, 0.0]:
        s = np.array([2.0, 1.5, 1.0, 0.8, 0.5, s_min])
        J_sing = (U * s) @ Vt
        gain = np.linalg.norm(damped_pinv(J_sing), 2)
        assert gain < 1.0 / SIGMA_SAFE  # never the 1/s_min blow-up of the plain pseudoinverse
    # continuous at the threshold
    s = np.array([2.0, 1.5, 1.0, 0.8, 0.5, SIGMA_SAFE])
    J_edge = (U * s) @ Vt
    s[-1] = SIGMA_SAFE * (1 - 1e-9)
    J_in = (U * s) @ Vt
    assert np.allclose(damped_pinv(J_edge), damped_pinv(J_in), atol=1e-5)

"""wbqp.tree against pinocchio: placements, Jacobians, CoM, integration, contact holding."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.linalg import null_space

from wbqp.contacts import advance
from wbqp.kinematics import LWA, Kinematics
from wbqp.robot import Robot, load_robot
from wbqp.tree import Tree, chain_placement, integrate
from wbqp.types import LIMBS

from .conftest import random_configuration

ROBOTS = ("talos", "g1", "talos_full", "g1_full", "romeo")  # romeo: unaligned axes


@pytest.fixture(scope="module", params=ROBOTS)
def any_robot(request: pytest.FixtureRequest) -> Robot:
    return load_robot(request.param)


def test_kinematics_equal_pinocchio(any_robot: Robot) -> None:
    model, data = any_robot.model, any_robot.model.createData()
    kin = Kinematics(any_robot)
    rng = np.random.default_rng(3)
    for _ in range(10):
        q = random_configuration(any_robot, rng, spread=1.0)
        kin.update(q)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        pin.jacobianCenterOfMass(model, data, False)
        for j in range(1, model.njoints):
            assert np.allclose(kin.oR[j], data.oMi[j].rotation, atol=1e-12)
            assert np.allclose(kin.op[j], data.oMi[j].translation, atol=1e-12)
        for i, limb in enumerate(LIMBS):
            frame = any_robot.limbs[limb].frame_id
            assert np.allclose(kin.positions[i], data.oMf[frame].translation, atol=1e-12)
            assert np.allclose(kin.rotations[i], data.oMf[frame].rotation, atol=1e-12)
            J = pin.getFrameJacobian(model, data, frame, LWA)
            assert np.allclose(kin.Jf[i], J, atol=1e-12)
        assert np.allclose(kin.c, data.com[0], atol=1e-12)
        assert np.allclose(kin.Jcom, data.Jcom, atol=1e-12)


def test_whole_body_jacobians_match_finite_differences(any_robot: Robot) -> None:
    """Every column, the free-flyer's included, against central differences of pin.integrate."""
    rng = np.random.default_rng(4)
    model, eps = any_robot.model, 1e-6
    kin, plus, minus = Kinematics(any_robot), Kinematics(any_robot), Kinematics(any_robot)
    q = random_configuration(any_robot, rng)
    kin.update(q)
    v = rng.normal(size=model.nv)
    plus.update(pin.integrate(model, q, eps * v))
    minus.update(pin.integrate(model, q, -eps * v))
    for i in range(len(LIMBS)):
        dp = (plus.positions[i] - minus.positions[i]) / (2 * eps)
        dR = pin.log3(plus.rotations[i] @ minus.rotations[i].T) / (2 * eps)
        assert np.allclose(kin.Jf[i] @ v, np.concatenate([dp, dR]), atol=1e-7)
    assert np.allclose(kin.Jcom @ v, (plus.c - minus.c) / (2 * eps), atol=1e-7)


def test_integrate_equals_pinocchio(any_robot: Robot) -> None:
    rng = np.random.default_rng(5)
    model, kin = any_robot.model, Kinematics(any_robot)
    for scale in (1e-9, 1e-3, 1.0):  # the series branch, a tick, a large step
        q = random_configuration(any_robot, rng)
        v = scale * rng.normal(size=model.nv)
        ours, theirs = integrate(kin.tree.joints, q, v, 0.5), pin.integrate(model, q, 0.5 * v)
        assert np.allclose(ours[7:], theirs[7:], atol=1e-14)
        M, N = pin.XYZQUATToSE3(ours[:7]), pin.XYZQUATToSE3(theirs[:7])
        assert np.allclose(M.homogeneous, N.homogeneous, atol=1e-12)


def test_chain_placement_equals_the_tree(any_robot: Robot) -> None:
    kin = Kinematics(any_robot)
    t = kin.tree
    kin.update(random_configuration(any_robot, np.random.default_rng(6)))
    for i in range(len(LIMBS)):
        R, p = chain_placement(
            t.joints, t.axes, t.placements, kin.q, t.frame_joints[i], t.frame_placements[i]
        )
        assert np.allclose(R, kin.rotations[i], atol=1e-13)
        assert np.allclose(p, kin.positions[i], atol=1e-13)


def test_advance_puts_both_feet_back(robot: Robot) -> None:
    """Rates that keep both feet still to first order (the solvers' kind), over a tick: the
    base foot lands exactly on its reference, the other one within 1e-10 m after one Newton
    step (from the integration's second-order error, 1e-5 m), and the hands move as integrated."""
    rng = np.random.default_rng(7)
    kin = Kinematics(robot)
    t = kin.tree
    q = robot.q_nominal.copy()
    kin.update(q)
    ref_R, ref_p = kin.rotations.copy(), kin.positions.copy()
    feet_still = null_space(np.vstack([kin.Jf[0], kin.Jf[1]]))
    v = feet_still @ rng.normal(size=feet_still.shape[1])
    v *= 0.5 / np.abs(v).max()  # up to 0.5 rad/s
    q_next = advance(
        t.joints,
        t.axes,
        t.placements,
        t.frame_joints,
        t.frame_placements,
        q,
        v,
        0.005,
        0,
        1,
        ref_R,
        ref_p,
        kin.Jf,
        robot.limb_cols,
        robot.limb_ncols,
        robot.model.lowerPositionLimit,
        robot.model.upperPositionLimit,
    )
    after = Kinematics(robot)
    after.update(q_next)
    assert np.allclose(after.positions[0], ref_p[0], atol=1e-14)
    assert np.allclose(after.rotations[0], ref_R[0], atol=1e-14)
    assert np.linalg.norm(after.positions[1] - ref_p[1]) < 1e-10
    assert np.linalg.norm(pin.log3(after.rotations[1] @ ref_R[1].T)) < 1e-10
    hands = np.concatenate([robot.limbs[h].idx_q for h in ("left_hand", "right_hand")])
    integrated = pin.integrate(robot.model, q, 0.005 * v)
    assert np.allclose(q_next[hands], integrated[hands], atol=1e-15)


@pytest.mark.parametrize("name", ["talos", "g1", "romeo"])
def test_centroidal_rate_and_difference_are_pinocchios(name: str) -> None:
    """The compiled momentum rate at random (q, v, a) and the configuration difference."""
    from wbqp.tree import centroidal_rate, configuration_difference

    robot = load_robot(name)
    model, data = robot.model, robot.model.createData()
    tree = Tree.of(model, [])
    rng = np.random.default_rng(3)
    for _ in range(20):
        q0 = pin.integrate(model, robot.q_nominal, rng.normal(0, 0.5, model.nv))
        q1 = pin.integrate(model, q0, rng.normal(0, 0.5, model.nv))
        d = configuration_difference(tree.joints, q0, q1)
        assert np.allclose(d, pin.difference(model, q0, q1), atol=1e-12)
        v, a = rng.normal(0, 1, model.nv), rng.normal(0, 3, model.nv)
        dh = pin.computeCentroidalMomentumTimeVariation(model, data, q0, v, a)
        c, f, dL = centroidal_rate(
            tree.joints, tree.axes, tree.placements, tree.inertias, tree.rotational, q0, v, a
        )
        assert np.allclose(c, data.com[0], atol=1e-12)
        assert np.allclose(f, dh.linear, atol=1e-10) and np.allclose(dL, dh.angular, atol=1e-10)

"""Multibody ZMP and support-polygon margins."""

from __future__ import annotations

import numpy as np
import pytest

from wbqp.robot import Robot
from wbqp.zmp import GRAVITY, ZmpMeter, signed_margin, support_polygon

from .conftest import random_configuration
from .oracles import pinocchio_zmp, zmp_from_momentum_rate


def test_point_mass_reduces_to_eq4() -> None:
    c, c_ddot, m = np.array([0.1, -0.05, 0.8]), np.array([0.3, -0.2, 0.0]), 50.0
    p = zmp_from_momentum_rate(c, m * c_ddot, np.zeros(3), m)
    omega_n2 = GRAVITY / c[2]
    assert np.allclose(p, c[:2] - c_ddot[:2] / omega_n2)


def test_angular_momentum_rate_moves_the_zmp() -> None:
    c, m = np.array([0.0, 0.0, 1.0]), 10.0
    p = zmp_from_momentum_rate(c, np.zeros(3), np.array([0.0, 9.81, 0.0]), m)  # L'_y = m g * 0.1
    assert np.allclose(p, [-0.1, 0.0])


def test_signed_margin_inside_outside_and_on_edge() -> None:
    square = support_polygon(np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]], dtype=float))
    assert len(square) == 4
    assert signed_margin(np.array([0.5, 0.5]), square) == pytest.approx(0.5)
    assert signed_margin(np.array([0.9, 0.5]), square) == pytest.approx(0.1)
    assert signed_margin(np.array([1.0, 0.3]), square) == pytest.approx(0.0)
    assert signed_margin(np.array([2.0, 0.5]), square) == pytest.approx(-1.0)
    assert signed_margin(np.array([2.0, 2.0]), square) == pytest.approx(-np.sqrt(2))


def test_zmp_of_a_robot_at_rest_is_under_its_com(robot: Robot) -> None:
    import pinocchio as pin

    q = robot.q_nominal
    p, c_ddot = ZmpMeter(robot, 0.005).at(q, q, q)
    com = pin.centerOfMass(robot.model, robot.model.createData(), q)
    assert np.allclose(p, com[:2], atol=1e-12) and np.allclose(c_ddot, 0.0)


def test_the_compiled_zmp_is_pinocchios(robot: Robot) -> None:
    """`ZmpMeter.at` (compiled: configuration differences, centroidal momentum rate, the
    formula) against pinocchio's difference and computeCentroidalMomentumTimeVariation."""
    import pinocchio as pin

    rng = np.random.default_rng(7)
    meter, dt = ZmpMeter(robot, 0.005), 0.005
    for _ in range(20):
        q = random_configuration(robot, rng)
        q_prev = pin.integrate(robot.model, q, rng.normal(0, 0.01, robot.model.nv))
        q_next = pin.integrate(robot.model, q, rng.normal(0, 0.01, robot.model.nv))
        p, c_ddot = meter.at(q_prev, q, q_next)
        p_ref, c_ddot_ref = pinocchio_zmp(robot.model, q_prev, q, q_next, dt)
        assert np.allclose(p, p_ref, atol=1e-9) and np.allclose(c_ddot, c_ddot_ref, atol=1e-7)

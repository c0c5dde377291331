"""Holding the contacts exactly after each integration step.

Integrating q (+) v dt follows the contact constraints to first order only. After each
step the free-flyer is moved so that the base limb's end frame is exactly on its reference
placement (re-anchoring: joints unchanged), and each other support foot is brought back
onto its placement by Newton steps on its own leg's joints (the correction is of the order
of the integration error, 1e-6 rad; it is clipped to the joint limits).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from wbqp.robot import FloatArray, LimbName, Robot


class ContactKeeper:
    def __init__(self, robot: Robot) -> None:
        self.model = robot.model
        self.data = robot.model.createData()
        self.limbs = robot.limbs
        self.q_min = robot.model.lowerPositionLimit
        self.q_max = robot.model.upperPositionLimit

    def hold(
        self,
        q: FloatArray,
        base: LimbName,
        placements: dict[LimbName, pin.SE3],
        supports: tuple[LimbName, ...],
    ) -> FloatArray:
        """q with the base limb re-anchored and the other support feet back in place.

        One forward kinematics serves both: re-anchoring moves the whole robot by one rigid
        transform C, so the other foot then sits at C M. One Newton step on its leg brings an
        integration error of 1e-6 m to 1e-12 m."""
        model, data = self.model, self.data
        q = q.copy()
        pin.forwardKinematics(model, data, q)
        actual = pin.updateFramePlacement(model, data, self.limbs[base].frame_id)
        C = placements[base] * actual.inverse()
        q[:7] = pin.SE3ToXYZQUAT(C * pin.XYZQUATToSE3(q[:7]))
        for foot in supports:
            if foot == base:
                continue
            limb = self.limbs[foot]
            current = C * pin.updateFramePlacement(model, data, limb.frame_id)
            error = pin.log6(current.actInv(placements[foot])).vector
            if np.max(np.abs(error)) < 1e-13:
                continue
            J = pin.computeFrameJacobian(model, data, q, limb.frame_id, pin.LOCAL)[:, limb.idx_v]
            square = J.shape[0] == J.shape[1]
            step = np.linalg.solve(J, error) if square else np.linalg.lstsq(J, error, rcond=None)[0]
            q[limb.idx_q] = np.clip(
                q[limb.idx_q] + step, self.q_min[limb.idx_q], self.q_max[limb.idx_q]
            )
        return q

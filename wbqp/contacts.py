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
    def __init__(self, robot: Robot, newton_steps: int = 2) -> None:
        self.model = robot.model
        self.data = robot.model.createData()
        self.limbs = robot.limbs
        self.q_min = robot.model.lowerPositionLimit
        self.q_max = robot.model.upperPositionLimit
        self.newton_steps = newton_steps

    def hold(
        self,
        q: FloatArray,
        base: LimbName,
        placements: dict[LimbName, pin.SE3],
        supports: tuple[LimbName, ...],
    ) -> FloatArray:
        """q with the base limb re-anchored and the other support feet back in place."""
        model, data = self.model, self.data
        q = q.copy()
        base_frame = self.limbs[base].frame_id
        pin.forwardKinematics(model, data, q)
        actual = pin.updateFramePlacement(model, data, base_frame)
        q[:7] = pin.SE3ToXYZQUAT(placements[base] * actual.inverse() * pin.XYZQUATToSE3(q[:7]))
        for foot in supports:
            if foot == base:
                continue
            limb = self.limbs[foot]
            for _ in range(self.newton_steps):
                pin.forwardKinematics(model, data, q)
                current = pin.updateFramePlacement(model, data, limb.frame_id)
                error = pin.log6(current.actInv(placements[foot])).vector
                if np.max(np.abs(error)) < 1e-13:
                    break
                pin.computeJointJacobians(model, data, q)
                J = pin.getFrameJacobian(model, data, limb.frame_id, pin.LOCAL)[:, limb.idx_v]
                q[limb.idx_q] += (
                    np.linalg.solve(J, error)
                    if J.shape[0] == J.shape[1]
                    else np.linalg.lstsq(J, error, rcond=None)[0]
                )
                q[limb.idx_q] = np.clip(
                    q[limb.idx_q], self.q_min[limb.idx_q], self.q_max[limb.idx_q]
                )
        return q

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

from wbqp.fast import reanchor
from wbqp.kinematics import Kinematics
from wbqp.robot import FloatArray, LimbName, Robot


class ContactKeeper:
    def __init__(self, robot: Robot) -> None:
        self.model = robot.model
        self.data = robot.model.createData()
        self.limbs = robot.limbs
        self.q_min = robot.model.lowerPositionLimit
        self.q_max = robot.model.upperPositionLimit
        eye, zero = np.eye(3), np.zeros(3)
        self._none = (
            eye,
            zero,
            eye,
            zero,
            np.eye(6),
            np.zeros(0, dtype=np.intp),
            self.q_min,
            self.q_max,
        )

    def hold(
        self,
        q: FloatArray,
        base: LimbName,
        placements: dict[LimbName, pin.SE3],
        supports: tuple[LimbName, ...],
        kin: Kinematics,
    ) -> FloatArray:
        """q with the base limb re-anchored and the other support feet back in place.

        One forward kinematics serves both: re-anchoring moves the whole robot by one rigid
        transform C, so the other foot then sits at C M. One Newton step on its leg, with the
        leg's world-aligned Jacobian of this tick (`kin`, one step of 1e-3 rad away), brings
        an integration error of 1e-6 m under 1e-10 m."""
        model, data = self.model, self.data
        pin.forwardKinematics(model, data, q)
        actual = pin.updateFramePlacement(model, data, self.limbs[base].frame_id)
        anchor = placements[base]
        others = [foot for foot in supports if foot != base]
        if not others:
            return reanchor(
                q,
                actual.rotation,
                actual.translation,
                anchor.rotation,
                anchor.translation,
                *self._none,
            )
        foot = others[0]
        limb = self.limbs[foot]
        current = pin.updateFramePlacement(model, data, limb.frame_id)
        target = placements[foot]
        return reanchor(
            q,
            actual.rotation,
            actual.translation,
            anchor.rotation,
            anchor.translation,
            current.rotation,
            current.translation,
            target.rotation,
            target.translation,
            kin.J(foot),
            limb.idx_q,
            self.q_min,
            self.q_max,
        )

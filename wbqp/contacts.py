"""Holding the contacts exactly after each integration step.

Integrating q (+) v dt follows the contact constraints to first order only. After each
step the free-flyer is moved so that the base limb's end frame is exactly on its reference
placement (re-anchoring: joints unchanged), and the other support foot is brought back
onto its placement by one Newton step on its own leg's joints (the correction is of the
order of the integration error, 1e-6 rad; it is clipped to the joint limits).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from wbqp.fast import reanchor
from wbqp.kinematics import Kinematics
from wbqp.robot import LIMBS, FloatArray, Robot
from wbqp.scenario import References


class ContactKeeper:
    def __init__(self, robot: Robot) -> None:
        self.model = robot.model
        self.data = robot.model.createData()
        self.limbs = robot.limbs
        self.q_min = robot.model.lowerPositionLimit
        self.q_max = robot.model.upperPositionLimit
        self._frame_ids = [robot.limbs[limb].frame_id for limb in LIMBS]
        self._oMf = [self.data.oMf[f] for f in self._frame_ids]
        self._idx_q = [robot.limbs[limb].idx_q for limb in LIMBS]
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

    def hold(self, q: FloatArray, refs: References, kin: Kinematics) -> FloatArray:
        """q with the base limb re-anchored and the other support feet back in place.

        One forward kinematics serves both: re-anchoring moves the whole robot by one rigid
        transform C, so the other foot then sits at C M. One Newton step on its leg, with the
        leg's world-aligned Jacobian of this tick (`kin`, one step of 1e-3 rad away), brings
        an integration error of 1e-6 m under 1e-10 m."""
        pin.forwardKinematics(self.model, self.data, q)
        base = LIMBS.index(refs.base_limb)
        actual = self._placement(base)
        others = [LIMBS.index(f) for f in refs.support if f != refs.base_limb]
        if not others:
            return reanchor(
                q,
                actual.rotation,
                actual.translation,
                refs.ref_rot[base],
                refs.ref_pos[base],
                *self._none,
            )
        foot = others[0]
        current = self._placement(foot)
        return reanchor(
            q,
            actual.rotation,
            actual.translation,
            refs.ref_rot[base],
            refs.ref_pos[base],
            current.rotation,
            current.translation,
            refs.ref_rot[foot],
            refs.ref_pos[foot],
            kin.J(LIMBS[foot]),
            self._idx_q[foot],
            self.q_min,
            self.q_max,
        )

    def _placement(self, i: int) -> pin.SE3:
        """Limb i's end frame after the forward kinematics (a reference into `data`)."""
        pin.updateFramePlacement(self.model, self.data, self._frame_ids[i])
        return self._oMf[i]

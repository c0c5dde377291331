"""What one tick asks of the robot: desired velocities with feedback, shared by all solvers.

`Command` is the paper's set of desired motions for one tick: the base limb, the support
feet, the embedded limb twists x_i,d' (Eq. 23), the limbs held still, the CoM velocity u
(Eq. 39) and the body angular velocity w_o,d (Eq. 22). Every twist is [v; w] of the frame
origin in the world frame and already holds feedback on the pose error, so integration does
not drift.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from wbqp.kinematics import Kinematics
from wbqp.robot import FloatArray, LimbName
from wbqp.scenario import References


@dataclass
class Command:
    base_limb: LimbName
    contacts: tuple[LimbName, ...]
    embedded: dict[LimbName, FloatArray]
    still: tuple[LimbName, ...]
    com_velocity: FloatArray
    body_angular_velocity: FloatArray
    names: dict[LimbName, str] = field(default_factory=dict)  # what each embedded twist is for


MAX_FEEDBACK = (0.5, 2.0)  # saturation of the feedback term [m/s], [rad/s]


def _saturate(v: FloatArray, limit: float) -> FloatArray:
    norm = float(np.linalg.norm(v))
    return v if norm <= limit else v * (limit / norm)


def pose_feedback_twist(
    current: pin.SE3, reference: pin.SE3, reference_twist: FloatArray, gain: float
) -> FloatArray:
    """x_d' = x_ref' + sat(gain * [p_ref - p; log(R_ref R^T)]) (world frame) [m/s, rad/s].

    The feedback saturates at MAX_FEEDBACK, far above what tracking errors of a reachable
    target ask for, so an unreachable one is pushed towards steadily, not at any speed."""
    twist = np.array(reference_twist, dtype=float)
    twist[:3] += _saturate(gain * (reference.translation - current.translation), MAX_FEEDBACK[0])
    twist[3:] += _saturate(
        gain * pin.log3(reference.rotation @ current.rotation.T), MAX_FEEDBACK[1]
    )
    return twist


def rotation_feedback(
    current: FloatArray, reference: FloatArray, reference_w: FloatArray, gain: float
) -> FloatArray:
    """w_d = w_ref + sat(gain * log(R_ref R^T)) (world frame) [rad/s]."""
    return np.asarray(
        reference_w + _saturate(gain * pin.log3(reference @ current.T), MAX_FEEDBACK[1])
    )


def build_command(
    refs: References, kin: Kinematics, u: FloatArray, gain: float, dt: float
) -> Command:
    """The tick's `Command`: support feet other than the base limb are embedded with a
    deadbeat correction (gain 1/dt) of their drift; targets and held feet with `gain` [1/s]."""
    embedded: dict[LimbName, FloatArray] = {}
    names: dict[LimbName, str] = {}
    for limb, ref in refs.poses.items():
        if limb == refs.base_limb:
            continue
        contact = limb in refs.support
        k = 1.0 / dt if contact else gain
        embedded[limb] = pose_feedback_twist(kin.placement(limb), ref.placement, ref.twist, k)
        names[limb] = "contact" if contact else ("target" if limb in refs.targeted else "hold")
    w_d = rotation_feedback(kin.R_o, refs.body_rotation, refs.body_angular_velocity, gain)
    return Command(refs.base_limb, refs.support, embedded, refs.still, u, w_d, names)

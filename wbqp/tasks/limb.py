"""Tasks on a limb's end frame or joints: a contact, a pose target, joints held still."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from wbqp.errors import ArgumentError
from wbqp.tasks.task import Task, check_gain
from wbqp.types import FEET, LIMBS, FloatArray, LimbName


def check_limb(kind: str, limb: str, allowed: tuple[str, ...] = LIMBS) -> LimbName:
    if limb not in allowed:
        raise ArgumentError(f"{kind}.limb", repr(limb), " | ".join(allowed))
    return limb  # type: ignore[return-value]


def check_vector(name: str, value: object, n: int) -> FloatArray:
    """`value` as n finite numbers; None as n zeros."""
    if value is None:
        return np.zeros(n)
    a = np.asarray(value, dtype=float)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        found = f"an array of shape {a.shape}: {np.array2string(a, threshold=8)}"
        raise ArgumentError(name, found, f"{n} finite numbers")
    return a


def check_rotation(name: str, value: object) -> FloatArray:
    R = np.asarray(value, dtype=float)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise ArgumentError(name, f"an array of shape {R.shape}", "a finite 3 x 3 rotation")
    if np.max(np.abs(R.T @ R - np.eye(3))) > 1e-6 or np.linalg.det(R) < 0:
        raise ArgumentError(name, "a matrix that is not a rotation", "R^T R = I, det R = 1")
    return R


class ContactTask(Task):
    """A support foot held in place: J_i v = 0 plus a deadbeat correction of its drift
    (gain 1/dt). Its placement is where it is when the task is first used, unless given.
    One contact is the paper's base limb (Eq. 16), eliminated rather than stacked: the one
    with `base=True`, else the first contact of the stack."""

    kind = "contact"
    default_priority = 0

    def __init__(
        self,
        foot: str,
        priority: int | None = None,
        base: bool = False,
        placement: pin.SE3 | None = None,
    ) -> None:
        super().__init__(priority)
        self.limb = check_limb(self.kind, foot, FEET)
        self.base = bool(base)
        self.placement = placement


class FrameTask(Task):
    """A limb's end frame to a placement (Eq. 23): J_i v = x_ref' + sat(gain [p_ref - p;
    log(R_ref R^T)]), world frame. Without a target it holds its pose of first use."""

    kind = "frame"
    default_priority = 3

    def __init__(self, limb: str, priority: int | None = None, gain: float = 20.0) -> None:
        super().__init__(priority)
        self.limb = check_limb(self.kind, limb)
        self.gain = check_gain(self.kind, gain)
        self.position: FloatArray | None = None  # None: the frame's, at first use
        self.rotation: FloatArray | None = None
        self.twist = np.zeros(6)

    def set_target(
        self, position: object, rotation: object | None = None, twist: object | None = None
    ) -> None:
        """position [m] and rotation (3 x 3; None: unchanged) in the world frame, and the
        feedforward twist [v; w] [m/s, rad/s] (None: zero)."""
        self.position = check_vector(f"{self.kind}.position", position, 3)
        if rotation is not None:
            self.rotation = check_rotation(f"{self.kind}.rotation", rotation)
        self.twist = check_vector(f"{self.kind}.twist", twist, 6)


class JointHoldTask(Task):
    """A limb's joints held still: q_i' = 0 (a hand with nothing to do)."""

    kind = "hold"
    default_priority = 2

    def __init__(self, limb: str, priority: int | None = None) -> None:
        super().__init__(priority)
        self.limb = check_limb(self.kind, limb)

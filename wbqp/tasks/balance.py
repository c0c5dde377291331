"""The balance tasks: the CoM driven by the posture law (Eq. 30, 39), the body orientation."""

from __future__ import annotations

import numpy as np

from wbqp.tasks.limb import check_rotation, check_vector
from wbqp.tasks.task import Task, check_gain
from wbqp.types import FloatArray


class ComTask(Task):
    """J_com v = u, with u from the posture law (Eq. 30) on the CoM reference c_d, its rate
    c_d' and the ZMP reference p_d = c_d - c_d'' c_d,z / g (Eq. 26), against the measured CoM
    and ZMP. Without a target it holds the CoM of first use. kp, kc: the gains of Eq. (30)."""

    kind = "com"
    default_priority = 1

    def __init__(self, priority: int | None = None, kp: float = 1.0, kc: float = 6.0) -> None:
        super().__init__(priority)
        self.kp, self.kc = check_gain("com.kp", kp), check_gain("com.kc", kc)
        self.com: FloatArray | None = None
        self.velocity = np.zeros(3)
        self.acceleration = np.zeros(3)

    def set_target(
        self, com: object, velocity: object | None = None, acceleration: object | None = None
    ) -> None:
        """c_d [m], c_d' [m/s], c_d'' [m/s^2], world frame."""
        self.com = check_vector("com.com", com, 3)
        self.velocity = check_vector("com.velocity", velocity, 3)
        self.acceleration = check_vector("com.acceleration", acceleration, 3)


class BodyOrientationTask(Task):
    """The body's angular velocity (Eq. 22): w_o = w_ref + sat(gain log(R_ref R_o^T)). Without
    a target it holds the orientation of first use."""

    kind = "body"
    default_priority = 1

    def __init__(self, priority: int | None = None, gain: float = 20.0) -> None:
        super().__init__(priority)
        self.gain = check_gain(self.kind, gain)
        self.rotation: FloatArray | None = None
        self.angular_velocity = np.zeros(3)

    def set_target(self, rotation: object, angular_velocity: object | None = None) -> None:
        """R_ref (3 x 3) and w_ref [rad/s], world frame."""
        self.rotation = check_rotation("body.rotation", rotation)
        self.angular_velocity = check_vector("body.angular_velocity", angular_velocity, 3)

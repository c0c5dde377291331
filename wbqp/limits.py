"""Joint limits as box bounds on the joint rates q' over one control period.

Position limits: q + q' dt stays in [q_min, q_max], so (q_min - q)/dt <= q' <= (q_max - q)/dt,
which holds at the very tick a joint arrives at its stop (joints integrate linearly). A joint
also brakes before its stop: |q'| <= sqrt(2 a_max d) at distance d, so it arrives with a
deceleration under a_max instead of stopping dead from full speed in one tick.
Velocity limits: |q'| <= v_max from the URDF (joints whose URDF limit is 0 have none).
A joint found outside its range may only move back towards it.
"""

from __future__ import annotations

import numpy as np

from wbqp.robot import FloatArray, Robot


class JointLimits:
    def __init__(
        self, robot: Robot, position: bool = True, velocity: bool = True, braking: float = 20.0
    ) -> None:
        model = robot.model
        self.position = position
        self.velocity = velocity
        self.braking = braking  # a_max [rad/s^2]
        self.q_min = np.asarray(model.lowerPositionLimit[7:], dtype=float)
        self.q_max = np.asarray(model.upperPositionLimit[7:], dtype=float)
        v_max = np.asarray(model.velocityLimit[6:], dtype=float)
        self.v_max = np.where(v_max > 0, v_max, np.inf)
        self.names = tuple(model.names[j] for j in range(2, model.njoints))
        n = len(self.q_min)
        self.lb, self.ub = np.empty(n), np.empty(n)

    def bounds(self, q: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
        """(lb, ub) on q' [rad/s] at configuration q; views into preallocated arrays."""
        lb, ub = self.lb, self.ub
        if self.velocity:
            np.negative(self.v_max, out=lb)
            ub[:] = self.v_max
        else:
            lb[:], ub[:] = -np.inf, np.inf
        if self.position:
            joints = q[7:]
            below, above = joints - self.q_min, self.q_max - joints  # distances to the stops
            np.maximum(lb, -below / dt, out=lb)
            np.minimum(ub, above / dt, out=ub)
            if self.braking > 0:
                np.maximum(lb, -np.sqrt(2 * self.braking * np.maximum(below, 0.0)), out=lb)
                np.minimum(ub, np.sqrt(2 * self.braking * np.maximum(above, 0.0)), out=ub)
            np.maximum(ub, np.minimum(lb, 0.0), out=ub)  # outside the range: back towards it
            np.minimum(lb, np.maximum(ub, 0.0), out=lb)
        return lb, ub

    def active(self, x: FloatArray, tol: float = 1e-9) -> list[str]:
        """Names of the joints whose rate sits on a bound."""
        hit = (x <= self.lb + tol) | (x >= self.ub - tol)
        return [self.names[i] for i in np.flatnonzero(hit)]

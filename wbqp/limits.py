"""Joint limits as box bounds on the joint rates q' over one control period.

Position limits: q + q' dt stays in [q_min, q_max], so (q_min - q)/dt <= q' <= (q_max - q)/dt,
which holds at the very tick a joint arrives at its stop (joints integrate linearly). A joint
also brakes before its stop: |q'| <= sqrt(2 a_max d) at distance d, so it arrives with a
deceleration under a_max instead of stopping dead from full speed in one tick.
Velocity limits: |q'| <= v_max from the URDF (joints whose URDF limit is 0 have none).
Acceleration limits (an addition, off unless asked for): |q' - q'_prev| <= a_max dt, q'_prev
the rates of the tick before, so that a bound switching on changes the rates by at most
a_max dt a tick instead of at once (the CoM's acceleration, hence the ZMP, would jump). They
give way to the position and velocity limits where both cannot hold: the rate closest to
the acceleration window within those.
Jerk limits (an addition, off unless asked for): |q' - 2 q'_prev + q'_prev2| <= j_max dt^2,
q'_prev2 the rates two ticks before, so that an acceleration changes by at most j_max dt a
tick: a rate leaving its bound (its acceleration would turn from -a_max to +a_max at once)
no longer kicks the ZMP in one tick. They give way to the limits above, as the
acceleration limits do.
A joint found outside its range may only move back towards it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numba import njit

from wbqp.errors import ArgumentError
from wbqp.robot import Robot
from wbqp.types import FloatArray, IntArray

VELOCITY_MARGIN = 1e-5  # relative
ON_BOUND = 1e-9  # [rad/s] a rate this close to a bound sits on it


class PositionLimit:
    """Joint position limits of the URDF, with braking at `braking` [rad/s^2] before a stop."""

    def __init__(self, braking: float = 20.0) -> None:
        if not (isinstance(braking, int | float) and np.isfinite(braking) and braking >= 0):
            raise ArgumentError(
                "PositionLimit.braking", repr(braking), "a finite a_max >= 0 [rad/s^2]"
            )
        self.braking = float(braking)

    def bounds(self, robot: Robot, q: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
        """(lb, ub) on q' [rad/s] at q over dt [s]."""
        return JointLimits(robot, True, False, self.braking).bounds(q, dt)


class VelocityLimit:
    """Joint velocity limits of the URDF (less VELOCITY_MARGIN of them)."""

    def bounds(self, robot: Robot, q: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
        """(lb, ub) on q' [rad/s]."""
        return JointLimits(robot, False, True).bounds(q, dt)


class AccelerationLimit:
    """|q'_k - q'_{k-1}| <= a_max dt on every joint, a_max [rad/s^2] (module docstring)."""

    def __init__(self, a_max: float) -> None:
        if not (isinstance(a_max, int | float) and np.isfinite(a_max) and a_max > 0):
            raise ArgumentError(
                "AccelerationLimit.a_max", repr(a_max), "a finite a_max > 0 [rad/s^2]"
            )
        self.a_max = float(a_max)


class JerkLimit:
    """|q'_k - 2 q'_{k-1} + q'_{k-2}| <= j_max dt^2 on every joint, j_max [rad/s^3] (module
    docstring)."""

    def __init__(self, j_max: float) -> None:
        if not (isinstance(j_max, int | float) and np.isfinite(j_max) and j_max > 0):
            raise ArgumentError("JerkLimit.j_max", repr(j_max), "a finite j_max > 0 [rad/s^3]")
        self.j_max = float(j_max)


Limit = PositionLimit | VelocityLimit | AccelerationLimit | JerkLimit


class JointLimits:
    """The limits a QP applies, as one compiled call per tick (`joint_bounds`): their
    intersection, position (with braking) and velocity as switched on."""

    @classmethod
    def of(cls, robot: Robot, limits: Sequence[Limit]) -> JointLimits:
        for i, limit in enumerate(limits):
            if not isinstance(limit, PositionLimit | VelocityLimit | AccelerationLimit | JerkLimit):
                raise ArgumentError(
                    f"limits[{i}]",
                    repr(limit)[:60],
                    "PositionLimit, VelocityLimit, AccelerationLimit or JerkLimit",
                )
        position = [limit for limit in limits if isinstance(limit, PositionLimit)]
        braking = min((limit.braking for limit in position), default=0.0)
        velocity = any(isinstance(limit, VelocityLimit) for limit in limits)
        accelerations = [limit.a_max for limit in limits if isinstance(limit, AccelerationLimit)]
        jerks = [limit.j_max for limit in limits if isinstance(limit, JerkLimit)]
        return cls(
            robot,
            bool(position),
            velocity,
            braking,
            min(accelerations, default=0.0),
            min(jerks, default=0.0),
        )

    def __init__(
        self,
        robot: Robot,
        position: bool = True,
        velocity: bool = True,
        braking: float = 20.0,
        acceleration: float = 0.0,
        jerk: float = 0.0,
    ) -> None:
        """`braking`: the deceleration before a stop [rad/s^2]; `acceleration`: a_max of the
        acceleration limits [rad/s^2] (0: none); `jerk`: j_max of the jerk limits [rad/s^3]
        (0: none)."""
        model = robot.model
        self.position = position
        self.velocity = velocity
        self.braking = braking  # a_max [rad/s^2]
        self.acceleration = acceleration  # [rad/s^2], 0: no acceleration limits
        self.jerk = jerk  # [rad/s^3], 0: no jerk limits
        self.q_min = np.asarray(model.lowerPositionLimit[7:], dtype=float)
        self.q_max = np.asarray(model.upperPositionLimit[7:], dtype=float)
        v_max = np.asarray(model.velocityLimit[6:], dtype=float)
        # a relative margin leaves room for the contact correction after integration
        # (wbqp.contacts, about 1e-7 rad a tick), so the realised rates stay under the limit
        self.v_max = np.where(v_max > 0, v_max * (1.0 - VELOCITY_MARGIN), np.inf)
        self.names = tuple(model.names[j] for j in range(2, model.njoints))

    def bounds(
        self,
        q: FloatArray,
        dt: float,
        rates: FloatArray | None = None,
        rates_before: FloatArray | None = None,
    ) -> tuple[FloatArray, FloatArray]:
        """(lb, ub) on q' [rad/s] at configuration q (`joint_bounds`), `rates` the joint rates
        of the tick before (for the acceleration and jerk limits; none: at rest) and
        `rates_before` those of the tick before it (for the jerk limits; none: at rest)."""
        n = len(self.q_min)
        for name, value, size in (
            ("q", q, 7 + n),
            ("rates", rates, n),
            ("rates_before", rates_before, n),
        ):
            if value is not None and np.shape(value) != (size,):
                raise ArgumentError(
                    f"JointLimits.bounds {name}", f"shape {np.shape(value)}", f"shape ({size},)"
                )
        rest = np.zeros(n)
        return joint_bounds(
            q[7:],
            dt,
            self.q_min,
            self.q_max,
            self.v_max,
            self.position,
            self.velocity,
            self.braking,
            rest if rates is None else rates,
            self.acceleration,
            rest if rates_before is None else rates_before,
            self.jerk,
        )

    def active(self, x: FloatArray, lb: FloatArray, ub: FloatArray) -> list[str]:
        """Names of the joints whose rate sits on a bound (within ON_BOUND)."""
        at = np.empty(len(x), dtype=np.int64)
        return self.named(at[: at_bounds(x, lb, ub, at)])

    def named(self, joints: IntArray) -> list[str]:
        """The names of joints (indices into the joint rates)."""
        return [self.names[i] for i in joints.tolist()]


@njit(cache=True)
def joint_bounds(
    joints: np.ndarray,
    dt: float,
    q_min: np.ndarray,
    q_max: np.ndarray,
    v_max: np.ndarray,
    position: bool,
    velocity: bool,
    braking: float,
    rates: np.ndarray,
    acceleration: float,
    rates_before: np.ndarray,
    jerk: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The module docstring's bounds, joint by joint; `rates` the joint rates of the tick
    before, `acceleration` a_max (0: no acceleration limits), `rates_before` the joint rates
    of the tick before that, `jerk` j_max (0: no jerk limits)."""
    n = len(joints)
    lb, ub = np.empty(n), np.empty(n)
    for i in range(n):
        lo, hi = (-v_max[i], v_max[i]) if velocity else (-np.inf, np.inf)
        if position:
            below, above = joints[i] - q_min[i], q_max[i] - joints[i]  # distances to the stops
            lo, hi = max(lo, -below / dt), min(hi, above / dt)
            if braking > 0:
                lo = max(lo, -np.sqrt(2 * braking * max(below, 0.0)))
                hi = min(hi, np.sqrt(2 * braking * max(above, 0.0)))
            if lo > hi:  # outside the range: only back towards it
                lo, hi = (hi, hi) if lo > 0 else (lo, lo)
        if acceleration > 0:  # within [lo, hi], as near the window as they allow
            step = acceleration * dt
            lo, hi = min(max(lo, rates[i] - step), hi), max(min(hi, rates[i] + step), lo)
        if jerk > 0:  # around the rate the last acceleration leads to, within [lo, hi]
            centre, step = 2.0 * rates[i] - rates_before[i], jerk * dt * dt
            lo, hi = min(max(lo, centre - step), hi), max(min(hi, centre + step), lo)
        lb[i], ub[i] = lo, hi
    return lb, ub


@njit(cache=True)
def at_bounds(x: np.ndarray, lb: np.ndarray, ub: np.ndarray, at: np.ndarray) -> int:
    """The number of rates x_i within ON_BOUND of lb_i or ub_i; their indices in at[:that]."""
    count = 0
    for i in range(len(x)):
        if x[i] <= lb[i] + ON_BOUND or x[i] >= ub[i] - ON_BOUND:
            at[count] = i
            count += 1
    return count

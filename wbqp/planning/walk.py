"""A `walk` phase as references over time: footsteps, ZMP, CoM (Eq. 26) and swing feet.

Swing foot, over s = tau / duration: z by step_height * 16 s^2 (1 - s)^2 over the landing
height's change (apex at mid-swing, zero vertical velocity at lift-off and touch-down,
never below either footprint; it clears the floor faster than a minimum-jerk bump, 5 mm at
s = 0.1 for a 4 cm step); x, y and the orientation (along the geodesic) by a minimum-jerk
profile between s = VERTICAL_SHARE and 1 - VERTICAL_SHARE, so that the foot lifts off and
touches down vertically, with no horizontal velocity while it is near the floor. On
MuJoCo (docs/physics.md), with the foot force control, the Talos walk's CoP is 25 mm RMS
off p_d with no vertical part (and a 64 s^3 (1 - s)^3 bump), 28 mm with this one
(0.1), 32-33 mm with 0.2: the shorter
the horizontal part, the harder the swing leg accelerates and the further it drags the
ZMP. Hands keep their joints; the body orientation is held.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from wbqp.planning.dynamics_filter import com_offset
from wbqp.planning.footsteps import plan_steps
from wbqp.planning.lipm import LipmPlan, min_jerk_poly, plan_com
from wbqp.robot import Robot
from wbqp.taskfile import WalkConfig
from wbqp.types import FloatArray, FootName


def sole_centre(robot: Robot, foot: FootName, placement: pin.SE3) -> FloatArray:
    sole = robot.soles[foot]
    local = np.array([0.5 * (sole.x[0] + sole.x[1]), 0.5 * (sole.y[0] + sole.y[1]), sole.z])
    return np.asarray(placement.act(local))


VERTICAL_SHARE = 0.1  # of a swing at each end, the foot moves only vertically


class SwingTable(NamedTuple):
    """A swing foot's references at the ticks of its segment, rows from tick `first` of the
    walk's grid: placements and secant twists [v; w] over the next tick (world frame)."""

    first: int
    positions: FloatArray  # (n, 3) [m]
    rotations: FloatArray  # (n, 3, 3)
    twists: FloatArray  # (n, 6) [m/s, rad/s]


class WalkPlan:
    """Footsteps, ZMP and CoM references of one walk phase, from the robot at its start."""

    def __init__(
        self,
        config: WalkConfig,
        robot: Robot,
        feet: dict[FootName, pin.SE3],
        com: FloatArray,
        base: FootName,
    ) -> None:
        self.config = config
        self.segments, self.final = plan_steps(config, feet, base)
        waypoints = [com[:2].copy()]
        last = len(self.segments) - 1
        for j, seg in enumerate(self.segments):
            if len(seg.support) == 1:
                waypoints.append(waypoints[-1])
            elif j == last:
                mid = 0.5 * (
                    sole_centre(robot, "left_foot", self.final["left_foot"])
                    + sole_centre(robot, "right_foot", self.final["right_foot"])
                )
                waypoints.append(mid[:2])
            else:
                prints = self._prints_at(j, feet)
                waypoints.append(sole_centre(robot, seg.stance, prints[seg.stance])[:2])
        # ZMP pieces: one per support segment, the last one split in a move and a rest (constant
        # ZMP, on which the CoM converges: the bounded LIPM solution needs p constant at the end)
        durations = [seg.duration for seg in self.segments]
        durations[-1:] = [0.5 * durations[-1]] * 2
        waypoints.append(waypoints[-1])
        zmp = [
            min_jerk_poly(waypoints[j], waypoints[j + 1], durations[j])
            for j in range(len(durations))
        ]
        self.lipm: LipmPlan = plan_com(zmp, np.array(durations), com, float(com[2]))
        self.duration = float(sum(durations))

    def _prints_at(self, j: int, feet: dict[FootName, pin.SE3]) -> dict[FootName, pin.SE3]:
        """Footprints after segment j."""
        prints = dict(feet)
        for seg in self.segments[: j + 1]:
            if seg.swing is not None and seg.end is not None:
                prints[seg.swing] = seg.end
        return prints

    def footprints(self) -> list[tuple[FootName, pin.SE3]]:
        """Every planned footprint, in order (for plots and the viewer)."""
        return [
            (seg.swing, seg.end)
            for seg in self.segments
            if seg.swing is not None and seg.end is not None
        ]

    def tabulate(self, dt: float) -> None:
        """The CoM and ZMP references of every tick of period dt [s], once, for `com_rows` and
        `swing_table` (evaluating the plan tick by tick costs about 100 us a tick)."""
        ticks = int(np.ceil(self.duration / dt)) + 2
        c, a, p = self.lipm.tabulate(np.arange(ticks) * dt)
        v = np.zeros_like(c)
        v[:-1] = (c[1:] - c[:-1]) / dt  # secants over the next tick
        self.dt, self.com, self.com_velocity, self.com_acceleration, self.zmp = dt, c, v, a, p
        starts = np.array([seg.t0 for seg in self.segments])
        self.segment_of = np.clip(
            np.searchsorted(starts, np.arange(ticks) * dt, side="right") - 1, 0, len(starts) - 1
        )
        self.n_ticks = ticks - 1  # the last row is only the last secant's end

    def correct(self, departure: FloatArray) -> None:
        """The dynamics filter (wbqp.planning.dynamics_filter) on the tabulated CoM
        references, for the ZMP departure (n, 2) [m] measured at the walk's ticks (rows past
        the table are dropped, missing rows are zero); p_d is unchanged."""
        delta = np.zeros((len(self.com), 2))
        rows = min(len(delta), len(departure))
        delta[:rows] = departure[:rows]
        dc, rate, acceleration = com_offset(delta, self.dt, self.lipm.c_z)
        self.com[:, :2] += dc
        self.com_velocity[:, :2] += rate
        self.com_acceleration[:, :2] += acceleration

    def swing_table(self, j: int, lift_off: pin.SE3) -> SwingTable:
        """The swing foot of segment j (which has one) from where it lifted off, at every
        tick of the segment on the `tabulate` grid."""
        seg = self.segments[j]
        assert seg.end is not None
        ticks = np.flatnonzero(self.segment_of[: self.n_ticks] == j)
        taus = np.append(ticks, ticks[-1] + 1) * self.dt - seg.t0
        positions, rotations, m = swing_path(
            lift_off, seg.end, taus, seg.duration, self.config.step_height
        )
        twists = np.zeros((len(ticks), 6))
        twists[:, :3] = (positions[1:] - positions[:-1]) / self.dt
        rotvec = pin.log3(seg.end.rotation @ lift_off.rotation.T)
        twists[:, 3:] = np.outer(m[1:] - m[:-1], rotvec) / self.dt  # one axis: exact log3
        return SwingTable(int(ticks[0]), positions[:-1], rotations[:-1], twists)


def swing_path(
    start: pin.SE3, end: pin.SE3, taus: FloatArray, duration: float, height: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Positions (n, 3) and rotations (n, 3, 3) of a swing foot at each tau [s] into its
    swing (module docstring), and the minimum-jerk progress m (n,) along the geodesic."""
    s = np.clip(np.asarray(taus, dtype=float) / duration, 0.0, 1.0)
    h = np.clip((s - VERTICAL_SHARE) / (1.0 - 2.0 * VERTICAL_SHARE), 0.0, 1.0)
    m = h**3 * (10 - 15 * h + 6 * h * h)  # minimum jerk between the vertical parts
    positions = start.translation + np.outer(m, end.translation - start.translation)
    positions[:, 2] += height * 16 * s**2 * (1 - s) ** 2
    rotvec = pin.log3(end.rotation @ start.rotation.T)
    return positions, rotations_along(rotvec, m) @ start.rotation, m


def rotations_along(rotvec: FloatArray, m: FloatArray) -> FloatArray:
    """exp3(m rotvec) for each m (n, 3, 3), by Rodrigues' formula."""
    theta = float(np.linalg.norm(rotvec))
    n = len(m)
    out = np.tile(np.eye(3), (n, 1, 1))
    if theta == 0.0:
        return out
    k = pin.skew(rotvec / theta)
    angles = m * theta
    return np.asarray(
        out + np.sin(angles)[:, None, None] * k + (1 - np.cos(angles))[:, None, None] * (k @ k)
    )

"""A `walk` phase as references over time: footsteps, ZMP, CoM (Eq. 26) and swing feet.

Swing foot: x, y by a minimum-jerk profile from lift-off to the planned footprint, z by
step_height * 64 s^3 (1 - s)^3 over the landing height's minimum-jerk change: apex at
mid-swing, zero velocity and acceleration at lift-off and touch-down, never below either
footprint. Orientation: minimum-jerk along the geodesic. Hands keep their joints; the body
orientation is held.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from wbqp.planning.footsteps import Segment, plan_steps
from wbqp.planning.lipm import LipmPlan, min_jerk_poly, plan_com
from wbqp.robot import Robot
from wbqp.taskfile import WalkConfig
from wbqp.types import FloatArray, FootName, LimbName


def sole_centre(robot: Robot, foot: FootName, placement: pin.SE3) -> FloatArray:
    sole = robot.soles[foot]
    local = np.array([0.5 * (sole.x[0] + sole.x[1]), 0.5 * (sole.y[0] + sole.y[1]), sole.z])
    return np.asarray(placement.act(local))


@dataclass
class WalkStep:
    """What the walk asks for at one instant (the Scenario adds the held poses)."""

    support: tuple[FootName, ...]
    base_limb: FootName
    com: FloatArray
    com_velocity: FloatArray
    com_acceleration: FloatArray
    zmp: FloatArray
    swing: FootName | None
    swing_placement: pin.SE3 | None
    swing_twist: FloatArray | None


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
        self._grid: tuple[float, FloatArray, FloatArray, FloatArray] | None = None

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
        """The CoM and ZMP references of every tick of period dt [s], once: `at` then reads
        them for times on that grid instead of evaluating the plan (about 100 us a tick)."""
        ticks = int(np.ceil(self.duration / dt)) + 2
        self._grid = (dt, *self.lipm.tabulate(np.arange(ticks) * dt))
        starts = np.array([seg.t0 for seg in self.segments])
        self._segments = np.clip(
            np.searchsorted(starts, np.arange(ticks) * dt, side="right") - 1, 0, len(starts) - 1
        )

    def segment_index(self, t: float) -> int:
        """The index of the segment running at t [s] (the last one after the end)."""
        return segment_at(self.segments, t)

    def at(self, t: float, dt: float, lift_off: dict[LimbName, pin.SE3]) -> WalkStep:
        """References at t [s] from the walk's start, with velocities as secants over the next
        dt [s]; `lift_off` holds where each foot was last held, the start of its swing."""
        k = round(t / dt)
        grid = self._grid
        if grid is not None and grid[0] == dt and abs(k * dt - t) < 1e-12 and k + 1 < len(grid[1]):
            c, a, p = grid[1][k], grid[2][k], grid[3][k]
            v = (grid[1][k + 1] - c) / dt
            seg: Segment = self.segments[int(self._segments[k])]
        else:
            lipm = self.lipm
            c, _, a = lipm.com_at(t)
            v = (lipm.com_at(t + dt)[0] - c) / dt
            p = lipm.zmp_at(t)
            seg = self.segments[segment_at(self.segments, t)]
        swing_placement, swing_twist = None, None
        if seg.swing is not None and seg.end is not None:
            start, tau = lift_off[seg.swing], t - seg.t0
            swing_placement = swing_pose(start, seg.end, tau, seg.duration, self.config.step_height)
            ahead = swing_pose(start, seg.end, tau + dt, seg.duration, self.config.step_height)
            swing_twist = np.concatenate(
                [
                    (ahead.translation - swing_placement.translation) / dt,
                    pin.log3(ahead.rotation @ swing_placement.rotation.T) / dt,
                ]
            )
        return WalkStep(
            seg.support,
            seg.stance,
            c,
            v,
            a,
            p,
            seg.swing,
            swing_placement,
            swing_twist,
        )


def segment_at(segments: list[Segment], t: float) -> int:
    """Index of the segment running at t [s] (the last one after the end)."""
    starts = np.array([seg.t0 for seg in segments])
    return min(max(int(np.searchsorted(starts, t, side="right")) - 1, 0), len(segments) - 1)


def swing_pose(start: pin.SE3, end: pin.SE3, tau: float, duration: float, height: float) -> pin.SE3:
    """Placement of a swing foot at tau [s] into its swing (module docstring)."""
    s = min(max(tau / duration, 0.0), 1.0)
    m = s**3 * (10 - 15 * s + 6 * s * s)
    position = start.translation + m * (end.translation - start.translation)
    position[2] += height * 64 * s**3 * (1 - s) ** 3
    rotation = pin.exp3(m * pin.log3(end.rotation @ start.rotation.T)) @ start.rotation
    return pin.SE3(rotation, position)

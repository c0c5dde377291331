"""Footsteps and the walk's timeline.

Footprints advance along the initial heading by equal steps d = distance / M, with
M = ceil(|distance| / step_length): the step length is the distance between consecutive
footprints. The foot that is not the base limb swings first; the last step brings the
trailing foot alongside, so the feet end side by side at `distance`. For distance 0.6 m and
step length 0.15 m: footprints at 0.15, 0.30, 0.45, 0.60, 0.60 (five steps).

Timeline: an initial double support (single + double support time) that moves the ZMP onto
the first stance foot, then single support (swing) and double support alternately, and a
final double support of twice (single + double): the ZMP moves back between the feet over
its first half and stays there over the second, while the CoM settles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from wbqp.taskfile import WalkConfig
from wbqp.types import FootName


def other(foot: FootName) -> FootName:
    return "right_foot" if foot == "left_foot" else "left_foot"


def step_count(config: WalkConfig) -> int:
    """Number of steps (swings): M + 1, or 0 for a walk shorter than a nanometre's share of
    a step (M = 0: nothing to walk)."""
    M = math.ceil(abs(config.distance) / config.step_length - 1e-9)
    return M + 1 if M > 0 else 0


def walk_duration(config: WalkConfig) -> float:
    """[s] of the whole walk phase, known from the config alone."""
    ss, ds = config.single_support_time, config.double_support_time
    n = step_count(config)
    if n == 0:
        return ss + ds
    return (ss + ds) + n * ss + (n - 1) * ds + 2 * (ss + ds)


@dataclass(frozen=True)
class Segment:
    """One piece of the timeline: double support, or a swing of `swing` from `start` to `end`."""

    t0: float  # [s] from the walk's start
    duration: float  # [s]
    support: tuple[FootName, ...]
    stance: FootName  # the base limb: the stance foot, or the one the weight moves onto
    swing: FootName | None = None
    start: pin.SE3 | None = None  # the swing foot's footprint before
    end: pin.SE3 | None = None  # and after


def plan_steps(
    config: WalkConfig, feet: dict[FootName, pin.SE3], first_stance: FootName
) -> tuple[list[Segment], dict[FootName, pin.SE3]]:
    """The timeline and the final footprint of each foot, from the feet at the walk's start."""
    ss, ds = config.single_support_time, config.double_support_time
    both: tuple[FootName, ...] = ("left_foot", "right_foot")
    n = step_count(config)
    heading = feet[first_stance].rotation[:, 0].copy()
    heading[2] = 0.0
    heading /= np.linalg.norm(heading)
    prints = {foot: pin.SE3(feet[foot]) for foot in both}
    origin = {foot: feet[foot].translation.copy() for foot in both}
    segments = [Segment(0.0, ss + ds, both, first_stance)]
    t = ss + ds
    if n == 0:
        return segments, prints
    d = config.distance / (n - 1)
    stance = first_stance
    for k in range(1, n + 1):
        swing = other(stance)
        advance = min(k, n - 1) * d
        target = pin.SE3(prints[swing].rotation, origin[swing] + advance * heading)
        segments.append(Segment(t, ss, (stance,), stance, swing, prints[swing], target))
        prints[swing] = target
        t += ss
        last = k == n
        duration = 2 * (ss + ds) if last else ds
        segments.append(Segment(t, duration, both, stance if last else swing))
        t += duration
        stance = swing
    return segments, prints

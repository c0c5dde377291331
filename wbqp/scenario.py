"""References over time from a task file's phases (the semantics of docs/task-files.md).

Motion phases: every motion follows a minimum-jerk (quintic) profile from its value at the
phase start to its target at the phase end, then holds. Values "at the phase start" are
those of the robot as it is when the phase begins. Walk phases: wbqp.planning.walk.

Feedforward velocities are secants over the coming tick, (x_ref(t + dt) - x_ref(t)) / dt: in
open loop the robot then reaches the next reference instead of lagging it by
x_ref'' dt^2 / 2 each tick (0.4 mm of steady tracking error on a swing foot otherwise).

A support foot is held where it was when its support began (its actual placement, so a
foot that lands a little off its footprint is not dragged). The CoM reference c_d feeds the
posture controller; the ZMP reference is p_d = c_d - c_d'' / w_n^2 (Eq. 26), with
w_n = sqrt(g / c_d,z) in motion phases, planned in walks.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cache

import numpy as np
import pinocchio as pin
from numba import njit
from numba.experimental import structref

from wbqp.kernels.record import Record
from wbqp.kinematics import Kinematics
from wbqp.planning.dynamics_filter import com_offset
from wbqp.planning.footsteps import walk_duration
from wbqp.planning.walk import SwingTable, WalkPlan
from wbqp.robot import Robot
from wbqp.roles import N_SLOTS, default_priorities, role_codes
from wbqp.taskfile import MotionPhase, TaskFile, WalkPhase
from wbqp.types import FEET, HANDS, LIMBS, FloatArray, IntArray, LimbName

GRAVITY = 9.81  # [m/s^2]


def min_jerk(t: float, duration: float, dt: float) -> tuple[float, float, float]:
    """The quintic s = 10 x^3 - 15 x^4 + 6 x^5, x = t / duration clipped to [0, 1]: s at t,
    its secant rate (s(t + dt) - s(t)) / dt [1/s] and s'' at t [1/s^2]."""

    def s_at(t: float) -> float:
        x = min(max(t / duration, 0.0), 1.0)
        return x**3 * (10.0 - 15.0 * x + 6.0 * x * x)

    x = min(max(t / duration, 0.0), 1.0)
    s = s_at(t)
    return s, (s_at(t + dt) - s) / dt, 60.0 * x * (1.0 - x) * (1.0 - 2.0 * x) / duration**2


@dataclass
class PoseReference:
    placement: pin.SE3
    twist: FloatArray  # [v; w] world frame [m/s, rad/s]


PACKED = {  # References' per-tick arrays as wbqp.tick.compiled_tick reads them
    "indices": ((2,), np.int64),  # base_index, foot_index
    "roles": ((4,), np.int64),  # role_codes
    "priorities": (
        (N_SLOTS,),
        np.int64,
    ),  # each task slot's priority (wbqp.solvers.hierarchy.qp_stack)
    "ref_pos": ((4, 3), np.float64),
    "ref_rot": ((4, 3, 3), np.float64),
    "ref_twist": ((4, 6), np.float64),
    "gains": ((4,), np.float64),
    "body_rotation": ((3, 3), np.float64),
    "body_angular_velocity": ((3,), np.float64),
    "body_gain": ((1,), np.float64),
    "com": ((3,), np.float64),
    "com_velocity": ((3,), np.float64),
    "zmp": ((2,), np.float64),
}


@structref.register
class PackedReferencesType(Record):
    pass


class PackedReferences(structref.StructRefProxy):
    """The PACKED arrays in buffers that stay the same objects from tick to tick (one
    argument of the compiled tick instead of thirteen, and warm in the caches)."""


structref.define_proxy(PackedReferences, PackedReferencesType, list(PACKED))  # type: ignore[no-untyped-call]


class Packer:
    """A `PackedReferences` whose buffers stay the same objects, refilled each tick."""

    def __init__(self) -> None:
        self._buffers: dict[str, np.ndarray] = {
            name: np.zeros(shape, dtype) for name, (shape, dtype) in PACKED.items()
        }
        self.packed = PackedReferences(*self._buffers.values())  # type: ignore[no-untyped-call]

    def pack(self, refs: References) -> None:
        """Copy the tick's arrays into the buffers and make them refs' own: refs.packed is
        then the record, and what `MotionPlan.advance` or `WalkPhasePlan.advance` writes in
        refs' arrays is written in it."""
        buffers = self._buffers
        buffers["indices"][:] = refs.base_index, refs.foot_index
        buffers["body_gain"][0] = refs.body_gain
        buffers["roles"][:] = role_codes(refs.roles)
        for name in PACKED:
            if name not in ("indices", "body_gain", "roles"):
                buffers[name][:] = getattr(refs, name)
                setattr(refs, name, buffers[name])
        refs.packed = self.packed


_IDENTITIES = np.tile(np.eye(3), (4, 1, 1))


@cache
def _default_priorities(roles: tuple[str, ...]) -> IntArray:
    """The paper's priorities for these roles (read only: shared between ticks)."""
    priorities = default_priorities(role_codes(roles))
    priorities.setflags(write=False)
    return priorities


@dataclass
class References:
    """What the task file asks for at one tick."""

    phase: int
    support: tuple[LimbName, ...]
    base_limb: LimbName
    com: FloatArray  # c_d [m]
    com_velocity: FloatArray  # c_d' [m/s]
    com_acceleration: FloatArray  # c_d'' [m/s^2]
    zmp: FloatArray  # p_d (2,) [m], Eq. (26)
    body_rotation: FloatArray  # R_d (3, 3)
    body_angular_velocity: FloatArray  # w_d [rad/s]
    poses: dict[LimbName, PoseReference]  # support feet, targets and held feet
    targeted: tuple[LimbName, ...]  # limbs with a target (or a swing) now
    still: tuple[LimbName, ...]  # hands with no target: joints held
    com_goal: FloatArray = field(default_factory=lambda: np.zeros(3))  # c_d at the phase end
    target_ends: dict[LimbName, pin.SE3] = field(default_factory=dict)  # where the phase puts them
    # the same per limb in LIMBS order, for the compiled kernels (filled by Scenario.at)
    roles: tuple[str, ...] = ()  # ROLES
    base_index: int = 0  # LIMBS index of the base limb
    foot_index: int = -1  # of the other support foot, -1 if none
    gains: FloatArray = field(default_factory=lambda: np.zeros(4))  # feedback gain [1/s], 0: none
    body_gain: float = 0.0  # [1/s]
    ref_pos: FloatArray = field(default_factory=lambda: np.zeros((4, 3)))
    ref_rot: FloatArray = field(default_factory=lambda: _IDENTITIES.copy())
    ref_twist: FloatArray = field(default_factory=lambda: np.zeros((4, 6)))
    priorities: IntArray = field(default_factory=lambda: np.zeros(N_SLOTS, dtype=np.int64))
    packed: PackedReferences | None = None  # the same, as the compiled tick reads them

    def fill_arrays(self, task_gain: float, dt: float) -> None:
        roles = []
        for i, limb in enumerate(LIMBS):
            pose = self.poses.get(limb)
            if pose is None:
                roles.append("still")
                continue
            self.ref_pos[i] = pose.placement.translation
            self.ref_rot[i] = pose.placement.rotation
            self.ref_twist[i] = pose.twist
            if limb == self.base_limb:
                roles.append("base")
                continue
            contact = limb in self.support
            roles.append("contact" if contact else "target" if limb in self.targeted else "hold")
            self.gains[i] = 1.0 / dt if contact else task_gain
        self.roles = tuple(roles)
        self.priorities = _default_priorities(self.roles)
        self.body_gain = task_gain
        self.base_index = LIMBS.index(self.base_limb)
        others = [LIMBS.index(f) for f in self.support if f != self.base_limb]
        self.foot_index = others[0] if others else -1


@njit(cache=True)
def move_linear(
    s: float,
    ds: float,
    dds: float,
    com0: np.ndarray,
    goal: np.ndarray,
    com: np.ndarray,
    com_v: np.ndarray,
    com_a: np.ndarray,
    zmp: np.ndarray,
    index: np.ndarray,
    begins: np.ndarray,
    offsets: np.ndarray,
    ref_pos: np.ndarray,
    ref_twist: np.ndarray,
) -> None:
    """A motion phase's linear references at the profile's s, s', s'' (the same arithmetic
    as `MotionPlan.at`): c_d, c_d', c_d'', p_d (Eq. 26), and each target's position and
    linear rate, in place."""
    for i in range(3):
        delta = goal[i] - com0[i]
        com[i] = com0[i] + s * delta
        com_v[i] = ds * delta
        com_a[i] = dds * delta
    for i in range(2):
        zmp[i] = com[i] - com_a[i] * com[2] / GRAVITY
    for t in range(len(index)):
        for k in range(3):
            ref_pos[index[t], k] = begins[t, k] + s * offsets[t, k]
            ref_twist[index[t], k] = ds * offsets[t, k]


def phase_duration(phase: MotionPhase | WalkPhase) -> float:
    return phase.duration if isinstance(phase, MotionPhase) else walk_duration(phase.walk)


class MotionPlan:
    """A motion phase, from the robot as it is at the phase start."""

    def __init__(
        self,
        phase: MotionPhase,
        kin: Kinematics,
        dt: float,
        ticks: int,
        departure: FloatArray | None = None,
        last: bool = False,
    ) -> None:
        """`departure`: the ZMP's departure from the LIPM at the phase's `ticks` ticks of
        period dt [s] and the one after, measured on an earlier run at the height `c_z` (the
        CoM's at the phase start), for the dynamics filter: c_d, c_d' and c_d'' are corrected
        by its `com_offset` (rows past those are dropped, missing rows are zero; free at the
        end where the phase is the task's `last`); p_d is unchanged."""
        self.phase = phase
        self.limbs = {name: pin.SE3(kin.placement(name)) for name in kin.limbs}
        self.com = kin.c.copy()
        self.c_z = float(self.com[2])  # [m] the LIPM height of the dynamics filter
        self.offset: tuple[FloatArray, FloatArray, FloatArray] | None = None
        if departure is not None:
            delta = np.zeros((ticks + 1, 2))
            rows = min(len(delta), len(departure))
            delta[:rows] = departure[:rows]
            self.offset = com_offset(delta, dt, self.c_z, free_end=last)
        self.com_goal = self.com.copy()
        if phase.com is not None:
            if phase.com.offset is not None:
                self.com_goal += np.asarray(phase.com.offset)
            else:
                assert phase.com.over is not None
                self.com_goal[:2] = self.limbs[phase.com.over].translation[:2]
        self.body = kin.R_o.copy()
        self.body_rotvec = np.asarray(
            phase.body.rotation if phase.body else (0.0, 0.0, 0.0), dtype=float
        )
        self.ends: dict[LimbName, pin.SE3] = {}
        # per target: begin, offset, rotation vector (None: none); what `at` does not redo
        self.targets: list[tuple[LimbName, int, pin.SE3, FloatArray, FloatArray | None]] = []
        for target in phase.targets:
            begin = self.limbs[target.limb]
            offset = np.asarray(target.offset, dtype=float)
            rotvec = np.asarray(target.rotation or (0.0, 0.0, 0.0), dtype=float)
            self.ends[target.limb] = pin.SE3(
                pin.exp3(rotvec) @ begin.rotation, begin.translation + offset
            )
            moving = rotvec if rotvec.any() else None
            self.targets.append((target.limb, LIMBS.index(target.limb), begin, offset, moving))
        self.targeted = tuple(t.limb for t in phase.targets)
        self.still = tuple(h for h in HANDS if h not in self.targeted)
        self.free_feet: dict[LimbName, PoseReference] = {  # free feet hold their world pose
            foot: PoseReference(self.limbs[foot], np.zeros(6))
            for foot in FEET
            if foot not in self.targeted
        }
        self.support = phase.support_feet()
        self._index = np.array([i for _, i, _, _, _ in self.targets], dtype=np.int64)
        self._begins = np.array([b.translation for _, _, b, _, _ in self.targets]).reshape(-1, 3)
        self._offsets = np.array([o for _, _, _, o, _ in self.targets]).reshape(-1, 3)
        self._turning = bool(self.body_rotvec.any())

    def advance(self, refs: References, k: int, duration: float, dt: float) -> None:
        """`refs` (this phase's, from `at`) moved on to the phase's tick k: what changes
        within a phase (the CoM, the body, the targets), the same values `at` gives, in
        place."""
        t = k * dt
        s, ds, dds = min_jerk(t, duration, dt)
        move_linear(
            s, ds, dds, self.com, self.com_goal, refs.com, refs.com_velocity,
            refs.com_acceleration, refs.zmp, self._index, self._begins, self._offsets,
            refs.ref_pos, refs.ref_twist,
        )  # fmt: skip
        self._correct(k, refs.com, refs.com_velocity, refs.com_acceleration)
        if self._turning:
            refs.body_rotation[:] = pin.exp3(s * self.body_rotvec) @ self.body
            refs.body_angular_velocity[:] = ds * self.body_rotvec
        for limb, i, begin, _, rotvec in self.targets:
            pose = refs.poses[limb]  # this phase's own objects, updated in place
            if rotvec is not None:
                refs.ref_rot[i] = pin.exp3(s * rotvec) @ begin.rotation
                refs.ref_twist[i, 3:] = ds * rotvec
                pose.placement.rotation = refs.ref_rot[i]
            pose.placement.translation = refs.ref_pos[i]
            pose.twist[:] = refs.ref_twist[i]

    def _correct(self, k: int, com: FloatArray, com_v: FloatArray, com_a: FloatArray) -> None:
        """The dynamics filter's correction at the phase's tick k, in place (p_d, computed
        before it, stays)."""
        if self.offset is not None:
            row = min(k, len(self.offset[0]) - 1)
            dc, rate, acceleration = self.offset
            com[:2] += dc[row]
            com_v[:2] += rate[row]
            com_a[:2] += acceleration[row]

    def at(self, index: int, k: int, duration: float, dt: float, base_limb: LimbName) -> References:
        """The references at the phase's tick k."""
        t = k * dt
        s, ds, dds = min_jerk(t, duration, dt)
        delta = self.com_goal - self.com
        com, com_v, com_a = self.com + s * delta, ds * delta, dds * delta
        poses: dict[LimbName, PoseReference] = {}
        for limb, _, begin, offset, rotvec in self.targets:
            if rotvec is None:  # exp3(0) R = R exactly
                placement = pin.SE3(begin.rotation, begin.translation + s * offset)
                twist = np.concatenate([ds * offset, np.zeros(3)])
            else:
                placement = pin.SE3(
                    pin.exp3(s * rotvec) @ begin.rotation, begin.translation + s * offset
                )
                twist = np.concatenate([ds * offset, ds * rotvec])
            poses[limb] = PoseReference(placement, twist)
        poses.update(self.free_feet)
        supports = self.support
        turning = self.body_rotvec.any()
        zmp = com[:2] - com_a[:2] * com[2] / GRAVITY
        self._correct(k, com, com_v, com_a)
        return References(
            phase=index,
            support=supports,
            base_limb=base_limb if len(supports) == 2 else supports[0],
            com=com,
            com_velocity=com_v,
            com_acceleration=com_a,
            zmp=zmp,
            body_rotation=(
                pin.exp3(s * self.body_rotvec) @ self.body if turning else self.body.copy()
            ),
            body_angular_velocity=ds * self.body_rotvec,
            poses=poses,
            targeted=self.targeted,
            still=self.still,
            com_goal=self.com_goal,
            target_ends=self.ends,
        )


class WalkPhasePlan:
    """A walk phase: the plan is made from the robot as it is at the walk's start."""

    def __init__(
        self,
        phase: WalkPhase,
        robot: Robot,
        kin: Kinematics,
        base_limb: LimbName,
        dt: float,
        departure: FloatArray | None = None,
    ) -> None:
        """`departure`: the ZMP's departure from the LIPM at the walk's ticks, measured on
        an earlier run, for the dynamics filter (`WalkPlan.correct`)."""
        feet = {foot: pin.SE3(kin.placement(foot)) for foot in FEET}
        self.plan = WalkPlan(phase.walk, robot, feet, kin.c.copy(), base_limb)  # type: ignore[arg-type]
        self.plan.tabulate(dt)
        if departure is not None:
            self.plan.correct(departure)
        self.body = kin.R_o.copy()
        self.com_goal, _, _ = self.plan.lipm.com_at(self.plan.duration)
        self._swing: SwingTable | None = None  # the swing foot of the segment `at` began
        self._swing_index = -1

    def advance(self, refs: References, k: int) -> None:
        """`refs` (from `at`, in the same segment) moved on to the walk's tick k in place: the
        CoM, the ZMP and the swing foot; supports and roles do not change within a segment."""
        plan = self.plan
        refs.com[:] = plan.com[k]
        refs.com_velocity[:] = plan.com_velocity[k]
        refs.com_acceleration[:] = plan.com_acceleration[k]
        refs.zmp[:] = plan.zmp[k]
        swing = self._swing
        if swing is not None:
            i, row, pose = self._swing_index, k - swing.first, refs.poses[LIMBS[self._swing_index]]
            refs.ref_pos[i] = swing.positions[row]
            refs.ref_rot[i] = swing.rotations[row]
            refs.ref_twist[i] = swing.twists[row]
            pose.placement.translation = refs.ref_pos[i]  # this segment's own object
            pose.placement.rotation = refs.ref_rot[i]
            pose.twist[:] = refs.ref_twist[i]

    def at(self, index: int, k: int, held: dict[LimbName, pin.SE3]) -> References:
        """The references at the walk's tick k, which starts a segment; `held` holds where
        each foot was last held, the start of its swing."""
        plan = self.plan
        seg = plan.segments[int(plan.segment_of[k])]
        poses: dict[LimbName, PoseReference] = {}
        targeted: tuple[LimbName, ...] = ()
        self._swing = None
        if seg.swing is not None:
            self._swing = swing = plan.swing_table(int(plan.segment_of[k]), held[seg.swing])
            self._swing_index = LIMBS.index(seg.swing)
            row = k - swing.first
            placement = pin.SE3(swing.rotations[row], swing.positions[row])
            poses[seg.swing] = PoseReference(placement, swing.twists[row].copy())
            targeted = (seg.swing,)
        return References(
            phase=index,
            support=seg.support,
            base_limb=seg.stance,
            com=plan.com[k].copy(),
            com_velocity=plan.com_velocity[k].copy(),
            com_acceleration=plan.com_acceleration[k].copy(),
            zmp=plan.zmp[k].copy(),
            body_rotation=self.body,
            body_angular_velocity=np.zeros(3),
            poses=poses,
            targeted=targeted,
            still=HANDS,
            com_goal=self.com_goal,
            target_ends={foot: placement for foot, placement in self.plan.final.items()},
        )


class Scenario:
    """Phase timing on the tick grid, and `References` at each tick."""

    def __init__(
        self, task: TaskFile, robot: Robot, departures: Mapping[int, FloatArray] | None = None
    ) -> None:
        """`departures`: per phase index, the ZMP's departure from the LIPM at its ticks
        (wbqp.zmp.ZmpMeter.departure of an earlier run at the phase's `heights`), for the
        dynamics filter."""
        self.task = task
        self.departures = dict(departures or {})
        self.robot = robot
        self.dt = task.dt
        self.phases: list[MotionPhase | WalkPhase] = list(task.phases)
        self.phase_ticks = [max(1, round(phase_duration(p) / self.dt)) for p in self.phases]
        self.phase_starts = np.concatenate([[0], np.cumsum(self.phase_ticks)]).astype(int)
        self.n_ticks = int(self.phase_starts[-1])
        self._plan: MotionPlan | WalkPhasePlan | None = None
        self._plan_index = -1
        self._span = (0, 0)  # the ticks [begin, end) of phase _plan_index
        self.held: dict[LimbName, pin.SE3] = {}  # support feet: where their support began
        self.last_held: dict[LimbName, pin.SE3] = {}  # each foot's last support placement
        self.walks: list[WalkPlan] = []
        self.heights: dict[int, float] = {}  # [m] per phase planned: its LIPM height c_z
        self.packer = Packer()
        self._refs: References | None = None  # a phase's (a walk segment's), moved on in place
        self._segment = -1  # the walk segment of _refs

    def phase_at(self, tick: int) -> int:
        """Index of the phase running at `tick` (the last phase holds at the final tick)."""
        begin, end = self._span
        if begin <= tick < end:
            return self._plan_index
        index = int(np.searchsorted(self.phase_starts, tick, side="right")) - 1
        return min(index, len(self.phases) - 1)

    def at(self, tick: int, kin: Kinematics) -> References:
        index = self.phase_at(tick)
        phase = self.phases[index]
        if index != self._plan_index:
            if isinstance(phase, MotionPhase):
                self._plan = MotionPlan(
                    phase,
                    kin,
                    self.dt,
                    self.phase_ticks[index],
                    self.departures.get(index),
                    last=index == len(self.phases) - 1,
                )
                self.heights[index] = self._plan.c_z
            else:
                self._plan = WalkPhasePlan(
                    phase,
                    self.robot,
                    kin,
                    self.task.base_limb,
                    self.dt,
                    self.departures.get(index),
                )
                self.walks.append(self._plan.plan)
                self.heights[index] = self._plan.plan.lipm.c_z
            self._plan_index = index
            self._span = int(self.phase_starts[index]), int(self.phase_starts[index + 1])
        plan = self._plan
        if isinstance(plan, MotionPlan):
            k = tick - self._span[0]
            duration = self.phase_ticks[index] * self.dt
            if self._refs is not None and self._refs.phase == index:
                plan.advance(self._refs, k, duration, self.dt)
                return self._refs
            refs = plan.at(index, k, duration, self.dt, self.task.base_limb)
        else:
            assert plan is not None
            k = tick - self._span[0]
            segment = int(plan.plan.segment_of[k])
            if self._refs is not None and self._refs.phase == index and segment == self._segment:
                plan.advance(self._refs, k)
                return self._refs
            self._segment = segment
            refs = plan.at(index, k, self.last_held)
        self._hold_supports(refs, kin)
        refs.fill_arrays(self.task.controller.task_gain, self.dt)
        self.packer.pack(refs)
        self._refs = refs
        return refs

    def _hold_supports(self, refs: References, kin: Kinematics) -> None:
        """Support feet are held where their support began; a lifted foot is let go."""
        for foot in FEET:
            if foot in refs.support:
                if foot not in self.held:
                    self.held[foot] = pin.SE3(kin.placement(foot))
                self.last_held[foot] = self.held[foot]
                refs.poses[foot] = PoseReference(self.held[foot], np.zeros(6))
            else:
                self.held.pop(foot, None)

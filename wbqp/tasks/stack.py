"""A stack of task objects as the references of each tick: the programmatic twin of a task
file's Scenario, read by the same compiled tick (wbqp.tick) through `References`."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from wbqp.errors import ArgumentError
from wbqp.kinematics import Kinematics
from wbqp.roles import ABSENT, N_SLOTS, SLOT_BODY, SLOT_COM, SLOT_STILL
from wbqp.scenario import GRAVITY, Packer, PoseReference, References
from wbqp.tasks.balance import BodyOrientationTask, ComTask
from wbqp.tasks.limb import ContactTask, FrameTask, JointHoldTask
from wbqp.tasks.posture import PostureTask
from wbqp.tasks.task import Task
from wbqp.types import LIMBS, LimbName

LimbTask = ContactTask | FrameTask | JointHoldTask


class TaskStack:
    """Tasks checked once: every limb has exactly one limb task (a contact, a frame task or
    its joints held), one or two feet are contacts, at most one CoM, body and posture task.
    `at(k, kin)` gives tick k's References from the tasks' current targets."""

    def __init__(self, tasks: Sequence[Task | PostureTask], dt: float) -> None:
        self.dt = dt
        limbs: dict[LimbName, LimbTask] = {}
        self.com: ComTask | None = None
        self.body: BodyOrientationTask | None = None
        self.posture: PostureTask | None = None
        for i, task in enumerate(tasks):
            if isinstance(task, ContactTask | FrameTask | JointHoldTask):
                if task.limb in limbs:
                    raise ArgumentError(
                        f"tasks[{i}]", f"a second task on {task.limb}", "one task per limb"
                    )
                limbs[task.limb] = task
            elif isinstance(task, ComTask | BodyOrientationTask | PostureTask):
                slot = {ComTask: "com", BodyOrientationTask: "body", PostureTask: "posture"}[
                    type(task)
                ]
                if getattr(self, slot) is not None:
                    raise ArgumentError(f"tasks[{i}]", f"a second {task.kind} task", "at most one")
                setattr(self, slot, task)
            else:
                raise ArgumentError(f"tasks[{i}]", repr(task)[:60], "a wbqp task object")
        missing = [limb for limb in LIMBS if limb not in limbs]
        if missing:
            raise ArgumentError(
                "tasks",
                f"no task on {', '.join(missing)}",
                "a task on every limb (JointHoldTask keeps one still)",
            )
        self.limbs = [limbs[limb] for limb in LIMBS]
        contacts = [t for t in self.limbs if isinstance(t, ContactTask)]
        if not contacts:
            raise ArgumentError("tasks", "no ContactTask", "one or two support feet")
        bases = [t for t in contacts if t.base] or contacts[:1]
        if len(bases) > 1:
            raise ArgumentError("tasks", "two ContactTasks with base=True", "one base limb")
        self.base: LimbName = bases[0].limb
        self.support = tuple(t.limb for t in contacts)
        self.packer = Packer()
        self.reset()

    def reset(self) -> None:
        """Forget the placements taken at first use (contacts, frames, CoM, body)."""
        self._held: dict[LimbName, pin.SE3] = {}
        self._com = None if self.com is None else self.com.com
        self._body: np.ndarray | None = None

    def at(self, k: int, kin: Kinematics) -> References:
        """The references of tick k at the kinematics `kin`."""
        poses: dict[LimbName, PoseReference] = {}
        for task in self.limbs:
            if isinstance(task, JointHoldTask):
                continue
            if task.limb not in self._held:
                self._held[task.limb] = pin.SE3(kin.placement(task.limb))
            held = self._held[task.limb]
            if isinstance(task, ContactTask):
                placement = task.placement if task.placement is not None else held
                poses[task.limb] = PoseReference(placement, np.zeros(6))
            else:
                position = held.translation if task.position is None else task.position
                rotation = held.rotation if task.rotation is None else task.rotation
                poses[task.limb] = PoseReference(pin.SE3(rotation, position), task.twist)
        com_task = self.com
        if com_task is not None and com_task.com is not None:
            com, com_v, com_a = com_task.com, com_task.velocity, com_task.acceleration
        else:
            if self._com is None:
                self._com = kin.c.copy()
            com, com_v, com_a = self._com, np.zeros(3), np.zeros(3)
        body = self.body
        if self._body is None:
            self._body = kin.R_o.copy()
        rotation = self._body if body is None or body.rotation is None else body.rotation
        refs = References(
            phase=0,
            support=self.support,
            base_limb=self.base,
            com=com,
            com_velocity=com_v,
            com_acceleration=com_a,
            zmp=com[:2] - com_a[:2] * com[2] / GRAVITY,
            body_rotation=rotation,
            body_angular_velocity=np.zeros(3) if body is None else body.angular_velocity,
            poses=poses,
            targeted=tuple(t.limb for t in self.limbs if isinstance(t, FrameTask)),
            still=tuple(t.limb for t in self.limbs if isinstance(t, JointHoldTask)),
            com_goal=com,
        )
        refs.fill_arrays(0.0, self.dt)
        refs.body_gain = 0.0 if body is None else body.gain
        priorities = np.full(N_SLOTS, ABSENT, dtype=np.int64)
        for i, task in enumerate(self.limbs):
            if isinstance(task, FrameTask):
                refs.gains[i] = task.gain
            if isinstance(task, JointHoldTask):
                priorities[SLOT_STILL + i] = task.priority
            elif task.limb != self.base:
                priorities[i] = task.priority
        if com_task is not None:
            priorities[SLOT_COM] = com_task.priority
        if body is not None:
            priorities[SLOT_BODY] = body.priority
        refs.priorities = priorities
        self.packer.pack(refs)
        return refs

"""The task-file schema (the contract in docs/task-files.md) and its checks against the robot.

`load_task(path)` returns a validated `TaskFile` and the `Robot` it names, or raises
`TaskFileError` with one line naming the file, the field path, what was found and what was
expected. Shape and types are checked by pydantic; names and reach against the URDF.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import pinocchio as pin
from pydantic import Discriminator, Field, Strict, Tag, model_validator

from wbqp.errors import RobotConfigError, TaskFileError
from wbqp.robot import (
    FEET,
    FootName,
    LimbName,
    Robot,
    available_robots,
    config_path,
    load_robot,
    robots_dir,
)
from wbqp.schema import StrictModel, read_yaml, validate

Num = Annotated[float, Strict()]
PositiveNum = Annotated[float, Strict(), Field(gt=0)]
NonNegativeNum = Annotated[float, Strict(), Field(ge=0)]
Vec3 = Annotated[list[Num], Field(min_length=3, max_length=3)]  # [x, y, z]
Flag = Annotated[bool, Strict()]
Support = Literal["double", "left", "right"]


class ControllerConfig(StrictModel):
    """Posture controller, Eq. (30): u = c_d' - kp e_p + kc e_c."""

    kp: NonNegativeNum = 1.0  # ZMP gain k_p [1/s]
    kc: PositiveNum = 6.0  # CoM gain k_c [1/s]
    task_gain: PositiveNum = 20.0  # addition: feedback on limb and body pose errors [1/s]


class LimitsConfig(StrictModel):
    position: Flag = True
    velocity: Flag = True


class QpConfig(StrictModel):
    """Addition: the QP resolution (docs/qp.md)."""

    backend: Annotated[str, Strict()] = "proxsuite"  # proxsuite | a qpsolvers solver name
    posture_gain: NonNegativeNum = 1.0  # pull towards the nominal posture, lowest level [1/s]
    unconstrained_first: Flag = True  # exact shortcut when no limit would be crossed
    warm_start: Flag = False  # proxsuite: start from the previous tick's result


class DisturbanceConfig(StrictModel):
    amplitude: NonNegativeNum = 0.0  # bound on |eps| [m/s]
    rate: NonNegativeNum = 0.0  # bound on |d eps/dt| [m/s^2]
    seed: Annotated[int, Strict()] = 0
    stop_at: PositiveNum | None = None  # addition: eps = 0 from this time on [s]


class ComMotion(StrictModel):
    offset: Vec3 | None = None  # [m] world frame, from the CoM at phase start
    over: FootName | None = None  # CoM x, y over that foot frame's origin

    @model_validator(mode="after")
    def _one(self) -> ComMotion:
        if (self.offset is None) == (self.over is None):
            raise ValueError("exactly one of `offset` or `over`")
        return self


class BodyMotion(StrictModel):
    rotation: Vec3 = Field(
        default_factory=lambda: [0.0, 0.0, 0.0]
    )  # rotation vector [rad], world frame, from phase start


class Target(StrictModel):
    limb: LimbName
    offset: Vec3 = Field(
        default_factory=lambda: [0.0, 0.0, 0.0]
    )  # [m] world, from the limb frame at phase start
    rotation: Vec3 | None = None  # rotation vector [rad], world frame; None: hold orientation


class MotionPhase(StrictModel):
    duration: PositiveNum  # [s]
    support: Support = "double"
    com: ComMotion | None = None
    body: BodyMotion | None = None
    targets: list[Target] = Field(default_factory=list)

    def support_feet(self) -> tuple[FootName, ...]:
        return {"double": FEET, "left": ("left_foot",), "right": ("right_foot",)}[self.support]


class WalkConfig(StrictModel):
    distance: Num  # [m] forward along the initial heading
    step_length: PositiveNum  # [m] longest step
    step_height: NonNegativeNum = 0.04  # [m] swing foot apex
    single_support_time: PositiveNum = 0.7  # [s]
    double_support_time: PositiveNum = 0.1  # [s]


class WalkPhase(StrictModel):
    walk: WalkConfig


def _phase_kind(data: Any) -> str:
    return "walk" if isinstance(data, dict) and "walk" in data else "motion"


Phase = Annotated[
    Annotated[MotionPhase, Tag("motion")] | Annotated[WalkPhase, Tag("walk")],
    Discriminator(_phase_kind),
]
PHASE_TAGS = frozenset({"motion", "walk"})
REACH_SLACK_M = 0.15


class TaskFile(StrictModel):
    name: str | None = None
    robot: Annotated[str, Strict()]
    dt: PositiveNum  # control period [s]
    lock_joints: list[Annotated[str, Strict()]] = Field(default_factory=list)
    base_limb: FootName = "left_foot"
    controller: ControllerConfig = ControllerConfig()
    limits: LimitsConfig = LimitsConfig()
    disturbance: DisturbanceConfig = DisturbanceConfig()
    qp: QpConfig = QpConfig()
    phases: list[Phase] = Field(min_length=1)

    @property
    def duration(self) -> float:
        """Total duration [s] of the motion phases (walk phases add their own)."""
        return sum(p.duration for p in self.phases if isinstance(p, MotionPhase))


def load_task(path: str | Path) -> tuple[TaskFile, Robot]:
    """Read, validate and check a task file against its robot; see the module docstring."""
    path = Path(path)
    task = validate(TaskFile, read_yaml(path, TaskFileError), path, TaskFileError, PHASE_TAGS)
    if not config_path(task.robot).is_file():
        raise TaskFileError(
            path,
            "robot",
            repr(task.robot),
            f"a robot config in {robots_dir()} ({', '.join(available_robots())})",
        )
    try:
        robot = load_robot(task.robot)
    except RobotConfigError as exc:
        raise TaskFileError(
            path, "robot", repr(task.robot), f"a valid robot config ({exc})"
        ) from None
    check_against_robot(task, robot, path)
    if task.lock_joints:
        robot = load_robot(task.robot, tuple(task.lock_joints))
    return task, robot


def check_against_robot(task: TaskFile, robot: Robot, path: Path) -> None:
    """Names, support/target conflicts and reach, which need the robot's URDF."""
    full = robot.full_model
    from wbqp.solvers.backends import available_backends

    if task.qp.backend not in available_backends():
        raise TaskFileError(
            path, "qp.backend", repr(task.qp.backend), f"one of {', '.join(available_backends())}"
        )
    joints = [full.names[j] for j in range(2, full.njoints)]
    for i, name in enumerate(task.lock_joints):
        if name not in joints:
            raise TaskFileError(
                path,
                f"lock_joints[{i}]",
                repr(name),
                f"a joint of {robot.urdf_path.name} (e.g. {', '.join(joints[:4])})",
            )
    locked = set(robot.locked_joints) | set(task.lock_joints)
    for p, phase in enumerate(task.phases):
        if not isinstance(phase, MotionPhase):
            continue
        seen: set[str] = set()
        for t, target in enumerate(phase.targets):
            where = f"phases[{p}].targets[{t}].limb"
            if target.limb in phase.support_feet():
                raise TaskFileError(
                    path,
                    where,
                    repr(target.limb),
                    f"a limb that is not a support foot in this phase (support: {phase.support})",
                )
            if target.limb in seen:
                raise TaskFileError(
                    path,
                    where,
                    f"{target.limb!r} a second time",
                    "each limb at most once per phase",
                )
            seen.add(target.limb)
            if all(j in locked for j in robot.limbs[target.limb].joint_names):
                raise TaskFileError(
                    path, where, repr(target.limb), "a limb with at least one unlocked joint"
                )
    _check_reach(task, robot, path)


def _check_reach(task: TaskFile, robot: Robot, path: Path) -> None:
    """Reject targets farther from the limb's first joint than the chain can stretch.

    Limb frames are followed through the phases as the task file places them, and the body
    is assumed to travel with the CoM offsets; REACH_SLACK_M covers the body motion this
    ignores (`over`, rotations). A coarse bound, meant to catch a target no posture reaches.
    """
    model, data = robot.model, robot.model.createData()
    pin.framesForwardKinematics(model, data, robot.q_nominal)
    ends = {name: data.oMf[limb.frame_id].translation.copy() for name, limb in robot.limbs.items()}
    roots = {
        name: data.oMi[model.getJointId(limb.joint_names[0])].translation.copy()
        for name, limb in robot.limbs.items()
    }
    body_shift = np.zeros(3)
    for p, phase in enumerate(task.phases):
        if not isinstance(phase, MotionPhase):
            continue
        if phase.com is not None and phase.com.offset is not None:
            body_shift += np.asarray(phase.com.offset)
        for t, target in enumerate(phase.targets):
            ends[target.limb] = ends[target.limb] + np.asarray(target.offset)
            limb = robot.limbs[target.limb]
            distance = float(np.linalg.norm(ends[target.limb] - roots[target.limb] - body_shift))
            if distance > limb.reach_m + REACH_SLACK_M:
                raise TaskFileError(
                    path,
                    f"phases[{p}].targets[{t}].offset",
                    f"{list(target.offset)}, {distance:.2f} m from {limb.joint_names[0]}",
                    f"a target within the {target.limb}'s reach of {limb.reach_m:.2f} m",
                )

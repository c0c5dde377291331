"""The task-file schema (the contract in docs/task-files.md) and its checks against the robot.

`load_task(path)` returns a validated `TaskFile` and the `Robot` it names, or raises
`TaskFileError` with one line naming the file, the field path, what was found and what was
expected. Shape and types are checked by pydantic; names and reach against the URDF.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import pinocchio as pin
from pydantic import Discriminator, Field, Strict, Tag, model_validator

from wbqp.control.stability import discrete_instability, omega_n
from wbqp.errors import RobotConfigError, TaskFileError, field_error
from wbqp.robot import Robot, load_robot
from wbqp.robot_config import available_robots, config_path, robots_dir
from wbqp.schema import StrictModel, read_yaml, validate
from wbqp.types import FEET, FootName, LimbName


def within(lo: float, hi: float, lo_open: bool = False) -> Any:
    """A finite number in [lo, hi] ((lo, hi] if lo_open): NaN and inf refused."""
    if lo_open:
        return Field(allow_inf_nan=False, gt=lo, le=hi)
    return Field(allow_inf_nan=False, ge=lo, le=hi)


# Every number of a task file is finite and bounded (docs/task-files.md, "Limits").
Real = Annotated[float, Strict()]  # a YAML number (ints accepted), not a string
Length = Annotated[Real, within(-10.0, 10.0)]  # [m]
Angle = Annotated[Real, within(-2 * math.pi, 2 * math.pi)]  # [rad]
Gain = Annotated[Real, within(0.0, 1000.0)]  # [1/s]
PositiveGain = Annotated[Real, within(0.0, 1000.0, lo_open=True)]  # [1/s]
Duration = Annotated[Real, within(0.0, 3600.0, lo_open=True)]  # [s]
Vec3 = Annotated[list[Length], Field(min_length=3, max_length=3)]  # [x, y, z] [m]
RotationVector = Annotated[list[Angle], Field(min_length=3, max_length=3)]  # [rad]
Flag = Annotated[bool, Strict()]
Support = Literal["double", "left", "right"]
MAX_TICKS = 200_000  # per run: 1000 s at 200 Hz, and about 250 MB of recording for Talos
MAX_STEPS = 1000  # per walk phase


class ControllerConfig(StrictModel):
    """Posture controller, Eq. (30): u = c_d' - kp e_p + kc e_c."""

    kp: Gain = 1.0  # ZMP gain k_p [1/s]
    kc: PositiveGain = 6.0  # CoM gain k_c [1/s]
    task_gain: PositiveGain = 20.0  # addition: feedback on limb and body pose errors [1/s]
    # addition: with a measured ZMP, the time constant of the lean that cancels a steady
    # external force (wbqp.controller; 0: none) [s]
    lean_time: Annotated[Real, within(0.0, 3600.0)] = 0.0
    # addition: with measured foot forces, the foot force difference control's gain (the
    # support foot that is not the base limb moves down at this rate per newton it carries
    # less than p_d asks for; wbqp.controller; 0: none) [m/(s N)]
    force_gain: Annotated[Real, within(0.0, 0.01)] = 3e-5
    # addition: kinematic passes of the dynamics filter, which corrects the walks' CoM
    # references for the multibody ZMP's departure from the LIPM
    # (wbqp.planning.dynamics_filter; 0: none)
    dynamics_filter: Annotated[int, Strict(), Field(ge=0, le=5)] = 0


class LimitsConfig(StrictModel):
    position: Flag = True
    velocity: Flag = True
    # addition: |q'_k - q'_{k-1}| <= acceleration dt on every joint (wbqp.limits; 0: none)
    acceleration: Annotated[Real, within(0.0, 1e6)] = 0.0  # [rad/s^2]
    # addition: |q'_k - 2 q'_{k-1} + q'_{k-2}| <= jerk dt^2 on every joint (0: none)
    jerk: Annotated[Real, within(0.0, 1e8)] = 0.0  # [rad/s^3]
    # addition: the deceleration a joint brakes at before a stop (wbqp.limits; 0: none)
    braking: Annotated[Real, within(0.0, 1e6)] = 20.0  # [rad/s^2]


class QpConfig(StrictModel):
    """Addition: the QP resolution (docs/qp.md)."""

    # active-set (wbqp's exact solver) | the cascade on daqp, proxsuite or another solver
    backend: Annotated[str, Strict()] = "active-set"
    posture_gain: Gain = 1.0  # pull towards the nominal posture, lowest level [1/s]
    unconstrained_first: Flag = True  # exact shortcut when no limit would be crossed
    warm_start: Flag = False  # proxsuite: start from the previous tick's result


class DisturbanceConfig(StrictModel):
    amplitude: Annotated[Real, within(0.0, 10.0)] = 0.0  # bound on |eps| [m/s]
    rate: Annotated[Real, within(0.0, 1000.0)] = 0.0  # bound on |d eps/dt| [m/s^2]
    seed: Annotated[int, Strict(), Field(ge=0, lt=2**63)] = 0
    # addition: eps = 0 from this time on [s]
    stop_at: Annotated[Real, within(0.0, 1e6, lo_open=True)] | None = None


class ComMotion(StrictModel):
    offset: Vec3 | None = None  # [m] world frame, from the CoM at phase start
    over: FootName | None = None  # CoM x, y over that foot frame's origin

    @model_validator(mode="after")
    def _one(self) -> ComMotion:
        if (self.offset is None) == (self.over is None):
            raise ValueError("exactly one of `offset` or `over`")
        return self


class BodyMotion(StrictModel):
    rotation: RotationVector = Field(
        default_factory=lambda: [0.0, 0.0, 0.0]
    )  # rotation vector [rad], world frame, from phase start


class Target(StrictModel):
    limb: LimbName
    offset: Vec3 = Field(
        default_factory=lambda: [0.0, 0.0, 0.0]
    )  # [m] world, from the limb frame at phase start
    rotation: RotationVector | None = None  # [rad] world frame; None: hold orientation


class MotionPhase(StrictModel):
    duration: Duration  # [s]
    support: Support = "double"
    com: ComMotion | None = None
    body: BodyMotion | None = None
    targets: list[Target] = Field(default_factory=list)

    def support_feet(self) -> tuple[FootName, ...]:
        return {"double": FEET, "left": ("left_foot",), "right": ("right_foot",)}[self.support]


class WalkConfig(StrictModel):
    distance: Annotated[Real, within(-100.0, 100.0)]  # [m] along the initial heading
    step_length: Annotated[Real, within(0.01, 2.0)]  # [m] longest step
    step_height: Annotated[Real, within(0.0, 0.5)] = 0.04  # [m] swing foot apex
    single_support_time: Annotated[Real, within(0.0, 60.0, lo_open=True)] = 0.7  # [s]
    double_support_time: Annotated[Real, within(0.0, 60.0, lo_open=True)] = 0.1  # [s]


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
    dt: Annotated[Real, within(0.0, 0.1, lo_open=True)]  # control period [s]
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

    @model_validator(mode="after")
    def _budget(self) -> TaskFile:
        """dt resolves every phase and walk segment; ticks and footsteps stay in budget."""
        from wbqp.planning.footsteps import step_count, walk_duration

        ticks = 0
        for p, phase in enumerate(self.phases):
            if isinstance(phase, MotionPhase):
                times = {f"phases[{p}].duration": phase.duration}
                duration = phase.duration
            else:
                w, where = phase.walk, f"phases[{p}].walk"
                steps = step_count(w)
                if steps > MAX_STEPS:
                    raise field_error(where, f"{steps} steps", f"at most {MAX_STEPS} per walk")
                times = {
                    f"{where}.single_support_time": w.single_support_time,
                    f"{where}.double_support_time": w.double_support_time,
                }
                duration = walk_duration(w)
            for where, value in times.items():
                if value < 2 * self.dt:
                    raise field_error(
                        where, f"{value} s", f"at least two ticks of dt = {self.dt} s"
                    )
            ticks += max(1, round(duration / self.dt))
        if ticks > MAX_TICKS:
            found = f"{ticks} ticks of dt = {self.dt} s"
            raise field_error("phases", found, f"at most {MAX_TICKS} ticks in a run")
        return self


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
        try:
            robot = load_robot(task.robot, tuple(task.lock_joints))
        except RobotConfigError as exc:
            raise TaskFileError(
                path,
                "lock_joints",
                f"{task.lock_joints}, with which the robot cannot stand ({exc.found})",
                "joints whose locking leaves both feet able to lie flat",
            ) from None
    check_gains(task, robot, path)
    return task, robot


def check_gains(task: TaskFile, robot: Robot, path: Path) -> None:
    """Gains that make the sampled loops diverge at the task's dt are bad input: the posture
    law (wbqp.control.stability, 4.) at the nominal CoM height, and the first-order feedback
    e_{k+1} = (1 - g dt) e_k of the task and posture gains, stable for g dt < 2."""
    c = task.controller
    why = discrete_instability(c.kp, c.kc, omega_n(robot.nominal_com[2]), task.dt)
    if why is not None:
        raise TaskFileError(
            path,
            "controller",
            f"gains unstable at dt = {task.dt} s: {why}",
            "gains inside the sampled stability region (`wbqp gains --dt`)",
        )
    for where, gain in (
        ("controller.task_gain", c.task_gain),
        ("qp.posture_gain", task.qp.posture_gain),
    ):
        if gain * task.dt >= 2.0:
            raise TaskFileError(
                path, where, f"{gain} (gain x dt = {gain * task.dt:.3g})", "gain x dt below 2"
            )


def check_against_robot(task: TaskFile, robot: Robot, path: Path) -> None:
    """Names, support/target conflicts and reach, which need the robot's URDF."""
    full = robot.full_model
    from wbqp.solvers.backends import qp_backends

    if task.qp.backend not in qp_backends():
        raise TaskFileError(
            path, "qp.backend", repr(task.qp.backend), f"one of {', '.join(qp_backends())}"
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

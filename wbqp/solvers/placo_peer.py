"""placo's KinematicsSolver on the same tick `Command`, for `wbqp compare` and `wbqp bench`.

placo solves for a step dq with each task A dq = b holding the whole error to its target, so
each desired twist x' of the Command becomes a target one tick ahead, x (+) x' dt. placo has
two priorities: support feet are `hard` (equalities), everything else is `soft` with weights
that stand in for wbqp's strict levels: CoM and body orientation 1e3, held limbs 1e2,
targets 1, posture 1e-6 (its task asks for the whole posture error each tick, so it
 must only regularise). Joint limits and velocity limits are placo's own (`enable_*`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from wbqp.command import Command
from wbqp.kinematics import Kinematics
from wbqp.robot import Robot
from wbqp.robot_config import models_share
from wbqp.solvers import Solution
from wbqp.taskfile import TaskFile
from wbqp.types import HANDS, LIMBS, LimbName

WEIGHTS = {"balance": 1e3, "held": 1e2, "target": 1.0, "posture": 1e-6}


def _ahead(placement: pin.SE3, twist: np.ndarray, dt: float) -> np.ndarray:
    """The 4x4 world pose reached from `placement` moving at world twist [v; w] for dt."""
    T = np.eye(4)
    T[:3, :3] = pin.exp3(twist[3:] * dt) @ placement.rotation
    T[:3, 3] = placement.translation + twist[:3] * dt
    return T


@dataclass
class PlacoStack:
    """placo's solver on the robot with wbqp's stack as its tasks, at the nominal pose: a
    frame task per limb (configured each tick), the CoM and the body orientation soft at
    WEIGHTS["balance"], the posture at WEIGHTS["posture"]; the task file's joint and
    velocity limits, its dt, the robot's locked joints masked."""

    wrapper: Any  # placo.RobotWrapper
    solver: Any  # placo.KinematicsSolver
    frames: dict[LimbName, Any]  # limb -> placo.FrameTask
    com: Any  # placo.CoMTask
    body: Any  # placo.OrientationTask
    posture: Any  # placo.JointsTask


def placo_stack(robot: Robot, task: TaskFile) -> PlacoStack:
    """The `PlacoStack` of `robot` for `task` (for `PlacoSolver` and `wbqp.bench`)."""
    import placo  # heavy: only when asked for

    os.environ.setdefault("ROS_PACKAGE_PATH", str(models_share()))  # placo loads meshes
    wrapper = placo.RobotWrapper(str(robot.urdf_path), placo.Flags.ignore_collisions)
    solver = placo.KinematicsSolver(wrapper)
    solver.enable_joint_limits(task.limits.position)
    solver.enable_velocity_limits(task.limits.velocity)
    solver.dt = task.dt
    for joint in robot.locked_joints:
        solver.mask_dof(joint)
    wrapper.state.q = robot.to_full(robot.q_nominal)
    wrapper.update_kinematics()
    frames = {limb: solver.add_frame_task(robot.limbs[limb].end_frame, np.eye(4)) for limb in LIMBS}
    com = solver.add_com_task(np.zeros(3))
    com.configure("com", "soft", WEIGHTS["balance"])
    body = solver.add_orientation_task(robot.config.body_frame, np.eye(3))
    body.configure("body", "soft", WEIGHTS["balance"])
    body.R_world_frame = pin.XYZQUATToSE3(robot.q_nominal[:7]).rotation
    posture = solver.add_joints_task()
    posture.configure("posture", "soft", WEIGHTS["posture"])
    joints = [robot.model.names[j] for j in range(2, robot.model.njoints)]
    posture.set_joints(dict(zip(joints, robot.q_nominal[7:], strict=True)))
    return PlacoStack(wrapper, solver, frames, com, body, posture)


class PlacoSolver:
    name = "placo"

    def __init__(self, robot: Robot, task: TaskFile) -> None:
        self.robot = robot
        stack = placo_stack(robot, task)
        self.wrapper, self.solver, self.frames = stack.wrapper, stack.solver, stack.frames
        self.com, self.body, self.posture = stack.com, stack.body, stack.posture
        self.still = {hand: self.solver.add_joints_task() for hand in HANDS}
        self._v_idx = robot.velocity_index_in_full()

    def solve(self, kin: Kinematics, cmd: Command, dt: float) -> Solution:
        robot = self.robot
        self.wrapper.state.q = robot.to_full(kin.q)
        self.wrapper.update_kinematics()
        for limb, task in self.frames.items():
            placement = kin.placement(limb)
            if limb == cmd.base_limb or limb in cmd.contacts:
                twist = cmd.embedded.get(limb, np.zeros(6))
                task.configure(limb, "hard", 1.0)
            elif limb in cmd.embedded:
                twist = cmd.embedded[limb]
                role = "held" if cmd.role(limb) == "hold" else "target"
                task.configure(limb, "soft", WEIGHTS[role])
            else:
                twist = np.zeros(6)
                task.configure(limb, "soft", 0.0)
            task.T_world_frame = _ahead(placement, twist, dt)
        for hand, joints_task in self.still.items():
            if hand in cmd.still:
                chain = robot.limbs[hand]
                joints_task.set_joints(
                    dict(zip(chain.joint_names, kin.q[chain.idx_q], strict=True))
                )
                joints_task.configure(f"still {hand}", "soft", WEIGHTS["held"])
            else:
                joints_task.configure(f"still {hand}", "soft", 0.0)
        self.com.target_world = kin.c + cmd.com_velocity * dt
        self.body.R_world_frame = pin.exp3(cmd.body_angular_velocity * dt) @ kin.R_o
        try:
            dq = self.solver.solve(False)
        except RuntimeError as exc:  # placo raises QPError when its QP fails
            return Solution(np.zeros(kin.model.nv), ok=False, message=str(exc))
        return Solution(np.asarray(dq)[self._v_idx] / dt)

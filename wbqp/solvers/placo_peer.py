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

import numpy as np
import pinocchio as pin

from wbqp.command import Command
from wbqp.kinematics import Kinematics
from wbqp.robot import Robot
from wbqp.robot_config import models_share
from wbqp.solvers import Solution
from wbqp.taskfile import TaskFile
from wbqp.types import HANDS, LIMBS

WEIGHTS = {"balance": 1e3, "held": 1e2, "target": 1.0, "posture": 1e-6}


def _ahead(placement: pin.SE3, twist: np.ndarray, dt: float) -> np.ndarray:
    """The 4x4 world pose reached from `placement` moving at world twist [v; w] for dt."""
    T = np.eye(4)
    T[:3, :3] = pin.exp3(twist[3:] * dt) @ placement.rotation
    T[:3, 3] = placement.translation + twist[:3] * dt
    return T


class PlacoSolver:
    name = "placo"

    def __init__(self, robot: Robot, task: TaskFile) -> None:
        import placo  # heavy: only when asked for

        os.environ.setdefault("ROS_PACKAGE_PATH", str(models_share()))  # placo loads meshes
        self.robot = robot
        self.wrapper = placo.RobotWrapper(str(robot.urdf_path), placo.Flags.ignore_collisions)
        self.solver = placo.KinematicsSolver(self.wrapper)
        solver = self.solver
        solver.enable_joint_limits(task.limits.position)
        solver.enable_velocity_limits(task.limits.velocity)
        solver.dt = task.dt
        for joint in robot.locked_joints:
            solver.mask_dof(joint)
        self.frames = {
            limb: solver.add_frame_task(robot.limbs[limb].end_frame, np.eye(4)) for limb in LIMBS
        }
        self.com = solver.add_com_task(np.zeros(3))
        self.com.configure("com", "soft", WEIGHTS["balance"])
        self.body = solver.add_orientation_task(robot.config.body_frame, np.eye(3))
        self.body.configure("body", "soft", WEIGHTS["balance"])
        self.still = {hand: solver.add_joints_task() for hand in HANDS}
        self.posture = solver.add_joints_task()
        self.posture.configure("posture", "soft", WEIGHTS["posture"])
        joints = [robot.model.names[j] for j in range(2, robot.model.njoints)]
        self.posture.set_joints(dict(zip(joints, robot.q_nominal[7:], strict=True)))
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

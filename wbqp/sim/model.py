"""The MuJoCo model of a robot, built at run time from the robot's URDF (nothing downloaded).

- The URDF is read by `mujoco.MjSpec` with `package://` resolved to example-robot-data's
  share folder and static bodies kept apart (`fusestatic="false"`), so masses, inertias and
  the CoM equal pinocchio's (tests/test_sim.py); visuals are dropped.
- A free joint on the root body, a floor plane z = 0, and a box under each foot: the robot
  config's sole rectangle, its bottom face on the sole plane. The soles are the only
  geometry that bears on the floor; the URDF's other collision geometry only touches the
  floor (never itself), to tell a fall. The feet's own URDF geometry is dropped.
- Servos: a position servo per joint, torque clamped to the URDF effort e:
  tau = clip(k_p (q_des - q) + k_d (q_des' - q'), -e, e), with k_p = e / 0.005 rad capped at
  (0.5 / h)^2 M_ii for the step h (M_ii the joint's diagonal inertia at the nominal posture)
  and k_d = max(2 sqrt(k_p M_ii), 0.02 k_p). As a MuJoCo actuator: gain k_p on
  ctrl = q_des + (k_d / k_p) q_des', bias -k_p q - k_d q' (`ctrl_of`).
- Contacts: elliptic cones, friction 1, solref (0.005, 1); integrator implicitfast.

Conventions: pinocchio's full model (`Robot.full_model`) orders joints and writes the base
quaternion (x, y, z, w); MuJoCo (w, x, y, z). `qpos_of` and `q_of` map them, joints by name.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import mujoco
import numpy as np

from wbqp.errors import RobotConfigError
from wbqp.robot import Robot
from wbqp.robot_config import models_share
from wbqp.types import FEET, FloatArray, FootName, IntArray

SERVO_STOP_RAD = 0.005  # the servo error at which the torque reaches the effort limit
FRICTION = 1.0
CONTACT_SOLREF = (0.005, 1.0)  # time constant [s], damping ratio
SOLE_HALF_THICKNESS_M = 0.005
# collision classes: soles bear on the floor; other geometry only touches it (falls)
SOLE_CLASS, BODY_CLASS = 2, 4


@dataclass(frozen=True)
class Servos:
    """Per actuator (MuJoCo's order): its joint's index in pinocchio's full model q and v,
    the gains and the effort limit."""

    q_index: IntArray  # (nu,) into the full q
    v_index: IntArray  # (nu,) into the full v
    kp: FloatArray  # [Nm/rad]
    kd: FloatArray  # [Nm s/rad]
    effort: FloatArray  # [Nm]


class PhysicsModel:
    """A robot in MuJoCo (module docstring), with the maps to pinocchio's full model."""

    def __init__(self, robot: Robot, timestep: float) -> None:
        self.robot, self.timestep = robot, timestep
        spec = self._spec()
        plain = spec.compile()
        self.servos = self._add_servos(spec, plain)
        self.model: mujoco.MjModel = spec.compile()
        m = self.model
        self.root_body = 1
        self.floor_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        self.sole_geoms = {
            foot: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{foot}_sole") for foot in FEET
        }

    def qpos_of(self, q_full: FloatArray) -> FloatArray:
        """MuJoCo's qpos of pinocchio's full-model configuration."""
        qpos = np.zeros(self._nq)
        qpos[:3] = q_full[:3]
        qpos[3], qpos[4:7] = q_full[6], q_full[3:6]
        qpos[self._qpos_adr] = q_full[self._q_joints]
        return qpos

    def q_of(self, qpos: FloatArray) -> FloatArray:
        """Pinocchio's full-model configuration of MuJoCo's qpos (unit base quaternion)."""
        q = np.zeros(self.robot.full_model.nq)
        q[:3] = qpos[:3]
        quaternion = np.array([qpos[4], qpos[5], qpos[6], qpos[3]])
        q[3:7] = quaternion / np.linalg.norm(quaternion)
        q[self._q_joints] = qpos[self._qpos_adr]
        return q

    def ctrl_of(self, q_des: FloatArray, v_des: FloatArray) -> FloatArray:
        """The actuators' ctrl for joint targets q_des (full q) and rates v_des (full v)."""
        s = self.servos
        return np.asarray(q_des[s.q_index] + (s.kd / s.kp) * v_des[s.v_index])

    # ---------------------------------------------------------------- construction
    def _spec(self) -> mujoco.MjSpec:
        robot = self.robot
        urdf = robot.urdf_path.read_text().replace("package://", f"{models_share()}/")
        compiler = '<mujoco><compiler discardvisual="true" fusestatic="false"/></mujoco>'
        urdf = re.sub(r"(<robot\b[^>]*>)", lambda m: m.group(1) + compiler, urdf, count=1)
        spec = mujoco.MjSpec.from_string(urdf)
        spec.option.timestep = self.timestep
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        spec.worldbody.first_body().add_freejoint()
        for geom in spec.geoms:
            geom.contype, geom.conaffinity = BODY_CLASS, 0
        for foot in FEET:
            self._add_sole(spec, foot)
        spec.worldbody.add_geom(
            name="floor",
            type=mujoco.mjtGeom.mjGEOM_PLANE,
            size=[0.0, 0.0, 1.0],
            contype=0,
            conaffinity=SOLE_CLASS | BODY_CLASS,
            friction=[FRICTION, 0.005, 0.0001],
            solref=list(CONTACT_SOLREF),
        )
        return spec

    def _add_sole(self, spec: mujoco.MjSpec, foot: FootName) -> None:
        """The sole box on the foot's end frame; the foot's own geometry dropped."""
        robot = self.robot
        frame = robot.limbs[foot].end_frame
        body = spec.body(frame)
        if body is None:
            raise RobotConfigError(
                robot.file, f"limbs.{foot}.end_frame", repr(frame), "a link of the URDF (a body)"
            )
        part = body
        while True:  # the end frame's body and its fixed parents up to the last joint's
            for geom in part.geoms:
                geom.contype = geom.conaffinity = 0
            if part.joints:
                break
            part = part.parent
        sole, hz = robot.soles[foot], SOLE_HALF_THICKNESS_M
        body.add_geom(
            name=f"{foot}_sole",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.5 * (sole.x[1] - sole.x[0]), 0.5 * (sole.y[1] - sole.y[0]), hz],
            pos=[0.5 * (sole.x[0] + sole.x[1]), 0.5 * (sole.y[0] + sole.y[1]), sole.z + hz],
            contype=SOLE_CLASS,
            conaffinity=0,
            friction=[FRICTION, 0.005, 0.0001],
            solref=list(CONTACT_SOLREF),
            mass=0.0,
        )

    def _add_servos(self, spec: mujoco.MjSpec, plain: mujoco.MjModel) -> Servos:
        """A servo per joint (module docstring), gains from the diagonal inertia at the
        nominal posture."""
        robot, full, h = self.robot, self.robot.full_model, self.timestep
        data = mujoco.MjData(plain)
        self._maps_for(plain)
        data.qpos[:] = self.qpos_of(robot.to_full(robot.q_nominal))
        mujoco.mj_forward(plain, data)
        M = np.zeros((plain.nv, plain.nv))
        mujoco.mj_fullM(plain, data, M)
        q_index, v_index, kps, kds, efforts = [], [], [], [], []
        for j in range(2, full.njoints):
            name = full.names[j]
            joint = mujoco.mj_name2id(plain, mujoco.mjtObj.mjOBJ_JOINT, name)
            inertia = M[plain.jnt_dofadr[joint], plain.jnt_dofadr[joint]]
            effort = float(full.effortLimit[full.idx_vs[j]])
            if not effort > 0.0:
                raise RobotConfigError(
                    robot.file, "urdf", f"joint {name!r} with effort limit {effort}", "> 0 Nm"
                )
            kp = min(effort / SERVO_STOP_RAD, (0.5 / h) ** 2 * inertia)
            kd = max(2.0 * np.sqrt(kp * inertia), 0.02 * kp)
            spec.add_actuator(
                name=name,
                target=name,
                trntype=mujoco.mjtTrn.mjTRN_JOINT,
                gaintype=mujoco.mjtGain.mjGAIN_FIXED,
                gainprm=[kp] + [0.0] * 9,
                biastype=mujoco.mjtBias.mjBIAS_AFFINE,
                biasprm=[0.0, -kp, -kd] + [0.0] * 7,
                forcelimited=True,
                forcerange=[-effort, effort],
            )
            q_index.append(full.idx_qs[j])
            v_index.append(full.idx_vs[j])
            kps.append(kp)
            kds.append(kd)
            efforts.append(effort)
        return Servos(
            np.array(q_index), np.array(v_index), np.array(kps), np.array(kds), np.array(efforts)
        )

    def _maps_for(self, m: mujoco.MjModel) -> None:
        """The joints' qpos addresses in m (actuators added later do not move them)."""
        full = self.robot.full_model
        self._nq = m.nq
        self._qpos_adr = np.array(
            [
                m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, full.names[j])]
                for j in range(2, full.njoints)
            ]
        )
        self._q_joints = np.array([full.idx_qs[j] for j in range(2, full.njoints)])

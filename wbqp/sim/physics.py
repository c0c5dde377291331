"""Stepping the MuJoCo model through one controller tick, and what the robot's sensors see.

`Simulation.advance` runs the physics steps of one tick with the servo targets moving
linearly from the last tick's to this one's (every step), an optional
force on the root body (a push), and measures, averaged over the tick's sensor samples
(every SENSOR_PERIOD_S, as a 1 kHz force sensor would):
- the ground reaction from the contact forces (MuJoCo's constraint forces, in each
  contact's frame): total force F and moment M about the world origin, hence the centre
  of pressure on the floor z = 0,  p_x = -M_y / F_z,  p_y = M_x / F_z  (NaN when F_z = 0);
- each sole's vertical force;
- whether anything but the soles touches the floor (a fall), and how many servo-samples
  sat at their effort limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from wbqp.sim.model import BODY_CLASS, PhysicsModel
from wbqp.types import FEET, FloatArray

_NORMAL_TANGENTS = np.arange(3)  # a contact's rows in efc_force (elliptic cone, condim 3)
SENSOR_PERIOD_S = 0.001  # the contact forces and servo torques are sampled at 1 kHz


@dataclass
class Measurement:
    """One tick of physics, averaged over its steps (the state at its end)."""

    qpos: FloatArray  # MuJoCo's qpos at the end of the tick
    cop: FloatArray  # (2,) centre of pressure [m], NaN where nothing touches
    foot_force: FloatArray  # (2,) vertical force on the left and right sole [N]
    com: FloatArray  # (3,) CoM at the end [m]
    body_contact: bool  # something other than the soles touched the floor
    saturated: int  # servo-samples at the effort limit
    samples: int  # sensor samples in the tick (every SENSOR_PERIOD_S)
    steps: int  # physics steps in the tick


class Simulation:
    """The MuJoCo state of a `PhysicsModel`, advanced a controller tick at a time."""

    def __init__(self, physics: PhysicsModel) -> None:
        self.physics = physics
        self.model = physics.model
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._sole_of_geom = np.full(m.ngeom, -1, dtype=np.int64)
        for i, foot in enumerate(FEET):
            self._sole_of_geom[physics.sole_geoms[foot]] = i
        self._body_geom = m.geom_contype == BODY_CLASS

    def reset(self, q_full: FloatArray) -> None:
        """At rest at pinocchio's full configuration q_full, servos holding it."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = self.physics.qpos_of(q_full)
        self.data.ctrl[:] = self.physics.ctrl_of(q_full, np.zeros(self.physics.robot.full_model.nv))
        mujoco.mj_forward(self.model, self.data)

    @property
    def time(self) -> float:
        return float(self.data.time)

    def advance(
        self,
        ctrl_from: FloatArray,
        ctrl_to: FloatArray,
        push: FloatArray,
        duration: float,
    ) -> Measurement:
        """`duration` [s] of physics, ctrl moving linearly from `ctrl_from` to `ctrl_to`
        (`PhysicsModel.ctrl_of`), the force `push` (3,) [N] on the root body's CoM."""
        m, d, physics = self.model, self.data, self.physics
        steps = max(1, round(duration / m.opt.timestep))
        n = max(1, round(duration / SENSOR_PERIOD_S))  # sensor samples in the tick
        d.xfrc_applied[physics.root_body, :3] = push
        force, moment = np.zeros(3), np.zeros(3)
        feet = np.zeros(2)
        body_contact = False
        saturated = 0
        effort = physics.servos.effort * (1 - 1e-9)
        for i in range(steps):
            d.ctrl[:] = ctrl_from + (i + 1) / steps * (ctrl_to - ctrl_from)
            mujoco.mj_step(m, d)
            if (i + 1) * n % steps < n:  # the last step of each sensor period
                f, mo, fz, touched = self._contacts()
                force += f
                moment += mo
                feet += fz
                body_contact |= touched
                saturated += int(np.count_nonzero(np.abs(d.actuator_force) >= effort))
        d.xfrc_applied[physics.root_body, :3] = 0.0
        force, moment, feet = force / n, moment / n, feet / n
        cop = (
            np.array([-moment[1] / force[2], moment[0] / force[2]])
            if force[2] > 0.0
            else np.full(2, np.nan)
        )
        return Measurement(
            qpos=d.qpos.copy(),
            cop=cop,
            foot_force=feet,
            com=d.subtree_com[physics.root_body].copy(),
            body_contact=body_contact,
            saturated=saturated,
            samples=n,
            steps=steps,
        )

    def _contacts(self) -> tuple[FloatArray, FloatArray, FloatArray, bool]:
        """The floor's force (3,) and moment about the origin (3,) on the robot, each sole's
        vertical force (2,), and whether a non-sole geometry touches the floor."""
        d = self.data
        ncon = d.ncon
        if ncon == 0:
            return np.zeros(3), np.zeros(3), np.zeros(2), False
        contact = d.contact
        geoms = contact.geom[:ncon]
        frames = contact.frame[:ncon].reshape(ncon, 3, 3)  # rows: normal, tangents
        adr = contact.efc_address[:ncon]
        local = d.efc_force[adr[:, None] + _NORMAL_TANGENTS]  # (ncon, 3): contact frames
        world = np.einsum("nij,ni->nj", frames, local)  # on geom 2 from geom 1
        floor = self.physics.floor_geom
        robot_second = geoms[:, 1] != floor
        world[~robot_second] *= -1.0  # the force on the robot's geometry
        other = np.where(robot_second, geoms[:, 1], geoms[:, 0])
        force = world.sum(axis=0)
        r = contact.pos[:ncon]
        moment = np.array(
            [
                r[:, 1] @ world[:, 2] - r[:, 2] @ world[:, 1],
                r[:, 2] @ world[:, 0] - r[:, 0] @ world[:, 2],
                r[:, 0] @ world[:, 1] - r[:, 1] @ world[:, 0],
            ]
        )  # the sum of r x f
        feet = np.zeros(2)
        sole = self._sole_of_geom[other]
        for i in range(2):
            feet[i] = world[sole == i, 2].sum()
        return force, moment, feet, bool(self._body_geom[other].any())

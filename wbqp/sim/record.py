"""What a physics run records per controller tick, its summary, and its files
(docs/sim-output.md).

Row k holds the state at t = k dt: the simulated q and CoM at t, and what the sensors saw
over the tick that ends at t (the CoP, the foot forces); the command sent at tick k (q_des,
the servos' targets for t + dt) and the references of tick k; the push and the costs of
the tick that starts at t.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np
import pinocchio as pin

from wbqp.outputs import write_arrays
from wbqp.record import (
    RunRecord,
    footprint_corners,
    gravity_figures,
    gravity_loads,
    robot_arrays,
)
from wbqp.robot import Robot
from wbqp.taskfile import TaskFile
from wbqp.types import FEET, FloatArray
from wbqp.zmp import signed_margin, support_polygon

if TYPE_CHECKING:
    from wbqp.sim.loop import Push
    from wbqp.sim.model import PhysicsModel
    from wbqp.sim.physics import Measurement

LOADED_SHARE = 0.02  # a sole carrying this share of the weight is in contact (polygon, slip)


@dataclass
class SimRecord:
    """A physics run, per controller tick (module docstring); q in pinocchio's full model."""

    robot: Robot
    task: TaskFile
    solver: str
    closed_loop: bool
    pushes: tuple[Push, ...]
    physics: dict[str, Any]
    kinematic: RunRecord  # `wbqp run`'s record: the plan
    t: FloatArray  # (T,) [s]
    q: FloatArray  # (T, nq_full)
    q_des: FloatArray  # (T, nq_full) the servo targets sent at tick k, for t + dt
    cop: FloatArray  # (T, 2) [m], NaN where nothing touches
    zmp_ref: FloatArray  # (T, 2) [m]
    com: FloatArray  # (T, 3) [m]
    com_ref: FloatArray  # (T, 3) [m]
    foot_force: FloatArray  # (T, 2) [N]
    push: FloatArray  # (T, 3) [N]
    controller_s: FloatArray  # (T,) wall time of the controller's tick [s]
    physics_s: FloatArray  # (T,) wall time of the tick's physics [s]
    saturated: FloatArray  # (T,) servo-samples at the effort limit in the tick
    samples: FloatArray  # (T,) sensor samples in the tick
    fell: bool = False
    fall_time_s: float | None = None
    fall_cause: str = ""

    @classmethod
    def empty(
        cls,
        robot: Robot,
        task: TaskFile,
        solver: str,
        closed_loop: bool,
        pushes: Sequence[Push],
        physics: PhysicsModel,
        T: int,
        kinematic: RunRecord,
        settle_s: float,
    ) -> SimRecord:
        nq = robot.full_model.nq
        opt = physics.model.opt
        return cls(
            robot=robot,
            task=task,
            solver=solver,
            closed_loop=closed_loop,
            pushes=tuple(pushes),
            physics={
                "engine": "mujoco",
                "version": mujoco.__version__,
                "timestep_s": float(opt.timestep),
                "integrator": "implicitfast",
                "cone": "elliptic",
                "friction": float(physics.model.geom_friction[physics.floor_geom, 0]),
                "contact_solref": [float(x) for x in physics.model.geom_solref[physics.floor_geom]],
                "servo_kp_range": [float(physics.servos.kp.min()), float(physics.servos.kp.max())],
                "settle_s": settle_s,
            },
            kinematic=kinematic,
            t=np.arange(T, dtype=float) * task.dt,
            q=np.zeros((T, nq)),
            q_des=np.zeros((T, nq)),
            cop=np.full((T, 2), np.nan),
            zmp_ref=np.zeros((T, 2)),
            com=np.zeros((T, 3)),
            com_ref=np.zeros((T, 3)),
            foot_force=np.zeros((T, 2)),
            push=np.zeros((T, 3)),
            controller_s=np.zeros(T),
            physics_s=np.zeros(T),
            saturated=np.zeros(T),
            samples=np.zeros(T),
        )

    def record_state(self, k: int, q_full: FloatArray, meas: Measurement) -> None:
        self.q[k] = q_full
        self.cop[k] = meas.cop
        self.foot_force[k] = meas.foot_force
        self.com[k] = meas.com

    def record_command(
        self, k: int, q_des: FloatArray, com_ref: FloatArray, zmp_ref: FloatArray
    ) -> None:
        self.q_des[k] = q_des
        self.com_ref[k] = com_ref
        self.zmp_ref[k] = zmp_ref

    def record_tick(
        self, k: int, push: FloatArray, controller_s: float, physics_s: float, meas: Measurement
    ) -> None:
        self.push[k] = push
        self.controller_s[k] = controller_s
        self.physics_s[k] = physics_s
        self.saturated[k] = meas.saturated
        self.samples[k] = meas.samples

    def fall(self, k: int, cause: str) -> None:
        self.fell, self.fall_time_s, self.fall_cause = True, float(self.t[k]), cause

    def truncate(self, n: int) -> None:
        """Keep the first n rows; the last row's command is its own state (no tick ran)."""
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, np.ndarray):
                setattr(self, f.name, value[:n])
        last = n - 1
        self.q_des[last] = self.q[last]
        self.com_ref[last] = self.kinematic.com_ref[min(last, len(self.kinematic.com_ref) - 1)]
        self.zmp_ref[last] = self.kinematic.zmp_ref[min(last, len(self.kinematic.zmp_ref) - 1)]


class SimMeasures:
    """What the summary and the plots derive from the record: each sole's placement and
    load, the support polygon of the loaded soles and the CoP's margin in it, and the
    gravity loads of the servos' targets (`gravity_loads`)."""

    def __init__(self, rec: SimRecord) -> None:
        robot = rec.robot
        model, data = robot.model, robot.model.createData()
        T = len(rec.t)
        self.gravity_load = gravity_loads(robot, rec.q_des)  # (T, joints)
        weight = robot.total_mass_kg * 9.81
        self.loaded = rec.foot_force > LOADED_SHARE * weight  # (T, 2)
        self.feet = np.zeros((T, 2, 3))  # sole frames' positions [m]
        self.rotations = np.zeros((T, 2, 3, 3))
        self.margin = np.full(T, np.nan)
        for k in range(T):
            q = robot.from_full(rec.q[k])
            pin.framesForwardKinematics(model, data, q)
            placements = [pin.SE3(data.oMf[robot.limbs[foot].frame_id]) for foot in FEET]
            self.feet[k] = [p.translation for p in placements]
            self.rotations[k] = [p.rotation for p in placements]
            corners = [
                robot.soles[foot].corners(placements[i])
                for i, foot in enumerate(FEET)
                if self.loaded[k, i]
            ]
            if corners and np.all(np.isfinite(rec.cop[k])):
                self.margin[k] = signed_margin(rec.cop[k], support_polygon(np.vstack(corners)))
        self.standing = np.ones(T, dtype=bool)
        if rec.fall_time_s is not None:
            self.standing = rec.t < rec.fall_time_s

    def foot_slip(self) -> float:
        """The largest horizontal move [m] of a sole while it stays loaded."""
        worst = 0.0
        for i in range(2):
            start = None
            for k in range(len(self.loaded)):
                if self.loaded[k, i] and self.standing[k]:
                    start = self.feet[k, i, :2] if start is None else start
                    worst = max(worst, float(np.linalg.norm(self.feet[k, i, :2] - start)))
                else:
                    start = None
        return worst


def sim_summary(rec: SimRecord, m: SimMeasures) -> dict[str, Any]:
    """The JSON summary of docs/sim-output.md."""
    standing = m.standing
    error = np.linalg.norm(rec.cop - rec.zmp_ref, axis=1)[standing]
    error = error[np.isfinite(error)]
    plan = rec.robot.to_full(rec.kinematic.q[: len(rec.t)])
    base_error = np.linalg.norm(rec.q[:, :3] - plan[:, :3], axis=1)[standing]
    tracking = np.abs(rec.q_des[:-1, 7:] - rec.q[1:, 7:])[standing[1:]]
    samples = rec.samples.sum()
    nu = rec.q.shape[1] - 7
    controller_us, physics_us = rec.controller_s[:-1] * 1e6, rec.physics_s[:-1] * 1e6
    margins = m.margin[standing]
    margins = margins[np.isfinite(margins)]
    return {
        "fell": rec.fell,
        "fall_time_s": rec.fall_time_s,
        "closed_loop": rec.closed_loop,
        "solver": rec.solver,
        "cop_ref_error_rms_m": float(np.sqrt(np.mean(error**2))) if error.size else None,
        "cop_ref_error_max_m": float(error.max()) if error.size else None,
        "min_cop_margin_m": float(margins.min()) if margins.size else None,
        "foot_slip_max_m": m.foot_slip(),
        "base_error_max_m": float(base_error.max()) if base_error.size else 0.0,
        "joint_tracking_error_max_rad": float(tracking.max()) if tracking.size else 0.0,
        "torque_saturation_ratio": float(rec.saturated.sum() / (samples * nu)) if samples else 0.0,
        "pushes": [
            {"force_n": list(p.force), "at_s": p.at_s, "duration_s": p.duration_s}
            for p in rec.pushes
        ],
        "tick_us_median": float(np.median(controller_us + physics_us)) if len(rec.t) > 1 else 0.0,
        "physics": rec.physics,
        # additions (docs/physics.md)
        "robot": rec.robot.name,
        "task": rec.task.name,
        "ticks": int(len(rec.t) - 1),
        "fall_cause": rec.fall_cause,
        "controller_us_median": float(np.median(controller_us)) if len(rec.t) > 1 else 0.0,
        "physics_us_median": float(np.median(physics_us)) if len(rec.t) > 1 else 0.0,
        **gravity_figures(rec.robot, rec.t, m.gravity_load, standing),
    }


def sim_arrays(rec: SimRecord, m: SimMeasures) -> dict[str, np.ndarray]:
    """The npz arrays of docs/sim-output.md, with the additions `wbqp replay` reads."""
    return dict(
        t=rec.t,
        q=rec.q,
        q_des=rec.q_des,
        cop=rec.cop,
        zmp_ref=rec.zmp_ref,
        com=rec.com,
        com_ref=rec.com_ref,
        foot_force=rec.foot_force,
        push=rec.push,
        **robot_arrays(rec.robot),
        # additions (docs/physics.md)
        support=m.loaded,
        cop_margin=m.margin,
        footprints=footprint_corners(rec.kinematic),
        controller_s=rec.controller_s,
        physics_s=rec.physics_s,
        fell=np.array(rec.fell),
        fall_time_s=np.array(np.nan if rec.fall_time_s is None else rec.fall_time_s),
    )


def write_sim_npz(path: Path, rec: SimRecord, m: SimMeasures) -> None:
    """The run's arrays as an npz at exactly `path`, written whole or not at all."""
    write_arrays(path, sim_arrays(rec, m))

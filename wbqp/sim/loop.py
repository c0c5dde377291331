"""A task file run on MuJoCo: the controller closes its loop on the simulated robot.

Before tick 0 the robot is put at the task's q0 and left SETTLE_S on its servos (the soles
sink into the floor, the joints take their load). Then, each tick k of period dt:
- closed loop (the default): the measurement is the simulator's configuration q (base pose
  and joints), as the measured ZMP of Eq. (30) the centre of pressure of the contact
  forces averaged over the last tick, and the soles' vertical forces for the foot force
  control (wbqp.sim.physics); `Controller.step(q, zmp, foot_forces)` gives the joint rates
  v, and the servo targets move on by v dt (the commands integrate the rates, so a servo's
  static error is corrected by the tasks' feedback instead of sagging);
- `--open-loop`: the servo targets are `wbqp run`'s configurations, tick by tick.
In both the targets' rates are fed forward, and the physics runs the tick's steps with
the targets interpolated linearly.

A fall: the base more than FALL_DROP_M below the kinematic run's base at that tick, tilted
more than FALL_TILT_DEG from upright, or anything but the soles touching the floor. The run
goes on AFTER_FALL_S beyond it, then stops.
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from wbqp.controller import SOLVERS, Controller
from wbqp.errors import ArgumentError
from wbqp.robot import Robot
from wbqp.run import run
from wbqp.scenario import Scenario
from wbqp.signals import raise_if_interrupted
from wbqp.sim import DEFAULT_TIMESTEP_S
from wbqp.sim.model import PhysicsModel
from wbqp.sim.physics import Simulation
from wbqp.sim.record import SimMeasures, SimRecord, sim_summary
from wbqp.taskfile import TaskFile, load_task

SETTLE_S = 0.5
FALL_DROP_M = 0.15
FALL_TILT_DEG = 20.0
AFTER_FALL_S = 0.5
MAX_PUSH_N = 1e5

_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_PUSH = re.compile(rf"^\s*({_NUMBER}),\s*({_NUMBER})\s*@\s*({_NUMBER})\s*:\s*({_NUMBER})\s*$")


@dataclass(frozen=True)
class Push:
    """A horizontal force [N] on the root body (the pelvis) from at_s for duration_s [s]."""

    force: tuple[float, float]
    at_s: float
    duration_s: float

    @classmethod
    def parse(cls, text: str) -> Push:
        """`FX,FY@T:DURATION`, e.g. `40,0@1.0:2.0` (40 N along x from 1 s for 2 s)."""
        match = _PUSH.match(text)
        if match is None:
            raise ArgumentError("--push", repr(text), "FX,FY@T:DURATION, e.g. 40,0@1.0:2.0")
        fx, fy, at, duration = (float(g) for g in match.groups())
        if not all(np.isfinite([fx, fy, at, duration])) or max(abs(fx), abs(fy)) > MAX_PUSH_N:
            raise ArgumentError("--push", repr(text), f"forces of at most {MAX_PUSH_N:g} N")
        if at < 0.0 or duration <= 0.0:
            raise ArgumentError("--push", repr(text), "T >= 0 s and DURATION > 0 s")
        return cls((fx, fy), at, duration)

    def force_at(self, t: float) -> np.ndarray:
        """The force (3,) [N] at time t [s]: the push while it lasts, else zero."""
        on = self.at_s <= t < self.at_s + self.duration_s
        return np.array([*self.force, 0.0]) if on else np.zeros(3)


def check_pushes(pushes: Sequence[Push], duration_s: float) -> None:
    """Every push starts and ends within the run's [0, duration_s]."""
    for push in pushes:
        if push.at_s + push.duration_s > duration_s + 1e-9:
            raise ArgumentError(
                "--push",
                f"{push.force[0]:g},{push.force[1]:g}@{push.at_s:g}:{push.duration_s:g}, "
                f"which ends at {push.at_s + push.duration_s:g} s",
                f"a push within the run's {duration_s:g} s",
            )


def simulate(
    task: TaskFile,
    robot: Robot,
    solver: str = "qp",
    closed_loop: bool = True,
    pushes: Sequence[Push] = (),
    timestep: float = DEFAULT_TIMESTEP_S,
    progress: Callable[[int, int], None] | None = None,
) -> SimRecord:
    """The task on MuJoCo (module docstring)."""
    dt = task.dt
    if not (isinstance(timestep, float) and 0.0 < timestep <= min(0.001, dt / 2)):
        most = min(0.001, dt / 2)
        raise ArgumentError("--timestep", repr(timestep), f"a physics step in (0, {most:g}] s")
    check_pushes(pushes, Scenario(task, robot).n_ticks * dt)  # before any work
    kinematic = run(task, robot, solver)  # the plan: open-loop targets, planned base
    plan_q = robot.to_full(kinematic.q)
    T = len(plan_q)
    physics = PhysicsModel(robot, timestep)
    sim = Simulation(physics)
    ctl = Controller.of_task(task, robot, solver)
    full = robot.full_model
    v_index = robot.velocity_index_in_full()
    rec = SimRecord.empty(robot, task, solver, closed_loop, pushes, physics, T, kinematic, SETTLE_S)

    q_cmd = plan_q[0].copy()
    sim.reset(q_cmd)
    ctrl = physics.ctrl_of(q_cmd, np.zeros(full.nv))
    meas = None
    for _ in range(round(SETTLE_S / dt)):
        meas = sim.advance(ctrl, ctrl, np.zeros(3), dt)
    assert meas is not None
    fall_tick = -1
    for k in range(T):
        raise_if_interrupted()
        t = k * dt
        q_full = physics.q_of(meas.qpos)
        rec.record_state(k, q_full, meas)
        cause = fall_cause(q_full, plan_q[k], meas.body_contact)
        if cause and fall_tick < 0:
            fall_tick = k
            rec.fall(k, cause)
        if k == T - 1 or (fall_tick >= 0 and (k - fall_tick) * dt >= AFTER_FALL_S):
            rec.truncate(k + 1)
            break
        start = time.perf_counter()
        v_des = np.zeros(full.nv)
        if closed_loop:
            zmp = meas.cop if np.all(np.isfinite(meas.cop)) else None
            step = ctl.step(robot.from_full(q_full), zmp, meas.foot_force)
            v_des[v_index] = step.v
            q_next = q_cmd.copy()
            q_next[7:] += v_des[6:] * dt  # revolute joints: q and v entries match one to one
            refs = step.com_ref, step.zmp_ref
        else:
            q_next = plan_q[k + 1].copy()
            v_des[6:] = (q_next[7:] - q_cmd[7:]) / dt
            refs = kinematic.com_ref[k], kinematic.zmp_ref[k]
        controller_s = time.perf_counter() - start
        rec.record_command(k, q_next, *refs)
        ctrl_next = physics.ctrl_of(q_next, v_des)
        push = sum((p.force_at(t) for p in pushes), np.zeros(3))
        start = time.perf_counter()
        meas = sim.advance(ctrl, ctrl_next, push, dt)
        rec.record_tick(k, push, controller_s, time.perf_counter() - start, meas)
        ctrl, q_cmd = ctrl_next, q_next
        if progress is not None:
            progress(k + 1, T - 1)
    return rec


def simulate_task(
    path: Path,
    solver: str,
    closed_loop: bool = True,
    pushes: Sequence[Push] = (),
    timestep: float = DEFAULT_TIMESTEP_S,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[SimRecord, SimMeasures, dict[str, Any]]:
    """A task file on MuJoCo: the record, its measures and the summary of
    docs/sim-output.md."""
    if solver not in SOLVERS:
        raise ArgumentError("--solver", repr(solver), " | ".join(SOLVERS))
    task, robot = load_task(path)
    rec = simulate(task, robot, solver, closed_loop, pushes, timestep, progress)
    measures = SimMeasures(rec)
    return rec, measures, sim_summary(rec, measures)


def fall_cause(q_full: np.ndarray, planned: np.ndarray, body_contact: bool) -> str:
    """Why the robot at q_full (pinocchio's full q) has fallen, or '' if it stands."""
    drop = planned[2] - q_full[2]
    if drop > FALL_DROP_M:
        return f"the base {drop:.3f} m below its planned height"
    up = pin.Quaternion(q_full[6], q_full[3], q_full[4], q_full[5]).toRotationMatrix()[:, 2]
    tilt = float(np.degrees(np.arccos(np.clip(up[2], -1.0, 1.0))))
    if tilt > FALL_TILT_DEG:
        return f"the base tilted {tilt:.1f} degrees"
    if body_contact:
        return "a body other than the feet on the floor"
    return ""

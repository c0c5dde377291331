"""The compiled tick is the Python composition of the same steps, tick for tick."""

from __future__ import annotations

import numpy as np
import pytest

from wbqp.contacts import ContactKeeper
from wbqp.control.disturbance import Disturbance
from wbqp.control.posture import PostureController
from wbqp.controller import make_solver
from wbqp.kinematics import Kinematics
from wbqp.scenario import Scenario
from wbqp.taskfile import load_task
from wbqp.tick import CompiledTick, Tick
from wbqp.zmp import ZmpMeter

from .conftest import TASKS


@pytest.mark.parametrize("solver_name", ["fsem", "qp"])
@pytest.mark.parametrize("task_file", ["single_support_reach.yaml", "walk_disturbed.yaml"])
def test_compiled_tick_equals_the_python_one(task_file: str, solver_name: str) -> None:
    task, robot = load_task(TASKS / task_file)
    scenario = Scenario(task, robot)
    meter, dt = ZmpMeter(robot, task.dt), task.dt
    d = task.disturbance
    disturbance = Disturbance(d.amplitude, d.rate, d.seed, d.stop_at)
    ticks = []
    for kind in (CompiledTick, Tick):
        controller = PostureController(task.controller.kp, task.controller.kc, dt)
        solver = make_solver(solver_name, robot, task)
        contacts = ContactKeeper(robot)
        ticks.append(
            CompiledTick(robot, solver, controller, contacts, dt)  # type: ignore[arg-type]
            if kind is CompiledTick
            else Tick(solver, controller, contacts, dt)
        )
    qs = [robot.q_nominal.copy()]
    kins = [Kinematics(robot), Kinematics(robot)]  # each tick leaves its own at q_next
    gap = 0.0
    for k in range(min(scenario.n_ticks, 400)):
        for kin in kins:
            kin.update(qs[-1])
        kin = kins[0]
        refs = scenario.at(k, kin)
        if k == 0:
            p, c_ddot = kin.c[:2].copy(), np.zeros(3)
        else:
            p, c_ddot = meter.at(qs[max(k - 2, 0)], qs[k - 1], qs[k])
        eps = disturbance.at(k * dt)
        (q_a, sol_a), (q_b, sol_b) = (
            tick(kin, refs, p, c_ddot, eps) for tick, kin in zip(ticks, kins, strict=True)
        )
        assert sol_a.ok and sol_b.ok and sol_a.active == sol_b.active
        gap = max(gap, float(np.abs(q_a - q_b).max()))
        gap = max(gap, float(np.abs(kins[0].Jf - kins[1].Jf).max()))  # both at q_next
        qs.append(q_a)
    assert gap < 1e-12

"""The Python API (docs/api.md, ../shared/spec/python-api.md): the spec's names, a
`Controller.step` loop equal to `wbqp run`, a measured ZMP entering Eq. (30) as it should,
and bad arguments refused with the project's typed errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import wbqp
from wbqp.cli import main

from .conftest import TASKS, write_task

REACH = """\
robot: g1
dt: 0.004
phases:
  - duration: 0.8
    com: {over: right_foot}
  - duration: 0.6
    support: right
    targets:
      - {limb: left_hand, offset: [0.1, 0.05, 0.1]}
"""


def test_the_specs_names() -> None:
    robot = wbqp.load_robot("talos")
    assert isinstance(robot.model, pin.Model) and isinstance(robot.full_model, pin.Model)
    assert robot.q_nominal.shape == (robot.model.nq,)
    q_full = robot.to_full(robot.q_nominal)
    assert q_full.shape == (robot.full_model.nq,)
    assert np.array_equal(robot.from_full(q_full), robot.q_nominal)
    ctl = wbqp.Controller.from_task(TASKS / "stretch_arms.yaml", solver="fsem")
    assert ctl.robot.name == "talos" and ctl.dt == 0.005 and ctl.n_ticks == 600
    assert np.array_equal(ctl.q0, robot.q_nominal)
    step = ctl.step(ctl.q0.copy())
    assert step.ok and step.t == 0.0 and step.v.shape == (robot.model.nv,)
    assert step.q_next.shape == (robot.model.nq,) and isinstance(step.unmet, dict)
    assert step.com_ref.shape == (3,) and step.zmp_ref.shape == (2,)
    ctl.reset()
    assert ctl.tick == 0
    task, _ = wbqp.load_task(TASKS / "stretch_arms.yaml")
    assert wbqp.Controller.from_task(task).n_ticks == 600  # a TaskFile too


@pytest.mark.parametrize("solver", ["qp", "fsem"])
def test_a_step_loop_equals_wbqp_run(tmp_path: Path, solver: str) -> None:
    path = write_task(tmp_path, REACH)
    npz = tmp_path / "run.npz"
    assert main(["run", str(path), "--solver", solver, "--out", str(npz), "--quiet"]) == 0
    ctl = wbqp.Controller.from_task(path, solver=solver)
    q, qs = ctl.q0.copy(), [ctl.q0.copy()]
    for _ in range(ctl.n_ticks):
        q = ctl.step(q).q_next
        qs.append(q.copy())
    with np.load(npz, allow_pickle=False) as d:
        assert np.max(np.abs(ctl.robot.to_full(np.array(qs)) - d["q"])) < 1e-9
    # and again after reset(), from a copy of q each tick (the kinematics recomputed)
    ctl.reset()
    q = ctl.q0.copy()
    for k in range(50):
        q = ctl.step(q.copy()).q_next
        assert np.max(np.abs(q - qs[k + 1])) < 1e-9


def test_a_measured_zmp_enters_eq_30(tmp_path: Path) -> None:
    """Shifting the measured ZMP by dp moves the commanded CoM velocity by
    k_p dp / (1 + k_p / (w_n^2 dt)): the law solved for the ZMP of the tick (posture.py)."""
    path = write_task(tmp_path, REACH)
    ctl = wbqp.Controller.from_task(path, solver="fsem")
    q = ctl.q0.copy()
    for _ in range(20):
        step = ctl.step(q)
        q = step.q_next
    estimate = step.zmp
    moved = []
    for dp in (0.0, 0.02):
        ctl.reset()
        q = ctl.q0.copy()
        for _ in range(20):
            q = ctl.step(q).q_next
        step = ctl.step(q, zmp=estimate + np.array([dp, 0.0]))
        data = ctl.robot.model.createData()
        c0 = pin.centerOfMass(ctl.robot.model, data, q)
        c1 = pin.centerOfMass(ctl.robot.model, data, step.q_next)
        moved.append((c1 - c0) / ctl.dt)
    kp, dt = 1.0, ctl.dt
    w2 = 9.81 / step.com_ref[2]
    expected = kp * 0.02 / (1 + kp / (w2 * dt))
    assert moved[1][0] - moved[0][0] == pytest.approx(expected, rel=0.02)
    assert abs(moved[1][1] - moved[0][1]) < 0.02 * expected


@pytest.mark.parametrize(
    "q_change, zmp, words",
    [
        (lambda q: q.__setitem__(9, np.nan), None, ["q", "nan at index 9"]),
        (lambda q: q.__setitem__(0, np.inf), None, ["q", "inf at index 0"]),
        (lambda q: q.__setitem__(3, 0.5), None, ["q", "unit quaternion"]),
        (None, [0.0, np.nan], ["zmp", "nan at index 1"]),
        (None, [0.0, 0.0, 0.0], ["zmp", "shape (2,)"]),
    ],
)
def test_bad_arguments_raise_typed_errors(
    q_change: object, zmp: list[float] | None, words: list[str]
) -> None:
    ctl = wbqp.Controller.from_task(TASKS / "stretch_arms.yaml", solver="fsem")
    q = ctl.q0.copy()
    if callable(q_change):
        q_change(q)
    with pytest.raises(wbqp.ArgumentError) as info:
        ctl.step(q, zmp=None if zmp is None else np.array(zmp))
    assert all(w in str(info.value) for w in words), str(info.value)
    assert ctl.tick == 0  # nothing was stepped
    with pytest.raises(wbqp.ArgumentError):
        ctl.step(q[:-1])


def test_unknown_solver_and_the_end_of_the_task() -> None:
    with pytest.raises(wbqp.ArgumentError, match="fsem"):
        wbqp.Controller.from_task(TASKS / "stretch_arms.yaml", solver="nope")
    with pytest.raises(wbqp.TaskFileError):
        wbqp.Controller.from_task(TASKS / "nope.yaml")
    ctl = wbqp.Controller.from_task(TASKS / "squat.yaml", solver="fsem")
    q = ctl.q0.copy()
    for _ in range(ctl.n_ticks):
        q = ctl.step(q).q_next
    with pytest.raises(wbqp.ScenarioEndedError, match="reset"):
        ctl.step(q)


def test_the_readmes_python_block_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    import re

    readme = (TASKS.parent / "README.md").read_text()
    section = readme[readme.index("## Python API") :]
    code = re.search(r"```python\n(.*?)```", section, re.S)
    assert code is not None
    monkeypatch.chdir(TASKS.parent)
    exec(compile(code.group(1), "README.md", "exec"), {})

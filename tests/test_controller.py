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
from wbqp.types import FEET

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


def test_support_feet_are_fed_back_only_on_the_controllers_own_q(tmp_path: Path) -> None:
    """On q_next (or a copy) the support feet's placement error is corrected in one tick
    (gain 1/dt); on a measured q slowly (MEASURED_CONTACT_GAIN): a foot where it is held is
    kept still."""
    ctl = wbqp.Controller.from_task(write_task(tmp_path, REACH), solver="qp")
    step = ctl.step(ctl.q0.copy())
    contacts = [i for i, role in enumerate(step.references.roles) if role == "contact"]
    slow = wbqp.controller.MEASURED_CONTACT_GAIN
    assert contacts and np.allclose(step.references.gains[contacts], slow)  # q0: measured
    step = ctl.step(step.q_next)
    assert np.allclose(step.references.gains[contacts], 1.0 / ctl.dt)
    measured = step.q_next.copy()
    measured[7] += 1e-3  # a joint a milliradian off the controller's own
    step = ctl.step(measured)
    assert np.allclose(step.references.gains[contacts], slow)
    data = ctl.robot.model.createData()
    pin.computeJointJacobians(ctl.robot.model, data, measured)
    pin.updateFramePlacements(ctl.robot.model, data)
    for i in range(2):
        J = pin.getFrameJacobian(
            ctl.robot.model, data, ctl.robot.limbs[FEET[i]].frame_id, pin.LOCAL_WORLD_ALIGNED
        )
        if FEET[i] in step.references.support:
            assert np.linalg.norm(J @ step.v) < 1e-9


def test_foot_force_difference_control_moves_the_unloaded_foot_down(tmp_path: Path) -> None:
    """In double support, a right foot measured carrying less than its share of the load
    (p_d projected between the soles' centres) is moved down at force_gain (F_d - F); with
    its share it is kept still (the first tick: the measured q is where the feet are held)."""
    hold = "robot: talos\ndt: 0.005\nbase_limb: left_foot\nphases:\n  - duration: 1.0\n"
    path = write_task(tmp_path, hold)
    for right_force in (0.0, 200.0, 450.0):
        ctl = wbqp.Controller.from_task(path)
        robot, model = ctl.robot, ctl.robot.model
        data = model.createData()
        forces = np.array([900.0 - right_force, right_force])
        step = ctl.step(ctl.q0.copy(), zmp=ctl.kin.c[:2].copy(), foot_forces=forces)
        pin.computeJointJacobians(model, data, ctl.q0)
        pin.updateFramePlacements(model, data)
        centres = []
        for foot in FEET:
            sole = robot.soles[foot]
            local = np.array([np.mean(sole.x), np.mean(sole.y), sole.z])
            centres.append(data.oMf[robot.limbs[foot].frame_id].act(local)[:2])
        axis = centres[0] - centres[1]
        share = (step.zmp_ref - centres[1]) @ axis / (axis @ axis)
        expected = -ctl.force_gain * ((1 - share) * 900.0 - right_force)
        J = pin.getFrameJacobian(
            model, data, robot.limbs["right_foot"].frame_id, pin.LOCAL_WORLD_ALIGNED
        )
        assert (J @ step.v)[2] == pytest.approx(expected, abs=1e-6)
    assert ctl.force_gain == pytest.approx(3e-5)


def test_the_lean_cancels_a_steady_cop_offset(tmp_path: Path) -> None:
    """A measured CoP held 20 mm off the ZMP of the CoM's own motion (a steady side force)
    makes the lean converge to that offset, and the CoM move against it."""
    hold = "robot: g1\ndt: 0.005\nphases:\n  - duration: 3.0\n    support: double\n"
    task, robot = wbqp.load_task(write_task(tmp_path, hold))
    task = task.model_copy(
        update={"controller": task.controller.model_copy(update={"lean_time": 0.3})}
    )
    ctl = wbqp.Controller.from_task(task)
    data = robot.model.createData()
    q, offset = ctl.q0.copy(), np.array([0.0, 0.02])
    coms = [pin.centerOfMass(robot.model, data, q).copy()] * 3
    for _ in range(ctl.n_ticks):
        c_ddot = (coms[-1] - 2 * coms[-2] + coms[-3]) / ctl.dt**2
        p = coms[-2][:2] - c_ddot[:2] * coms[-2][2] / 9.81 + offset
        step = ctl.step(q, zmp=p)
        q = step.q_next
        coms = [*coms[-2:], pin.centerOfMass(robot.model, data, q).copy()]
    assert np.allclose(ctl.lean, offset, atol=1e-3)
    assert np.allclose(step.com_ref[:2] - coms[-1][:2], offset, atol=2e-3)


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


@pytest.mark.parametrize(
    "forces, words",
    [
        ([1.0, np.nan], "nan at index 1"),
        ([1.0], "shape (2,)"),
        ("heavy", "an array of numbers"),
    ],
)
def test_bad_foot_forces_raise_typed_errors(forces: object, words: str) -> None:
    ctl = wbqp.Controller.from_task(TASKS / "stretch_arms.yaml", solver="fsem")
    with pytest.raises(wbqp.ArgumentError) as info:
        ctl.step(ctl.q0.copy(), foot_forces=forces)  # type: ignore[arg-type]
    assert "foot_forces" in str(info.value) and words in str(info.value)
    assert ctl.tick == 0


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


def test_the_readmes_python_blocks_run(monkeypatch: pytest.MonkeyPatch) -> None:
    import re

    readme = (TASKS.parent / "README.md").read_text()
    section = readme[readme.index("## Python API") : readme.index("## Commands")]
    blocks = re.findall(r"```python\n(.*?)```", section, re.S)
    assert len(blocks) == 2
    monkeypatch.chdir(TASKS.parent)
    for block in blocks:
        exec(compile(block, "README.md", "exec"), {})


def _stack(
    robot: wbqp.Robot, hand_priority: int | None = None
) -> tuple[list, wbqp.FrameTask, wbqp.FrameTask]:  # type: ignore[type-arg]
    left, right = (
        wbqp.FrameTask("left_hand", hand_priority),
        wbqp.FrameTask("right_hand", hand_priority),
    )
    tasks = [
        wbqp.ContactTask("left_foot"),
        wbqp.ContactTask("right_foot"),
        wbqp.ComTask(kp=1.0, kc=6.0),
        wbqp.BodyOrientationTask(gain=20.0),
        left,
        right,
        wbqp.PostureTask(gain=1.0),
    ]
    return tasks, left, right


def _hand_start(robot: wbqp.Robot, limb: str) -> np.ndarray:
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.q_nominal)
    return data.oMf[robot.limbs[limb].frame_id].translation.copy()


def _min_jerk(t: float, duration: float) -> float:
    s = min(max(t / duration, 0.0), 1.0)
    return s**3 * (10 - 15 * s + 6 * s * s)


LIMITED = "limits: {position: true, velocity: true, acceleration: 2.0, jerk: 20.0, braking: 2.0}"


@pytest.mark.parametrize(
    ("solver", "limited"), [("qp", False), ("fsem", False), ("qp", True)], ids=str
)
def test_task_objects_equal_the_task_file(solver: str, limited: bool, tmp_path: Path) -> None:
    """The first phase of tasks/stretch_arms.yaml written with task objects, targets set in
    code tick by tick as the scenario sets them (minimum jerk, secant feedforward): the same
    configurations to 1e-9; also with acceleration and jerk limits and gentle braking, as
    limit objects and in the task file, to 1e-6 (their windows bind on most ticks, and the
    jerk-limited rates carry the targets' rounding, code's against the scenario's, on: 1e-12
    rad at first, 1e-8 by tick 358; a jerk limit of 30 for 20 moves them by 1.2 degrees)."""
    text = (TASKS / "stretch_arms.yaml").read_text()
    if limited:
        text = text.replace("limits: {position: true, velocity: true}", LIMITED)
    file_ctl = wbqp.Controller.from_task(write_task(tmp_path, text), solver=solver)
    robot, dt = file_ctl.robot, file_ctl.dt
    tasks, left, right = _stack(robot)
    limits: tuple[object, ...] = (wbqp.PositionLimit(), wbqp.VelocityLimit())
    if limited:
        limits = (
            wbqp.PositionLimit(braking=2.0),
            wbqp.VelocityLimit(),
            wbqp.AccelerationLimit(2.0),
            wbqp.JerkLimit(20.0),
        )
    ctl = wbqp.Controller.from_tasks(robot, tasks, dt=dt, solver=solver, limits=limits)  # type: ignore[arg-type]
    offset = np.array([0.3, 0.0, 0.1])
    starts = {task: _hand_start(robot, task.limb) for task in (left, right)}
    q_file, q, bound = file_ctl.q0.copy(), ctl.q0.copy(), False
    for k in range(400):  # phase 1: 2 s
        s = _min_jerk(k * dt, 2.0)
        rate = (_min_jerk((k + 1) * dt, 2.0) - s) / dt
        for task, start in starts.items():
            task.set_target(start + s * offset, twist=np.concatenate([rate * offset, np.zeros(3)]))
        step = ctl.step(q)
        q = step.q_next
        q_file = file_ctl.step(q_file).q_next
        assert np.max(np.abs(q - q_file)) < (1e-6 if limited else 1e-9), k
        bound = bound or bool(step.solution.active)
    assert bound == limited  # the limits bind, or none does


def test_priorities_decide_what_gives_way() -> None:
    """Both hands 0.6 m forward, out of reach: by default (hands below balance) the CoM holds
    and the hands fall short; with the hands above the CoM the CoM is given up for them."""
    robot = wbqp.load_robot("talos")
    errors = {}
    for priority in (None, 0):
        tasks, left, right = _stack(robot, priority)
        ctl = wbqp.Controller.from_tasks(robot, tasks, dt=0.005)
        for task in (left, right):
            task.set_target(_hand_start(robot, task.limb) + np.array([0.6, 0.0, 0.0]))
        q = ctl.q0.copy()
        for _ in range(300):
            step = ctl.step(q)
            q = step.q_next
        data = robot.model.createData()
        pin.framesForwardKinematics(robot.model, data, q)
        com = pin.centerOfMass(robot.model, data, q)
        hand = data.oMf[robot.limbs["left_hand"].frame_id].translation
        errors[priority] = (
            float(np.linalg.norm(com[:2] - step.com_ref[:2])),
            float(np.linalg.norm(hand - left.position)),
        )
    assert errors[None][0] < 1e-3 < errors[0][0]  # the CoM held, then given up
    assert errors[0][1] < errors[None][1]  # the hands get closer


@pytest.mark.parametrize(
    "make, words",
    [
        (lambda: wbqp.FrameTask("left_hand", priority=1.5), "an integer"),
        (lambda: wbqp.FrameTask("left_hand", priority=True), "an integer"),
        (lambda: wbqp.FrameTask("left_hand", priority=-1), "[0, 1000)"),
        (lambda: wbqp.FrameTask("left_hnd"), "left_hand"),
        (lambda: wbqp.ContactTask("left_hand"), "left_foot | right_foot"),
        (lambda: wbqp.FrameTask("left_hand", gain=float("nan")), "finite"),
        (lambda: wbqp.FrameTask("left_hand").set_target([0.0, np.nan, 0.0]), "finite"),
        (lambda: wbqp.BodyOrientationTask().set_target(2 * np.eye(3)), "rotation"),
        (lambda: wbqp.PositionLimit(braking=-1.0), "a_max"),
    ],
)
def test_bad_task_objects_raise_typed_errors(make: object, words: str) -> None:
    with pytest.raises(wbqp.ArgumentError) as info:
        make()  # type: ignore[operator]
    assert words in str(info.value), str(info.value)


@pytest.mark.parametrize(
    "edit, solver, words",
    [
        (lambda t: t.pop(5), "qp", "no task on right_hand"),
        (lambda t: t.append(wbqp.JointHoldTask("left_hand")), "qp", "a second task on left_hand"),
        (lambda t: t.append(wbqp.ComTask()), "qp", "a second com task"),
        (lambda t: t.__setitem__(slice(0, 2), [wbqp.FrameTask(f) for f in FEET]), "qp", "Contact"),
        (lambda t: t.append("posture"), "qp", "a wbqp task object"),
        (lambda t: None, "placo", "qp | fsem"),
        (lambda t: t.pop(3), "fsem", "BodyOrientationTask"),
    ],
)
def test_bad_stacks_raise_typed_errors(edit: object, solver: str, words: str) -> None:
    robot = wbqp.load_robot("talos")
    tasks, _, _ = _stack(robot)
    edit(tasks)  # type: ignore[operator]
    with pytest.raises(wbqp.ArgumentError) as info:
        wbqp.Controller.from_tasks(robot, tasks, dt=0.005, solver=solver)
    assert words in str(info.value), str(info.value)
    with pytest.raises(wbqp.ArgumentError, match="control period"):
        wbqp.Controller.from_tasks(robot, _stack(robot)[0], dt=float("nan"))


@pytest.mark.parametrize(
    "script, words",
    [
        ("standing_reach.py", "unmet: []"),
        ("measured_zmp_loop.py", "measured ZMP error at the end"),
        ("plot_walk.py", "footholds"),
    ],
)
def test_the_examples_run_on_the_public_api(tmp_path: Path, script: str, words: str) -> None:
    import subprocess
    import sys

    path = TASKS.parent / "examples" / script
    assert "wbqp.run" not in path.read_text() and "wbqp.taskfile" not in path.read_text()
    out = subprocess.run(
        [sys.executable, str(path)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        check=False,
        timeout=600,
    )
    assert out.returncode == 0 and words in out.stdout, out.stderr


def test_a_step_keeps_its_values_after_the_next_step() -> None:
    """Step.v, com_ref and zmp_ref are the step's own: later steps do not overwrite them."""
    ctl = wbqp.Controller.from_task(TASKS / "stretch_arms.yaml", solver="qp")
    first = ctl.step(ctl.q0.copy())
    v, com_ref, zmp_ref = first.v.copy(), first.com_ref.copy(), first.zmp_ref.copy()
    q = first.q_next
    for _ in range(300):
        q = ctl.step(q).q_next
    assert np.array_equal(first.v, v) and np.array_equal(first.com_ref, com_ref)
    assert np.array_equal(first.zmp_ref, zmp_ref)

"""wbqp sim on MuJoCo itself (no mock): the model against pinocchio, the contact forces
against MuJoCo's own, the CoP against the multibody ZMP of the simulated motion, standing
still, the closed loop, a short walk, and the command's contract."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from tests.conftest import TASKS, write_task
from tests.oracles import pinocchio_zmp
from wbqp.cli import main
from wbqp.robot import load_robot
from wbqp.sim import DEFAULT_TIMESTEP_S
from wbqp.sim.loop import Push, simulate
from wbqp.sim.model import PhysicsModel
from wbqp.sim.physics import Simulation
from wbqp.sim.record import SimMeasures, sim_summary
from wbqp.taskfile import load_task
from wbqp.types import FEET

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module", params=["talos", "g1"])
def physics(request: pytest.FixtureRequest) -> PhysicsModel:
    return PhysicsModel(load_robot(request.param), DEFAULT_TIMESTEP_S)


def test_mass_and_com_equal_pinocchio(physics: PhysicsModel) -> None:
    robot = physics.robot
    rng = np.random.default_rng(3)
    nominal = robot.to_full(robot.q_nominal)
    moved = nominal.copy()
    moved[:3] += rng.normal(size=3)
    moved[3:7] = rng.normal(size=4)
    moved[3:7] /= np.linalg.norm(moved[3:7])
    moved[7:] += rng.uniform(-0.3, 0.3, size=len(moved) - 7)
    for q_full in (nominal, moved):
        data = mujoco.MjData(physics.model)
        data.qpos[:] = physics.qpos_of(q_full)
        mujoco.mj_kinematics(physics.model, data)
        mujoco.mj_comPos(physics.model, data)
        mass = physics.model.body_subtreemass[physics.root_body]
        com = pin.centerOfMass(robot.full_model, robot.full_model.createData(), q_full)
        assert mass == pytest.approx(sum(i.mass for i in robot.full_model.inertias), rel=1e-12)
        assert np.allclose(data.subtree_com[physics.root_body], com, atol=1e-10)
        assert np.allclose(physics.q_of(data.qpos), q_full, atol=1e-15)


def test_soles_lie_on_the_floor_at_the_nominal_posture(physics: PhysicsModel) -> None:
    robot = physics.robot
    data = mujoco.MjData(physics.model)
    data.qpos[:] = physics.qpos_of(robot.to_full(robot.q_nominal))
    mujoco.mj_kinematics(physics.model, data)
    for foot in FEET:
        geom = physics.sole_geoms[foot]
        half = physics.model.geom_size[geom]
        corners = [
            data.geom_xpos[geom] + data.geom_xmat[geom].reshape(3, 3) @ (half * [sx, sy, -1])
            for sx in (-1, 1)
            for sy in (-1, 1)
        ]
        assert np.allclose(np.array(corners)[:, 2], 0.0, atol=1e-9)


def settled(physics: PhysicsModel, seconds: float) -> Simulation:
    robot = physics.robot
    sim = Simulation(physics)
    q = robot.to_full(robot.q_nominal)
    sim.reset(q)
    ctrl = physics.ctrl_of(q, np.zeros(robot.full_model.nv))
    for _ in range(round(seconds / 0.005)):
        sim.advance(ctrl, ctrl, np.zeros(3), 0.005)
    return sim


def test_contact_forces_are_mujocos(physics: PhysicsModel) -> None:
    """The floor's force and moment from the constraint forces equal those of
    mj_contactForce, and carry the robot's weight at rest."""
    sim = settled(physics, 0.3)
    m, d = sim.model, sim.data
    force, moment, feet, touched = sim._contacts()
    total, torque = np.zeros(3), np.zeros(3)
    for i in range(d.ncon):
        local = np.zeros(6)
        mujoco.mj_contactForce(m, d, i, local)
        contact = d.contact[i]
        world = contact.frame.reshape(3, 3).T @ local[:3]
        if contact.geom[1] == physics.floor_geom:
            world = -world
        total += world
        torque += np.cross(contact.pos, world)
    assert np.allclose(force, total, atol=1e-9) and np.allclose(moment, torque, atol=1e-9)
    weight = physics.robot.total_mass_kg * 9.81
    assert force[2] == pytest.approx(weight, rel=0.01) and feet.sum() == pytest.approx(force[2])
    assert not touched


def test_the_nominal_posture_stands_still_for_5_s(physics: PhysicsModel) -> None:
    """After the settling of wbqp sim, five seconds on the servos move the CoM under 1 mm."""
    sim = settled(physics, 0.5)
    robot = physics.robot
    q = robot.to_full(robot.q_nominal)
    ctrl = physics.ctrl_of(q, np.zeros(robot.full_model.nv))
    start = sim.data.subtree_com[physics.root_body].copy()
    worst = 0.0
    for _ in range(1000):
        meas = sim.advance(ctrl, ctrl, np.zeros(3), 0.005)
        worst = max(worst, float(np.linalg.norm(meas.com - start)))
    assert worst < 1e-3


REACH_1KHZ = """\
name: reach_1khz
robot: talos
dt: 0.001
phases:
  - duration: 1.0
    support: double
    com: {offset: [0.0, 0.03, -0.02]}
    targets:
      - {limb: left_hand, offset: [0.25, 0.0, 0.1]}
"""


def test_the_cop_is_the_multibody_zmp_of_the_simulated_motion(tmp_path: Path) -> None:
    """At 1 kHz, the CoP of each millisecond's contact forces against pinocchio's ZMP of the
    simulated configurations (central differences): p95 under 1 mm, as in NOTES.md."""
    task, robot = load_task(write_task(tmp_path, REACH_1KHZ))
    rec = simulate(task, robot, "qp", closed_loop=False)
    assert not rec.fell
    model = robot.full_model
    errors = []
    for k in range(2, len(rec.t) - 1):
        # the CoP of row k averages (t_{k-1}, t_k]: the ZMP at its middle
        before = pinocchio_zmp(model, rec.q[k - 2], rec.q[k - 1], rec.q[k], 0.001)[0]
        at = pinocchio_zmp(model, rec.q[k - 1], rec.q[k], rec.q[k + 1], 0.001)[0]
        errors.append(np.linalg.norm(rec.cop[k] - 0.5 * (before + at)))
    assert np.percentile(errors, 95) < 1e-3


STAND_REACH = """\
name: stand_reach
robot: {robot}
dt: 0.005
controller: {{kp: 4.0, kc: 6.0}}
phases:
  - duration: 1.0
    support: double
    targets:
      - {{limb: left_hand, offset: [0.15, 0.0, 0.05]}}
      - {{limb: right_hand, offset: [0.15, 0.0, 0.05]}}
"""


@pytest.mark.parametrize("robot_name, cop_rms_m", [("talos", 2e-3), ("g1", 6e-3)])
def test_a_reach_stands_in_closed_loop(tmp_path: Path, robot_name: str, cop_rms_m: float) -> None:
    task, robot = load_task(write_task(tmp_path, STAND_REACH.format(robot=robot_name)))
    rec = simulate(task, robot, "qp")
    s = sim_summary(rec, SimMeasures(rec))
    assert not s["fell"] and s["closed_loop"]
    assert s["cop_ref_error_rms_m"] < cop_rms_m and s["min_cop_margin_m"] > 0.02
    assert s["foot_slip_max_m"] < 5e-4 and s["torque_saturation_ratio"] < 0.01


def test_the_joints_over_their_effort_are_those_that_sink(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`wbqp sim tasks/hands_out_of_reach.yaml` (closed loop): the outstretched arms' gravity
    at the servos' targets passes the shoulders' effort (arm_left_2 and arm_right_2, 22.3
    N m) after 1 s, up to 1.1-1.4 times, and only theirs, as its JSON and the line under
    its table say; those two joints then fall behind their targets by over 5 degrees, and
    no joint did before. The stretched arms pass no effort."""
    out, summary = tmp_path / "sim.npz", tmp_path / "sim.json"
    args = ["sim", str(TASKS / "hands_out_of_reach.yaml"), "--out", str(out), "--json"]
    assert main([*args, str(summary)]) == 0
    s = json.loads(summary.read_text())
    over = s["gravity_over_effort"]
    assert set(over) == {"arm_left_2_joint", "arm_right_2_joint"}
    assert s["max_gravity_load"] == max(info["ratio_max"] for info in over.values())
    first = min(info["from_s"] for info in over.values())
    assert 1.0 < first < 1.3
    assert all(1.1 < info["ratio_max"] < 1.4 for info in over.values())
    line = [row for row in capsys.readouterr().out.splitlines() if "over effort" in row]
    assert len(line) == 1 and "arm_left_2_joint from 1.1" in line[0]
    assert "arm_right_2_joint from 1." in line[0]  # one line, not wrapped at 80 columns
    with np.load(out) as data:
        t, names = data["t"], list(data["joint_names"])
        lag = np.degrees(np.abs(data["q_des"][:-1, 7:] - data["q"][1:, 7:]))  # row k: tick k's
    assert lag[t[:-1] < first].max() < 5.0
    assert {names[j] for j in np.flatnonzero(lag.max(axis=0) > 5.0)} == set(over)
    task, robot = load_task(TASKS / "stretch_arms.yaml")
    rec = simulate(task, robot, "qp")
    s = sim_summary(rec, SimMeasures(rec))
    assert s["gravity_over_effort"] == {} and s["max_gravity_load"] < 1.0


SHORT_WALK = """\
name: short_walk
robot: talos
dt: 0.005
phases:
  - walk:
      distance: 0.3
      step_length: 0.15
      step_height: 0.04
      single_support_time: 0.7
      double_support_time: 0.1
"""


@pytest.mark.parametrize("closed_loop", [True, False])
def test_a_short_walk_stands(tmp_path: Path, closed_loop: bool) -> None:
    task, robot = load_task(write_task(tmp_path, SHORT_WALK))
    rec = simulate(task, robot, "qp", closed_loop)
    m = SimMeasures(rec)
    assert not rec.fell
    assert m.loaded[:, 0].any() and not m.loaded.all(axis=1).all()  # single support happened
    planned = robot.to_full(rec.kinematic.q)[-1, :2]
    assert np.linalg.norm(rec.q[-1, :2] - planned) < 0.03


def test_a_hard_push_is_a_fall(tmp_path: Path) -> None:
    task, robot = load_task(write_task(tmp_path, STAND_REACH.format(robot="g1")))
    rec = simulate(task, robot, "qp", pushes=[Push.parse("0,400@0.2:0.2")])
    assert rec.fell and rec.fall_time_s is not None and 0.2 < rec.fall_time_s < 1.0
    assert rec.t[-1] <= rec.fall_time_s + 0.5 + 1e-9
    assert np.allclose(rec.push[(rec.t >= 0.2) & (rec.t < 0.4)], [0.0, 400.0, 0.0])


def test_wbqp_sim_writes_its_files_and_replays(tmp_path: Path) -> None:
    task = write_task(tmp_path, STAND_REACH.format(robot="g1"))
    out, summary = tmp_path / "sim.npz", tmp_path / "sim.json"
    plots = tmp_path / "plots"
    args = ["sim", str(task), "--out", str(out), "--json", str(summary), "--plots", str(plots)]
    assert main([*args, "--quiet"]) == 0
    for name in ("sim_cop.png", "sim_top_view.png", "sim_loads.png"):
        assert (plots / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    s = json.loads(summary.read_text())
    keys = {
        "fell", "fall_time_s", "closed_loop", "solver", "cop_ref_error_rms_m",
        "cop_ref_error_max_m", "min_cop_margin_m", "foot_slip_max_m", "base_error_max_m",
        "joint_tracking_error_max_rad", "torque_saturation_ratio", "pushes", "tick_us_median",
        "physics",
    }  # fmt: skip
    assert keys <= set(s) and s["physics"]["engine"] == "mujoco"
    with np.load(out) as data:
        T = len(data["t"])
        nq = load_robot("g1").full_model.nq
        shapes = {
            "q": (T, nq), "q_des": (T, nq), "cop": (T, 2), "zmp_ref": (T, 2), "com": (T, 3),
            "com_ref": (T, 3), "foot_force": (T, 2), "push": (T, 3),
        }  # fmt: skip
        for name, shape in shapes.items():
            assert data[name].shape == shape
        assert str(data["robot"]) == "g1" and len(data["joint_names"]) == nq - 7
    html = tmp_path / "sim.html"
    assert main(["replay", str(out), "--html", str(html)]) == 0 and html.stat().st_size > 1e6


@pytest.mark.parametrize(
    "args, words",
    [
        (["--solver", "nope"], "--solver"),
        (["--push", "40,0"], "FX,FY@T:DURATION"),
        (["--push", "40,0@0.5:2.0"], "within the run"),
        (["--push", "nan,0@0.1:0.1"], "FX,FY@T:DURATION"),
        (["--push", "40,0@0.1:0"], "DURATION > 0"),
        (["--timestep", "0.01"], "physics step"),
    ],
)
def test_bad_sim_arguments_exit_2_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], words: str
) -> None:
    task = write_task(tmp_path, STAND_REACH.format(robot="g1"))
    out = tmp_path / "sim.npz"
    assert main(["sim", str(task), "--quiet", "--out", str(out), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err and not out.exists()


def test_a_fall_exits_1_with_its_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    task = write_task(tmp_path, STAND_REACH.format(robot="g1"))
    out, summary = tmp_path / "sim.npz", tmp_path / "sim.json"
    args = ["sim", str(task), "--quiet", "--push", "0,400@0.2:0.2"]
    assert main([*args, "--out", str(out), "--json", str(summary)]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "fell at t =" in err
    assert json.loads(summary.read_text())["fell"] is True and out.is_file()


OPEN_LOOP_FALLS = {"walk_g1"}  # crouched for the closed loop's accuracy (docs/physics.md)


@pytest.mark.parametrize("closed_loop", [True, False], ids=["closed", "open"])
@pytest.mark.parametrize("name", sorted(p.stem for p in TASKS.glob("*.yaml")))
def test_every_shipped_task_stands(name: str, closed_loop: bool) -> None:
    """The claim of docs/physics.md: every shipped task, Talos and G1, stands on MuJoCo in
    closed loop, and in open loop all but the G1 walk, which falls there."""
    task, robot = load_task(TASKS / f"{name}.yaml")
    rec = simulate(task, robot, "qp", closed_loop)
    if not closed_loop and name in OPEN_LOOP_FALLS:
        assert rec.fell, f"{name} stands open loop: update docs/physics.md"
        return
    assert not rec.fell, f"{name} fell at {rec.fall_time_s} s: {rec.fall_cause}"

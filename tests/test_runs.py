"""Runs of the shipped tasks and of variants (Talos and G1, double and single support):
drift, CoM and target errors, the run-output contract, and the ZMP recomputed independently."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from wbqp.cli import main
from wbqp.record import gravity_loads
from wbqp.robot import load_robot

from .conftest import TASKS, write_task

CONTRACT_ARRAYS = {
    "t",
    "q",
    "joint_names",
    "robot",
    "urdf",
    "com_ref",
    "com",
    "zmp_ref",
    "zmp",
    "tick_time",
}
CONTRACT_KEYS = {
    "solver",
    "robot",
    "ticks",
    "tick_us_median",
    "tick_us_p95",
    "max_com_error_m",
    "max_support_drift_m",
    "max_target_error_m",
    "final_target_error_m",
    "max_joint_limit_violation_rad",
    "max_velocity_ratio",
    "min_zmp_margin_m",
    "failures",
}

G1_RIGHT_STANCE = """\
name: g1_right_stance
robot: g1
dt: 0.004
base_limb: right_foot
phases:
  - duration: 1.6
    support: double
    com: {over: right_foot}
    body: {rotation: [0.0, 0.0, 0.1]}
  - duration: 0.8
    support: right
    targets:
      - {limb: left_foot, offset: [0.05, 0.02, 0.04], rotation: [0.0, 0.1, 0.0]}
  - duration: 1.2
    support: right
    targets:
      - {limb: left_hand, offset: [0.1, 0.05, 0.08]}
      - {limb: right_hand, offset: [0.08, 0.0, 0.05], rotation: [0.0, 0.0, 0.2]}
"""

TALOS_LEAN = """\
name: talos_lean
robot: talos
dt: 0.005
base_limb: right_foot
controller: {kp: 2.0, kc: 8.0}
phases:
  - duration: 1.5
    support: double
    com: {offset: [0.03, -0.02, -0.06]}
    targets:
      - {limb: right_hand, offset: [0.15, -0.1, 0.2]}
  - duration: 1.0
    support: double
    body: {rotation: [0.0, 0.08, 0.0]}
    targets:
      - {limb: left_hand, offset: [0.1, 0.05, 0.05]}
"""


def run_task(
    tmp_path: Path, task: Path, solver: str = "fsem"
) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    npz, js = tmp_path / "run.npz", tmp_path / "run.json"
    assert (
        main(
            ["run", str(task), "--solver", solver, "--out", str(npz), "--json", str(js), "--quiet"]
        )
        == 0
    )
    with np.load(npz) as data:
        arrays = {k: data[k] for k in data.files}
    return arrays, json.loads(js.read_text())


def independent_zmp(urdf: str, q: np.ndarray, dt: float) -> np.ndarray:
    """ZMP from the URDF's full model: per-body momenta by finite differences of placements."""
    share = str(Path(urdf).parents[3])
    model = pin.buildModelFromUrdf(urdf, pin.JointModelFreeFlyer())
    data = model.createData()
    T = len(q)
    n = model.njoints
    pos, rot = np.zeros((T, n, 3)), np.zeros((T, n, 3, 3))
    for k in range(T):
        pin.forwardKinematics(model, data, q[k])
        for j in range(1, n):
            M = data.oMi[j]
            pos[k, j] = M.act(model.inertias[j].lever)
            rot[k, j] = M.rotation
    mass = np.array([model.inertias[j].mass for j in range(n)])
    m = mass.sum()
    c = np.einsum("j,tjx->tx", mass, pos) / m
    # angular momentum about the CoM, with velocities by central differences (at rest outside)
    pad_pos = np.concatenate([pos[:1], pos, pos[-1:] + (pos[-1:] - pos[-2:-1])])
    pad_rot = np.concatenate([rot[:1], rot, rot[-1:]])
    vel = (pad_pos[2:] - pad_pos[:-2]) / (2 * dt)
    L = np.zeros((T, 3))
    for k in range(T):
        for j in range(1, n):
            w = pin.log3(pad_rot[k + 2, j] @ pad_rot[k, j].T) / (2 * dt)
            I_world = rot[k, j] @ model.inertias[j].inertia @ rot[k, j].T
            L[k] += mass[j] * np.cross(pos[k, j] - c[k], vel[k, j]) + I_world @ w
    dL = np.gradient(L, dt, axis=0)
    pad_c = np.concatenate([c[:1], c, c[-1:] + (c[-1:] - c[-2:-1])])
    acc = (pad_c[2:] - 2 * pad_c[1:-1] + pad_c[:-2]) / dt**2
    f = m * acc
    fz = f[:, 2] + m * 9.81
    del share
    return np.stack(
        [
            c[:, 0] - (c[:, 2] * f[:, 0] + dL[:, 1]) / fz,
            c[:, 1] - (c[:, 2] * f[:, 1] - dL[:, 0]) / fz,
        ],
        axis=1,
    )


def check_contract(
    arrays: dict[str, np.ndarray], summary: dict[str, float], robot_name: str
) -> None:
    assert set(arrays) >= CONTRACT_ARRAYS
    assert set(summary) >= CONTRACT_KEYS
    robot = load_robot(robot_name)
    T = len(arrays["t"])
    assert summary["ticks"] == T - 1
    assert arrays["t"][0] == 0.0 and arrays["tick_time"][0] == 0.0
    assert arrays["q"].shape == (T, robot.full_model.nq)
    assert list(arrays["joint_names"]) == [
        robot.full_model.names[j] for j in range(2, robot.full_model.njoints)
    ]
    assert str(arrays["robot"]) == robot_name and Path(str(arrays["urdf"])).is_file()
    for key, shape in (("com_ref", 3), ("com", 3), ("zmp_ref", 2), ("zmp", 2)):
        assert arrays[key].shape == (T, shape)
    quat_norm = np.linalg.norm(arrays["q"][:, 3:7], axis=1)
    assert np.allclose(quat_norm, 1.0)
    # com is the CoM of q in the URDF's own model
    model = pin.buildModelFromUrdf(str(arrays["urdf"]), pin.JointModelFreeFlyer())
    data = model.createData()
    for k in (0, T // 2, T - 1):
        assert np.allclose(
            pin.centerOfMass(model, data, arrays["q"][k]), arrays["com"][k], atol=1e-9
        )


SHIPPED = ["stretch_arms", "squat", "single_support_reach"]


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_task_with_fsem(tmp_path: Path, name: str) -> None:
    arrays, s = run_task(tmp_path, TASKS / f"{name}.yaml")
    check_contract(arrays, s, "talos")
    assert s["failures"] == 0
    assert s["max_support_drift_m"] < 1e-6
    assert s["final_target_error_m"] < 2e-3
    assert s["max_phase_end_com_error_m"] < 3e-3
    assert s["min_zmp_margin_m"] > 0.0
    zmp = independent_zmp(str(arrays["urdf"]), arrays["q"], float(arrays["t"][1]))
    assert np.max(np.linalg.norm(zmp - arrays["zmp"], axis=1)) < 1e-3


@pytest.mark.parametrize(
    "text", [G1_RIGHT_STANCE, TALOS_LEAN], ids=["g1_right_stance", "talos_lean"]
)
def test_unshipped_variants_with_fsem(tmp_path: Path, text: str) -> None:
    arrays, s = run_task(tmp_path, write_task(tmp_path, text))
    robot = "g1" if "robot: g1" in text else "talos"
    check_contract(arrays, s, robot)
    assert s["max_support_drift_m"] < 1e-6
    assert s["final_target_error_m"] < 2e-3
    assert s["max_phase_end_com_error_m"] < 3e-3
    zmp = independent_zmp(str(arrays["urdf"]), arrays["q"], float(arrays["t"][1]))
    assert np.max(np.linalg.norm(zmp - arrays["zmp"], axis=1)) < 5e-3
    # the body rotation the task asks for is there at the end of its phase
    ends = np.round(arrays["phase_starts"] / arrays["t"][1]).astype(int)
    R_end = pin.XYZQUATToSE3(arrays["q"][ends[1]][:7]).rotation
    R_start = pin.XYZQUATToSE3(arrays["q"][ends[0]][:7]).rotation
    wanted = [0.0, 0.0, 0.1] if robot == "g1" else [0.0, 0.08, 0.0]
    phase = 0 if robot == "g1" else 1
    if phase == 1:
        R_start, R_end = R_end, pin.XYZQUATToSE3(arrays["q"][ends[2]][:7]).rotation
    assert np.allclose(pin.log3(R_end @ R_start.T), wanted, atol=1e-3)


def test_gravity_loads_hold_what_lies_beyond_each_joint() -> None:
    """`gravity_loads`: at a random Talos configuration (base tilted), each joint off the legs
    bears |a . sum_b (c_b - p) x m_b g| over its effort, the bodies b beyond it (their CoM c_b
    and mass m_b, the joint's axis a and position p from pinocchio's placements, not its
    dynamics); a leg's joints, which carry the soles, are NaN."""
    robot = load_robot("talos")
    model, data = robot.full_model, robot.full_model.createData()
    rng = np.random.default_rng(5)
    q = pin.randomConfiguration(model)
    q[:7] = [
        0.1,
        -0.2,
        1.0,
        *(pin.Quaternion(pin.rpy.rpyToMatrix(*rng.uniform(-0.3, 0.3, 3))).coeffs()),
    ]
    loads = gravity_loads(robot, q[None])[0]
    pin.forwardKinematics(model, data, q)
    pin.computeJointJacobians(model, data, q)
    gravity = np.array([0.0, 0.0, -9.81])
    checked = 0
    for j in range(2, model.njoints):
        name, column = model.names[j], model.joints[j].idx_v
        if name.startswith("leg_"):
            assert np.isnan(loads[j - 2]), name
            continue
        axis = pin.getJointJacobian(model, data, j, pin.LOCAL_WORLD_ALIGNED)[3:, column]
        p = data.oMi[j].translation
        moment = sum(
            np.cross(data.oMi[b].act(model.inertias[b].lever) - p, model.inertias[b].mass * gravity)
            for b in model.subtrees[j]
        )
        expected = abs(axis @ moment) / model.effortLimit[column]
        np.testing.assert_allclose(loads[j - 2], expected, rtol=1e-9, atol=1e-12)
        checked += 1
    assert checked >= 20


def test_a_run_says_which_joints_it_asks_more_than_their_effort_of(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`wbqp run tasks/hands_out_of_reach.yaml`: the outstretched arms' gravity passes the
    shoulders' effort (arm_left_2 and arm_right_2) from 1.1-1.2 s, up to 1.1-1.3 times,
    and no other joint's; the JSON and the line under the table say so, and
    `max_gravity_load`, in the table too, is the largest of them. The stretched arms stay
    under every effort (`max_gravity_load` under 1, nothing reported)."""
    summary = tmp_path / "run.json"
    assert main(["run", str(TASKS / "hands_out_of_reach.yaml"), "--json", str(summary)]) == 0
    s = json.loads(summary.read_text())
    over = s["gravity_over_effort"]
    assert set(over) == {"arm_left_2_joint", "arm_right_2_joint"}
    for info in over.values():
        assert 1.1 < info["from_s"] < 1.2 and 1.1 < info["ratio_max"] < 1.3
    assert s["max_gravity_load"] == max(info["ratio_max"] for info in over.values())
    printed = capsys.readouterr().out.splitlines()
    lines = [row for row in printed if "over effort" in row]
    assert len(lines) == 1 and "arm_left_2_joint from 1.1" in lines[0]
    assert "arm_right_2_joint from 1.1" in lines[0]  # one line, not wrapped at 80 columns
    rows = [row for row in printed if "max gravity load / effort" in row]
    assert len(rows) == 1 and f"{s['max_gravity_load']:.2f}" in rows[0]
    assert main(["run", str(TASKS / "stretch_arms.yaml"), "--json", str(summary)]) == 0
    s = json.loads(summary.read_text())
    assert s["gravity_over_effort"] == {} and 0.5 < s["max_gravity_load"] < 1.0

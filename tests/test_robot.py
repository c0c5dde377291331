"""Robot configs: loading, nominal placement, the reduced <-> full map, and bad configs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from wbqp.cli import main
from wbqp.errors import RobotConfigError
from wbqp.robot import Robot, load_robot
from wbqp.robot_config import robots_dir
from wbqp.types import FEET

from .conftest import write_task


def test_nominal_posture_stands_flat_on_the_ground(robot: Robot) -> None:
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.q_nominal)
    mids = []
    for foot in FEET:
        placement = data.oMf[robot.limbs[foot].frame_id]
        corners = robot.soles[foot].corners(placement)
        assert np.allclose(corners[:, 2], 0.0, atol=1e-12)
        assert np.allclose(placement.rotation, np.eye(3), atol=1e-12)
        mids.append(placement.translation[:2])
    assert np.allclose(np.mean(mids, axis=0), 0.0, atol=1e-12)
    com = pin.centerOfMass(robot.model, data, robot.q_nominal)
    assert abs(com[0]) < 0.05 and abs(com[1]) < 0.01  # standing over its feet


def test_limbs_and_locked_joints(talos: Robot) -> None:
    assert talos.model.nv == 6 + 2 * 6 + 2 * 7  # torso, head and grippers locked
    assert talos.total_mass_kg == pytest.approx(90.27, abs=0.01)
    assert [len(talos.limbs[n].idx_v) for n in ("left_foot", "left_hand")] == [6, 7]


def test_full_configuration_holds_locked_joints(talos: Robot) -> None:
    q = talos.q_nominal.copy()
    q[7:] += 0.01
    full = talos.to_full(q)
    names = talos.full_joint_names
    for name in talos.locked_joints:
        j = talos.full_model.getJointId(name)
        assert full[talos.full_model.idx_qs[j]] == pytest.approx(
            talos.to_full(talos.q_nominal)[talos.full_model.idx_qs[j]]
        )
    j_red, j_full = (
        talos.model.getJointId("arm_left_3_joint"),
        talos.full_model.getJointId("arm_left_3_joint"),
    )
    assert full[talos.full_model.idx_qs[j_full]] == q[talos.model.idx_qs[j_red]]
    assert full.shape == (talos.full_model.nq,) and len(names) == talos.full_model.nq - 7
    # both models agree on the CoM and frames
    d_full, d_red = talos.full_model.createData(), talos.model.createData()
    assert np.allclose(
        pin.centerOfMass(talos.full_model, d_full, full), pin.centerOfMass(talos.model, d_red, q)
    )


def test_extra_locked_joint_is_held(talos: Robot) -> None:
    robot = load_robot("talos", ("arm_left_7_joint",))
    assert robot.model.nv == talos.model.nv - 1
    assert "arm_left_7_joint" not in robot.limbs["left_hand"].joint_names


BAD_CONFIGS = [
    (
        "end_frame: gripper_left_base_link",
        "end_frame: gripper_left_base",
        "limbs.left_hand.end_frame",
    ),
    ("arm_left_1_joint, arm_left_2", "arm_left_1_joint, leg_left_2", "limbs.left_hand.joints[1]"),
    ("arm_left_1_joint, arm_left_2", "arm_left_1_jnt, arm_left_2", "limbs.left_hand.joints[0]"),
    ("body_frame: base_link", "body_frame: base_lnk", "body_frame"),
    ("srdf_state: half_sitting", "srdf_state: sitting", "nominal.srdf_state"),
    ("urdf: talos_data/robots/talos_reduced.urdf", "urdf: talos_data/robots/none.urdf", "urdf"),
    ("urdf: talos_data/robots/talos_reduced.urdf", "urdf: talos_data/srdf/talos.srdf", "urdf"),
    ("  left_foot: {x: [-0.105, 0.105]", "  left_foot: {x: [0.105, -0.105]", "soles.left_foot"),
    ("name: talos", "name: talos\ncolour: red", ""),
]


@pytest.mark.parametrize(
    "old, new, field", BAD_CONFIGS, ids=[c[2] or "unknown key" for c in BAD_CONFIGS]
)
def test_bad_robot_config_names_the_entry(tmp_path: Path, old: str, new: str, field: str) -> None:
    text = (robots_dir() / "talos.yaml").read_text()
    assert old in text
    path = tmp_path / "bad_robot.yaml"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(RobotConfigError) as info:
        load_robot(str(path))
    message = str(info.value)
    assert str(path) in message and "\n" not in message
    if field:
        assert f": {field}: found" in message


def test_task_with_a_bad_robot_config_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = (
        (robots_dir() / "talos.yaml")
        .read_text()
        .replace("end_frame: gripper_left_base_link", "end_frame: nope")
    )
    robot = tmp_path / "robot.yaml"
    robot.write_text(text)
    task = write_task(tmp_path, f"robot: {robot}\ndt: 0.01\nphases:\n  - duration: 0.1\n")
    assert main(["run", str(task), "--quiet"]) == 2
    message = capsys.readouterr().err
    assert "limbs.left_hand.end_frame" in message and "'nope'" in message


def test_body_joints_are_moved_by_the_qp_and_held_by_fsem(tmp_path: Path) -> None:
    """talos_full: torso, head and grippers free. FSEM holds them (the paper's body); the
    QP's lowest level may move them; both keep the feet and meet the targets."""
    from wbqp.command import build_command
    from wbqp.kinematics import Kinematics
    from wbqp.run import run
    from wbqp.scenario import Scenario
    from wbqp.solvers.fsem import FsemSolver
    from wbqp.taskfile import load_task

    robot = load_robot("talos_full")
    assert robot.model.nv == 38
    task, robot = load_task(
        write_task(
            tmp_path,
            "robot: talos_full\ndt: 0.005\nphases:\n  - duration: 0.5\n    targets:\n"
            "      - {limb: left_hand, offset: [0.08, 0.0, 0.05]}\n",
        )
    )
    kin = Kinematics(robot)
    cmd = build_command(Scenario(task, robot).at(0, kin), kin, np.array([0.01, 0.0, 0.0]))
    v = FsemSolver(robot).solve(kin, cmd, task.dt).v
    body = [robot.model.idx_vs[robot.model.getJointId(j)] for j in robot.config.body_joints]
    assert np.all(v[body] == 0.0)
    assert np.abs(kin.Jcom @ v - cmd.com_velocity).max() < 1e-9
    rec = run(task, robot, "qp")
    assert rec.failures == 0

"""Walking: footsteps, the ZMP and CoM planners (Eq. 26 to rounding), swing feet, and walks
of Talos and G1 with both solvers, with and without disturbance."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from wbqp.planning.footsteps import plan_steps, step_count, walk_duration
from wbqp.planning.walk import VERTICAL_SHARE, WalkPlan, sole_centre, swing_path
from wbqp.robot import Robot
from wbqp.taskfile import WalkConfig
from wbqp.types import FEET
from wbqp.zmp import signed_margin, support_polygon

from .conftest import run_to_files, write_task

ROOT = Path(__file__).resolve().parent.parent


def start_feet(robot: Robot) -> dict[str, pin.SE3]:
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.q_nominal)
    return {foot: pin.SE3(data.oMf[robot.limbs[foot].frame_id]) for foot in FEET}


def test_footsteps_end_side_by_side_at_distance(talos: Robot) -> None:
    config = WalkConfig(distance=0.6, step_length=0.15)
    feet = start_feet(talos)
    segments, final = plan_steps(config, feet, "left_foot")  # type: ignore[arg-type]
    assert step_count(config) == 5
    swings = [s for s in segments if s.swing]
    assert [s.swing for s in swings] == [
        "right_foot",
        "left_foot",
        "right_foot",
        "left_foot",
        "right_foot",
    ]
    xs = [s.end.translation[0] for s in swings]  # type: ignore[union-attr]
    assert np.allclose(xs, [0.15, 0.30, 0.45, 0.60, 0.60])
    for foot in FEET:
        assert np.allclose(final[foot].translation, feet[foot].translation + np.array([0.6, 0, 0]))
    assert segments[-1].t0 + segments[-1].duration == pytest.approx(walk_duration(config))
    # each footprint is at most one step length ahead of the other foot
    prints = {f: feet[f].translation[0] for f in FEET}
    for s in swings:
        prints[s.swing] = s.end.translation[0]  # type: ignore[index, union-attr]
        assert abs(prints["left_foot"] - prints["right_foot"]) <= 0.15 + 1e-12


def test_com_plan_satisfies_eq26_and_zmp_stays_in_the_support_polygon(robot: Robot) -> None:
    config = WalkConfig(
        distance=0.5, step_length=0.12, single_support_time=0.6, double_support_time=0.15
    )
    feet = start_feet(robot)
    com = pin.centerOfMass(robot.model, robot.model.createData(), robot.q_nominal).copy()
    plan = WalkPlan(config, robot, feet, com, "left_foot")  # type: ignore[arg-type]
    w2 = plan.lipm.omega**2
    ts = np.linspace(0.0, plan.duration, 3001)
    worst = 0.0
    prints = dict(feet)
    for t in ts:
        c, _, a = plan.lipm.com_at(t)
        p = plan.lipm.zmp_at(t)
        worst = max(worst, float(np.max(np.abs(p - (c[:2] - a[:2] / w2)))))  # Eq. (26)
        assert c[2] == com[2]
        seg = next(s for s in reversed(plan.segments) if s.t0 <= t + 1e-12)
        for s in plan.segments:
            if s.swing and s.t0 + s.duration <= t + 1e-12:
                prints[s.swing] = s.end  # type: ignore[assignment]
        corners = np.vstack([robot.soles[f].corners(prints[f]) for f in seg.support])
        assert signed_margin(p, support_polygon(corners)) > -1e-9
    assert worst < 1e-9
    # starts at rest where the CoM is, ends at rest between the final footprints
    c0, v0, _ = plan.lipm.com_at(0.0)
    assert np.allclose(c0, com) and np.allclose(v0, 0.0, atol=1e-12)
    mid = 0.5 * (
        sole_centre(robot, "left_foot", plan.final["left_foot"])
        + sole_centre(robot, "right_foot", plan.final["right_foot"])
    )
    c_end, v_end, _ = plan.lipm.com_at(plan.duration)
    assert np.linalg.norm(c_end[:2] - mid[:2]) < 5e-3 and np.linalg.norm(v_end[:2]) < 0.02


def test_swing_foot_apex_and_touch_down_at_rest() -> None:
    start = pin.SE3(np.eye(3), np.array([0.0, 0.1, 0.0]))
    end = pin.SE3(pin.exp3(np.array([0, 0, 0.2])), np.array([0.3, 0.1, 0.0]))
    T, h = 0.7, 0.04
    zs = swing_path(start, end, np.linspace(0, T, 701), T, h)[0][:, 2]
    assert min(zs) >= 0.0 and max(zs) == pytest.approx(h, abs=1e-6)
    eps = 1e-4  # one-sided differences into the swing at lift-off and touch-down
    for tau, sign in ((0.0, 1.0), (T, -1.0)):
        p0, p1, p2 = swing_path(start, end, tau + sign * eps * np.arange(3), T, h)[0]
        assert np.linalg.norm(p1 - p0) / eps < 1e-2  # zero velocity
        assert abs(p2[2] - 2 * p1[2] + p0[2]) / eps**2 == pytest.approx(32 * h / T**2, rel=0.01)
        assert np.linalg.norm(p2[:2] - 2 * p1[:2] + p0[:2]) < 1e-15  # vertical: no x, y
    positions, rotations, _ = swing_path(start, end, np.array([T / 3, T]), T, h)
    assert np.allclose(positions[1], end.translation) and np.allclose(rotations[1], end.rotation)
    x = (1 / 3 - VERTICAL_SHARE) / (1 - 2 * VERTICAL_SHARE)  # along the geodesic: pinocchio's
    m = x**3 * (10 - 15 * x + 6 * x * x)  # exp3 of the minimum-jerk share of log3
    R = pin.exp3(m * pin.log3(end.rotation @ start.rotation.T)) @ start.rotation
    assert np.allclose(rotations[0], R, atol=1e-14)


def test_swing_foot_lifts_off_and_lands_vertically() -> None:
    """For the first and last VERTICAL_SHARE of a swing the foot moves only up or down; it
    moves horizontally only once above the floor."""
    start = pin.SE3(np.eye(3), np.array([0.0, 0.1, 0.0]))
    end = pin.SE3(pin.exp3(np.array([0, 0, 0.2])), np.array([0.3, 0.12, 0.0]))
    T, h = 0.6, 0.03
    taus = np.linspace(0.0, T, 601)
    positions, rotations, _ = swing_path(start, end, taus, T, h)
    ends = (taus <= VERTICAL_SHARE * T) | (taus >= (1 - VERTICAL_SHARE) * T)
    lift = ends & (taus < T / 2)
    assert np.allclose(positions[lift, :2], start.translation[:2], atol=1e-15)
    assert np.allclose(positions[ends & ~lift, :2], end.translation[:2], atol=1e-15)
    assert np.allclose(rotations[lift], start.rotation, atol=1e-15)
    moving = np.linalg.norm(np.diff(positions[:, :2], axis=0), axis=1) > 0
    assert np.min(positions[1:][moving, 2]) > 0.99 * 16 * 0.1**2 * 0.9**2 * h  # z at s = 0.1


def test_swing_tables_are_the_secants_of_their_poses(robot: Robot) -> None:
    """Each row's twist is the secant over the next tick of the swing's own poses: the
    position difference / dt and pinocchio's log3(R_next R^T) / dt, from a lift-off pose
    turned and tilted off the footprint (a foot that landed where it did, on a robot)."""
    config = WalkConfig(distance=0.3, step_length=0.15)
    feet = start_feet(robot)
    com = pin.centerOfMass(robot.model, robot.model.createData(), robot.q_nominal).copy()
    plan = WalkPlan(config, robot, feet, com, "left_foot")  # type: ignore[arg-type]
    dt = 0.005
    plan.tabulate(dt)
    j = next(i for i, seg in enumerate(plan.segments) if seg.swing is not None)
    seg = plan.segments[j]
    assert seg.swing is not None and seg.end is not None
    start = feet[seg.swing]
    lift_off = pin.SE3(pin.exp3(np.array([0.02, -0.01, 0.15])) @ start.rotation, start.translation)
    table = plan.swing_table(j, lift_off)
    taus = (table.first + np.arange(len(table.twists) + 1)) * dt - seg.t0
    positions, rotations, _ = swing_path(lift_off, seg.end, taus, seg.duration, config.step_height)
    assert np.allclose(table.positions, positions[:-1]) and np.allclose(
        table.rotations, rotations[:-1]
    )
    for k, twist in enumerate(table.twists):
        assert np.allclose(twist[:3], (positions[k + 1] - positions[k]) / dt, atol=1e-12)
        w = pin.log3(rotations[k + 1] @ rotations[k].T) / dt
        assert np.allclose(twist[3:], w, atol=1e-9)
    assert np.abs(table.twists[:, 3:]).max() > 0.1  # the turn is there to be checked


def walk_yaml(distance: float, step: float, height: float, ss: float, ds: float) -> str:
    return (
        f"distance: {distance}\n      step_length: {step}\n      step_height: {height}\n"
        f"      single_support_time: {ss}\n      double_support_time: {ds}"
    )


WALKS = {
    "talos_backwards": ("talos", walk_yaml(-0.3, 0.1, 0.03, 0.8, 0.2), None),
    "talos_disturbed": (
        "talos",
        walk_yaml(0.45, 0.15, 0.05, 0.7, 0.15),
        "{amplitude: 0.015, rate: 0.08, seed: 11}",
    ),
    "g1_short_steps": ("g1", walk_yaml(0.3, 0.08, 0.025, 0.5, 0.1), None),
    "g1_disturbed": (
        "g1",
        walk_yaml(0.24, 0.12, 0.03, 0.6, 0.12),
        "{amplitude: 0.01, rate: 0.05, seed: 5}",
    ),
}


@pytest.mark.parametrize("solver", ["qp", "fsem"])
@pytest.mark.parametrize("name", list(WALKS))
def test_walks(tmp_path: Path, name: str, solver: str) -> None:
    robot, walk, disturbance = WALKS[name]
    text = f"name: {name}\nrobot: {robot}\ndt: 0.005\n"
    if disturbance:
        text += f"disturbance: {disturbance}\n"
    text += f"phases:\n  - walk:\n      {walk}\n"
    npz, js = tmp_path / "w.npz", tmp_path / "w.json"
    assert run_to_files(write_task(tmp_path, text), npz, js, "--solver", solver) == 0
    s = json.loads(js.read_text())
    d = np.load(npz)
    distance = float(walk.split()[1])
    start, end = d["limb_pos"][0], d["limb_pos"][-1]
    for i in range(2):  # both feet end within 5 mm of start + distance, along the heading
        assert np.linalg.norm(end[i] - (start[i] + [distance, 0, 0])) < 5e-3
    q = d["q"]
    R0 = pin.XYZQUATToSE3(q[0, :7]).rotation
    R1 = pin.XYZQUATToSE3(q[-1, :7]).rotation
    assert np.linalg.norm(pin.log3(R1 @ R0.T)) < 1e-3  # orientation kept
    assert d["limb_pos"][:, :2, 2].min() > -1e-6  # no foot below the ground
    assert s["min_zmp_margin_m"] >= -2e-3  # multibody ZMP inside the support polygon
    assert s["max_support_drift_m"] < 1e-6
    assert s["failures"] == 0
    if solver == "qp":
        assert s["max_joint_limit_violation_rad"] <= 1e-7
    if disturbance:  # the bound of (38) covers eps; the multibody robot is not model (27)
        assert s["iss_bound"]["e_c_m"] > 0 and np.abs(d["eps"]).max() > 0

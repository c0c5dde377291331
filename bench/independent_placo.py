"""An independent check of `wbqp bench`'s qp / placo ratio on Talos stretching its arms.

Two separate processes, run one after the other on this machine:
  1. this file's own placo loop, written against placo's API alone (no wbqp import): Talos
     (talos_reduced, torso, head and grippers masked) starts in the SRDF's half_sitting pose,
     both feet hard, CoM and trunk orientation soft (1e3), a posture task (1e-6), joint and
     velocity limits on, dt 5 ms; the hands move 0.3 m forward and 0.1 m up over 2 s (a
     minimum-jerk path), then hold for 1 s. Per tick: targets set, `solve(True)`,
     `update_kinematics()`: the figure of NOTES (about 45 us here);
  2. `wbqp run tasks/stretch_arms.yaml --solver qp --json`, the same motion, whose
     `tick_us_median` is the run loop's own timing.

    python bench/independent_placo.py [--repeats 3]

prints both medians and their ratio. The placo loop's foot drift is printed too, as a check
that it did the task.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import placo

ROOT = Path(__file__).resolve().parent.parent
SHARE = Path(
    str(importlib.metadata.distribution("example-robot-data").locate_file("cmeel.prefix/share"))
)
TALOS = SHARE / "example-robot-data" / "robots" / "talos_data"
MASKED: tuple[str, ...] = ("torso_1_joint", "torso_2_joint", "head_1_joint", "head_2_joint")
MASKED += ("gripper_left_joint", "gripper_right_joint")
HANDS = ("gripper_left_base_link", "gripper_right_base_link")
FEET = ("left_sole_link", "right_sole_link")
DT, MOVE_S, HOLD_S = 0.005, 2.0, 1.0
OFFSET = np.array([0.3, 0.0, 0.1])  # [m]


def half_sitting(wrapper: placo.RobotWrapper) -> None:
    """Set the SRDF's half_sitting joint values (pinocchio reads the SRDF)."""
    model = pin.buildModelFromUrdf(str(TALOS / "robots" / "talos_reduced.urdf"))
    pin.loadReferenceConfigurations(model, str(TALOS / "srdf" / "talos.srdf"), False)
    q = model.referenceConfigurations["half_sitting"]
    for j in range(1, model.njoints):
        wrapper.set_joint(model.names[j], float(q[model.joints[j].idx_q]))


def placo_ticks() -> tuple[np.ndarray, float]:
    """Tick times [s] of the placo loop, and the largest foot drift [m]."""
    os.environ.setdefault("ROS_PACKAGE_PATH", str(SHARE))
    wrapper = placo.RobotWrapper(
        str(TALOS / "robots" / "talos_reduced.urdf"), placo.Flags.ignore_collisions
    )
    half_sitting(wrapper)
    wrapper.update_kinematics()
    solver = placo.KinematicsSolver(wrapper)
    solver.enable_joint_limits(True)
    solver.enable_velocity_limits(True)
    solver.dt = DT
    for joint in MASKED:
        solver.mask_dof(joint)
    feet = {f: wrapper.get_T_world_frame(f) for f in FEET}
    for f, T in feet.items():
        solver.add_frame_task(f, T).configure(f, "hard", 1.0)
    start = {h: wrapper.get_T_world_frame(h) for h in HANDS}
    hands = {h: solver.add_frame_task(h, T) for h, T in start.items()}
    for h, task in hands.items():
        task.configure(h, "soft", 1.0)
    com = solver.add_com_task(wrapper.com_world())
    com.configure("com", "soft", 1e3)
    trunk = solver.add_orientation_task("base_link", wrapper.get_T_world_frame("base_link")[:3, :3])
    trunk.configure("trunk", "soft", 1e3)
    posture = solver.add_joints_task()
    posture.set_joints({n: wrapper.get_joint(n) for n in wrapper.joint_names()})
    posture.configure("posture", "soft", 1e-6)
    n = round((MOVE_S + HOLD_S) / DT)
    times, drift = np.zeros(n), 0.0
    for k in range(n):
        s = min((k + 1) * DT / MOVE_S, 1.0)
        blend = 10 * s**3 - 15 * s**4 + 6 * s**5  # minimum jerk
        begin = time.perf_counter()
        for h, task in hands.items():
            T = start[h].copy()
            T[:3, 3] += blend * OFFSET
            task.T_world_frame = T
        solver.solve(True)
        wrapper.update_kinematics()
        times[k] = time.perf_counter() - begin
        for f, T in feet.items():
            drift = max(
                drift, float(np.linalg.norm(wrapper.get_T_world_frame(f)[:3, 3] - T[:3, 3]))
            )
    return times, drift


def wbqp_median_us() -> float:
    """`wbqp run tasks/stretch_arms.yaml --solver qp`'s tick_us_median, in its own process."""
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "run.json"
        subprocess.run(
            [
                sys.executable,
                "-m",
                "wbqp.cli",
                "run",
                str(ROOT / "tasks" / "stretch_arms.yaml"),
                "--solver",
                "qp",
                "--json",
                str(out),
            ],
            check=True,
            stdout=subprocess.DEVNULL,
        )
        return float(json.loads(out.read_text())["tick_us_median"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="best of this many runs each")
    repeats = parser.parse_args().repeats
    placo_us, drift = [], 0.0
    for _ in range(repeats):
        times, d = placo_ticks()
        placo_us.append(float(np.median(times[20:]) * 1e6))
        drift = max(drift, d)
    wbqp_us = [wbqp_median_us() for _ in range(repeats)]
    p, w = min(placo_us), min(wbqp_us)
    print(f"placo script: {p:.1f} us median per tick (foot drift {drift:.1e} m)")
    print(f"wbqp run --solver qp: {w:.1f} us median per tick")
    print(f"qp / placo: {w / p:.2f}")


if __name__ == "__main__":
    main()

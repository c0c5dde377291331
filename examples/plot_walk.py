"""Walk Talos 0.6 m and plot, seen from above, the footprints, the ZMP and its reference.

python examples/plot_walk.py [TASK.yaml] [--solver qp|fsem] [--out walk_top.png]

Written on the public API: a `Controller.step` loop over the task file, the multibody ZMP
each step fed to Eq. (30) (`step.zmp`), and the footprints the walk planned
(`step.references`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import wbqp

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("task", nargs="?", default=str(ROOT / "tasks" / "walk.yaml"))
    parser.add_argument("--solver", default="qp", choices=["qp", "fsem"])
    parser.add_argument("--out", default="walk_top.png")
    args = parser.parse_args()

    ctl = wbqp.Controller.from_task(args.task, solver=args.solver)
    robot = ctl.robot
    q = ctl.q0.copy()
    com, zmp, zmp_ref, prints = [], [], [], {}
    for _ in range(ctl.n_ticks or 0):
        step = ctl.step(q)
        com.append(ctl.kin.c[:2].copy())
        zmp.append(step.zmp)  # the ZMP of the tick before, as Eq. (30) received it
        zmp_ref.append(step.zmp_ref)
        for foot in step.references.support:  # every placement a foot was held at
            placement = step.references.poses[foot].placement
            prints[(foot, *np.round(placement.translation, 4))] = (foot, placement)
        q = step.q_next
    fig, ax = plt.subplots(figsize=(10, 4.5))
    for foot, placement in prints.values():
        corners = robot.soles[foot].corners(placement)
        ax.fill(corners[:, 0], corners[:, 1], fc="0.9", ec="0.4", lw=0.8)
    ax.plot(*np.array(zmp_ref).T, "k--", lw=1, label="ZMP reference p_d (planner)")
    ax.plot(*np.array(zmp[1:]).T, color="tab:red", lw=1.2, label="multibody ZMP p")
    ax.plot(*np.array(com).T, color="tab:blue", lw=1.5, label="CoM c")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{Path(args.task).stem} ({robot.name}, {args.solver}): feet, ZMP, CoM from above")
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out, dpi=100)
    error = np.max(np.linalg.norm(np.array(zmp[1:]) - np.array(zmp_ref[:-1]), axis=1))
    print(f"wrote {args.out}; {len(prints)} footholds; largest |p - p_d| {error * 1e3:.1f} mm")


if __name__ == "__main__":
    main()

"""Walk Talos 0.6 m and plot, seen from above, the footprints, the ZMP and its reference.

python examples/plot_walk.py [TASK.yaml] [--solver qp|fsem] [--out walk_top.png]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pinocchio as pin

from wbqp.planning.walk import sole_centre
from wbqp.record import Measures
from wbqp.run import run
from wbqp.taskfile import load_task
from wbqp.types import FEET

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("task", nargs="?", default=str(ROOT / "tasks" / "walk.yaml"))
    parser.add_argument("--solver", default="qp", choices=["qp", "fsem"])
    parser.add_argument("--out", default="walk_top.png")
    args = parser.parse_args()

    task, robot = load_task(args.task)
    rec = run(task, robot, args.solver)
    m = Measures(rec)
    fig, ax = plt.subplots(figsize=(10, 4.5))
    for plan in rec.scenario.walks:  # the planned footprints
        for foot, placement in plan.footprints():
            corners = robot.soles[foot].corners(placement)
            ax.fill(corners[:, 0], corners[:, 1], fc="0.9", ec="0.4", lw=0.8)
            centre = sole_centre(robot, foot, placement)
            ax.plot(*centre[:2], "+", color="0.4")
    for i, foot in enumerate(FEET):  # where the feet start
        corners = robot.soles[foot].corners(pin.SE3(m.limb_rot[0, i], m.limb_pos[0, i]))
        ax.fill(corners[:, 0], corners[:, 1], fc="0.8", ec="0.2", lw=1.0)
    ax.plot(rec.zmp_ref[:, 0], rec.zmp_ref[:, 1], "k--", lw=1, label="ZMP reference p_d (planner)")
    ax.plot(m.zmp[:, 0], m.zmp[:, 1], color="tab:red", lw=1.2, label="multibody ZMP p")
    ax.plot(m.com[:, 0], m.com[:, 1], color="tab:blue", lw=1.5, label="CoM c")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{task.name} ({robot.name}, {args.solver}): footprints, ZMP and CoM from above")
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out, dpi=100)
    margin = float(np.min(m.margin))
    print(f"wrote {args.out}; smallest ZMP margin {margin * 1e3:.1f} mm")


if __name__ == "__main__":
    main()

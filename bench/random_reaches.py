"""Out-of-reach hand targets no code was tuned on: Talos (or G1) in double support, both
hands sent to offsets drawn at random (Talos: left in [0.35, 0.7] x [-0.1, 0.35] x
[0.1, 0.45] m, right the same with y in [-0.35, 0.1]; G1, whose hand reaches 0.45 m from
its shoulder to Talos's 0.78: 0.6 of those; a draw the task file's reach check refuses is
drawn again), every second task with limits.acceleration 20 and braking 2 rad/s^2 (with
`--smooth`, also limits.jerk 2000 rad/s^3 and one pass of the dynamics filter). Per
task: the ticks where a bound binds, the cascade's ticks and the failures (both should be
0), each tick's best of `--runs` QP runs after the warm-up (`wbqp.bench.each_tick_best`):
median, p99, p99 / median and max [us], and the first run's largest distance of the
multibody ZMP from p_d [mm]: over the run (`max_zmp_error_m`), and before its final sample,
where the ZMP meter takes the robot to keep its last velocity (docs/run-output.md), so
that its acceleration there is zero.

    python bench/random_reaches.py [--robot talos] [--seed 2] [--tasks 24] [--runs 7]
                                   [--keep DIR] [--smooth]

`--keep DIR` writes the task files there (to time one again, e.g. beside another checkout).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from wbqp.bench import each_tick_best, reach_task, run_timed
from wbqp.errors import TaskFileError
from wbqp.record import Measures, RunRecord, summary
from wbqp.taskfile import load_task

LEFT = (np.array([0.35, -0.1, 0.1]), np.array([0.7, 0.35, 0.45]))  # [m], from the hand
RIGHT = (np.array([0.35, -0.35, 0.1]), np.array([0.7, 0.1, 0.45]))
SCALE = {"talos": 1.0, "g1": 0.6}  # the boxes for each robot, by its arm's length


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robot", choices=sorted(SCALE), default="talos")
    parser.add_argument("--seed", type=int, default=2)
    parser.add_argument("--tasks", type=int, default=24)
    parser.add_argument("--runs", type=int, default=7, help="runs of each task, each tick's best")
    parser.add_argument("--keep", type=Path, help="a folder for the task files")
    parser.add_argument("--smooth", action="store_true", help="jerk limits and the filter too")
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    folder = args.keep or Path(tempfile.mkdtemp(prefix="wbqp-reaches-"))
    folder.mkdir(parents=True, exist_ok=True)
    print(
        "| task | acceleration limits | offsets [m] | bound ticks | cascade | failures |"
        " median | p99 | p99 / median | max | ZMP from p_d [mm] | before the final sample |"
    )
    scale = SCALE[args.robot]
    k = 0
    while k < args.tasks:
        left, right = scale * rng.uniform(*LEFT), scale * rng.uniform(*RIGHT)
        limited = k % 2 == 1
        path = folder / f"reach_{k}.yaml"
        path.write_text(reach_task(f"reach_{k}", left, right, limited, args.robot, args.smooth))
        try:
            task, robot = load_task(path)
        except TaskFileError:  # out of the arm's reach altogether: drawn again
            continue
        runs = [run_timed(task, robot, "qp") for _ in range(args.runs)]
        best = each_tick_best(runs)
        if best is None:  # the runs held different bounds: not the same ticks
            raise SystemExit(f"{path}: the runs differ")
        ticks = best["all"]
        median, p99 = ticks["tick_us_median"], ticks["tick_us_p99"]
        zmp, zmp_before = zmp_errors_mm(runs[0])
        print(
            f"| reach_{k} | {'yes' if limited else 'no'} | {np.round(left, 2).tolist()}, "
            f"{np.round(right, 2).tolist()} | {best['bounds_active']['ticks']} | "
            f"{sum(r.cascade_ticks for r in runs)} | {sum(r.failures for r in runs)} | "
            f"{median:.1f} | {p99:.1f} | {p99 / median:.2f} | {ticks['tick_us_max']:.1f} | "
            f"{zmp:.1f} | {zmp_before:.1f} |",
            flush=True,
        )
        k += 1


def zmp_errors_mm(rec: RunRecord) -> tuple[float, float]:
    """A run's largest distance of the multibody ZMP from p_d [mm], over the run and before
    its final sample."""
    m = Measures(rec)
    before = np.linalg.norm(m.zmp[:-1] - rec.zmp_ref[:-1], axis=1)
    return 1e3 * float(summary(rec, m)["max_zmp_error_m"]), 1e3 * float(np.max(before))


if __name__ == "__main__":
    main()

"""A control loop of your own, closed on a ZMP measured outside wbqp.

python examples/measured_zmp_loop.py [TASK.yaml] [--bias 0.01]

Here the "sensor" is the multibody ZMP of the configurations (what `wbqp run` estimates)
plus a constant bias b along x, as a miscalibrated force plate would give. At rest Eq. (30)
settles where k_c e_c = k_p e_p with e_p = e_c - b: e_c = -k_p b / (k_c - k_p) and
e_p = -k_c b / (k_c - k_p), -2 mm and -12 mm for b = 1 cm, k_p = 1, k_c = 6: the loop
acts on what it measures. Replace the sensor by a robot's or a simulator's reading.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import wbqp
from wbqp.zmp import ZmpMeter

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("task", nargs="?", default=str(ROOT / "tasks" / "stretch_arms.yaml"))
    parser.add_argument("--bias", type=float, default=0.01, help="sensor bias along x [m]")
    args = parser.parse_args()

    ctl = wbqp.Controller.from_task(args.task, solver="qp")
    meter = ZmpMeter(ctl.robot, ctl.dt)
    qs = [ctl.q0.copy()]
    q = ctl.q0.copy()
    errors = []
    for k in range(ctl.n_ticks):
        zmp = None
        if k >= 2:  # the multibody ZMP of the last three configurations, plus the bias
            p, _ = meter.at(qs[-3], qs[-2], qs[-1])
            zmp = p + np.array([args.bias, 0.0])
        step = ctl.step(q, zmp=zmp)
        if zmp is not None:
            errors.append(step.zmp_ref - zmp)
        q = step.q_next
        qs.append(q.copy())
    e = np.array(errors)
    print(
        f"{ctl.n_ticks} ticks of {ctl.dt} s; measured ZMP error at the end: "
        f"{e[-1, 0] * 1e3:+.2f} mm in x, {e[-1, 1] * 1e3:+.2f} mm in y "
        f"(largest {np.abs(e).max() * 1e3:.2f} mm)"
    )


if __name__ == "__main__":
    main()

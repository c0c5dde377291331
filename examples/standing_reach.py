"""A standing reach written in code: task objects, priorities and limits, no task file.

python examples/standing_reach.py [--reach 0.6]

Talos reaches forward with its left hand while both feet, the CoM and the body hold. With
`--reach` beyond the arm (0.6 m), the hand's task (priority 3) gives way and the CoM
(priority 1) holds; `--hand-first` puts the hand above the CoM, and the CoM gives way.
"""

from __future__ import annotations

import argparse

import numpy as np

import wbqp


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reach", type=float, default=0.2, help="forward [m], 0.1 m up")
    parser.add_argument("--hand-first", action="store_true", help="the hand above the CoM")
    args = parser.parse_args()

    robot = wbqp.load_robot("talos")
    hand = wbqp.FrameTask("left_hand", priority=0 if args.hand_first else 3)
    com = wbqp.ComTask(priority=1)
    tasks = [
        wbqp.ContactTask("left_foot"),
        wbqp.ContactTask("right_foot"),
        com,
        wbqp.BodyOrientationTask(priority=1),
        hand,
        wbqp.JointHoldTask("right_hand"),
        wbqp.PostureTask(gain=1.0),
    ]
    ctl = wbqp.Controller.from_tasks(robot, tasks, dt=0.005)
    q = ctl.q0.copy()
    refs = ctl.references(q)
    start, com_start = refs.poses["left_hand"].placement.translation.copy(), refs.com.copy()
    goal = start + np.array([args.reach, 0.0, 0.1])
    for k in range(600):
        s = min(k / 400, 1.0)
        hand.set_target(start + (s**3 * (10 - 15 * s + 6 * s * s)) * (goal - start))
        step = ctl.step(q)
        q = step.q_next
    kin = ctl.kin
    print(
        f"hand {np.linalg.norm(kin.placement('left_hand').translation - goal) * 1e3:.1f} mm "
        f"from its goal; CoM {np.linalg.norm(kin.c[:2] - com_start[:2]) * 1e3:.1f} mm from "
        f"where it started; unmet: {sorted(step.unmet)}"
    )


if __name__ == "__main__":
    main()

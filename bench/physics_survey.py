"""The figures of docs/physics.md: every shipped task on MuJoCo, closed and open loop; a
steady 40 N side push on the stretch arms, open loop, closed loop, and closed loop with the
lean (controller.lean_time 0.5 s), with the CoP's RMS error over the whole run, while the
push lasts and over its last second; the largest 0.1 s side push survived (bisection to 10 N).

    python bench/physics_survey.py [--json FILE] [--tasks tasks/walk.yaml ...]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from wbqp.sim.loop import Push, simulate
from wbqp.sim.record import SimMeasures, SimRecord, sim_summary
from wbqp.taskfile import load_task

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = sorted((ROOT / "tasks").glob("*.yaml"))
STEADY = "0,40@{at}:2.0"  # a steady 40 N push along +y for 2 s
PUSH_TASK = ROOT / "tasks" / "stretch_arms.yaml"


def one(path: Path, closed: bool, pushes: list[Push]) -> dict[str, Any]:
    task, robot = load_task(path)
    rec = simulate(task, robot, "qp", closed, pushes)
    s = sim_summary(rec, SimMeasures(rec))
    if pushes:  # the CoP's RMS error while the first push lasts, and over its last second
        push = pushes[0]
        end = push.at_s + push.duration_s
        s["push_cop_error_rms_m"] = rms_error(rec, push.at_s, end)
        s["steady_cop_error_rms_m"] = rms_error(rec, end - 1.0, end)
    return s


def rms_error(rec: SimRecord, begin: float, end: float) -> float:
    """The CoP's RMS distance to p_d over the ticks in [begin, end) [m]."""
    window = (rec.t >= begin) & (rec.t < end)
    error = np.linalg.norm(rec.cop[window] - rec.zmp_ref[window], axis=1)
    return float(np.sqrt(np.mean(error**2)))


def with_lean(path: Path, folder: Path, lean_time: float) -> Path:
    """A copy of the task file whose controller has the lean."""
    text = path.read_text().replace("controller: {", f"controller: {{lean_time: {lean_time}, ")
    copy = folder / path.name
    copy.write_text(text)
    return copy


def line(name: str, s: dict[str, Any]) -> str:
    def mm(key: str) -> str:
        return "-" if s[key] is None else f"{1e3 * s[key]:.1f}"

    fell = f"fell at {s['fall_time_s']:.2f} s" if s["fell"] else "stands"
    return (
        f"| {name} | {'closed' if s['closed_loop'] else 'open'} | {fell} | "
        f"{mm('cop_ref_error_rms_m')} | {mm('cop_ref_error_max_m')} | "
        f"{mm('min_cop_margin_m')} | {mm('foot_slip_max_m')} | "
        f"{s['torque_saturation_ratio']:.3f} | {s['controller_us_median']:.0f} | "
        f"{s['physics_us_median']:.0f} |"
    )


def largest_push(closed: bool) -> float:
    """The largest 0.1 s push along +y at 1 s survived on the stretch arms [N], to 10 N."""
    low, high = 0.0, 2000.0
    while high - low > 10.0:
        force = 0.5 * (low + high)
        s = one(PUSH_TASK, closed, [Push((0.0, force), 1.0, 0.1)])
        low, high = (force, high) if not s["fell"] else (low, force)
    return low


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path)
    parser.add_argument("--tasks", nargs="*", type=Path, default=SHIPPED)
    args = parser.parse_args()
    results: dict[str, Any] = {"tasks": {}, "steady_push": {}, "largest_push_n": {}}
    print("| task | loop | result | CoP-p_d RMS [mm] | max [mm] | min margin [mm] | slip [mm] "
          "| saturation | controller [us] | physics [us] |")  # fmt: skip
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for path in args.tasks:
        for closed in (True, False):
            s = one(path, closed, [])
            results["tasks"][f"{path.stem} {'closed' if closed else 'open'}"] = s
            print(line(path.stem, s), flush=True)
    with tempfile.TemporaryDirectory() as folder:
        leaning = with_lean(PUSH_TASK, Path(folder), 0.5)
        steady = [Push.parse(STEADY.format(at=0.5))]
        for name, path, closed in (
            ("closed", PUSH_TASK, True),
            ("closed, lean 0.5 s", leaning, True),
            ("open", PUSH_TASK, False),
        ):
            s = one(path, closed, steady)
            results["steady_push"][name] = s
            print(line(f"{PUSH_TASK.stem} + 40 N for 2 s ({name})", s), flush=True)
            print(
                f"  RMS while the push lasts: {1e3 * s['push_cop_error_rms_m']:.1f} mm, "
                f"over its last second: {1e3 * s['steady_cop_error_rms_m']:.1f} mm"
            )
    for closed in (True, False):
        force = largest_push(closed)
        results["largest_push_n"]["closed" if closed else "open"] = force
        print(f"largest 0.1 s side push survived, {'closed' if closed else 'open'} loop: "
              f"{force:.0f} N", flush=True)  # fmt: skip
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

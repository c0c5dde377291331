"""The kernel table of docs/performance.md: `bounded_hierarchy` alone on the ticks of
tasks/hands_out_of_reach.yaml and tasks/deep_squat.yaml where bounds bind (and the hands
task with limits.acceleration 20, limits.braking 2), each tick warm-started from the one
before as in the compiled tick, the best of seven passes per tick, in us.

    python bench/active_set_kernel.py
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from wbqp.bench import BoundProblem, bound_ticks
from wbqp.solvers.active_set import bounded_hierarchy

ROOT = Path(__file__).resolve().parent.parent
SOLVE: Any = bounded_hierarchy  # (numba's dispatcher, untyped)


def kernel_us(problems: list[BoundProblem], passes: int = 7) -> np.ndarray:
    """Each tick's best time over `passes` warm-started passes [us]."""
    cold = np.zeros(0, dtype=np.int64)
    SOLVE(*problems[0], cold)  # compiled before timing
    times = np.zeros((passes, len(problems)))
    for k in range(passes):
        warm = cold
        for j, problem in enumerate(problems):
            start = time.perf_counter()
            warm = SOLVE(*problem, warm)[1]
            times[k, j] = time.perf_counter() - start
    return np.asarray(times.min(axis=0) * 1e6)


def main() -> None:
    hands, squat = ROOT / "tasks" / "hands_out_of_reach.yaml", ROOT / "tasks" / "deep_squat.yaml"
    cases = {
        "hands out of reach": bound_ticks(hands),
        "deep squat": bound_ticks(squat),
        "hands, acceleration 20, braking 2": bound_ticks(hands, 20.0, 2.0),
    }
    print("| ticks | median | p90 | p95 | p99 | max |")
    for name, problems in cases.items():
        figures = np.percentile(kernel_us(problems), [50, 90, 95, 99, 100])
        print(f"| {name} ({len(problems)}) | " + " | ".join(f"{v:.1f}" for v in figures) + " |")


if __name__ == "__main__":
    main()

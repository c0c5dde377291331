"""The kernel tables of docs/performance-log.md: `bounded_hierarchy` alone on the ticks of
tasks/hands_out_of_reach.yaml and tasks/deep_squat.yaml (and the hands task with
limits.acceleration 20, limits.braking 2): the compiled tick's calls (`wbqp.bench.bound_ticks`),
each from its own warm start, in their order; the best of seven passes per call, in us.

    python bench/active_set_kernel.py
    python bench/active_set_kernel.py --against ../old  # another checkout, interleaved

`--against DIR` times DIR's wbqp/solvers/active_set.py beside this one in the same process
(e.g. `git worktree add ../old HEAD~1`), passes interleaved: this VM's speed moves by up to
2x between runs, so compare within one. Each search starts from its own warm starts: a
call whose recorded warm start is the trail of the call before (as the compiled tick
chains them) starts from the trail that search left, so that a search whose Ws differ is
not timed from another's (`in_order`, `chains`). (A checkout whose `bounded_hierarchy`
takes no `was_damped` is called without it.)
"""

from __future__ import annotations

import argparse
import importlib.util
import inspect
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

import wbqp.solvers.active_set
from wbqp.bench import BoundTick, bound_ticks

ROOT = Path(__file__).resolve().parent.parent
PASSES = 7


def load(checkout: Path) -> ModuleType:
    """The active set of another checkout (its kernels from this one's wbqp.kernels)."""
    path = checkout / "wbqp" / "solvers" / "active_set.py"
    spec = importlib.util.spec_from_file_location("active_set_against", path)
    if spec is None or spec.loader is None:
        raise SystemExit(f"no active set at {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # (else numba's cache of it names a module '<dynamic>',
    spec.loader.exec_module(module)  # which a second run cannot load)
    return module


def in_order(
    module: ModuleType, calls: list[BoundTick], chained: list[bool] | None = None
) -> Iterator[tuple[float, bool, Any]]:
    """Each call run in order, from its warm start, and where the module takes it,
    `was_damped` as the compiled tick passes it: whether the call before was damped, where
    this one's warm start is that call's trail (the tick after it). Yields its time [s],
    that `was_damped` and `bounded_hierarchy`'s result. `chained` (`chains`): which calls'
    warm starts are the trail the call before left; those start from the module's own
    trail instead, and the others from the recorded one in the module's rows (its last row
    in each: a cold start's rows are all the same), so that another search is timed from
    its own warm starts."""
    solve: Any = module.bounded_hierarchy  # (numba's dispatcher, untyped)
    told = "was_damped" in inspect.signature(solve.py_func).parameters
    left, damped = np.zeros((0, 0), dtype=np.int64), False
    for j, (problem, warm) in enumerate(calls):
        if chained is not None:
            rows = module.stages(len(problem[2]))
            warm = left if chained[j] else np.repeat(warm[-1:], rows if len(warm) else 0, axis=0)
        after = damped and np.array_equal(warm, left)
        arguments = (*problem, warm, False, after) if told else (*problem, warm)
        start = time.perf_counter()
        result = solve(*arguments)
        seconds = time.perf_counter() - start
        yield seconds, after, result
        left, damped = result[1], result[3]


def chains(calls: list[BoundTick]) -> list[bool]:
    """For each call, whether its recorded warm start is the trail that this checkout's
    search left on the call before (`in_order`'s `chained`)."""
    marks, left = [], np.zeros((0, 0), dtype=np.int64)
    solved = in_order(wbqp.solvers.active_set, calls)
    for (_, warm), (_, _, result) in zip(calls, solved, strict=True):
        marks.append(len(warm) > 0 and np.array_equal(warm, left))
        left = result[1]
    return marks


def one_pass(
    module: ModuleType, calls: list[BoundTick], chained: list[bool] | None = None
) -> np.ndarray:
    """Each call's time [s], in order (`in_order`)."""
    return np.array([seconds for seconds, _, _ in in_order(module, calls, chained)])


def kernel_us(modules: list[ModuleType], calls: list[BoundTick]) -> list[np.ndarray]:
    """Each module's best time per call over PASSES passes [us], the modules' passes
    interleaved, each module from its own warm starts (`chains`)."""
    chained = chains(calls)
    for module in modules:
        one_pass(module, calls[:1], chained[:1])  # compiled before timing, in the form timed
    times = np.full((len(modules), len(calls)), np.inf)
    for _ in range(PASSES):
        for i, module in enumerate(modules):
            times[i] = np.minimum(times[i], one_pass(module, calls, chained))
    return [row * 1e6 for row in times]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--against", type=Path, help="another checkout of wbqp, timed beside")
    args = parser.parse_args()
    modules = [wbqp.solvers.active_set]
    names = ["this checkout"]
    if args.against:
        modules.append(load(args.against))
        names.append(str(args.against))
    hands, squat = ROOT / "tasks" / "hands_out_of_reach.yaml", ROOT / "tasks" / "deep_squat.yaml"
    cases = {
        "hands out of reach": bound_ticks(hands),
        "deep squat": bound_ticks(squat),
        "hands, acceleration 20, braking 2": bound_ticks(hands, 20.0, 2.0),
    }
    print("| ticks | kernel | median | p90 | p95 | p99 | max |")
    for name, calls in cases.items():
        for label, us in zip(names, kernel_us(modules, calls), strict=True):
            figures = np.percentile(us, [50, 90, 95, 99, 100])
            row = " | ".join(f"{v:.1f}" for v in figures)
            print(f"| {name} ({len(calls)}) | {label} | {row} |")


if __name__ == "__main__":
    main()

"""What numba's atomic reference counts cost a task's QP ticks: each tick's best of `--runs`
runs (`wbqp.bench.each_tick_best`, after one run to warm up), in child processes,
alternately with the counts atomic (numba's default) and not, `--rounds` times. Prints, per
child, the median and p99 of the ticks after the warm-up, p99 / median, and the medians of
the bounds-free and bounds-active ticks [us].

The non-atomic counts are numba's own switch for this measurement
(`numba.core.runtime.nrtdynmod._disable_atomicity`), whose decrement in numba 0.68 returns
the count before it, so that no array is ever freed (the run then slows down twice over):
this script defines the two functions with the count after. numba compiles them in each
process, so the kernels' cache serves both. Measurement only: a process whose threads
share arrays needs the atomic counts.

    python bench/atomic_refcounts.py [--task FILE] [--runs 5] [--rounds 2]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def non_atomic() -> None:
    """numba's reference counts without atomics, set before anything is compiled."""
    from llvmlite import ir
    from numba.core.runtime import nrtdynmod

    word = nrtdynmod._word_type

    def inc_dec(module: ir.Module, op: str, ordering: str) -> ir.Function:
        fn = ir.Function(module, ir.FunctionType(word, [word.as_pointer()]), f"nrt_atomic_{op}")
        builder = ir.IRBuilder(fn.append_basic_block())
        count = getattr(builder, op)(builder.load(fn.args[0]), ir.Constant(word, 1))
        builder.store(count, fn.args[0])
        builder.ret(count)  # the count after, as the atomic version returns
        return fn

    nrtdynmod._define_atomic_inc_dec = inc_dec


def child(task_path: Path, runs: int) -> dict[str, float]:
    """The figures of one child (the module docstring's), from `each_tick_best`."""
    from wbqp.bench import each_tick_best, run_timed
    from wbqp.taskfile import load_task

    task, robot = load_task(task_path)
    run_timed(task, robot, "qp")
    parts = each_tick_best([run_timed(task, robot, "qp") for _ in range(runs)])
    if parts is None:
        raise SystemExit(f"{task_path}: the runs differ")
    median, p99 = float(parts["all"]["tick_us_median"]), float(parts["all"]["tick_us_p99"])
    return {
        "median": median,
        "p99": p99,
        "ratio": p99 / median,
        "free": float(parts["bounds_free"].get("tick_us_median", float("nan"))),
        "active": float(parts["bounds_active"].get("tick_us_median", float("nan"))),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", type=Path, default=ROOT / "tasks" / "hands_out_of_reach.yaml")
    parser.add_argument("--runs", type=int, default=5, help="timed runs, each tick's best")
    parser.add_argument("--rounds", type=int, default=2, help="pairs of children")
    parser.add_argument("--child", choices=("atomic", "non-atomic"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        if args.child == "non-atomic":
            non_atomic()
        print(json.dumps(child(args.task, args.runs)))
        return
    print(f"{args.task.name}, each tick's best of {args.runs} runs [us]")
    print(f"{'counts':>10}  {'median':>6}  {'p99':>6}  {'ratio':>5}  {'free':>6}  {'active':>6}")
    for _ in range(args.rounds):
        for mode in ("atomic", "non-atomic"):
            command = [sys.executable, __file__, "--task", str(args.task), "--runs", str(args.runs)]
            out = subprocess.run(
                [*command, "--child", mode], capture_output=True, text=True, check=True
            )
            f = json.loads(out.stdout.strip().splitlines()[-1])
            print(
                f"{mode:>10}  {f['median']:6.1f}  {f['p99']:6.1f}  {f['ratio']:5.2f}  "
                f"{f['free']:6.1f}  {f['active']:6.1f}",
                flush=True,
            )


if __name__ == "__main__":
    main()

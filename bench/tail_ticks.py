"""The slowest ticks of a task, and what each one is. Each tick's best of `--runs` timed QP
runs (`wbqp.bench.run_timed`, after one to compile and warm up); for the `--top` slowest
after the warm-up, the active set's call on that tick (`wbqp.bench.recorded_calls`, from its
warm start, as bench/active_set_kernel.py runs them):
- the compiled tick in place (`wbqp.tick.compiled_tick`, the call timed in the same runs,
  whose wrapper adds well under 1 us to the step): the step less the Python around it;
- with `--hot`, the compiled tick again at once (in `--runs` runs more, each call run a
  second time from the state and inputs it had, restored, and that run timed): the tick
  with its code and data just used, so that the compiled tick in place less this is what
  it pays for coming to them cold;
- with `--gap MS`, every timed run waits MS milliseconds before each compiled tick, as a
  loop that waits for its next period does (the step's time includes the wait: read the
  compiled tick's column);
- the kernel alone, the best of its passes over the calls in order (hot), and part 2
  alone on the same call (`level_by_level=True`, the best of `--runs` calls in a row);
- whether the tick before was damped, and this one;
- the rates held at the end;
- the factorisations it makes (`lq_by_levels`), its jumps (`_jump`) and its directions
  (`_direction`), counted in a child process without the JIT.

Then the same for all the calls, by whether the tick before was damped and this one is.
Tick k leads to sample k of the run (`RunRecord.tick_time[k]`).

    python bench/tail_ticks.py [--task FILE] [--runs 9] [--top 12] [--hot] [--gap MS]
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import pickle
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from active_set_kernel import in_order, kernel_us

import wbqp.solvers.active_set as active_set
import wbqp.tick
from wbqp.bench import WARMUP, recorded_calls, run_timed
from wbqp.taskfile import load_task

ROOT = Path(__file__).resolve().parent.parent
COUNTED = ("lq_by_levels", "_jump", "_direction")  # active_set's functions counted


def count(path: Path) -> None:
    """The child: COUNTED's calls for each of the pickled calls (problem, warm start,
    was_damped), as a JSON list on stdout. Runs without the JIT (set by the parent), so
    that the module's globals are what its functions call."""
    counts: collections.Counter[str] = collections.Counter()

    def counting(name: str, f: Callable[..., Any]) -> Callable[..., Any]:
        def wrapper(*args: Any) -> Any:
            counts[name] += 1
            return f(*args)

        return wrapper

    for name in COUNTED:
        setattr(active_set, name, counting(name, getattr(active_set, name)))
    solve: Any = active_set.bounded_hierarchy  # (numba's dispatcher, untyped)
    rows = []
    for problem, warm, was_damped in pickle.loads(path.read_bytes()):
        counts.clear()
        solve(*problem, warm, False, was_damped)
        rows.append([counts[name] for name in COUNTED])
    print(json.dumps(rows))


def counted(calls: list[tuple[Any, np.ndarray, bool]]) -> np.ndarray:
    """COUNTED's calls for each call, from the child process (one row each)."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "calls.pickle"
        path.write_bytes(pickle.dumps(calls))
        out = subprocess.run(
            [sys.executable, __file__, "--count", str(path)],
            env=os.environ | {"NUMBA_DISABLE_JIT": "1"},
            capture_output=True,
            text=True,
            check=True,
        ).stdout
    return np.array(json.loads(out), dtype=int).reshape(-1, len(COUNTED))


def compiled_in_place(
    task: Any, robot: Any, runs: int, again: bool = False, gap_s: float = 0.0
) -> tuple[list[Any], np.ndarray]:
    """`runs` timed QP runs, and each tick's best time of `wbqp.tick.compiled_tick` over
    them [us], indexed as `RunRecord.tick_time` (the calls before a run's loop, as its
    Controller is made, left out). `again`: the time of each call run a second time at once
    instead, from the arrays it read and wrote (its arguments and the `TickConstants`'
    arrays) as they were (the run goes on from the second's result). `gap_s`: a wait
    before each call [s]."""
    kernel, constants = wbqp.tick.compiled_tick, wbqp.tick.TickConstants
    seconds: list[float] = []
    arrays: dict[int, list[np.ndarray]] = {}  # each TickConstants' arrays, by its id

    def recorded(*fields: Any) -> Any:
        made = constants(*fields)  # type: ignore[no-untyped-call]
        arrays[id(made)] = [f for f in fields if isinstance(f, np.ndarray)]
        return made

    def timed(*args: Any) -> Any:
        if again:
            state = [a for a in args if isinstance(a, np.ndarray)] + arrays[id(args[-1])]
            before = [a.copy() for a in state]
        if gap_s:
            time.sleep(gap_s)
        start = time.perf_counter()
        result = kernel(*args)
        seconds.append(time.perf_counter() - start)
        if again:  # (the state after it is the first run's: the tick is deterministic)
            for a, b in zip(state, before, strict=True):
                a[...] = b
            start = time.perf_counter()
            result = kernel(*args)
            seconds[-1] = time.perf_counter() - start
        return result

    wbqp.tick.compiled_tick = timed  # type: ignore[assignment]  # (looked up at each call)
    wbqp.tick.TickConstants = recorded  # type: ignore[assignment,misc]  # (looked up at each bind)
    try:
        records, best = [], None
        for _ in range(runs):
            seconds.clear()
            record = run_timed(task, robot, "qp")
            loop = np.array([0.0, *seconds[len(seconds) - len(record.tick_time) + 1 :]])
            best = loop if best is None else np.minimum(best, loop)
            records.append(record)
    finally:
        wbqp.tick.compiled_tick = kernel
        wbqp.tick.TickConstants = constants  # type: ignore[misc]
    assert best is not None
    return records, best * 1e6


def part2_us(calls: list[tuple[Any, np.ndarray]], was: np.ndarray, runs: int) -> np.ndarray:
    """Each call's best time [us] with `level_by_level=True` (part 2 alone), over `runs`
    calls in a row, after one to compile."""
    solve: Any = active_set.bounded_hierarchy
    us = np.full(len(calls), np.inf)
    for i, (problem, warm) in enumerate(calls):
        solve(*problem, warm, True, bool(was[i]))
        for _ in range(runs):
            start = time.perf_counter()
            solve(*problem, warm, True, bool(was[i]))
            us[i] = min(us[i], (time.perf_counter() - start) * 1e6)
    return us


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", type=Path, default=ROOT / "tasks" / "hands_out_of_reach.yaml")
    parser.add_argument("--runs", type=int, default=9, help="timed runs, each tick's best")
    parser.add_argument("--top", type=int, default=12, help="the slowest ticks shown")
    parser.add_argument("--hot", action="store_true", help="also each tick run again at once")
    parser.add_argument("--gap", type=float, default=0.0, help="a wait before each tick [ms]")
    parser.add_argument("--count", type=Path, help=argparse.SUPPRESS)  # (the child's)
    args = parser.parse_args()
    if args.count:
        count(args.count)
        return
    task, robot = load_task(args.task)
    run_timed(task, robot, "qp")
    gap = args.gap * 1e-3
    runs, compiled = compiled_in_place(task, robot, args.runs, gap_s=gap)
    again, hot = compiled_in_place(task, robot, args.runs, True, gap) if args.hot else ([], None)
    if any(not np.array_equal(r.active_bounds, runs[0].active_bounds) for r in runs + again):
        raise SystemExit(f"{args.task}: the runs held different bounds (not the same ticks)")
    in_place = np.min([r.tick_time for r in runs], axis=0) * 1e6
    calls, ticks = recorded_calls(args.task)

    alone = kernel_us([active_set], calls)[0]
    solved = list(in_order(active_set, calls))
    was = np.array([after for _, after, _ in solved])  # the tick before damped
    damped = np.array([result[3] for _, _, result in solved])
    held = np.array([np.count_nonzero(result[1][-1]) for _, _, result in solved])
    part2 = part2_us(calls, was, args.runs)
    counts = counted([(p, w, bool(was[i])) for i, (p, w) in enumerate(calls)])
    call_at = {tick: i for i, tick in enumerate(ticks)}

    after = (compiled if gap else in_place)[1 + WARMUP :]  # (the slowest ticks by it)
    print(f"{args.task}: {len(after)} ticks after the warm-up, each tick's best of {args.runs}")
    if gap:
        print(f"each tick after a wait of {args.gap} ms (in the step's time: in place's column)")
    lines = (("step", in_place), ("compiled tick in place", compiled), ("same again", hot))
    for name, us in lines:
        if us is not None and not (gap and name == "step"):
            part = us[1 + WARMUP :]
            m, p = np.median(part), np.percentile(part, 99)
            print(f"the {name}: median {m:.1f} us, p99 {p:.1f} us ({p / m:.2f} x median)")
    searched = [k for k in range(1 + WARMUP, len(in_place)) if k in call_at]
    search = np.array([alone[call_at[k]] for k in searched])
    print(
        "medians over the ticks with a search: the compiled tick "
        f"{np.median(compiled[searched]):.1f} us in place, the search alone "
        f"{np.median(search):.1f} us hot, the rest "
        f"{np.median(compiled[searched] - search):.1f}; part 2 alone "
        f"{np.median([part2[call_at[k]] for k in searched]):.1f}"
    )
    head = (
        "| tick | in place [us] | compiled tick in place [us] | "
        + ("again at once [us] | " if hot is not None else "")
        + "kernel alone [us] | part 2 alone [us] | before / now damped | held |"
    )
    print(head + " " + " | ".join(COUNTED) + " |")
    for k in (np.argsort(after)[::-1][: args.top] + 1 + WARMUP).tolist():
        i = call_at.get(k)
        times = f"| {k} | {in_place[k]:.1f} | {compiled[k]:.1f} | "
        if hot is not None:
            times += f"{hot[k]:.1f} | "
        if i is None:
            print(times + "(no search: the projection) |")
            continue
        print(
            times + f"{alone[i]:.1f} | {part2[i]:.1f} | "
            f"{int(was[i])} / {int(damped[i])} | {held[i]} | "
            + " | ".join(str(c) for c in counts[i])
            + " |"
        )
    print("by kind of call (the tick before damped / this one):")
    for before in (False, True):
        for now in (False, True):
            part = (was == before) & (damped == now)
            if part.any():
                means = ", ".join(
                    f"{name} {value:.2f}"
                    for name, value in zip(COUNTED, counts[part].mean(axis=0), strict=True)
                )
                print(
                    f"  {int(before)} / {int(now)}: {part.sum()} calls, kernel alone median "
                    f"{np.median(alone[part]):.1f} us, p90 {np.percentile(alone[part], 90):.1f};"
                    f" a call: {means}"
                )


if __name__ == "__main__":
    main()

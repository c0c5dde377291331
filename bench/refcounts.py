"""Where the compiled code's reference counts come from: numba's NRT_incref and NRT_decref
calls counted by the source line that makes them, while `bounded_hierarchy` runs once on
each of the slowest calls of a task (tasks/hands_out_of_reach.yaml unless `--task`;
warm-started as in the compiled tick, `--damped`: as after a damped tick), or, with
`--steps N`, while a `Controller` takes N steps of the task (the whole tick and the rest
of its step) after 60 to compile and warm up. A breakpoint on each of the two functions
reads its return address; the code is compiled with debug information, so gdb names the
line of each call.

    python bench/refcounts.py [--task FILE] [--calls 8] [--damped] [--steps N] [--lines 30]
                              [--optimized]

Needs gdb (Debian: gdb) and permission to attach to this process. The code is compiled
afresh, with `NUMBA_DEBUGINFO`, into `kernel_profile`'s cache folder, removed at the end
(three to five minutes). The counts are per kernel call (per step with `--steps`): each
one is a call to an atomic increment or decrement (about 5 ns on this VM). Debug
information changes what numba prunes (seed 7's G1 reach_5, its eight slowest damped
calls: 4,028 counts a call with it, 2,867 without): `--optimized` counts the build that
runs, by function only.
"""

from __future__ import annotations

import os
import sys

if "--optimized" not in sys.argv:
    os.environ["NUMBA_DEBUGINFO"] = "1"  # before numba loads (kernel_profile imports it)

import argparse
import bisect
import collections
import json
import re
import shutil
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from kernel_profile import CACHE, ROOT, entry_points, short, slowest_calls
from numba.core.runtime import nrt

import wbqp.solvers.active_set as active_set
from wbqp.bench import bound_ticks
from wbqp.controller import Controller
from wbqp.taskfile import load_task

COUNTED = ("NRT_incref", "NRT_decref")
GDB_SCRIPT = """
import collections, gdb, json
hits = collections.Counter()
class Count(gdb.Breakpoint):
    def stop(self):  # at the function's first instruction: the return address on top
        rsp = int(gdb.parse_and_eval("$rsp"))
        hits[int(gdb.parse_and_eval(f"*(unsigned long *) {rsp}"))] += 1
        return False
gdb.execute("set pagination off")
gdb.execute("handle SIGUSR1 stop nopass")
for address in ADDRESSES:
    Count(f"*{address}", internal=True)
open(READY, "w").close()
gdb.execute("continue")  # until the counted process sends itself SIGUSR1
lines = {a: gdb.execute(f"info line *{a - 1}", to_string=True) for a in hits}
json.dump([[a, n, lines[a]] for a, n in hits.items()], open(OUT, "w"))
gdb.execute("detach")
"""


def count(run: Callable[[], None]) -> list[tuple[int, int, str]]:
    """(return address, hits, gdb's `info line`) of NRT_incref and NRT_decref while `run()`
    runs, from gdb attached to this process."""
    folder = Path(CACHE)
    ready, out, script = folder / "ready", folder / "out.json", folder / "count.py"
    addresses = [nrt.rtsys.library.get_pointer_to_function(name) for name in COUNTED]
    script.write_text(
        f"ADDRESSES, READY, OUT = {addresses}, {str(ready)!r}, {str(out)!r}\n" + GDB_SCRIPT
    )
    gdb = subprocess.Popen(
        ["gdb", "-q", "-batch", "-p", str(os.getpid()), "-x", str(script)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    while not ready.exists():
        if gdb.poll() is not None:
            raise SystemExit("gdb could not attach to this process (is gdb installed?)")
        time.sleep(0.05)
    time.sleep(0.5)  # (gdb continues the process after writing READY)
    run()
    os.kill(os.getpid(), signal.SIGUSR1)
    gdb.wait()
    return [(a, n, line) for a, n, line in json.loads(out.read_text())]


def kernel_calls(task: Path, calls: int, damped: bool) -> tuple[Callable[[], None], int, str]:
    """A run of `bounded_hierarchy` on the task's `calls` slowest calls (warm-started, as
    after a damped tick where `damped`), how many, and what they are."""
    problems = bound_ticks(task)
    solve: Any = active_set.bounded_hierarchy  # (numba's dispatcher, untyped)
    slowest = slowest_calls(problems, calls, [damped] * len(problems))

    def run() -> None:
        for j in slowest:
            solve(*problems[j][0], problems[j][1], False, damped)

    return run, len(slowest), f"calls {slowest} of {len(problems)}"


def controller_steps(task: Path, steps: int) -> tuple[Callable[[], None], int, str]:
    """N steps of a `Controller` on the task (its QP) after 60 to compile and warm up, N,
    and what they are."""
    ctl = Controller.of_task(*load_task(task), "qp")
    q = ctl.q0
    for _ in range(60):
        q = ctl.step(q).q_next

    def run() -> None:
        nonlocal q
        for _ in range(steps):
            q = ctl.step(q).q_next

    return run, steps, f"{steps} steps of {task.name} after 60"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", type=Path, default=ROOT / "tasks" / "hands_out_of_reach.yaml")
    parser.add_argument("--calls", type=int, default=8, help="the slowest calls counted")
    parser.add_argument("--damped", action="store_true", help="as after a damped tick")
    parser.add_argument("--steps", type=int, help="count controller steps instead")
    parser.add_argument("--lines", type=int, default=30, help="source lines printed")
    parser.add_argument("--optimized", action="store_true", help="no debug information")
    args = parser.parse_args()
    if args.steps:
        run, per, what = controller_steps(args.task, args.steps)
    else:
        run, per, what = kernel_calls(args.task, args.calls, args.damped)
    hits = count(run)
    points = [] if args.steps else entry_points()  # (the kernel's functions)
    starts = [address for address, _ in points]
    functions: collections.Counter[str] = collections.Counter()
    lines: collections.Counter[str] = collections.Counter()
    for address, n, info in hits:
        if points:
            i = bisect.bisect_right(starts, address) - 1
            functions[short(points[i][1]) if i >= 0 else hex(address)] += n
        found = re.search(r'Line (\d+) of "([^"]+)"', info)
        lines[f"{found.group(2)}:{found.group(1)}" if found else "(no line)"] += n
    total = sum(lines.values()) / per
    print(f"{what}: {total:.0f} NRT_incref and NRT_decref a {'step' if args.steps else 'call'}")
    for name, n in functions.most_common(15):
        print(f"{n / per:8.1f}  {name}")
    if not args.optimized:  # (without debug information, no line to name)
        print_lines(lines, per, args.lines)
    shutil.rmtree(CACHE, ignore_errors=True)


def print_lines(lines: collections.Counter[str], per: int, most: int) -> None:
    """The `most` source lines with the most counts, per call (or step)."""
    print("by source line:")
    paths = collections.defaultdict(list)  # gdb names a file, not its folder
    for path in (ROOT / "wbqp").rglob("*.py"):
        paths[path.name].append(path)
    sources = {name: p[0].read_text().splitlines() for name, p in paths.items() if len(p) == 1}
    for where, n in lines.most_common(most):
        name, _, line = where.partition(":")
        text = sources[name][int(line) - 1].strip() if name in sources and line else ""
        print(f"{n / per:8.1f}  {where:22s} {text[:70]}")


if __name__ == "__main__":
    main()

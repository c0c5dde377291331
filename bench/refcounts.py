"""Where the active set's reference counts come from: numba's NRT_incref and NRT_decref
calls counted by the source line that makes them, while `bounded_hierarchy` runs once on
each of the slowest calls of a task (tasks/hands_out_of_reach.yaml unless `--task`;
warm-started as in the compiled tick, `--damped`: as after a damped tick). A breakpoint on
each of the two functions reads its return address; the kernel is compiled with debug
information, so gdb names the line of each call.

    python bench/refcounts.py [--task FILE] [--calls 8] [--damped] [--lines 30]

Needs gdb (Debian: gdb) and permission to attach to this process. The kernel is compiled
afresh, with `NUMBA_DEBUGINFO`, into `kernel_profile`'s cache folder, removed at the end
(about three minutes). The counts are per call of the kernel: each one is a call to an
atomic increment or decrement (about 5 ns on this VM).
"""

from __future__ import annotations

import os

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

import numpy as np
from kernel_profile import CACHE, ROOT, entry_points, short
from numba.core.runtime import nrt

import wbqp.solvers.active_set as active_set
from wbqp.bench import bound_ticks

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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", type=Path, default=ROOT / "tasks" / "hands_out_of_reach.yaml")
    parser.add_argument("--calls", type=int, default=8, help="the slowest calls counted")
    parser.add_argument("--damped", action="store_true", help="as after a damped tick")
    parser.add_argument("--lines", type=int, default=30, help="source lines printed")
    args = parser.parse_args()
    calls = bound_ticks(args.task)
    solve: Any = active_set.bounded_hierarchy  # (numba's dispatcher, untyped)
    times: list[float] = []
    for _ in range(2):  # compiled on the first pass
        times = []
        for problem, warm in calls:
            start = time.perf_counter()
            solve(*problem, warm, False, args.damped)
            times.append(time.perf_counter() - start)
    slowest = sorted(np.argsort(times)[::-1][: args.calls].tolist())

    def run() -> None:
        for j in slowest:
            solve(*calls[j][0], calls[j][1], False, args.damped)

    hits = count(run)
    points = entry_points()
    starts = [address for address, _ in points]
    functions: collections.Counter[str] = collections.Counter()
    lines: collections.Counter[str] = collections.Counter()
    for address, n, info in hits:
        i = bisect.bisect_right(starts, address) - 1
        functions[short(points[i][1]) if i >= 0 else hex(address)] += n
        found = re.search(r'Line (\d+) of "([^"]+)"', info)
        lines[f"{found.group(2)}:{found.group(1)}" if found else "(no line)"] += n
    total = sum(functions.values()) / len(slowest)
    print(f"calls {slowest} of {len(calls)}: {total:.0f} NRT_incref and NRT_decref a call")
    for name, n in functions.most_common(15):
        print(f"{n / len(slowest):8.1f}  {name}")
    print("by source line:")
    paths = collections.defaultdict(list)  # gdb names a file, not its folder
    for path in (ROOT / "wbqp").rglob("*.py"):
        paths[path.name].append(path)
    sources = {name: p[0].read_text().splitlines() for name, p in paths.items() if len(p) == 1}
    for where, n in lines.most_common(args.lines):
        name, _, line = where.partition(":")
        text = sources[name][int(line) - 1].strip() if name in sources and line else ""
        print(f"{n / len(slowest):8.1f}  {where:22s} {text[:70]}")
    shutil.rmtree(CACHE, ignore_errors=True)


if __name__ == "__main__":
    main()

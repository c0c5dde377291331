"""Where the active set's time goes, by compiled function: `perf record` on this process
while it runs `bounded_hierarchy` on the slowest ticks of a task (tasks/hands_out_of_reach.yaml
unless `--task`; warm-started, and `was_damped`, as in the compiled tick), the samples
attributed to the functions numba linked into the kernel (each callee is a function of its
own there, not inlined).

    python bench/kernel_profile.py [--seconds 8] [--ticks 8] [--task FILE]

Needs Linux's `perf` (Debian: linux-perf) and permission to profile this process. The
kernel is compiled afresh into a cache folder of its own, removed at the end (numba keeps
the functions' symbols only for what it compiles in this process: about two minutes).
"""

from __future__ import annotations

import argparse
import bisect
import collections
import os
import re
import shutil
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
CACHE = tempfile.mkdtemp(prefix="wbqp-profile-")
os.environ["NUMBA_CACHE_DIR"] = CACHE  # before numba loads: compile here, symbols kept

import numpy as np  # noqa: E402
from active_set_kernel import in_order  # noqa: E402

import wbqp.solvers.active_set as active_set  # noqa: E402
from wbqp.bench import BoundTick, bound_ticks  # noqa: E402


def entry_points() -> list[tuple[int, str]]:
    """(address, name) of every function in the compiled kernel, by address."""
    points = []
    kernel: Any = active_set.bounded_hierarchy  # (numba's dispatcher, untyped)
    for overload in kernel.overloads.values():
        library = overload.library
        for function in library._final_module.functions:
            if not function.is_declaration:
                address = library.get_pointer_to_function(function.name)
                if address:
                    points.append((address, function.name))
    return sorted(points)


def short(name: str) -> str:
    """A mangled numba name's function: _ZN4wbqp7solvers10active_set6_alongB4v101... -> _along."""
    match = re.search(r"(?:linalg|active_set|arrayobj|arraymath)\d+([A-Za-z_]+?)B\d", name)
    return match.group(1) if match else name[:60]


def slowest_calls(calls: list[BoundTick], count: int, damped: list[bool]) -> list[int]:
    """The indices of the `count` slowest of the calls (each from its warm start, with
    `was_damped` damped[i], its time the second pass's: the first compiles), in order."""
    solve: Any = active_set.bounded_hierarchy  # (numba's dispatcher, untyped)
    times: list[float] = []
    for _ in range(2):
        times = []
        for (problem, warm), was_damped in zip(calls, damped, strict=True):
            start = time.perf_counter()
            solve(*problem, warm, False, was_damped)
            times.append(time.perf_counter() - start)
    return sorted(np.argsort(times)[::-1][:count].tolist())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=8.0, help="time profiled [s]")
    parser.add_argument("--ticks", type=int, default=8, help="the slowest ticks profiled")
    parser.add_argument("--task", type=Path, default=ROOT / "tasks" / "hands_out_of_reach.yaml")
    args = parser.parse_args()
    calls = bound_ticks(args.task)
    solve: Any = active_set.bounded_hierarchy
    damped = [after for _, after, _ in in_order(active_set, calls)]  # (as the tick passes it)
    slowest = slowest_calls(calls, args.ticks, damped)
    points = entry_points()
    data = Path(CACHE) / "perf.data"
    perf = subprocess.Popen(
        ["perf", "record", "-q", "-p", str(os.getpid()), "-o", str(data)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    time.sleep(0.5)
    end = time.time() + args.seconds
    while time.time() < end:
        for j in slowest:
            solve(*calls[j][0], calls[j][1], False, damped[j])
    perf.terminate()
    perf.wait()
    report = subprocess.run(
        ["perf", "report", "-i", str(data), "--no-children", "--sort", "symbol", "--stdio"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    shares: collections.defaultdict[str, float] = collections.defaultdict(float)
    starts = [address for address, _ in points]
    for line in report.splitlines():
        fields = line.split()
        if len(fields) < 3 or not fields[0].endswith("%") or line.startswith("#"):
            continue
        percent, symbol = float(fields[0][:-1]), fields[2]
        if symbol.startswith("0x"):
            i = bisect.bisect_right(starts, int(symbol, 16)) - 1
            symbol = short(points[i][1]) if i >= 0 else "(compiled code, unknown)"
        shares[symbol] += percent
    print(f"calls {slowest} of {len(calls)}, {args.seconds} s")
    for symbol, share in sorted(shares.items(), key=lambda item: -item[1])[:30]:
        print(f"{share:6.2f}%  {symbol}")


if __name__ == "__main__":
    try:
        main()
    finally:  # (also where the run fails or is interrupted: tens of MB each)
        shutil.rmtree(CACHE, ignore_errors=True)

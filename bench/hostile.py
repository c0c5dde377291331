"""Hostile inputs against the `wbqp` command, each in its own process, classified.

    python bench/hostile.py [--only SUBSTRING] [--timeout S]

Every case is a command line (and the files it needs); a case passes when the command
exits 0, 1 or 2 within the timeout and under the memory cap, prints no traceback and no
"internal error", prints one `wbqp:` line on exit 2, and leaves every output file whole
(loadable) or absent. Bad task files must exit 2; the `expect` column says what a case
must give where the input is valid but hard (0 or 1) or bad (2).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
HEAD = "robot: talos\ndt: 0.005\n"
REACH = "phases:\n  - duration: 0.5\n    targets:\n      - {limb: left_hand, offset: %s}\n"
WALK = (
    "phases:\n  - walk: {distance: %s, step_length: %s, step_height: 0.04,"
    " single_support_time: %s, double_support_time: %s}\n"
)


@dataclass
class Case:
    name: str
    args: list[str]  # TASK stands for the case's task file, OUT for its folder
    task: str | bytes | None = None
    expect: tuple[int, ...] = (2,)
    outputs: list[str] = field(default_factory=list)  # files that must be whole or absent


def bomb() -> str:
    """`name: [&a ["lol" x9], &b [*a x9], ..., &i [*h x9]]`: 9^9 strings once expanded."""
    items = ["&a [" + ", ".join(['"lol"'] * 9) + "]"]
    for prev, name in zip("abcdefgh", "bcdefghi", strict=True):
        items.append(f"&{name} [" + ", ".join([f"*{prev}"] * 9) + "]")
    return HEAD + "name: [" + ", ".join(items) + "]\nphases: [{duration: 1}]\n"


def cases() -> list[Case]:
    reach = HEAD + REACH
    c = [
        Case("dt inf", ["run", "TASK"], HEAD.replace("0.005", ".inf") + REACH % "[0.1,0,0]"),
        Case("offset nan", ["run", "TASK"], reach % "[.nan,0,0]"),
        Case("offset inf", ["run", "TASK"], reach % "[.inf,0,0]"),
        Case("offset huge", ["run", "TASK"], reach % "[1.0e+300,0,0]"),
        Case(
            "com nan",
            ["run", "TASK"],
            HEAD + "phases:\n  - duration: 0.5\n    com: {offset: [0,.nan,0]}\n",
        ),
        Case(
            "rotation nan",
            ["run", "TASK"],
            HEAD + "phases:\n  - duration: 0.5\n    body: {rotation: [.nan,0,0]}\n",
        ),
        Case(
            "kc inf",
            ["run", "TASK"],
            HEAD + "controller: {kc: .inf}\n" + REACH % "[0.1,0,0]",
        ),
        Case(
            "amplitude inf",
            ["run", "TASK"],
            HEAD + "disturbance: {amplitude: .inf}\n" + REACH % "[0.1,0,0]",
        ),
        Case("duration inf", ["run", "TASK"], HEAD + "phases:\n  - duration: .inf\n"),
        Case("walk distance nan", ["run", "TASK"], HEAD + WALK % (".nan", 0.15, 0.7, 0.1)),
        Case("walk distance inf", ["run", "TASK"], HEAD + WALK % (".inf", 0.15, 0.7, 0.1)),
        Case("dt tiny", ["run", "TASK"], HEAD.replace("0.005", "1.0e-9") + REACH % "[0.1,0,0]"),
        Case("duration huge", ["run", "TASK"], HEAD + "phases:\n  - duration: 1.0e+6\n"),
        Case("step tiny", ["run", "TASK"], HEAD + WALK % (0.6, "1.0e-9", 0.7, 0.1)),
        Case("distance huge", ["run", "TASK"], HEAD + WALK % ("1.0e+9", 0.15, 0.7, 0.1)),
        Case("yaml bomb", ["run", "TASK"], bomb()),
        Case("random bytes", ["run", "TASK"], bytes(np.random.default_rng(1).bytes(400))),
        Case("utf16", ["run", "TASK"], (HEAD + "phases:\n  - duration: 0.5\n").encode("utf-16")),
        Case("latin1", ["run", "TASK"], ("name: caf\xe9\n" + HEAD).encode("latin-1")),
        Case("deep lists", ["run", "TASK"], "name: " + "[" * 20000 + "]" * 20000 + "\n"),
        Case(
            "spin body",
            ["run", "TASK"],
            HEAD + "phases:\n  - duration: 1.0\n    body: {rotation: [0,0,6.0]}\n",
            (0, 1),
        ),
        Case(
            "spin body 100 rad",
            ["run", "TASK"],
            HEAD + "phases:\n  - duration: 1.0\n    body: {rotation: [0,0,100.0]}\n",
        ),
        Case("tiny double support", ["run", "TASK"], HEAD + WALK % (0.6, 0.15, 0.7, 0.0001)),
        Case(
            "com up 1 m",
            ["run", "TASK"],
            HEAD + "phases:\n  - duration: 1.0\n    com: {offset: [0,0,1.0]}\n",
            (0, 1),
        ),
        Case(
            "kp > kc",
            ["run", "TASK"],
            HEAD + "controller: {kp: 6, kc: 1}\n" + REACH % "[0.2,0,0.1]",
        ),
        Case("out nodir", ["run", "TASK", "--out", "OUT/nodir/x.npz"], HEAD + REACH % "[0.1,0,0]"),
        Case("json /dev/full", ["run", "TASK", "--json", "/dev/full"], HEAD + REACH % "[0.1,0,0]"),
        Case("json dir", ["run", "TASK", "--json", "OUT"], HEAD + REACH % "[0.1,0,0]"),
        Case(
            "plots file",
            ["run", "TASK", "--plots", "OUT/task.yaml"],
            HEAD + REACH % "[0.1,0,0]",
        ),
        Case(
            "html nodir",
            ["run", "TASK", "--html", "OUT/nodir/x.html"],
            HEAD + REACH % "[0.1,0,0]",
        ),
        Case("out dir", ["run", "TASK", "--out", "OUT"], HEAD + REACH % "[0.1,0,0]"),
        Case(
            "out = json",
            ["run", "TASK", "--out", "OUT/x.npz", "--json", "OUT/x.npz"],
            HEAD + REACH % "[0.1,0,0]",
        ),
        Case(
            "compare nodir", ["compare", "TASK", "--json", "OUT/n/x.json"], HEAD + REACH % "[0,0,0]"
        ),
        Case(
            "gains json nodir",
            ["gains", "--kp", "1", "--kc", "6", "--cz", "0.9", "--json", "OUT/n/x.json"],
        ),
        Case("walk error path", ["run", "TASK"], HEAD + WALK % (0.6, 0, 0.7, 0.1)),
        Case(
            "yaml 1.2 float",
            ["run", "TASK", "--quiet"],
            HEAD.replace("0.005", "5e-3") + REACH % "[0.1,0,0]",
            (0,),
        ),
        Case("gains kp nan", ["gains", "--kp", "nan", "--kc", "6", "--cz", "0.9"]),
        Case("gains cz nan", ["gains", "--kp", "1", "--kc", "6", "--cz", "nan"]),
        Case("gains cz inf", ["gains", "--kp", "1", "--kc", "6", "--cz", "inf"]),
        Case(
            "kc huge",
            ["run", "TASK"],
            HEAD + "controller: {kp: 1, kc: 1.0e+6}\n" + REACH % "[0.2,0,0.1]",
        ),
        Case(
            "kp 999 kc 1000",
            ["run", "TASK"],
            HEAD + "controller: {kp: 999, kc: 1000}\n" + REACH % "[0.2,0,0.1]",
        ),
        Case("seed -1", ["run", "TASK"], HEAD + "disturbance: {seed: -1}\n" + REACH % "[0,0,0]"),
        Case("dt > phase", ["run", "TASK"], HEAD.replace("0.005", "10") + REACH % "[0,0,0]"),
        Case("duplicate dt", ["run", "TASK"], HEAD + "dt: 0.01\n" + REACH % "[0,0,0]"),
        Case("viz-url alone", ["run", "TASK", "--viz-url", "notaurl"], HEAD + REACH % "[0,0,0]"),
        Case("markup path", ["run", "TASK[/x]", "--quiet"], HEAD + REACH % "[0,0,0]", (0,)),
        Case("replay random", ["replay", "TASK", "--html", "OUT/r.html"], bytes(range(256)) * 4),
        Case("replay notaurl", ["replay", "RUN", "--viz-url", "notaurl"]),
        Case("replay no server", ["replay", "RUN", "--viz-url", "tcp://127.0.0.1:1"]),
        Case("solver nope", ["run", "TASK", "--solver", "nope"], HEAD + REACH % "[0,0,0]"),
        Case("json stdout", ["run", "TASK", "--json", "-"], HEAD + REACH % "[0.1,0,0]", (0,)),
        # wbqp sim
        Case("sim push nan", ["sim", "TASK", "--push", "nan,0@0.1:0.1"], HEAD + REACH % "[0,0,0]"),
        Case("sim push late", ["sim", "TASK", "--push", "40,0@0.4:1"], HEAD + REACH % "[0,0,0]"),
        Case("sim push huge", ["sim", "TASK", "--push", "1e9,0@0.1:0.1"], HEAD + REACH % "[0,0,0]"),
        Case("sim step 0", ["sim", "TASK", "--timestep", "0"], HEAD + REACH % "[0,0,0]"),
        Case("sim solver", ["sim", "TASK", "--solver", "nope"], HEAD + REACH % "[0,0,0]"),
        Case(
            "sim fall",
            ["sim", "TASK", "--quiet", "--push", "0,3000@0.1:0.2", "--out", "OUT/s.npz"],
            HEAD + REACH % "[0,0,0]",
            (1,),
        ),
        Case(
            "sim far reach",
            ["sim", "TASK", "--quiet", "--out", "OUT/s.npz", "--json", "OUT/s.json"],
            HEAD + REACH % "[0.6,0,0.3]",
            (0, 1),
        ),
        Case("sim replay", ["replay", "TASK", "--html", "OUT/r.html"], b"PK\x03\x04" + bytes(64)),
        *sweep_cases(),
    ]
    return c


def huge_grid() -> str:
    """A grid of 50^3 points, over MAX_POINTS."""
    values = "[" + ", ".join(str(i) for i in range(50)) + "]"
    keys = ("disturbance.seed", "controller.task_gain", "qp.posture_gain")
    return "grid: {" + ", ".join(f"{key}: {values}" for key in keys) + "}\n"


def sweep_cases() -> list[Case]:
    """`wbqp sweep` on hostile sweep files (TASK is the sweep file): all refused in one line
    before any work; and an interrupted table (a bad --resume)."""
    task = f"task: {ROOT / 'tasks' / 'squat.yaml'}\n"
    out = ["--out", "OUT/t.parquet", "--quiet"]
    return [
        Case("sweep junk", ["sweep", "TASK", *out], "[1, 2", outputs=["t.parquet"]),
        Case("sweep bomb", ["sweep", "TASK", *out], task + bomb().replace("name:", "grid:", 1)),
        Case("sweep path", ["sweep", "TASK", *out], task + "grid: {controller.kpp: [1.0]}\n"),
        Case("sweep nan", ["sweep", "TASK", *out], task + "grid: {controller.kp: [.nan]}\n"),
        Case("sweep empty", ["sweep", "TASK", *out], task + "grid: {controller.kp: []}\n"),
        Case("sweep huge grid", ["sweep", "TASK", *out], task + huge_grid()),
        Case("sweep no task", ["sweep", "TASK", *out], "task: nowhere.yaml\ngrid: {dt: [0.005]}\n"),
        Case(
            "sweep out dir",
            ["sweep", "TASK", "--out", "OUT", "--quiet"],
            task + "grid: {dt: [0.005]}\n",
        ),
        Case(
            "sweep scheduler",
            ["sweep", "TASK", *out, "--scheduler", "tcp://127.0.0.1:9"],
            task + "grid: {dt: [0.005]}\n",
        ),
        Case(
            "sweep resume junk",
            ["sweep", "TASK", "--out", "RUN", "--quiet", "--resume", "--workers", "1"],
            task + "grid: {dt: [0.005]}\n",
        ),
    ]


def run_case(case: Case, timeout: float, run_file: Path) -> tuple[bool, str]:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        task = out / "task.yaml"
        if "TASK[/x]" in case.args:  # a path with rich markup in it
            (out / "d[").mkdir()
            task = out / "d[" / "x].yaml"
        if case.task is not None:
            data = case.task.encode() if isinstance(case.task, str) else case.task
            task.write_bytes(data)
        args = [
            a.replace("TASK[/x]", str(task))
            .replace("TASK", str(task))
            .replace("RUN", str(run_file))
            .replace("OUT", str(out))
            for a in case.args
        ]

        def cap() -> None:
            resource.setrlimit(resource.RLIMIT_AS, (6 << 30, 6 << 30))

        start = time.monotonic()
        try:
            p = subprocess.run(
                [sys.executable, "-m", "wbqp", *args],
                capture_output=True,
                text=True,
                timeout=timeout,
                preexec_fn=cap,
                cwd=tmp,
            )
        except subprocess.TimeoutExpired:
            return False, f"timeout after {timeout:.0f} s"
        wall = time.monotonic() - start
        err = p.stderr.strip()
        problems = []
        if "Traceback" in p.stderr or "internal error" in p.stderr:
            problems.append("traceback/internal: " + err.splitlines()[-1][:160])
        if p.returncode not in case.expect:
            problems.append(f"exit {p.returncode}, expected {case.expect}: {err[-160:]!r}")
        if (
            p.returncode == 2
            and len([ln for ln in err.splitlines() if ln.startswith("wbqp:")]) != 1
        ):
            problems.append(f"exit 2 without one wbqp: line: {err[-160:]!r}")
        if "--json" in args and "-" in args and p.returncode == 0:
            try:
                json.loads(p.stdout)
            except ValueError:
                problems.append("stdout is not JSON")
        for f in out.rglob("*"):
            if f.suffix == ".npz":
                try:
                    with np.load(f, allow_pickle=False) as z:
                        [z[k] for k in z.files]
                except Exception as exc:
                    problems.append(f"partial {f.name}: {exc}")
            if f.suffix == ".json":
                try:
                    json.loads(f.read_text())
                except ValueError as exc:
                    problems.append(f"bad JSON {f.name}: {exc}")
        verdict = "; ".join(problems) or f"exit {p.returncode} ({wall:.1f} s): {err[-100:]!r}"
        return not problems, verdict


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--only", default="")
    parser.add_argument("--timeout", type=float, default=60.0)
    a = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        run_file = Path(tmp) / "run.npz"
        task = Path(tmp) / "t.yaml"
        task.write_text(HEAD + REACH % "[0.1,0,0]")
        subprocess.run(
            [sys.executable, "-m", "wbqp", "run", str(task), "--quiet", "--out", str(run_file)],
            check=True,
        )
        failed = 0
        chosen = [c for c in cases() if a.only in c.name]
        for case in chosen:
            ok, verdict = run_case(case, a.timeout, run_file)
            failed += not ok
            print(f"{'ok  ' if ok else 'FAIL'} {case.name}: {verdict}", flush=True)
    print(f"{len(chosen) - failed} passed, {failed} failed")
    os._exit(1 if failed else 0)


if __name__ == "__main__":
    main()

"""`wbqp bench`: tick times of the solvers on the same stacks, in one process.

Each stack is a task file. For wbqp's solvers the timed tick is the run loop's (kinematics,
controller, command, resolution, integration, contacts: what `tick_time` holds). placo runs
its own loop on the same references: per tick, its targets are set, `solve(True)` and
`update_kinematics()` (the figure of NOTES). `floor` is the pinocchio kinematics a tick
needs and nothing else. Medians and 95th percentiles are over the ticks after a warm-up,
repeated `repeats` times (the best repeat is kept, the others absorb the machine's noise).
The QP's ticks are also split by whether a bound is active, and `each_tick_best` holds the
same split of each tick's best time over TAIL_REPEATS runs (the repeats and more of the QP
alone): the solver's own tail.
Every timed run is checked afterwards: no limit crossed, support feet in place, no failure.
`loop` is the whole per-tick cost of a `Controller.step` loop on the task file, as a user's
loop pays it: the references, the ZMP estimate and the argument checks included.
"""

from __future__ import annotations

import os
import platform
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from wbqp.controller import Controller, qp_options
from wbqp.kinematics import LWA
from wbqp.record import Measures, RunRecord, summary
from wbqp.robot import Robot
from wbqp.run import run
from wbqp.solvers.backends import available_backends
from wbqp.solvers.placo_peer import WEIGHTS, placo_stack
from wbqp.solvers.qp import QpSolver
from wbqp.taskfile import TaskFile, load_task
from wbqp.types import FEET, HANDS, LIMBS, FloatArray, IntArray

ROOT = Path(__file__).resolve().parent.parent
WARMUP = 20  # ticks left out of the statistics
TAIL_REPEATS = 9  # the QP's runs of a stack behind `each_tick_best` (the interleaved ones too)


@dataclass(frozen=True)
class Stack:
    name: str
    task: Path


def stacks(tasks_dir: Path) -> list[Stack]:
    return [
        Stack("talos_stretch_arms", tasks_dir / "stretch_arms.yaml"),
        Stack("talos_single_support_reach", tasks_dir / "single_support_reach.yaml"),
        Stack("g1_stretch_arms", tasks_dir / "g1_stretch_arms.yaml"),
        Stack("talos_walk", tasks_dir / "walk.yaml"),
        Stack("talos_hands_out_of_reach", tasks_dir / "hands_out_of_reach.yaml"),  # bounds bind
        Stack("talos_deep_squat", tasks_dir / "deep_squat.yaml"),  # bounds bind
    ]


BoundProblem = tuple[FloatArray, FloatArray, IntArray, FloatArray, FloatArray, FloatArray]
BoundTick = tuple[BoundProblem, IntArray]  # a problem and the trail the active set starts from


class RecordingQpSolver(QpSolver):
    """The QP, keeping each active-set call: the problem and its warm start. (A subclass
    that overrides `search` gets the Python tick, `wbqp.tick.make_tick`, so every call
    passes here.)"""

    def __init__(self, robot: Robot, **options: Any) -> None:
        super().__init__(robot, **options)
        self.calls: list[BoundTick] = []

    def search(self, *problem: Any) -> tuple[FloatArray, bool]:
        copies: Any = tuple(array.copy() for array in problem)  # (A, b, ends, x_posture, lb, ub)
        self.calls.append((copies, self.trail.copy()))
        return super().search(*problem)


REACH_LIMITS = "limits: {acceleration: 20.0, braking: 2.0}\n"  # `reach_task`'s limited ones
REACH_SMOOTH = (  # its smooth ones: jerk limits too, and the dynamics filter (docs/qp.md)
    "limits: {acceleration: 20.0, braking: 2.0, jerk: 2000.0}\ncontroller: {dynamics_filter: 1}\n"
)


def reach_task(
    name: str,
    left: np.ndarray,
    right: np.ndarray,
    limited: bool,
    robot: str = "talos",
    smooth: bool = False,
) -> str:
    """A task file's text: `robot` in double support, both hands to their offsets [m] in
    2 s, with REACH_LIMITS where `limited` (REACH_SMOOTH where `smooth` too;
    bench/random_reaches.py's tasks)."""
    offsets = [", ".join(f"{v:.3f}" for v in o) for o in (left, right)]
    limits = (REACH_SMOOTH if smooth else REACH_LIMITS) if limited else ""
    return (
        f"name: {name}\nrobot: {robot}\ndt: 0.005\n{limits}"
        "phases:\n  - duration: 2.0\n    support: double\n    targets:\n"
        f"      - {{limb: left_hand, offset: [{offsets[0]}]}}\n"
        f"      - {{limb: right_hand, offset: [{offsets[1]}]}}\n"
    )


def recorded_calls(
    path: Path, acceleration: float | None = None, braking: float | None = None
) -> tuple[list[BoundTick], list[int]]:
    """The active set's calls over a run of a task file, as the compiled tick makes them:
    each problem (A, b, level ends, x_posture, lb, ub) with its warm start, on every tick
    the hierarchy without bounds does not end (`projection_first`: the bounds bind, or
    did the tick before, or the hierarchy is damped); and the tick of each (k: the one
    that leads to sample k, as `RunRecord.tick_time[k]`). The QP is the task file's
    (`qp_options`); `acceleration`, `braking` [rad/s^2], where given, replace its limits'."""
    task, robot = load_task(path)
    options = qp_options(task)
    if acceleration is not None:
        options["acceleration_limit"] = acceleration
    if braking is not None:
        options["braking"] = braking
    solver = RecordingQpSolver(robot, **options)
    ctl = Controller.of_task(task, robot, "qp", backend=solver)
    q = ctl.q0
    ticks: list[int] = []
    for k in range(ctl.n_ticks or 0):
        before = len(solver.calls)
        q = ctl.step(q).q_next
        ticks += [k + 1] * (len(solver.calls) - before)
    return solver.calls, ticks


def bound_ticks(
    path: Path, acceleration: float | None = None, braking: float | None = None
) -> list[BoundTick]:
    """`recorded_calls`' calls, without their ticks."""
    return recorded_calls(path, acceleration, braking)[0]


def percentiles(us: np.ndarray) -> dict[str, float]:
    """Median, p95 and p99 of tick times [us] (not empty)."""
    return {
        "tick_us_median": float(np.median(us)),
        "tick_us_p95": float(np.percentile(us, 95)),
        "tick_us_p99": float(np.percentile(us, 99)),
    }


def stats(ticks_s: np.ndarray) -> dict[str, float]:
    """`percentiles` of the ticks [s] after the warm-up."""
    return percentiles(np.asarray(ticks_s[WARMUP:]) * 1e6)


PARTS = ("bounds_free", "bounds_active", "all")  # split_stats' parts


def split_stats(ticks_s: np.ndarray, active: np.ndarray) -> dict[str, dict[str, float | int]]:
    """The ticks after the warm-up, split by whether a joint bound is active in their
    solution, and all of them: count, median, p95, p99 and max [us] of each part (empty
    parts: count 0)."""
    us, bound = np.asarray(ticks_s[WARMUP:]) * 1e6, np.asarray(active[WARMUP:]) > 0
    parts: dict[str, dict[str, float | int]] = {}
    for name, part in zip(PARTS, (us[~bound], us[bound], us), strict=True):
        parts[name] = {"ticks": len(part)}
        if len(part):
            parts[name] |= percentiles(part) | {"tick_us_max": float(part.max())}
    return parts


def best(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """The repeat with the lowest median, but each of the QP's parts (PARTS) from the repeat
    where that part's median is lowest: a slow spell of the machine on one stretch of ticks
    (the deep squat's 43 bound ticks run in one) would otherwise stand for the part."""
    kept = dict(min(runs, key=lambda r: r["tick_us_median"]))
    for part in PARTS:
        if part in kept and kept[part]["ticks"]:
            kept[part] = min((r[part] for r in runs), key=lambda p: p["tick_us_median"])
    return kept


def check(s: dict[str, Any], solver: str) -> list[str]:
    """What a timed run broke, if anything."""
    problems = []
    if s["failures"]:
        problems.append(f"{s['failures']} failed ticks")
    if s["max_support_drift_m"] > 1e-6:
        problems.append(f"support drift {s['max_support_drift_m']:.2e} m")
    if solver.startswith("qp") and s["max_joint_limit_violation_rad"] > 1e-7:
        problems.append(f"joint limit crossed by {s['max_joint_limit_violation_rad']:.2e} rad")
    return problems


class Pacer:
    """Waits for the next period before each tick, as a loop at a fixed rate does: the
    first call sets the clock; each later one sleeps until the period after the last
    deadline (at once where the tick overran it). The wait is outside the timed tick."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self.deadline: float | None = None

    def __call__(self, *_: Any) -> None:  # (also `run`'s progress callback: (done, total))
        now = time.perf_counter()
        self.deadline = now if self.deadline is None else self.deadline + self.period_s
        if self.deadline > now:
            time.sleep(self.deadline - now)


def run_timed(
    task: TaskFile, robot: Robot, solver: str, *, period_s: float = 0.0, **qp: Any
) -> RunRecord:
    """One timed run of wbqp's `solver` on the task (the QP the task file configures,
    `qp_options`, the options `qp` replacing its own); with `period_s` > 0 [s] each tick
    waits for its period (`Pacer`)."""
    pace = Pacer(period_s) if period_s > 0 else None
    if solver != "qp":
        return run(task, robot, solver, progress=pace)
    return run(task, robot, "qp", progress=pace, solver=QpSolver(robot, **(qp_options(task) | qp)))


def timed_figures(rec: RunRecord, solver: str) -> tuple[dict[str, Any], list[str]]:
    """A timed run's figures (the QP's split by active bounds) and what it broke."""
    timed: dict[str, Any] = stats(rec.tick_time[1:])
    if solver == "qp":
        timed |= split_stats(rec.tick_time[1:], rec.active_bounds[1:])
    return timed, check(summary(rec, Measures(rec)), solver)


def time_wbqp(
    task: TaskFile, robot: Robot, solver: str, repeats: int, **qp: Any
) -> tuple[dict[str, Any], list[str]]:
    results: list[dict[str, Any]] = []
    problems: list[str] = []
    for _ in range(repeats):
        timed, problems = timed_figures(run_timed(task, robot, solver, **qp), solver)
        results.append(timed)
    return best(results), problems


def each_tick_best(runs: list[RunRecord]) -> dict[str, dict[str, float | int]] | None:
    """`split_stats` of each tick's shortest time over the runs of the same ticks: what
    the solver costs, less the slow spells of the machine that hit one repeat. None if the
    runs did not hold the same bounds on every tick (then they are not the same ticks)."""
    active = runs[0].active_bounds[1:]
    if any(not np.array_equal(rec.active_bounds[1:], active) for rec in runs):
        return None
    return split_stats(np.min([rec.tick_time[1:] for rec in runs], axis=0), active)


def time_loop(task: TaskFile, robot: Robot, solver: str = "qp") -> dict[str, float]:
    """The whole per-tick cost of a user's loop over `Controller.step` driven by the task
    file: references, the ZMP estimate, checks, the tick; everything between two steps."""
    ctl = Controller.of_task(task, robot, solver)
    n = ctl.n_ticks or 0
    times = np.zeros(n)
    q = ctl.q0.copy()
    for k in range(n):
        start = time.perf_counter()
        q = ctl.step(q).q_next
        times[k] = time.perf_counter() - start
    return stats(times)


def time_floor(robot: Robot, q: np.ndarray, ticks: int) -> dict[str, float]:
    model, data = robot.model, robot.model.createData()
    frames = [robot.limbs[limb].frame_id for limb in LIMBS]
    times = np.zeros(ticks)
    for k in range(ticks):
        start = time.perf_counter()
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        pin.jacobianCenterOfMass(model, data, False)
        for frame in frames:
            pin.getFrameJacobian(model, data, frame, LWA)
        times[k] = time.perf_counter() - start
    return stats(times)


def time_placo(
    task: TaskFile, robot: Robot, repeats: int, period_s: float = 0.0
) -> tuple[dict[str, float], list[str]]:
    """placo's own loop on the references of a wbqp run of the same task (see module doc);
    with `period_s` > 0 [s] each tick waits for its period (`Pacer`)."""
    reference = run(task, robot, "fsem")  # where the references come from (not timed)
    results, problems = [], []
    for _ in range(repeats):
        pace = Pacer(period_s) if period_s > 0 else None
        stack = placo_stack(robot, task)
        wrapper, solver, frames, com = stack.wrapper, stack.solver, stack.frames, stack.com
        T = len(reference.q)
        times = np.zeros(T - 1)
        drift = 0.0
        held: dict[str, np.ndarray] = {}
        for k in range(T - 1):
            support = [f for i, f in enumerate(FEET) if reference.support[k + 1, i]]
            targets = {limb: reference.target_ref[k + 1, i] for i, limb in enumerate(LIMBS)}
            if pace is not None:
                pace()
            start = time.perf_counter()
            for limb, task_ in frames.items():
                if limb in support:
                    if limb not in held:
                        held[limb] = wrapper.get_T_world_frame(robot.limbs[limb].end_frame)
                    task_.configure(limb, "hard", 1.0)
                    task_.T_world_frame = held[limb]
                elif np.all(np.isfinite(targets[limb])):
                    held.pop(limb, None)
                    T_target = wrapper.get_T_world_frame(robot.limbs[limb].end_frame)
                    T_target[:3, 3] = targets[limb]
                    task_.configure(limb, "soft", WEIGHTS["target"])
                    task_.T_world_frame = T_target
                else:  # a foot or hand with no target: held where it is
                    if limb not in held:
                        held[limb] = wrapper.get_T_world_frame(robot.limbs[limb].end_frame)
                    task_.configure(limb, "soft", WEIGHTS["held" if limb in HANDS else "target"])
                    task_.T_world_frame = held[limb]
            com.target_world = reference.com_ref[k + 1]
            solver.solve(True)
            wrapper.update_kinematics()
            times[k] = time.perf_counter() - start
            for limb in support:
                now = wrapper.get_T_world_frame(robot.limbs[limb].end_frame)
                drift = max(drift, float(np.linalg.norm(now[:3, 3] - held[limb][:3, 3])))
        results.append(stats(times))
        problems = [f"support drift {drift:.2e} m"] if drift > 1e-6 else []
    return best(results), problems


SCALING_ROBOTS = ("g1", "talos", "g1_full", "talos_full", "romeo")
SCALING_TASK = """\
name: scaling_{robot}
robot: {robot}
dt: 0.005
phases:
  - duration: 1.5
    support: double
    targets:
      - {{limb: left_hand, offset: [0.1, 0.0, 0.05]}}
      - {{limb: right_hand, offset: [0.1, 0.0, 0.05]}}
"""


def scaling(repeats: int) -> list[dict[str, Any]]:
    """The QP and FSEM ticks on one motion (hands forward) for robots of growing nv."""
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for name in SCALING_ROBOTS:
            path = Path(folder) / f"{name}.yaml"
            path.write_text(SCALING_TASK.format(robot=name))
            task, robot = load_task(path)
            runs: dict[str, list[dict[str, float]]] = {"qp": [], "fsem": []}
            for _ in range(repeats):  # interleaved, as in `bench`
                for solver, results in runs.items():
                    results.append(time_wbqp(task, robot, solver, 1)[0])
            qp, fsem = best(runs["qp"]), best(runs["fsem"])
            rows.append({"robot": name, "nv": robot.model.nv, "qp": qp, "fsem": fsem})
    return rows


def time_planning(robot: Robot, repeats: int = 20) -> dict[str, float]:
    """Planning about 10 s of walking (footsteps, ZMP, CoM) from the nominal stance."""
    from wbqp.planning.footsteps import walk_duration
    from wbqp.planning.walk import WalkPlan
    from wbqp.taskfile import WalkConfig

    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, robot.q_nominal)
    feet = {foot: pin.SE3(data.oMf[robot.limbs[foot].frame_id]) for foot in FEET}
    com = pin.centerOfMass(robot.model, data, robot.q_nominal).copy()
    config = WalkConfig(distance=1.35, step_length=0.15)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        WalkPlan(config, robot, feet, com, "left_foot")
        times.append(time.perf_counter() - start)
    return {"walk_s": walk_duration(config), "plan_ms_median": float(np.median(times) * 1e3)}


def time_paced(
    task: TaskFile, robot: Robot, period_s: float, repeats: int
) -> tuple[dict[str, Any], list[str]]:
    """The QP's figures (`timed_figures`: split by active bounds) and placo's (`stats`) in
    loops that wait for their period [s] before each tick, the repeats interleaved, the best
    of each kept (`best`); and what the runs broke."""
    runs: dict[str, list[dict[str, Any]]] = {"qp": [], "placo": []}
    problems: list[str] = []
    for _ in range(repeats):
        timed, broke = timed_figures(run_timed(task, robot, "qp", period_s=period_s), "qp")
        placo, placo_broke = time_placo(task, robot, 1, period_s)
        runs["qp"].append(timed)
        runs["placo"].append(placo)
        problems += [f"qp: {p}" for p in broke] + [f"placo: {p}" for p in placo_broke]
    return {name: best(results) for name, results in runs.items()}, sorted(set(problems))


def bench(
    tasks_dir: Path | None = None,
    quick: bool = False,
    progress: Callable[[str], None] | None = None,
    period_ms: float = 0.0,
) -> dict[str, Any]:
    """Every stack and the scaling sweep. The repeats are interleaved (qp, fsem, placo and
    floor once each, then again), so a slow spell of the machine hits every solver alike.
    With `period_ms` > 0, also the QP's and placo's loops waiting for that period before each
    tick (`time_paced`), under "paced"."""
    tasks_dir = tasks_dir or _tasks_dir()
    repeats = 1 if quick else 3
    say = progress or (lambda _: None)
    out: dict[str, Any] = {"stacks": {}, "scaling": [], "problems": {}}
    for stack in stacks(tasks_dir):
        task, robot = load_task(stack.task)
        runs: dict[str, list[dict[str, float]]] = {
            "qp": [],
            "fsem": [],
            "placo": [],
            "floor": [],
            "loop": [],
        }
        qp_runs: list[RunRecord] = []
        for r in range(repeats):
            say(f"{stack.name}: qp's whole loop ({r + 1}/{repeats})")
            runs["loop"].append(time_loop(task, robot))
            for solver in ("qp", "fsem", "placo"):
                say(f"{stack.name}: {solver} ({r + 1}/{repeats})")
                if solver == "placo":
                    timed, problems = time_placo(task, robot, 1)
                else:
                    rec = run_timed(task, robot, solver)
                    timed, problems = timed_figures(rec, solver)
                    if solver == "qp":
                        qp_runs.append(rec)
                runs[solver].append(timed)
                _note(out, stack.name, solver, problems)
            runs["floor"].append(time_floor(robot, robot.q_nominal, 2000 if not quick else 300))
        row = {solver: best(results) for solver, results in runs.items()}
        for r in range(len(qp_runs), 1 if quick else TAIL_REPEATS):  # the tail's other runs
            say(f"{stack.name}: qp, for each tick's best ({r + 1}/{TAIL_REPEATS})")
            qp_runs.append(run_timed(task, robot, "qp"))
        steady = each_tick_best(qp_runs)
        if steady is None:
            _note(out, stack.name, "qp", ["the repeats held different bounds: no each_tick_best"])
        else:
            row["qp"]["each_tick_best"] = steady
        for backend in available_backends():
            say(f"{stack.name}: qp cascade on {backend}")
            row[f"qp-cascade[{backend}]"], problems = time_wbqp(
                task, robot, "qp", 1, backend=backend, unconstrained_first=False
            )
            _note(out, stack.name, f"qp-cascade[{backend}]", problems)
        out["stacks"][stack.name] = row
        if period_ms > 0:
            say(f"{stack.name}: qp and placo, each tick after a wait for its {period_ms:g} ms")
            paced, problems = time_paced(task, robot, period_ms * 1e-3, repeats)
            out.setdefault("paced", {"period_ms": period_ms, "stacks": {}})["stacks"][
                stack.name
            ] = paced
            _note(out, stack.name, "paced", problems)
    say("scaling sweep")
    out["scaling"] = scaling(repeats)
    out["planning"] = time_planning(load_task(tasks_dir / "walk.yaml")[1])
    out["machine"] = {
        "python": platform.python_version(),
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "pinocchio": pin.__version__,
    }
    return out


def _note(out: dict[str, Any], stack: str, solver: str, problems: list[str]) -> None:
    if problems:
        out["problems"][f"{stack}/{solver}"] = problems


def _tasks_dir() -> Path:
    for candidate in (ROOT / "tasks", Path(__file__).resolve().parent / "_data" / "tasks"):
        if candidate.is_dir():
            return candidate
    return ROOT / "tasks"

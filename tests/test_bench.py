"""The bench's pieces on a short task: timings are figures, never assertions; the checks of
the timed runs are."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from wbqp.bench import (
    WARMUP,
    Pacer,
    best,
    check,
    each_tick_best,
    reach_task,
    run_timed,
    split_stats,
    stats,
    time_floor,
    time_paced,
    time_placo,
    time_planning,
    time_wbqp,
    timed_figures,
)
from wbqp.taskfile import TaskFile, load_task

from .conftest import write_task

SHORT = """\
name: short
robot: talos
dt: 0.005
phases:
  - duration: 0.3
    support: double
    targets:
      - {limb: left_hand, offset: [0.05, 0.0, 0.05]}
"""


def task_ticks(task: TaskFile) -> int:
    return sum(round(phase.duration / task.dt) for phase in task.phases)  # type: ignore[union-attr]


def test_bench_pieces_time_and_check(tmp_path: Path) -> None:
    task, robot = load_task(write_task(tmp_path, SHORT))
    for solver in ("qp", "fsem"):
        figures, problems = time_wbqp(task, robot, solver, 1)
        assert 0 < figures["tick_us_median"] <= figures["tick_us_p95"] <= figures["tick_us_p99"]
        if solver == "qp":  # the ticks after the warm-up, split by active bounds
            free, active = figures["bounds_free"], figures["bounds_active"]
            assert free["ticks"] + active["ticks"] == task_ticks(task) - WARMUP
            for part in (free, active):
                if part["ticks"]:
                    assert part["tick_us_median"] <= part["tick_us_p99"] <= part["tick_us_max"]
        assert problems == []
    figures, problems = time_placo(task, robot, 1)
    assert 0 < figures["tick_us_median"] <= figures["tick_us_p95"] <= figures["tick_us_p99"]
    assert problems == []
    assert time_floor(robot, robot.q_nominal, 100)["tick_us_median"] > 0
    planning = time_planning(robot, repeats=2)
    assert planning["walk_s"] >= 10.0 and planning["plan_ms_median"] > 0


def test_each_tick_best_takes_the_shortest_time_of_each_tick(tmp_path: Path) -> None:
    """Over repeats of the same ticks: each tick's best time, split as split_stats does;
    runs that held different bounds are not the same ticks (None)."""
    import numpy as np

    task, robot = load_task(write_task(tmp_path, SHORT))
    runs = [run_timed(task, robot, "qp") for _ in range(2)]
    steady = each_tick_best(runs)
    assert steady is not None
    shortest = np.minimum(runs[0].tick_time[1:], runs[1].tick_time[1:])
    assert steady == split_stats(shortest, runs[0].active_bounds[1:])
    for rec in runs:
        assert steady["all"]["tick_us_max"] <= timed_figures(rec, "qp")[0]["all"]["tick_us_max"]
    runs[1].active_bounds[-1] += 1
    assert each_tick_best(runs) is None


def test_check_names_what_a_timed_run_broke() -> None:
    fine = {"failures": 0, "max_support_drift_m": 1e-9, "max_joint_limit_violation_rad": 0.0}
    assert check(fine, "qp") == []
    broken = {"failures": 2, "max_support_drift_m": 1e-3, "max_joint_limit_violation_rad": 1e-3}
    assert len(check(broken, "qp")) == 3 and len(check(broken, "fsem")) == 2
    assert stats(__import__("numpy").ones(50) * 1e-5)["tick_us_median"] == 10.0


def test_split_stats_part_the_ticks_by_active_bounds() -> None:
    import numpy as np

    ticks = np.concatenate([np.full(WARMUP, 1.0), np.full(30, 2e-5), np.full(10, 5e-4)])
    active = np.concatenate([np.zeros(WARMUP + 30, dtype=int), np.full(10, 3)])
    parts = split_stats(ticks, active)
    assert parts["bounds_free"]["ticks"] == 30 and parts["bounds_active"]["ticks"] == 10
    assert parts["bounds_free"]["tick_us_max"] == pytest.approx(20.0)
    assert parts["bounds_active"]["tick_us_median"] == pytest.approx(500.0)
    assert parts["all"]["ticks"] == 40 and parts["all"]["tick_us_median"] == pytest.approx(20.0)
    assert parts["all"]["tick_us_max"] == pytest.approx(500.0)


def test_best_keeps_each_part_from_the_repeat_where_it_is_fastest() -> None:
    """A slow spell on the stretch of bound ticks of the repeat with the best median over
    all ticks does not stand for the bound ticks: each part comes from its best repeat."""
    import numpy as np

    active = np.concatenate([np.zeros(WARMUP + 70, dtype=int), np.full(10, 2)])
    fast_free = np.concatenate([np.full(WARMUP + 70, 2e-5), np.full(10, 9e-5)])  # a slow spell
    fast_bound = np.concatenate([np.full(WARMUP + 70, 3e-5), np.full(10, 4e-5)])
    repeats = []
    for ticks in (fast_free, fast_bound):
        repeats.append(stats(ticks) | split_stats(ticks, active))
    kept = best(repeats)
    assert kept["tick_us_median"] == pytest.approx(20.0)  # the first repeat's, overall
    assert kept["all"] == repeats[0]["all"] and kept["bounds_free"] == repeats[0]["bounds_free"]
    assert kept["bounds_active"] == repeats[1]["bounds_active"]
    assert kept["bounds_active"]["tick_us_median"] == pytest.approx(40.0)
    assert best([{"tick_us_median": 2.0}, {"tick_us_median": 1.0}]) == {"tick_us_median": 1.0}


@pytest.mark.parametrize("robot", ["talos", "g1"])
def test_a_reach_task_is_a_task_file_of_its_robot(robot: str, tmp_path: Path) -> None:
    """bench/random_reaches.py's draws: a task file of the robot asked, both hands to their
    offsets, the acceleration limits where asked and none otherwise; with `smooth`, the
    jerk limits and the dynamics filter too."""
    left, right = np.array([0.2, 0.05, 0.1]), np.array([0.2, -0.05, 0.1])
    for limited in (True, False):
        for smooth in (False, True):
            text = reach_task("reach", left, right, limited, robot, smooth)
            task, loaded = load_task(write_task(tmp_path, text))
            assert task.robot == robot and loaded.name == robot
            targets = {t.limb: t.offset for t in task.phases[0].targets}  # type: ignore[union-attr]
            assert np.allclose(targets["left_hand"], left)
            assert np.allclose(targets["right_hand"], right)
            limits = (task.limits.acceleration, task.limits.braking, task.limits.jerk)
            smoothed = limited and smooth
            assert limits == (
                (20.0, 2.0, 2000.0 if smoothed else 0.0) if limited else (0.0, 20.0, 0.0)
            )
            assert task.controller.dynamics_filter == (1 if smoothed else 0)


def test_a_pacer_waits_for_each_period_and_keeps_its_schedule() -> None:
    """Five calls 3 ms apart take at least four periods; after a tick that overran its period
    (a 10 ms wait here) the next call returns at once, the schedule kept."""
    pace = Pacer(0.003)
    start = time.perf_counter()
    for _ in range(5):
        pace()
    assert time.perf_counter() - start >= 4 * 0.003
    time.sleep(0.010)
    late = time.perf_counter()
    pace()
    assert time.perf_counter() - late < 0.0015


def test_paced_loops_wait_outside_their_ticks_and_are_checked(tmp_path: Path) -> None:
    """`time_paced`: the QP's run and placo's loop each wait for the period before each tick
    (together at least twice the ticks' periods of wall time), the ticks timed without the
    wait, the QP's split by active bounds as in `timed_figures`, and the runs checked."""
    task, robot = load_task(write_task(tmp_path, SHORT))
    ticks, period = task_ticks(task), 0.004
    start = time.perf_counter()
    figures, problems = time_paced(task, robot, period, 1)
    assert time.perf_counter() - start >= 2 * (ticks - 2) * period
    assert problems == []
    qp, placo = figures["qp"], figures["placo"]
    assert qp["bounds_free"]["ticks"] + qp["bounds_active"]["ticks"] == ticks - WARMUP
    for part in (qp, placo):  # a tick with the wait in it would last over the period
        assert 0 < part["tick_us_median"] <= part["tick_us_p99"] < 0.5 * period * 1e6

"""`wbqp sweep` on a real dask.distributed cluster: a scheduler and workers started here as
processes on loopback (and once on the local cluster the command starts itself). Rows equal
single runs; a worker killed mid-sweep costs nothing but time; --resume keeps what is done
and runs the rest; bad grids exit 2 in one line; a refused combination is a bad_input row;
a fall in sim mode a failed one."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import pytest
import yaml

from wbqp.cli import main
from wbqp.run import run_task
from wbqp.sim.loop import Push, simulate_task
from wbqp.sweep import Sweep, load_sweep, sweep, write_table

from .conftest import write_task

SHORT = """\
name: short
robot: talos
dt: 0.005
controller: {kp: 1.0, kc: 6.0}
disturbance: {amplitude: 0.01, rate: 0.05, seed: 1}
phases:
  - duration: 0.6
    support: double
    com: {offset: [0.0, 0.0, -0.03]}
"""

STAND = """\
name: stand
robot: g1
dt: 0.005
controller: {kp: 4.0, kc: 6.0}
phases:
  - duration: 0.8
    support: double
"""

TIMING = {"tick_us_median", "tick_us_p95", "controller_us_median", "physics_us_median"}


@dataclass
class Cluster:
    address: str
    processes: dict[str, subprocess.Popen[bytes]]


def _start(args: list[str]) -> subprocess.Popen[bytes]:
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    return subprocess.Popen(
        [sys.executable, "-m", *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env
    )


def start_cluster(folder: Path, names: tuple[str, ...]) -> Cluster:
    """`dask scheduler` and one `dask worker` per name (no nanny: killing the process loses
    the worker), on 127.0.0.1; returns when every worker is registered."""
    from distributed import Client

    file = folder / "scheduler.json"
    scheduler = ["distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", "0"]
    procs = {"scheduler": _start([*scheduler, "--no-dashboard", "--scheduler-file", str(file)])}
    deadline = time.monotonic() + 60
    while not file.is_file() and time.monotonic() < deadline:
        time.sleep(0.1)
    address = json.loads(file.read_text())["address"]
    for name in names:
        worker = ["distributed.cli.dask_worker", address, "--name", name, "--nthreads", "1"]
        procs[name] = _start([*worker, "--no-nanny", "--no-dashboard", "--host", "127.0.0.1"])
    with Client(address, timeout=60) as client:
        client.wait_for_workers(len(names), timeout=120)
    return Cluster(address, procs)


def stop(cluster: Cluster) -> None:
    for proc in cluster.processes.values():
        proc.kill()
        proc.wait()


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Cluster]:
    running = start_cluster(tmp_path_factory.mktemp("dask"), ("a", "b"))
    yield running
    stop(running)


def write_sweep(folder: Path, task_text: str, grid: dict[str, list[Any]], **extra: Any) -> Path:
    write_task(folder, task_text, "task.yaml")
    path = folder / "sweep.yaml"
    path.write_text(yaml.safe_dump({"task": "task.yaml", "grid": grid, **extra}))
    return path


def single_run(spec: Sweep, row: dict[str, Any], folder: Path) -> dict[str, Any]:
    """The summary a single `wbqp run` / `wbqp sim` of the row's point gives."""
    point = tuple(row[key] for key in spec.keys)
    path = folder / f"point_{abs(hash(point))}.yaml"
    path.write_text(spec.task_text(point))
    options = spec.options(point)
    if spec.spec.mode == "run":
        return run_task(path, spec.spec.solver)[2]
    pushes = [Push.parse(p) for p in options["push"]]
    return simulate_task(path, spec.spec.solver, True, pushes)[2]


def assert_rows_equal_single_runs(spec: Sweep, rows: list[dict[str, Any]], folder: Path) -> None:
    for row in rows:
        if row["status"] == "bad_input":
            continue
        single = single_run(spec, row, folder)
        for key, value in single.items():
            if key in TIMING:
                continue
            mine = row[key]
            if isinstance(value, dict | list) and isinstance(mine, str):  # JSON in the table
                mine = json.loads(mine)
            assert mine == value, (key, mine, value)


def table(path: Path) -> list[dict[str, Any]]:
    return [dict(row) for row in pq.read_table(path).to_pylist()]


def test_a_sweep_on_a_loopback_cluster_equals_single_runs(cluster: Cluster, tmp_path: Path) -> None:
    grid = {"controller.kp": [0.5, 2.0, 7.0], "controller.kc": [6.0], "disturbance.seed": [1, 2]}
    path = write_sweep(tmp_path, SHORT, grid)
    out, plots = tmp_path / "table.parquet", tmp_path / "plots"
    args = ["sweep", str(path), "--out", str(out), "--scheduler", cluster.address]
    assert main([*args, "--quiet", "--plots", str(plots)]) == 0
    rows = table(out)
    assert [(r["controller.kp"], r["disturbance.seed"]) for r in rows] == [
        (0.5, 1), (0.5, 2), (2.0, 1), (2.0, 2), (7.0, 1), (7.0, 2)
    ]  # fmt: skip
    assert [r["status"] for r in rows] == ["ok"] * 4 + ["bad_input"] * 2
    assert all("k_p = 7" in r["message"] and "\n" not in r["message"] for r in rows[4:])
    assert all(r["message"] == "" and r["wall_s"] > 0 for r in rows[:4])
    assert rows[0]["max_com_error_m"] != rows[1]["max_com_error_m"]  # the seeds differ
    assert_rows_equal_single_runs(load_sweep(path), rows, tmp_path)
    assert (plots / "stability_map.png").stat().st_size > 10_000

    again = sweep(path, out, scheduler=cluster.address, resume=True)  # nothing left to run
    assert again.ran == 0 and again.kept == 6 and table(out) == rows
    spec = load_sweep(path)
    write_table(out, rows[:2], spec.keys)  # an interrupted sweep's table
    rest = sweep(path, out, scheduler=cluster.address, resume=True)
    assert rest.ran == 4 and rest.kept == 2
    resumed = table(out)
    assert resumed[:2] == rows[:2] and [r["status"] for r in resumed] == [r["status"] for r in rows]


def test_an_interrupted_sweep_keeps_its_rows_for_resume(cluster: Cluster, tmp_path: Path) -> None:
    """Interrupted after its second row (as Ctrl-C would, from the progress callback), a
    sweep leaves a whole table of the rows done; --resume runs only the others."""
    path = write_sweep(tmp_path, SHORT, {"disturbance.seed": [1, 2, 3, 4, 5, 6]})
    out = tmp_path / "table.parquet"

    def interrupt(done: int, total: int) -> None:
        if done == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sweep(path, out, scheduler=cluster.address, progress=interrupt)
    assert len(table(out)) == 2
    rest = sweep(path, out, scheduler=cluster.address, resume=True)
    assert rest.kept == 2 and rest.ran == 4
    assert [r["disturbance.seed"] for r in table(out)] == [1, 2, 3, 4, 5, 6]


def test_a_fall_in_sim_mode_is_a_failed_row(cluster: Cluster, tmp_path: Path) -> None:
    grid = {"options.push": ["0,10@0.2:0.1", "0,400@0.2:0.2"]}
    path = write_sweep(tmp_path, STAND, grid, mode="sim")
    out = tmp_path / "table.parquet"
    assert (
        main(["sweep", str(path), "--out", str(out), "--scheduler", cluster.address, "--quiet"])
        == 0
    )
    rows = table(out)
    assert [r["status"] for r in rows] == ["ok", "failed"]
    assert rows[1]["fell"] is True and "fell at t =" in rows[1]["message"]
    assert_rows_equal_single_runs(load_sweep(path), rows, tmp_path)


def test_a_worker_killed_mid_sweep_costs_no_row(tmp_path: Path) -> None:
    """Two workers; as soon as worker a runs a point its process is killed (SIGKILL): the
    scheduler runs a's points on b, and every row is there and equal to a single run."""
    from distributed import Client

    running = start_cluster(tmp_path, ("a", "b"))
    try:
        grid = {"controller.kp": [0.5, 1.0, 1.5, 2.0], "disturbance.seed": [1, 2]}
        path = write_sweep(tmp_path, SHORT, grid)
        out = tmp_path / "table.parquet"
        result: dict[str, Any] = {}
        worker = threading.Thread(
            target=lambda: result.update(done=sweep(path, out, scheduler=running.address))
        )
        with Client(running.address, timeout=30) as client:
            names = {
                info["name"]: addr for addr, info in client.scheduler_info()["workers"].items()
            }
            worker.start()
            deadline = time.monotonic() + 120
            while not client.processing().get(names["a"]) and time.monotonic() < deadline:
                time.sleep(0.02)
            assert client.processing().get(names["a"]), "worker a never got a point"
            running.processes["a"].send_signal(signal.SIGKILL)
        worker.join(timeout=600)
        assert not worker.is_alive()
        rows = result["done"].rows
        assert len(rows) == 8 and all(r["status"] == "ok" for r in rows)
        assert_rows_equal_single_runs(load_sweep(path), rows[::3], tmp_path)
    finally:
        stop(running)


def test_the_local_cluster_is_the_default(tmp_path: Path) -> None:
    path = write_sweep(tmp_path, SHORT, {"disturbance.seed": [1, 2]})
    out = tmp_path / "table.parquet"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "2", "--quiet"]) == 0
    assert [r["status"] for r in table(out)] == ["ok", "ok"]


@pytest.mark.parametrize(
    "path",
    sorted((Path(__file__).resolve().parent.parent / "examples").glob("sweep_*.yaml")),
    ids=lambda p: p.name,
)
def test_the_example_sweeps_load_and_every_point_is_a_task_file(path: Path, tmp_path: Path) -> None:
    """examples/sweep_*.yaml: each loads (each grid value checked against the schema), and
    each of its grid points is a task file of its own that loads, but for the gains map's
    unstable corner (k_p >= k_c), which the sweep reports as bad_input rows."""
    from wbqp.errors import TaskFileError
    from wbqp.taskfile import load_task

    loaded = load_sweep(path)
    texts = [loaded.task_text(point) for point in loaded.points()]
    refused = 0
    for i, text in enumerate(texts):
        try:
            task, _ = load_task(write_task(tmp_path, text, f"point_{i}.yaml"))
        except TaskFileError as exc:  # a bad_input row: the gains map's unstable corner
            assert "unstable" in str(exc), exc
            refused += 1
            continue
        assert task.name == yaml.safe_load(text)["name"]
    assert refused < len(texts) / 2
    tasked = [k for k in loaded.keys if not k.startswith("options.")]
    assert len(set(texts)) == (len(texts) if tasked else 1)  # each point its own task file


@pytest.mark.parametrize(
    "grid, words",
    [
        ({"controller.kpp": [1.0]}, ["grid.controller.kpp", "kpp"]),
        ({"controller.kp": []}, ["grid.controller.kp", "an empty list"]),
        ({"controller.kp": ["fast"]}, ["grid.controller.kp", "'fast'"]),
        ({"controller.kp": [-1.0]}, ["grid.controller.kp", "-1.0"]),
        ({"phases[3].duration": [1.0]}, ["grid.phases[3].duration", "1 entries"]),
        ({"options.push": ["0,40"]}, ["push"]),
        ({}, ["grid", "no keys"]),
        ({k: list(range(50)) for k in ("disturbance.seed", "qp.posture_gain", "dt")}, ["points"]),
    ],
)
def test_bad_grids_exit_2_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], grid: dict[str, Any], words: list[str]
) -> None:
    mode = {"mode": "sim"} if "options.push" in grid else {}
    path = write_sweep(tmp_path, SHORT, grid, **mode)
    out = tmp_path / "table.parquet"
    assert main(["sweep", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("wbqp: ") and "Traceback" not in err
    for word in words:
        assert word in err, err
    assert not out.exists()


def test_a_bad_sweep_file_or_scheduler_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write_sweep(tmp_path, SHORT, {"disturbance.seed": [1]}, mode="walk")
    out = tmp_path / "t.parquet"
    assert main(["sweep", str(path), "--out", str(out), "--quiet"]) == 2
    assert "mode" in capsys.readouterr().err
    path = write_sweep(tmp_path, SHORT, {"disturbance.seed": [1]})
    args = ["sweep", str(path), "--out", str(out), "--quiet", "--scheduler", "tcp://127.0.0.1:9"]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--scheduler" in err

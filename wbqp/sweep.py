"""`wbqp sweep` (docs/sweeps.md, ../shared/spec/sweep.md): one task file over every
combination of a grid of its fields, on dask.distributed.

Data flow: the sweep file -> its grid points in grid order (the last key varies fastest),
each the task file with the point's values set (`set_field`) -> one Dask task per point
(`run_point`, on a worker: the point's task file in a temporary folder, run by the same
`run_task` / `simulate_task` that `wbqp run` / `wbqp sim` call) -> one row per point ->
the table (`write_table`: whole, a temporary file then a rename).

Bad input: a sweep file that is not valid, a grid key that is not a field of the task file,
an empty list or a value its field does not take (checked alone, against the task file's
schema) stop the command before any work (exit 2). A combination that the full checks of
the task file refuse (gains unstable at its dt, a target out of reach, a push after the
run's end) is a row with status `bad_input` and the one-line message.

Dask: a worker is a long-lived process, so the compiled kernels load once per worker (the
first point of a disturbed walk takes 1.4 s, the next ones 0.27 s) and the robot models
are loaded in a few milliseconds. A worker lost while it held points costs only those: the
scheduler runs them again on another worker (a point's result does not depend on where it
ran). The table is rewritten whole every CHECKPOINT_S while the sweep runs, so that
`--resume` after an interrupted sweep keeps the rows done and runs the rest.
"""

from __future__ import annotations

import contextlib
import copy
import itertools
import json
import logging
import math
import os
import re
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import Field, Strict, ValidationError

from wbqp.errors import InputError, TaskFileError
from wbqp.outputs import write_atomic
from wbqp.schema import StrictModel, read_yaml, validate
from wbqp.taskfile import PHASE_TAGS, TaskFile

CHECKPOINT_S = 30.0  # the table is rewritten this often while a sweep runs [s]
MAX_POINTS = 100_000  # a grid of more points is refused (its list alone would fill memory)
CONNECT_TIMEOUT_S = 10.0  # for a scheduler named by --scheduler
OPTIONS = "options."  # grid keys that set an option per point (an addition: push sizes)
Real = Annotated[float, Field(allow_inf_nan=False)]


class SweepFileError(InputError):
    """A bad sweep file (exit code 2)."""


class SweepOptions(StrictModel):
    """Passed to every point."""

    push: list[Annotated[str, Strict()]] = Field(default_factory=list)  # sim: as `--push`
    open_loop: Annotated[bool, Strict()] = False  # sim: `--open-loop`
    timestep: Real | None = None  # sim: `--timestep` [s]
    qp_backend: Annotated[str, Strict()] | None = None  # run: `--qp-backend`


class SweepFile(StrictModel):
    task: Annotated[str, Strict()]  # relative to the sweep file
    mode: Literal["run", "sim"] = "run"
    solver: Literal["qp", "fsem", "placo"] = "qp"
    grid: dict[str, list[Any]]
    options: SweepOptions = SweepOptions()


_TOKEN = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


def set_field(data: dict[str, Any], path: str, value: Any) -> None:
    """data at the task-file field path (`controller.kp`, `phases[1].walk.step_length`) set
    to value, in place; missing mappings on the way are made. A path that cannot name a
    field raises KeyError with the reason."""
    node: Any = data
    parts = path.split(".")
    for n, part in enumerate(parts):
        match = _TOKEN.match(part)
        if match is None:
            raise KeyError(f"{part!r} is not a key or a key[index]")
        key, indices = match.group(1), [int(i) for i in re.findall(r"\d+", match.group(2))]
        last = n == len(parts) - 1
        if not isinstance(node, dict):
            raise KeyError(f"{'.'.join(parts[:n])} is not a mapping")
        if last and not indices:
            node[key] = value
            return
        if key not in node:
            if indices:
                raise KeyError(f"the task file has no {key}")
            node[key] = {}
        node = node[key]
        for k, i in enumerate(indices):
            if not isinstance(node, list) or i >= len(node):
                size = len(node) if isinstance(node, list) else 0
                raise KeyError(f"{key} has {size} entries, not {i + 1}")
            if last and k == len(indices) - 1:
                node[i] = value
                return
            node = node[i]


@dataclass(frozen=True)
class Sweep:
    """A loaded sweep file: its settings, the task file's parsed YAML and the grid points."""

    path: Path
    spec: SweepFile
    task_path: Path
    task_data: dict[str, Any]

    @property
    def keys(self) -> list[str]:
        return list(self.spec.grid)

    def points(self) -> list[tuple[Any, ...]]:
        """Every combination of the grid's values, in grid order (the last key fastest)."""
        return list(itertools.product(*self.spec.grid.values()))

    def task_text(self, point: Sequence[Any]) -> str:
        """The task file of a grid point, as YAML."""
        data = copy.deepcopy(self.task_data)
        for key, value in zip(self.keys, point, strict=True):
            if not key.startswith(OPTIONS):
                set_field(data, key, value)
        return yaml.safe_dump(data, sort_keys=False)

    def options(self, point: Sequence[Any]) -> dict[str, Any]:
        """The options of a grid point: the sweep's, with its `options.` keys set."""
        options = self.spec.options.model_dump()
        for key, value in zip(self.keys, point, strict=True):
            if key.startswith(OPTIONS):
                options[key[len(OPTIONS) :]] = _option(key, value)
        return options


def _option(key: str, value: Any) -> Any:
    """A grid value of an `options.` key as the option takes it (one push: a list of one)."""
    return [value] if key == f"{OPTIONS}push" and isinstance(value, str) else value


def load_sweep(path: Path) -> Sweep:
    """Read and check a sweep file (module docstring: what is refused here)."""
    spec = validate(SweepFile, read_yaml(path, SweepFileError), path, SweepFileError)
    task_path = (path.parent / spec.task).resolve()
    task_data = read_yaml(task_path, TaskFileError)
    if not isinstance(task_data, dict):
        raise SweepFileError(path, "task", f"{spec.task!r}, not a task file", "a task file")
    validate(TaskFile, task_data, task_path, TaskFileError, PHASE_TAGS)
    if not spec.grid:
        raise SweepFileError(path, "grid", "no keys", "at least one task-file field path")
    size = math.prod(len(values) for values in spec.grid.values())
    if size > MAX_POINTS:
        raise SweepFileError(path, "grid", f"{size:.3g} points", f"at most {MAX_POINTS}")
    for key, values in spec.grid.items():
        field = f"grid.{key}"
        if not values:
            raise SweepFileError(path, field, "an empty list", "at least one value")
        for value in values:
            if key.startswith(OPTIONS):
                try:
                    SweepOptions.model_validate(
                        {**spec.options.model_dump(), key[len(OPTIONS) :]: _option(key, value)}
                    )
                except ValidationError as exc:
                    raise SweepFileError(
                        path,
                        field,
                        repr(value),
                        f"a value of that option ({exc.errors()[0]['msg']})",
                    ) from None
                continue
            data = copy.deepcopy(task_data)
            try:
                set_field(data, key, value)
            except KeyError as exc:
                raise SweepFileError(
                    path, field, exc.args[0], "a field path of the task file"
                ) from None
            try:
                validate(TaskFile, data, task_path, TaskFileError, PHASE_TAGS)
            except TaskFileError as exc:
                raise SweepFileError(
                    path,
                    field,
                    f"{value!r} ({exc.found})",
                    f"a value of that field: {exc.expected}",
                ) from None
    pushes = [*spec.options.push]
    for value in spec.grid.get(f"{OPTIONS}push", []):
        pushes += _option(f"{OPTIONS}push", value)
    if spec.mode == "sim":
        from wbqp.sim.loop import Push

        for push in pushes:
            Push.parse(push)
    elif (
        pushes
        or spec.options.open_loop
        or spec.options.timestep is not None
        or any(spec.grid.get(f"{OPTIONS}open_loop", []))
        or any(v is not None for v in spec.grid.get(f"{OPTIONS}timestep", []))
    ):
        raise SweepFileError(path, "options", "sim options in a run sweep", "mode: sim")
    return Sweep(path, spec, task_path, task_data)


def run_point(
    task_text: str, name: str, mode: str, solver: str, options: dict[str, Any]
) -> dict[str, Any]:
    """One grid point, on a worker: its status, message, the run's summary and wall time
    (../shared/spec/sweep.md). `name` is the task file's name, for messages."""
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="wbqp-sweep-") as folder:
        path = Path(folder) / name
        path.write_text(task_text)
        try:
            if mode == "run":
                from wbqp.run import run_task

                rec, _, summary = run_task(path, solver, options.get("qp_backend"))
                failed = rec.abort_reason if rec.aborted else ""
            else:
                from wbqp.sim import DEFAULT_TIMESTEP_S
                from wbqp.sim.loop import Push, simulate_task

                pushes = [Push.parse(p) for p in options.get("push", [])]
                timestep = options.get("timestep") or DEFAULT_TIMESTEP_S
                sim, _, summary = simulate_task(
                    path, solver, not options.get("open_loop", False), pushes, timestep
                )
                failed = (
                    f"fell at t = {sim.fall_time_s:.3f} s ({sim.fall_cause})" if sim.fell else ""
                )
        except InputError as exc:
            message = str(exc).replace(str(path), name)
            return {
                "status": "bad_input",
                "message": message,
                "wall_s": time.perf_counter() - start,
            }
    status = "failed" if failed else "ok"
    return {"status": status, "message": failed, **summary, "wall_s": time.perf_counter() - start}


def table_rows(
    keys: Sequence[str], points: Sequence[tuple[Any, ...]], results: dict[int, dict[str, Any]]
) -> list[dict[str, Any]]:
    """The rows of the done points, in grid order: the grid values, then the result."""
    return [
        {**dict(zip(keys, points[i], strict=True)), **results[i]}
        for i in range(len(points))
        if i in results
    ]


def _column(values: list[Any]) -> tuple[Any, list[Any]]:
    """A pyarrow type for a column's values, and the values in it (None: null; mappings,
    lists and mixed types as JSON text)."""
    import pyarrow as pa

    present = [v for v in values if v is not None]
    if present and all(isinstance(v, bool) for v in present):
        return pa.bool_(), values
    if present and all(isinstance(v, int) and not isinstance(v, bool) for v in present):
        return pa.int64(), values
    if present and all(isinstance(v, int | float) and not isinstance(v, bool) for v in present):
        return pa.float64(), [None if v is None else float(v) for v in values]
    if all(isinstance(v, str) for v in present):
        return pa.string(), values
    return pa.string(), [None if v is None else json.dumps(v, sort_keys=True) for v in values]


def write_table(path: Path, rows: list[dict[str, Any]], keys: Sequence[str]) -> None:
    """The rows as a Parquet table at `path`, whole or not at all; columns: the grid keys,
    status, message, the summary's keys as first met, wall_s."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    names = [*keys, "status", "message"]
    for row in rows:
        names += [k for k in row if k not in names and k != "wall_s"]
    names.append("wall_s")
    columns, fields = [], []
    for name in names:
        kind, values = _column([row.get(name) for row in rows])
        columns.append(pa.array(values, type=kind))
        fields.append(pa.field(name, kind))
    table = pa.Table.from_arrays(columns, schema=pa.schema(fields))
    write_atomic(path, lambda f: pq.write_table(table, f))


def read_table(path: Path, keys: Sequence[str], option: str = "--resume") -> list[dict[str, Any]]:
    """The rows of an earlier table of this sweep (for --resume)."""
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except (OSError, ValueError) as exc:
        raise InputError(
            None, option, f"{str(path)!r}, not a Parquet table ({exc})", "this sweep's table"
        ) from None
    missing = [k for k in [*keys, "status"] if k not in table.column_names]
    if missing:
        raise InputError(
            None,
            option,
            f"{str(path)!r} without the columns {missing}",
            "a table of this sweep's grid",
        )
    return [_decoded(row) for row in table.to_pylist()]


def _decoded(row: dict[str, Any]) -> dict[str, Any]:
    """A row as read back: JSON text where the table holds mappings or lists."""
    out = {}
    for key, value in row.items():
        if isinstance(value, str) and value[:1] in "{[":
            with contextlib.suppress(ValueError):
                value = json.loads(value)
        out[key] = value
    return out


@dataclass
class SweepResult:
    rows: list[dict[str, Any]]
    ran: int  # points run by this call
    kept: int  # points kept from an earlier table (--resume)
    workers: int
    wall_s: float


def sweep(
    path: Path,
    out: Path,
    scheduler: str | None = None,
    workers: int | None = None,
    resume: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> SweepResult:
    """Run the sweep file at `path` (module docstring) and write its table at `out`: on the
    dask scheduler at `scheduler`, or on a local cluster of `workers` processes (default:
    the number of cores)."""
    start = time.perf_counter()
    spec = load_sweep(path)
    keys, points = spec.keys, spec.points()
    results: dict[int, dict[str, Any]] = {}
    if resume and out.is_file():
        index = {_key(p): i for i, p in enumerate(points)}
        for row in read_table(out, keys):
            i = index.get(_key(tuple(row[k] for k in keys)))
            if i is not None:
                results[i] = {k: v for k, v in row.items() if k not in keys}
    kept = len(results)
    todo = [i for i in range(len(points)) if i not in results]
    if not todo:
        write_table(out, table_rows(keys, points, results), keys)
        return SweepResult(
            table_rows(keys, points, results), 0, kept, 0, time.perf_counter() - start
        )
    client, cluster = _connect(scheduler, workers)
    try:
        from distributed import as_completed

        name, s = spec.task_path.name, spec.spec
        futures = {
            client.submit(
                run_point,
                spec.task_text(points[i]),
                name,
                s.mode,
                s.solver,
                spec.options(points[i]),
                pure=False,
            ): i
            for i in todo
        }
        n_workers = len(client.scheduler_info()["workers"])
        last = time.perf_counter()
        completed = as_completed(futures)  # type: ignore[no-untyped-call]
        try:
            for done, future in enumerate(completed, start=1):
                results[futures[future]] = future.result()
                if progress is not None:
                    progress(kept + done, len(points))
                if time.perf_counter() - last > CHECKPOINT_S:
                    write_table(out, table_rows(keys, points, results), keys)
                    last = time.perf_counter()
        except BaseException:  # interrupted (Ctrl-C, SIGTERM): the rows done, for --resume
            write_table(out, table_rows(keys, points, results), keys)
            raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    rows = table_rows(keys, points, results)
    write_table(out, rows, keys)
    return SweepResult(rows, len(todo), kept, n_workers, time.perf_counter() - start)


def _key(values: tuple[Any, ...]) -> str:
    return json.dumps(values, sort_keys=True)


def _connect(scheduler: str | None, workers: int | None) -> tuple[Any, Any]:
    """A dask client on the scheduler, or on a new local cluster (and that cluster)."""
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            return Client(scheduler, timeout=CONNECT_TIMEOUT_S), None  # type: ignore[no-untyped-call]
        except (OSError, TimeoutError, ValueError) as exc:
            raise InputError(
                None,
                "--scheduler",
                f"{scheduler!r} ({type(exc).__name__}: {exc})".split("\n")[0],
                "the address of a running dask scheduler (tcp://HOST:PORT)",
            ) from None
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(  # type: ignore[no-untyped-call]
        n_workers=n,
        threads_per_worker=1,
        processes=True,
        dashboard_address=":0",  # any free port: nothing is served from it
        silence_logs=logging.ERROR,
    )
    return Client(cluster), cluster  # type: ignore[no-untyped-call]

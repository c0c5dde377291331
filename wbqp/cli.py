"""The `wbqp` command. Typed errors become one line on stderr: exit 2 for bad input."""

from __future__ import annotations

import contextlib
import math
import os
import signal
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar

import click
import numba
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from wbqp.control.stability import GainReport
from wbqp.controller import SOLVERS
from wbqp.errors import InputError, WbqpError
from wbqp.outputs import check_outputs, is_stdout, stdout_to_stderr, write_json
from wbqp.record import (
    Measures,
    RunRecord,
    footprint_corners,
    run_arrays,
    sim_as_run,
    write_npz,
)
from wbqp.run import run_task
from wbqp.signals import Interrupted, install, interrupted_in, restore
from wbqp.sim import DEFAULT_TIMESTEP_S

out = Console(soft_wrap=True)  # a message is one line, whatever the width (tables lay out)


class RunStoppedError(WbqpError):
    """A run that stopped before its end (exit code 1); its files hold the good ticks."""


class FiniteFloat(click.ParamType):  # type: ignore[type-arg]
    """A finite number, optionally > `above` (NaN and inf refused)."""

    name = "number"

    def __init__(self, above: float | None = None) -> None:
        self.above = above

    def convert(
        self, value: Any, param: click.Parameter | None, ctx: click.Context | None
    ) -> float:
        try:
            x = float(value)
        except (TypeError, ValueError):
            self.fail(f"{value!r} is not a number", param, ctx)
        if not math.isfinite(x):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        if self.above is not None and not x > self.above:
            self.fail(f"{value!r} is not above {self.above:g}", param, ctx)
        return x


@contextlib.contextmanager
def console_off_stdout(json_path: Path | None) -> Iterator[None]:
    """With `--json -`, everything else (tables, messages, meshcat's URL) on stderr."""
    if not is_stdout(json_path):
        yield
        return
    saved = out._file  # None: whatever sys.stdout is at each print
    out.file = sys.stderr
    try:
        with stdout_to_stderr():
            yield
    finally:
        out._file = saved


def check_view(view: dict[str, Any]) -> None:
    """The viewer's options make sense before anything runs: --viz-url answers."""
    if view["viz_url"]:
        from wbqp.viz.viewer import check_viewer_url

        check_viewer_url(view["viz_url"])


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="wbqp")
def app() -> None:
    """Whole-body balance control of humanoid robots: the CoM Jacobian with fully specified
    embedded motions, and a strict-priority QP with joint limits."""


task_argument = click.argument("task", type=click.Path(path_type=Path))
F = TypeVar("F", bound=Callable[..., Any])


def json_option(help_text: str) -> Callable[[F], F]:
    """--json FILE ('-' for standard output), as json_path."""
    return click.option("--json", "json_path", type=click.Path(path_type=Path), help=help_text)


def _progress(enabled: bool) -> Any:
    """A rich progress bar on a terminal, nothing otherwise."""
    if not (enabled and sys.stdout.isatty()):
        return None
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        TimeRemainingColumn(),
        console=out,
        transient=True,
    )


def execute(
    task_path: Path, solver: str, show_progress: bool = True, qp_backend: str | None = None
) -> tuple[RunRecord, Measures, dict[str, Any]]:
    """`wbqp.run.run_task`, with a progress bar on a terminal."""
    bar = _progress(show_progress)
    if bar is None:
        return run_task(task_path, solver, qp_backend)
    with bar:
        job = bar.add_task(escape(f"{solver} {task_path.name}"), total=None)
        return run_task(
            task_path, solver, qp_backend, lambda k, n: bar.update(job, completed=k, total=n)
        )


SUMMARY_ROWS = (
    ("ticks", "ticks", "{:d}"),
    ("tick median / p95 \\[us]", ("tick_us_median", "tick_us_p95"), "{:.1f} / {:.1f}"),
    ("max CoM error \\[mm]", "max_com_error_m", "{:.3f}", 1e3),
    ("max support drift \\[mm]", "max_support_drift_m", "{:.2e}", 1e3),
    (
        "max / final target error \\[mm]",
        ("max_target_error_m", "final_target_error_m"),
        "{:.3f} / {:.3f}",
        1e3,
    ),
    ("max joint limit violation \\[rad]", "max_joint_limit_violation_rad", "{:.2e}"),
    ("max velocity ratio", "max_velocity_ratio", "{:.3f}"),
    ("min ZMP margin \\[mm]", "min_zmp_margin_m", "{:.1f}", 1e3),
    ("max gravity load / effort", "max_gravity_load", "{:.2f}"),
    ("failures", "failures", "{:d}"),
)


def _cell(s: dict[str, Any], keys: str | tuple[str, ...], fmt: str, scale: float = 1.0) -> str:
    names = (keys,) if isinstance(keys, str) else keys
    if any(s[k] is None for k in names):
        return "-"
    values = [s[k] * scale if isinstance(s[k], float) else s[k] for k in names]
    return fmt.format(*values)


def summary_table(summaries: dict[str, dict[str, Any]], title: str) -> Table:
    table = Table(title=title)
    table.add_column("")
    for name in summaries:
        table.add_column(name, justify="right")
    for label, keys, fmt, *scale in SUMMARY_ROWS:
        table.add_row(label, *(_cell(s, keys, fmt, *scale) for s in summaries.values()))
    return table


def report_over_effort(s: dict[str, Any], what: str) -> None:
    """Say which joints' gravity load passed their effort (`gravity_over_effort`), at
    `what` (the planned motion, the servos' targets)."""
    if s["gravity_over_effort"]:
        joints = ", ".join(
            f"{escape(name)} from {info['from_s']:.2f} s (up to {info['ratio_max']:.2f} x)"
            for name, info in s["gravity_over_effort"].items()
        )
        out.print(f"[yellow]over effort[/] ({s['solver']}, gravity at {what}): {joints}")


def report_unmet(s: dict[str, Any]) -> None:
    """Say which tasks were not met, by how much, which limits were active, and which
    joints the motion asks more than their effort of, against gravity alone."""
    for name, info in s["unmet_tasks"].items():
        out.print(
            f"[yellow]not met[/] ({s['solver']}): {escape(name)}, largest velocity residual "
            f"{info['max_residual']:.3g} (m/s or rad/s) over {info['ticks']} ticks"
        )
    if s["failures"]:
        out.print(
            f"[red]{s['failures']} failed ticks[/] ({s['solver']}, held still), "
            f"first at {escape(s['first_failure'])}"
        )
    if s["active_limits"]:
        joints = ", ".join(f"{j} ({n} ticks)" for j, n in s["active_limits"].items())
        out.print(f"[yellow]limits reached[/] ({s['solver']}): {joints}")
    report_over_effort(s, "the planned motion")


def viewer_options(command: Any) -> Any:
    """--viz, --viz-url, --speed, --hold, --html: shared by run and replay."""
    for option in reversed(
        [
            click.option("--viz", is_flag=True, help="play the run in meshcat (prints its URL)"),
            click.option("--viz-url", help="connect to this meshcat server (zmq URL) instead"),
            click.option(
                "--speed",
                type=click.FloatRange(min=0.01),
                default=1.0,
                show_default=True,
                help="playback speed",
            ),
            click.option(
                "--hold",
                is_flag=True,
                help="keep the meshcat server open after playing (Ctrl-C ends)",
            ),
            click.option(
                "--html",
                "html_path",
                type=click.Path(path_type=Path),
                help="write an offline HTML recording",
            ),
        ]
    ):
        command = option(command)
    return command


def show(
    track: Any, viz: bool, viz_url: str | None, speed: float, hold: bool, html_path: Path | None
) -> None:
    """Play a track live and/or write it as an HTML recording."""
    from wbqp.viz.viewer import open_viewer, play, write_html

    if html_path is not None:
        write_html(track, html_path)
        out.print(f"recording: {escape(str(html_path))}")
    if viz or viz_url:
        vis = open_viewer(viz_url)
        out.print(f"meshcat: {escape(vis.url())}")
        play(track, vis, speed)
        if hold:
            out.print("holding the viewer open; Ctrl-C ends")
            try:
                while True:
                    time.sleep(1.0)
            except KeyboardInterrupt:
                pass


@app.command("run")
@task_argument
@click.option(
    "--solver", type=click.Choice(SOLVERS), default="qp", show_default=True, help="resolution"
)
@click.option(
    "--qp-backend",
    help="active-set (default), or the cascade on daqp, proxsuite or another qpsolvers solver "
    "(overrides qp.backend)",
)
@click.option("--out", "out_path", type=click.Path(path_type=Path), help="write the run (npz)")
@json_option("write the summary (JSON; - for stdout)")
@click.option("--quiet", is_flag=True, help="no summary table")
@click.option("--plots", "plots_dir", type=click.Path(path_type=Path), help="write PNG plots here")
@viewer_options
def run_command(
    task: Path,
    solver: str,
    qp_backend: str | None,
    out_path: Path | None,
    json_path: Path | None,
    quiet: bool,
    plots_dir: Path | None,
    **view: Any,
) -> None:
    """Run TASK with one solver; write the npz and JSON of docs/run-output.md."""
    html_path = view["html_path"]
    check_outputs(
        {"--out": out_path, "--json": json_path, "--html": html_path}, {"--plots": plots_dir}
    )
    check_view(view)
    view["viz"] = view["viz"] or bool(view["viz_url"])
    with console_off_stdout(json_path):
        rec, measures, s = execute(task, solver, not quiet, qp_backend)
        if out_path is not None:
            write_npz(out_path, rec, measures)
        if plots_dir is not None:
            from wbqp.viz.plots import compare_plots

            compare_plots({solver: (rec, measures)}, plots_dir)
    write_json(json_path, s)
    with console_off_stdout(json_path):
        if view["viz"] or html_path is not None:
            from wbqp.viz.viewer import Track

            arrays = run_arrays(rec, measures)
            show(Track.from_arrays(rec.robot, arrays, footprint_corners(rec)), **view)
        if not quiet:
            out.print(summary_table({solver: s}, escape(f"{task.name} on {s['robot']}")))
            report_unmet(s)
    if rec.aborted:
        raise RunStoppedError(
            f"the run stopped at {rec.abort_reason}; its files hold the ticks before"
        )


SIM_ROWS = (
    ("ticks", "ticks", "{:d}"),
    (
        "CoP - p_d RMS / max \\[mm]",
        ("cop_ref_error_rms_m", "cop_ref_error_max_m"),
        "{:.1f} / {:.1f}",
        1e3,
    ),
    ("min CoP margin \\[mm]", "min_cop_margin_m", "{:.1f}", 1e3),
    ("max foot slip \\[mm]", "foot_slip_max_m", "{:.2f}", 1e3),
    ("max base error \\[mm]", "base_error_max_m", "{:.1f}", 1e3),
    ("max joint tracking error \\[rad]", "joint_tracking_error_max_rad", "{:.4f}"),
    ("torque saturation", "torque_saturation_ratio", "{:.4f}"),
    (
        "controller / physics \\[us]",
        ("controller_us_median", "physics_us_median"),
        "{:.0f} / {:.0f}",
    ),
)


@app.command("sim")
@task_argument
@click.option(
    "--solver", type=click.Choice(SOLVERS), default="qp", show_default=True, help="resolution"
)
@click.option("--open-loop", is_flag=True, help="play `wbqp run`'s configurations instead")
@click.option(
    "--push",
    "pushes",
    multiple=True,
    metavar="FX,FY@T:DURATION",
    help="a force [N] on the pelvis from T for DURATION [s] (repeatable)",
)
@click.option(
    "--timestep",
    type=FiniteFloat(above=0.0),
    default=DEFAULT_TIMESTEP_S,
    show_default=True,
    help="physics step [s]",
)
@click.option("--out", "out_path", type=click.Path(path_type=Path), help="write the run (npz)")
@json_option("write the summary (JSON; - for stdout)")
@click.option(
    "--html", "html_path", type=click.Path(path_type=Path), help="write an offline HTML recording"
)
@click.option("--plots", "plots_dir", type=click.Path(path_type=Path), help="write PNG plots here")
@click.option("--quiet", is_flag=True, help="no summary table")
def sim_command(
    task: Path,
    solver: str,
    open_loop: bool,
    pushes: tuple[str, ...],
    timestep: float,
    out_path: Path | None,
    json_path: Path | None,
    html_path: Path | None,
    plots_dir: Path | None,
    quiet: bool,
) -> None:
    """Run TASK on MuJoCo, closing the loop on the simulated robot (docs/sim-output.md)."""
    from wbqp.sim.loop import Push, simulate_task
    from wbqp.sim.record import write_sim_npz

    parsed = [Push.parse(p) for p in pushes]
    check_outputs(
        {"--out": out_path, "--json": json_path, "--html": html_path}, {"--plots": plots_dir}
    )
    with console_off_stdout(json_path):
        bar = _progress(not quiet)
        if bar is None:
            rec, measures, s = simulate_task(task, solver, not open_loop, parsed, timestep)
        else:
            with bar:
                job = bar.add_task(escape(f"sim {solver} {task.name}"), total=None)
                rec, measures, s = simulate_task(
                    task, solver, not open_loop, parsed, timestep,
                    lambda k, n: bar.update(job, completed=k, total=n),
                )  # fmt: skip
        if out_path is not None:
            write_sim_npz(out_path, rec, measures)
        if plots_dir is not None:
            from wbqp.viz.plots import sim_plots

            sim_plots(rec, measures, plots_dir)
    write_json(json_path, s)
    with console_off_stdout(json_path):
        if html_path is not None:
            from wbqp.sim.record import sim_arrays
            from wbqp.viz.viewer import Track, write_html

            arrays = sim_as_run(sim_arrays(rec, measures))
            write_html(Track.from_arrays(rec.robot, arrays, arrays["footprints"]), html_path)
            out.print(f"recording: {escape(str(html_path))}")
        if not quiet:
            loop = "open loop" if open_loop else "closed loop"
            table = Table(title=escape(f"{task.name} on {s['robot']}, MuJoCo, {loop}"))
            table.add_column("")
            table.add_column(escape(solver), justify="right")
            for label, keys, fmt, *scale in SIM_ROWS:
                table.add_row(label, _cell(s, keys, fmt, *scale))
            out.print(table)
            report_over_effort(s, "the servos' targets")
    if rec.fell:
        raise RunStoppedError(
            f"the robot fell at t = {rec.fall_time_s:.3f} s ({rec.fall_cause}); its files hold "
            "the run up to 0.5 s after"
        )


@app.command("compare")
@task_argument
@json_option("write {solver: summary} (JSON; - for stdout)")
@click.option(
    "--plots", "plots_dir", type=click.Path(path_type=Path), help="write PNG plots into this folder"
)
@click.option("--quiet", is_flag=True, help="no table")
def compare_command(
    task: Path, json_path: Path | None, plots_dir: Path | None, quiet: bool
) -> None:
    """Run TASK with qp, fsem and placo; print one table, a row per solver."""
    check_outputs({"--json": json_path}, {"--plots": plots_dir})
    summaries: dict[str, dict[str, Any]] = {}
    records = {}
    with console_off_stdout(json_path):
        for solver in SOLVERS:
            rec, measures, s = execute(task, solver, not quiet)
            summaries[solver] = s
            records[solver] = (rec, measures)
        if plots_dir is not None:
            from wbqp.viz.plots import compare_plots

            compare_plots(records, plots_dir)
    write_json(json_path, summaries)
    with console_off_stdout(json_path):
        if not quiet:
            title = escape(f"{task.name} on {summaries['qp']['robot']}")
            out.print(summary_table(summaries, title))
            for s in summaries.values():
                report_unmet(s)
    aborted = [f"{name} at {rec.abort_reason}" for name, (rec, _) in records.items() if rec.aborted]
    if aborted:
        raise RunStoppedError(f"runs stopped early: {'; '.join(aborted)}")


@app.command("gains")
@click.option("--kp", type=FiniteFloat(), required=True, help="ZMP gain k_p [1/s]")
@click.option("--kc", type=FiniteFloat(), required=True, help="CoM gain k_c [1/s]")
@click.option("--cz", type=FiniteFloat(above=0.0), required=True, help="CoM height c_z [m]")
@click.option("--dt", type=FiniteFloat(above=0.0), help="control period [s]: the sampled loop too")
@click.option(
    "--beta", type=FiniteFloat(), default=0.0, show_default=True, help="beta of (31)-(32)"
)
@click.option(
    "--gamma", type=FiniteFloat(), default=0.0, show_default=True, help="gamma of (31)-(32)"
)
@json_option("write the verdicts (JSON; - for stdout)")
@click.option(
    "--plot", "plot_path", type=click.Path(path_type=Path), help="draw the (k_p, k_c) plane (PNG)"
)
def gains_command(
    kp: float,
    kc: float,
    cz: float,
    dt: float | None,
    beta: float,
    gamma: float,
    json_path: Path | None,
    plot_path: Path | None,
) -> None:
    """Stability of the posture controller for gains KP, KC: the paper's condition (31)-(32),
    what the Lyapunov bound (38) supports, the exact condition, and with --dt the sampled
    loop's (docs/stability.md)."""
    check_outputs({"--json": json_path, "--plot": plot_path}, {})
    report = GainReport(kp, kc, cz, beta, gamma, dt).as_dict()
    write_json(json_path, report)
    if plot_path is not None:
        from wbqp.viz.plots import gains_plane

        gains_plane(report, plot_path)
    if is_stdout(json_path):
        return
    yes = {True: "[green]stable[/]", False: "[red]not shown stable[/]"}
    w = report["omega_n"]
    out.print(f"w_n = {w:.3f} 1/s  (c_z = {cz} m)")
    paper, lyap = yes[report["paper_condition"]], yes[report["lyapunov_condition"]]
    out.print(f"paper (31)-(32): {paper}  (k_c > {w:.3f}, 0 < k_p < {report['paper_kp_max']:.3f})")
    out.print(
        f"Lyapunov (38):   {lyap}  (k_c > {w:.3f}, 0 < k_p < {report['lyapunov_kp_max']:.3f})"
    )
    exact = "[green]stable[/]" if report["exact_stable"] else "[red]unstable[/]"
    out.print(f"exact (33)-(35): {exact}  (0 <= k_p < k_c)")
    if dt is not None:
        verdict = "[green]stable[/]" if report["discrete_stable"] else "[red]unstable[/]"
        why = report["discrete_reason"] or "k_c dt < 2 and (k_c - k_p) dt < 2 + 4 k_p/(w_n^2 dt)"
        out.print(f"sampled at {dt:g} s: {verdict}  ({escape(why)})")


@app.command("replay")
@click.argument("run_file", type=click.Path(path_type=Path))
@viewer_options
def replay_command(run_file: Path, **view: Any) -> None:
    """Replay a saved run (RUN.npz of `wbqp run --out`) in meshcat or as HTML."""
    from wbqp.viz.viewer import Track

    if not (view["viz"] or view["viz_url"] or view["html_path"]):
        raise InputError(None, "replay", "neither --viz, --viz-url nor --html", "one of them")
    check_outputs({"--html": view["html_path"]}, {})
    check_view(view)
    show(Track.from_npz(run_file), **view)


@app.command("bench")
@json_option("write the figures (JSON; - for stdout)")
@click.option("--quick", is_flag=True, help="one repeat instead of three")
@click.option(
    "--period",
    "period_ms",
    type=click.FloatRange(min=0.0, min_open=True, max=100.0),
    help="also time qp and placo in loops that wait for this period before each tick [ms]",
)
def bench_command(json_path: Path | None, quick: bool, period_ms: float | None) -> None:
    """Tick times of qp (each backend), fsem, placo and the kinematics floor, same stacks."""
    from wbqp.bench import PARTS, bench

    check_outputs({"--json": json_path}, {})
    bar = _progress(True)
    options: dict[str, Any] = {"quick": quick, "period_ms": period_ms or 0.0}
    if bar is None:
        result = bench(**options)
    else:
        with bar:
            job = bar.add_task("bench", total=None)
            result = bench(**options, progress=lambda what: bar.update(job, description=what))
    write_json(json_path, result)
    if is_stdout(json_path):
        return
    for name, row in result["stacks"].items():
        table = Table(title=name)
        for column in ("solver", "median [us]", "p95 [us]", "p99 [us]", "/ placo", "/ floor"):
            table.add_column(escape(column), justify="right")
        placo, floor = row["placo"]["tick_us_median"], row["floor"]["tick_us_median"]
        for solver, figures in row.items():
            median = figures["tick_us_median"]
            table.add_row(
                escape(solver),
                f"{median:.1f}",
                f"{figures['tick_us_p95']:.1f}",
                f"{figures['tick_us_p99']:.1f}",
                f"{median / placo:.2f}",
                f"{median / floor:.1f}",
            )
        out.print(table)
        parts = [(row["qp"][part], part.replace("_", "-")) for part in PARTS]
        if "each_tick_best" in row["qp"]:
            steady = row["qp"]["each_tick_best"]["all"]
            parts.append((steady, "all, each tick's best of the QP's runs,"))
        for figures, name in parts:
            if figures["ticks"]:
                ratio = figures["tick_us_p99"] / figures["tick_us_median"]
                out.print(
                    f"  qp, {name} ticks ({figures['ticks']}): median "
                    f"{figures['tick_us_median']:.1f}, p95 {figures['tick_us_p95']:.1f}, "
                    f"p99 {figures['tick_us_p99']:.1f} ({ratio:.1f} x median), max "
                    f"{figures['tick_us_max']:.1f} us ({figures['tick_us_median'] / placo:.2f} "
                    "of placo's median)"
                )
    paced = result.get("paced", {"stacks": {}})
    for name, row in paced["stacks"].items():
        qp, placo = row["qp"], row["placo"]
        out.print(
            f"{name}, each tick after a wait for its {paced['period_ms']:g} ms: qp median "
            f"{qp['tick_us_median']:.1f}, p99 {qp['tick_us_p99']:.1f} us; placo median "
            f"{placo['tick_us_median']:.1f}, p99 {placo['tick_us_p99']:.1f} us "
            f"(qp / placo {qp['tick_us_median'] / placo['tick_us_median']:.2f})"
        )
    for row in result["scaling"]:
        qp, fsem = row["qp"]["tick_us_median"], row["fsem"]["tick_us_median"]
        out.print(f"scaling: {row['robot']} (nv {row['nv']}): qp {qp:.1f} us, fsem {fsem:.1f} us")
    plan = result["planning"]
    out.print(f"planning {plan['walk_s']:.1f} s of walking: {plan['plan_ms_median']:.1f} ms")
    for where, problems in result["problems"].items():
        out.print(f"[yellow]{escape(where)}[/]: {'; '.join(problems)}")


@app.command("sweep")
@click.argument("sweep_file", type=click.Path(path_type=Path))
@click.option(
    "--out", "out_path", type=click.Path(path_type=Path), required=True, help="the table (Parquet)"
)
@click.option(
    "--scheduler", help="a running dask scheduler (tcp://HOST:PORT); default: a local cluster"
)
@click.option(
    "--workers",
    type=click.IntRange(min=1, max=1024),
    help="the local cluster's worker processes  [default: the number of cores]",
)
@click.option("--resume", is_flag=True, help="keep the rows already in the table, run the rest")
@click.option("--plots", "plots_dir", type=click.Path(path_type=Path), help="write PNG plots here")
@click.option("--quiet", is_flag=True, help="no progress bar or summary")
def sweep_command(
    sweep_file: Path,
    out_path: Path,
    scheduler: str | None,
    workers: int | None,
    resume: bool,
    plots_dir: Path | None,
    quiet: bool,
) -> None:
    """Run a task file over a grid of its fields on Dask (docs/sweeps.md)."""
    from wbqp.sweep import sweep

    if scheduler is not None and workers is not None:
        raise InputError(None, "--workers", str(workers), "no --workers with --scheduler")
    check_outputs({"--out": out_path}, {"--plots": plots_dir})
    bar = _progress(not quiet)
    if bar is None:
        result = sweep(sweep_file, out_path, scheduler, workers, resume)
    else:
        with bar:
            job = bar.add_task(escape(f"sweep {sweep_file.name}"), total=None)
            result = sweep(
                sweep_file, out_path, scheduler, workers, resume,
                lambda k, n: bar.update(job, completed=k, total=n),
            )  # fmt: skip
    if plots_dir is not None:
        from wbqp.sweep import load_sweep
        from wbqp.viz.plots import sweep_plots

        sweep_plots(load_sweep(sweep_file), result.rows, plots_dir)
    if not quiet:
        counts = {status: 0 for status in ("ok", "failed", "bad_input")}
        for row in result.rows:
            counts[row["status"]] = counts.get(row["status"], 0) + 1
        statuses = ", ".join(f"{status} {n}" for status, n in counts.items())
        where = f" on {result.workers} workers" if result.ran else ""
        out.print(
            f"{len(result.rows)} points ({statuses}): {result.ran} run{where}, {result.kept} "
            f"kept, in {result.wall_s:.1f} s; table: {escape(str(out_path))}"
        )


def _in_numba_cache(exc: BaseException) -> bool:
    """Whether `exc` was raised while numba saved a compiled kernel to its cache (a full
    disk during the first run's compilation)."""
    tb = exc.__traceback__
    while tb is not None:
        if Path(tb.tb_frame.f_code.co_filename).match("numba/core/caching.py"):
            return True
        tb = tb.tb_next
    return False


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code (docs/run-output.md): 0 done,
    1 a run that stopped early or an internal error, 2 bad input, 130/143 interrupted."""
    handlers = install()
    try:
        code = app.main(args=argv, prog_name="wbqp", standalone_mode=False)
        return code if isinstance(code, int) else 0
    except click.exceptions.Exit as exc:
        return exc.exit_code
    except click.ClickException as exc:
        print(f"wbqp: {exc.format_message()}", file=sys.stderr)
        return exc.exit_code
    except click.exceptions.Abort:  # end of input at a prompt
        print(Interrupted(signal.SIGINT).message, file=sys.stderr)
        return Interrupted(signal.SIGINT).exit_code
    except Interrupted as exc:
        print(exc.message, file=sys.stderr)
        return exc.exit_code
    except InputError as exc:
        print(f"wbqp: {exc}", file=sys.stderr)
        return 2
    except WbqpError as exc:
        print(f"wbqp: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:  # a bug: say so in one line unless asked for the traceback
        signalled = interrupted_in(exc)
        if signalled is not None:
            print(signalled.message, file=sys.stderr)
            return signalled.exit_code
        if isinstance(exc, OSError) and _in_numba_cache(exc):
            cache = numba.config.CACHE_DIR  # type: ignore[attr-defined]
            print(
                f"wbqp: could not write the compiled kernels' cache under {cache} "
                f"({exc.strerror or exc}): free space there, or set NUMBA_CACHE_DIR to a "
                "writable folder with space",
                file=sys.stderr,
            )
            return 1
        if os.environ.get("WBQP_DEBUG"):
            raise
        first = str(exc).splitlines()[0][:200] if str(exc) else ""
        hint = "WBQP_DEBUG=1 shows the traceback"
        print(f"wbqp: internal error: {type(exc).__name__}: {first} ({hint})", file=sys.stderr)
        return 1
    finally:
        restore(handlers)


if __name__ == "__main__":
    sys.exit(main())

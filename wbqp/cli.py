"""The `wbqp` command. Typed errors become one line on stderr: exit 2 for bad input."""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import click
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from wbqp.control.stability import GainReport, exact_stable
from wbqp.errors import InputError, WbqpError
from wbqp.record import Measures, footprint_corners, run_arrays, summary, write_json, write_npz
from wbqp.run import SOLVERS, RunRecord, run
from wbqp.solvers.backends import available_backends
from wbqp.taskfile import load_task

out = Console()
err = Console(stderr=True)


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
    task, robot = load_task(task_path)
    warn_gains(task_path, task.controller.kp, task.controller.kc)
    if qp_backend is not None:
        if qp_backend not in available_backends():
            choices = ", ".join(available_backends())
            raise InputError(None, "--qp-backend", repr(qp_backend), f"one of {choices}")
        task = task.model_copy(update={"qp": task.qp.model_copy(update={"backend": qp_backend})})
    bar = _progress(show_progress)
    if bar is None:
        rec = run(task, robot, solver)
    else:
        with bar:
            job = bar.add_task(f"{solver} {task_path.name}", total=None)
            rec = run(
                task, robot, solver, progress=lambda k, n: bar.update(job, completed=k, total=n)
            )
    measures = Measures(rec)
    return rec, measures, summary(rec, measures)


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
    ("failures", "failures", "{:d}"),
)


def _cell(s: dict[str, Any], keys: str | tuple[str, ...], fmt: str, scale: float = 1.0) -> str:
    names = (keys,) if isinstance(keys, str) else keys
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


def report_unmet(s: dict[str, Any]) -> None:
    """Say which tasks were not met, by how much, and which limits were active."""
    for name, info in s["unmet_tasks"].items():
        out.print(
            f"[yellow]not met[/] ({s['solver']}): {name}, largest velocity residual "
            f"{info['max_residual']:.3g} (m/s or rad/s) over {info['ticks']} ticks"
        )
    if s["failures"]:
        out.print(
            f"[red]{s['failures']} failed ticks[/] ({s['solver']}, held still), "
            f"first at {s['first_failure']}"
        )
    if s["active_limits"]:
        joints = ", ".join(f"{j} ({n} ticks)" for j, n in s["active_limits"].items())
        out.print(f"[yellow]limits reached[/] ({s['solver']}): {joints}")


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
        out.print(f"recording: {html_path}")
    if viz or viz_url:
        vis = open_viewer(viz_url)
        out.print(f"meshcat: {vis.url()}", soft_wrap=True)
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
@click.option("--qp-backend", help="proxsuite or a qpsolvers solver (overrides qp.backend)")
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
    rec, measures, s = execute(task, solver, not quiet, qp_backend)
    if out_path is not None:
        write_npz(out_path, rec, measures)
    write_json(json_path, s)
    if plots_dir is not None:
        from wbqp.viz.plots import compare_plots

        compare_plots({solver: (rec, measures)}, plots_dir)
    if view["viz"] or view["html_path"] is not None:
        from wbqp.viz.viewer import Track

        show(
            Track.from_arrays(rec.robot, run_arrays(rec, measures), footprint_corners(rec)), **view
        )
    if not quiet:
        out.print(summary_table({solver: s}, f"{task.name} on {s['robot']}"))
        report_unmet(s)
    if rec.aborted:
        err.print(
            f"wbqp: the run stopped at tick {rec.ticks_done}: the solver produced non-finite rates"
        )
        raise click.exceptions.Exit(1)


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
    summaries: dict[str, dict[str, Any]] = {}
    records = {}
    for solver in SOLVERS:
        rec, measures, s = execute(task, solver, not quiet)
        summaries[solver] = s
        records[solver] = (rec, measures)
    write_json(json_path, summaries)
    if plots_dir is not None:
        from wbqp.viz.plots import compare_plots

        compare_plots(records, plots_dir)
    if not quiet:
        out.print(summary_table(summaries, f"{task.name} on {summaries['qp']['robot']}"))
        for s in summaries.values():
            report_unmet(s)


@app.command("gains")
@click.option("--kp", type=float, required=True, help="ZMP gain k_p [1/s]")
@click.option("--kc", type=float, required=True, help="CoM gain k_c [1/s]")
@click.option("--cz", type=float, required=True, help="CoM height c_z [m]")
@click.option("--beta", type=float, default=0.0, show_default=True, help="beta of (31)-(32)")
@click.option("--gamma", type=float, default=0.0, show_default=True, help="gamma of (31)-(32)")
@json_option("write the verdicts (JSON; - for stdout)")
@click.option(
    "--plot", "plot_path", type=click.Path(path_type=Path), help="draw the (k_p, k_c) plane (PNG)"
)
def gains_command(
    kp: float,
    kc: float,
    cz: float,
    beta: float,
    gamma: float,
    json_path: Path | None,
    plot_path: Path | None,
) -> None:
    """Stability of the posture controller for gains KP, KC: the paper's condition (31)-(32),
    what the Lyapunov bound (38) supports, and the exact condition (docs/stability.md)."""
    if cz <= 0:
        raise InputError(None, "--cz", f"{cz}", "a CoM height > 0 [m]")
    report = GainReport(kp, kc, cz, beta, gamma).as_dict()
    write_json(json_path, report)
    if plot_path is not None:
        from wbqp.viz.plots import gains_plane

        gains_plane(report, plot_path)
    if json_path is None or str(json_path) != "-":
        yes = {True: "[green]stable[/]", False: "[red]not shown stable[/]"}
        w = report["omega_n"]
        out.print(f"w_n = {w:.3f} 1/s  (c_z = {cz} m)")
        paper, lyap = yes[report["paper_condition"]], yes[report["lyapunov_condition"]]
        out.print(
            f"paper (31)-(32): {paper}  (k_c > {w:.3f}, 0 < k_p < {report['paper_kp_max']:.3f})"
        )
        out.print(
            f"Lyapunov (38):   {lyap}  (k_c > {w:.3f}, 0 < k_p < {report['lyapunov_kp_max']:.3f})"
        )
        exact = "[green]stable[/]" if report["exact_stable"] else "[red]unstable[/]"
        out.print(f"exact (33)-(35): {exact}  (0 <= k_p < k_c)")


def warn_gains(task: Path, kp: float, kc: float) -> None:
    """Say before a run that its gains are outside the exact stability region."""
    if not exact_stable(kp, kc):
        err.print(
            f"[yellow]warning[/]: {task}: controller gains k_p = {kp}, k_c = {kc} make the closed "
            "loop (33)-(35) unstable (it needs 0 <= k_p < k_c): this run will diverge"
        )


@app.command("replay")
@click.argument("run_file", type=click.Path(path_type=Path))
@viewer_options
def replay_command(run_file: Path, **view: Any) -> None:
    """Replay a saved run (RUN.npz of `wbqp run --out`) in meshcat or as HTML."""
    from wbqp.viz.viewer import Track

    if not run_file.is_file():
        raise InputError(run_file, "", "no such file", "a run written by `wbqp run --out`")
    try:
        track = Track.from_npz(run_file)
    except (KeyError, ValueError, OSError) as exc:
        raise InputError(
            run_file, "", f"an unreadable run ({exc})", "a run written by `wbqp run --out`"
        ) from None
    if not (view["viz"] or view["viz_url"] or view["html_path"]):
        raise InputError(None, "replay", "neither --viz nor --html", "one of them")
    show(track, **view)


@app.command("bench")
@json_option("write the figures (JSON; - for stdout)")
@click.option("--quick", is_flag=True, help="one repeat instead of three")
def bench_command(json_path: Path | None, quick: bool) -> None:
    """Tick times of qp (each backend), fsem, placo and the kinematics floor, same stacks."""
    from wbqp.bench import bench

    bar = _progress(True)
    if bar is None:
        result = bench(quick=quick)
    else:
        with bar:
            job = bar.add_task("bench", total=None)
            result = bench(quick=quick, progress=lambda what: bar.update(job, description=what))
    write_json(json_path, result)
    if json_path is not None and str(json_path) == "-":
        return
    for name, row in result["stacks"].items():
        table = Table(title=name)
        for column in ("solver", "median [us]", "p95 [us]", "/ placo", "/ floor"):
            table.add_column(escape(column), justify="right")
        placo, floor = row["placo"]["tick_us_median"], row["floor"]["tick_us_median"]
        for solver, figures in row.items():
            median = figures["tick_us_median"]
            table.add_row(
                escape(solver),
                f"{median:.1f}",
                f"{figures['tick_us_p95']:.1f}",
                f"{median / placo:.2f}",
                f"{median / floor:.1f}",
            )
        out.print(table)
    for row in result["scaling"]:
        qp, fsem = row["qp"]["tick_us_median"], row["fsem"]["tick_us_median"]
        out.print(f"scaling: {row['robot']} (nv {row['nv']}): qp {qp:.1f} us, fsem {fsem:.1f} us")
    plan = result["planning"]
    out.print(f"planning {plan['walk_s']:.1f} s of walking: {plan['plan_ms_median']:.1f} ms")
    for where, problems in result["problems"].items():
        out.print(f"[yellow]{escape(where)}[/]: {'; '.join(problems)}")


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the exit code."""
    try:
        app.main(args=argv, prog_name="wbqp", standalone_mode=False)
    except click.exceptions.Exit as exc:
        return exc.exit_code
    except click.ClickException as exc:
        exc.show()
        return exc.exit_code
    except click.exceptions.Abort:
        return 130
    except InputError as exc:
        print(f"wbqp: {exc}", file=sys.stderr)
        return 2
    except WbqpError as exc:
        print(f"wbqp: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:  # a bug: say so in one line unless asked for the traceback
        if os.environ.get("WBQP_DEBUG"):
            raise
        print(
            f"wbqp: internal error: {type(exc).__name__}: {exc} (WBQP_DEBUG=1 shows the traceback)",
            file=sys.stderr,
        )
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

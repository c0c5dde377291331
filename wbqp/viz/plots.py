"""PNG plots of runs (matplotlib, headless): CoM and ZMP against their references, a top view
with footprints and support polygons, task errors, tick times. One colour per solver."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pinocchio as pin

from wbqp.outputs import write_atomic
from wbqp.record import Measures, RunRecord
from wbqp.sim.record import SimMeasures, SimRecord
from wbqp.types import FEET
from wbqp.zmp import support_polygon

COLOURS = {"qp": "tab:blue", "fsem": "tab:orange", "placo": "tab:green"}
Runs = dict[str, tuple[RunRecord, Measures]]


def _colour(solver: str) -> str:
    return COLOURS.get(solver, "tab:gray")


def _save(fig: Any, path: Path) -> None:
    """Lay the figure out, write it as a PNG and free it."""
    fig.tight_layout()
    try:
        write_atomic(path, lambda f: fig.savefig(f, dpi=90, format="png"))
    finally:
        plt.close(fig)


def com_zmp(runs: Runs, path: Path) -> None:
    fig, axes = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
    for solver, (rec, m) in runs.items():
        t = np.arange(len(rec.q)) * rec.scenario.dt
        for i in range(2):
            axes[0, i].plot(t, m.com[:, i], color=_colour(solver), label=f"CoM ({solver})")
            axes[1, i].plot(t, m.zmp[:, i], color=_colour(solver), label=f"ZMP ({solver})")
    rec, _ = next(iter(runs.values()))
    t = np.arange(len(rec.q)) * rec.scenario.dt
    for i, axis in enumerate("xy"):
        axes[0, i].plot(t, rec.com_ref[:, i], "k--", lw=1, label="reference c_d")
        axes[1, i].plot(t, rec.zmp_ref[:, i], "k--", lw=1, label="reference p_d")
        axes[0, i].set_ylabel(f"CoM {axis} [m]")
        axes[1, i].set_ylabel(f"ZMP {axis} [m]")
        axes[1, i].set_xlabel("time [s]")
    axes[0, 0].legend(fontsize=8)
    axes[1, 0].legend(fontsize=8)
    fig.suptitle("CoM and ZMP against their references")
    _save(fig, path)


def top_view(runs: Runs, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(7, 6))
    rec, m = next(iter(runs.values()))
    robot = rec.robot
    drawn: set[tuple[float, ...]] = set()
    for k in range(0, len(rec.q), max(1, len(rec.q) // 60)):
        corners = []
        for i, foot in enumerate(FEET):
            c = robot.soles[foot].corners(pin.SE3(m.limb_rot[k, i], m.limb_pos[k, i]))
            key = tuple(np.round(c[:, :2].ravel(), 3))
            if key not in drawn and abs(m.limb_pos[k, i, 2] + robot.soles[foot].z) < 1e-3:
                drawn.add(key)
                ax.fill(c[:, 0], c[:, 1], color="0.85", ec="0.5", lw=0.8)
            if rec.support[k, i]:
                corners.append(c)
        hull = support_polygon(np.vstack(corners))
        ax.plot(*np.vstack([hull, hull[:1]]).T, color="0.6", lw=0.5, ls=":")
    for solver, (_, mm) in runs.items():
        ax.plot(mm.zmp[:, 0], mm.zmp[:, 1], color=_colour(solver), lw=1, label=f"ZMP ({solver})")
        ax.plot(
            mm.com[:, 0],
            mm.com[:, 1],
            color=_colour(solver),
            lw=2,
            ls="--",
            label=f"CoM ({solver})",
        )
    ax.plot(rec.zmp_ref[:, 0], rec.zmp_ref[:, 1], "k:", lw=1, label="ZMP reference")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("Top view: footprints, support polygons (dotted), ZMP and CoM")
    ax.legend(fontsize=8)
    _save(fig, path)


def task_errors(runs: Runs, path: Path) -> None:
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for solver, (rec, m) in runs.items():
        t = np.arange(len(rec.q)) * rec.scenario.dt
        axes[0].plot(
            t,
            np.linalg.norm(m.com - rec.com_ref, axis=1) * 1e3,
            color=_colour(solver),
            label=solver,
        )
        err = np.linalg.norm(m.limb_pos - rec.target_ref, axis=2)
        worst = np.where(
            np.all(np.isnan(err), axis=1), np.nan, np.nanmax(np.nan_to_num(err, nan=-1.0), axis=1)
        )
        axes[1].plot(t, worst * 1e3, color=_colour(solver), label=solver)
    axes[0].set_ylabel("|c - c_d| [mm]")
    axes[1].set_ylabel("largest target error [mm]")
    axes[1].set_xlabel("time [s]")
    for ax in axes:
        ax.set_yscale("symlog", linthresh=1e-3)
        ax.legend(fontsize=8)
    fig.suptitle("Task errors")
    _save(fig, path)


def tick_times(runs: Runs, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(7, 4))
    data = [rec.tick_time[1:] * 1e6 for rec, _ in runs.values()]
    parts = ax.boxplot(data, tick_labels=list(runs), showfliers=False, patch_artist=True)
    for patch, solver in zip(parts["boxes"], runs, strict=True):
        patch.set_facecolor(_colour(solver))
    ax.set_ylabel("tick time [us]")
    ax.set_title("Tick time per solver (median, quartiles, 5-95 %)")
    ax.set_ylim(bottom=0)
    _save(fig, path)


def compare_plots(runs: Runs, folder: Path) -> list[Path]:
    """Write the four plots into `folder`; returns their paths."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, plot in (
        ("com_zmp", com_zmp),
        ("top_view", top_view),
        ("task_errors", task_errors),
        ("tick_times", tick_times),
    ):
        path = folder / f"{name}.png"
        plot(runs, path)
        paths.append(path)
    return paths


def gains_plane(report: dict[str, float], path: Path) -> None:
    """The (k_p, k_c) plane: the paper's region, the Lyapunov one, the exact one, the point."""
    w, beta, gamma = report["omega_n"], report["beta"], report["gamma"]
    kp_top = max(2.5 * w, 1.5 * report["kp"], 1.0)
    kc_top = max(3.0 * w, 1.5 * report["kc"], 1.0)
    kp, kc = np.meshgrid(np.linspace(0, kp_top, 400), np.linspace(0, kc_top, 400))
    exact = (kp >= 0) & (kp < kc)
    paper = (kc > w) & (kp > 0) & (kp < (w * w - beta * beta) / w - gamma**2)
    lyap = (kc > w) & (kp > 0) & (kp * kc < w * w - beta * beta - gamma**2 * kc)
    fig, ax = plt.subplots(figsize=(7, 5.5))
    for mask, colour, label in (
        (exact, "tab:green", "exact: 0 <= k_p < k_c"),
        (paper, "tab:orange", "paper (31)-(32) as printed"),
        (lyap, "tab:blue", "Lyapunov (38): k_p < (w^2 - beta^2)/k_c - gamma^2"),
    ):
        ax.contourf(kp, kc, mask.astype(float), levels=[0.5, 1.5], colors=[colour], alpha=0.3)
        ax.plot([], [], color=colour, lw=8, alpha=0.3, label=label)
    ax.axhline(w, color="0.4", lw=0.8, ls="--")
    ax.text(0.02 * kp_top, w * 1.02, "k_c = w_n", color="0.3", fontsize=8)
    ax.plot(
        report["kp"], report["kc"], "k*", ms=12, label=f"k_p = {report['kp']}, k_c = {report['kc']}"
    )
    ax.set_xlabel("k_p, ZMP gain [1/s]")
    ax.set_ylabel("k_c, CoM gain [1/s]")
    ax.set_title(f"Stability regions, w_n = {w:.2f} 1/s (c_z = {report['cz']} m)")
    ax.legend(fontsize=8, loc="upper right")
    _save(fig, path)


def sim_plots(rec: SimRecord, m: SimMeasures, folder: Path) -> list[Path]:
    """A physics run's plots: the CoP against p_d, with the CoP's margin in the support
    polygon of the loaded soles; the top view; the foot loads and the pushes."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = [folder / "sim_cop.png", folder / "sim_top_view.png", folder / "sim_loads.png"]
    fig, axes = plt.subplots(3, 1, figsize=(11, 8), sharex=True)
    for i, axis in enumerate("xy"):
        axes[i].plot(rec.t, rec.zmp_ref[:, i], "k--", lw=1, label="p_d")
        axes[i].plot(rec.t, rec.cop[:, i], color="tab:red", lw=1, label="CoP (contact forces)")
        axes[i].set_ylabel(f"{axis} [m]")
    axes[0].legend(loc="best", fontsize=8)
    axes[2].plot(rec.t, 1e3 * m.margin, color="tab:red", lw=1)
    axes[2].axhline(0.0, color="k", lw=0.5)
    axes[2].set_ylabel("CoP margin [mm]")
    axes[2].set_xlabel("t [s]")
    _mark_fall(rec, axes)
    _save(fig, paths[0])

    fig, ax = plt.subplots(figsize=(8, 6))
    robot = rec.robot
    for k in range(0, len(rec.t), max(1, len(rec.t) // 40)):
        loaded = [i for i in range(2) if m.loaded[k, i]]
        for i in loaded:
            corners = robot.soles[FEET[i]].corners(pin.SE3(m.rotations[k, i], m.feet[k, i]))
            hull = support_polygon(corners)
            ax.fill(hull[:, 0], hull[:, 1], color="0.85", lw=0)
    ax.plot(rec.zmp_ref[:, 0], rec.zmp_ref[:, 1], "k--", lw=1, label="p_d")
    ax.plot(rec.cop[:, 0], rec.cop[:, 1], color="tab:red", lw=0.8, label="CoP")
    ax.plot(rec.com[:, 0], rec.com[:, 1], color="tab:blue", lw=1, label="CoM")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="best", fontsize=8)
    _save(fig, paths[1])

    fig, axes = plt.subplots(2, 1, figsize=(11, 6), sharex=True)
    for i, foot in enumerate(FEET):
        axes[0].plot(rec.t, rec.foot_force[:, i], lw=1, label=foot)
    axes[0].axhline(robot.total_mass_kg * 9.81, color="k", lw=0.5, ls=":", label="weight")
    axes[0].set_ylabel("vertical force [N]")
    axes[0].legend(loc="best", fontsize=8)
    for i, axis in enumerate("xy"):
        axes[1].plot(rec.t, rec.push[:, i], lw=1, label=f"push {axis}")
    axes[1].set_ylabel("push on the pelvis [N]")
    axes[1].set_xlabel("t [s]")
    axes[1].legend(loc="best", fontsize=8)
    _mark_fall(rec, axes)
    _save(fig, paths[2])
    return paths


def _mark_fall(rec: SimRecord, axes: Any) -> None:
    if rec.fall_time_s is not None:
        for ax in axes:
            ax.axvline(rec.fall_time_s, color="tab:red", lw=0.8, ls=":")


def sweep_plots(sweep: Any, rows: list[dict[str, Any]], folder: Path) -> list[Path]:
    """A sweep's table as figures: over (controller.kp, controller.kc) when both are in its
    grid, the stability map (`stability_map`); else its metric against its first grid key.
    `sweep` is a wbqp.sweep.Sweep."""
    folder.mkdir(parents=True, exist_ok=True)
    metric = "max_com_error_m" if sweep.spec.mode == "run" else "cop_ref_error_rms_m"
    keys = sweep.keys
    if "controller.kp" in keys and "controller.kc" in keys:
        path = folder / "stability_map.png"
        stability_map(sweep, rows, metric, path)
        return [path]
    key = keys[0]
    path = folder / f"sweep_{key.replace('.', '_').replace('[', '_').replace(']', '')}.png"
    fig, ax = plt.subplots(figsize=(7, 4.5))
    values = sorted({row[key] for row in rows}, key=lambda v: (str(type(v)), v))
    worst = [
        _worst(r.get(metric) for r in rows if r[key] == v and r["status"] == "ok") for v in values
    ]
    labels = [str(v) for v in values]
    ax.plot(
        labels,
        [1e3 * w if w is not None else np.nan for w in worst],
        "o-",
        label=f"worst {metric} of the ok points",
    )
    for status, marker, colour in (("failed", "v", "tab:red"), ("bad_input", "x", "0.4")):
        marked = [str(r[key]) for r in rows if r["status"] == status]
        if marked:
            ax.plot(marked, [0.0] * len(marked), marker, color=colour, ms=9, ls="", label=status)
    ax.set_xlabel(key)
    ax.tick_params(axis="x", labelrotation=25)
    ax.set_ylabel(f"{metric} [mm]")
    ax.set_title(f"{sweep.path.name}: {len(rows)} points")
    ax.legend(fontsize=8)
    _save(fig, path)
    return [path]


def _worst(values: Any) -> float | None:
    present = [float(v) for v in values if v is not None]
    return max(present) if present else None


def stability_map(sweep: Any, rows: list[dict[str, Any]], metric: str, path: Path) -> None:
    """The sweep's metric (the worst over the other grid keys, ok points) at each (k_p, k_c),
    failed and refused points marked, over three regions (docs/stability.md): the paper's
    (31)-(32) as printed, the corrected Lyapunov region (38), and the exact one of the sampled
    loop at the task's dt (0 <= k_p < k_c, k_c dt < 2)."""
    from wbqp.control.stability import discrete_instability, omega_n
    from wbqp.robot import load_robot

    robot = load_robot(str(sweep.task_data.get("robot", "talos")))
    w = omega_n(float(robot.nominal_com[2]))
    dt = float(sweep.task_data.get("dt", 0.005))
    cells: dict[tuple[float, float], list[dict[str, Any]]] = {}
    for row in rows:
        cells.setdefault((float(row["controller.kp"]), float(row["controller.kc"])), []).append(row)
    kps = [kp for kp, _ in cells]
    kcs = [kc for _, kc in cells]
    kp_top, kc_top = 1.15 * max(max(kps), 1.0), 1.15 * max(max(kcs), 1.0)
    kp_grid, kc_grid = np.meshgrid(np.linspace(0, kp_top, 300), np.linspace(0, kc_top, 300))
    paper = (kc_grid > w) & (kp_grid > 0) & (kp_grid < w)
    lyapunov = (kc_grid > w) & (kp_grid > 0) & (kp_grid * kc_grid < w * w)
    exact = np.vectorize(lambda p, c: discrete_instability(p, c, w, dt) is None)(kp_grid, kc_grid)
    fig, ax = plt.subplots(figsize=(7.5, 6))
    for mask, colour, label in (
        (exact, "tab:green", f"exact, sampled at dt = {dt:g} s"),
        (paper, "tab:orange", "paper (31)-(32) as printed"),
        (lyapunov, "tab:blue", "corrected: Lyapunov (38)"),
    ):
        ax.contourf(
            kp_grid, kc_grid, mask.astype(float), levels=[0.5, 1.5], colors=[colour], alpha=0.15
        )
        ax.contour(
            kp_grid, kc_grid, mask.astype(float), levels=[0.5], colors=[colour], linewidths=1.5
        )
        ax.plot([], [], color=colour, lw=6, alpha=0.4, label=label)
    ok = [
        (kp, kc, _worst(r.get(metric) for r in rs if r["status"] == "ok"))
        for (kp, kc), rs in cells.items()
    ]
    shown = [(kp, kc, 1e3 * m) for kp, kc, m in ok if m is not None]
    if shown:
        x, y, z = zip(*shown, strict=True)
        dots = ax.scatter(x, y, c=z, cmap="viridis", s=90, edgecolors="k", zorder=3)
        fig.colorbar(dots, ax=ax, label=f"worst {metric} [mm]")
    for status, marker, colour in (("failed", "v", "tab:red"), ("bad_input", "x", "0.2")):
        marked = [
            (kp, kc) for (kp, kc), rs in cells.items() if any(r["status"] == status for r in rs)
        ]
        if marked:
            ax.plot(
                *zip(*marked, strict=True),
                marker,
                color=colour,
                ms=10,
                ls="",
                label=status,
                zorder=4,
            )
    ax.set_xlabel("k_p, ZMP gain [1/s]")
    ax.set_ylabel("k_c, CoM gain [1/s]")
    ax.set_title(f"{sweep.path.name}: w_n = {w:.2f} 1/s, {len(rows)} points")
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2)
    _save(fig, path)

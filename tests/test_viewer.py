"""The viewer as a person sees it: an HTML recording rendered by headless Chromium, and the
live meshcat server driven by a real browser. Without Chromium these tests fail; they do
not skip (.ci/run installs Debian's chromium)."""

from __future__ import annotations

import functools
import os
import shutil
import subprocess
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib.image
import numpy as np
import pinocchio as pin
import pytest

from wbqp.cli import main
from wbqp.record import Measures, footprint_corners, run_arrays
from wbqp.robot import Robot
from wbqp.run import run
from wbqp.taskfile import load_task
from wbqp.viz.viewer import Track, _close, open_viewer, play

from .conftest import write_task

if TYPE_CHECKING:
    from playwright.sync_api import Page

CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]

SHORT = """\
name: lean
robot: talos
dt: 0.01
phases:
  - duration: 0.6
    support: double
    com: {offset: [0.0, 0.03, -0.03]}
    targets:
      - {limb: right_hand, offset: [0.1, 0.0, 0.1]}
"""


def run_short(tmp_path: Path, *options: str) -> int:
    """`wbqp run` of the SHORT task with FSEM and `options`, quietly; the exit code."""
    return main(["run", str(write_task(tmp_path, SHORT)), "--solver", "fsem", *options, "--quiet"])


@functools.cache
def chromium() -> str:
    """Debian's chromium; installed on the spot when missing and apt is ours (as root, as on
    these machines and in CI), so the README's test command needs nothing else."""
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    if path is None and os.geteuid() == 0 and shutil.which("apt-get"):
        env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
        subprocess.run(["apt-get", "update", "-qq"], env=env, capture_output=True, check=False)
        subprocess.run(
            ["apt-get", "install", "-y", "-qq", "chromium"],
            env=env,
            capture_output=True,
            check=False,
        )
        path = shutil.which("chromium")
    assert path, "Debian's chromium is needed for the viewer tests (apt-get install chromium)"
    return path


def robot_pixels(png: Path) -> tuple[float, float]:
    """Fraction of the image that is robot, and the height/width ratio of where it is.

    The robot is grey, white and black; the background is a saturated blue gradient. The
    floor grid's grey lines are thin: robot columns are those with 15+ unsaturated pixels."""
    image = matplotlib.image.imread(str(png))[..., :3]
    mask = (image.max(axis=2) - image.min(axis=2)) < 0.08  # unsaturated
    mask[: int(0.05 * len(mask))] = False  # the "Open Controls" bar
    columns = np.flatnonzero(mask.sum(axis=0) >= 15)
    if len(columns) == 0:
        return 0.0, 0.0
    body = mask[:, columns[0] : columns[-1] + 1]
    rows = np.flatnonzero(body.sum(axis=1) >= 3)
    return float(body.sum() / mask.size), float((np.ptp(rows) + 1) / (np.ptp(columns) + 1))


# Meshes under a meshcat node, and the robot's visual nodes (robot/visuals/<geometry>) that
# hold at least one: the robot is whole on screen when all of them do.
COUNT_MESHES = """(name) => { const root = viewer.scene_tree.children.meshcat;
    if (!root || !root.children[name]) return 0; let n = 0;
    root.children[name].object.traverse(o => { if (o.isMesh || o.isLine) n += 1; });
    return n; }"""
VISUALS_DRAWN = """() => { const root = viewer.scene_tree.children.meshcat;
    const visuals = root && root.children.robot && root.children.robot.children.visuals;
    if (!visuals) return 0; let n = 0;
    for (const node of Object.values(visuals.children)) {
        let meshes = 0; node.object.traverse(o => { if (o.isMesh) meshes += 1; });
        if (meshes > 0) n += 1; }
    return n; }"""


def visual_geometries(robot: Robot) -> int:
    """The robot's visual geometry objects, as pinocchio's meshcat visualizer loads them."""
    _, _, visual = pin.buildModelsFromUrdf(
        str(robot.urdf_path), robot.package_dirs, pin.JointModelFreeFlyer()
    )
    return int(visual.ngeoms)


def screenshot_when_drawn(page: Page, url: str, robot: Robot, png: Path) -> None:
    """Open `url`, wait until every visual geometry of `robot` holds its mesh and two more
    frames are drawn, and take the screenshot (a fixed wait raced the mesh loading in CI)."""
    page.goto(url)
    page.wait_for_function(f"({VISUALS_DRAWN})() >= {visual_geometries(robot)}", timeout=120_000)
    page.evaluate("() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
    page.screenshot(path=str(png))


def test_html_recording_shows_the_robot_in_headless_chromium(tmp_path: Path) -> None:
    from playwright.sync_api import sync_playwright

    html, png = tmp_path / "run.html", tmp_path / "run.png"
    assert run_short(tmp_path, "--html", str(html)) == 0
    text = html.read_text()
    assert len(text) > 1_000_000 and "<script" in text  # meshes embedded: plays offline
    _, robot = load_task(write_task(tmp_path, SHORT))
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium(), args=CHROMIUM_FLAGS[1:])
        page = browser.new_page(viewport={"width": 800, "height": 600})
        page.route("http://**", lambda route: route.abort())  # offline: nothing fetched
        page.route("https://**", lambda route: route.abort())
        screenshot_when_drawn(page, html.as_uri(), robot, png)
        browser.close()
    fraction, aspect = robot_pixels(png)
    assert fraction > 0.01, fraction  # the robot is drawn (an empty scene gives 0)
    assert aspect > 1.2, aspect  # and it stands: taller than wide


def test_live_server_holds_the_robot_and_the_markers(tmp_path: Path) -> None:
    from playwright.sync_api import sync_playwright

    task, robot = load_task(write_task(tmp_path, SHORT))
    rec = run(task, robot, "qp")
    m = Measures(rec)
    track = Track.from_arrays(robot, run_arrays(rec, m), footprint_corners(rec))
    png = tmp_path / "live.png"
    vis = open_viewer()
    try:
        play(track, vis, speed=20.0)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=chromium(), args=CHROMIUM_FLAGS[1:])
            page = browser.new_page(viewport={"width": 800, "height": 600})
            screenshot_when_drawn(page, vis.url(), robot, png)
            page.wait_for_function(f"({COUNT_MESHES})('markers') >= 8", timeout=60_000)
            meshes = page.evaluate(COUNT_MESHES, "robot")
            markers = page.evaluate(
                "() => Object.keys(viewer.scene_tree.children.meshcat.children.markers.children)"
            )
            browser.close()
    finally:
        _close(vis)
    assert meshes > 50
    for marker in ("com", "com_ground", "zmp", "zmp_ref", "target_3", "polygon_0"):
        assert marker in markers
    fraction, aspect = robot_pixels(png)
    assert fraction > 0.01 and aspect > 1.2


def test_run_viz_prints_an_http_url_and_returns(tmp_path: Path) -> None:
    proc = subprocess.run(
        [
            "wbqp",
            "run",
            str(write_task(tmp_path, SHORT)),
            "--solver",
            "fsem",
            "--viz",
            "--speed",
            "10",
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert "meshcat: http://" in proc.stdout


def test_replay_a_saved_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    npz, html = tmp_path / "run.npz", tmp_path / "replay.html"
    assert run_short(tmp_path, "--out", str(npz)) == 0
    assert main(["replay", str(npz), "--html", str(html)]) == 0
    assert html.stat().st_size > 1_000_000
    assert main(["replay", str(tmp_path / "missing.npz"), "--html", str(html)]) == 2
    assert main(["replay", str(npz)]) == 2
    assert "--viz" in capsys.readouterr().err

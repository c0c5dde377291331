"""Bad input: every class of error stops before any motion, with one line naming the file,
the field path, what was found and what was expected, and exit code 2."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from wbqp.cli import main
from wbqp.taskfile import MotionPhase, load_task

from .conftest import TASKS, write_task

GOOD = """\
name: good
robot: talos
dt: 0.005
phases:
  - duration: 1.0
    support: double
    com: {offset: [0, 0, -0.02]}
    targets:
      - {limb: left_hand, offset: [0.1, 0, 0.05]}
"""


def run_cli(capsys: pytest.CaptureFixture[str], path: Path, *extra: str) -> tuple[int, str]:
    code = main(["run", str(path), "--solver", "fsem", "--quiet", *extra])
    captured = capsys.readouterr()
    return code, captured.err.strip()


def test_good_file_loads() -> None:
    task, robot = load_task(TASKS / "stretch_arms.yaml")
    assert robot.name == "talos" and task.dt == 0.005
    assert all(isinstance(p, MotionPhase) for p in task.phases)


CASES = [
    # (what, replace old -> new, field path in the message, words of the message)
    ("unknown key", ("dt: 0.005", "dt: 0.005\ndtt: 1"), "", ["unknown key 'dtt'", "one of"]),
    (
        "unknown nested key",
        ("support: double", "support: double\n    spport: left"),
        "phases[0]",
        ["unknown key 'spport'"],
    ),
    ("unknown robot", ("robot: talos", "robot: talosx"), "robot", ["'talosx'", "talos"]),
    (
        "unknown limb",
        ("limb: left_hand", "limb: left_hnd"),
        "phases[0].targets[0].limb",
        ["'left_hnd'", "'left_hand'"],
    ),
    (
        "unknown joint",
        ("dt: 0.005", "dt: 0.005\nlock_joints: [arm_left_9_joint]"),
        "lock_joints[0]",
        ["'arm_left_9_joint'"],
    ),
    ("wrong type", ("dt: 0.005", "dt: fast"), "dt", ["'fast'", "number"]),
    ("quoted number", ("duration: 1.0", "duration: '1.0'"), "phases[0].duration", ["'1.0'"]),
    (
        "vector of wrong length",
        ("offset: [0.1, 0, 0.05]", "offset: [0.1, 0]"),
        "phases[0].targets[0].offset",
        [],
    ),
    ("non-positive dt", ("dt: 0.005", "dt: 0"), "dt", ["greater than 0"]),
    (
        "non-positive duration",
        ("duration: 1.0", "duration: -1.0"),
        "phases[0].duration",
        ["greater than 0"],
    ),
    (
        "bad support",
        ("support: double", "support: both"),
        "phases[0].support",
        ["'both'", "'double'"],
    ),
    (
        "support foot as target",
        ("limb: left_hand", "limb: left_foot"),
        "phases[0].targets[0].limb",
        ["support"],
    ),
    (
        "com offset and over",
        ("com: {offset: [0, 0, -0.02]}", "com: {offset: [0, 0, 0], over: left_foot}"),
        "phases[0].com",
        ["exactly one"],
    ),
    (
        "target out of reach",
        ("offset: [0.1, 0, 0.05]", "offset: [2.0, 0, 0.05]"),
        "phases[0].targets[0].offset",
        ["reach"],
    ),
    ("no phases", ("phases:", "phases: []\nold:"), "", []),
]


@pytest.mark.parametrize("what, change, field, words", CASES, ids=[c[0] for c in CASES])
def test_bad_task_file_is_rejected_with_field_path(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    what: str,
    change: tuple[str, str],
    field: str,
    words: list[str],
) -> None:
    assert change[0] in GOOD
    path = write_task(tmp_path, GOOD.replace(change[0], change[1], 1))
    code, message = run_cli(capsys, path)
    assert code == 2
    assert "\n" not in message and "Traceback" not in message
    assert message.startswith(f"wbqp: {path}: ")
    if field:
        assert f": {field}: found " in message
    assert "expected" in message
    for word in words:
        assert word in message, message


def test_missing_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, message = run_cli(capsys, tmp_path / "nope.yaml")
    assert code == 2 and "nope.yaml" in message and "no such file" in message


def test_invalid_yaml(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write_task(tmp_path, "robot: talos\nphases: [\n  - duration: 1\n")
    code, message = run_cli(capsys, path)
    assert code == 2 and "invalid YAML at line" in message


def test_not_a_mapping(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write_task(tmp_path, "- 1\n- 2\n")
    code, message = run_cli(capsys, path)
    assert code == 2 and "mapping" in message


def test_nothing_is_written_on_bad_input(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write_task(tmp_path, GOOD.replace("limb: left_hand", "limb: left_hnd"))
    code, _ = run_cli(capsys, path, "--out", str(tmp_path / "run.npz"))
    assert code == 2 and not (tmp_path / "run.npz").exists()


def test_console_script_prints_one_line_and_exits_2(tmp_path: Path) -> None:
    path = write_task(tmp_path, GOOD.replace("limb: left_hand", "limb: left_hnd"))
    proc = subprocess.run(
        [sys.executable, "-m", "wbqp.cli", "run", str(path), "--solver", "fsem"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert (
        len(lines) == 1
        and "phases[0].targets[0].limb" in lines[0]
        and "Traceback" not in proc.stderr
    )

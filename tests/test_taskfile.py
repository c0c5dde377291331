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
    # numbers: finite and bounded (docs/task-files.md, "Limits")
    (
        "nan offset",
        ("[0.1, 0, 0.05]", "[.nan, 0, 0.05]"),
        "phases[0].targets[0].offset[0]",
        ["finite"],
    ),
    ("inf com", ("[0, 0, -0.02]", "[0, .inf, 0]"), "phases[0].com.offset[1]", ["finite"]),
    (
        "nan rotation",
        ("support: double", "support: double\n    body: {rotation: [.nan, 0, 0]}"),
        "phases[0].body.rotation[0]",
        ["finite"],
    ),
    (
        "rotation of many turns",
        ("support: double", "support: double\n    body: {rotation: [0, 0, 100]}"),
        "phases[0].body.rotation[2]",
        ["6.28"],
    ),
    ("inf kc", ("dt: 0.005", "dt: 0.005\ncontroller: {kc: .inf}"), "controller.kc", ["finite"]),
    (
        "negative braking",
        ("dt: 0.005", "dt: 0.005\nlimits: {braking: -5.0}"),
        "limits.braking",
        [],
    ),
    (
        "negative acceleration limit",
        ("dt: 0.005", "dt: 0.005\nlimits: {acceleration: -1.0}"),
        "limits.acceleration",
        [],
    ),
    (
        "jerk limit too large",
        ("dt: 0.005", "dt: 0.005\nlimits: {jerk: 1.0e9}"),
        "limits.jerk",
        ["100000000"],
    ),
    (
        "fractional filter passes",
        ("dt: 0.005", "dt: 0.005\ncontroller: {dynamics_filter: 1.5}"),
        "controller.dynamics_filter",
        [],
    ),
    (
        "too many filter passes",
        ("dt: 0.005", "dt: 0.005\ncontroller: {dynamics_filter: 6}"),
        "controller.dynamics_filter",
        ["5"],
    ),
    (
        "inf disturbance",
        ("dt: 0.005", "dt: 0.005\ndisturbance: {amplitude: .inf}"),
        "disturbance.amplitude",
        ["finite"],
    ),
    ("negative seed", ("dt: 0.005", "dt: 0.005\ndisturbance: {seed: -1}"), "disturbance.seed", []),
    ("inf duration", ("duration: 1.0", "duration: .inf"), "phases[0].duration", ["finite"]),
    ("dt inf", ("dt: 0.005", "dt: .inf"), "dt", ["finite"]),
    ("dt too long", ("dt: 0.005", "dt: 10"), "dt", ["0.1"]),
    (
        "phase under two ticks",
        ("duration: 1.0", "duration: 0.008"),
        "phases[0].duration",
        ["two ticks"],
    ),
    ("tick budget: tiny dt", ("dt: 0.005", "dt: 1.0e-9"), "phases", ["ticks", "200000"]),
    ("tick budget: long phase", ("duration: 1.0", "duration: 3000"), "phases", ["ticks"]),
    # YAML: duplicate keys, YAML 1.2 numbers
    ("duplicate key", ("dt: 0.005", "dt: 0.005\ndt: 0.01"), "", ["duplicate key 'dt'", "line 4"]),
    (
        "yes is no boolean",
        ("dt: 0.005", "dt: 0.005\nlimits: {position: yes}"),
        "limits.position",
        ["'yes'", "boolean"],
    ),
    # the robot cannot stand with these joints locked
    (
        "whole leg locked",
        (
            "dt: 0.005",
            "dt: 0.005\nlock_joints: [leg_left_1_joint, leg_left_2_joint,"
            " leg_left_3_joint, leg_left_4_joint, leg_left_5_joint, leg_left_6_joint]",
        ),
        "lock_joints",
        ["cannot stand"],
    ),
]


def test_a_walk_of_next_to_no_distance_stands(tmp_path: Path) -> None:
    """distance 1e-300 (found by tests/test_fuzz.py): no step, no division by zero."""
    path = write_task(tmp_path, WALK.replace("distance: 0.6", "distance: 1.0e-300"))
    assert main(["run", str(path), "--quiet", "--solver", "fsem"]) == 0


def test_yaml_1_2_numbers_are_floats(tmp_path: Path) -> None:
    task, _ = load_task(write_task(tmp_path, GOOD.replace("dt: 0.005", "dt: 5e-3")))
    assert task.dt == 0.005


WALK = """\
robot: talos
dt: 0.005
phases:
  - walk: {distance: 0.6, step_length: 0.15, single_support_time: 0.7, double_support_time: 0.1}
"""
WALK_CASES = [
    ("nan distance", ("distance: 0.6", "distance: .nan"), "phases[0].walk.distance", ["finite"]),
    ("inf distance", ("distance: 0.6", "distance: .inf"), "phases[0].walk.distance", ["finite"]),
    ("zero step", ("step_length: 0.15", "step_length: 0"), "phases[0].walk.step_length", ["0.01"]),
    ("tiny step", ("step_length: 0.15", "step_length: 1.0e-9"), "phases[0].walk.step_length", []),
    ("far walk", ("distance: 0.6", "distance: 1.0e+9"), "phases[0].walk.distance", ["100"]),
    (
        "many steps",
        ("distance: 0.6, step_length: 0.15", "distance: 99, step_length: 0.05"),
        "phases[0].walk",
        ["steps"],
    ),
    (
        "double support under two ticks",
        ("double_support_time: 0.1", "double_support_time: 0.0001"),
        "phases[0].walk.double_support_time",
        ["two ticks"],
    ),
]

ALL_CASES = [(GOOD, *c) for c in CASES] + [(WALK, *c) for c in WALK_CASES]


@pytest.mark.parametrize(
    "base, what, change, field, words", ALL_CASES, ids=[c[1] for c in ALL_CASES]
)
def test_bad_task_file_is_rejected_with_field_path(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    base: str,
    what: str,
    change: tuple[str, str],
    field: str,
    words: list[str],
) -> None:
    assert change[0] in base
    path = write_task(tmp_path, base.replace(change[0], change[1], 1))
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
        [sys.executable, "-m", "wbqp", "run", str(path), "--solver", "fsem"],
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


def _bomb() -> str:
    """`name: [&a ["lol" x9], &b [*a x9], ..., &i [*h x9]]`: 9^9 strings once expanded."""
    items = ["&a [" + ", ".join(['"lol"'] * 9) + "]"]
    for prev, name in zip("abcdefgh", "bcdefghi", strict=True):
        items.append(f"&{name} [" + ", ".join([f"*{prev}"] * 9) + "]")
    return GOOD.replace("name: good", "name: [" + ", ".join(items) + "]")


RAW = [
    ("alias bomb", _bomb().encode(), "once its aliases are expanded"),
    ("deep lists", ("name: " + "[" * 20000 + "]" * 20000 + "\n").encode(), "nesting deeper"),
    ("random bytes", bytes(range(256)) * 3, "not UTF-8 (at byte 128)"),
    ("utf-16", GOOD.encode("utf-16"), "not UTF-8 (at byte 0)"),
    ("latin-1", GOOD.replace("good", "caf\xe9").encode("latin-1"), "not UTF-8"),
    ("too large", b"name: x\n" + b"# padding\n" * 200_000, "bytes; expected at most 1048576"),
]


@pytest.mark.parametrize("what, data, words", RAW, ids=[r[0] for r in RAW])
def test_hostile_file_contents_are_refused_quickly(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], what: str, data: bytes, words: str
) -> None:
    path = tmp_path / "task.yaml"
    path.write_bytes(data)
    code, message = run_cli(capsys, path)
    assert code == 2 and words in message and "\n" not in message and len(message) < 400

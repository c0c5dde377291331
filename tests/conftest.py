from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from wbqp.robot import Robot, load_robot

ROOT = Path(__file__).resolve().parents[1]
TASKS = ROOT / "tasks"


@pytest.fixture(scope="session")
def talos() -> Robot:
    return load_robot("talos")


@pytest.fixture(scope="session")
def g1() -> Robot:
    return load_robot("g1")


@pytest.fixture(scope="session", params=["talos", "g1"])
def robot(request: pytest.FixtureRequest) -> Robot:
    return load_robot(request.param)


def random_configuration(
    robot: Robot, rng: np.random.Generator, spread: float = 0.15
) -> np.ndarray:
    """A configuration near the nominal one, inside the joint limits, with a random base pose."""
    import pinocchio as pin

    q = robot.q_nominal.copy()
    model = robot.model
    q[7:] += rng.uniform(-spread, spread, model.nq - 7)
    q[7:] = np.clip(q[7:], model.lowerPositionLimit[7:] + 1e-3, model.upperPositionLimit[7:] - 1e-3)
    base = pin.SE3(pin.exp3(rng.normal(0.0, 0.3, 3)), rng.normal(0.0, 0.3, 3))
    q[:7] = pin.SE3ToXYZQUAT(base * pin.XYZQUATToSE3(q[:7]))
    return q


def write_task(tmp_path: Path, text: str, name: str = "task.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def run_to_files(task: Path, npz: Path, js: Path, *extra: str) -> int:
    """`wbqp run TASK --out NPZ --json JS --quiet EXTRA...`'s exit code."""
    from wbqp.cli import main

    return main(["run", str(task), *extra, "--out", str(npz), "--json", str(js), "--quiet"])

"""`wbqp compare`: the three solvers on one task, one table, JSON per solver, plots."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from wbqp.cli import main

from .conftest import write_task
from .test_runs import CONTRACT_KEYS

SHORT = """\
name: short
robot: g1
dt: 0.01
phases:
  - duration: 0.8
    support: double
    com: {offset: [0.0, 0.02, -0.03]}
    targets:
      - {limb: right_hand, offset: [0.08, 0.0, 0.05]}
"""


def test_compare_prints_three_solvers_and_writes_json_and_plots(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    task = write_task(tmp_path, SHORT)
    js, plots = tmp_path / "cmp.json", tmp_path / "plots"
    assert main(["compare", str(task), "--json", str(js), "--plots", str(plots)]) == 0
    table = capsys.readouterr().out
    for solver in ("qp", "fsem", "placo"):
        assert solver in table
    data = json.loads(js.read_text())
    assert set(data) == {"qp", "fsem", "placo"}
    for solver, summary in data.items():
        assert set(summary) >= CONTRACT_KEYS and summary["solver"] == solver
        assert summary["max_support_drift_m"] < 1e-6
    assert data["qp"]["final_target_error_m"] < 5e-3 and data["fsem"]["final_target_error_m"] < 2e-3
    pngs = sorted(p.name for p in plots.glob("*.png"))
    assert len(pngs) >= 3 and all((plots / p).stat().st_size > 10_000 for p in pngs)


def test_run_with_another_backend(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    task = write_task(tmp_path, SHORT)
    js = tmp_path / "s.json"
    assert main(["run", str(task), "--qp-backend", "daqp", "--json", str(js), "--quiet"]) == 0
    assert json.loads(js.read_text())["failures"] == 0
    assert main(["run", str(task), "--qp-backend", "nope", "--quiet"]) == 2
    assert "--qp-backend: found 'nope'" in capsys.readouterr().err

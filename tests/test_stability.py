"""Theorem 1 and its errata: the three verdicts of `wbqp gains`, the disturbance bounds, and
ISS at run time (errors under the bound of (38), decay when eps stops, divergence outside
the exact region)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from wbqp.cli import main
from wbqp.control.disturbance import Disturbance
from wbqp.control.stability import exact_stable, iss_bounds, omega_n

from .conftest import write_task

CZ = 0.88  # Talos in half-sitting
W = omega_n(CZ)

# (kp, kc, beta, gamma) -> (paper, lyapunov, exact)
VERDICTS = [
    ((1.0, 6.0, 0.0, 0.0), (True, True, True)),  # inside everything
    ((2.5, 6.0, 0.0, 0.0), (True, False, True)),  # the printed bound is looser than (38) supports
    ((1.0, 2.0, 0.0, 0.0), (False, False, True)),  # k_c < w_n: no Lyapunov proof, yet stable
    ((4.0, 5.0, 0.0, 0.0), (False, False, True)),  # k_p above both bounds, still k_p < k_c
    ((7.0, 6.0, 0.0, 0.0), (False, False, False)),  # k_p > k_c: unstable
    ((1.5, 6.0, 1.0, 0.5), (True, False, True)),  # beta, gamma shrink the bounds
    ((0.0, 4.0, 0.0, 0.0), (False, False, True)),  # no ZMP feedback
]


@pytest.mark.parametrize("gains, verdict", VERDICTS, ids=[str(g) for g, _ in VERDICTS])
def test_gains_verdicts(
    gains: tuple[float, ...], verdict: tuple[bool, bool, bool], tmp_path: Path
) -> None:
    kp, kc, beta, gamma = gains
    js = tmp_path / "g.json"
    args = [
        "gains",
        "--kp",
        str(kp),
        "--kc",
        str(kc),
        "--cz",
        str(CZ),
        "--beta",
        str(beta),
        "--gamma",
        str(gamma),
    ]
    assert main([*args, "--json", str(js)]) == 0
    report = json.loads(js.read_text())
    assert report["omega_n"] == pytest.approx(np.sqrt(9.81 / CZ))
    assert (
        report["paper_condition"],
        report["lyapunov_condition"],
        report["exact_stable"],
    ) == verdict


def test_exact_condition_matches_the_eigenvalues() -> None:
    """k_p e'' + w^2 e' + w^2 (k_c - k_p) e = 0 is Hurwitz exactly when 0 <= k_p < k_c."""
    rng = np.random.default_rng(0)
    for _ in range(2000):
        kp, kc = rng.uniform(-2, 12, 2)
        if abs(kp) < 1e-3 or abs(kc - kp) < 1e-3:
            continue
        # state (e_c, e_c'): companion matrix of the characteristic polynomial
        A = np.array([[0.0, 1.0], [-(W**2) * (kc - kp) / kp, -(W**2) / kp]])
        stable = bool(np.max(np.linalg.eigvals(A).real) < 0)
        assert stable == exact_stable(kp, kc), (kp, kc)


def test_gains_plot(tmp_path: Path) -> None:
    png = tmp_path / "plane.png"
    assert main(["gains", "--kp", "2.5", "--kc", "6", "--cz", "0.88", "--plot", str(png)]) == 0
    assert png.stat().st_size > 20_000


def test_gains_bad_input(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["gains", "--kp", "1", "--kc", "6", "--cz", "-1"]) == 2
    assert "--cz" in capsys.readouterr().err


def test_disturbance_respects_its_bounds() -> None:
    a, b = 0.02, 0.1
    eps = Disturbance(a, b, seed=4, stop_at=5.0)
    t = np.arange(0, 8, 1e-3)
    e = np.array([eps.at(x) for x in t])
    assert np.max(np.abs(e)) <= a and np.max(np.abs(e)) > 0.3 * a
    assert np.max(np.abs(np.diff(e, axis=0))) / 1e-3 <= b * 1.001
    assert np.all(e[t >= 5.0 + np.pi * a / b] == 0.0) and np.all(e[0] == 0.0)
    again = Disturbance(a, b, seed=4, stop_at=5.0)
    assert np.array_equal(again.at(1.234), eps.at(1.234))


STAND = """\
name: stand_disturbed
robot: {robot}
dt: 0.005
controller: {{kp: {kp}, kc: {kc}}}
disturbance: {{amplitude: 0.02, rate: 0.1, seed: 3, stop_at: 4.0}}
phases:
  - duration: 7.0
    support: double
"""


@pytest.mark.parametrize("robot", ["talos", "g1"])
@pytest.mark.parametrize("solver", ["qp", "fsem"])
def test_iss_errors_stay_under_the_bound_and_decay(tmp_path: Path, robot: str, solver: str) -> None:
    path = write_task(tmp_path, STAND.format(robot=robot, kp=1.0, kc=6.0))
    npz, js = tmp_path / "r.npz", tmp_path / "r.json"
    assert (
        main(
            ["run", str(path), "--solver", solver, "--out", str(npz), "--json", str(js), "--quiet"]
        )
        == 0
    )
    s = json.loads(js.read_text())
    d = np.load(npz)
    bound = iss_bounds(1.0, 6.0, s["omega_n"], 0.02, 0.1)
    assert bound is not None and s["iss_bound"]["e_c_m"] == pytest.approx(bound["e_c_m"])
    assert s["max_e_c_m"] <= bound["e_c_m"] and s["max_e_p_m"] <= bound["e_p_m"]
    assert np.abs(d["eps"]).max() > 0.005  # the disturbance was there
    assert {"e_c", "e_p", "V"} <= set(d.files) and d["V"].shape == (len(d["t"]), 2)
    late = d["t"] > 6.5
    assert np.abs(d["e_c"][late]).max() < 0.05 * s["max_e_c_m"]  # decayed once eps stopped


def test_gains_outside_the_exact_region_diverge_and_are_warned(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write_task(
        tmp_path, STAND.format(robot="talos", kp=9.0, kc=6.0).replace("7.0\n", "3.0\n")
    )
    js = tmp_path / "r.json"
    code = main(["run", str(path), "--solver", "fsem", "--json", str(js), "--quiet"])
    warning = capsys.readouterr().err
    assert "unstable" in warning and "0 <= k_p < k_c" in warning
    s = json.loads(js.read_text()) if js.exists() else None
    assert code == 1 or (s is not None and s["max_e_c_m"] > 0.05)

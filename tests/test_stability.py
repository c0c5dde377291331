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
from wbqp.control.posture import posture_law
from wbqp.control.stability import discrete_instability, exact_stable, iss_bounds, omega_n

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


@pytest.mark.parametrize(
    "args, option",
    [
        (["--kp", "1", "--kc", "6", "--cz", "-1"], "--cz"),
        (["--kp", "1", "--kc", "6", "--cz", "nan"], "--cz"),
        (["--kp", "1", "--kc", "6", "--cz", "inf"], "--cz"),
        (["--kp", "nan", "--kc", "6", "--cz", "0.9"], "--kp"),
        (["--kp", "1", "--kc", "-inf", "--cz", "0.9"], "--kc"),
        (["--kp", "1", "--kc", "6", "--cz", "0.9", "--dt", "0"], "--dt"),
    ],
)
def test_gains_bad_input(capsys: pytest.CaptureFixture[str], args: list[str], option: str) -> None:
    assert main(["gains", *args]) == 2
    message = capsys.readouterr().err.strip()
    assert message.startswith("wbqp: ") and option in message and "\n" not in message


def test_gains_with_dt_gives_the_sampled_verdict(tmp_path: Path) -> None:
    js = tmp_path / "g.json"
    for kc, stable in ((6.0, True), (450.0, False)):
        args = ["gains", "--kp", "1", "--kc", str(kc), "--cz", str(CZ), "--dt", "0.005"]
        assert main([*args, "--json", str(js)]) == 0
        report = json.loads(js.read_text())
        assert report["exact_stable"] and report["discrete_stable"] is stable
        assert (report["discrete_reason"] is None) is stable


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
    bound = s["iss_bound"]  # checked on its own in test_iss_bound_is_an_invariant_level_set_of_v
    assert s["max_e_c_m"] <= bound["e_c_m"] and s["max_e_p_m"] <= bound["e_p_m"]
    assert np.abs(d["eps"]).max() > 0.005  # the disturbance was there
    assert {"e_c", "e_p", "V"} <= set(d.files) and d["V"].shape == (len(d["t"]), 2)
    late = d["t"] > 6.5
    assert np.abs(d["e_c"][late]).max() < 0.05 * s["max_e_c_m"]  # decayed once eps stopped


@pytest.mark.parametrize(
    "gains, why",
    [
        ("{kp: 9.0, kc: 6.0}", "0 <= k_p < k_c"),  # outside the continuous region
        ("{kp: 1.0, kc: 450}", "k_c dt"),  # inside it, unstable once sampled
        ("{kp: 999, kc: 1000}", "k_c dt"),  # the vertical loop: k_c dt = 5
        ("{kp: 1.0, kc: 6.0, task_gain: 500}", "task_gain"),
    ],
)
def test_gains_unstable_at_the_tasks_dt_are_bad_input(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], gains: str, why: str
) -> None:
    text = STAND.format(robot="talos", kp=1.0, kc=6.0).replace("{kp: 1.0, kc: 6.0}", gains)
    js = tmp_path / "r.json"
    assert main(["run", str(write_task(tmp_path, text)), "--json", str(js)]) == 2
    message = capsys.readouterr().err.strip()
    assert message.count("\n") == 0 and "controller" in message and why in message
    assert not js.exists()


def point_mass_loop(kp: float, kc: float, dt: float, ticks: int) -> float:
    """Largest CoM error [m] over the last tenth of a loop of the compiled posture law on a
    point mass, from 1 cm off: c_{k+1} = c_k + u_k dt, the ZMP measured as `wbqp run` does
    (central differences, one tick late)."""
    w2 = 9.81 / CZ
    ref, c = np.array([0.0, 0.0, CZ]), [np.array([0.01, -0.01, CZ + 0.01])]
    u_prev, c_prev, worst = np.zeros(3), c[0].copy(), 0.0
    for k in range(ticks):
        if k == 0:
            p, c_ddot = c[0][:2].copy(), np.zeros(3)
        else:
            c_ddot = (c[k] - 2 * c[k - 1] + c[max(k - 2, 0)]) / dt**2
            p = c[k - 1][:2] - c_ddot[:2] / w2
        u = posture_law(ref, np.zeros(3), ref[:2], c[k], p, c_ddot, w2, kp, kc, dt, u_prev, c_prev)
        u_prev, c_prev = u.copy(), c[k].copy()
        c.append(c[k] + u * dt)
        if k > 0.9 * ticks:
            worst = max(worst, float(np.max(np.abs(c[-1] - ref))))
        if not np.all(np.abs(c[-1]) < 1e3):
            return np.inf
    return worst


def test_sampled_condition_matches_the_compiled_law_in_closed_loop() -> None:
    """`discrete_instability` against the loop itself, for gains at least 25 % inside or
    outside its boundary (near it, growth or decay is too slow to tell in a short loop)."""
    rng = np.random.default_rng(1)
    checked = {True: 0, False: 0}
    while min(checked.values()) < 40:
        dt = 10 ** rng.uniform(-3, -1.5)
        kc = 10 ** rng.uniform(0, 3)
        kp = rng.uniform(0, 1.3) * kc
        ratios = [kp / kc, kc * dt / 2]
        if any(0.75 < r < 1.25 for r in ratios):
            continue
        stable = discrete_instability(kp, kc, W, dt) is None
        error = point_mass_loop(kp, kc, dt, 3000)
        assert (error < 0.01) == stable, (kp, kc, dt, error)
        checked[stable] += 1


def test_iss_bound_is_an_invariant_level_set_of_v() -> None:
    """Independently of how `iss_bounds` minimises, its V* must be invariant: on V = V*,
    dV/dt <= 0 for every |eps| <= a, |eps'| <= b. V' is computed from the error dynamics
    (33), (35) directly (V' is affine in eps, eps': the box's corners are the worst)."""
    for kp, kc, a, b in [(1.0, 6.0, 0.02, 0.1), (0.5, 4.0, 0.05, 0.3), (1.0, 8.0, 0.01, 1.0)]:
        bound = iss_bounds(kp, kc, W, a, b)
        assert bound is not None
        P_c = kc * kc - W * W
        for theta in np.linspace(0, 2 * np.pi, 720, endpoint=False):
            # a point of V = V*: V = (P_c e_c^2 + kp^2 e_p^2) / 2
            e_c = np.sqrt(2 * bound["V"] / P_c) * np.cos(theta)
            e_p = np.sqrt(2 * bound["V"]) / kp * np.sin(theta)
            for eps in (-a, a):
                for deps in (-b, b):
                    de_c = kp * e_p - kc * e_c - eps  # (35)
                    dde_c = W * W * (e_c - e_p)  # (33), erratum
                    de_p = (dde_c + kc * de_c + deps) / kp  # (35) differentiated
                    dV = P_c * e_c * de_c + kp * kp * e_p * de_p
                    assert dV <= 1e-12 * bound["V"], (kp, kc, theta, eps, deps, dV)
        assert bound["e_c_m"] == pytest.approx(np.sqrt(2 * bound["V"] / P_c))


def test_iss_bound_holds_on_the_continuous_model() -> None:
    """RK4 on (33), (35) from rest under bounded smooth disturbances: |e_c|, |e_p| stay under
    the bound (a simulation of its own, not the run's code)."""
    kp, kc, a, b = 1.0, 6.0, 0.02, 0.1
    bound = iss_bounds(kp, kc, W, a, b)
    assert bound is not None
    rng = np.random.default_rng(2)
    h = 2e-3
    for _ in range(3):
        freqs = rng.uniform(0.1, 1.0, 3) * b / a  # |eps'| <= sum(amp * f) <= b
        amps = rng.dirichlet(np.ones(3)) * a
        phases = rng.uniform(0, 2 * np.pi, 3)

        def eps(
            t: float, f: np.ndarray = freqs, s: np.ndarray = amps, p: np.ndarray = phases
        ) -> float:
            return float(np.sum(s * np.sin(f * t + p)) - np.sum(s * np.sin(p)) * np.exp(-t))

        def rhs(t: float, x: np.ndarray) -> np.ndarray:  # x = (e_c, e_c'); e_p from (35)
            e_p = (x[1] + kc * x[0] + eps(t)) / kp
            return np.array([x[1], W * W * (x[0] - e_p)])

        x, worst = np.zeros(2), np.zeros(2)
        for k in range(10000):
            t = k * h
            k1 = rhs(t, x)
            k2 = rhs(t + h / 2, x + h / 2 * k1)
            k3 = rhs(t + h / 2, x + h / 2 * k2)
            k4 = rhs(t + h, x + h * k3)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            e_p = (x[1] + kc * x[0] + eps(t + h)) / kp
            worst = np.maximum(worst, np.abs([x[0], e_p]))
        assert worst[0] <= bound["e_c_m"] and worst[1] <= bound["e_p_m"]

"""Joint bounds: the braking against its closed form near both stops, upper and lower bounds
binding alone on real ticks (the compiled path and the Python path against the cascade),
the mirrored right hand out of reach, `active_bounds` in the run's npz, the joints named on
a bound, and the Python tick's run equal to the compiled tick's where bounds bind."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from wbqp.bench import RecordingQpSolver
from wbqp.command import build_command
from wbqp.controller import Controller, qp_options
from wbqp.limits import ON_BOUND, JointLimits
from wbqp.record import Measures, summary
from wbqp.robot import Robot
from wbqp.run import run
from wbqp.solvers.qp import QpSolver
from wbqp.taskfile import load_task

from .conftest import TASKS, run_to_files, write_task
from .test_qp import FAR

DT = 0.005
A_MAX = 20.0  # PositionLimit's default braking [rad/s^2]

FAR_RIGHT = FAR.replace("name: far", "name: far_right").replace("left_hand", "right_hand")


@pytest.mark.parametrize("side", ["lower", "upper"])
def test_braking_matches_its_closed_form_near_both_stops(talos: Robot, side: str) -> None:
    """At distance d from a stop a joint may move towards it at min(v_max, d / dt,
    sqrt(2 a_max d)): it then arrives decelerating at most a_max. Away from the stop the
    bound is the other side's."""
    limits = JointLimits(talos, braking=A_MAX)
    q_min, q_max, v_max = limits.q_min, limits.q_max, limits.v_max
    rng = np.random.default_rng(7 if side == "upper" else 8)
    for d in np.concatenate([[0.0], np.logspace(-7, -1, 25)]):
        q = talos.q_nominal.copy()
        span = q_max - q_min
        d_i = np.minimum(d * (1 + rng.random(len(span))), 0.4 * span)
        q[7:] = q_max - d_i if side == "upper" else q_min + d_i
        d_i = q_max - q[7:] if side == "upper" else q[7:] - q_min  # as rounded
        lb, ub = limits.bounds(q, DT)
        toward = np.minimum(v_max, np.minimum(d_i / DT, np.sqrt(2 * A_MAX * d_i)))
        away_d = q[7:] - q_min if side == "upper" else q_max - q[7:]
        away = np.minimum(v_max, np.minimum(away_d / DT, np.sqrt(2 * A_MAX * away_d)))
        bound, other = (ub, -lb) if side == "upper" else (-lb, ub)
        np.testing.assert_allclose(bound, toward, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(other, away, rtol=1e-12, atol=1e-15)
        braking = np.divide(bound**2, 2 * d_i, out=np.zeros_like(d_i), where=d_i > 0)
        assert np.all(braking <= A_MAX * (1 + 1e-9))


def a_tick(robot: Robot, path: Path, tick: int) -> tuple[QpSolver, object, object]:
    """The kinematics and command of a real tick of a task file, and a QP solver."""
    task, _ = load_task(path)
    ctl = Controller.of_task(task, robot, "qp")
    q = ctl.q0
    for _ in range(tick):
        q = ctl.step(q).q_next
    refs = ctl.references(q)
    cmd = build_command(refs, ctl.kin, np.array([0.01, -0.005, 0.0]))
    solver = ctl.solver
    assert isinstance(solver, QpSolver)
    return solver, ctl.kin, cmd


@pytest.mark.parametrize("side", ["lower", "upper"])
def test_bounds_binding_alone_give_the_cascade(talos: Robot, tmp_path: Path, side: str) -> None:
    """Bounds of one side only, tightened under the unbounded solution on a few joints: the
    compiled path (`finish`) and the Python path (`resolve`) both leave the shortcut and give
    the cascade's rates (to 1e-6), never past a bound; the shortcut's rates clipped would be
    farther off."""
    solver, kin, cmd = a_tick(talos, write_task(tmp_path, FAR_RIGHT), 60)
    n = talos.model.nv - 6
    wide = np.full(n, 100.0)
    free = solver.finish(kin, cmd, -wide, wide).v[6:]  # type: ignore[arg-type]
    joints = np.argsort(-np.abs(free))[:3]
    lb, ub = -wide.copy(), wide.copy()
    if side == "upper":
        ub[joints] = free[joints] - 0.2 * np.abs(free[joints]) - 1e-3
    else:
        lb[joints] = free[joints] + 0.2 * np.abs(free[joints]) + 1e-3
    cascade = QpSolver(talos, unconstrained_first=False).resolve(kin, cmd, lb, ub).v[6:]  # type: ignore[arg-type]
    for x in (
        solver.finish(kin, cmd, lb, ub).v[6:],  # type: ignore[arg-type]
        solver.resolve(kin, cmd, lb, ub).v[6:],  # type: ignore[arg-type]
    ):
        assert np.all(x <= ub + 1e-9) and np.all(x >= lb - 1e-9)
        np.testing.assert_allclose(x, cascade, atol=1e-6)
    assert np.max(np.abs(np.clip(free, lb, ub) - cascade)) > 1e-4  # the test has teeth


def test_the_right_hand_out_of_reach_keeps_its_limits_and_counts_its_bounds(
    tmp_path: Path,
) -> None:
    """The mirrored out-of-reach task: no joint past its range or its speed, the hand's
    target reported unmet, and `active_bounds` per tick in the npz, 0 at index 0, summing to
    the summary's `active_limits`."""
    npz, js = tmp_path / "r.npz", tmp_path / "r.json"
    path = write_task(tmp_path, FAR_RIGHT)
    assert run_to_files(path, npz, js) == 0
    s = json.loads(js.read_text())
    d = np.load(npz)
    assert s["max_joint_limit_violation_rad"] <= 1e-9
    assert s["max_velocity_ratio"] <= 1.0 + 1e-9
    assert "target right_hand" in s["unmet_tasks"]
    active = d["active_bounds"]
    assert active.shape == d["t"].shape and active.dtype.kind == "i"
    assert active[0] == 0 and np.count_nonzero(active) > 20
    assert active.sum() == sum(s["active_limits"].values())


def test_acceleration_limits_keep_the_window_and_give_way_to_the_stops(talos: Robot) -> None:
    """Each rate's bounds are the position and velocity bounds cut to q'_prev +- a_max dt;
    where the window misses those bounds, the rate is held at the nearest one of them."""
    a_max = 30.0
    plain = JointLimits(talos, braking=A_MAX)
    limited = JointLimits(talos, braking=A_MAX, acceleration=a_max)
    rng = np.random.default_rng(5)
    q = talos.q_nominal.copy()
    q[7:] = limited.q_min + rng.random(len(limited.q_min)) * (limited.q_max - limited.q_min)
    lo, hi = plain.bounds(q, DT)
    for spread in (0.1, 10.0):  # windows mostly inside the bounds, then mostly outside
        rates = rng.normal(0.0, spread, len(lo))
        lb, ub = limited.bounds(q, DT, rates)
        inside = (rates - a_max * DT <= hi) & (rates + a_max * DT >= lo)
        np.testing.assert_allclose(lb[inside], np.maximum(lo, rates - a_max * DT)[inside])
        np.testing.assert_allclose(ub[inside], np.minimum(hi, rates + a_max * DT)[inside])
        above, below = rates - a_max * DT > hi, rates + a_max * DT < lo
        assert np.all(lb[above] == hi[above]) and np.all(ub[above] == hi[above])
        assert np.all(lb[below] == lo[below]) and np.all(ub[below] == lo[below])
        assert np.all(lb >= lo) and np.all(ub <= hi) and np.all(lb <= ub)


def test_jerk_limits_keep_their_window_and_give_way_to_the_other_limits(talos: Robot) -> None:
    """Each rate's bounds are the position, velocity and acceleration bounds cut to
    2 q'_prev - q'_prev2 +- j_max dt^2 (the rate the last acceleration leads to); where that
    window misses those bounds, the rate is held at the nearest one of them."""
    a_max, j_max = 30.0, 2000.0
    accelerated = JointLimits(talos, braking=A_MAX, acceleration=a_max)
    limited = JointLimits(talos, braking=A_MAX, acceleration=a_max, jerk=j_max)
    rng = np.random.default_rng(7)
    q = talos.q_nominal.copy()
    q[7:] = limited.q_min + rng.random(len(limited.q_min)) * (limited.q_max - limited.q_min)
    step, cases = j_max * DT * DT, np.zeros(2, dtype=int)
    for spread in (0.1, 10.0):  # windows mostly inside the bounds, then mostly outside
        rates = rng.normal(0.0, spread, len(q) - 7)
        before = rates + rng.normal(0.0, spread * a_max * DT, len(rates))
        lo, hi = accelerated.bounds(q, DT, rates)
        lb, ub = limited.bounds(q, DT, rates, before)
        centre = 2.0 * rates - before
        inside = (centre - step <= hi) & (centre + step >= lo)
        cases += np.count_nonzero(inside), np.count_nonzero(~inside)
        np.testing.assert_allclose(lb[inside], np.maximum(lo, centre - step)[inside])
        np.testing.assert_allclose(ub[inside], np.minimum(hi, centre + step)[inside])
        above, below = centre - step > hi, centre + step < lo
        assert np.all(lb[above] == hi[above]) and np.all(ub[above] == hi[above])
        assert np.all(lb[below] == lo[below]) and np.all(ub[below] == lo[below])
        assert np.all(lb >= lo) and np.all(ub <= hi) and np.all(lb <= ub)
    assert cases.min() > 10  # both kinds of window met


def test_a_run_with_acceleration_limits_changes_no_rate_faster(tmp_path: Path) -> None:
    """The right hand out of reach with limits.acceleration 40 rad/s^2: between ticks no
    joint rate (from the recorded configurations) changes by more than a_max dt (to the
    contacts' correction, 1e-6 rad/s), and no joint leaves its range."""
    text = FAR_RIGHT.replace("dt: 0.005\n", "dt: 0.005\nlimits: {acceleration: 40.0}\n")
    npz, js = tmp_path / "a.npz", tmp_path / "a.json"
    assert run_to_files(write_task(tmp_path, text), npz, js) == 0
    rates = np.diff(np.load(npz)["q"][:, 7:], axis=0) / DT
    assert np.abs(np.diff(rates, axis=0)).max() <= 40.0 * DT + 1e-6
    assert np.abs(rates[0]).max() <= 40.0 * DT + 1e-6  # from rest
    assert json.loads(js.read_text())["max_joint_limit_violation_rad"] <= 1e-9


def test_a_run_with_jerk_limits_changes_no_acceleration_faster(tmp_path: Path) -> None:
    """The right hand out of reach with limits.acceleration 40 rad/s^2 and limits.jerk 2000
    rad/s^3: between ticks a joint's acceleration (from the recorded configurations, to the
    contacts' correction) changes by more than j_max dt only where its position or velocity
    bound holds it (the jerk window gives way there: a rate arriving at its speed limit stops
    accelerating); its rate never by more than a_max dt; no joint leaves its range; without
    the jerk limits the accelerations change several times faster."""

    def rates_of(limits: str) -> tuple[np.ndarray, np.ndarray, Robot]:
        path = write_task(tmp_path, FAR_RIGHT.replace("dt: 0.005\n", f"dt: 0.005\n{limits}\n"))
        task, robot = load_task(path)
        rec = run(task, robot, "qp")
        assert summary(rec, Measures(rec))["max_joint_limit_violation_rad"] <= 1e-9
        rest = np.zeros((2, robot.model.nv - 6))
        return np.vstack([rest, np.diff(rec.q[:, 7:], axis=0) / DT]), rec.q, robot

    rates, q, robot = rates_of("limits: {acceleration: 40.0, jerk: 2000.0}")
    jerk = np.abs(np.diff(rates, 2, axis=0))  # row k: the change into the rates of tick k
    stops, held = JointLimits(robot, braking=A_MAX), 0
    for k, i in np.argwhere(jerk > 2000.0 * DT * DT + 1e-6):
        lo, hi = stops.bounds(q[k], DT)
        assert min(abs(rates[k + 2, i] - lo[i]), abs(rates[k + 2, i] - hi[i])) < 1e-6
        held += 1
    assert 0 < held < 20
    assert np.abs(np.diff(rates, axis=0)).max() <= 40.0 * DT + 1e-6
    free, _, _ = rates_of("limits: {acceleration: 40.0}")
    assert np.count_nonzero(np.abs(np.diff(free, 2, axis=0)) > 2000.0 * DT * DT + 1e-6) > 5 * held


@pytest.mark.parametrize("a_max", [0.0, -1.0, float("nan"), "fast"])
def test_a_bad_acceleration_limit_is_refused(a_max: object) -> None:
    from wbqp.errors import ArgumentError
    from wbqp.limits import AccelerationLimit

    with pytest.raises(ArgumentError, match=r"AccelerationLimit\.a_max"):
        AccelerationLimit(a_max)  # type: ignore[arg-type]


def test_bounds_of_a_configuration_of_another_size_are_refused(talos: Robot) -> None:
    """`JointLimits.bounds` at a configuration, or with rates, of the wrong size raises
    ArgumentError naming the argument (the compiled bounds would read past the limits)."""
    from wbqp.errors import ArgumentError

    limits = JointLimits(talos, acceleration=20.0, jerk=1000.0)
    n = len(limits.q_min)
    with pytest.raises(ArgumentError, match=rf"JointLimits\.bounds q: .*shape \({n + 8},\)"):
        limits.bounds(np.zeros(n + 8), DT)
    with pytest.raises(ArgumentError, match=r"JointLimits\.bounds rates_before"):
        limits.bounds(talos.q_nominal, DT, np.zeros(n), np.zeros(n + 1))


@pytest.mark.parametrize("j_max", [0.0, -1.0, float("inf"), None])
def test_a_bad_jerk_limit_is_refused(j_max: object) -> None:
    from wbqp.errors import ArgumentError
    from wbqp.limits import JerkLimit

    with pytest.raises(ArgumentError, match=r"JerkLimit\.j_max"):
        JerkLimit(j_max)  # type: ignore[arg-type]


def test_acceleration_limits_and_gentle_braking_keep_the_zmp_on_p_d(tmp_path: Path) -> None:
    """Both hands out of reach: as the arms' bounds switch on, the multibody ZMP kicks 64 mm
    off p_d; with limits.acceleration 20 and limits.braking 2 rad/s^2 it stays within 15 mm
    (12.1 measured), the limits still never crossed."""
    text = (TASKS / "hands_out_of_reach.yaml").read_text()
    text = text.replace("dt: 0.005\n", "dt: 0.005\nlimits: {acceleration: 20.0, braking: 2.0}\n")
    npz, js = tmp_path / "k.npz", tmp_path / "k.json"
    assert run_to_files(write_task(tmp_path, text), npz, js) == 0
    d = np.load(npz)
    assert np.linalg.norm(d["zmp"] - d["zmp_ref"], axis=1).max() < 15e-3
    assert np.count_nonzero(d["active_bounds"]) > 200
    assert json.loads(js.read_text())["max_joint_limit_violation_rad"] <= 1e-9


def test_jerk_limits_and_the_dynamics_filter_keep_the_zmp_nearer_p_d(tmp_path: Path) -> None:
    """The same with limits.jerk 2000 rad/s^3 and one pass of the dynamics filter: the
    filter takes out the arms' steady departure from the LIPM, and the jerk limits the kick
    of a rate leaving its bound (a one-tick turn of its acceleration); the multibody ZMP
    stays within 11 mm of p_d (9.3 measured, against 12.1 without both, 16.5 with the
    filter alone and 14.1 with the jerk limits alone), the limits never crossed."""
    text = (TASKS / "hands_out_of_reach.yaml").read_text()
    limits = "limits: {acceleration: 20.0, braking: 2.0, jerk: 2000.0}"
    smooth = f"dt: 0.005\n{limits}\ncontroller: {{dynamics_filter: 1}}\n"
    npz, js = tmp_path / "k.npz", tmp_path / "k.json"
    assert run_to_files(write_task(tmp_path, text.replace("dt: 0.005\n", smooth)), npz, js) == 0
    d = np.load(npz)
    assert np.linalg.norm(d["zmp"] - d["zmp_ref"], axis=1).max() < 11e-3
    assert np.count_nonzero(d["active_bounds"]) > 200
    assert json.loads(js.read_text())["max_joint_limit_violation_rad"] <= 1e-9


def test_the_joints_on_a_bound_are_those_within_on_bound_of_either(talos: Robot) -> None:
    """`JointLimits.active`: a joint whose rate is within ON_BOUND of its lower or its upper
    bound (on either side of it) is named, in joint order; one just beyond ON_BOUND inside
    is not, and neither is a rate inside a wide window."""
    limits = JointLimits(talos)
    n = len(limits.names)
    rng = np.random.default_rng(3)
    lb, ub = -rng.uniform(0.5, 2.0, n), rng.uniform(0.5, 2.0, n)
    x = rng.uniform(-0.4, 0.4, n)
    placed = [  # (joint, its bound, depth inside it [ON_BOUND]; negative: beyond it)
        (2, "upper", -0.5),
        (5, "lower", 0.9),
        (9, "upper", 1.1),
        (11, "lower", 1.1),
        (14, "lower", -1.1),
        (20, "upper", 0.0),
        (25, "lower", -2.0),
    ]
    for i, bound, depth in placed:
        x[i] = lb[i] + depth * ON_BOUND if bound == "lower" else ub[i] - depth * ON_BOUND
    on = [i for i, _, depth in placed if depth < 1.0]
    assert limits.active(x, lb, ub) == [limits.names[i] for i in on]
    assert limits.active(np.zeros(n), lb, ub) == []


def test_a_subclass_that_solves_its_own_way_gets_the_python_tick_and_the_same_run() -> None:
    """A QP subclass overriding `search` gets the Python tick (`make_tick`), so its method
    runs (the compiled tick would not call it); that run is the compiled tick's, on a task where
    bounds bind (the same configurations to 1e-8 rad, the same joints' bounds held on the
    same ticks)."""
    task, robot = load_task(TASKS / "hands_out_of_reach.yaml")
    recording = RecordingQpSolver(robot)
    python, compiled = run(task, robot, "qp", solver=recording), run(task, robot, "qp")
    assert len(recording.calls) > 100
    np.testing.assert_allclose(python.q, compiled.q, atol=1e-8)  # (their kinematics round apart)
    np.testing.assert_array_equal(python.active_bounds, compiled.active_bounds)
    assert python.active_limits == compiled.active_limits  # the same joints, by name


def test_the_python_tick_keeps_the_acceleration_and_jerk_limits_of_the_compiled_tick(
    tmp_path: Path,
) -> None:
    """With limits.acceleration and limits.jerk on (their windows from the rates of the two
    ticks before), a subclass's Python tick (`QpSolver.solve`) runs the compiled tick's run:
    the same configurations to 1e-8 rad and the same bounds held on the same ticks."""
    limits = "limits: {acceleration: 40.0, jerk: 2000.0}\n"
    task, robot = load_task(
        write_task(tmp_path, FAR_RIGHT.replace("dt: 0.005\n", f"dt: 0.005\n{limits}"))
    )
    recording = RecordingQpSolver(robot, **qp_options(task))
    python, compiled = run(task, robot, "qp", solver=recording), run(task, robot, "qp")
    assert len(recording.calls) > 100
    np.testing.assert_allclose(python.q, compiled.q, atol=1e-8)
    np.testing.assert_array_equal(python.active_bounds, compiled.active_bounds)

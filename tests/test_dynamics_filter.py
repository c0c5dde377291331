"""The dynamics filter (wbqp.planning.dynamics_filter): its discrete LIPM, and the CoM
references of walks and motion phases corrected by a kinematic run's ZMP departure."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from wbqp.kinematics import Kinematics
from wbqp.planning.dynamics_filter import com_offset
from wbqp.run import run
from wbqp.scenario import Scenario
from wbqp.taskfile import load_task
from wbqp.zmp import ZmpMeter

ROOT = Path(__file__).resolve().parent.parent


def test_the_dynamics_filter_solves_the_discrete_lipm() -> None:
    """dc - dc''/w_n^2 = -delta on the tick grid, dc'' the central second difference with dc
    zero a tick outside; the returned rate and dc'' are its secants and second differences;
    a steady departure is cancelled by an equal and opposite CoM shift."""
    dt, c_z = 0.005, 0.9
    rng = np.random.default_rng(3)
    delta = rng.normal(0.0, 0.01, (400, 2))
    dc, rate, acceleration = com_offset(delta, dt, c_z)
    padded = np.vstack([np.zeros((1, 2)), dc, np.zeros((1, 2))])
    second = (padded[2:] - 2 * padded[1:-1] + padded[:-2]) / dt**2
    np.testing.assert_allclose(acceleration, second, atol=1e-9)
    np.testing.assert_allclose(dc - second * c_z / 9.81, -delta, atol=1e-12)
    np.testing.assert_allclose(rate[:-1], np.diff(dc, axis=0) / dt, atol=1e-12)
    steady = np.tile([0.01, -0.02], (2000, 1))
    shift, _, _ = com_offset(steady, dt, c_z)
    np.testing.assert_allclose(shift[500:1500], -steady[500:1500], atol=1e-5)  # e^(-w_n 2.5 s)
    # a free end: dc a tick after the last row is the last row's, and a steady departure is
    # cancelled up to the end
    dc, rate, acceleration = com_offset(delta, dt, c_z, free_end=True)
    padded = np.vstack([np.zeros((1, 2)), dc, dc[-1:]])
    second = (padded[2:] - 2 * padded[1:-1] + padded[:-2]) / dt**2
    np.testing.assert_allclose(acceleration, second, atol=1e-9)
    np.testing.assert_allclose(dc - second * c_z / 9.81, -delta, atol=1e-12)
    assert np.all(rate[-1] == 0.0)
    shift, _, _ = com_offset(steady, dt, c_z, free_end=True)
    np.testing.assert_allclose(shift[500:], -steady[500:], atol=1e-5)


def test_a_motion_phase_is_corrected_by_its_departure() -> None:
    """A motion phase given a departure delta: at each of its ticks, c_d, c_d' and c_d''
    are those without it plus `com_offset`'s dc, its rate and dc'' (at the phase's LIPM
    height, the CoM's at its start), over the phase's ticks and the one after (a shorter
    delta counts as zero past its end; zero a tick after, as the phase is not the last);
    p_d and the other phases are unchanged. The last phase's dc is free at its end."""
    task, robot = load_task(ROOT / "tasks" / "single_support_reach.yaml")
    plain = Scenario(task, robot)
    rng = np.random.default_rng(5)
    ticks = plain.phase_ticks[2]
    delta = rng.normal(0.0, 0.01, (ticks - 7, 2))  # 8 rows short of the phase's
    filtered = Scenario(task, robot, {2: delta})
    kin = Kinematics(robot)
    kin.update(robot.q_nominal)
    full = np.zeros((ticks + 1, 2))
    full[: len(delta)] = delta
    dc, rate, acceleration = com_offset(full, task.dt, float(kin.c[2]))
    start = plain.phase_starts[2]
    for tick in range(plain.n_ticks + 1):
        a, b = plain.at(tick, kin), filtered.at(tick, kin)
        np.testing.assert_array_equal(b.zmp, a.zmp)
        k = tick - start
        if not 0 <= k < ticks:
            np.testing.assert_array_equal(b.com, a.com)
            continue
        np.testing.assert_allclose(b.com[:2] - a.com[:2], dc[k], atol=1e-15)
        np.testing.assert_allclose(b.com_velocity[:2] - a.com_velocity[:2], rate[k], atol=1e-12)
        np.testing.assert_allclose(
            b.com_acceleration[:2] - a.com_acceleration[:2], acceleration[k], atol=1e-9
        )
        assert b.com[2] == a.com[2]
    assert filtered.heights == {i: float(kin.c[2]) for i in range(len(task.phases))}
    last = len(task.phases) - 1
    steady = np.full((plain.phase_ticks[last] + 1, 2), 0.01)
    ending = Scenario(task, robot, {last: steady})
    for tick in range(plain.n_ticks + 1):
        shift = ending.at(tick, kin).com[:2] - plain.at(tick, kin).com[:2]
    free, _, _ = com_offset(steady, task.dt, float(kin.c[2]), free_end=True)
    np.testing.assert_allclose(shift, free[-1], atol=1e-15)
    assert np.all(free[-1] < -0.006)  # not back to 0 at the end (0.5 s of a 0.3 s lag)


@pytest.mark.parametrize(
    ("name", "share"),
    [("walk.yaml", 0.3), ("walk_g1.yaml", 0.3), ("single_support_reach.yaml", 0.6)],
)
def test_the_dynamics_filter_puts_the_multibody_zmp_on_p_d(name: str, share: float) -> None:
    """A task with the dynamics filter (walks; and the G1's squat before its walk, and a
    reach on one foot, motion phases): p_d is unchanged over the first phase (a later phase
    is planned from where the robot is at its start, which the filter moves: the G1's CoM
    by 2.2 mm at its walk's, nearer its reference), and the multibody ZMP of the kinematic
    run is several times closer to p_d than without (RMS)."""
    task, robot = load_task(ROOT / "tasks" / name)
    first = int(Scenario(task, robot).phase_starts[1]) if len(task.phases) > 1 else None

    def zmp_error(passes: int) -> tuple[float, np.ndarray]:
        controller = task.controller.model_copy(update={"dynamics_filter": passes})
        rec = run(task.model_copy(update={"controller": controller}), robot, "qp")
        zmp = ZmpMeter(robot, task.dt).trajectory(rec.q)
        error = np.linalg.norm(zmp - rec.zmp_ref, axis=1)
        return float(np.sqrt(np.mean(error**2))), rec.zmp_ref[:first]

    without, p_d = zmp_error(0)
    filtered, p_d_filtered = zmp_error(1)
    np.testing.assert_allclose(p_d_filtered, p_d, atol=1e-12)
    assert without > 1e-3
    assert filtered < share * without

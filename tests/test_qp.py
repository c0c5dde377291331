"""The strict-priority QP: equal to FSEM where it must be, limits never crossed, priorities
strict, backends in agreement."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from wbqp.cli import main
from wbqp.command import Command, build_command
from wbqp.kinematics import Kinematics
from wbqp.record import Measures, RunRecord, summary
from wbqp.robot import Robot
from wbqp.run import run
from wbqp.scenario import Scenario
from wbqp.solvers import Solution
from wbqp.solvers.backends import available_backends
from wbqp.solvers.fsem import FsemSolver
from wbqp.solvers.qp import QpSolver, lexicographic_lstsq
from wbqp.taskfile import load_task
from wbqp.types import LIMBS

from .conftest import TASKS, write_task

SQUARE = """\
name: square
robot: {robot}
dt: 0.005
phases:
  - duration: 1.0
    support: double
    com: {{offset: [0.02, -0.03, -0.04]}}
    body: {{rotation: [0.0, 0.05, 0.1]}}
  - duration: 1.0
    support: double
    com: {{offset: [-0.02, 0.03, 0.02]}}
"""

FAR = """\
name: far
robot: talos
dt: 0.005
phases:
  - duration: 1.5
    support: double
    targets:
      - {limb: left_hand, offset: [0.55, 0.0, 0.1]}
  - duration: 0.5
    support: double
"""


class Both:
    """Solves each tick with FSEM and the QP, checks them against each other and against
    every task, and moves the robot with `lead`'s rates."""

    name = "both"

    def __init__(self, robot: Robot, lead: str, **qp_options: object) -> None:
        self.fsem = FsemSolver(robot)
        self.qp = QpSolver(robot, **qp_options)  # type: ignore[arg-type]
        self.lead = lead
        self.rate_gap = 0.0
        self.task_gap = 0.0

    def solve(self, kin: Kinematics, cmd: Command, dt: float) -> Solution:
        a, b = self.fsem.solve(kin, cmd, dt), self.qp.solve(kin, cmd, dt)
        self.rate_gap = max(self.rate_gap, float(np.max(np.abs(a.v - b.v))))
        for v in (a.v, b.v):
            gaps = [
                np.abs(kin.Jcom @ v - cmd.com_velocity).max(),
                np.abs(kin.R_o @ v[3:6] - cmd.body_angular_velocity).max(),
            ]
            gaps.append(np.abs(kin.frame_jacobian(cmd.base_limb) @ v).max())
            gaps += [
                np.abs(kin.frame_jacobian(limb) @ v - x).max() for limb, x in cmd.embedded.items()
            ]
            gaps += [np.abs(v[kin.limbs[limb].idx_v]).max() for limb in cmd.still]
            self.task_gap = max(self.task_gap, max(gaps))
        return a if self.lead == "fsem" else b


@pytest.mark.parametrize("robot_name", ["talos", "g1"])
@pytest.mark.parametrize(
    "shortcut, backend",
    [(True, "active-set"), (False, "active-set"), (False, "daqp")],
    ids=["shortcut", "active-set", "cascade"],
)
def test_qp_equals_fsem_on_a_square_task(
    tmp_path: Path, robot_name: str, shortcut: bool, backend: str
) -> None:
    """Only the CoM, the body and the feet move, the hands are held: no redundancy, no active
    limit. The QP's rates are FSEM's at every tick: by the shortcut, by the active set run on
    every tick, by the cascade run on every tick."""
    task, robot = load_task(write_task(tmp_path, SQUARE.format(robot=robot_name)))
    both = Both(robot, "qp", unconstrained_first=shortcut, backend=backend)
    rec = run(task, robot, "qp", solver=both)
    cascade = not shortcut and backend != "active-set"
    assert rec.failures == 0 and rec.cascade_ticks == (len(rec.q) - 1 if cascade else 0)
    assert both.rate_gap < (1e-6 if cascade else 1e-8)
    assert both.task_gap < (1e-7 if cascade else 1e-9)


def test_with_redundancy_both_meet_every_task() -> None:
    task, robot = load_task(TASKS / "stretch_arms.yaml")
    both = Both(robot, "qp")
    run(task, robot, "qp", solver=both)
    assert both.task_gap < 1e-9
    assert (
        both.rate_gap > 1e-6
    )  # the arms' redundancy is resolved differently (posture vs min-norm)


@pytest.fixture(scope="module")
def far_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, object], RunRecord]:
    path = write_task(tmp_path_factory.mktemp("far"), FAR)
    task, robot = load_task(path)
    rec = run(task, robot, "qp")
    return summary(rec, Measures(rec)), rec


def test_unreachable_target_keeps_limits_contacts_and_balance(
    far_run: tuple[dict[str, object], RunRecord],
) -> None:
    s, _ = far_run
    assert s["failures"] == 0
    assert s["max_joint_limit_violation_rad"] <= 1e-9
    assert s["max_velocity_ratio"] <= 1.0 + 1e-9
    assert s["max_support_drift_m"] < 1e-6
    assert s["max_com_error_m"] < 3e-3
    assert s["min_zmp_margin_m"] > 0.0
    assert s["final_target_error_m"] > 0.1  # out of reach, and reported so
    assert "target left_hand" in s["unmet_tasks"]  # type: ignore[operator]
    assert s["active_limits"]


def test_priority_balance_at_solver_precision_while_the_hand_takes_the_rest(
    far_run: tuple[dict[str, object], RunRecord],
) -> None:
    """Over every tick (the shortcut's and the active set's): only the hand's target is
    ever unmet (residual over 1e-7), on many ticks, and bounds bound on some."""
    _, rec = far_run
    assert set(rec.unmet) == {"target left_hand"}
    assert rec.unmet_ticks["target left_hand"] > 50
    assert np.count_nonzero(rec.active_bounds) > 20 and rec.cascade_ticks == 0


class WithCascade(QpSolver):
    """The active set's tick, with the cascade on daqp solving the same tick beside it: the
    tasks each reports unmet by over 1e-5 (well above MET) collected tick by tick."""

    def __init__(self, robot: Robot) -> None:
        super().__init__(robot)
        self.cascade = QpSolver(robot, backend="daqp")
        self.unmet: list[tuple[set[str], set[str], bool]] = []

    def solve(self, kin: Kinematics, cmd: Command, dt: float) -> Solution:
        sol, other = super().solve(kin, cmd, dt), self.cascade.solve(kin, cmd, dt)
        clear = [{k for k, r in s.unmet.items() if r > 1e-5} for s in (sol, other)]
        self.unmet.append((clear[0], clear[1], other.cascade))
        return sol


def test_the_cascade_reports_the_unmet_tasks_the_active_set_does(tmp_path: Path) -> None:
    """On the hand out of reach, the cascade (its Python path, `QpSolver.resolve`, on the
    ticks where bounds bind) names the same unmet tasks as the active set on every tick."""
    task, robot = load_task(write_task(tmp_path, FAR))
    solver = WithCascade(robot)
    run(task, robot, "qp", solver=solver)
    assert all(ours == theirs for ours, theirs, _ in solver.unmet)
    assert sum(bool(ours) and cascade for ours, _, cascade in solver.unmet) > 20


def test_unreachable_task_exits_0_and_names_what_was_not_met(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write_task(tmp_path, FAR)
    assert main(["run", str(path), "--solver", "qp"]) == 0
    out = capsys.readouterr().out
    assert "not met (qp): target left_hand" in out and "limits reached" in out


def test_position_limit_is_reached_not_crossed(talos: Robot) -> None:
    """A joint driven at its stop arrives at it (braking) and stays within it to rounding."""
    from wbqp.limits import JointLimits

    limits = JointLimits(talos)
    q = talos.q_nominal.copy()
    i = talos.model.getJointId("arm_left_4_joint")
    k = talos.model.idx_qs[i] - 7
    dt = 0.005
    for _ in range(400):
        ub = limits.bounds(q, dt)[1]
        q[7 + k] += ub[k] * dt  # always push up at the bound
        assert q[7 + k] <= limits.q_max[k]
    assert limits.q_max[k] - q[7 + k] < 1e-6


def _problems(robot: Robot) -> list[tuple[object, ...]]:
    """Cascade problems from the out-of-reach task, where limits bind."""
    task, _ = load_task(write_task(Path(__import__("tempfile").mkdtemp()), FAR))
    problems = []

    class Capture(QpSolver):
        def _cascade(self, levels, damping, lb, ub):  # type: ignore[no-untyped-def]
            problems.append((levels, damping, lb.copy(), ub.copy()))
            return super()._cascade(levels, damping, lb, ub)

    run(task, robot, "qp", solver=Capture(robot, backend="daqp"))
    return problems[::6]


@pytest.mark.parametrize("backend", [b for b in available_backends() if b != "daqp"])
def test_every_backend_gives_the_same_rates(talos: Robot, backend: str) -> None:
    problems = _problems(talos)
    assert len(problems) >= 5
    reference = QpSolver(talos, backend="daqp")
    other = QpSolver(talos, backend=backend)
    tol = 1e-3 if backend == "clarabel" else 1e-6  # interior point, see backends.py
    for problem in problems:
        x_ref = reference._cascade(*problem)  # type: ignore[arg-type]
        x = other._cascade(*problem)  # type: ignore[arg-type]
        assert x_ref is not None and x is not None
        assert np.max(np.abs(x - x_ref)) < tol


def test_lexicographic_lstsq_is_strict(talos: Robot) -> None:
    """Conflicting levels: the first is met exactly, the second in least squares in what is left."""
    from wbqp.solvers.qp import Level

    rng = np.random.default_rng(3)
    n = 10
    A1, b1 = rng.normal(size=(6, n)), rng.normal(size=6)
    A2, b2 = rng.normal(size=(8, n)), rng.normal(size=8)
    x, damping = lexicographic_lstsq([Level("1", A1, b1), Level("2", A2, b2)], n)
    assert np.allclose(A1 @ x, b1, atol=1e-12) and damping == [0.0, 0.0]
    # the second level's least squares over the first's solution set, by brute force
    x0 = np.linalg.lstsq(A1, b1, rcond=None)[0]
    Z = np.linalg.svd(A1)[2][6:].T
    y = np.linalg.lstsq(A2 @ Z, b2 - A2 @ x0, rcond=None)[0]
    assert np.allclose(x, x0 + Z @ y, atol=1e-10)


def test_a_task_just_unmet_is_named_by_the_cascade_and_the_active_set(talos: Robot) -> None:
    """The left arm held still by its bounds (lb = ub = 0) while its hand is asked to move at
    1e-6 m/s and the right one to stay: both hands' residuals (one level) lie between MET and
    100 MET, and the cascade's Python path (`QpSolver.resolve`) names both unmet with the
    active set's residuals, as the active set does."""
    task, _ = load_task(TASKS / "stretch_arms.yaml")
    kin = Kinematics(talos)
    kin.update(talos.q_nominal)
    refs = Scenario(task, talos).at(0, kin)
    cmd = build_command(refs, kin, np.zeros(3))
    cmd.twists[[LIMBS.index("left_hand"), LIMBS.index("right_hand")]] = 0.0
    cmd.twists[LIMBS.index("left_hand"), 0] = 1e-6  # [m/s]
    active, cascade = QpSolver(talos), QpSolver(talos, backend="daqp")
    lb, ub = active.limits.bounds(kin.q, 0.005)
    arm = talos.limbs["left_hand"].idx_v - 6
    lb[arm] = ub[arm] = 0.0
    ours, theirs = active.finish(kin, cmd, lb, ub), cascade.finish(kin, cmd, lb, ub)
    assert theirs.cascade and set(ours.unmet) == set(theirs.unmet)
    assert set(ours.unmet) == {"target left_hand", "target right_hand"}  # (one level: both)
    for name, residual in ours.unmet.items():
        assert 1e-7 < residual < 1e-5 and abs(theirs.unmet[name] - residual) < 1e-9

"""What a run writes (docs/run-output.md): the npz arrays and the JSON summary.

Every figure of the summary is computed here from the recorded configurations, the same
way an independent checker would: forward kinematics of each `q`, the multibody ZMP by
central differences, limits from the URDF.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from wbqp.control.stability import exact_stable, iss_bounds, lyapunov_condition, omega_n
from wbqp.errors import InputError
from wbqp.outputs import write_arrays
from wbqp.robot import Robot, load_robot
from wbqp.scenario import References, Scenario
from wbqp.solvers import Solution
from wbqp.types import FEET, LIMBS, FloatArray, IntArray
from wbqp.zmp import ZmpMeter, signed_margin, support_polygon


@dataclass
class RunRecord:
    """Everything a run produced, per tick, in the reduced model (see wbqp.record)."""

    robot: Robot
    scenario: Scenario
    solver: str
    q: FloatArray  # (T, nq) reduced
    com_ref: FloatArray  # (T, 3)
    zmp_ref: FloatArray  # (T, 2)
    support: FloatArray  # (T, 2) bool: left, right foot in support
    target_ref: FloatArray  # (T, 4, 3) target position per limb, NaN where none
    tick_time: FloatArray  # (T,) [s]
    eps: FloatArray  # (T, 2) disturbance on the CoM velocity [m/s]
    active_bounds: IntArray  # (T,) joint bounds active in the solution that led to sample k
    failures: int = 0
    aborted: bool = False
    unmet: dict[str, float] = field(default_factory=dict)  # task -> largest residual seen
    unmet_ticks: dict[str, int] = field(default_factory=dict)  # task -> ticks it was not met
    active_limits: dict[str, int] = field(default_factory=dict)  # joint -> ticks on a limit
    cascade_ticks: int = 0  # ticks where the QP cascade ran
    failure: str = ""  # what the solver said at the first failed tick
    abort_reason: str = ""  # why the run stopped early, with the tick

    def record_references(self, k: int, refs: References) -> None:
        """Tick k's references, and each phase's goals the first time it is seen."""
        self.com_ref[k] = refs.com
        self.zmp_ref[k] = refs.zmp
        self.support[k] = [foot in refs.support for foot in FEET]
        for i, limb in enumerate(LIMBS):
            if limb in refs.targeted:
                self.target_ref[k, i] = refs.poses[limb].placement.translation
        if refs.phase not in self.target_goals:
            self.com_goals[refs.phase] = refs.com_goal.copy()
            self.target_goals[refs.phase] = {
                LIMBS.index(limb): end.translation.copy() for limb, end in refs.target_ends.items()
            }

    def record_solution(self, k: int, sol: Solution) -> None:
        """What the solver said at tick k: failures, unmet tasks, active limits (whose count
        goes to sample k + 1, the configuration the tick led to)."""
        if not sol.ok:
            self.failures += 1
            self.failure = self.failure or f"tick {k}: {sol.message}"
        for name, residual in sol.unmet.items():
            self.unmet[name] = max(self.unmet.get(name, 0.0), residual)
            self.unmet_ticks[name] = self.unmet_ticks.get(name, 0) + 1
        self.cascade_ticks += sol.cascade
        for joint in sol.active:
            self.active_limits[joint] = self.active_limits.get(joint, 0) + 1
        self.active_bounds[k + 1] = len(sol.active)

    def abort(self, tick: int, cause: str) -> None:
        """Stop the run at `tick` for `cause`: the ticks before it are kept."""
        self.aborted = True
        self.abort_reason = f"tick {tick} (t = {tick * self.scenario.dt:.3f} s): {cause}"

    def truncate(self, n: int) -> None:
        """Keep the first n samples of every per-tick array."""
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, np.ndarray):
                setattr(self, f.name, value[:n])

    target_goals: dict[int, dict[int, FloatArray]] = field(
        default_factory=dict
    )  # phase -> limb -> end
    com_goals: dict[int, FloatArray] = field(default_factory=dict)  # phase -> c_d at its end
    ticks_done: int = 0


def gravity_loads(robot: Robot, q_full: FloatArray) -> FloatArray:
    """(T, joints): each URDF joint's static gravity torque at the configurations q_full
    (T, nq_full) over its URDF effort limit, for the joints whose subtree holds no foot:
    the torque that holds what lies beyond the joint still (pinocchio's generalised
    gravity). NaN for the others (a leg's torque depends on how the soles share the
    weight) and for joints without an effort limit. Joints as `Robot.full_joint_names`."""
    model = robot.full_model
    data = model.createData()
    feet = {model.frames[model.getFrameId(robot.limbs[f].end_frame)].parentJoint for f in FEET}
    joints = range(2, model.njoints)  # the URDF's joints, one DoF each, after the free-flyer
    columns = np.array([model.joints[j].idx_v for j in joints])
    effort = np.array(model.effortLimit, dtype=float)[columns]
    free = np.array([not feet & set(model.subtrees[j]) for j in joints]) & (effort > 0)
    loads = np.full((len(q_full), len(columns)), np.nan)
    for k, q in enumerate(q_full):
        tau = pin.computeGeneralizedGravity(model, data, q)[columns]
        loads[k, free] = np.abs(tau[free]) / effort[free]
    return loads


def gravity_figures(
    robot: Robot, t: FloatArray, loads: FloatArray, counted: np.ndarray | None = None
) -> dict[str, Any]:
    """The summaries' figures of `gravity_loads` (T, joints) at times t [s], on the samples
    `counted` (T,) bool (all where None): `max_gravity_load`, the largest load, and
    `gravity_over_effort`, joint name -> {`from_s`, the first time its load passes 1, and
    `ratio_max`, its largest} for the joints whose load passes 1."""
    kept = np.nan_to_num(loads)
    if counted is not None:
        kept = np.where(counted[:, None], kept, 0.0)
    return {
        "max_gravity_load": float(kept.max(initial=0.0)),
        "gravity_over_effort": {
            robot.full_joint_names[j]: {
                "from_s": float(t[np.argmax(kept[:, j] > 1.0)]),
                "ratio_max": float(kept[:, j].max()),
            }
            for j in np.flatnonzero(kept.max(axis=0, initial=0.0) > 1.0)
        },
    }


class Measures:
    """Per-tick quantities recomputed from the configurations of a `RunRecord`."""

    def __init__(self, rec: RunRecord) -> None:
        robot = rec.robot
        model, data = robot.model, robot.model.createData()
        T = len(rec.q)
        self.com = np.zeros((T, 3))
        self.limb_pos = np.zeros((T, len(LIMBS), 3))
        self.limb_rot = np.zeros((T, len(LIMBS), 3, 3))
        self.margin = np.zeros(T)
        for k, q in enumerate(rec.q):
            self.com[k] = pin.centerOfMass(model, data, q)
            pin.framesForwardKinematics(model, data, q)
            for i, limb in enumerate(LIMBS):
                placement = data.oMf[robot.limbs[limb].frame_id]
                self.limb_pos[k, i] = placement.translation
                self.limb_rot[k, i] = placement.rotation
        self.zmp = ZmpMeter(robot, rec.scenario.dt).trajectory(rec.q)
        for k in range(T):
            corners = [
                robot.soles[foot].corners(pin.SE3(self.limb_rot[k, i], self.limb_pos[k, i]))
                for i, foot in enumerate(FEET)
                if rec.support[k, i]
            ]
            self.margin[k] = signed_margin(self.zmp[k], support_polygon(np.vstack(corners)))
        self.q_full = robot.to_full(rec.q)
        self.gravity_load = gravity_loads(robot, self.q_full)  # (T, joints)
        # ISS (Theorem 1): errors (28)-(29) per horizontal axis and the Lyapunov function (37)
        gains = rec.scenario.task.controller
        self.omega_n = omega_n(float(rec.com_ref[0, 2]))
        self.e_c = rec.com_ref[:, :2] - self.com[:, :2]
        self.e_p = rec.zmp_ref - self.zmp
        self.V = 0.5 * ((gains.kc**2 - self.omega_n**2) * self.e_c**2 + gains.kp**2 * self.e_p**2)


def support_drift(rec: RunRecord, m: Measures) -> float:
    """Largest distance [m] of a support foot from where its current support interval began."""
    worst = 0.0
    for i in range(len(FEET)):
        since: FloatArray | None = None
        for k in range(len(rec.q)):
            if not rec.support[k, i]:
                since = None
                continue
            if since is None:
                since = m.limb_pos[k, i]
            worst = max(worst, float(np.linalg.norm(m.limb_pos[k, i] - since)))
    return worst


def phase_end_errors(rec: RunRecord, m: Measures) -> tuple[float, float]:
    """(CoM, target) errors [m] at each phase end against where the task file puts them."""
    sc = rec.scenario
    com_err, target_err = 0.0, 0.0
    for index in range(len(sc.phases)):
        end = int(sc.phase_starts[index + 1])
        if end >= len(rec.q):
            break
        com_err = max(com_err, float(np.linalg.norm(m.com[end] - rec.com_goals[index])))
        for i, goal in rec.target_goals.get(index, {}).items():
            target_err = max(target_err, float(np.linalg.norm(m.limb_pos[end, i] - goal)))
    return com_err, target_err


def summary(rec: RunRecord, m: Measures) -> dict[str, Any]:
    robot = rec.robot
    full = robot.full_model
    ticks = rec.tick_time[1:] * 1e6
    joints = m.q_full[:, 7:]
    lower, upper = full.lowerPositionLimit[7:], full.upperPositionLimit[7:]
    violation = np.maximum(np.maximum(joints - upper, lower - joints), 0.0)
    dt = rec.scenario.dt
    vlim = full.velocityLimit[6:]
    qdot = np.abs(np.diff(joints, axis=0)) / dt if len(joints) > 1 else np.zeros((1, len(vlim)))
    ratio = qdot[:, vlim > 0] / vlim[vlim > 0]
    target_err = np.linalg.norm(m.limb_pos - rec.target_ref, axis=2)
    com_end, target_end = phase_end_errors(rec, m)
    return {
        "solver": rec.solver,
        "robot": robot.name,
        "ticks": int(len(rec.q) - 1),
        "tick_us_median": float(np.median(ticks)) if len(ticks) else 0.0,
        "tick_us_p95": float(np.percentile(ticks, 95)) if len(ticks) else 0.0,
        "max_com_error_m": float(np.max(np.linalg.norm(m.com - rec.com_ref, axis=1))),
        "max_support_drift_m": support_drift(rec, m),
        "max_target_error_m": float(np.nanmax(target_err, initial=0.0)),
        "final_target_error_m": target_end,
        "max_joint_limit_violation_rad": float(np.max(violation)),
        "max_velocity_ratio": float(np.max(ratio)) if ratio.size else 0.0,
        "min_zmp_margin_m": float(np.min(m.margin)),
        "failures": int(rec.failures),
        # additions (docs/run-output.md)
        "max_phase_end_com_error_m": com_end,
        "max_zmp_error_m": float(np.max(np.linalg.norm(m.zmp - rec.zmp_ref, axis=1))),
        "aborted": bool(rec.aborted),
        "abort_reason": rec.abort_reason,
        "unmet_tasks": {
            name: {"max_residual": float(r), "ticks": rec.unmet_ticks[name]}
            for name, r in rec.unmet.items()
        },
        "active_limits": dict(sorted(rec.active_limits.items())),
        **iss_summary(rec, m),
        "cascade_ticks": rec.cascade_ticks,
        "first_failure": rec.failure,
        **gravity_figures(robot, np.arange(len(rec.q)) * dt, m.gravity_load),
    }


def iss_summary(rec: RunRecord, m: Measures) -> dict[str, Any]:
    """Largest errors against the ultimate bound (38) predicts for the disturbance bounds."""
    gains, d = rec.scenario.task.controller, rec.scenario.task.disturbance
    return {
        "max_e_c_m": float(np.max(np.abs(m.e_c))),
        "max_e_p_m": float(np.max(np.abs(m.e_p))),
        "iss_bound": iss_bounds(gains.kp, gains.kc, m.omega_n, d.amplitude, d.rate),
        "omega_n": m.omega_n,
        "lyapunov_condition": lyapunov_condition(gains.kp, gains.kc, m.omega_n),
        "exact_stable": exact_stable(gains.kp, gains.kc),
    }


def robot_arrays(robot: Robot) -> dict[str, np.ndarray]:
    """What a run's or a sim's npz says of its robot (`read_run` finds it by these)."""
    return dict(
        joint_names=np.array(robot.full_joint_names),
        robot=np.array(robot.name),
        urdf=np.array(str(robot.urdf_path)),
        robot_config=np.array(str(robot.file.resolve())),  # an addition
    )


def run_arrays(rec: RunRecord, m: Measures) -> dict[str, np.ndarray]:
    """The npz arrays of docs/run-output.md."""
    T = len(rec.q)
    return dict(
        t=np.arange(T) * rec.scenario.dt,
        q=m.q_full,
        **robot_arrays(rec.robot),
        com_ref=rec.com_ref,
        com=m.com,
        zmp_ref=rec.zmp_ref,
        zmp=m.zmp,
        tick_time=rec.tick_time,
        active_bounds=rec.active_bounds,
        # additions (docs/run-output.md)
        support=rec.support,
        limb_names=np.array(LIMBS),
        limb_pos=m.limb_pos,
        target_ref=rec.target_ref,
        zmp_margin=m.margin,
        phase_starts=rec.scenario.phase_starts * rec.scenario.dt,
        footprints=footprint_corners(rec),
        e_c=m.e_c,
        e_p=m.e_p,
        V=m.V,
        eps=rec.eps,
        aborted=np.array(rec.aborted),
        abort_reason=np.array(rec.abort_reason),
    )


def write_npz(path: Path, rec: RunRecord, m: Measures) -> None:
    """The run's arrays as an npz at exactly `path`, written whole or not at all."""
    write_arrays(path, run_arrays(rec, m))


def footprint_corners(rec: RunRecord) -> FloatArray:
    """Sole corners (F, 4, 3) [m] of every footprint the run's walks planned."""
    corners = [
        rec.robot.soles[foot].corners(placement)
        for plan in rec.scenario.walks
        for foot, placement in plan.footprints()
    ]
    return np.array(corners) if corners else np.zeros((0, 4, 3))


# what `read_run` needs of an npz, with each array's number of dimensions: of `wbqp run`'s,
# and of `wbqp sim`'s (docs/sim-output.md), whose CoP is NaN where nothing touches
RUN_ARRAYS = {"t": 1, "q": 2, "com": 2, "zmp": 2, "zmp_ref": 2, "support": 2, "target_ref": 3}
SIM_ARRAYS = {"t": 1, "q": 2, "com": 2, "cop": 2, "zmp_ref": 2, "support": 2}
MAY_BE_NAN = ("target_ref", "cop")


def read_run(path: Path) -> tuple[Robot, dict[str, np.ndarray]]:
    """A run written by `wbqp run --out` or `wbqp sim --out`, checked before use: an npz
    without pickled data, with the arrays of a run of the robot it names (found by its
    config file, else by name), of consistent shapes and finite. Anything else raises
    InputError. A sim's arrays come with `zmp` (the CoP, held where nothing touched) and
    `target_ref` (none), as a run's."""

    def bad(found: str) -> InputError:
        return InputError(path, "", found, "a run written by `wbqp run --out` or `wbqp sim --out`")

    if not path.is_file():
        raise bad("no such file")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
        raise bad(f"a file that is not a readable npz ({type(exc).__name__})") from None
    needed = SIM_ARRAYS if "cop" in arrays else RUN_ARRAYS
    missing = [k for k in (*needed, "robot", "joint_names") if k not in arrays]
    if missing:
        raise bad(f"an npz without {', '.join(missing)}")
    config = str(arrays.get("robot_config", ""))
    name = config if config and Path(config).is_file() else str(arrays["robot"])
    try:
        robot = load_robot(name)
    except InputError as exc:
        robot_name = str(arrays["robot"])[:40]
        raise bad(f"a run of robot {robot_name!r}, which cannot be loaded ({exc})") from None
    T = len(arrays["t"])
    for key, ndim in needed.items():
        a = arrays[key]
        if a.ndim != ndim or len(a) != T or a.dtype.kind not in "fb":
            raise bad(f"an array {key!r} of shape {a.shape} and type {a.dtype}")
        if key not in MAY_BE_NAN and not np.all(np.isfinite(a)):
            raise bad(f"non-finite values in {key!r}")
    if T == 0 or arrays["q"].shape[1] != robot.full_model.nq:
        raise bad(
            f"q of shape {arrays['q'].shape}, not (T, {robot.full_model.nq}) for {robot.name}"
        )
    if tuple(str(n) for n in arrays["joint_names"]) != robot.full_joint_names:
        raise bad(f"joint names that are not {robot.name}'s")
    return robot, sim_as_run(arrays) if needed is SIM_ARRAYS else arrays


def sim_as_run(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """A sim's arrays with a run's `zmp` (the CoP, held where nothing touched; the CoM
    before any contact) and `target_ref` (none), for the viewer."""
    zmp = np.array(arrays["cop"], dtype=float)
    for k in range(len(zmp)):
        if not np.all(np.isfinite(zmp[k])):
            zmp[k] = zmp[k - 1] if k else arrays["com"][0, :2]
    target_ref = np.full((len(zmp), len(LIMBS), 3), np.nan)
    return {**arrays, "zmp": zmp, "target_ref": target_ref}

"""The pinocchio models a robot config (wbqp.robot_config) describes.

A config names a URDF inside example-robot-data, the body (base) frame, the four limbs
`left_foot right_foot left_hand right_hand` (joints and end frame), the joints locked by
default, the nominal posture and each foot's sole rectangle. `Robot` loads the URDF with a
free-flyer root, locks joints (pinocchio's reduced model: locked joints are welded at their
nominal value) and places the nominal posture with both soles flat on z = 0, the feet's
midpoint at the origin and the heading along +x. See docs/robots.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from wbqp.errors import RobotConfigError
from wbqp.robot_config import (
    LimbConfig,
    RobotConfig,
    available_robots,
    config_path,
    load_config,
    models_share,
    robots_dir,
)
from wbqp.types import FEET, LIMBS, FloatArray, IntArray, LimbName

# the joints wbqp's compiled kinematics handle (wbqp.tree), with their axis where it is fixed
REVOLUTE_JOINTS = {
    "JointModelRX": (1.0, 0.0, 0.0),
    "JointModelRY": (0.0, 1.0, 0.0),
    "JointModelRZ": (0.0, 0.0, 1.0),
    "JointModelRevoluteUnaligned": None,
}


@dataclass(frozen=True)
class Limb:
    """One limb of the paper (Sec. 2): a chain of active joints from the body to an end frame.

    `idx_v` are the limb's columns in the reduced model's velocity vector (the paper's q_i'),
    `idx_q` its entries in the configuration vector.
    """

    name: LimbName
    end_frame: str
    frame_id: int
    joint_names: tuple[str, ...]
    idx_q: IntArray
    idx_v: IntArray
    reach_m: float  # longest distance from the limb's first joint to its end frame


@dataclass(frozen=True)
class Sole:
    """A foot's sole rectangle, in the foot's end frame [m]."""

    x: tuple[float, float]
    y: tuple[float, float]
    z: float

    def corners(self, placement: pin.SE3) -> FloatArray:
        """The four corners in the world frame, (4, 3)."""
        local = np.array(
            [
                [x, y, self.z]
                for x, y in (
                    (self.x[0], self.y[0]),
                    (self.x[1], self.y[0]),
                    (self.x[1], self.y[1]),
                    (self.x[0], self.y[1]),
                )
            ]
        )
        return np.asarray(local @ placement.rotation.T + placement.translation)


class Robot:
    """A robot config bound to its pinocchio models.

    `full_model` is the URDF with a free-flyer root (the run output's `q`); `model` is the
    reduced model with the locked joints welded, in which every computation happens.
    """

    def __init__(self, config: RobotConfig, file: Path, extra_locked: tuple[str, ...] = ()) -> None:
        self.config = config
        self.file = file
        self.name = config.name
        robots = models_share() / "example-robot-data" / "robots"
        self.urdf_path = robots / config.urdf
        if not self.urdf_path.is_file():
            raise RobotConfigError(
                file, "urdf", repr(config.urdf), "a URDF inside example-robot-data"
            )
        self.package_dirs = [str(models_share())]
        try:
            self.full_model: pin.Model = pin.buildModelFromUrdf(
                str(self.urdf_path), pin.JointModelFreeFlyer()
            )
        except (ValueError, RuntimeError) as exc:
            raise RobotConfigError(
                file, "urdf", f"{config.urdf!r}, which pinocchio cannot read ({exc})", "a URDF"
            ) from None
        full = self.full_model
        q_full = self._nominal_full(file)
        self.locked_joints = tuple(dict.fromkeys([*config.locked_joints, *extra_locked]))
        for i, name in enumerate(config.locked_joints):
            self._check_joint(file, f"locked_joints[{i}]", name)
        lock_ids = [full.getJointId(n) for n in self.locked_joints]
        self.model: pin.Model = pin.buildReducedModel(full, lock_ids, q_full)
        model = self.model
        if not model.existFrame(config.body_frame):
            raise RobotConfigError(
                file, "body_frame", repr(config.body_frame), "a frame of the URDF"
            )
        self.limbs = {name: self._limb(file, name, config.limbs[name]) for name in LIMBS}
        self._check_all_joints_assigned(file)
        self.soles = {name: Sole(s.x, s.y, s.z) for name, s in config.soles.items()}
        width = max(len(limb.idx_v) for limb in self.limbs.values())
        self.limb_ncols = np.array([len(self.limbs[n].idx_v) for n in LIMBS], dtype=np.int64)
        self.limb_cols = np.zeros((len(LIMBS), width), dtype=np.int64)  # padded idx_v, LIMBS order
        for i, name in enumerate(LIMBS):
            self.limb_cols[i, : self.limb_ncols[i]] = self.limbs[name].idx_v
        self.total_mass_kg = float(sum(inertia.mass for inertia in model.inertias))
        # reduced -> full configuration map (the free-flyer's 7 entries come first in both)
        self._q_full_template = q_full
        red_idx, full_idx = [np.arange(7)], [np.arange(7)]
        for j in range(2, model.njoints):
            jf = full.getJointId(model.names[j])
            red_idx.append(np.arange(model.idx_qs[j], model.idx_qs[j] + model.nqs[j]))
            full_idx.append(np.arange(full.idx_qs[jf], full.idx_qs[jf] + full.nqs[jf]))
        self._red_q_idx = np.concatenate(red_idx)
        self._full_q_idx = np.concatenate(full_idx)
        self.full_joint_names = tuple(full.names[j] for j in range(2, full.njoints))
        self.q_nominal = self._place_on_ground(file, self.from_full(q_full))
        self.nominal_com = pin.centerOfMass(model, model.createData(), self.q_nominal).copy()

    # ---------------------------------------------------------------- construction
    def _check_joint(self, file: Path, path: str, name: str) -> None:
        full = self.full_model
        if not full.existJointName(name) or full.getJointId(name) == 1:
            joints = [full.names[j] for j in range(2, full.njoints)]
            raise RobotConfigError(
                file,
                path,
                repr(name),
                f"a joint of {self.urdf_path.name} ({', '.join(joints[:6])}, ...)",
            )

    def _nominal_full(self, file: Path) -> FloatArray:
        full, cfg = self.full_model, self.config
        q = pin.neutral(full)
        if cfg.nominal.srdf_state is not None:
            if cfg.srdf is None:
                raise RobotConfigError(
                    file,
                    "nominal.srdf_state",
                    repr(cfg.nominal.srdf_state),
                    "an `srdf` entry to read it from",
                )
            srdf = models_share() / "example-robot-data" / "robots" / cfg.srdf
            if not srdf.is_file():
                raise RobotConfigError(
                    file, "srdf", repr(cfg.srdf), "an SRDF inside example-robot-data"
                )
            pin.loadReferenceConfigurations(full, str(srdf), False)
            if cfg.nominal.srdf_state not in full.referenceConfigurations:
                raise RobotConfigError(
                    file,
                    "nominal.srdf_state",
                    repr(cfg.nominal.srdf_state),
                    f"a group state of {srdf.name}",
                )
            q = np.array(full.referenceConfigurations[cfg.nominal.srdf_state])
        for name, value in cfg.nominal.joints.items():
            self._check_joint(file, f"nominal.joints.{name}", name)
            j = full.getJointId(name)
            lo, hi = (
                full.lowerPositionLimit[full.idx_qs[j]],
                full.upperPositionLimit[full.idx_qs[j]],
            )
            if not lo <= value <= hi:
                raise RobotConfigError(
                    file,
                    f"nominal.joints.{name}",
                    f"{value}",
                    f"a value in [{lo:.4g}, {hi:.4g}] rad",
                )
            q[full.idx_qs[j]] = value
        return np.asarray(q, dtype=float)

    def _limb(self, file: Path, name: LimbName, cfg: LimbConfig) -> Limb:
        model = self.model
        path = f"limbs.{name}"
        if not model.existFrame(cfg.end_frame):
            raise RobotConfigError(
                file, f"{path}.end_frame", repr(cfg.end_frame), f"a frame of {self.urdf_path.name}"
            )
        frame_id = model.getFrameId(cfg.end_frame)
        chain = list(model.supports[model.frames[frame_id].parentJoint])[2:]  # drop universe, root
        chain_names = [model.names[j] for j in chain]
        joints: list[str] = []
        for i, joint in enumerate(cfg.joints):
            self._check_joint(file, f"{path}.joints[{i}]", joint)
            if joint in self.locked_joints:
                continue
            if joint not in chain_names:
                raise RobotConfigError(
                    file,
                    f"{path}.joints[{i}]",
                    repr(joint),
                    f"a joint between the body and {cfg.end_frame} ({', '.join(chain_names)})",
                )
            joints.append(joint)
        for joint in chain_names:
            if joint not in joints and joint not in self.config.body_joints:
                raise RobotConfigError(
                    file,
                    f"{path}.joints",
                    f"{cfg.joints}",
                    f"every unlocked joint from the body to {cfg.end_frame}, {joint!r} too",
                )
        ids = [model.getJointId(j) for j in joints]
        return Limb(
            name=name,
            end_frame=cfg.end_frame,
            frame_id=frame_id,
            joint_names=tuple(joints),
            idx_q=np.array([model.idx_qs[j] for j in ids], dtype=np.intp),
            idx_v=np.array([model.idx_vs[j] for j in ids], dtype=np.intp),
            reach_m=self._reach(chain, frame_id),
        )

    def _reach(self, chain: list[int], frame_id: int) -> float:
        """Sum of the distances between consecutive joint origins down to the end frame."""
        model = self.model
        if not chain:
            return 0.0
        offsets = [np.linalg.norm(model.jointPlacements[j].translation) for j in chain[1:]]
        offsets.append(np.linalg.norm(model.frames[frame_id].placement.translation))
        return float(np.sum(offsets))

    def _check_all_joints_assigned(self, file: Path) -> None:
        assigned = {j for limb in self.limbs.values() for j in limb.joint_names}
        assigned |= set(self.config.body_joints)
        for i, name in enumerate(self.config.body_joints):
            self._check_joint(file, f"body_joints[{i}]", name)
        for j in range(2, self.model.njoints):
            name = self.model.names[j]
            kind = self.model.joints[j].shortname()
            if kind not in REVOLUTE_JOINTS:
                raise RobotConfigError(
                    file,
                    "locked_joints",
                    f"joint {name!r}, a {kind}",
                    "revolute joints only after the free-flyer (wbqp.tree): lock it",
                )
            if name not in assigned:
                raise RobotConfigError(
                    file,
                    "locked_joints",
                    f"joint {name!r} neither locked, in a limb, nor a body joint",
                    "every joint locked, listed in a limb, or in body_joints",
                )

    def _place_on_ground(self, file: Path, q: FloatArray) -> FloatArray:
        """Move the free-flyer so both soles lie flat on z = 0, centred, heading along +x."""
        model, data = self.model, self.model.createData()
        pin.framesForwardKinematics(model, data, q)
        left = data.oMf[self.limbs["left_foot"].frame_id]
        right = data.oMf[self.limbs["right_foot"].frame_id]
        mid = 0.5 * (left.translation + right.translation)
        wanted = pin.SE3(np.eye(3), np.array([0.0, 0.0, -self.soles["left_foot"].z]))
        wanted.translation[:2] = 0.0
        current = pin.SE3(left.rotation, mid)
        correction = wanted * current.inverse()
        base = correction * pin.XYZQUATToSE3(q[:7])
        q = q.copy()
        q[:7] = pin.SE3ToXYZQUAT(base)
        pin.framesForwardKinematics(model, data, q)
        for foot in FEET:
            limb = self.limbs[foot]
            target = pin.SE3(np.eye(3), data.oMf[limb.frame_id].translation.copy())
            target.translation[2] = -self.soles[foot].z
            q = self._leg_ik(q, limb, target)
            pin.framesForwardKinematics(model, data, q)
            offset = np.max(np.abs(pin.log6(data.oMf[limb.frame_id].actInv(target)).vector))
            if offset > 1e-9:
                raise RobotConfigError(
                    file,
                    "nominal",
                    f"a posture where {foot} cannot be laid flat on the ground",
                    "a nominal posture with both soles nearly flat at the same height",
                )
        return q

    def _leg_ik(self, q: FloatArray, limb: Limb, target: pin.SE3) -> FloatArray:
        """Newton steps on the limb's joints that bring its end frame to `target`."""
        model, data = self.model, self.model.createData()
        q = q.copy()
        for _ in range(20):
            pin.framesForwardKinematics(model, data, q)
            error = pin.log6(data.oMf[limb.frame_id].actInv(target)).vector
            if np.max(np.abs(error)) < 1e-12:
                break
            J = pin.computeFrameJacobian(model, data, q, limb.frame_id, pin.LOCAL)[:, limb.idx_v]
            q[limb.idx_q] += np.linalg.lstsq(J, error, rcond=None)[0]
        return q

    # ---------------------------------------------------------------- maps
    def from_full(self, q_full: FloatArray) -> FloatArray:
        """URDF configuration(s) (..., nq_full) -> the reduced model's (..., nq)."""
        q_full = np.asarray(q_full)
        out = np.zeros((*q_full.shape[:-1], self.model.nq))
        out[..., self._red_q_idx] = q_full[..., self._full_q_idx]
        return out

    def to_full(self, q: FloatArray) -> FloatArray:
        """Reduced configuration(s) (..., nq) -> the URDF model's, locked joints held."""
        q = np.asarray(q)
        out = np.broadcast_to(self._q_full_template, (*q.shape[:-1], self.full_model.nq)).copy()
        out[..., self._full_q_idx] = q[..., self._red_q_idx]
        return out

    def velocity_index_in_full(self) -> IntArray:
        """For each entry of the reduced velocity vector, its index in the URDF model's."""
        full, model = self.full_model, self.model
        idx = list(range(6))
        for j in range(2, model.njoints):
            idx.append(full.idx_vs[full.getJointId(model.names[j])])
        return np.array(idx, dtype=np.intp)


def load_robot(name: str, extra_locked: tuple[str, ...] = ()) -> Robot:
    """Load the robot config `name` (a file in robots/ or a path) and its models."""
    path = config_path(name)
    if not path.is_file():
        raise RobotConfigError(
            None,
            "robot",
            repr(name),
            f"a robot config in {robots_dir()} ({', '.join(available_robots())})",
        )
    return Robot(load_config(path), path, extra_locked)

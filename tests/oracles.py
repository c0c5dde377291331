"""Test oracles written apart from the product's kernels.

`pinocchio_zmp`: the multibody ZMP from pinocchio's difference and centroidal momentum rate
(the product computes it in `wbqp.zmp.multibody_zmp`, compiled).

`StackBuilder`: the paper's resolution as a stack of equality tasks A x = b on the joint
rates x = q', built from pinocchio-side Jacobians in numpy (the product builds it in
`qp_stack` of wbqp.solvers.hierarchy, compiled, with per-slot priorities; this is the
default priorities').

The base limb's contact is eliminated as the paper does (Eq. 16): the free-flyer velocity is
v[:6] = B q_1' (`Kinematics.base_limb_body_map`), so v = E x with E = [B S_1; I] and a
whole-body task J v = b becomes (J E) x = b. Joint limits are then plain box bounds on x.

Levels, in strict priority:
  0 contacts   the other support foot's twist (a deadbeat correction of its drift)
  1 balance    the CoM velocity u (Eq. 39) and the body angular velocity w_o,d (Eq. 22)
  2 limbs      the embedded motions (Eq. 23), in two sub-levels:
    2a held      what must not move: a hand with no target keeps its joints still, a free foot
                 with no target holds its world pose
    2b targets   the task file's targets x_i,d'
  3 posture    x = k_post (q_nominal - q), a weak pull to the nominal posture in what is left
Without limits every level is met, as in FSEM, and the split of level 2 changes nothing;
when a target cannot be reached it keeps a held limb from moving to help it.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from wbqp.command import Command
from wbqp.kinematics import Kinematics
from wbqp.solvers.qp import Level
from wbqp.types import FloatArray, IntArray

LEVELS = ("contacts", "balance", "held", "targets", "posture")


class StackBuilder:
    """Builds the levels of a tick; the base elimination is computed once per tick."""

    def __init__(self, kin: Kinematics, posture_gain: float) -> None:
        self.kin = kin
        self.n = kin.model.nv - 6
        self.posture_gain = posture_gain
        self.q_nominal = kin.robot.q_nominal[7:].copy()
        self.B = np.zeros((6, self.n))  # v[:6] = B x
        self._base_cols: IntArray = np.zeros(0, dtype=np.intp)

    def reduce(self, J: FloatArray) -> FloatArray:
        """Whole-body Jacobian (m x nv) -> its map of the joint rates, J E (m x n)."""
        out = J[:, 6:].copy()
        out[:, self._base_cols] += J[:, :6] @ self.B[:, self._base_cols]
        return out

    def velocity(self, x: FloatArray) -> FloatArray:
        """Joint rates x -> the full velocity v = E x."""
        return np.concatenate([self.B @ x, x])

    def build(self, cmd: Command) -> list[Level]:
        kin = self.kin
        limbs = kin.limbs
        self._base_cols = limbs[cmd.base_limb].idx_v - 6
        self.B[:] = 0.0
        self.B[:, self._base_cols] = kin.base_limb_body_map(cmd.base_limb)
        rows: dict[str, list[tuple[str, FloatArray, FloatArray]]] = {name: [] for name in LEVELS}
        for limb, twist in cmd.embedded.items():
            role = cmd.role(limb)
            level = {"contact": "contacts", "hold": "held"}.get(role, "targets")
            label = f"{role} {limb}"
            rows[level].append((label, self.reduce(kin.frame_jacobian(limb)), twist))
        rows["balance"].append(("com", self.reduce(kin.Jcom), cmd.com_velocity))
        body = np.zeros((3, self.n))
        body[:, self._base_cols] = -kin.J(cmd.base_limb)[3:]  # w_o = -J_w1 q_1' (Eq. 22)
        rows["balance"].append(("body orientation", body, cmd.body_angular_velocity))
        for limb in cmd.still:
            cols = limbs[limb].idx_v - 6
            A = np.zeros((len(cols), self.n))
            A[np.arange(len(cols)), cols] = 1.0
            rows["held"].append((f"still {limb}", A, np.zeros(len(cols))))
        posture = self.posture_gain * (self.q_nominal - kin.q[7:])
        rows["posture"].append(("posture", np.eye(self.n), posture))
        return [_stack(name, rows[name]) for name in LEVELS if rows[name]]


def _stack(name: str, rows: list[tuple[str, FloatArray, FloatArray]]) -> Level:
    tasks, start = [], 0
    for label, A, _ in rows:
        tasks.append((label, slice(start, start + len(A))))
        start += len(A)
    return Level(
        name, np.vstack([A for _, A, _ in rows]), np.concatenate([b for _, _, b in rows]), tasks
    )


def zmp_from_momentum_rate(c: FloatArray, f: FloatArray, dL: FloatArray, mass: float) -> FloatArray:
    """p = c - (c_z f + [L'_y, -L'_x]) / (f_z + m g) on flat ground (wbqp.zmp's docstring)."""
    fz = f[2] + mass * 9.81
    return np.array([c[0] - (c[2] * f[0] + dL[1]) / fz, c[1] - (c[2] * f[1] - dL[0]) / fz])


def pinocchio_zmp(
    model: pin.Model, q_prev: FloatArray, q: FloatArray, q_next: FloatArray, dt: float
) -> tuple[FloatArray, FloatArray]:
    """ZMP and CoM acceleration at q by central differences, with pinocchio alone."""
    data = model.createData()
    before = pin.difference(model, q_prev, q) / dt
    after = pin.difference(model, q, q_next) / dt
    dhg = pin.computeCentroidalMomentumTimeVariation(
        model, data, q, 0.5 * (before + after), (after - before) / dt
    )
    mass = sum(inertia.mass for inertia in model.inertias)
    return zmp_from_momentum_rate(data.com[0], dhg.linear, dhg.angular, mass), dhg.linear / mass

"""The compiled tick against an oracle of its own: pinocchio and the paper's equations in
numpy, nothing of wbqp's kernels. For every tick of a `Controller.step` loop, from the
tick's references, the measured q and ZMP, and the rates v it returned:

- the base limb does not move (Eq. 16): J_1 v = 0;
- the CoM moves at u + eps (Eq. 39), with u the posture law (Eq. 30) solved for the ZMP of
  the tick (wbqp.control.posture's docstring), its state carried by the oracle;
- the body turns at w_d = w_ref + sat(k log(R_ref R_o^T)) (Eq. 22);
- every other support foot, held limb and target moves at its feedback twist
  x_ref' + sat(k [p_ref - p; log(R_ref R^T)]) (Eq. 23); hands with nothing to do keep their
  joints still;
- after the step, the support feet are exactly where they are held (forward kinematics);
- on the QP's ticks inside the bounds, v is the posture's projection: x - x_posture is
  orthogonal to what the tasks leave free.
Tasks the step reports unmet (near a singularity, or bounds) are exempt from their row.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbqp
from wbqp.types import LIMBS

from .conftest import TASKS

MAX_V, MAX_W = 0.5, 2.0  # the feedback's saturation [m/s], [rad/s] (docs/method.md)
G = 9.81


def saturated(e: np.ndarray, gain: float, limit: float) -> np.ndarray:
    scaled = gain * e
    norm = float(np.linalg.norm(scaled))
    return scaled * (limit / norm) if norm > limit else scaled


def rotation_error(R_ref: np.ndarray, R: np.ndarray) -> np.ndarray:
    return np.asarray(pin.log3(R_ref @ R.T))


@pytest.mark.parametrize("solver", ["fsem", "qp"])
@pytest.mark.parametrize("task_file", ["single_support_reach.yaml", "walk_disturbed.yaml"])
def test_every_tick_meets_the_papers_equations(task_file: str, solver: str) -> None:
    ctl = wbqp.Controller.from_task(TASKS / task_file, solver=solver)
    robot, dt = ctl.robot, ctl.dt
    model, data = robot.model, robot.model.createData()
    kp, kc = ctl.gains
    frames = [robot.limbs[limb].frame_id for limb in LIMBS]
    q, u_prev, c_prev = ctl.q0.copy(), np.zeros(3), None
    qs: list[np.ndarray] = []
    other = model.createData()
    checked = projected = 0
    for _ in range(min(ctl.n_ticks or 0, 1000)):
        step = ctl.step(q)
        refs, v, unmet = step.references, step.v, step.unmet
        pin.computeJointJacobians(model, data, q)
        pin.framesForwardKinematics(model, data, q)
        Jcom = pin.jacobianCenterOfMass(model, data, q)
        c = data.com[0].copy()
        J = [pin.getFrameJacobian(model, data, f, pin.LOCAL_WORLD_ALIGNED) for f in frames]
        base = LIMBS.index(refs.base_limb)
        assert np.max(np.abs(J[base] @ v)) < 1e-9  # Eq. (16)
        # Eq. (30) solved for the ZMP of the tick; the ZMP of the tick before, as measured
        w2 = G / c[2]
        c_prev = c if c_prev is None else c_prev
        # the CoM acceleration of the tick before: pinocchio's, at the central differences of
        # the last three configurations (at rest before tick 0)
        qs.append(q.copy())
        if len(qs) == 1:
            c_ddot_prev = np.zeros(3)
        else:
            a, b = qs[max(len(qs) - 3, 0)], qs[-2]
            v0, v1 = pin.difference(model, a, b) / dt, pin.difference(model, b, qs[-1]) / dt
            pin.centerOfMass(model, other, b, 0.5 * (v0 + v1), (v1 - v0) / dt)
            c_ddot_prev = other.acom[0].copy()
        u = refs.com_velocity + kc * (refs.com - c)
        beta = kp / (w2 * dt)
        p_free = step.zmp + (c[:2] - c_prev[:2]) + (c_ddot_prev[:2] + u_prev[:2] / dt) / w2
        u[:2] = (u[:2] - kp * (refs.zmp - p_free)) / (1 + beta)
        if "com" not in unmet:
            assert np.max(np.abs(Jcom @ v - u - np.append(step.eps, 0.0))) < 1e-8
        u_prev, c_prev = u, c
        # Eq. (22): the body; Eq. (23): every embedded limb
        R_o = data.oMi[1].rotation
        w_d = refs.body_angular_velocity + saturated(
            rotation_error(refs.body_rotation, R_o), refs.body_gain, MAX_W
        )
        if "body orientation" not in unmet:
            assert np.max(np.abs(R_o @ v[3:6] - w_d)) < 1e-8
        for i, limb in enumerate(LIMBS):
            role = refs.roles[i]
            if role in ("contact", "hold", "target") and f"{role} {limb}" not in unmet:
                M = data.oMf[frames[i]]
                twist = refs.ref_twist[i].copy()
                twist[:3] += saturated(refs.ref_pos[i] - M.translation, refs.gains[i], MAX_V)
                twist[3:] += saturated(
                    rotation_error(refs.ref_rot[i], M.rotation), refs.gains[i], MAX_W
                )
                assert np.max(np.abs(J[i] @ v - twist)) < 1e-8, (limb, role)
            if role == "still" and f"still {limb}" not in unmet:
                assert np.all(np.abs(v[robot.limbs[limb].idx_v]) < 1e-12)
        if solver == "qp" and not unmet and not step.solution.active:
            # min |x - x_posture| over what the tasks leave free: x - x_posture is orthogonal
            # to every rate change dv that keeps all task rows (C dv = 0)
            body = np.zeros((3, model.nv))
            body[:, 3:6] = R_o
            rows = [J[base], Jcom, body]
            for i, limb in enumerate(LIMBS):
                if refs.roles[i] in ("contact", "hold", "target"):
                    rows.append(J[i])
                elif refs.roles[i] == "still":
                    held = np.zeros((len(robot.limbs[limb].idx_v), model.nv))
                    held[np.arange(len(held)), robot.limbs[limb].idx_v] = 1.0
                    rows.append(held)
            C = np.vstack(rows)
            _, sv, Vt = np.linalg.svd(C)
            free = Vt[int(np.sum(sv > 1e-9 * sv[0])) :]
            x_posture = robot.q_nominal[7:] - q[7:]  # qp.posture_gain 1
            assert np.all(np.abs(free[:, 6:] @ (v[6:] - x_posture)) < 1e-8)
            projected += len(free) > 0
        q = step.q_next
        pin.framesForwardKinematics(model, data, q)
        for foot in refs.support:
            held = refs.poses[foot].placement
            M = data.oMf[robot.limbs[foot].frame_id]
            # one Newton step leaves the square of the integration error (about 1e-6)
            assert np.max(np.abs(pin.log6(held.actInv(M)).vector)) < 1e-8
        checked += 1
    assert checked == min(ctl.n_ticks or 0, 1000)
    # ticks where the posture had room (a walk's stack leaves none: every joint is tasked)
    assert solver == "fsem" or projected >= {"single_support_reach.yaml": 100}.get(task_file, 0)

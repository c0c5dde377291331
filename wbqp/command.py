"""What one tick asks of the robot: desired velocities with feedback, shared by all solvers.

`Command` is the paper's set of desired motions for one tick: the base limb, the support
feet, the embedded limb twists x_i,d' (Eq. 23), the limbs held still, the CoM velocity u
(Eq. 39) and the body angular velocity w_o,d (Eq. 22). Every twist is [v; w] of the frame
origin in the world frame and already holds feedback on the pose error, so integration does
not drift.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from wbqp.kernels.so3 import log3_error
from wbqp.kinematics import Kinematics
from wbqp.roles import EMBEDDED, default_priorities, role_codes
from wbqp.scenario import References
from wbqp.types import LIMBS, FloatArray, IntArray, LimbName


@dataclass
class Command:
    """Per limb (LIMBS order): its role, and the desired twist of the embedded ones."""

    base_index: int
    roles: tuple[str, ...]  # wbqp.scenario.ROLES, one per limb
    twists: FloatArray  # (4, 6) world twists of the embedded limbs [m/s, rad/s]
    com_velocity: FloatArray  # u (3,) [m/s]
    body_angular_velocity: FloatArray  # w_o,d (3,) [rad/s]

    priorities: IntArray | None = None  # (N_SLOTS,) int64 per task slot; None: the paper's

    def __post_init__(self) -> None:
        self.role_codes = role_codes(self.roles)  # for the compiled kernels
        if self.priorities is None:
            self.priorities = default_priorities(self.role_codes)

    @classmethod
    def of(
        cls,
        base_limb: LimbName,
        contacts: tuple[LimbName, ...],
        embedded: dict[LimbName, FloatArray],
        still: tuple[LimbName, ...],
        com_velocity: FloatArray,
        body_angular_velocity: FloatArray,
        names: dict[LimbName, str] | None = None,
    ) -> Command:
        """From limb names: `embedded` twists (contacts among them), `still` limbs."""
        roles, twists = [], np.zeros((len(LIMBS), 6))
        for i, limb in enumerate(LIMBS):
            if limb == base_limb:
                roles.append("base")
            elif limb in embedded:
                twists[i] = embedded[limb]
                roles.append("contact" if limb in contacts else (names or {}).get(limb, "target"))
            else:
                roles.append("still")
        return cls(
            LIMBS.index(base_limb), tuple(roles), twists, com_velocity, body_angular_velocity
        )

    @property
    def base_limb(self) -> LimbName:
        return LIMBS[self.base_index]

    @property
    def contacts(self) -> tuple[LimbName, ...]:
        return tuple(
            limb for limb, r in zip(LIMBS, self.roles, strict=True) if r in ("base", "contact")
        )

    @property
    def embedded(self) -> dict[LimbName, FloatArray]:
        return {limb: self.twists[i] for i, limb in enumerate(LIMBS) if self.roles[i] in EMBEDDED}

    @property
    def still(self) -> tuple[LimbName, ...]:
        return tuple(limb for limb, role in zip(LIMBS, self.roles, strict=True) if role == "still")

    def role(self, limb: LimbName) -> str:
        return self.roles[LIMBS.index(limb)]


@njit(cache=True)
def _add_saturated(
    out: np.ndarray, row: int, start: int, e: np.ndarray, gain: float, limit: float
) -> None:
    """out[row, start:start + 3] += sat(gain e): gain e scaled down to norm `limit`."""
    scale = gain
    norm = gain * np.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    if norm > limit:
        scale *= limit / norm
    for k in range(3):
        out[row, start + k] += scale * e[k]


@njit(cache=True)
def command_twists(
    positions: np.ndarray,
    rotations: np.ndarray,
    ref_pos: np.ndarray,
    ref_rot: np.ndarray,
    ref_twist: np.ndarray,
    gains: np.ndarray,
    R_o: np.ndarray,
    body_rot: np.ndarray,
    body_w: np.ndarray,
    body_gain: float,
    max_v: float,
    max_w: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Every limb's feedback twist ff + sat(gain [p_ref - p; log(R_ref R^T)]) [m/s, rad/s]
    (gain 0: none) and the body's (wbqp.command.build_command)."""
    n = positions.shape[0]
    twists = np.zeros((n, 6))
    e = np.empty(3)  # (element by element: no temporary arrays)
    for i in range(n):
        if gains[i] > 0.0:
            for h in range(6):
                twists[i, h] = ref_twist[i, h]
            for h in range(3):
                e[h] = ref_pos[i, h] - positions[i, h]
            _add_saturated(twists, i, 0, e, gains[i], max_v)
            _add_saturated(twists, i, 3, log3_error(ref_rot[i], rotations[i]), gains[i], max_w)
    w_d = np.empty((1, 3))
    for h in range(3):
        w_d[0, h] = body_w[h]
    _add_saturated(w_d, 0, 0, log3_error(body_rot, R_o), body_gain, max_w)
    return twists, w_d[0]


MAX_FEEDBACK = (0.5, 2.0)  # saturation of the feedback term [m/s], [rad/s]


def build_command(refs: References, kin: Kinematics, u: FloatArray) -> Command:
    """The tick's `Command`: x_d' = x_ref' + sat(k [p_ref - p; log(R_ref R^T)]) for every
    embedded limb, w_d = w_ref + sat(k log(R_ref R_o^T)) for the body, world frame. k is
    refs.gains: 1/dt (a deadbeat correction of drift) for support feet that are not the base
    limb, `controller.task_gain` for targets, held feet and the body. The feedback saturates
    at MAX_FEEDBACK, far above what the tracking error of a reachable target asks for, so an
    unreachable one is pushed towards steadily, not at any speed."""
    twists, w_d = command_twists(
        kin.positions,
        kin.rotations,
        refs.ref_pos,
        refs.ref_rot,
        refs.ref_twist,
        refs.gains,
        kin.R_o,
        refs.body_rotation,
        refs.body_angular_velocity,
        refs.body_gain,
        *MAX_FEEDBACK,
    )
    return Command(refs.base_index, refs.roles, twists, u, w_d, refs.priorities)

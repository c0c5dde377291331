"""What each limb does in a tick, and the task slots of the QP's stack, as codes shared by
Python and the compiled kernels.

Roles (LIMBS order): the base limb (Eq. 16, eliminated), a contact, a held limb (a free foot
holding its pose), a target, or a limb whose joints are held still. Slots: a twist per limb
(4), the CoM, the body orientation, the still joints per limb (4); each slot has a priority
(ABSENT: no task), and the QP stacks them by increasing priority (wbqp.solvers.hierarchy).
"""

from __future__ import annotations

from functools import cache

import numpy as np
from numba import njit

ROLES = ("base", "contact", "hold", "target", "still")  # names of the codes below, in order
BASE, CONTACT, HOLD, TARGET, STILL = 0, 1, 2, 3, 4


N_SLOTS = 10  # tasks of a stack: a twist per limb (4), CoM, body orientation, still per limb (4)


SLOT_COM, SLOT_BODY, SLOT_STILL = 4, 5, 6


ABSENT = -1  # the priority of a slot with no task


@njit(cache=True)
def default_priorities(roles: np.ndarray) -> np.ndarray:
    """The paper's stack as priorities per slot (wbqp.stack): contacts 0, CoM and body
    orientation 1, held limbs and still joints 2, targets 3."""
    p = np.full(N_SLOTS, ABSENT, dtype=np.int64)
    for i in range(len(roles)):
        if roles[i] == CONTACT:
            p[i] = 0
        elif roles[i] == HOLD:
            p[i] = 2
        elif roles[i] == TARGET:
            p[i] = 3
        elif roles[i] == STILL:
            p[SLOT_STILL + i] = 2
    p[SLOT_COM] = 1
    p[SLOT_BODY] = 1
    return p


EMBEDDED = ("contact", "hold", "target")  # the roles with a desired twist (Eq. 10)


@cache
def role_codes(roles: tuple[str, ...]) -> np.ndarray:
    """Each limb's role as its code (the index in ROLES)."""
    return np.array([ROLES.index(role) for role in roles], dtype=np.int64)

"""Small dense linear algebra shared by the resolutions."""

from __future__ import annotations

import numpy as np

from wbqp.robot import FloatArray

# Numerical filtering of the pseudoinverse (Maciejewski & Klein 1988; Nakamura's damped
# least squares): no damping while the smallest singular value is above SIGMA_SAFE, then a
# damping that grows smoothly to LAMBDA_MAX as it reaches zero.
SIGMA_SAFE = 0.01
LAMBDA_MAX = 0.03


def singular_damping(s_min: float) -> float:
    """lambda^2 = (1 - (s_min / SIGMA_SAFE)^2) LAMBDA_MAX^2 when s_min < SIGMA_SAFE, else 0."""
    return 0.0 if s_min >= SIGMA_SAFE else (1.0 - (s_min / SIGMA_SAFE) ** 2) * LAMBDA_MAX**2


def damped_pinv(J: FloatArray) -> FloatArray:
    """J^+ with singularity-robust damping (`singular_damping` of its smallest singular
    value): away from singularities it is the exact Moore-Penrose pseudoinverse."""
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    lam2 = singular_damping(float(s[-1]))
    return np.asarray((Vt.T * (s / (s * s + lam2))) @ U.T)

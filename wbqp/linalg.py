"""Small dense linear algebra shared by the resolutions."""

from __future__ import annotations

import numpy as np

from wbqp.robot import FloatArray

# Numerical filtering of the pseudoinverse (Maciejewski & Klein 1988; Nakamura's damped
# least squares): no damping while the smallest singular value is above SIGMA_SAFE, then a
# damping that grows smoothly to LAMBDA_MAX as it reaches zero.
SIGMA_SAFE = 0.01
LAMBDA_MAX = 0.03


def damped_pinv(
    J: FloatArray, sigma_safe: float = SIGMA_SAFE, lambda_max: float = LAMBDA_MAX
) -> FloatArray:
    """J^+ with singularity-robust damping: lambda^2 = (1 - (s_min / sigma_safe)^2) lambda_max^2
    when s_min < sigma_safe, else 0, so away from singularities it is the exact Moore-Penrose
    pseudoinverse."""
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    s_min = s[-1]
    lam2 = 0.0 if s_min >= sigma_safe else (1.0 - (s_min / sigma_safe) ** 2) * lambda_max**2
    return np.asarray((Vt.T * (s / (s * s + lam2))) @ U.T)

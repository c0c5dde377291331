"""Small dense linear algebra shared by the resolutions."""

from __future__ import annotations

from numba import njit

# Numerical filtering of the pseudoinverse (Maciejewski & Klein 1988; Nakamura's damped
# least squares): no damping while the smallest singular value is above SIGMA_SAFE, then a
# damping that grows smoothly to LAMBDA_MAX as it reaches zero.
SIGMA_SAFE = 0.01
LAMBDA_MAX = 0.03


@njit(cache=True)
def singular_damping(s_min: float) -> float:
    """lambda^2 = (1 - (s_min / SIGMA_SAFE)^2) LAMBDA_MAX^2 when s_min < SIGMA_SAFE, else 0."""
    return 0.0 if s_min >= SIGMA_SAFE else (1.0 - (s_min / SIGMA_SAFE) ** 2) * LAMBDA_MAX**2

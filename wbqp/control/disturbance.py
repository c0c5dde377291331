"""The bounded disturbance of Eq. (27): the executed CoM velocity is u + eps.

eps(t) per horizontal axis is a reproducible smooth random signal,

    eps(t) = a sum_i w_i (sin(w_i' t + phi_i) - sin(phi_i)) / 2,   sum_i w_i = 1,

with frequencies w_i' <= b / a, so |eps| <= a, |eps'| <= b / 2 and eps(0) = 0 (no jump at
the start). From `stop_at` [s] it fades out under a raised-cosine window of pi a / b seconds,
which adds at most b / 2 to |eps'|: the bounds |eps| <= a, |eps'| <= b hold throughout.
"""

from __future__ import annotations

import numpy as np

from wbqp.types import FloatArray

MODES = 5


class Disturbance:
    def __init__(
        self, amplitude: float, rate: float, seed: int, stop_at: float | None = None
    ) -> None:
        rng = np.random.default_rng(seed)
        self.amplitude = amplitude
        self.rate = rate
        self.stop_at = stop_at
        self.weights = rng.dirichlet(np.ones(MODES), size=2)  # (2, MODES), rows sum to 1
        w_max = rate / amplitude if amplitude > 0 else 0.0
        self.freqs = rng.uniform(0.2, 1.0, (2, MODES)) * w_max  # [rad/s]
        self.phases = rng.uniform(0.0, 2 * np.pi, (2, MODES))
        self.fade = np.pi * amplitude / rate if rate > 0 else 0.0  # [s]

    def at(self, t: float) -> FloatArray:
        """eps (2,) [m/s] at time t [s]."""
        if self.amplitude == 0.0 or self.rate == 0.0:
            return np.zeros(2)
        window = 1.0
        if self.stop_at is not None and t >= self.stop_at:
            s = (t - self.stop_at) / self.fade
            if s >= 1.0:
                return np.zeros(2)
            window = 0.5 * (1.0 + np.cos(np.pi * s))
        waves = np.sin(self.freqs * t + self.phases) - np.sin(self.phases)
        return np.asarray(window * self.amplitude * 0.5 * np.sum(self.weights * waves, axis=1))

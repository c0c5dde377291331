"""Stability of the posture/walking controller (Theorem 1, Eq. 31-38), three ways.

Error dynamics of the simplified model (27) under the law (30), per horizontal axis, with
the erratum of (33) (a second derivative, as (36) uses it):

    (33)  e_c'' = w^2 (e_c - e_p)        (35)  e_c' = k_p e_p - k_c e_c - eps

1. The paper's condition, (31)-(32) as printed: k_c > w, 0 < k_p < (w^2 - beta^2)/w - gamma^2,
   beta < w, gamma < sqrt((w^2 - beta^2)/w).
2. What the Lyapunov function (37) supports. Its derivative, without Young's inequality, is
       V' = -k_c (k_c^2 - w^2) e_c^2 - k_p (w^2 - k_c k_p) e_p^2
            - (k_c^2 - w^2) e_c eps - k_p k_c e_p eps + k_p e_p eps'
   (the cross terms in e_c e_p cancel), and Young's inequality gives (38), whose e_p term is
   negative only for k_p < (w^2 - beta^2)/k_c - gamma^2: the denominator is k_c, not the w of
   (31). With k_c > w the printed bound is the looser one, and gains between the two are not
   covered by the proof.
3. The exact condition. Eliminating e_p with (35) in (33):
       k_p e_c'' + w^2 e_c' + w^2 (k_c - k_p) e_c = -w^2 eps,
   a second-order linear system, stable exactly when 0 <= k_p < k_c (for k_p > 0 all three
   coefficients positive; k_p = 0 leaves e_c' = -k_c e_c - eps). No condition on k_c against
   w: (31) asks for k_c > w only to make V positive definite.

4. The sampled loop (`discrete_instability`): what wbqp runs at the task's dt. Per tick the
   CoM moves by u dt and the law is solved for the ZMP of the current tick,
   p_k = c_k - (u_k - u_{k-1}) / (w^2 dt) (wbqp.control.posture). With b = k_p / (w^2 dt),
       u_k = ((k_p - k_c) c_k + b u_{k-1}) / (1 + b),   c_{k+1} = c_k + u_k dt,
   (errors against the references, which obey the same recursion), a linear map of
   (c_k, u_{k-1}) with trace 1 + ((k_p - k_c) dt + b) / (1 + b) and determinant b / (1 + b).
   Jury's test on z^2 - tr z + det: stable exactly when
       0 <= k_p < k_c   and   (k_c - k_p) dt < 2 + 4 k_p / (w^2 dt).
   Vertically (u_z = c_d,z' + k_c e_c,z, no ZMP term) the loop is stable when k_c dt < 2,
   which implies the second horizontal condition: the sampled loop is stable exactly when
   0 <= k_p < k_c and k_c dt < 2. The continuous condition 3. is necessary, not sufficient:
   k_p = 1, k_c = 450 passes it and diverges at dt = 5 ms.

Ultimate bound (the ISS estimate of (38)). With
    q_c = (k_c - alpha^2)(k_c^2 - w^2),   q_p = k_p (w^2 - (k_p + gamma^2) k_c - beta^2) > 0,
    r = (k_c^2 - w^2)/(4 alpha^2) + k_p k_c/(4 gamma^2),   s = k_p / (4 beta^2),
(38) reads V' <= -q_c e_c^2 - q_p e_p^2 + r a^2 + s b^2 for |eps| <= a, |eps'| <= b, so
V' <= -lambda V + D with lambda = 2 min(q_c / (k_c^2 - w^2), q_p / k_p^2), D = r a^2 + s b^2.
From V(0) = 0, V stays below V* = D / lambda, hence |e_c| <= sqrt(2 V* / (k_c^2 - w^2)) and
|e_p| <= sqrt(2 V* / k_p^2). `iss_bounds` minimises V* over alpha, beta, gamma. The bound is
for model (27); a multibody robot's ZMP departs from it, an error the bound does not cover.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

GRAVITY = 9.81  # [m/s^2]


def omega_n(c_z: float) -> float:
    """w_n = sqrt(g / c_z) [1/s]."""
    return float(np.sqrt(GRAVITY / c_z))


def paper_condition(kp: float, kc: float, w: float, beta: float = 0.0, gamma: float = 0.0) -> bool:
    """(31)-(32) as printed."""
    if not (beta < w and gamma**2 < (w * w - beta * beta) / w):
        return False
    return kc > w and 0.0 < kp < (w * w - beta * beta) / w - gamma**2


def lyapunov_kp_max(kc: float, w: float, beta: float = 0.0, gamma: float = 0.0) -> float:
    return (w * w - beta * beta) / kc - gamma**2


def lyapunov_condition(
    kp: float, kc: float, w: float, beta: float = 0.0, gamma: float = 0.0
) -> bool:
    """What (37)-(38) prove: V positive definite and both terms of V' negative."""
    return kc > w and beta < w and 0.0 < kp < lyapunov_kp_max(kc, w, beta, gamma)


def exact_stable(kp: float, kc: float) -> bool:
    """The closed loop (33)-(35) is exponentially stable exactly when 0 <= k_p < k_c."""
    return 0.0 <= kp < kc


def discrete_instability(kp: float, kc: float, w: float, dt: float) -> str | None:
    """Why the sampled closed loop (module docstring, 4.) diverges at period dt [s], or None
    when it is exponentially stable. `w` [1/s] enters only the implied horizontal bound."""
    if not exact_stable(kp, kc):
        return f"k_p = {kp:g} and k_c = {kc:g} need 0 <= k_p < k_c"
    if kc * dt >= 2.0:
        return f"k_c dt = {kc * dt:.3g} needs to be below 2 (the vertical CoM loop)"
    assert (kc - kp) * dt < 2.0 + 4.0 * kp / (w * w * dt)  # implied (docstring)
    return None


@dataclass(frozen=True)
class GainReport:
    kp: float
    kc: float
    c_z: float
    beta: float
    gamma: float
    dt: float | None = None  # [s]: the sampled loop's verdict too

    def as_dict(self) -> dict[str, Any]:
        w = omega_n(self.c_z)
        discrete: dict[str, Any] = {}
        if self.dt is not None:
            why = discrete_instability(self.kp, self.kc, w, self.dt)
            discrete = {"dt": self.dt, "discrete_stable": why is None, "discrete_reason": why}
        return {
            "omega_n": w,
            "paper_condition": paper_condition(self.kp, self.kc, w, self.beta, self.gamma),
            "lyapunov_condition": lyapunov_condition(self.kp, self.kc, w, self.beta, self.gamma),
            "exact_stable": exact_stable(self.kp, self.kc),
            "kp": self.kp,
            "kc": self.kc,
            "cz": self.c_z,
            "beta": self.beta,
            "gamma": self.gamma,
            "paper_kp_max": (w * w - self.beta**2) / w - self.gamma**2,
            "lyapunov_kp_max": lyapunov_kp_max(self.kc, w, self.beta, self.gamma),
            "exact_region": "0 <= kp < kc",
            "kc_min_paper_and_lyapunov": w,
            **discrete,
        }


def iss_bounds(kp: float, kc: float, w: float, a: float, b: float) -> dict[str, float] | None:
    """Smallest bounds on |e_c| and |e_p| [m] that (38) gives for |eps| <= a, |eps'| <= b, or
    None when the Lyapunov argument does not apply to these gains."""
    if not lyapunov_condition(kp, kc, w):
        return None
    P_c, P_p = kc * kc - w * w, kp * kp
    alpha2 = np.linspace(0.02, 0.98, 25)[:, None, None] * kc
    beta2 = np.linspace(0.02, 0.98, 25)[None, :, None] * w * w
    gamma2_max = np.maximum((w * w - beta2) / kc - kp, 0.0)
    gamma2 = np.linspace(0.02, 0.98, 25)[None, None, :] * gamma2_max
    q_c = (kc - alpha2) * P_c
    q_p = kp * (w * w - (kp + gamma2) * kc - beta2)
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = 2.0 * np.minimum(q_c / P_c, q_p / P_p)
        D = (P_c / (4 * alpha2) + kp * kc / (4 * gamma2)) * a * a + kp / (4 * beta2) * b * b
        V = np.where((lam > 0) & (gamma2 > 0), D / lam, np.inf)
    V_star = float(np.min(V))
    return {
        "e_c_m": float(np.sqrt(2 * V_star / P_c)),
        "e_p_m": float(np.sqrt(2 * V_star / P_p)),
        "V": V_star,
    }

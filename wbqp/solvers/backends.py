"""QP backends for the cascade: min 1/2 x'Hx + g'x  s.t.  A x = b,  lb <= x <= ub.

`proxsuite` (the default) keeps one dense proxsuite QP per cascade level across ticks and
updates it in place (no new allocation, no new factorisation structure). It starts each
solve from proxsuite's equality-constrained initial guess: warm starting from the previous
tick's result was measured no faster here and, on an out-of-reach task, 5e-5 rad/s away
from daqp's exact active-set solution on a few ticks (the equality-constrained start: 3e-8);
`warm_start=True` turns it on. Any other name is a solver of qpsolvers (daqp, quadprog,
osqp, clarabel, ...), called afresh each time.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
import proxsuite
import qpsolvers
from scipy.sparse import csc_matrix

from wbqp.errors import InputError
from wbqp.types import FloatArray

TOLERANCE = 1e-10  # absolute primal/dual residual asked of every backend


class Backend(Protocol):
    name: str

    def solve(
        self,
        level: int,
        H: FloatArray,
        g: FloatArray,
        A: FloatArray | None,
        b: FloatArray | None,
        lb: FloatArray,
        ub: FloatArray,
    ) -> FloatArray | None:
        """The minimiser, or None when the backend found none."""
        ...


class ProxsuiteBackend:
    name = "proxsuite"

    def __init__(self, warm_start: bool = False, tolerance: float = TOLERANCE) -> None:
        """`tolerance`: proxsuite's absolute primal/dual residual (eps_abs)."""
        self.warm_start = warm_start
        self.tolerance = tolerance
        self._qps: dict[int, tuple[tuple[int, int], Any]] = {}

    def _fresh(self, n: int, n_eq: int) -> Any:
        qp = proxsuite.proxqp.dense.QP(n, n_eq, 0, True)
        settings = qp.settings
        settings.eps_abs = self.tolerance
        settings.eps_rel = 0.0
        # The cascade's problems are feasible by construction, and the infeasibility test
        # misfires on them: the default 1e-4 is the size of one tick's rates (NOTES), and even
        # at 1e-9 a sixth of the constrained levels of an out-of-reach task came back
        # "primal infeasible". At 1e-14 all of them solve.
        settings.eps_primal_inf = 1e-14
        settings.eps_dual_inf = 1e-14
        settings.max_iter = 5000
        settings.verbose = False
        return qp

    def solve(
        self,
        level: int,
        H: FloatArray,
        g: FloatArray,
        A: FloatArray | None,
        b: FloatArray | None,
        lb: FloatArray,
        ub: FloatArray,
    ) -> FloatArray | None:
        n, n_eq = len(g), 0 if A is None else len(A)
        shape = (n, n_eq)
        held = self._qps.get(level)
        if held is None or held[0] != shape:
            qp = self._fresh(n, n_eq)
            qp.init(H, g, A, b, None, None, None, lb, ub)
            self._qps[level] = (shape, qp)
            warm = False
        else:
            qp = held[1]
            qp.update(H=H, g=g, A=A, b=b, l_box=lb, u_box=ub)
            warm = self.warm_start
        # warm starting before the first solve gives NaN (NOTES): never on a new QP
        qp.settings.initial_guess = (
            proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            if warm
            else proxsuite.proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
        )
        qp.solve()
        if qp.results.info.status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
            del self._qps[level]  # start cold next time
            return None
        x = np.array(qp.results.x)
        return x if np.all(np.isfinite(x)) else None


# qpsolvers' per-solver settings for the precision above
_SETTINGS: dict[str, dict[str, Any]] = {
    "osqp": {
        "eps_abs": TOLERANCE,
        "eps_rel": 0.0,
        "max_iter": 200000,
        "verbose": False,
    },
    # interior point: on degenerate cascades (a target out of reach) it agrees with the
    # active-set solvers to about 1e-4 only; tighter tolerances make it fail
    "clarabel": {"tol_gap_abs": TOLERANCE, "tol_gap_rel": 0.0, "tol_feas": TOLERANCE},
    "proxqp": {"eps_abs": TOLERANCE, "eps_rel": 0.0},
}


class QpsolversBackend:
    def __init__(self, name: str) -> None:
        self.name = name
        self.settings = _SETTINGS.get(name, {})
        self.sparse = name in qpsolvers.sparse_solvers and name not in qpsolvers.dense_solvers

    def solve(
        self,
        level: int,
        H: FloatArray,
        g: FloatArray,
        A: FloatArray | None,
        b: FloatArray | None,
        lb: FloatArray,
        ub: FloatArray,
    ) -> FloatArray | None:
        if self.sparse:  # what the solver takes, without qpsolvers' conversion warning
            H = csc_matrix(H)
            A = None if A is None else csc_matrix(A)
        try:
            x = qpsolvers.solve_qp(H, g, A=A, b=b, lb=lb, ub=ub, solver=self.name, **self.settings)
        except Exception:  # a backend's own failure is a failed tick, reported by the caller
            return None
        return None if x is None or not np.all(np.isfinite(x)) else np.asarray(x)


ACTIVE_SET = "active-set"  # the QP's own exact solver (wbqp.solvers.active_set), the default
CASCADE_FALLBACK = "daqp"  # the backend of the cascade when the active set does not settle


def available_backends() -> list[str]:
    """The cascade's QP backends."""
    return ["proxsuite", *sorted(qpsolvers.available_solvers)]


def qp_backends() -> list[str]:
    """What `qp.backend` takes: the active set, or the cascade on one of its backends."""
    return [ACTIVE_SET, *available_backends()]


def make_backend(name: str, warm_start: bool = False) -> Backend:
    if name == "proxsuite":
        return ProxsuiteBackend(warm_start)
    if name not in qpsolvers.available_solvers:
        raise InputError(
            None, "qp backend", repr(name), f"one of {', '.join(available_backends())}"
        )
    return QpsolversBackend(name)

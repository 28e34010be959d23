"""Any dense solver of qpsolvers as a back end of the constrained DMPC.

:class:`QpsolversBackend` is the generic path (``backend="qpsolvers:<solver>"``): the
QP's data in the original coordinates through qpsolvers' ``Problem`` and
``solve_problem``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ...errors import SettingsError
from ..qp_problem import OSQP_INFTY, ConstrainedQP, QPSolution, QPStatus

__all__ = ["QpsolversBackend"]


class QpsolversBackend:
    """Any dense solver of qpsolvers (``"daqp"``, ``"quadprog"``, ``"clarabel"`` ...).

    The two-sided constraints are passed as ``G z <= h`` (finite upper bounds) and
    ``-G z <= -l`` (finite lower bounds); a bound is absent when the constant column of
    its map is at :data:`~pavedesign.dmpc.qp_problem.OSQP_INFTY`.  qpsolvers reports only whether
    a solution was found: ``found`` maps to ``SOLVED``, anything else to
    ``SOLVER_ERROR``.  Its inequality multipliers are mapped to OSQP's sign convention
    (``y > 0`` upper bound active); the residuals of :class:`QPSolution` are filled in
    (:meth:`QPSolution.kkt`), but no certificate is checked (``certified`` is ``False``).

    Parameters
    ----------
    solver
        Name of an installed qpsolvers solver.
    **options
        Forwarded to :func:`qpsolvers.solve_problem`.
    """

    def __init__(self, solver: str = "daqp", **options: Any) -> None:
        import qpsolvers

        if solver not in qpsolvers.available_solvers:
            raise SettingsError(
                f"qpsolvers solver {solver!r} is not installed; available: "
                f"{sorted(qpsolvers.available_solvers)}"
            )
        self.solver = solver
        self.name = f"qpsolvers:{solver}"
        self.options = options
        self._x: np.ndarray | None = None

    def setup(self, qp: ConstrainedQP) -> None:
        """Keep the QP and the ``G`` of its finite bounds (a fixed pattern)."""
        self._qp = qp
        self._P = np.array(qp.P)  # writable: DAQP's Cython API rejects read-only buffers
        self._up = np.abs(qp.u_map[:, -1]) < OSQP_INFTY
        self._lo = np.abs(qp.l_map[:, -1]) < OSQP_INFTY
        self._G = np.vstack([qp.A[self._up], -qp.A[self._lo]])
        self._x = None

    def solve(self, p1: np.ndarray, *, cold: bool = False) -> QPSolution:
        """Solve the step's QP with qpsolvers, from :math:`z^\\circ` when cold; never raises.

        Warm: the previous solution is passed as ``initvals`` (solvers that take none
        ignore it).
        """
        import qpsolvers

        try:
            qp = self._qp
            q, lb, ub = qp.data(p1)
            x0 = qp.z_free_map @ p1 if cold or self._x is None else self._x
            h = np.concatenate([ub[self._up], -lb[self._lo]])
            prob = qpsolvers.Problem(self._P, q, self._G, h)
            sol = qpsolvers.solve_problem(prob, solver=self.solver, initvals=x0, **self.options)
            if not sol.found or sol.x is None or not np.all(np.isfinite(sol.x)):
                self._x = None
                return QPSolution(False, QPStatus.SOLVER_ERROR, None)
            x = np.asarray(sol.x, dtype=float)
            y = np.zeros(qp.n_con)
            if sol.z is not None:
                z = np.asarray(sol.z, dtype=float)
                n_up = int(self._up.sum())
                y[self._up] += z[:n_up]
                y[self._lo] -= z[n_up:]
            pr, dr, q_norm = QPSolution.kkt(qp, p1, x, y)
            self._x = x
            return QPSolution(True, QPStatus.SOLVED, x, y, pr, dr, q_norm=q_norm)
        except Exception:  # a solver failure must not stop the control loop
            self._x = None
            return QPSolution(False, QPStatus.SOLVER_ERROR, None)

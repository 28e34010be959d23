"""The DAQP back end of the constrained DMPC: DAQP's own persistent workspace.

DAQP (Arnström, Bemporad and Axehill, 2022) is a dual active-set solver for dense QPs

.. math::
    \\min_z\\ \\tfrac12 z^T P z + q^T z \\quad \\text{s.t.}\\quad l \\le A z \\le u ,

the form of the constrained Laguerre DMPC (Wang 2009, Section 3.6).
:meth:`DaqpBackend.setup` factors the fixed ``P`` and ``A`` once in a ``daqp.Model``;
each :meth:`DaqpBackend.solve` forms ``q, u, l`` from ``p_1`` with one product, hands
them to ``Model.update`` and calls ``Model.solve``.

**Warm start.**  Between solves the workspace keeps the working set of the last solve,
from which DAQP starts (its warm start); ``cold=True``, and every solve after a failure,
passes a zero ``sense`` to ``Model.update``, which clears the working set, so that the
result depends on ``p_1`` alone.  DAQP marks a row whose bounds coincide as an equality
and keeps it marked while warm starting; a QP whose gap ``u - l`` depends on ``p_1``
could therefore carry a stale equality, and for such QPs every solve is cold (the
DMPC's gaps are constants: the valve range, the rate range).

**Status.**  DAQP's exit flags map onto :class:`~pavedesign.dmpc.qp_problem.QPStatus` by
:data:`DAQP_STATUS` (anything else: ``SOLVER_ERROR``); a non-finite ``p_1`` (or data
that overflow) is ``NON_FINITE_INPUT`` without a solve.  Nothing raises.

**Primal tolerance.**  DAQP accepts a working set whose constraints are violated by up to
its ``primal_tol`` (DAQP's default 1e-6).  The rows of a long constraint window are the
Laguerre input at neighbouring samples, nearly parallel, and a violation that small moves
the solution along them; ``primal_tol = 1e-12`` gives the optimum to about 1e-12 V at the
same cost per solve, so that is this back end's default (measurements:
``benchmarks/bench_window.py``, ``docs/dmpc.md``).

**Certificate.**  With ``certify=True`` each solution's KKT residuals
(:meth:`~pavedesign.dmpc.qp_problem.QPSolution.kkt`) are filled in and ``certified`` is
:meth:`~pavedesign.dmpc.qp_problem.QPSolution.is_optimal` at ``exact_tol``.  DAQP's
multipliers follow OSQP's sign convention, so the KKT conditions read
:math:`P z + q + A^T y = 0`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ...checks import check_positive
from ...errors import SettingsError
from ..qp_problem import OSQP_INFTY, ConstrainedQP, QPSolution, QPStatus

__all__ = ["DEFAULT_SETTINGS", "DaqpBackend"]

#: DAQP's exit flags (``include/constants.h`` of DAQP) as :class:`QPStatus`.
DAQP_STATUS = {
    1: QPStatus.SOLVED,  # DAQP_EXIT_OPTIMAL
    2: QPStatus.SOLVED_INACCURATE,  # DAQP_EXIT_SOFT_OPTIMAL (no soft rows are used)
    -1: QPStatus.PRIMAL_INFEASIBLE,  # DAQP_EXIT_INFEASIBLE
    -3: QPStatus.DUAL_INFEASIBLE,  # DAQP_EXIT_UNBOUNDED
    -4: QPStatus.MAX_ITER,  # DAQP_EXIT_ITERLIMIT
    -7: QPStatus.TIME_LIMIT,  # DAQP_EXIT_TIMELIMIT
}


#: Settings of the workspace unless given (see the module notes: the primal tolerance).
DEFAULT_SETTINGS: dict[str, float] = {"primal_tol": 1e-12}


def _status(flag: int) -> QPStatus:
    """:class:`QPStatus` of a DAQP exit flag (``SOLVER_ERROR`` for unknown ones)."""
    return DAQP_STATUS.get(int(flag), QPStatus.SOLVER_ERROR)


class DaqpBackend:
    """DAQP through its own ``daqp.Model`` workspace (``backend="daqp"``).

    Parameters
    ----------
    certify
        Compute the KKT residuals of every solution and certify it.  Default ``False``:
        residuals are ``nan`` and ``certified`` is ``False``: DAQP's own termination
        test (to its ``primal_tol``) is then the only check, and the data, checked
        finite before the solve, make its optimum finite.
    exact_tol
        :math:`\\epsilon_{kkt}` of the certificate (default 1e-9, as
        :class:`~pavedesign.dmpc.backends.osqp.QPSettings`).
    **settings
        DAQP settings (``primal_tol``, ``dual_tol``, ``iter_limit``, ``time_limit`` ...;
        see ``daqp.Model.settings``), set on the workspace at :meth:`setup`.  The
        default here is ``primal_tol = 1e-12`` (:data:`DEFAULT_SETTINGS`; DAQP's own is
        1e-6): see the module notes.

    Attributes
    ----------
    name
        ``"daqp"``.
    last_flag
        DAQP's exit flag of the last solve (``None`` before the first, or when no solve
        ran).

    Raises
    ------
    SettingsError
        When the ``daqp`` package is not installed, for an unknown DAQP setting, or for
        a non-positive ``exact_tol``.
    """

    name = "daqp"

    def __init__(self, *, certify: bool = False, exact_tol: float = 1e-9, **settings: Any) -> None:
        try:
            import daqp
        except ImportError as e:
            raise SettingsError(
                "backend = 'daqp' needs the daqp package; pip install daqp (or use backend='osqp')"
            ) from e
        self._daqp = daqp
        probe = daqp.Model()
        known = set(probe.settings)
        settings = {**DEFAULT_SETTINGS, **settings}
        unknown = sorted(set(settings) - known)
        if unknown:
            raise SettingsError(
                f"DAQP setting {unknown[0]!r} is unknown; choose from {sorted(known)}"
            )
        try:  # DAQP's own conversion of the values (numbers of its C settings struct)
            probe.settings = settings
        except (TypeError, ValueError, OverflowError) as e:
            raise SettingsError(f"DAQP settings {settings!r} are not numbers: {e}") from e
        self.settings = dict(settings)
        self.certify = bool(certify)
        self.exact_tol = check_positive("exact_tol", exact_tol)
        self.last_flag: int | None = None
        self._model: Any = None
        self._failed = True  # the next solve is cold

    def setup(self, qp: ConstrainedQP) -> None:
        """Factor ``P`` and ``A`` in a ``daqp.Model`` and stack the maps of ``q, u, l``.

        Raises
        ------
        SettingsError
            When DAQP cannot set the problem up (``P`` not positive definite).
        """
        P = np.array(qp.P, dtype=float, order="C")  # copies: DAQP needs writable buffers
        A = np.array(qp.A, dtype=float, order="C")
        # one product gives [q; u; l]; absent bounds are exactly +-1e30 (DAQP's infinity)
        maps = []
        for M, sign in ((qp.q_map, 0.0), (qp.u_map, 1.0), (qp.l_map, -1.0)):
            M = np.array(M, dtype=float)
            if sign:
                absent = sign * M[:, -1] >= OSQP_INFTY
                M[absent] = 0.0
                M[absent, -1] = sign * OSQP_INFTY
            maps.append(M)
        self._M = np.vstack(maps)
        # warm starts are safe when no gap u - l depends on p1 (see the module notes)
        self._warm_ok = not np.any((maps[1] - maps[2])[:, :-1])
        self._qp = qp
        model = self._daqp.Model()
        if self.settings:
            model.settings = self.settings
        q, bounds = np.zeros(qp.n_var), np.zeros(qp.n_con)  # a feasible QP
        flag, _ = model.setup(P, q, A, bounds, bounds.copy())
        if flag < 0:
            raise SettingsError(
                f"DAQP could not set up the QP (exit flag {flag}); P must be symmetric "
                "positive definite (give the slack a positive weight)"
            )
        self._model = model
        self._failed = True  # the first solve is cold

    def solve(self, p1: np.ndarray, *, cold: bool = False) -> QPSolution:
        """Solve the step with parameters ``p1``; never raises.

        ``cold = True`` (and the first solve, and every solve after a failure) clears
        DAQP's working set; otherwise DAQP starts from the last one.
        """
        cold = cold or self._failed or not self._warm_ok
        self.last_flag = None
        self._failed = True  # until this solve succeeds
        try:
            if not math.isfinite(p1.sum()):  # NaN or inf in the parameters
                return QPSolution(False, QPStatus.NON_FINITE_INPUT, None)
            data = self._M @ p1
            if not math.isfinite(data.sum()):  # an overflow in the data
                return QPSolution(False, QPStatus.NON_FINITE_INPUT, None)
            nz, nc = self._qp.n_var, self._qp.n_con
            q, u, lo = data[:nz], data[nz : nz + nc], data[nz + nc :]
            if cold:
                sense = np.zeros(lo.size, dtype=np.intc)
                flag = self._model.update(f=q, bupper=u, blower=lo, sense=sense)
            else:
                flag = self._model.update(f=q, bupper=u, blower=lo)
            if flag < 0:  # e.g. l > u: DAQP's update rejects the data
                self.last_flag = int(flag)
                return QPSolution(False, _status(flag), None)
            x, _, flag, info = self._model.solve()
            self.last_flag = int(flag)
            status, iters = _status(flag), int(info["iterations"])
            if not status.usable:
                return QPSolution(False, status, None, iterations=iters)
            y = np.asarray(info["lam"], dtype=float)
            self._failed = False
            if not self.certify:
                return QPSolution(True, status, x, y, iterations=iters)
            pr, dr, q_norm = QPSolution.kkt(self._qp, p1, x, y)
            return QPSolution(True, status, x, y, pr, dr, iters, self.exact_tol, q_norm)
        except Exception:  # a solver failure must not stop the control loop
            return QPSolution(False, QPStatus.SOLVER_ERROR, None)

"""The DAQP back end of the constrained DMPC: DAQP's own persistent workspace.

DAQP (Arnström, Bemporad and Axehill, 2022) is a dual active-set solver for dense QPs

.. math::
    \\min_z\\ \\tfrac12 z^T P z + q^T z \\quad \\text{s.t.}\\quad l \\le A z \\le u ,

the form of the constrained Laguerre DMPC (Wang 2009, Section 3.6).  :class:`DaqpBackend`
follows :class:`~pavedesign.dmpc.qp_problem.QPBackend`: :meth:`~DaqpBackend.setup`
factors the fixed ``P`` and ``A`` once in a ``daqp.Model`` (DAQP's public workspace
class), and each :meth:`~DaqpBackend.solve` forms ``q, u, l`` from ``p_1`` with one
product of a stacked matrix, hands them to ``Model.update`` and calls ``Model.solve``.
This is DAQP's own Python API, not qpsolvers (whose per-call conversions cost several
times DAQP's solve on this QP); ``backend="qpsolvers:daqp"`` still goes through
qpsolvers.

**Warm start.**  Between solves the workspace keeps the working set of the last solve,
from which DAQP starts (its warm start); ``cold=True``, and every solve after a failure,
passes a zero ``sense`` to ``Model.update``, which clears the working set, so that the
result depends on ``p_1`` alone.  DAQP marks a row whose bounds coincide as an equality
and keeps it marked while warm starting; a QP whose gap ``u - l`` depends on ``p_1``
could therefore carry a stale equality, and for such QPs every solve is cold (the
DMPC's gaps are constants: the valve range, the rate range).

**Status.**  DAQP's exit flags map onto :class:`~pavedesign.dmpc.qp.QPStatus`:
optimal (1) ``SOLVED``, soft-optimal (2) ``SOLVED_INACCURATE``, infeasible (-1)
``PRIMAL_INFEASIBLE``, unbounded (-3) ``DUAL_INFEASIBLE``, iteration limit (-4)
``MAX_ITER``, time limit (-7) ``TIME_LIMIT``, anything else (cycling, non-convex, a
failed update) ``SOLVER_ERROR``; a non-finite ``p_1`` (or data that overflow) is
``NON_FINITE_INPUT`` without a solve.  Nothing raises.

**Primal tolerance.**  DAQP accepts a working set whose constraints are violated by up to
its ``primal_tol`` (DAQP's default 1e-6).  The rows of a constraint window beyond the
default ten samples are the Laguerre input at neighbouring samples, nearly parallel, and
a violation that small moves the solution along them: on the fast design's active loop
(``benchmarks/bench_window.py``) windows of 20 to 60 samples gave first inputs up to
2.7e-3 V from the exact optimum (a solve at 1e-12 whose KKT conditions are checked on
their own).  With ``primal_tol = 1e-12`` every window gives the optimum to about
1e-12 V, at the same cost per solve (interleaved on the recorded QPs: 4.5-6.6 us median
either way), so that is this back end's default.

**Certificate.**  With ``certify=True`` each solution's KKT residuals are
computed, :math:`r_d = \\|P z + q + A^T y\\|_\\infty` and :math:`r_p = \\max(0,
\\max(Az - u), \\max(l - Az))`, and ``certified`` is set when both are at most
``exact_tol`` (times :math:`1 + \\|q\\|_\\infty` when above it) -- the rule of
:class:`~pavedesign.dmpc.qp.QPSettings` for OSQP.  DAQP's multipliers follow OSQP's sign
convention (``y_i > 0``: upper bound active, ``y_i < 0``: lower bound active), so the
KKT conditions read :math:`P z + q + A^T y = 0`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..checks import check_positive
from ..errors import SettingsError
from .qp import OSQP_INFTY, QPStatus
from .qp_problem import ConstrainedQP, QPSolution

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

_SOLVED = QPStatus.SOLVED


def _status(flag: int) -> QPStatus:
    """:class:`QPStatus` of a DAQP exit flag (``SOLVER_ERROR`` for unknown ones)."""
    return DAQP_STATUS.get(int(flag), QPStatus.SOLVER_ERROR)


class DaqpBackend:
    """DAQP through its own ``daqp.Model`` workspace (``backend="daqp"``).

    Parameters
    ----------
    certify
        Compute the KKT residuals of every solution and set ``certified`` (about 3 us
        per solve here, as much as DAQP's solve itself).  Default ``False``: residuals
        are ``nan`` and ``certified`` is ``False``: DAQP's own termination test (to its
        ``primal_tol``) is then the only check, and the data, checked finite before the
        solve, make its optimum finite.
    exact_tol
        :math:`\\epsilon_{kkt}` of the certificate (default 1e-9, as
        :class:`~pavedesign.dmpc.qp.QPSettings`).
    **settings
        DAQP settings (``primal_tol``, ``dual_tol``, ``iter_limit``, ``time_limit`` ...;
        see ``daqp.Model.settings``), set on the workspace at :meth:`setup`.  The
        default here is ``primal_tol = 1e-12`` (:data:`DEFAULT_SETTINGS`; DAQP's own is
        1e-6), which costs nothing measurable: see the module notes.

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

    def setup(self, qp: ConstrainedQP) -> None:
        """Factor ``P`` and ``A`` in a ``daqp.Model`` and stack the maps of ``q, u, l``.

        Raises
        ------
        SettingsError
            For maps whose sizes do not match ``P`` and ``A``, or when DAQP cannot set
            the problem up (``P`` not positive definite).
        """
        P = np.array(qp.P, dtype=float, order="C")  # copies: DAQP needs writable buffers
        A = np.array(qp.A, dtype=float, order="C")
        nz, nc, k = qp.n_var, qp.n_con, qp.n_param
        shapes = {"q_map": (nz, k), "l_map": (nc, k), "u_map": (nc, k)}
        for field, shape in shapes.items():
            got = np.shape(getattr(qp, field))
            if got != shape:
                raise SettingsError(f"ConstrainedQP.{field} has shape {got}; expected {shape}")
        # one product gives [q; u; l]; absent bounds are exactly +-1e30 (DAQP's infinity)
        maps = []
        for M, sign in ((qp.q_map, 0.0), (qp.u_map, 1.0), (qp.l_map, -1.0)):
            M = np.array(M, dtype=float)
            if sign:
                absent = sign * M[:, -1] >= OSQP_INFTY
                M[absent] = 0.0
                M[absent, -1] = sign * OSQP_INFTY
            maps.append(M)
        self._M = np.ascontiguousarray(np.vstack(maps))
        self._buf = np.empty(nz + 2 * nc)
        self._q, self._u, self._l = self._buf[:nz], self._buf[nz : nz + nc], self._buf[nz + nc :]
        self._ones = np.ones(nz + 2 * nc)
        # warm starts are safe when no gap u - l depends on p1 (see the module notes)
        gap = maps[1] - maps[2]
        self._warm_ok = not np.any(gap[:, :-1])
        self._sense0 = np.zeros(nc, dtype=np.intc)
        self._nz, self._nc = nz, nc
        # KKT residuals from one product: G [z; y; p1] = [P z + A^T y + q; A z - u; l - A z]
        Z = np.zeros((nc, nc))
        self._G = np.ascontiguousarray(
            np.block([[P, A.T, maps[0]], [A, Z, -maps[1]], [-A, Z, maps[2]]])
        )
        self._zyp = np.empty(nz + nc + k)
        self._r = np.empty(nz + 2 * nc)
        model = self._daqp.Model()
        if self.settings:
            model.settings = self.settings
        self._M.dot(np.zeros(k), out=self._buf)
        flag, _ = model.setup(P, self._q.copy(), A, self._u.copy(), self._l.copy())
        if flag < 0:
            raise SettingsError(
                f"DAQP could not set up the QP (exit flag {flag}); P must be symmetric "
                "positive definite (give the slack a positive weight)"
            )
        self._model = model
        self._reset = True

    def solve(self, p1: np.ndarray, *, cold: bool = False) -> QPSolution:
        """Solve the step with parameters ``p1``; never raises.

        ``cold = True`` (and the first solve, and every solve after a failure) clears
        DAQP's working set; otherwise DAQP starts from the last one.
        """
        try:
            buf = self._buf
            self._M.dot(p1, out=buf)
            if not math.isfinite(self._ones.dot(buf)):  # NaN, inf or overflow in the data
                self.last_flag = None
                self._reset = True
                return QPSolution(False, QPStatus.NON_FINITE_INPUT, None)
            model = self._model
            if cold or self._reset or not self._warm_ok:
                flag = model.update(f=self._q, bupper=self._u, blower=self._l, sense=self._sense0)
            else:
                flag = model.update(f=self._q, bupper=self._u, blower=self._l)
            if flag < 0:  # e.g. l > u: DAQP's update rejects the data
                self.last_flag = int(flag)
                self._reset = True
                return QPSolution(False, _status(flag), None)
            x, _, flag, info = model.solve()
            self.last_flag = flag
            if flag == 1 and not self.certify:  # the hot path: DAQP's optimum
                # finite data (checked above) give a finite optimum: nothing to check
                self._reset = False
                return QPSolution(
                    True, _SOLVED, x, info["lam"], math.nan, math.nan, False, info["iterations"]
                )
            status = _status(flag)
            iters = int(info["iterations"])
            if not status.usable:
                self._reset = True
                return QPSolution(False, status, None, iterations=iters)
            return self._solution(x, info["lam"], p1, status, iters)
        except Exception:  # a solver failure must not stop the control loop
            self.last_flag = None
            self._reset = True
            return QPSolution(False, QPStatus.SOLVER_ERROR, None)

    def _solution(
        self, x: np.ndarray, y: np.ndarray, p1: np.ndarray, status: QPStatus, iters: int
    ) -> QPSolution:
        """The :class:`QPSolution` of a usable solve (with its KKT certificate if asked)."""
        if not self.certify:  # a soft optimum (DAQP's flag 2), never seen without soft rows
            self._reset = False
            return QPSolution(True, status, x, y, iterations=iters)
        nz, nc = self._nz, self._nc
        zyp, r = self._zyp, self._r
        zyp[:nz] = x
        zyp[nz : nz + nc] = y
        zyp[nz + nc :] = p1
        self._G.dot(zyp, out=r)
        rd = float(np.abs(r[:nz]).max())
        rp = max(float(r[nz:].max()), 0.0)
        if not (math.isfinite(rd) and math.isfinite(rp)):  # a non-finite solution
            self._reset = True
            return QPSolution(False, QPStatus.SOLVER_ERROR, None, iterations=iters)
        tol = self.exact_tol
        if rp > tol or rd > tol:
            tol *= 1.0 + float(np.abs(self._q).max())
        certified = rp <= tol and rd <= tol
        self._reset = False
        return QPSolution(True, status, x, y, rp, rd, certified, iters)

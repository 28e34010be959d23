"""QP back ends for the constrained DMPC: OSQP (persistent workspace) and qpsolvers.

Every back end solves

.. math::
    \\min_z \\tfrac12 z^T P z + q^T z \\quad \\text{s.t.} \\quad l \\le A z \\le u

with ``P`` and ``A`` fixed at :meth:`setup` and only ``q``, ``l``, ``u`` changing at
each :meth:`solve` (the form of the constrained Laguerre DMPC, Wang 2009 Section 3.6).
A solve never raises: a failure is a :class:`QPResult` whose ``status`` is one of
:class:`QPStatus`, the single status enum of the package, to which OSQP's and
qpsolvers' outcomes are mapped.  Dual variables follow OSQP's sign convention
(``y_i > 0``: upper bound active, ``y_i < 0``: lower bound active), so the KKT
conditions read :math:`P z + q + A^T y = 0`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from typing import Protocol, runtime_checkable

import numpy as np
import scipy.sparse as sp

from ..errors import SettingsError

__all__ = [
    "OSQP_INFTY",
    "OSQPBackend",
    "QPBackend",
    "QPResult",
    "QPSettings",
    "QPStatus",
    "QpsolversBackend",
    "make_backend",
]


#: Bounds at or beyond this magnitude are absent (OSQP's ``OSQP_INFTY``).
OSQP_INFTY = 1e30


class QPStatus(IntEnum):
    """Outcome of one step's QP (the numeric code is recorded in telemetry).

    ``NOT_RUN`` (0) before the first step; ``SOLVED`` (1); ``SOLVED_INACCURATE`` (2, the
    solution is used); ``MAX_ITER`` (3); ``PRIMAL_INFEASIBLE`` (4); ``DUAL_INFEASIBLE``
    (5); ``TIME_LIMIT`` (6); ``NON_FINITE_INPUT`` (7, NaN/inf in the measurement or the
    reference: no QP is solved); ``SOLVER_ERROR`` (8, anything else, e.g. an exception
    in the solver or a non-finite solution).
    """

    NOT_RUN = 0
    SOLVED = 1
    SOLVED_INACCURATE = 2
    MAX_ITER = 3
    PRIMAL_INFEASIBLE = 4
    DUAL_INFEASIBLE = 5
    TIME_LIMIT = 6
    NON_FINITE_INPUT = 7
    SOLVER_ERROR = 8

    @property
    def usable(self) -> bool:
        """Whether the solution is applied (solved, or solved inaccurately)."""
        return self in (QPStatus.SOLVED, QPStatus.SOLVED_INACCURATE)


_OSQP_STATUS = {
    1: QPStatus.SOLVED,  # OSQP_SOLVED
    2: QPStatus.SOLVED_INACCURATE,  # OSQP_SOLVED_INACCURATE
    3: QPStatus.PRIMAL_INFEASIBLE,  # OSQP_PRIMAL_INFEASIBLE
    4: QPStatus.PRIMAL_INFEASIBLE,  # OSQP_PRIMAL_INFEASIBLE_INACCURATE
    5: QPStatus.DUAL_INFEASIBLE,  # OSQP_DUAL_INFEASIBLE
    6: QPStatus.DUAL_INFEASIBLE,  # OSQP_DUAL_INFEASIBLE_INACCURATE
    7: QPStatus.MAX_ITER,  # OSQP_MAX_ITER_REACHED
    8: QPStatus.TIME_LIMIT,  # OSQP_TIME_LIMIT_REACHED
}


@dataclass(frozen=True)
class QPSettings:
    """Solver settings of the constrained DMPC.

    Attributes
    ----------
    eps_abs, eps_rel
        OSQP's absolute and relative tolerances on the (unscaled) primal and dual
        residuals.  Default 1e-7: the QP is in volts and tonnes with entries of order
        0.01-200; about 50 ADMM iterations on the paper's design (dt = 0.1 s) and
        about 120 (up to 660) on the ill-conditioned dt = 0.01 s, r_w = 1e-3 design.
    max_iter
        Iteration limit of OSQP (status ``MAX_ITER`` beyond it, and the fallback).
    rho
        Initial ADMM step of OSQP; reset to it whenever the controller cold-starts.
    adaptive_rho
        Let OSQP adapt ``rho``.
    polish
        OSQP's solution polishing (default on): after ADMM it solves the KKT system of
        the detected active set, which makes the voltage exact to about 1e-10 V at no
        measurable cost on this problem (measured: ADMM alone at 1e-7 is within 3e-4 V
        of DAQP's solution on the dt = 0.01 s, r_w = 1e-3 design).  OSQP prints one line
        when it is asked to polish a solution without an active constraint; the
        controller therefore sends to OSQP only problems with an active constraint
        (``skip_inactive``) or switches polishing off for the others
        (:meth:`OSQPBackend.set_polishing`), so nothing is printed.
    time_limit
        OSQP time limit in seconds (0: none).
    check_termination
        Check the termination criteria every this many ADMM iterations.
    """

    eps_abs: float = 1e-7
    eps_rel: float = 1e-7
    max_iter: int = 4000
    rho: float = 0.1
    adaptive_rho: bool = True
    polish: bool = True
    time_limit: float = 0.0
    check_termination: int = 5

    def __post_init__(self) -> None:
        for name in ("eps_abs", "eps_rel", "rho"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise SettingsError(f"QPSettings.{name} = {v!r} must be a positive finite number")
        if not (isinstance(self.max_iter, int) and self.max_iter >= 1):
            raise SettingsError(f"QPSettings.max_iter = {self.max_iter!r} must be an integer >= 1")
        if not (isinstance(self.check_termination, int) and self.check_termination >= 1):
            raise SettingsError(
                f"QPSettings.check_termination = {self.check_termination!r} must be an int >= 1"
            )
        if not (math.isfinite(self.time_limit) and self.time_limit >= 0):
            raise SettingsError(f"QPSettings.time_limit = {self.time_limit!r} must be >= 0 (s)")


@dataclass(frozen=True)
class QPResult:
    """Result of one QP solve.

    Attributes
    ----------
    x, y
        Primal and dual solution (``None`` when the solver returned none).
    status
        Mapped status.
    iterations
        Solver iterations (0 when not reported).
    """

    x: np.ndarray | None
    y: np.ndarray | None
    status: QPStatus
    iterations: int = 0


@runtime_checkable
class QPBackend(Protocol):
    """What :class:`~pavedesign.dmpc.constrained.ConstrainedDMPC` needs of a QP solver."""

    name: str

    def setup(
        self, P: np.ndarray, A: np.ndarray, q: np.ndarray, lb: np.ndarray, ub: np.ndarray
    ) -> None:
        """Build the workspace for fixed ``P`` and ``A``."""

    def solve(
        self,
        q: np.ndarray,
        lb: np.ndarray,
        ub: np.ndarray,
        x0: np.ndarray | None,
        y0: np.ndarray | None,
        cold: bool,
    ) -> QPResult:
        """Solve with new ``q``, ``l``, ``u``; never raises.

        ``cold = True``: start from ``x0``/``y0`` and reset any internal adaptation
        (OSQP's rho), so that the result depends only on the data and ``x0``/``y0``.
        ``cold = False``: warm start from the back end's previous solution (``x0`` is
        the previous primal solution, ``y0`` may be ``None``)."""


class OSQPBackend:
    """OSQP with one persistent workspace: set up once, then only ``q``, ``l``, ``u``.

    Parameters
    ----------
    settings
        Tolerances and limits (:class:`QPSettings`).
    """

    name = "osqp"

    def __init__(self, settings: QPSettings | None = None) -> None:
        self.settings = QPSettings() if settings is None else settings
        self._solver = None
        self._polishing = self.settings.polish

    def set_polishing(self, flag: bool) -> None:
        """Switch polishing on or off for the next solves (only if the settings allow it)."""
        flag = bool(flag) and self.settings.polish
        if flag != self._polishing and self._solver is not None:
            try:
                self._solver.update_settings(polishing=flag)
                self._polishing = flag
            except Exception:  # keep the previous setting; never raise in a loop
                pass

    def setup(
        self, P: np.ndarray, A: np.ndarray, q: np.ndarray, lb: np.ndarray, ub: np.ndarray
    ) -> None:
        """Set up the OSQP workspace (``P`` upper triangle, CSC)."""
        import osqp

        s = self.settings
        opts = {
            "verbose": False,
            "eps_abs": s.eps_abs,
            "eps_rel": s.eps_rel,
            "max_iter": s.max_iter,
            "rho": s.rho,
            "adaptive_rho": s.adaptive_rho,
            "polishing": s.polish,
            "warm_starting": True,
            "check_termination": s.check_termination,
        }
        if s.time_limit > 0:  # OSQP rejects 0; leaving it out means no limit
            opts["time_limit"] = s.time_limit
        self._solver = osqp.OSQP()
        try:
            self._solver.setup(
                sp.triu(sp.csc_matrix(P), format="csc"),
                np.asarray(q, float),
                sp.csc_matrix(A),
                np.asarray(lb, float),
                np.asarray(ub, float),
                **opts,
            )
        except Exception as e:
            raise SettingsError(f"OSQP setup failed with settings {opts}: {e!r}") from e

    def solve(
        self,
        q: np.ndarray,
        lb: np.ndarray,
        ub: np.ndarray,
        x0: np.ndarray | None = None,
        y0: np.ndarray | None = None,
        cold: bool = False,
    ) -> QPResult:
        """Update ``q``, ``l``, ``u``, warm start, solve; map OSQP's status.  Never raises."""
        try:
            solver = self._solver
            solver.update(q=q, l=lb, u=ub)
            if cold:  # forget the adapted rho and the previous iterate
                solver.update_settings(rho=self.settings.rho)
                solver.warm_start(x=x0, y=y0)
            # warm: OSQP keeps its last iterate (warm_starting=True); nothing to send
            res = solver.solve(raise_error=False)
            status = _OSQP_STATUS.get(int(res.info.status_val), QPStatus.SOLVER_ERROR)
            return QPResult(res.x, res.y, status, int(res.info.iter))
        except Exception:  # a solver failure must not stop the control loop
            return QPResult(None, None, QPStatus.SOLVER_ERROR, 0)


class QpsolversBackend:
    """Any dense solver of qpsolvers (``"daqp"``, ``"quadprog"``, ``"clarabel"`` ...).

    The two-sided constraints are passed as ``G z <= h`` (finite upper bounds) and
    ``-G z <= -l`` (finite lower bounds).  qpsolvers reports only whether a solution
    was found: ``found`` maps to ``SOLVED``, anything else to ``SOLVER_ERROR``.

    Parameters
    ----------
    solver
        Name of an installed qpsolvers solver.
    **options
        Forwarded to :func:`qpsolvers.solve_problem`.
    """

    def __init__(self, solver: str = "daqp", **options: object) -> None:
        import qpsolvers

        if solver not in qpsolvers.available_solvers:
            raise SettingsError(
                f"qpsolvers solver {solver!r} is not installed; available: "
                f"{sorted(qpsolvers.available_solvers)}"
            )
        self.solver = solver
        self.name = f"qpsolvers:{solver}"
        self.options = options

    def setup(
        self, P: np.ndarray, A: np.ndarray, q: np.ndarray, lb: np.ndarray, ub: np.ndarray
    ) -> None:
        """Store the fixed matrices and the ``G`` of the finite bounds (fixed pattern)."""
        self._P = np.asarray(P, float)
        self._A = np.asarray(A, float)
        self._up = np.abs(np.asarray(ub, float)) < OSQP_INFTY
        self._lo = np.abs(np.asarray(lb, float)) < OSQP_INFTY
        self._G = np.vstack([self._A[self._up], -self._A[self._lo]])

    def solve(
        self,
        q: np.ndarray,
        lb: np.ndarray,
        ub: np.ndarray,
        x0: np.ndarray | None = None,
        y0: np.ndarray | None = None,
        cold: bool = False,
    ) -> QPResult:
        """Solve the QP with qpsolvers; never raises."""
        import qpsolvers

        try:
            up = np.abs(ub) < OSQP_INFTY
            lo = np.abs(lb) < OSQP_INFTY
            if np.array_equal(up, self._up) and np.array_equal(lo, self._lo):
                G = self._G
            else:
                G = np.vstack([self._A[up], -self._A[lo]])
            h = np.concatenate([ub[up], -lb[lo]])
            prob = qpsolvers.Problem(self._P, np.asarray(q, float), G, h)
            sol = qpsolvers.solve_problem(prob, solver=self.solver, initvals=x0, **self.options)
            if not sol.found or sol.x is None or not np.all(np.isfinite(sol.x)):
                return QPResult(None, None, QPStatus.SOLVER_ERROR, 0)
            y = np.zeros(self._A.shape[0])
            if sol.z is not None:
                z = np.asarray(sol.z, float)
                n_up = int(up.sum())
                y[up] += z[:n_up]
                y[lo] -= z[n_up:]
            return QPResult(np.asarray(sol.x, float), y, QPStatus.SOLVED, 0)
        except Exception:
            return QPResult(None, None, QPStatus.SOLVER_ERROR, 0)


def make_backend(backend: str | QPBackend, settings: QPSettings | None = None) -> QPBackend:
    """Build a back end from a name (``"osqp"``, ``"qpsolvers:daqp"`` ...) or pass one through.

    Raises
    ------
    SettingsError
        For an unknown name or an object that does not follow :class:`QPBackend`.
    """
    if isinstance(backend, str):
        if backend == "osqp":
            return OSQPBackend(settings)
        if backend.startswith("qpsolvers:"):
            return QpsolversBackend(backend.split(":", 1)[1])
        raise SettingsError(
            f"backend = {backend!r} is unknown; use 'osqp' or 'qpsolvers:<solver>' "
            "(e.g. 'qpsolvers:daqp') or a QPBackend object"
        )
    if not isinstance(backend, QPBackend):
        raise SettingsError(
            f"backend {backend!r} lacks setup()/solve()/name; see pavedesign.dmpc.qp.QPBackend"
        )
    return backend

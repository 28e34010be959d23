"""OSQP back end of the constrained DMPC: preconditioning and a certified two-stage solve.

:class:`OSQPBackend` is set up once with a
:class:`~pavedesign.dmpc.qp_problem.ConstrainedQP`; each :meth:`OSQPBackend.solve` maps
the step's parameters ``p1`` to OSQP's preconditioned data with one product and runs
OSQP through its public ``osqp.OSQP`` API.  The stages and the KKT certificate are those
of :class:`QPSettings`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from ...errors import SettingsError
from ..qp_problem import OSQP_INFTY, ConstrainedQP, QPSolution, QPStatus

__all__ = ["OSQPBackend", "QPSettings"]

#: OSQP's status codes as :class:`QPStatus`.
OSQP_STATUS = {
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
    """Solver settings of the constrained DMPC (OSQP back end).

    OSQP solves the preconditioned QP of :class:`OSQPBackend` in up to two stages:

    1. ADMM to the loose tolerances ``eps_abs``/``eps_rel``, then OSQP's polishing (it
       solves the KKT system of the active set that ADMM detected).
    2. Only if stage 1 did not give a certified solution: ADMM continues from its iterate
       to ``eps_refine`` and polishes again.

    **KKT certificate** (:meth:`~pavedesign.dmpc.qp_problem.QPSolution.is_optimal`).
    OSQP returns a triple :math:`(x, z, y)` with :math:`z` in the bounds and :math:`y` in
    their normal cone at :math:`z`, and its residuals :math:`r_p = \\|A x - z\\|_\\infty`,
    :math:`r_d = \\|P x + q + A^T y\\|_\\infty`.  With both at most
    :math:`\\epsilon_{kkt}` = ``exact_tol`` (times :math:`1 + \\|q\\|_\\infty` when above
    ``exact_tol`` itself) the solution satisfies the KKT conditions to that tolerance:
    it is the exact optimum up to rounding, and only then is the status ``SOLVED``.
    Polishing on a wrong active set leaves large residuals and fails the certificate.  A
    solution still uncertified after stage 2 (degenerate QPs whose polishing system is
    singular) is applied with the status ``SOLVED_INACCURATE``, never silently as exact.

    Without polishing (``polish=False``) every solve runs ADMM to ``eps_refine`` and
    ``SOLVED`` is OSQP's own convergence at that tolerance.  The measurements behind the
    defaults are in ``docs/dmpc.md``.

    Attributes
    ----------
    eps_abs, eps_rel
        Stage-1 ADMM tolerances (default 1e-3 and 3e-3) on the preconditioned problem.
    eps_refine
        Tolerance of stage 2 and of every solve without polishing (default 1e-7).
    exact_tol
        :math:`\\epsilon_{kkt}` of the certificate (default 1e-9).
    max_iter
        ADMM iteration limit of each stage (status ``MAX_ITER`` beyond it: fallback).
    rho
        Initial ADMM step of OSQP; reset to it whenever the controller cold-starts.
    adaptive_rho
        Let OSQP adapt ``rho`` (the adapted value carries over to the next solve).
    adaptive_rho_interval
        ADMM iterations between OSQP's rho updates (default 30; OSQP's own is 50).
    polish
        Polishing and the certificate (default on).
    time_limit
        OSQP time limit of each stage in seconds (0: none).
    check_termination
        Check the termination criteria every this many ADMM iterations (default 5).
    precondition
        Solve the QP in the preconditioned coordinates of :class:`OSQPBackend` (default
        on; without it ADMM needs many more iterations on ill-conditioned designs).
    scaling
        OSQP's own Ruiz scaling iterations; ``None``: 0 when preconditioned (nothing left
        to equilibrate), OSQP's default 10 otherwise.
    """

    eps_abs: float = 1e-3
    eps_rel: float = 3e-3
    eps_refine: float = 1e-7
    exact_tol: float = 1e-9
    max_iter: int = 4000
    rho: float = 0.1
    adaptive_rho: bool = True
    adaptive_rho_interval: int = 30
    polish: bool = True
    time_limit: float = 0.0
    check_termination: int = 5
    precondition: bool = True
    scaling: int | None = None

    def __post_init__(self) -> None:
        for name in ("eps_abs", "eps_rel", "eps_refine", "exact_tol", "rho"):
            v = getattr(self, name)
            ok = isinstance(v, int | float) and not isinstance(v, bool)
            if not (ok and math.isfinite(v) and v > 0):
                raise SettingsError(f"QPSettings.{name} = {v!r} must be a positive finite number")
        for name in ("max_iter", "check_termination", "adaptive_rho_interval"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise SettingsError(f"QPSettings.{name} = {v!r} must be an integer >= 1")
        if not (math.isfinite(self.time_limit) and self.time_limit >= 0):
            raise SettingsError(f"QPSettings.time_limit = {self.time_limit!r} must be >= 0 (s)")
        sc = self.scaling
        if sc is not None and (isinstance(sc, bool) or not isinstance(sc, int) or sc < 0):
            raise SettingsError(f"QPSettings.scaling = {sc!r} must be None or an integer >= 0")


class OSQPBackend:
    """OSQP with one persistent workspace: set up once, then only ``q``, ``l``, ``u``.

    The QP is solved in preconditioned coordinates (``settings.precondition``, default).
    With the Cholesky factor :math:`P = R^T R` and the row scaling
    :math:`D = \\mathrm{diag}(1/\\|a_i^T R^{-1}\\|)`,

    .. math::
        \\tilde x = R x,\\quad \\tilde q = R^{-T} q,\\quad \\tilde A = D A R^{-1}:\\qquad
        \\min_{\\tilde x}\\ \\tfrac12 \\tilde x^T \\tilde x + \\tilde q^T \\tilde x
        \\quad\\text{s.t.}\\quad D l \\le \\tilde A \\tilde x \\le D u,

    the same QP with an identity Hessian and unit-norm constraint rows; the solution maps
    back as :math:`x = R^{-1}\\tilde x`, :math:`y = D\\tilde y`.  If ``P`` is not positive
    definite only the row scaling is applied.  Bounds at or beyond
    :data:`~pavedesign.dmpc.qp_problem.OSQP_INFTY` stay infinite.  Since ``q``, ``l``,
    ``u`` are affine in ``p1``, :meth:`setup` folds the preconditioning into one matrix:
    ``St @ p1 = [q~; D l; D u; R z0]`` (``z0`` the cold start,
    :attr:`~pavedesign.dmpc.qp_problem.ConstrainedQP.z_free_map`).

    One row :math:`0 \\le 0^T \\tilde x \\le 0` is appended to the workspace: OSQP treats
    an equality row as active, so polishing always has an active set and never prints
    "no active set detected".  The row changes neither the solution nor the other
    multipliers and is not returned.

    Parameters
    ----------
    settings
        Tolerances and limits (:class:`QPSettings`).

    Attributes
    ----------
    R, R_inv, row_scale
        :math:`R`, :math:`R^{-1}` and the diagonal of :math:`D`.
    refine_count, uncertified_count
        Solves that needed stage 2, and solves whose solution was not certified.
    """

    name = "osqp"

    def __init__(self, settings: QPSettings | None = None) -> None:
        self.settings = QPSettings() if settings is None else settings
        if not isinstance(self.settings, QPSettings):
            raise SettingsError(f"settings = {settings!r} must be a QPSettings")
        s = self.settings
        self._modes = {
            "fast": {"eps_abs": s.eps_abs, "eps_rel": s.eps_rel, "polishing": True},
            "tight": {"eps_abs": s.eps_refine, "eps_rel": s.eps_refine, "polishing": True},
            "plain": {"eps_abs": s.eps_refine, "eps_rel": s.eps_refine, "polishing": False},
        }
        self._osqp: Any = None  # the osqp.OSQP workspace of setup()
        self._mode = ""
        self.refine_count = 0
        self.uncertified_count = 0

    def setup(self, qp: ConstrainedQP) -> None:
        """Precondition, fold it into the data map, set up the OSQP workspace.

        Raises
        ------
        SettingsError
            If OSQP rejects the problem or the settings.
        """
        import osqp

        P_t, A_t = self._precondition(qp.P, qp.A)
        self._St = self._scaled_map(qp)
        p0 = np.zeros(qp.n_param)
        p0[-1] = 1.0  # the constant column: admissible bounds for the setup
        q0, l0, u0, _ = self._split(self._St @ p0)
        opts = self._osqp_options()
        solver = osqp.OSQP()
        try:
            P_csc = sp.triu(sp.csc_matrix(P_t), format="csc")
            solver.setup(P_csc, q0, sp.csc_matrix(A_t), l0, u0, **opts)
        except Exception as e:
            raise SettingsError(f"OSQP setup failed with settings {opts}: {e!r}") from e
        self._osqp = solver
        self._mode = ""
        self._set_mode("fast" if self.settings.polish else "plain")

    def _precondition(self, P: np.ndarray, A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Set ``R``, ``R_inv`` and the row scale; return ``P~`` and ``A~`` (+ a row)."""
        from scipy.linalg import solve_triangular

        s = self.settings
        P = np.asarray(P, dtype=float)
        A = np.asarray(A, dtype=float)
        n, m = P.shape[0], A.shape[0]
        R = None
        if s.precondition:
            try:
                R = np.linalg.cholesky(P).T
            except np.linalg.LinAlgError:
                R = None
        if R is None:
            R, R_inv, P_t = np.eye(n), np.eye(n), P
        else:
            R_inv = solve_triangular(R, np.eye(n), lower=False)
            P_t = np.eye(n)
        AR = A @ R_inv
        d = np.ones(m)
        if s.precondition:
            norms = np.linalg.norm(AR, axis=1)
            d[norms > 0] = 1.0 / norms[norms > 0]
        self.R, self.R_inv, self.row_scale = R, R_inv, d
        return P_t, np.vstack([AR * d[:, None], np.zeros((1, n))])  # + the equality row

    def _scaled_map(self, qp: ConstrainedQP) -> np.ndarray:
        """``St`` with ``St @ p1 = [q~; l~; u~; x0~]`` (read-only)."""
        k = qp.n_param
        d = self.row_scale[:, None]
        Lt = np.vstack([qp.l_map * d, np.zeros((1, k))])
        Ut = np.vstack([qp.u_map * d, np.zeros((1, k))])
        for Mt, M, sign in ((Lt, qp.l_map, -1.0), (Ut, qp.u_map, 1.0)):
            absent = sign * M[:, -1] >= OSQP_INFTY
            Mt[:-1][absent] = 0.0
            Mt[:-1][absent, -1] = sign * OSQP_INFTY
        St = np.vstack([self.R_inv.T @ qp.q_map, Lt, Ut, self.R @ qp.z_free_map])
        St.setflags(write=False)
        return St

    def _split(self, v: np.ndarray) -> tuple[np.ndarray, ...]:
        """``(q~, l~, u~, x0~)`` of ``St @ p1``."""
        n, m1 = self.R.shape[0], self.row_scale.size + 1
        return v[:n], v[n : n + m1], v[n + m1 : n + 2 * m1], v[n + 2 * m1 :]

    def _osqp_options(self) -> dict[str, Any]:
        """The keyword settings of ``osqp.OSQP.setup`` from :class:`QPSettings`."""
        s = self.settings
        scaling = s.scaling if s.scaling is not None else (0 if s.precondition else 10)
        opts = {
            "verbose": False,
            "eps_abs": s.eps_refine,
            "eps_rel": s.eps_refine,
            "max_iter": s.max_iter,
            "rho": s.rho,
            "adaptive_rho": s.adaptive_rho,
            "adaptive_rho_interval": s.adaptive_rho_interval,
            "polishing": s.polish,
            "warm_starting": True,
            "check_termination": s.check_termination,
            "scaling": scaling,
        }
        if s.time_limit > 0:  # OSQP rejects 0; leaving it out means no limit
            opts["time_limit"] = s.time_limit
        return opts

    def _set_mode(self, mode: str) -> None:
        """Switch the stage tolerances (``"fast"``, ``"tight"`` or ``"plain"``)."""
        if mode != self._mode:
            self._osqp.update_settings(**self._modes[mode])
            self._mode = mode

    def solve(self, p1: np.ndarray, *, cold: bool = False) -> QPSolution:
        """Solve the step with parameters ``p1`` (see :class:`OSQPBackend`); never raises.

        ``cold``: reset rho and start from :math:`R z^\\circ` with zero multipliers;
        otherwise OSQP continues from its last iterate.  ``x``, ``y`` are in the original
        coordinates; the residuals are OSQP's, of the preconditioned QP.
        """
        try:
            if self._osqp is None:
                raise SettingsError("OSQPBackend.solve before setup()")
            q_t, l_t, u_t, x0_t = self._split(self._St @ p1)
            self._osqp.update(q=q_t, l=l_t, u=u_t)
            if cold:  # forget the adapted rho and the previous iterate
                self._osqp.update_settings(rho=self.settings.rho)
                self._osqp.warm_start(x=x0_t, y=np.zeros(l_t.size))
            q_norm = float(np.max(np.abs(q_t)))
            sol = self._solution(self._osqp.solve(raise_error=False), q_norm, 0)
            if self.settings.polish and sol.status is QPStatus.SOLVED_INACCURATE:  # stage 2
                self.refine_count += 1
                self._set_mode("tight")
                try:
                    res = self._osqp.solve(raise_error=False)
                finally:
                    self._set_mode("fast")
                sol = self._solution(res, q_norm, sol.iterations)
                self.uncertified_count += not sol.certified
            return sol
        except Exception:  # a solver failure must not stop the control loop
            return QPSolution(False, QPStatus.SOLVER_ERROR, None)

    def _solution(self, res: Any, q_norm: float, iters: int) -> QPSolution:
        """The :class:`QPSolution` of OSQP's result ``res`` (``iters`` of earlier stages).

        ``SOLVED`` when the certificate passes; ``SOLVED_INACCURATE`` when OSQP converged
        with polishing but the certificate did not pass; else OSQP's status."""
        info = res.info
        code, iters = int(info.status_val), iters + int(info.iter)
        status = OSQP_STATUS.get(code, QPStatus.SOLVER_ERROR)
        if not status.usable:
            return QPSolution(False, status, None, iterations=iters)
        x = self.R_inv @ res.x
        y = res.y[: self.row_scale.size] * self.row_scale  # the equality row dropped
        tol = self.settings.exact_tol if code == 1 else math.nan  # OSQP solved: certify
        sol = QPSolution(True, QPStatus.SOLVED, x, y, info.prim_res, info.dual_res, iters, tol,
                         q_norm)  # fmt: skip
        if sol.certified:
            return sol
        if self.settings.polish:
            status = QPStatus.SOLVED_INACCURATE
        return dataclasses.replace(sol, status=status)

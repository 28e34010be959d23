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

:class:`OSQPBackend` solves a preconditioned copy of the QP (identity Hessian, unit-norm
constraint rows) with loose ADMM tolerances followed by OSQP's polishing, and reports a
solution as ``SOLVED`` only when OSQP's residuals certify its KKT conditions
(:class:`QPSettings`); see docs/dmpc.md for the measurements behind the defaults.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from typing import Any, Protocol, runtime_checkable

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
    reference, or a component beyond :data:`~pavedesign.dmpc.constrained.INPUT_LIMIT`:
    no QP is solved); ``SOLVER_ERROR`` (8, anything else, e.g. an exception
    in the solver or a non-finite solution).  With OSQP and polishing (the default),
    ``SOLVED`` means the KKT certificate of :class:`QPSettings` passed and
    ``SOLVED_INACCURATE`` that OSQP converged but the certificate did not pass.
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
    """Solver settings of the constrained DMPC (OSQP back end).

    OSQP solves the preconditioned QP of :class:`OSQPBackend` in up to two stages:

    1. ADMM to the loose tolerances ``eps_abs``/``eps_rel``, then OSQP's polishing (it
       solves the KKT system of the active set that ADMM detected).
    2. Only if stage 1 did not give a certified solution: ADMM continues from its iterate
       to ``eps_refine`` and polishes again.

    **KKT certificate.**  OSQP returns a triple :math:`(x, z, y)` with :math:`z` in the
    bounds and :math:`y` in their normal cone at :math:`z` (ADMM keeps this by
    construction; after polishing OSQP projects the triple so that it holds), and its
    residuals :math:`r_p = \\|A x - z\\|_\\infty`,
    :math:`r_d = \\|P x + q + A^T y\\|_\\infty`.  With both at most
    :math:`\\epsilon_{kkt}` = ``exact_tol`` (times :math:`1 + \\|q\\|_\\infty` when above
    ``exact_tol`` itself) the solution satisfies the KKT conditions -- stationarity,
    feasibility, complementarity and the signs of the multipliers -- to that tolerance:
    it is the exact optimum up to rounding, and only then is the status ``SOLVED``.
    Polishing on a wrong active set (a missing row, a multiplier of the wrong sign)
    leaves large residuals and fails the certificate.  A solution that is not certified
    after stage 2 (measured: degenerate QPs in which all ten input rows are active at
    once, so that the polishing system is singular) is applied with the status
    ``SOLVED_INACCURATE`` and ``certified = False`` -- never silently as exact.

    Without polishing (``polish=False``) every solve runs ADMM to ``eps_refine`` and
    ``SOLVED`` is OSQP's own convergence at that tolerance (``certified`` still tells
    whether the residuals passed the certificate).

    Attributes
    ----------
    eps_abs, eps_rel
        Stage-1 ADMM tolerances (default 1e-3) on the preconditioned problem.  Measured on
        the dt = 0.01 s, r_w = 1e-3 design (672 QPs with an active limit, per-QP minimum
        of 5 replays): 1e-3: 25 ADMM iterations median, 31 us, stage 2 on 4 % of the QPs,
        every solution certified; 1e-4: 35 iterations, 35 us; 1e-2: 15 iterations, 24 us
        median but stage 2 on 12 % (p90 57 us instead of 37 us).
    eps_refine
        Tolerance of stage 2 and of every solve without polishing (default 1e-7).
    exact_tol
        :math:`\\epsilon_{kkt}` of the certificate (default 1e-9; certified solutions have
        residuals of 1e-17 to 1e-14 on this plant).
    max_iter
        ADMM iteration limit of each stage (status ``MAX_ITER`` beyond it: fallback).
    rho
        Initial ADMM step of OSQP; reset to it whenever the controller cold-starts.
    adaptive_rho
        Let OSQP adapt ``rho`` (the adapted value carries over to the next solve).  A fixed
        rho is a little faster on the median but has a long tail (rho = 1: p99 of 1300
        ADMM iterations instead of 144).
    polish
        Polishing and the certificate (default on).
    time_limit
        OSQP time limit of each stage in seconds (0: none).
    check_termination
        Check the termination criteria every this many ADMM iterations (default 5; a
        check costs about as much as an iteration on this problem: 1 doubles the time,
        10 changes nothing measurable).
    precondition
        Solve the QP in the coordinates of :class:`OSQPBackend` (default on).  Without it
        the dt = 0.01 s design (condition number of Omega 2.3e4) needs 150 ADMM
        iterations median and up to 3000, and ADMM at 1e-7 alone misses the optimum by up
        to 2e-3 V.
    scaling
        OSQP's own Ruiz scaling iterations; ``None``: 0 when preconditioned (nothing left
        to equilibrate; saves 5 us per solve), OSQP's default 10 otherwise.
    """

    eps_abs: float = 1e-3
    eps_rel: float = 1e-3
    eps_refine: float = 1e-7
    exact_tol: float = 1e-9
    max_iter: int = 4000
    rho: float = 0.1
    adaptive_rho: bool = True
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
        for name in ("max_iter", "check_termination"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise SettingsError(f"QPSettings.{name} = {v!r} must be an integer >= 1")
        if not (math.isfinite(self.time_limit) and self.time_limit >= 0):
            raise SettingsError(f"QPSettings.time_limit = {self.time_limit!r} must be >= 0 (s)")
        sc = self.scaling
        if sc is not None and (isinstance(sc, bool) or not isinstance(sc, int) or sc < 0):
            raise SettingsError(f"QPSettings.scaling = {sc!r} must be None or an integer >= 0")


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
        Solver iterations (0 when not reported; OSQP: ADMM iterations of both stages).
    certified
        OSQP only: the solution passed the KKT certificate of :class:`QPSettings`
        (``False`` otherwise and for other back ends, which are not checked).
    """

    x: np.ndarray | None
    y: np.ndarray | None
    status: QPStatus
    iterations: int = 0
    certified: bool = False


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


_MODE_KEYS = ("eps_abs", "eps_rel", "polishing")


class _Workspace(Protocol):
    """The calls :class:`OSQPBackend` makes of an OSQP workspace (compiled or public).

    osqp ships no type information, so ``info`` (``status_val``, ``iter``, ``prim_res``,
    ``dual_res``) and ``solution`` (``x``, ``y``) are OSQP's own result objects, typed
    ``Any`` here.
    """

    @property
    def info(self) -> Any: ...

    @property
    def solution(self) -> Any: ...

    def update_data_vec(self, q: np.ndarray, l: np.ndarray, u: np.ndarray) -> object: ...  # noqa: E741

    def update_rho(self, rho: float) -> object: ...

    def warm_start(self, x: np.ndarray | None, y: np.ndarray | None) -> object: ...

    def update_settings(self, mode: Any) -> int: ...

    def solve(self) -> object: ...


class _ExtensionWorkspace(_Workspace, Protocol):
    """OSQP's compiled workspace: the calls of :class:`_Workspace` and its settings."""

    def get_settings(self) -> Any: ...


class _PublicWorkspace:
    """The few calls of OSQP's compiled workspace, made through the public ``osqp.OSQP``.

    Used when the compiled workspace is not reachable (another osqp version) or when
    :class:`OSQPBackend` is built with ``use_extension=False``: the same iterates, more
    Python work per call.
    """

    def __init__(self, solver: Any) -> None:  # an osqp.OSQP (osqp ships no types)
        self._s = solver
        self.info: Any = None
        self.solution: Any = None

    def update_data_vec(self, q: np.ndarray, l: np.ndarray, u: np.ndarray) -> None:  # noqa: E741
        self._s.update(q=q, l=l, u=u)

    def update_rho(self, rho: float) -> None:
        self._s.update_settings(rho=rho)

    def warm_start(self, x: np.ndarray | None, y: np.ndarray | None) -> None:
        self._s.warm_start(x=x, y=y)

    def update_settings(self, mode: dict[str, Any]) -> int:
        self._s.update_settings(**mode)
        return 0

    def solve(self) -> None:
        res = self._s.solve(raise_error=False)
        self.info = res.info
        self.solution = res


def _extension_workspace(solver: Any) -> _ExtensionWorkspace | None:
    """OSQP's compiled workspace behind ``osqp.OSQP`` (osqp >= 1.0), if it has the calls."""
    ws = getattr(solver, "_solver", None)
    names = ("update_data_vec", "solve", "update_rho", "warm_start", "update_settings")
    if ws is None or not all(callable(getattr(ws, k, None)) for k in (*names, "get_settings")):
        return None
    return ws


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
    back as :math:`x = R^{-1}\\tilde x`, :math:`y = D\\tilde y`.  (The SI state, with
    pressure differences of 1e5-1e7 Pa, enters only :math:`q = \\Psi x(k)`, one product;
    what slows ADMM is the conditioning of :math:`\\Omega`, 2.3e4 on the dt = 0.01 s,
    r_w = 1e-3 design.)  If ``P`` is not positive definite only the row scaling is
    applied.  Bounds at or beyond :data:`OSQP_INFTY` stay infinite.

    One row :math:`0 \\le 0^T \\tilde x \\le 0` is appended to the workspace: OSQP treats
    an equality row as active, so polishing always has an active set and never prints
    "no active set detected" (it does, on stdout, for a QP whose ADMM iterate has none).
    The row changes neither the solution nor the other multipliers and is not returned.

    :meth:`solve` takes and returns the original coordinates; :meth:`scaled_map`,
    :meth:`solve_scaled` and :meth:`solution_scaled` let a caller that builds ``q``,
    ``l``, ``u`` as linear maps of its parameters (the controller) produce the
    preconditioned data in one product and skip the back-and-forth.

    Parameters
    ----------
    settings
        Tolerances and limits (:class:`QPSettings`).
    use_extension
        Call OSQP's compiled workspace (the object behind ``osqp.OSQP``) directly: it
        skips the Python wrapper's per-call work (measured here: 16 us in ``update()``,
        24 us in ``solve()``).  ``False``, or an osqp without that workspace, uses only
        the public ``osqp.OSQP`` API (same iterates).

    Attributes
    ----------
    R, R_inv, T_q, row_scale
        :math:`R`, :math:`R^{-1}`, :math:`R^{-T}` and the diagonal of :math:`D`.
    refine_count, uncertified_count
        Solves that needed stage 2, and solves whose solution was not certified.
    """

    name = "osqp"

    def __init__(self, settings: QPSettings | None = None, use_extension: bool = True) -> None:
        self.settings = QPSettings() if settings is None else settings
        if not isinstance(self.settings, QPSettings):
            raise SettingsError(f"settings = {settings!r} must be a QPSettings")
        self.use_extension = bool(use_extension)
        self._solver: Any = None  # the osqp.OSQP of setup() (osqp ships no types)
        self._ws: _Workspace | None = None
        self._polishing = self.settings.polish
        self.refine_count = 0
        self.uncertified_count = 0

    # ------------------------------------------------------------------ setup
    def set_polishing(self, flag: bool) -> None:
        """Switch polishing on or off for the next solves (only if the settings allow it)."""
        self._polishing = bool(flag) and self.settings.polish

    @property
    def extension(self) -> bool:
        """Whether the compiled OSQP workspace is called directly (see ``use_extension``)."""
        return self._ws is not None and not isinstance(self._ws, _PublicWorkspace)

    def setup(
        self, P: np.ndarray, A: np.ndarray, q: np.ndarray, lb: np.ndarray, ub: np.ndarray
    ) -> None:
        """Precondition, then set up the OSQP workspace (``P`` upper triangle, CSC).

        Raises
        ------
        SettingsError
            If OSQP rejects the problem or the settings.
        """
        import osqp

        s = self.settings
        P_t, A_t = self._precondition(P, A)
        self._y_zero = np.zeros(self._m + 1)
        q_t, l_t, u_t = self.transform(q, lb, ub)
        opts = self._osqp_options()
        solver = osqp.OSQP()
        try:
            solver.setup(
                sp.triu(sp.csc_matrix(P_t), format="csc"),
                q_t,
                sp.csc_matrix(A_t),
                l_t,
                u_t,
                **opts,
            )
        except Exception as e:
            raise SettingsError(f"OSQP setup failed with settings {opts}: {e!r}") from e
        self._solver = solver
        self._attach_workspace(solver)
        self._mode: str | None = None
        self._set_mode("fast" if s.polish else "plain")

    def _precondition(self, P: np.ndarray, A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Set ``R``, ``R_inv``, ``T_q``, the row scale; return ``P~`` and ``A~`` (+ a row)."""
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
        self.R = R
        self.R_inv = R_inv
        self.T_q = np.ascontiguousarray(R_inv.T)
        self.row_scale = d
        self._n, self._m = n, m
        return P_t, np.vstack([AR * d[:, None], np.zeros((1, n))])  # + the equality row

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
            "polishing": s.polish,
            "warm_starting": True,
            "check_termination": s.check_termination,
            "scaling": scaling,
        }
        if s.time_limit > 0:  # OSQP rejects 0; leaving it out means no limit
            opts["time_limit"] = s.time_limit
        return opts

    def _attach_workspace(self, solver: Any) -> None:
        """Keep the compiled workspace (one settings object per mode) or the public API."""
        s = self.settings
        modes = {
            "fast": (s.eps_abs, s.eps_rel, True),
            "tight": (s.eps_refine, s.eps_refine, True),
            "plain": (s.eps_refine, s.eps_refine, False),
        }
        ext = _extension_workspace(solver) if self.use_extension else None
        ws: _Workspace | None = None
        if ext is not None:
            try:  # one settings object per mode, copies of the workspace's own
                base = ext.get_settings()
                kind = type(base)
                objs = {}
                for mode, vals in modes.items():
                    obj = kind()
                    for k in kind.__dict__:
                        if not k.startswith("_"):
                            setattr(obj, k, getattr(base, k))
                    obj.eps_abs, obj.eps_rel, obj.polishing = vals
                    objs[mode] = obj
                if ext.update_settings(objs["plain"]) != 0:
                    raise RuntimeError("update_settings refused the settings")
                self._modes: dict[str, Any] = objs
                ws = ext
            except Exception:  # an unexpected osqp build: use the public API
                ws = None
        if ws is None:
            ws = _PublicWorkspace(solver)
            self._modes = {k: dict(zip(_MODE_KEYS, v, strict=True)) for k, v in modes.items()}
        self._ws = ws

    def transform(
        self, q: np.ndarray, lb: np.ndarray, ub: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The workspace's data :math:`(R^{-T} q,\\ D l,\\ D u)` with the equality row."""
        lb = np.asarray(lb, dtype=float)
        ub = np.asarray(ub, dtype=float)
        q_t = self.T_q @ np.asarray(q, dtype=float)
        l_t = np.append(np.where(lb <= -OSQP_INFTY, -OSQP_INFTY, lb * self.row_scale), 0.0)
        u_t = np.append(np.where(ub >= OSQP_INFTY, OSQP_INFTY, ub * self.row_scale), 0.0)
        return q_t, l_t, u_t

    def scaled_map(
        self, Mq: np.ndarray, Ml: np.ndarray, Mu: np.ndarray, Mx: np.ndarray, one: int
    ) -> np.ndarray:
        """Stacked matrix ``St`` with ``St @ p = [q~; l~; u~; x0~]`` for :meth:`solve_scaled`.

        Parameters
        ----------
        Mq, Ml, Mu, Mx
            Linear maps of a parameter vector ``p`` to ``q``, ``l``, ``u`` and a primal
            start ``x0`` in the original coordinates (``p[one] = 1`` carries constants;
            absent bounds are rows equal to :math:`\\mp` :data:`OSQP_INFTY` there).

        Returns
        -------
        numpy.ndarray
            ``(n + 2 (m + 1) + n, len(p))``; split its product with :meth:`split_scaled`.
        """
        k = Mq.shape[1]
        d = self.row_scale[:, None]
        Lt = np.vstack([Ml * d, np.zeros((1, k))])
        Ut = np.vstack([Mu * d, np.zeros((1, k))])
        for Mt, M, sign in ((Lt, Ml, -1.0), (Ut, Mu, 1.0)):
            absent = sign * M[:, one] >= OSQP_INFTY
            Mt[:-1][absent] = 0.0
            Mt[:-1][absent, one] = sign * OSQP_INFTY
        return np.ascontiguousarray(np.vstack([self.T_q @ Mq, Lt, Ut, self.R @ Mx]))

    def split_scaled(self, vt: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Views ``(q~, l~, u~, x0~)`` of a product of :meth:`scaled_map`'s matrix."""
        n, m1 = self._n, self._m + 1
        return vt[:n], vt[n : n + m1], vt[n + m1 : n + 2 * m1], vt[n + 2 * m1 :]

    def _workspace(self) -> _Workspace:
        """The workspace of :meth:`setup`.

        Raises
        ------
        SettingsError
            Before :meth:`setup` (inside :meth:`solve_scaled` and :meth:`solve` this
            becomes a ``SOLVER_ERROR`` result, as any other failure).
        """
        if self._ws is None:
            raise SettingsError("OSQPBackend has no workspace yet; call setup() before solving")
        return self._ws

    def _set_mode(self, mode: str) -> None:
        if mode != self._mode:
            self._workspace().update_settings(self._modes[mode])
            self._mode = mode

    # ------------------------------------------------------------------ solve
    def _certified(self, info: Any, q_t: np.ndarray) -> bool:
        """OSQP's residuals of its returned solution are within the KKT tolerance."""
        pr, dr = info.prim_res, info.dual_res
        tol = self.settings.exact_tol
        if pr <= tol and dr <= tol:
            return True
        tol *= 1.0 + float(np.max(np.abs(q_t)))
        return bool(pr <= tol and dr <= tol)

    def solve_scaled(
        self,
        q_t: np.ndarray,
        l_t: np.ndarray,
        u_t: np.ndarray,
        cold: bool = False,
        x0_t: np.ndarray | None = None,
        y0_t: np.ndarray | None = None,
    ) -> tuple[QPStatus, int, bool]:
        """Solve with the workspace's data (:meth:`transform` / :meth:`scaled_map`).

        ``cold``: reset rho and start from ``x0_t`` (:math:`R x_0`) and ``y0_t`` (the
        workspace's multipliers, default zero); otherwise OSQP continues from its last
        iterate.  Never raises.

        Returns
        -------
        tuple
            ``(status, ADMM iterations, certified)``; the solution is
            :meth:`solution_scaled` / :meth:`solution`.
        """
        try:
            ws = self._workspace()
            ws.update_data_vec(q_t, l_t, u_t)
            if cold:  # forget the adapted rho and the previous iterate
                ws.update_rho(self.settings.rho)
                ws.warm_start(x0_t, self._y_zero if y0_t is None else y0_t)
            polish = self._polishing
            self._set_mode("fast" if polish else "plain")
            ws.solve()
            info = ws.info
            code, iters = info.status_val, info.iter
            if code == 1 and self._certified(info, q_t):
                return QPStatus.SOLVED, iters, True
            if not polish or (code != 1 and code != 2):
                return _OSQP_STATUS.get(code, QPStatus.SOLVER_ERROR), iters, False
            # stage 2: continue ADMM from the iterate to eps_refine, polish again
            self.refine_count += 1
            self._set_mode("tight")
            try:
                ws.solve()
            finally:
                self._set_mode("fast")
            info = ws.info
            code = info.status_val
            iters += info.iter
            if code == 1 and self._certified(info, q_t):
                return QPStatus.SOLVED, iters, True
            self.uncertified_count += 1
            if code == 1 or code == 2:
                return QPStatus.SOLVED_INACCURATE, iters, False
            return _OSQP_STATUS.get(code, QPStatus.SOLVER_ERROR), iters, False
        except Exception:  # a solver failure must not stop the control loop
            return QPStatus.SOLVER_ERROR, 0, False

    def solution_scaled(self) -> np.ndarray:
        """Primal solution :math:`\\tilde x` of the last solve (a copy)."""
        return self._workspace().solution.x

    def solution(self) -> tuple[np.ndarray, np.ndarray]:
        """Primal and dual solution of the last solve, in the original coordinates."""
        sol = self._workspace().solution
        x = self.R_inv @ np.asarray(sol.x, dtype=float)
        return x, self.row_scale * np.asarray(sol.y, dtype=float)[: self._m]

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
            q_t, l_t, u_t = self.transform(q, lb, ub)
            x0_t = y0_t = None
            if cold:
                x0_t = None if x0 is None else self.R @ np.asarray(x0, dtype=float)
                if y0 is not None:
                    y0_t = np.append(np.asarray(y0, dtype=float) / self.row_scale, 0.0)
            status, iters, certified = self.solve_scaled(q_t, l_t, u_t, cold, x0_t, y0_t)
            x, y = self.solution()
            return QPResult(x, y, status, int(iters), certified)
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

"""OSQP back end of the constrained DMPC: preconditioning, certified two-stage solve.

:class:`OSQPBackend` follows :class:`~pavedesign.dmpc.qp_problem.QPBackend`: set up once
with a :class:`~pavedesign.dmpc.qp_problem.ConstrainedQP`, then each
:meth:`OSQPBackend.solve` takes the step's parameters ``p1`` and needs one product with a
precomputed matrix to produce OSQP's preconditioned data.  The stages and the KKT
certificate are those of :class:`QPSettings`.

The one use of a private attribute of osqp is :func:`_extension_workspace` (the compiled
workspace behind ``osqp.OSQP``, measured 40 us faster per solve); without it, or with
``use_extension=False``, only the public ``osqp.OSQP`` API is called, with the same
iterates bit for bit (``tests/test_constrained.py::test_osqp_paths_agree``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import scipy.sparse as sp

from ..errors import SettingsError
from .qp_problem import OSQP_INFTY, ConstrainedQP, QPSolution, QPStatus

__all__ = ["OSQPBackend", "QPSettings"]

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

    OSQP solves the preconditioned QP of
    :class:`~pavedesign.dmpc.osqp_backend.OSQPBackend` in up to two stages:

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
        Stage-1 ADMM tolerances (default 1e-3 and 3e-3) on the preconditioned problem.
        Measured on the dt = 0.01 s, r_w = 1e-3 design (672 QPs with an active limit, per-QP
        minimum of 5 replays): 1e-3 for both: 25 ADMM iterations median, 31 us, stage 2 on
        4 % of the QPs, every solution certified; 1e-4: 35 iterations, 35 us; 1e-2:
        15 iterations, 24 us median but stage 2 on 12 % (p90 57 us instead of 37 us).
        ``eps_rel`` 3e-3 (the relative part scales with the size of ``q~``, large on
        this plant): 20 iterations median instead of 25, ``OSQPBackend.solve`` 13.0 us
        instead of 14.0 us median on those QPs (3 warm passes), stage 2 on 32 QPs
        instead of 23, every solution still certified and every input the same as a
        cold DAQP solve to 3.3e-12 V; 5e-3 left two QPs uncertified.  The paper's design:
        12.05 us instead of 12.44 us, the same inputs.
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
    adaptive_rho_interval
        ADMM iterations between OSQP's rho updates (default 30; OSQP's own default is 50).
        Measured on the 672 binding QPs of the dt = 0.01 s design's active loop
        (``OSQPBackend.solve`` alone, warm, 3 interleaved passes): 50: 15.3 us median,
        stage 2 on 28 QPs; 30: 14.1 us, stage 2 on 23; every solution certified with both
        and every input the same bit for bit (a certified solution is OSQP's polished
        solution of the same active set); 10, 15, 20, 25, 35 and 40: one or two QPs left
        uncertified (applied ``SOLVED_INACCURATE``).  The paper's design: 13.6 us either
        way, the same inputs.
    polish
        Polishing and the certificate (default on).
    time_limit
        OSQP time limit of each stage in seconds (0: none).
    check_termination
        Check the termination criteria every this many ADMM iterations (default 5; a
        check costs about as much as an iteration on this problem: 1 doubles the time,
        10 changes nothing measurable).
    precondition
        Solve the QP in the preconditioned coordinates of the OSQP back end (default
        on).  Without it the dt = 0.01 s design (condition number of Omega 2.3e4) needs
        150 ADMM iterations median and up to 3000, and ADMM at 1e-7 alone misses the optimum by up
        to 2e-3 V.
    scaling
        OSQP's own Ruiz scaling iterations; ``None``: 0 when preconditioned (nothing left
        to equilibrate; saves 5 us per solve), OSQP's default 10 otherwise.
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


_MODE_KEYS = ("eps_abs", "eps_rel", "polishing")

_FAILED = QPSolution(False, QPStatus.SOLVER_ERROR, None)
#: ``QPStatus.SOLVED`` as a module global: the hot path's read (an attribute of the enum
#: class costs 70 ns, a global 7 ns).
_SOLVED = QPStatus.SOLVED


class _ScaledDuals(QPSolution):
    """A usable :class:`QPSolution` of :class:`OSQPBackend` whose duals are formed when
    first read: ``y = D y~`` from OSQP's ``y~`` (its own copy, taken at the solve).

    The controller reads ``y`` only of uncertified solutions and for ``last_qp``; forming
    it on every solve cost 0.5 us of the binding step.  Still frozen (assigning any field
    raises ``FrozenInstanceError``); ``y`` always reads the same array.
    """

    def __init__(
        self, status: QPStatus, x: np.ndarray, y_t: np.ndarray, d: np.ndarray,
        pr: float, dr: float, certified: bool, iters: int,
    ) -> None:  # fmt: skip
        QPSolution.__init__(self, True, status, x, None, pr, dr, certified, iters)
        dct = self.__dict__  # y is the property below (a data descriptor wins over the dict)
        dct["_y_t"] = y_t
        dct["_d"] = d

    @property
    def y(self) -> np.ndarray:
        """Duals of the rows ``l <= A z <= u`` (original coordinates, OSQP's signs)."""
        dct = self.__dict__
        y = dct.get("_y")
        if y is None:
            d = dct["_d"]
            y = dct["_y"] = dct["_y_t"][: d.size] * d  # the equality row dropped
        return y


class _Workspace(Protocol):
    """The calls :class:`OSQPBackend` makes of an OSQP workspace (compiled or public).

    osqp ships no type information, so ``info`` (``status_val``, ``iter``, ``prim_res``,
    ``dual_res``) and ``solution`` (``x``, ``y``) are OSQP's own result objects, typed
    ``Any`` here.  Both are the same objects across solves, their fields updated by each
    ``solve()`` (OSQP's compiled workspace returns references to its own structs), so
    :class:`OSQPBackend` reads them once at setup.
    """

    @property
    def info(self) -> Any: ...

    @property
    def solution(self) -> Any: ...

    def update_data_vec(self, q: np.ndarray, l: np.ndarray, u: np.ndarray) -> object: ...  # noqa: E741

    def update_rho(self, rho: float) -> object: ...

    def warm_start(self, x: np.ndarray | None, y: np.ndarray | None) -> object: ...

    def update_settings(self, mode: Any) -> object: ...

    def solve(self) -> object: ...


class _PublicWorkspace:
    """The calls of :class:`_Workspace`, made through the public ``osqp.OSQP`` API.

    Used when the compiled workspace is not reachable (another osqp version) or when
    :class:`OSQPBackend` is built with ``use_extension=False``: the same iterates, more
    Python work per call.
    """

    def __init__(self, solver: Any) -> None:  # an osqp.OSQP (osqp ships no types)
        self._s = solver
        self.info: Any = _Fields()
        self.solution: Any = _Fields()

    def update_data_vec(self, q: np.ndarray, l: np.ndarray, u: np.ndarray) -> None:  # noqa: E741
        self._s.update(q=q, l=l, u=u)

    def update_rho(self, rho: float) -> None:
        self._s.update_settings(rho=rho)

    def warm_start(self, x: np.ndarray | None, y: np.ndarray | None) -> None:
        self._s.warm_start(x=x, y=y)

    def update_settings(self, mode: dict[str, Any]) -> None:
        self._s.update_settings(**mode)

    def solve(self) -> None:
        res = self._s.solve(raise_error=False)
        i = res.info
        self.info.__dict__.update(
            status_val=i.status_val, iter=i.iter, prim_res=i.prim_res, dual_res=i.dual_res
        )
        self.solution.__dict__.update(x=res.x, y=res.y)


class _Fields:
    """The fields of OSQP's result that :class:`_PublicWorkspace` copies after each solve
    (one object for all solves, like the compiled workspace's ``info`` and ``solution``)."""


def _extension_workspace(
    solver: Any, modes: dict[str, tuple[float, float, bool]]
) -> tuple[_Workspace, dict[str, Any]] | None:
    """OSQP's compiled workspace behind ``osqp.OSQP`` and one settings object per mode.

    The only place where the package reads a private attribute of a third-party library:
    ``osqp.OSQP._solver`` (osqp >= 1.0), the compiled workspace, whose calls skip the
    Python wrapper's per-call work (measured here: 16 us in ``update()``, 24 us in
    ``solve()``).  Its settings objects are copies of the workspace's own, with
    ``eps_abs``, ``eps_rel`` and ``polishing`` of each mode.  ``None`` when anything is
    missing or refused (another osqp build): the caller then uses
    :class:`_PublicWorkspace`, which gives the same iterates.
    ``tests/test_constrained.py::test_osqp_extension_is_reachable`` fails when an osqp
    release removes it.
    """
    ws = getattr(solver, "_solver", None)
    names = ("update_data_vec", "solve", "update_rho", "warm_start", "update_settings")
    if ws is None or not all(callable(getattr(ws, k, None)) for k in (*names, "get_settings")):
        return None
    try:
        base = ws.get_settings()
        kind = type(base)
        objs = {}
        for mode, vals in modes.items():
            obj = kind()
            for k in kind.__dict__:
                if not k.startswith("_"):
                    setattr(obj, k, getattr(base, k))
            obj.eps_abs, obj.eps_rel, obj.polishing = vals
            objs[mode] = obj
        if ws.update_settings(objs["plain"]) != 0:
            return None
    except Exception:  # an unexpected osqp build: the public API
        return None
    return ws, objs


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
    applied.  Bounds at or beyond :data:`~pavedesign.dmpc.qp.OSQP_INFTY` stay infinite.
    Since ``q``, ``l``, ``u`` are affine in ``p1``, :meth:`setup` folds the
    preconditioning into one matrix: ``St @ p1 = [q~; D l; D u; R z0]`` (``z0`` the cold
    start, :attr:`~pavedesign.dmpc.qp_problem.ConstrainedQP.z_free_map`).

    One row :math:`0 \\le 0^T \\tilde x \\le 0` is appended to the workspace: OSQP treats
    an equality row as active, so polishing always has an active set and never prints
    "no active set detected" (it does, on stdout, for a QP whose ADMM iterate has none).
    The row changes neither the solution nor the other multipliers and is not returned.

    Parameters
    ----------
    settings
        Tolerances and limits (:class:`QPSettings`).
    use_extension
        Call OSQP's compiled workspace directly (:func:`_extension_workspace`).
        ``False``, or an osqp without it, uses only the public ``osqp.OSQP`` API (same
        iterates).

    Attributes
    ----------
    R, R_inv, row_scale
        :math:`R`, :math:`R^{-1}` and the diagonal of :math:`D`.
    refine_count, uncertified_count
        Solves that needed stage 2, and solves whose solution was not certified.
    """

    name = "osqp"

    def __init__(self, settings: QPSettings | None = None, use_extension: bool = True) -> None:
        self.settings = QPSettings() if settings is None else settings
        if not isinstance(self.settings, QPSettings):
            raise SettingsError(f"settings = {settings!r} must be a QPSettings")
        self.use_extension = bool(use_extension)
        self._ws: _Workspace | None = None
        self.refine_count = 0
        self.uncertified_count = 0

    @property
    def extension(self) -> bool:
        """Whether the compiled OSQP workspace is called directly (see ``use_extension``)."""
        return self._ws is not None and not isinstance(self._ws, _PublicWorkspace)

    # ------------------------------------------------------------------ setup
    def setup(self, qp: ConstrainedQP) -> None:
        """Precondition, fold it into the data map, set up the OSQP workspace.

        Raises
        ------
        SettingsError
            If OSQP rejects the problem or the settings.
        """
        import osqp

        P_t, A_t = self._precondition(qp.P, qp.A)
        self._scaled_map(qp)
        n, m1 = self._n, self._m + 1
        p0 = np.zeros(qp.n_param)
        p0[-1] = 1.0  # the constant column: admissible bounds for the setup
        v0 = self._St @ p0
        opts = self._osqp_options()
        solver = osqp.OSQP()
        try:
            solver.setup(
                sp.triu(sp.csc_matrix(P_t), format="csc"),
                v0[:n],
                sp.csc_matrix(A_t),
                v0[n : n + m1],
                v0[n + m1 : n + 2 * m1],
                **opts,
            )
        except Exception as e:
            raise SettingsError(f"OSQP setup failed with settings {opts}: {e!r}") from e
        self._attach_workspace(solver)
        self._mode: str | None = None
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
        self._tol = s.exact_tol
        self._n, self._m = n, m
        return P_t, np.vstack([AR * d[:, None], np.zeros((1, n))])  # + the equality row

    def _scaled_map(self, qp: ConstrainedQP) -> None:
        """``St`` with ``St @ p1 = [q~; l~; u~; x0~]`` and the views of its product."""
        k = qp.n_param
        one = k - 1
        d = self.row_scale[:, None]
        Lt = np.vstack([qp.l_map * d, np.zeros((1, k))])
        Ut = np.vstack([qp.u_map * d, np.zeros((1, k))])
        for Mt, M, sign in ((Lt, qp.l_map, -1.0), (Ut, qp.u_map, 1.0)):
            absent = sign * M[:, one] >= OSQP_INFTY
            Mt[:-1][absent] = 0.0
            Mt[:-1][absent, one] = sign * OSQP_INFTY
        T_q = np.ascontiguousarray(self.R_inv.T)
        self._St = np.ascontiguousarray(np.vstack([T_q @ qp.q_map, Lt, Ut, self.R @ qp.z_free_map]))
        self._St.flags.writeable = False
        self._y_zero = np.zeros(self._m + 1)
        self.use_data_buffer(np.empty(self._St.shape[0]))

    @property
    def data_map(self) -> np.ndarray:
        """The matrix ``St`` of :class:`OSQPBackend` (read-only), with
        ``St @ p1 = [q~; D l; D u; R z0]``: all the data of one solve (after :meth:`setup`).

        For a caller that computes ``St @ p1`` inside a product of its own (the
        controller stacks it under its constraint margins): see :meth:`use_data_buffer`.
        """
        if self._ws is None:
            raise SettingsError("OSQPBackend has no data map yet; call setup() first")
        return self._St

    def use_data_buffer(self, buf: np.ndarray) -> None:
        """Keep ``St @ p1`` in ``buf`` from now on (for :meth:`solve_data`).

        ``buf`` is a writable, C-contiguous float64 vector of ``data_map.shape[0]``
        entries, typically a slice of the caller's own product buffer: the caller writes
        ``data_map @ p1`` into it and calls :meth:`solve_data`, which saves the product
        of :meth:`solve`.  :meth:`solve` writes its product into ``buf`` too.

        Raises
        ------
        SettingsError
            For a buffer of another shape, type or layout.
        """
        nd = self._St.shape[0]
        ok = isinstance(buf, np.ndarray) and buf.shape == (nd,) and buf.dtype == np.float64
        if not (ok and buf.flags.c_contiguous and buf.flags.writeable):
            raise SettingsError(
                f"data buffer {buf!r} must be a writable contiguous float64 vector of {nd} "
                "entries (a slice of the caller's product buffer)"
            )
        self._vt = buf
        n, m1 = self._n, self._m + 1
        self._q_t, self._l_t = buf[:n], buf[n : n + m1]
        self._u_t, self._x0_t = buf[n + m1 : n + 2 * m1], buf[n + 2 * m1 :]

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

    def _attach_workspace(self, solver: Any) -> None:
        """Keep the compiled workspace (one settings object per mode) or the public API."""
        s = self.settings
        modes = {
            "fast": (s.eps_abs, s.eps_rel, True),
            "tight": (s.eps_refine, s.eps_refine, True),
            "plain": (s.eps_refine, s.eps_refine, False),
        }
        ext = _extension_workspace(solver, modes) if self.use_extension else None
        if ext is not None:
            self._ws, self._modes = ext
        else:
            self._ws = _PublicWorkspace(solver)
            self._modes = {k: dict(zip(_MODE_KEYS, v, strict=True)) for k, v in modes.items()}
        self._info, self._sol = self._ws.info, self._ws.solution  # the same on every solve

    def _workspace(self) -> _Workspace:
        """The workspace of :meth:`setup` (:class:`SettingsError` before it)."""
        if self._ws is None:
            raise SettingsError("OSQPBackend has no workspace yet; call setup() before solving")
        return self._ws

    def _set_mode(self, mode: str) -> None:
        if mode != self._mode:
            self._workspace().update_settings(self._modes[mode])
            self._mode = mode

    # ------------------------------------------------------------------ solve
    def _certified(self, pr: float, dr: float) -> bool:
        """OSQP's residuals ``pr``, ``dr`` of its solution are within the KKT tolerance."""
        tol = self.settings.exact_tol
        if pr <= tol and dr <= tol:
            return True
        tol *= 1.0 + float(np.max(np.abs(self._q_t)))
        return bool(pr <= tol and dr <= tol)

    def _refine(self, ws: _Workspace, code: int, iters: int) -> tuple[QPStatus, int, bool, Any]:
        """After an uncertified stage 1 (OSQP status ``code``): stage 2, or the status.

        Returns ``(status, iterations of both stages, certified, OSQP's info)``."""
        if not self.settings.polish or (code != 1 and code != 2):
            return _OSQP_STATUS.get(code, QPStatus.SOLVER_ERROR), iters, False, self._info
        # stage 2: continue ADMM from the iterate to eps_refine, polish again
        self.refine_count += 1
        self._set_mode("tight")
        try:
            ws.solve()
        finally:
            self._set_mode("fast")
        info = self._info
        code = info.status_val
        iters += info.iter
        if code == 1 and self._certified(info.prim_res, info.dual_res):
            return QPStatus.SOLVED, iters, True, info
        self.uncertified_count += 1
        if code == 1 or code == 2:
            return QPStatus.SOLVED_INACCURATE, iters, False, info
        return _OSQP_STATUS.get(code, QPStatus.SOLVER_ERROR), iters, False, info

    def solve(self, p1: np.ndarray, *, cold: bool = False) -> QPSolution:
        """Solve the step with parameters ``p1`` (see :class:`OSQPBackend`); never raises.

        ``cold``: reset rho and start from :math:`R z^\\circ` with zero multipliers;
        otherwise OSQP continues from its last iterate.  ``x``, ``y`` are in the original
        coordinates; the residuals are OSQP's, of the preconditioned QP.
        """
        try:
            self._St.dot(p1, out=self._vt)
        except Exception:  # no setup() yet, or a p1 of another size
            return _FAILED
        return self.solve_data(cold=cold)

    def solve_data(self, *, cold: bool = False) -> QPSolution:
        """:meth:`solve` with ``data_map @ p1`` already in the buffer of
        :meth:`use_data_buffer` (the same solution bit for bit); never raises."""
        try:
            ws = self._ws
            if ws is None:
                return _FAILED  # no setup() yet
            ws.update_data_vec(self._q_t, self._l_t, self._u_t)
            if cold:  # forget the adapted rho and the previous iterate
                ws.update_rho(self.settings.rho)
                ws.warm_start(self._x0_t, self._y_zero)
            ws.solve()  # stage 1 (the mode is "fast", or "plain" without polishing)
            info = self._info
            code, iters, pr, dr = info.status_val, info.iter, info.prim_res, info.dual_res
            tol = self._tol  # the first test of _certified, inline: the usual case
            if code == 1 and ((pr <= tol and dr <= tol) or self._certified(pr, dr)):
                status, certified = _SOLVED, True
            else:
                status, iters, certified, info = self._refine(ws, code, iters)
                pr, dr = info.prim_res, info.dual_res
                if not status.usable:
                    return QPSolution(False, status, None, iterations=iters)
            sol = self._sol
            x = self.R_inv.dot(sol.x)
            out = _ScaledDuals(status, x, sol.y, self.row_scale, pr, dr, certified, iters)
            if not certified and not math.isfinite(x.dot(x) + out.y.dot(out.y)):
                return QPSolution(False, QPStatus.SOLVER_ERROR, None, iterations=iters)
            return out
        except Exception:  # a solver failure must not stop the control loop
            return _FAILED

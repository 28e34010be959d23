"""Constrained Laguerre DMPC: the QP in the coefficients solved every sample.

The paper's controller (Eq. 39) is unconstrained, but the valve accepts only 0-24 V.
Following Wang (2009), Section 3.6, each sample solves

.. math::
    \\min_{\\eta, s}\\ \\tfrac12\\eta^T\\Omega\\eta + \\eta^T\\Psi x(k)
    + \\rho\\, s + \\tfrac12 w_s s^2

subject to, for :math:`i = 0 \\dots N_w - 1` (the constraint window),

.. math::
    u_{min} \\le u(k-1) + \\sum_{j=0}^{i} L(j)^T\\eta \\le u_{max}, \\qquad
    \\Delta u_{min} \\le L(i)^T\\eta \\le \\Delta u_{max} \\ \\text{(optional)},

and, optionally, the output (load) limit as a *soft* constraint for
:math:`m = 1 \\dots N_y`,

.. math::
    y_{min} - s \\le r(k) + h_m x(k) + g_m \\eta \\le y_{max} + s, \\qquad s \\ge 0,

with :math:`x(k) = [x_m(k) - x_m(k-1);\\ y(k) - r(k)]` and :math:`g_m, h_m` of
:meth:`~pavedesign.dmpc.design.DMPCDesign.prediction_matrices`.  The linear penalty
:math:`\\rho s` is exact: when the hard problem is feasible and :math:`\\rho` exceeds
the sum of its output multipliers, the optimum has :math:`s = 0`.  The applied input is
:math:`u(k) = u(k-1) + L(0)^T\\eta^*`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..checks import (
    MeasurementGuard,
    SignalLimits,
    check_limit_vector,
    check_positive,
    check_positive_int,
    check_valve_limits,
)
from ..errors import SettingsError
from ..loop import Measurement
from .design import DMPCDesign
from .qp import (
    OSQP_INFTY,
    OSQPBackend,
    QPBackend,
    QPResult,
    QPSettings,
    QPStatus,
    make_backend,
)

__all__ = ["INPUT_LIMIT", "ConstrainedDMPC", "QPRecord"]

INPUT_LIMIT = 1e100
"""Largest magnitude of a measured state component, of ``y - r`` and of ``r`` that
:meth:`ConstrainedDMPC.step` accepts: a sample with NaN, inf or a component beyond
+-1e100 is a bad sample (the previous input is held, status ``NON_FINITE_INPUT``).
Physical values are many orders below it (the largest state, the pressure, is about
1e7 Pa); it keeps every QP data value (``q``, ``l``, ``u``, a bounded linear map of the
sample) many orders below overflow, so no solver's arithmetic overflows.  Issue 20: a
measurement of about 1e265 overflowed the QP data of the generated C step, whose dense
active set then wrote out of bounds.  The generated C (``PAVE_CDMPC_INPUT_LIMIT``) is
given this value by :mod:`pavedesign.codegen.cdmpc`: the one rule of both."""

_INF = OSQP_INFTY  # absent bounds are +-1e30, OSQP's infinity (no inf arithmetic)
_FROM_BACKEND = object()  # QPRecord marker: the solution is read from the back end on demand


@dataclass(frozen=True)
class QPRecord:
    """The last step's QP data and solution (for audits and KKT checks).

    Attributes
    ----------
    q, lb, ub
        Linear cost and lower/upper bounds of the QP at that step (``P``, ``A`` are fixed:
        :attr:`ConstrainedDMPC.P`, :attr:`ConstrainedDMPC.A`).
    z, y
        Primal solution ``[eta; s]`` and duals (OSQP sign convention), or ``None``
        when no solution was available.
    status
        :class:`~pavedesign.dmpc.qp.QPStatus`.
    iterations
        Solver iterations (0 when the QP was skipped).
    skipped
        The unconstrained optimum satisfied every constraint, so it *is* the QP's
        optimum (zero multipliers) and the solver was not called.
    certified
        The solution carries a KKT certificate: a skipped step (the unconstrained optimum
        is admissible, so the multipliers are zero), or an OSQP solution whose residuals
        passed the check of :class:`~pavedesign.dmpc.qp.QPSettings`.  ``False`` for
        uncertified ADMM solutions and for other back ends (not checked).
    """

    q: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    z: np.ndarray | None
    y: np.ndarray | None
    status: QPStatus
    iterations: int
    skipped: bool
    certified: bool = False


def _check_design(design: object) -> None:
    """Raise unless ``design`` is a DMPCDesign with ``dt`` and positive input weights."""
    if not isinstance(design, DMPCDesign):
        raise SettingsError(f"design must be a DMPCDesign from design_dmpc(), got {design!r}")
    if design.dt is None:
        raise SettingsError("design.dt is None; pass dt= to design_dmpc or use design_for_plant")
    for i, rw in enumerate(design.r_w_i):
        check_positive(f"design r_w[{i}]", rw, what="Omega must be positive definite")


class ConstrainedDMPC:
    """Laguerre DMPC with input, rate and soft output constraints, one QP per sample.

    Parameters
    ----------
    design
        A :class:`~pavedesign.dmpc.design.DMPCDesign` with ``dt``.
    u_min, u_max
        Valve range (V), scalars or one per input; ``u_min < u_max``.
    window
        Constraint window :math:`N_w` (samples, >= 1; default 10 = 1 s at 0.1 s): the
        input (and rate) limits are imposed on :math:`u(k), \\dots, u(k+N_w-1)`.  The
        first row is the applied input itself, so :math:`u(k)` is always constrained;
        the later rows keep the predicted trajectory admissible while the Laguerre
        increments decay (with a = 0.5 they are below 1 % after about 10 samples).
    du_min, du_max
        Optional limits on :math:`\\Delta u` per sample (V), with
        ``du_min <= 0 <= du_max`` so that holding the input is always allowed.
    y_min, y_max
        Optional output (load) limits, soft, over :math:`m = 1 \\dots N_y`.
    y_window
        :math:`N_y` (default ``window``).
    output_penalty
        Exact-penalty weight :math:`\\rho` of the slack (> 0; default 1e4, well above
        the multipliers of this plant's output rows, which are of order 1-100).
    slack_weight
        Quadratic weight :math:`w_s` of the slack (> 0, default 1; keeps ``P`` positive
        definite for dual active-set solvers such as DAQP).
    backend
        ``"osqp"`` (default, persistent workspace), ``"qpsolvers:<solver>"`` or an
        object following :class:`~pavedesign.dmpc.qp.QPBackend`.
    settings
        :class:`~pavedesign.dmpc.qp.QPSettings` for OSQP (tolerances, the two-stage
        solve and its KKT certificate, preconditioning).
    skip_inactive
        When the unconstrained optimum :math:`\\eta^* = -\\Omega^{-1}\\Psi x(k)` satisfies
        every constraint it is the QP's optimum; return it without calling the solver
        (status ``SOLVED``, ``qp_skipped = 1``).  ``False`` always calls the solver.
    fallback
        What to apply when the solver fails (any status but ``SOLVED`` /
        ``SOLVED_INACCURATE``): ``"unconstrained"`` (default) the unconstrained law with
        the rate limits, clamped to the valve range; ``"hold"`` the previous input.
        NaN/inf in the measurement or reference, or a component beyond
        :data:`INPUT_LIMIT` (1e100) in magnitude, always holds the previous input.
    limits
        Plausible range of the measured output and reachable references
        (:meth:`pavedesign.plant.Plant.signal_limits`, one output only): an implausible
        ``y`` is a bad sample (held like NaN, status ``NON_FINITE_INPUT``), the reference
        is clipped to the reachable range.  ``None``: only non-finite samples are bad.
    observer
        An observer of this design (:func:`pavedesign.estimation.design_kalman`): output
        feedback, ``step(y_meas, r)`` (:meth:`step_output`).  Each sample the observer
        corrects its prediction with the measured signals (skipped for a NaN or
        implausible sample), the QP runs on the estimate
        :math:`[\\Delta\\hat x_m; M\\hat z - r]`, and the observer predicts with the
        increment applied.  ``None`` (default): full-state feedback.

    Attributes
    ----------
    dt, name, feedback
        Sampling time (s), ``"dmpc_constrained"`` (``"dmpc_constrained_observer"`` with
        an observer), ``"state"`` (``"output"`` with an observer).
    measured
        The observer's signal names (``None`` without one).
    P, A
        Fixed QP matrices (dense): ``P = blockdiag(Omega, w_s)``, rows of ``A``: input
        window, rate window, output rows, slack.
    status
        :class:`~pavedesign.dmpc.qp.QPStatus` of the last step.
    last_qp
        :class:`QPRecord` of the last step.
    clamp_count, fallback_count, step_count
        How often the final clamp changed the input, the fallback was used, and steps.

    Notes
    -----
    Guarantees: :meth:`step` never raises and returns a finite input inside
    ``[u_min, u_max]`` (a final clamp after the QP, counted in ``clamp_count``).  On a
    fallback or a non-finite input the warm start is discarded, and the next QP starts
    cold (primal from the unconstrained optimum, zero duals, OSQP's ``rho`` reset), so
    the first clean step after a fault equals the step of a fresh controller reset at
    the same ``x_m(k-1)``, ``u(k-1)``.  A bad input (NaN, inf or beyond
    :data:`INPUT_LIMIT`) keeps the last valid ``x_m(k-1)``.  Between active steps OSQP
    keeps its own last iterate as the warm start (including across samples where the
    solver was skipped).

    Hot path with the built-in :class:`~pavedesign.dmpc.qp.OSQPBackend`: one product
    with a precomputed stacked matrix gives ``q``, all constraint margins, ``l``, ``u``,
    the unconstrained increment and optimum (the skip test); only on an active sample a
    second product gives the back end's preconditioned ``q~, D l, D u`` (and the cold
    start ``R [eta*; 0]``), which go straight into the OSQP workspace, and the input is
    :math:`u(k-1) + L(0)^T R^{-1}\\tilde x`; ``last_qp`` maps the solution back on
    demand.  Other back ends get ``q``, ``l``, ``u`` in the original coordinates.
    """

    name = "dmpc_constrained"
    feedback = "state"

    def __init__(
        self,
        design: DMPCDesign,
        u_min: float | np.ndarray = 0.0,
        u_max: float | np.ndarray = 24.0,
        *,
        window: int = 10,
        du_min: float | np.ndarray | None = None,
        du_max: float | np.ndarray | None = None,
        y_min: float | np.ndarray | None = None,
        y_max: float | np.ndarray | None = None,
        y_window: int | None = None,
        output_penalty: float = 1e4,
        slack_weight: float = 1.0,
        backend: str | QPBackend = "osqp",
        settings: QPSettings | None = None,
        skip_inactive: bool = True,
        fallback: str = "unconstrained",
        limits: SignalLimits | None = None,
        observer: object | None = None,
    ) -> None:
        _check_design(design)
        if observer is not None and getattr(observer, "design", None) is not design:
            raise SettingsError(
                f"observer = {observer!r} was not designed for this design; pass "
                "design_kalman(plant, design) of the same DMPCDesign"
            )
        self.observer = observer
        self.measured: tuple[str, ...] | None = None
        self._obs = None
        if observer is not None:
            self.name = "dmpc_constrained_observer"
            self.feedback = "output"
            self.measured = tuple(observer.measured)  # type: ignore[attr-defined]
            self._obs = observer.runtime()  # type: ignore[attr-defined]
            self._Mrow = np.asarray(observer.M)[0]  # type: ignore[attr-defined]
            self._i_guard = (
                self.measured.index(design.output_name)
                if design.output_name in self.measured
                else None
            )
            self.step = self.step_output  # type: ignore[method-assign, assignment]
        m, q, n, ne, Nt = design.n_u, design.n_y, design.n_x, design.n_e, design.N_total
        self._set_limits(m, q, u_min, u_max, window, y_window, du_min, du_max, y_min, y_max)
        for name, val in (("output_penalty", output_penalty), ("slack_weight", slack_weight)):
            check_positive(name, val)
        if fallback not in ("unconstrained", "hold"):
            raise SettingsError(f"fallback = {fallback!r}; use 'unconstrained' or 'hold'")
        self.fallback = fallback
        self.skip_inactive = bool(skip_inactive)
        self.design = design
        self.dt = float(design.dt)  # type: ignore[arg-type]  # checked by _check_design
        if limits is not None and q != 1:
            raise SettingsError(
                f"limits describe one measured output; this design has {q} outputs "
                "(pass limits=None)"
            )
        self.guard = MeasurementGuard(limits, self.dt)
        self.output_penalty = float(output_penalty)
        self._m, self._q, self._n, self._ne, self._Nt = m, q, n, ne, Nt
        has_y = y_min is not None or y_max is not None
        self._soft = has_y
        self._nz = Nt + (1 if has_y else 0)
        rows = self._constraint_rows(
            du_min is not None or du_max is not None, y_min is not None, y_max is not None
        )
        self._set_hessian(slack_weight)
        maps = self._build_stacked_map(*rows)
        self._setup_backend(backend, settings, *maps)
        # index of du* (first input) in v, of the parameters in p
        self._i_du = Nt + 4 * self._nc
        self._ie, self._iu, self._ir = n, ne, ne + m
        self._xshape = (n,)
        self._du_lo0, self._du_hi0 = float(self.du_min[0]), float(self.du_max[0])
        self.clamp_count = 0
        self.fallback_count = 0
        self.step_count = 0
        self.reset()

    # ------------------------------------------------------------------ construction
    def _set_limits(
        self,
        m: int,
        q: int,
        u_min: float | np.ndarray,
        u_max: float | np.ndarray,
        window: int,
        y_window: int | None,
        du_min: float | np.ndarray | None,
        du_max: float | np.ndarray | None,
        y_min: float | np.ndarray | None,
        y_max: float | np.ndarray | None,
    ) -> None:
        """Check and store the valve, rate and output limits and the two windows."""
        lo = np.broadcast_to(np.asarray(u_min, float), (m,)).copy()
        hi = np.broadcast_to(np.asarray(u_max, float), (m,)).copy()
        for i in range(m):
            check_valve_limits(lo[i], hi[i])
        self.u_min, self.u_max = lo, hi
        self._ulo, self._uhi = float(lo[0]), float(hi[0])
        self.window = check_positive_int("window", window, what="samples")
        self.y_window = self.window
        if y_window is not None:
            self.y_window = check_positive_int("y_window", y_window, what="samples")
        du_lo = check_limit_vector("du_min", du_min, m, -math.inf)
        du_hi = check_limit_vector("du_max", du_max, m, math.inf)
        if np.any(du_lo > 0) or np.any(du_hi < 0):
            raise SettingsError(
                f"du_min = {du_min!r}, du_max = {du_max!r}: need du_min <= 0 <= du_max so "
                "that holding the input is always admissible"
            )
        self.du_min, self.du_max = du_lo, du_hi
        y_lo = check_limit_vector("y_min", y_min, q, -math.inf)
        y_hi = check_limit_vector("y_max", y_max, q, math.inf)
        if np.any(y_lo >= y_hi):
            raise SettingsError(f"y_min = {y_min!r} must be < y_max = {y_max!r}")
        self._y_lo, self._y_hi = y_lo, y_hi

    def _constraint_rows(
        self, has_du: bool, has_y_min: bool, has_y_max: bool
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Set ``A`` (input, rate, output and slack rows); return their parameter maps."""
        design, m, q, ne, Nt, nz = self.design, self._m, self._q, self._ne, self._Nt, self._nz
        has_y = self._soft
        w = self.window
        Lm = design.laguerre_matrices(max(w, 1))  # (w, m, Nt)
        np_ = ne + m + q  # parameter vector p = [x_e; u_prev; r]
        ix, iu, ir = slice(0, ne), slice(ne, ne + m), slice(ne + m, np_)
        A_rows: list[np.ndarray] = []
        Lp_rows: list[np.ndarray] = []
        Up_rows: list[np.ndarray] = []
        l0: list[np.ndarray] = []
        u0: list[np.ndarray] = []

        def block(Aeta, slack, l_const, u_const, Lp=None, Up=None):
            r = Aeta.shape[0]
            Ab = np.zeros((r, nz))
            Ab[:, :Nt] = Aeta
            if has_y:
                Ab[:, Nt] = slack
            A_rows.append(Ab)
            l0.append(l_const)
            u0.append(u_const)
            Lp_rows.append(np.zeros((r, np_)) if Lp is None else Lp)
            Up_rows.append(np.zeros((r, np_)) if Up is None else Up)

        # input window: u_min - u_prev <= cumsum(L^T) eta <= u_max - u_prev
        Ccum = np.cumsum(Lm, axis=0).reshape(w * m, Nt)
        P_u = np.zeros((w * m, np_))
        P_u[:, iu] = -np.tile(np.eye(m), (w, 1))
        block(Ccum, 0.0, np.tile(self.u_min, w), np.tile(self.u_max, w), P_u, P_u)
        if has_du:
            block(Lm.reshape(w * m, Nt), 0.0, np.tile(self.du_min, w), np.tile(self.du_max, w))
        if has_y:
            G, H = design.prediction_matrices(self.y_window)
            Gf = G.reshape(-1, Nt)
            Hf = H.reshape(-1, ne)
            P_y = np.zeros((Gf.shape[0], np_))
            P_y[:, ix] = -Hf
            P_y[:, ir] = -np.tile(np.eye(q), (self.y_window, 1))
            inf = np.full(Gf.shape[0], _INF)
            if has_y_max:
                block(Gf, -1.0, -inf, np.tile(self._y_hi, self.y_window), None, P_y)
            if has_y_min:
                block(Gf, 1.0, np.tile(self._y_lo, self.y_window), inf, P_y, None)
            sl = np.zeros((1, Nt))
            block(sl, 1.0, np.zeros(1), np.full(1, _INF))
        self.A = np.vstack(A_rows)
        self._nc = self.A.shape[0]
        return np.vstack(Lp_rows), np.vstack(Up_rows), np.concatenate(l0), np.concatenate(u0)

    def _set_hessian(self, slack_weight: float) -> None:
        """Set ``P = blockdiag(Omega, w_s)`` (the slack entry only with output limits)."""
        Nt, nz = self._Nt, self._nz
        self.P = np.zeros((nz, nz))
        self.P[:Nt, :Nt] = self.design.Omega
        if self._soft:
            self.P[Nt, Nt] = float(slack_weight)

    def _build_stacked_map(
        self, Lp: np.ndarray, Up: np.ndarray, l0v: np.ndarray, u0v: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
        """Build the step's one stacked affine map ``v = S p1`` and its views; return its parts."""
        # One stacked map v = S p1 with p1 = [x_e; u_prev; r; 1]:
        #   v = [q_eta; margins = [c* - l; u - c*]; l; u; du*; eta*]
        # c* are the constraint values at the unconstrained optimum eta* = -K_eta x_e
        # (slack 0): eta* is the QP's optimum iff min(margins) >= 0.
        design, m, q, n, ne, Nt, nc = (
            self.design,
            self._m,
            self._q,
            self._n,
            self._ne,
            self._Nt,
            self._nc,
        )
        np_ = ne + m + q
        ix = slice(0, ne)
        K_eta = np.asarray(design.K_eta)
        np1 = np_ + 1
        ione = np_
        Cstar = np.zeros((nc, np1))
        Cstar[:, ix] = -self.A[:, :Nt] @ K_eta
        Lfull = np.zeros((nc, np1))
        Lfull[:, :np_] = Lp
        Lfull[:, ione] = np.clip(l0v, -_INF, _INF)
        Ufull = np.zeros((nc, np1))
        Ufull[:, :np_] = Up
        Ufull[:, ione] = np.clip(u0v, -_INF, _INF)
        Qp = np.zeros((Nt, np1))
        Qp[:, ix] = design.Psi
        Kp = np.zeros((m, np1))
        Kp[:, ix] = -np.asarray(design.K)
        Ep = np.zeros((Nt, np1))
        Ep[:, ix] = -K_eta
        self._S = np.ascontiguousarray(
            np.vstack([Qp, Cstar - Lfull, Ufull - Cstar, Lfull, Ufull, Kp, Ep])
        )
        v = np.empty(self._S.shape[0])
        self._v = v
        o = 0
        views = {}
        for key, size in (("q", Nt), ("mg", 2 * nc), ("l", nc), ("u", nc), ("du", m), ("eta", Nt)):
            views[key] = v[o : o + size]
            o += size
        self._vq, self._vmg, self._vl, self._vu = views["q"], views["mg"], views["l"], views["u"]
        self._vdu, self._veta = views["du"], views["eta"]
        self._p = np.zeros(np1)
        self._p[ione] = 1.0
        self._p_dx = self._p[:n]
        self._p_e = self._p[n:ne]
        self._p_u = self._p[ne : ne + m]
        self._p_r = self._p[ne + m : np_]
        self._qfull = np.zeros(self._nz)
        if self._soft:
            self._qfull[Nt] = self.output_penalty
        self._L0T = np.ascontiguousarray(np.asarray(design.L0_matrix).T)  # (m, Nt)
        self._siso = m == 1 and q == 1
        return Qp, Lfull, Ufull, Ep, ione

    def _setup_backend(
        self,
        backend: str | QPBackend,
        settings: QPSettings | None,
        Qp: np.ndarray,
        Lfull: np.ndarray,
        Ufull: np.ndarray,
        Ep: np.ndarray,
        ione: int,
    ) -> None:
        """Set up the back end's workspace and, for OSQP, the preconditioned fast-path map."""
        Nt, nz, has_y = self._Nt, self._nz, self._soft
        self.backend = make_backend(backend, settings)
        np.dot(self._S, self._p, out=self._v)
        self._qfull[:Nt] = self._vq
        self.backend.setup(self.P, self.A, self._qfull, self._vl.copy(), self._vu.copy())

        # OSQP fast path: a second stacked map gives the workspace's preconditioned data
        #   vt = St p1 = [q~ = R^-T q; D l; D u; x0~ = R [eta*; 0]]   (OSQPBackend.scaled_map)
        # and u(k) = u(k-1) + W x~ with W = L(0)^T R^-1: no QPResult, no back-mapping.
        be = self.backend
        self._osqp: OSQPBackend | None = None  # the back end of the fast path, if it has one
        if isinstance(be, OSQPBackend) and getattr(be, "_ws", None) is not None:
            self._osqp = be
            np1 = Qp.shape[1]
            Qfull = np.zeros((nz, np1))
            Qfull[:Nt] = Qp
            if has_y:
                Qfull[Nt, ione] = self.output_penalty
            X0 = np.zeros((nz, np1))
            X0[:Nt] = Ep
            self._St = be.scaled_map(Qfull, Lfull, Ufull, X0, ione)
            self._vt = np.empty(self._St.shape[0])
            self._vtq, self._vtl, self._vtu, self._vtx = be.split_scaled(self._vt)
            R_inv = be.R_inv
            self._W = np.ascontiguousarray(self._L0T @ R_inv[:Nt, :])  # (m, nz)
            self._w0 = self._W[0].copy()
            self._slack_row = R_inv[Nt].copy() if has_y else None

    # ------------------------------------------------------------------ protocol
    def reset(self, measurement: Measurement | None = None, u0: float | np.ndarray = 0.0) -> None:
        """Start a run: ``x_m(k-1) := measurement.x``, ``u(k-1) := u0``; cold start.

        Parameters
        ----------
        measurement
            Measurement at the start (``None``: the first step takes
            :math:`\\Delta x_m = 0`).
        u0
            Input the plant was held at (V), inside ``[u_min, u_max]``.

        Raises
        ------
        SettingsError
            For a wrong size, a non-finite value, or ``u0`` outside the valve range.
        """
        u = np.array(u0, dtype=float).ravel()
        if u.size == 1:
            u = np.full(self._m, u[0])
        if u.size != self._m or not np.all(np.isfinite(u)):
            raise SettingsError(f"u0 = {u0!r} must be {self._m} finite value(s) (V)")
        if np.any(u < self.u_min - 1e-9) or np.any(u > self.u_max + 1e-9):
            raise SettingsError(
                f"u0 = {u0!r} lies outside [u_min, u_max] = [{self.u_min}, {self.u_max}] V; "
                "the valve cannot have been held there"
            )
        self._u_prev = np.clip(u, self.u_min, self.u_max)
        self._u0 = float(self._u_prev[0])
        if measurement is None or self.observer is not None:
            self._x_prev = None
        else:
            x = np.array(measurement.x, dtype=float).ravel()
            if x.size != self._n or not np.all(np.isfinite(x)):
                raise SettingsError(
                    f"measurement.x must be {self._n} finite values, got {measurement.x!r}"
                )
            self._x_prev = x
        self.guard.reset(None)  # as the C init, which takes no y0
        if self._obs is not None:
            z0 = self.observer.initial_signals(measurement)  # type: ignore[union-attr]
            self._obs.reset(z0)
            self._x_prev = None
        self._cold = True  # next QP: primal eta*, zero duals, rho reset
        self._last_z: np.ndarray | None = None
        self.status = QPStatus.NOT_RUN
        self._rec: tuple | None = None
        self._tele_vals = (QPStatus.NOT_RUN, 0, False, False, False, 0.0, float(u[0]), 0.0, False)

    def _finish(
        self, u: float | np.ndarray, status: QPStatus, iters: int, skipped: bool, fb: bool,
        u_unc: float, slack: float, certified: bool,
    ) -> float | np.ndarray:  # fmt: skip
        if self._m == 1:
            u0 = float(u[0]) if isinstance(u, np.ndarray) else float(u)
            lo, hi = self._ulo, self._uhi
            uc0 = lo if u0 < lo else (hi if u0 > hi else u0)
            if not math.isfinite(uc0):  # cannot happen with finite data; be safe
                uc0, fb = self._u0, True
            clamp = uc0 != u0
            du = uc0 - self._u0
            self._u0 = uc0
            if not self._siso:
                self._u_prev = np.array([uc0])
            out: float | np.ndarray = uc0
        else:
            uc = np.minimum(np.maximum(u, self.u_min), self.u_max)
            if not np.all(np.isfinite(uc)):
                uc, fb = self._u_prev.copy(), True
            clamp = bool(np.any(uc != u))
            du = float(uc[0] - self._u_prev[0])
            self._u_prev = uc
            self._u0 = float(uc[0])
            out = uc.copy()
        self.clamp_count += clamp
        self.fallback_count += fb
        self.step_count += 1
        self.status = status
        self._tele_vals = (status, iters, skipped, clamp, fb, du, u_unc, slack, certified)
        return out

    def _fallback_u(self) -> float | np.ndarray:
        """The fallback input (before the final clamp): hold, or the rate-limited law."""
        if self._m == 1:
            if self.fallback == "hold":
                return self._u0
            du = float(self._v[self._i_du])
            lo, hi = self._du_lo0, self._du_hi0
            return self._u0 + (lo if du < lo else (hi if du > hi else du))
        if self.fallback == "hold":
            return self._u_prev.copy()
        du = np.minimum(np.maximum(self._vdu, self.du_min), self.du_max)
        return self._u_prev + du

    def step(
        self, x_m: np.ndarray, y: float | np.ndarray, r: float | np.ndarray
    ) -> float | np.ndarray:
        """One sample: build the QP from the measurement, solve, apply; never raises.

        Parameters
        ----------
        x_m
            Measured plant state ``(n,)``.
        y
            Measured output.
        r
            Reference (held over the horizon).

        Returns
        -------
        float or numpy.ndarray
            :math:`u(k)` inside ``[u_min, u_max]``.
        """
        isfinite = math.isfinite
        lim = INPUT_LIMIT
        siso = self._siso
        try:
            x = np.asarray(x_m, dtype=float)
            if x.shape != self._xshape:
                x = x.reshape(self._n)
            if siso and self._obs is not None:  # checked by step_output
                rf = float(r)
                ef = float(y) - rf
                xl = x.tolist()
                ok = abs(ef) <= lim and abs(rf) <= lim and all(map(isfinite, xl))
                ok = ok and max(map(abs, xl)) <= lim
            elif siso:  # the one plausibility check (issue 20), then the overflow guard
                rf = self.guard.reference(float(r))
                ef = self.guard.measurement(float(y)) - rf
                xl = x.tolist()
                # abs(v) <= lim is False for NaN; max(map(abs)) only after all finite
                ok = abs(ef) <= lim and abs(rf) <= lim and all(map(isfinite, xl))
                ok = ok and max(map(abs, xl)) <= lim
            else:
                rv = np.asarray(r, dtype=float).reshape(self._q)
                ev = np.asarray(y, dtype=float).reshape(self._q) - rv
                ok = bool((np.abs(ev) <= lim).all() and (np.abs(rv) <= lim).all()) and bool(
                    (np.abs(x) <= lim).all()
                )
        except (TypeError, ValueError, OverflowError):
            ok = False
        if not ok:
            self._cold = True
            self._rec = None
            u_hold = self._u0 if siso else self._u_prev.copy()
            return self._finish(
                u_hold, QPStatus.NON_FINITE_INPUT, 0, False, True, self._u0, 0.0, False
            )
        p, v = self._p, self._v
        if siso:
            p[self._ie] = ef
            p[self._ir] = rf
            p[self._iu] = self._u0
        else:
            self._p_e[:] = ev
            self._p_r[:] = rv
            self._p_u[:] = self._u_prev
        if self._x_prev is None:
            self._p_dx[:] = 0.0
        else:
            np.subtract(x, self._x_prev, out=self._p_dx)
        self._S.dot(p, out=v)
        self._x_prev = x.copy()
        mg = self._vmg
        feasible = mg[mg.argmin()] >= 0.0  # argmin + index: faster than min() here
        u_unc0 = self._u0 + float(v[self._i_du])
        if feasible and self.skip_inactive:
            self._rec = (v.copy(), None, None, QPStatus.SOLVED, 0, True, True)
            u_unc = u_unc0 if siso else self._u_prev + self._vdu
            return self._finish(u_unc, QPStatus.SOLVED, 0, True, False, u_unc0, 0.0, True)
        if self._osqp is not None:
            return self._step_osqp(self._osqp, u_unc0)
        return self._step_backend(u_unc0)

    def _step_osqp(self, be: OSQPBackend, u_unc0: float) -> float | np.ndarray:
        """The QP with the built-in OSQP back end ``be``, on the preconditioned data."""
        self._St.dot(self._p, out=self._vt)
        cold = self._cold
        status, iters, certified = be.solve_scaled(
            self._vtq, self._vtl, self._vtu, cold, self._vtx if cold else None
        )
        good = False
        if status.usable:
            try:
                xt = be.solution_scaled()
                if self._siso:
                    du = float(self._w0.dot(xt))
                    good = math.isfinite(du)
                else:
                    du = self._W.dot(xt)
                    good = bool(np.isfinite(du).all())
                if good and not certified:  # no KKT certificate: check the whole solution
                    z, yd = be.solution()
                    good = math.isfinite(float(z @ z) + float(yd @ yd))
            except Exception:
                good = False
            if not good:
                status = QPStatus.SOLVER_ERROR
        certified = certified and good
        self._rec = (self._v.copy(), _FROM_BACKEND, None, status, iters, False, certified)
        if good:
            self._cold = False
            # the slack row exists exactly when the output limits are soft (self._soft)
            slack = float(self._slack_row.dot(xt)) if self._slack_row is not None else 0.0
            u_new = self._u0 + du if self._siso else self._u_prev + du
            return self._finish(u_new, status, iters, False, False, u_unc0, slack, certified)
        self._cold = True
        return self._finish(self._fallback_u(), status, iters, False, True, u_unc0, 0.0, False)

    def _step_backend(self, u_unc0: float) -> float | np.ndarray:
        """The QP with any :class:`~pavedesign.dmpc.qp.QPBackend` (original coordinates)."""
        v = self._v
        Nt = self._Nt
        qv = self._qfull
        qv[:Nt] = self._vq
        cold = self._cold
        x0: np.ndarray | None
        y0: np.ndarray | None
        if cold:
            x0 = np.zeros(self._nz)
            x0[:Nt] = self._veta
            y0 = np.zeros(self._nc)
        else:
            x0, y0 = self._last_z, None
        try:
            res = self.backend.solve(qv, self._vl, self._vu, x0, y0, cold)
        except Exception:  # a foreign back end must not stop the loop
            res = None
        if isinstance(res, QPResult) and isinstance(res.status, QPStatus):
            status, z, yd, iters = res.status, res.x, res.y, res.iterations
            certified = res.certified is True
        else:  # a foreign back end broke the protocol
            status, z, yd, iters, certified = QPStatus.SOLVER_ERROR, None, None, 0, False
        good = False
        if status.usable:
            try:
                z = np.asarray(z, dtype=float).reshape(self._nz)
                yd = np.asarray(yd, dtype=float).reshape(self._nc)
                good = math.isfinite(float(z @ z) + float(yd @ yd))
            except (TypeError, ValueError, AttributeError):
                good = False
            if not good:
                status = QPStatus.SOLVER_ERROR
        try:
            iters = int(iters)
        except (TypeError, ValueError):
            iters = 0
        if not good:
            certified = False
        self._rec = (v.copy(), z, yd, status, iters, False, certified)
        if good and z is not None:  # good: z is the checked (nz,) solution
            self._cold = False
            self._last_z = z
            slack = float(z[Nt]) if self._soft else 0.0
            du = self._L0T @ z[:Nt]
            u_new = self._u0 + float(du[0]) if self._siso else self._u_prev + du
            return self._finish(u_new, status, iters, False, False, u_unc0, slack, certified)
        self._cold = True
        self._last_z = None
        return self._finish(self._fallback_u(), status, iters, False, True, u_unc0, 0.0, False)

    @property
    def last_qp(self) -> QPRecord | None:
        """The QP of the last step (``None`` before the first step or after a bad input)."""
        if self._rec is None:
            return None
        vcopy, z, yd, status, iters, skipped, certified = self._rec
        Nt, nc = self._Nt, self._nc
        q = self._qfull.copy()
        q[:Nt] = vcopy[:Nt]
        o = Nt + 2 * nc
        lo = vcopy[o : o + nc].copy()
        hi = vcopy[o + nc : o + 2 * nc].copy()
        if skipped:
            eta = vcopy[o + 2 * nc + self._m : o + 2 * nc + self._m + Nt]
            z = np.zeros(self._nz)
            z[:Nt] = eta
            yd = np.zeros(nc)
        elif z is _FROM_BACKEND and self._osqp is not None:
            # OSQP fast path (the only one that records _FROM_BACKEND): the workspace still
            # holds this solution
            try:
                z, yd = self._osqp.solution()
            except Exception:
                z, yd = None, None
        return QPRecord(q, lo, hi, z, yd, status, iters, skipped, certified)

    def step_output(self, y_meas: float | np.ndarray, r: float) -> float | np.ndarray:
        """One sample with the observer (output feedback); never raises.

        Parameters
        ----------
        y_meas
            The measured signals: a float for one, else an array in the order of
            :attr:`measured`.  NaN (or an implausible load) skips the correction.
        r
            Reference of the controlled output.

        Returns
        -------
        float
            :math:`u(k)` inside ``[u_min, u_max]``.
        """
        obs = self._obs
        ns = len(self.measured or ())
        z: float | np.ndarray
        try:
            if ns == 1 and self._i_guard == 0 and isinstance(y_meas, float | int):
                rf = self.guard.reference(float(r))  # the SISO fast path
                z = self.guard.measurement(float(y_meas))
            else:
                rf = self.guard.reference(float(np.ravel(np.asarray(r, dtype=float))[0]))
                z = np.array(y_meas, dtype=float).reshape(ns)
                if self._i_guard is not None:
                    z[self._i_guard] = self.guard.measurement(float(z[self._i_guard]))
        except (TypeError, ValueError, IndexError):
            rf, z = math.nan, np.full(ns, np.nan)
        self._meas_ok = obs.correct(z)  # type: ignore[union-attr]
        chi = obs.chi_hat  # type: ignore[union-attr]
        n = self._n
        u_before = self._u0
        self._x_prev = np.zeros(n)  # the QP's state increment is the estimate's
        u = ConstrainedDMPC.step(self, chi[:n], float(self._Mrow @ chi[n:]), rf)
        obs.predict(self._u0 - u_before)  # type: ignore[union-attr]
        return u

    def telemetry(self) -> dict[str, float]:
        """Last step: ``qp_status`` (code of :class:`QPStatus`), ``qp_iterations``,
        ``qp_skipped``, ``qp_certified`` (the solution carries a KKT certificate,
        :attr:`QPRecord.certified`), ``clamp_used``, ``fallback_used`` (0/1), cumulative
        ``clamp_count``/``fallback_count``, ``du`` (V, applied increment),
        ``u_unconstrained`` (V, the unconstrained law's input), ``slack``; the guard's
        ``bad_samples``, ``sensor_fault``, ``r_limited``."""
        status, iters, skipped, clamp, fb, du, u_unc, slack, certified = self._tele_vals
        return (
            self.guard.telemetry()
            | {
                "qp_status": float(int(status)),
                "qp_iterations": float(iters),
                "qp_skipped": float(skipped),
                "qp_certified": float(certified),
                "clamp_used": float(clamp),
                "fallback_used": float(fb),
                "clamp_count": float(self.clamp_count),
                "fallback_count": float(self.fallback_count),
                "du": float(du),
                "u_unconstrained": float(u_unc),
                "slack": float(slack),
            }
            | self._observer_telemetry()
        )

    def _observer_telemetry(self) -> dict[str, float]:
        """``measurement_ok``, ``skipped_corrections``, ``y_hat``, ``dx_hat[i]``,
        ``z_hat[<signal>]`` with an observer; else nothing."""
        if self._obs is None:
            return {}
        chi, n = self._obs.chi_hat, self._n
        tele = {
            "measurement_ok": float(getattr(self, "_meas_ok", True)),
            "skipped_corrections": float(self._obs.skipped),
            "y_hat": float(self._Mrow @ chi[n:]),
        }
        for i in range(n):
            tele[f"dx_hat[{i}]"] = float(chi[i])
        for j, name in enumerate(self.measured or ()):
            tele[f"z_hat[{name}]"] = float(chi[n + j])
        return tele

    @property
    def u_prev(self) -> np.ndarray:
        """The input applied at the last step, :math:`u(k-1)`."""
        if self._m == 1:
            return np.array([self._u0])
        return self._u_prev.copy()

    @property
    def x_prev(self) -> np.ndarray | None:
        """The last valid measured state :math:`x_m(k-1)`."""
        return None if self._x_prev is None else self._x_prev.copy()

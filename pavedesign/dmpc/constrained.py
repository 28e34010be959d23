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

Design and run time apart: :func:`~pavedesign.dmpc.constrained_design.design_constrained`
builds this QP as a frozen :class:`~pavedesign.dmpc.qp_problem.ConstrainedQP` from the
design and a :class:`~pavedesign.dmpc.constrained_design.ConstrainedSettings`; the
:class:`ConstrainedDMPC` of this module holds the back end, ``u(k-1)``, ``x_m(k-1)``,
whether the next solve starts cold, and its counters.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ..checks import MeasurementGuard, SignalLimits
from ..errors import SettingsError
from ..loop import Measurement
from .constrained_design import ConstrainedSettings, check_design, design_constrained
from .design import DMPCDesign
from .qp import QPSettings, make_backend
from .qp_problem import (
    USABLE,
    ConstrainedQP,
    QPBackend,
    QPSolution,
    QPStatus,
    SharedDataBackend,
)

if TYPE_CHECKING:  # estimation imports dmpc.design: for the annotations only
    from ..estimation import ObserverDesign, ObserverState

__all__ = ["INPUT_LIMIT", "ConstrainedDMPC", "QPRecord"]

_subtract = np.subtract
_isfinite = math.isfinite

#: The statuses of the hot path as module constants (reading an attribute of the enum
#: class, ``QPStatus.SOLVED``, costs 70 ns; a module global 7 ns).
_SOLVED = QPStatus.SOLVED
_NON_FINITE_INPUT = QPStatus.NON_FINITE_INPUT
_SOLVER_ERROR = QPStatus.SOLVER_ERROR
_F64 = np.dtype(float)
#: ``_rec`` of a skipped step: no solution, solved, 0 iterations, skipped, certified.
_SKIPPED = (None, _SOLVED, 0, True, True)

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


class ConstrainedDMPC:
    """Laguerre DMPC with input, rate and soft output constraints, one QP per sample.

    Parameters
    ----------
    design
        A :class:`~pavedesign.dmpc.design.DMPCDesign` with ``dt``.
    u_min, u_max, window, du_min, du_max, y_min, y_max, y_window
        Limits and windows: the fields of
        :class:`~pavedesign.dmpc.constrained_design.ConstrainedSettings`.
    output_penalty, slack_weight, skip_inactive, fallback
        The other fields of :class:`~pavedesign.dmpc.constrained_design.ConstrainedSettings`
        (documented there; defaults 0-24 V, window 10, no rate or output limit, skip the
        solver when the unconstrained optimum is admissible, unconstrained fallback).
        NaN/inf in the measurement or reference, or a component beyond
        :data:`INPUT_LIMIT` (1e100) in magnitude, always holds the previous input.
    backend
        ``"osqp"`` (default, :class:`~pavedesign.dmpc.osqp_backend.OSQPBackend`),
        ``"daqp"`` (DAQP's own Python API), ``"qpsolvers:<solver>"`` or an object
        following :class:`~pavedesign.dmpc.qp_problem.QPBackend` (:func:`make_backend`).
    settings
        :class:`~pavedesign.dmpc.qp.QPSettings` for OSQP (tolerances, the two-stage
        solve and its KKT certificate, preconditioning).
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
    design, constraints, qp, backend
        The design, its :class:`~pavedesign.dmpc.constrained_design.ConstrainedSettings`,
        the :class:`~pavedesign.dmpc.qp_problem.ConstrainedQP` built from both, and the
        back end set up with it.
    measured
        The observer's signal names (``None`` without one).
    status
        :class:`~pavedesign.dmpc.qp_problem.QPStatus` of the last step.
    last_qp
        :class:`QPRecord` of the last step.
    clamp_count, fallback_count, step_count
        How often the final clamp changed the input, the fallback was used, and steps.

    Notes
    -----
    Guarantees: :meth:`step` never raises and returns a finite input inside
    ``[u_min, u_max]`` (a final clamp after the QP, counted in ``clamp_count``).  On a
    fallback or a non-finite input the warm start is discarded, and the next QP starts
    cold (``solve(p1, cold=True)``: primal from the unconstrained optimum, zero duals,
    OSQP's ``rho`` reset), so the first clean step after a fault equals the step of a
    fresh controller reset at the same ``x_m(k-1)``, ``u(k-1)``.  A bad input (NaN, inf
    or beyond :data:`INPUT_LIMIT`) keeps the last valid ``x_m(k-1)``.  Between active
    steps the back end keeps its own last solution as the warm start (OSQP: its iterate,
    also across samples where the solver was skipped).

    Hot path: one product with ``[margin_map; data_map; du_free_map]`` gives every
    constraint margin of the unconstrained optimum (the skip test,
    :attr:`~pavedesign.dmpc.qp_problem.ConstrainedQP.margin_map`), the back end's data
    (``data_map`` of :class:`~pavedesign.dmpc.osqp_backend.OSQPBackend`; absent for other
    back ends) and the unconstrained increment; only on an active sample is the back end
    called: ``solve_data`` (its data already computed) or, for a back end without a data
    map, ``solve`` with the parameter vector :math:`p_1 = [x_e; u(k-1); r; 1]` alone.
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
        observer: ObserverDesign | None = None,
    ) -> None:
        check_design(design)
        kw: dict[str, Any] = {
            "u_min": u_min, "u_max": u_max, "window": window, "du_min": du_min,
            "du_max": du_max, "y_min": y_min, "y_max": y_max, "y_window": y_window,
            "output_penalty": output_penalty, "slack_weight": slack_weight,
            "skip_inactive": skip_inactive, "fallback": fallback,
        }  # fmt: skip
        cs = ConstrainedSettings(**kw)  # converts and checks every field
        self.design = design
        self.constraints = cs
        self.qp: ConstrainedQP = design_constrained(design, cs)
        self.dt = float(design.dt)  # type: ignore[arg-type]  # checked by check_design
        m, q = design.n_u, design.n_y
        if limits is not None and q != 1:
            raise SettingsError(
                f"limits describe one measured output; this design has {q} outputs "
                "(pass limits=None)"
            )
        self.guard = MeasurementGuard(limits, self.dt)
        self._set_observer(observer)
        self._u_lo, self._u_hi, self._du_lo, self._du_hi = cs.input_limits(m)
        self.backend: QPBackend = make_backend(backend, settings)
        self.backend.setup(self.qp)
        self._set_buffers()
        self.clamp_count = 0
        self.fallback_count = 0
        self.step_count = 0
        self.reset()

    @classmethod
    def from_settings(
        cls, design: DMPCDesign, constraints: ConstrainedSettings, **runtime: object
    ) -> ConstrainedDMPC:
        """The controller of ``design`` with the fields of ``constraints``.

        Parameters
        ----------
        design
            A :class:`~pavedesign.dmpc.design.DMPCDesign` with ``dt``.
        constraints
            :class:`~pavedesign.dmpc.constrained_design.ConstrainedSettings`.
        **runtime
            ``backend``, ``settings``, ``limits``, ``observer`` (see the class).
        """
        if not isinstance(constraints, ConstrainedSettings):
            raise SettingsError(f"constraints = {constraints!r} must be a ConstrainedSettings")
        fields = {f.name: getattr(constraints, f.name) for f in dataclasses.fields(constraints)}
        return cls(design, **fields, **runtime)  # type: ignore[arg-type]

    # ------------------------------------------------------------------ construction
    def _set_observer(self, observer: ObserverDesign | None) -> None:
        """Output feedback: keep the observer's run-time object, switch ``step``."""
        self.observer = observer
        self.measured: tuple[str, ...] | None = None
        self._obs: ObserverState | None = None
        if observer is None:
            return
        if getattr(observer, "design", None) is not self.design:
            raise SettingsError(
                f"observer = {observer!r} was not designed for this design; pass "
                "design_kalman(plant, design) of the same DMPCDesign"
            )
        self.name = "dmpc_constrained_observer"
        self.feedback = "output"
        self.measured = tuple(observer.measured)
        self._obs = observer.runtime()
        self._Mrow = np.asarray(observer.M)[0]
        out = self.design.output_name
        self._i_guard = self.measured.index(out) if out in self.measured else None
        self.step = self.step_output  # type: ignore[method-assign, assignment]

    def _set_buffers(self) -> None:
        """The step's work arrays: ``p1`` (with views) and ``v = [margins; du*]``."""
        d, qp = self.design, self.qp
        n, ne, m, nq, nc = d.n_x, d.n_e, d.n_u, d.n_y, qp.n_con
        self._n, self._m, self._q = n, m, nq
        self._siso = m == 1 and nq == 1
        shared = self._shared_backend()
        data = None if shared is None else np.asarray(shared.data_map, dtype=float)
        nd = 0 if data is None else data.shape[0]
        rows = [qp.margin_map] + ([] if data is None else [data]) + [qp.du_free_map]
        self._S = np.ascontiguousarray(np.vstack(rows))
        self._v = np.empty(self._S.shape[0])
        self._vmg, self._vdu = self._v[: 2 * nc], self._v[2 * nc + nd :]
        self._i_du = 2 * nc + nd
        #: the back end's solve_data when its data comes from the product above, else None
        self._solve_data = None if shared is None else shared.solve_data
        if shared is not None:
            shared.use_data_buffer(self._v[2 * nc : 2 * nc + nd])
        self._p = np.zeros(qp.n_param)
        self._p[-1] = 1.0
        self._p_dx, self._p_e = self._p[:n], self._p[n:ne]
        self._p_u, self._p_r = self._p[ne : ne + m], self._p[ne + m : ne + m + nq]
        self._ie, self._iu, self._ir = n, ne, ne + m
        self._xshape = (n,)
        self._nz = qp.n_var
        self._zshape = (qp.n_var,)
        self._soft = qp.n_var > qp.n_eta
        self._skip = self.constraints.skip_inactive
        self._Nt = qp.n_eta
        self._dz = np.ascontiguousarray(qp.du_of_z)
        self._dz0 = self._dz[0].copy()
        self._ulo, self._uhi = float(self._u_lo[0]), float(self._u_hi[0])
        self._du_lo0, self._du_hi0 = float(self._du_lo[0]), float(self._du_hi[0])

    def _shared_backend(self) -> SharedDataBackend | None:
        """The back end when it takes its data from the controller's product, else ``None``.

        A :class:`~pavedesign.dmpc.qp_problem.SharedDataBackend` (``data_map``,
        ``use_data_buffer``, ``solve_data``), such as
        :class:`~pavedesign.dmpc.osqp_backend.OSQPBackend`, whose ``data_map`` has a
        column per parameter gets its rows stacked into the controller's one product
        (between the margins and the unconstrained increment), which saves the back end's
        own product on every active sample; any other back end is called with
        ``solve(p1)``.
        """
        be = self.backend
        if not isinstance(be, SharedDataBackend):
            return None
        data = np.asarray(be.data_map, dtype=float)
        return be if data.ndim == 2 and data.shape[1] == self.qp.n_param else None

    # ------------------------------------------------------------------ the design's view
    @property
    def P(self) -> np.ndarray:
        """Fixed Hessian ``P = blockdiag(Omega, w_s)`` of the QP (:attr:`qp`; read-only:
        ``np.array(ctrl.P)`` for a solver that needs a writable buffer, such as DAQP)."""
        return self.qp.P

    @property
    def A(self) -> np.ndarray:
        """Fixed constraint matrix (rows: input window, rate window, output, slack)."""
        return self.qp.A

    @property
    def u_min(self) -> np.ndarray:
        """Valve lower limit per input (V)."""
        return self._u_lo

    @property
    def u_max(self) -> np.ndarray:
        """Valve upper limit per input (V)."""
        return self._u_hi

    @property
    def du_min(self) -> np.ndarray:
        """Rate lower limit per input (V per sample; ``-inf``: none)."""
        return self._du_lo

    @property
    def du_max(self) -> np.ndarray:
        """Rate upper limit per input (V per sample; ``inf``: none)."""
        return self._du_hi

    @property
    def window(self) -> int:
        """Constraint window :math:`N_w` (samples)."""
        return self.constraints.window

    @property
    def y_window(self) -> int:
        """Output window :math:`N_y` (samples)."""
        return self.constraints.output_window

    @property
    def output_penalty(self) -> float:
        """Exact-penalty weight :math:`\\rho` of the slack."""
        return self.constraints.output_penalty

    @property
    def skip_inactive(self) -> bool:
        """Skip the solver when the unconstrained optimum is admissible."""
        return self.constraints.skip_inactive

    @property
    def fallback(self) -> str:
        """``"unconstrained"`` or ``"hold"`` (what a failed solve applies)."""
        return self.constraints.fallback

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
        if self._obs is not None and self.observer is not None:
            self._obs.reset(self.observer.initial_signals(measurement))
            self._x_prev = None
        self._cold = True  # next QP: primal eta*, zero duals, rho reset
        self.status = QPStatus.NOT_RUN
        self._rec: tuple | None = None  # (solution or None, status, iters, skipped, cert)
        self._tele_vals = (QPStatus.NOT_RUN, 0, False, False, False, 0.0, float(u[0]), 0.0, False)

    def _finish(
        self, u: float | np.ndarray, status: QPStatus, iters: int, skipped: bool, fb: bool,
        u_unc: float, slack: float, certified: bool,
    ) -> float | np.ndarray:  # fmt: skip
        """The final clamp, the counters and the telemetry of a step; the applied input."""
        if self._m == 1:
            # one input: u is a float (or a one-element array when there are more outputs)
            u0 = u if type(u) is float else (float(u[0]) if isinstance(u, np.ndarray) else float(u))
            return self._finish1(u0, status, iters, skipped, fb, u_unc, slack, certified)
        uc = np.minimum(np.maximum(u, self.u_min), self.u_max)
        if not np.all(np.isfinite(uc)):
            uc, fb = self._u_prev.copy(), True
        clamp = bool(np.any(uc != u))
        du = float(uc[0] - self._u_prev[0])
        self._u_prev = uc
        self._u0 = float(uc[0])
        self._count(clamp, fb, status)
        self._tele_vals = (status, iters, skipped, clamp, fb, du, u_unc, slack, certified)
        return uc.copy()

    def _finish1(
        self, u0: float, status: QPStatus, iters: int, skipped: bool, fb: bool,
        u_unc: float, slack: float, certified: bool,
    ) -> float:  # fmt: skip
        """:meth:`_finish` of one input given as a float (the SISO hot path calls it)."""
        lo, hi = self._ulo, self._uhi
        uc0 = lo if u0 < lo else (hi if u0 > hi else u0)
        if not math.isfinite(uc0):  # cannot happen with finite data; be safe
            uc0, fb = self._u0, True
        clamp = uc0 != u0
        du = uc0 - self._u0
        self._u0 = uc0
        if not self._siso:
            self._u_prev = np.array([uc0])
        if clamp:
            self.clamp_count += 1
        if fb:
            self.fallback_count += 1
        self.step_count += 1
        self.status = status
        self._tele_vals = (status, iters, skipped, clamp, fb, du, u_unc, slack, certified)
        return uc0

    def _count(self, clamp: bool, fb: bool, status: QPStatus) -> None:
        """Count the step (its clamp and fallback) and keep its status."""
        if clamp:
            self.clamp_count += 1
        if fb:
            self.fallback_count += 1
        self.step_count += 1
        self.status = status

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
            # a float64 ndarray is its own np.asarray(x_m, dtype=float)
            x = x_m if type(x_m) is np.ndarray and x_m.dtype is _F64 else np.asarray(x_m, float)
            if x.shape != self._xshape:
                x = x.reshape(self._n)
            if siso:
                if self._obs is not None:  # the guard was applied by step_output
                    rf = float(r)
                    ef = float(y) - rf
                else:  # the one plausibility check (issue 20), then the overflow guard
                    guard = self.guard
                    rf = guard.reference(float(r))
                    ef = guard.measurement(float(y)) - rf
                # abs(v) <= lim is False for NaN.  The state: a finite sum means every
                # component is finite (a NaN or inf makes it NaN or inf, and finite
                # components overflow it only beyond lim), then max and min bound them.
                # (Not x.dot(x) <= lim^2, 0.25 us faster: it warns of overflow on a huge x.)
                xl = x.tolist()
                ok = abs(ef) <= lim and abs(rf) <= lim and isfinite(sum(xl))
                ok = ok and max(xl) <= lim and min(xl) >= -lim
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
            return self._finish(u_hold, _NON_FINITE_INPUT, 0, False, True, self._u0, 0.0, False)
        p, v, u0 = self._p, self._v, self._u0
        if siso:
            p[self._ie] = ef
            p[self._ir] = rf
            p[self._iu] = u0
        else:
            self._p_e[:] = ev
            self._p_r[:] = rv
            self._p_u[:] = self._u_prev
        x_prev = self._x_prev
        if x_prev is None:
            self._p_dx[:] = 0.0
        else:
            _subtract(x, x_prev, self._p_dx)  # positional out: 50 ns less than out=
        self._S.dot(p, v)
        self._x_prev = x.copy()
        mg = self._vmg
        feasible = mg[mg.argmin()] >= 0.0  # argmin + index: faster than min() here
        u_unc0 = u0 + v.item(self._i_du)  # the float of float(v[i]), one call
        if feasible and self._skip:
            self._rec = _SKIPPED
            if siso:
                return self._finish1(u_unc0, _SOLVED, 0, True, False, u_unc0, 0.0, True)
            u_unc = self._u_prev + self._vdu
            return self._finish(u_unc, _SOLVED, 0, True, False, u_unc0, 0.0, True)
        return self._solve(u_unc0)

    def _solve(self, u_unc0: float) -> float | np.ndarray:
        """The QP of this sample by the back end; the input, or the fallback."""
        try:  # a foreign back end that raises or breaks the protocol must not stop the loop
            solve_data = self._solve_data
            if solve_data is not None:  # the data is in the controller's product already
                sol = solve_data(cold=self._cold)
            else:
                sol = self.backend.solve(self._p, cold=self._cold)
            if type(sol) is not QPSolution and not isinstance(sol, QPSolution):
                raise TypeError(f"{type(sol).__name__} is not a QPSolution")
            status, iters, certified = sol.status, int(sol.iterations), sol.certified is True
            if type(status) is not QPStatus and not isinstance(status, QPStatus):
                raise TypeError(f"status {status!r} is not a QPStatus")
        except Exception:
            sol, status, iters, certified = None, _SOLVER_ERROR, 0, False
        z = None
        if sol is not None and status in USABLE:
            try:  # a certified SISO float64 solution: _checked's test inline, 0.2 us less
                x = sol.x
                fast = (
                    certified
                    and self._siso
                    and isinstance(x, np.ndarray)
                    and x.dtype is _F64
                    and x.shape == self._zshape
                    and sol.found is True
                )
            except Exception:
                fast = False
            if fast:
                du = float(self._dz0.dot(x))  # its increment, finite
                z = x if _isfinite(du) else None
            else:
                du, z = self._checked(sol, certified)
            if z is None:
                status = _SOLVER_ERROR
        if z is not None:
            self._rec = (sol, status, iters, False, certified)
            self._cold = False
            slack = float(z[self._Nt]) if self._soft else 0.0
            if self._siso:
                return self._finish1(
                    self._u0 + du, status, iters, False, False, u_unc0, slack, certified
                )
            u_new = self._u_prev + du
            return self._finish(u_new, status, iters, False, False, u_unc0, slack, certified)
        self._rec = (None, status, iters, False, False)
        self._cold = True
        return self._finish(self._fallback_u(), status, iters, False, True, u_unc0, 0.0, False)

    def _checked(self, sol: QPSolution, certified: bool) -> tuple[Any, np.ndarray | None]:
        """``(du, z)`` of a solution said usable: the increment and the primal solution,
        ``z = None`` when it is not sane.

        A certified solution is checked through its increment (finite); any other through
        the whole primal and dual solution (the sum of their squares finite)."""
        try:
            z = sol.x
            if sol.found is not True:
                raise ValueError("a usable status without a solution")
            if type(z) is not np.ndarray or z.shape != self._zshape:
                z = np.asarray(z, dtype=float).reshape(self._nz)
            if self._siso:
                du: Any = float(self._dz0.dot(z))
                ok = _isfinite(du)
            else:
                du = self._dz.dot(z)
                ok = bool(np.isfinite(du).all())
            if ok and not certified:
                yd = sol.y  # a vector: dot (faster than @, the same sum); anything else: @
                if yd is None:
                    sy = 0.0
                elif type(yd) is np.ndarray and yd.ndim == 1:
                    sy = yd.dot(yd)  # a float64 scalar: the same sum as its float
                else:
                    sy = float(np.asarray(yd) @ yd)
                ok = _isfinite(z.dot(z) + sy)
            return (du, z) if ok else (0.0, None)
        except (TypeError, ValueError, AttributeError):
            return 0.0, None

    @property
    def last_qp(self) -> QPRecord | None:
        """The QP of the last step (``None`` before the first step or after a bad input)."""
        if self._rec is None:
            return None
        # _rec belongs to the last step, whose p1 is still in _p (a bad input, which
        # returns before _p is written, sets _rec = None)
        sol, status, iters, skipped, certified = self._rec
        p1 = self._p.copy()
        q, lo, hi = self.qp.data(p1)
        z: np.ndarray | None = None
        yd: np.ndarray | None = None
        if skipped:
            z, yd = self.qp.z_free_map @ p1, np.zeros(self.qp.n_con)
        elif sol is not None:
            z = np.array(sol.x, dtype=float).reshape(self._nz)
            yd = None if sol.y is None else np.array(sol.y, dtype=float)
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
        obs = cast("ObserverState", self._obs)  # set by _set_observer, which binds this step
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
        self._meas_ok = obs.correct(z)
        chi = obs.chi_hat
        n = self._n
        u_before = self._u0
        self._x_prev = np.zeros(n)  # the QP's state increment is the estimate's
        u = ConstrainedDMPC.step(self, chi[:n], float(self._Mrow @ chi[n:]), rf)
        obs.predict(self._u0 - u_before)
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

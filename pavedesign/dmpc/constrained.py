"""Constrained Laguerre DMPC: the QP in the coefficients solved every sample.

The paper's controller (Eq. 39) is unconstrained, but the valve accepts only its range;
following Wang (2009), Section 3.6, each sample solves the QP of
:mod:`pavedesign.dmpc.constrained_design` (input, rate and soft output limits over a
window).  Design and run time apart: the QP is a frozen
:class:`~pavedesign.dmpc.qp_problem.ConstrainedQP`; the :class:`ConstrainedDMPC` of this
module holds the back end, ``u(k-1)``, ``x_m(k-1)``, whether the next solve starts cold,
and its counters.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..checks import MeasurementGuard, SignalLimits, first_value
from ..errors import SettingsError
from ..loop import Measurement
from .backends import QPSettings, make_backend
from .constrained_design import ConstrainedSettings, check_design, design_constrained
from .design import DMPCDesign
from .qp_problem import ConstrainedQP, QPBackend, QPSolution, QPStatus

if TYPE_CHECKING:  # estimation imports dmpc.design: for the annotations only
    from ..estimation import ObserverDesign, ObserverState

__all__ = ["INPUT_LIMIT", "ConstrainedDMPC", "QPRecord"]

INPUT_LIMIT = 1e100
"""Largest magnitude of a measured state component, of ``y - r`` and of ``r`` that
:meth:`ConstrainedDMPC.step` accepts: a sample with NaN, inf or a component beyond
+-1e100 is a bad sample (the previous input is held, status ``NON_FINITE_INPUT``).
Physical values are many orders below it (the largest state, the pressure, is about
1e7 Pa); it keeps every QP data value (``q``, ``l``, ``u``, a bounded linear map of the
sample) many orders below overflow, so no solver's arithmetic overflows.  The generated
C (``PAVE_CDMPC_INPUT_LIMIT``) is given this value by :mod:`pavedesign.codegen.cdmpc`:
the one rule of both."""


def _add(a: list[float], b: list[float]) -> list[float]:
    """``a + b`` elementwise."""
    return [ai + bi for ai, bi in zip(a, b, strict=True)]


def _clip(v: list[float], lo: np.ndarray, hi: np.ndarray) -> list[float]:
    """``v`` clipped elementwise to ``[lo, hi]``."""
    return [min(max(vi, li), hi_) for vi, li, hi_ in zip(v, lo.tolist(), hi.tolist(), strict=True)]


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
        :class:`~pavedesign.dmpc.qp_problem.QPStatus`.
    iterations
        Solver iterations (0 when the QP was skipped).
    skipped
        The unconstrained optimum satisfied every constraint, so it *is* the QP's
        optimum (zero multipliers) and the solver was not called.
    certified
        The solution carries a KKT certificate: a skipped step (the unconstrained optimum
        is admissible, so the multipliers are zero), or a solution that passed its back
        end's certificate (:attr:`~pavedesign.dmpc.qp_problem.QPSolution.certified`).
    p1
        The step's parameters :math:`p_1 = [x_e; u(k-1); r; 1]` (``q = q_map p_1`` ...).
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
    p1: np.ndarray | None = None


@dataclass(slots=True)
class _Outcome:
    """What one step decided (the telemetry of :meth:`ConstrainedDMPC.telemetry`); the
    clamp fills in ``clamped``, ``du`` and a last-resort ``fallback``."""

    status: QPStatus = QPStatus.NOT_RUN
    iterations: int = 0
    skipped: bool = False
    clamped: bool = False
    fallback: bool = False
    du: float = 0.0
    u_unconstrained: float = 0.0
    slack: float = 0.0
    certified: bool = False
    solution: QPSolution | None = None  # the solver's answer (None: skipped or failed)
    p1: np.ndarray | None = None  # the step's parameters (None: a bad sample)


class ConstrainedDMPC:
    """Laguerre DMPC with input, rate and soft output constraints, one QP per sample.

    Parameters
    ----------
    design
        A :class:`~pavedesign.dmpc.design.DMPCDesign` with ``dt``.
    u_min, u_max
        Valve limits (V, a number or one per input); ``None``: ``design.valve_range``.
    window, du_min, du_max, y_min, y_max, y_window
        Windows and the other limits: the fields of
        :class:`~pavedesign.dmpc.constrained_design.ConstrainedSettings`.
    output_penalty, slack_weight, skip_inactive, fallback
        The other fields of :class:`~pavedesign.dmpc.constrained_design.ConstrainedSettings`
        (documented there; defaults window 10, no rate or output limit, skip the solver
        when the unconstrained optimum is admissible, unconstrained fallback).
    backend
        ``"osqp"`` (default, :class:`~pavedesign.dmpc.backends.osqp.OSQPBackend`),
        ``"daqp"`` (DAQP's own Python API), ``"qpsolvers:<solver>"`` or an object
        following :class:`~pavedesign.dmpc.qp_problem.QPBackend`
        (:func:`~pavedesign.dmpc.backends.make_backend`).
    settings
        :class:`~pavedesign.dmpc.backends.osqp.QPSettings` for OSQP.
    limits
        Plausible range of the measured output and reachable references
        (:meth:`pavedesign.plant.Plant.signal_limits`, one output only): an implausible
        ``y`` is a bad sample (held like NaN, status ``NON_FINITE_INPUT``), the reference
        is clipped to the reachable range.  ``None``: only non-finite samples are bad.
    observer
        An observer of this design (:func:`pavedesign.estimation.design_kalman`): output
        feedback, ``step(y_meas, r)``.  Each sample the observer corrects its prediction
        with the measured signals (skipped for a NaN or implausible sample), the QP runs
        on the estimate :math:`[\\Delta\\hat x_m; M\\hat z - r]`, and the observer predicts
        with the increment applied.  ``None`` (default): full-state feedback.

    Attributes
    ----------
    dt, name, feedback
        Sampling time (s), ``"dmpc_constrained"`` (``"dmpc_constrained_observer"`` with
        an observer), ``"state"`` (``"output"`` with an observer).
    design, constraints, qp, backend
        The design, its :class:`~pavedesign.dmpc.constrained_design.ConstrainedSettings`,
        the :class:`~pavedesign.dmpc.qp_problem.ConstrainedQP` built from both, and the
        back end set up with it.
    u_min, u_max, du_min, du_max
        The limits per input (read-only; absent rate limits are -+inf).
    P, A
        The QP's fixed Hessian ``blockdiag(Omega, w_s)`` and constraint matrix (rows:
        input window, rate window, output, slack), read-only (:attr:`qp`).
    window, y_window, output_penalty, skip_inactive, fallback
        :math:`N_w`, :math:`N_y`, :math:`\\rho` and the rules of :attr:`constraints`.
    measured
        The observer's signal names (``None`` without one).
    status
        :class:`~pavedesign.dmpc.qp_problem.QPStatus` of the last step.
    clamp_count, fallback_count, step_count
        How often the final clamp changed the input, the fallback was used, and steps.

    Notes
    -----
    :meth:`step` reads top to bottom: the guard (:meth:`_measure`), the QP's parameters,
    the skip test, the solve, the check of the solution (:meth:`_usable`), the fallback
    and the final clamp (:meth:`_apply`).  It never raises and returns a finite input
    inside ``[u_min, u_max]``.  On a fallback or a bad sample the warm start is
    discarded and the next QP starts cold (``solve(p1, cold=True)``), so the first clean
    step after a fault equals the step of a fresh controller reset at the same
    ``x_m(k-1)``, ``u(k-1)``.  A bad sample (NaN, inf or beyond :data:`INPUT_LIMIT`)
    keeps the last valid ``x_m(k-1)``.
    """

    name = "dmpc_constrained"
    feedback = "state"

    def __init__(
        self,
        design: DMPCDesign,
        u_min: float | np.ndarray | None = None,
        u_max: float | np.ndarray | None = None,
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
        fields: dict[str, Any] = {
            "u_min": u_min, "u_max": u_max, "window": window, "du_min": du_min,
            "du_max": du_max, "y_min": y_min, "y_max": y_max, "y_window": y_window,
            "output_penalty": output_penalty, "slack_weight": slack_weight,
            "skip_inactive": skip_inactive, "fallback": fallback,
        }  # fmt: skip
        cs = ConstrainedSettings(**fields)  # converts and checks every field
        self.design = design
        self.constraints = cs
        self.qp: ConstrainedQP = design_constrained(design, cs)
        self.dt = float(design.dt)  # type: ignore[arg-type]  # checked by check_design
        if limits is not None and design.n_y != 1:
            raise SettingsError(
                f"limits describe one measured output; this design has {design.n_y} "
                "outputs (pass limits=None)"
            )
        self.guard = MeasurementGuard(limits, self.dt)
        self.u_min, self.u_max, self.du_min, self.du_max = cs.input_limits(
            design.n_u, design.valve_range
        )
        self.P, self.A = self.qp.P, self.qp.A
        self.window, self.y_window = cs.window, cs.output_window
        self.skip_inactive, self.fallback = cs.skip_inactive, cs.fallback
        self.output_penalty = cs.output_penalty
        self.backend: QPBackend = make_backend(backend, settings)
        self.backend.setup(self.qp)
        self.observer = observer
        self.measured: tuple[str, ...] | None = None
        self._obs: ObserverState | None = None
        if observer is not None:
            if getattr(observer, "design", None) is not design:
                raise SettingsError(
                    f"observer = {observer!r} was not designed for this design; pass "
                    "design_kalman(plant, design) of the same DMPCDesign"
                )
            self.name = "dmpc_constrained_observer"
            self.feedback = "output"
            self.measured = tuple(observer.measured)
            self._obs = observer.runtime()
        self.clamp_count = 0
        self.fallback_count = 0
        self.step_count = 0
        self.reset(None, np.clip(0.0, self.u_min, self.u_max))  # at rest, in the valve range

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

    # ------------------------------------------------------------------ protocol
    def reset(self, measurement: Measurement | None = None, u0: float | np.ndarray = 0.0) -> None:
        """Start a run: ``x_m(k-1) := measurement.x``, ``u(k-1) := u0``; cold start.

        Parameters
        ----------
        measurement
            Measurement at the start (``None``: the first step takes
            :math:`\\Delta x_m = 0`).  With an observer: its start signals
            (:meth:`~pavedesign.estimation.ObserverDesign.initial_signals`).
        u0
            Input the plant was held at (V), inside ``[u_min, u_max]``.

        Raises
        ------
        SettingsError
            For a wrong size, a non-finite value, or ``u0`` outside the valve range.
        """
        m, n = self.design.n_u, self.design.n_x
        u = np.array(u0, dtype=float).ravel()
        if u.size == 1:
            u = np.full(m, u[0])
        if u.size != m or not np.all(np.isfinite(u)):
            raise SettingsError(f"u0 = {u0!r} must be {m} finite value(s) (V)")
        if np.any(u < self.u_min - 1e-9) or np.any(u > self.u_max + 1e-9):
            raise SettingsError(
                f"u0 = {u0!r} lies outside [u_min, u_max] = [{self.u_min}, {self.u_max}] V; "
                "the valve cannot have been held there"
            )
        # the run-time state as floats: u(k-1), x_m(k-1) (None: no previous state)
        self._u_prev: list[float] = np.clip(u, self.u_min, self.u_max).tolist()
        self._x_prev: list[float] | None = None
        if self._obs is not None and self.observer is not None:
            self._obs.reset(self.observer.initial_signals(measurement))
        elif measurement is not None:
            x = np.array(measurement.x, dtype=float).ravel()
            if x.size != n or not np.all(np.isfinite(x)):
                raise SettingsError(
                    f"measurement.x must be {n} finite values, got {measurement.x!r}"
                )
            self._x_prev = x.tolist()
        self.guard.reset(None)  # as the C init, which takes no y0
        self._cold = True  # next QP: primal eta*, zero duals, rho reset
        self._meas_ok = True
        self.status = QPStatus.NOT_RUN
        self._last = _Outcome(u_unconstrained=float(u[0]))

    def step(self, *signals: Any) -> float | np.ndarray:
        """One sample: build the QP from the measurement, solve, apply; never raises.

        Parameters
        ----------
        *signals
            Full state: ``(x_m, y, r)``, the measured plant state ``(n,)``, the output
            and the reference (held over the horizon).  With an observer:
            ``(y_meas, r)``, the measured signals (a float for one, else in the order of
            :attr:`measured`; NaN or an implausible load skips the correction) and the
            reference.

        Returns
        -------
        float or numpy.ndarray
            :math:`u(k)` inside ``[u_min, u_max]`` (a float for one input).
        """
        u_prev = self._u_prev
        sample = self._measure(signals)
        if sample is None:  # a bad sample: hold u(k-1), start the next QP cold
            self._cold = True
            out = _Outcome(QPStatus.NON_FINITE_INPUT, fallback=True, u_unconstrained=u_prev[0])
            return self._apply(u_prev, out)
        x, e, r = sample
        x_prev, self._x_prev = self._x_prev, x
        if x_prev is None:  # no x_m(k-1): dx = 0
            dx = [0.0] * len(x)
        else:
            dx = [xi - xp for xi, xp in zip(x, x_prev, strict=True)]
        p1 = np.array(dx + e + u_prev + r + [1.0])
        free = (self.qp.free_map @ p1).tolist()  # the unconstrained optimum's margins, du
        margins, du_free = free[: 2 * self.qp.n_con], free[2 * self.qp.n_con :]
        u_unc = u_prev[0] + du_free[0]
        if self.skip_inactive and min(margins) >= 0.0:
            # the unconstrained optimum meets every row: it is the QP's optimum
            out = _Outcome(QPStatus.SOLVED, skipped=True, u_unconstrained=u_unc,
                           certified=True, p1=p1)  # fmt: skip
            return self._apply(_add(u_prev, du_free), out)
        sol, status = self._solve(p1)
        du = self._usable(sol)
        if du is not None and sol is not None:
            self._cold = False
            slack = float(sol.x[self.qp.n_eta]) if self.qp.soft else 0.0  # type: ignore[index]
            out = _Outcome(status, sol.iterations, u_unconstrained=u_unc, slack=slack,
                           certified=sol.certified, solution=sol, p1=p1)  # fmt: skip
            return self._apply(_add(u_prev, du), out)
        self._cold = True  # the fallback: hold, or the rate-limited unconstrained law
        if status.usable:
            status = QPStatus.SOLVER_ERROR  # a usable status without a sane solution
        iters = 0 if sol is None else sol.iterations
        out = _Outcome(status, iters, fallback=True, u_unconstrained=u_unc, p1=p1)
        if self.fallback == "hold":
            return self._apply(u_prev, out)
        return self._apply(_add(u_prev, _clip(du_free, self.du_min, self.du_max)), out)

    def _measure(self, signals: tuple) -> tuple[list[float], list[float], list[float]] | None:
        """The guard: ``(x_m, y - r, r)`` of a good sample (with an observer: of the
        corrected estimate), ``None`` for a bad one (NaN, inf, implausible, beyond
        :data:`INPUT_LIMIT`, a wrong size)."""
        n, q = self.design.n_x, self.design.n_y
        try:
            if self._obs is not None:
                y_meas, r_meas = signals
                r_obs, z = self._obs.signals(y_meas, r_meas, self.guard)
                self._meas_ok = self._obs.correct(z)
                self._x_prev = [0.0] * n  # the QP's state increment is the estimate's
                x, y, r = self._obs.chi_hat[:n].tolist(), self._obs.y_hat.tolist(), [r_obs]
            else:
                x_m, y, r = signals
                x = np.ravel(np.asarray(x_m, dtype=float)).tolist()
                if q == 1:  # the one plausibility check
                    r = [self.guard.reference(first_value(r))]
                    y = [self.guard.measurement(first_value(y))]
                else:
                    y, r = np.ravel(y).astype(float).tolist(), np.ravel(r).astype(float).tolist()
            e = [yi - ri for yi, ri in zip(y, r, strict=True)]
        except (TypeError, ValueError, OverflowError, IndexError):
            return None
        ok = len(x) == n and len(r) == q and all(abs(v) <= INPUT_LIMIT for v in x + e + r)
        return (x, e, r) if ok else None  # (abs(v) <= limit is False for NaN)

    def _solve(self, p1: np.ndarray) -> tuple[QPSolution | None, QPStatus]:
        """The back end's answer and its status (``SOLVER_ERROR`` for a back end that
        raises or breaks the protocol: the loop must not stop)."""
        try:
            sol = self.backend.solve(p1, cold=self._cold)
            if not isinstance(sol, QPSolution) or not isinstance(sol.status, QPStatus):
                raise TypeError(f"{sol!r} is not a QPSolution with a QPStatus")
            return sol, sol.status
        except Exception:
            return None, QPStatus.SOLVER_ERROR

    def _usable(self, sol: QPSolution | None) -> list[float] | None:
        """The increment :math:`L(0)^T\\eta` of a solution, or ``None`` when it is not
        to be applied: an unusable status, no primal of the QP's size, a non-finite
        increment, or (without a certificate) a non-finite primal or dual."""
        if sol is None or not sol.status.usable or sol.found is not True:
            return None
        try:
            z = np.asarray(sol.x, dtype=float).reshape(self.qp.n_var)
            du = (self.qp.du_of_z @ z).tolist()
            finite = all(map(math.isfinite, du))
            if finite and not sol.certified:  # the sums of squares: finite, no overflow
                y = np.zeros(0) if sol.y is None else np.asarray(sol.y, dtype=float)
                finite = math.isfinite(z @ z + y @ y)
        except (TypeError, ValueError, AttributeError):
            return None
        return du if finite else None

    def _apply(self, u: list[float], out: _Outcome) -> float | np.ndarray:
        """The final clamp to the valve range, the counters and the observer's
        prediction; the applied input."""
        u_prev = self._u_prev
        uc = _clip(u, self.u_min, self.u_max)
        if not all(map(math.isfinite, uc)):  # cannot happen with finite data; be safe
            uc, out.fallback = u_prev, True
        out.clamped = uc != u
        out.du = uc[0] - u_prev[0]
        self._last = out
        self.clamp_count += out.clamped
        self.fallback_count += out.fallback
        self.step_count += 1
        self.status = out.status
        if self._obs is not None:
            self._obs.predict(np.subtract(uc, u_prev))
        self._u_prev = uc
        return uc[0] if len(uc) == 1 else np.array(uc)

    # ------------------------------------------------------------------ read-outs
    @property
    def last_qp(self) -> QPRecord | None:
        """The QP of the last step (``None`` before the first step or after a bad input)."""
        out = self._last
        if out.p1 is None:
            return None
        q, lo, hi = self.qp.data(out.p1)
        z: np.ndarray | None = None
        y: np.ndarray | None = None
        if out.skipped:
            z, y = self.qp.z_free_map @ out.p1, np.zeros(self.qp.n_con)
        elif out.solution is not None and not out.fallback:
            z = np.array(out.solution.x, dtype=float).reshape(self.qp.n_var)
            y = None if out.solution.y is None else np.array(out.solution.y, dtype=float)
        return QPRecord(q, lo, hi, z, y, out.status, out.iterations, out.skipped, out.certified,
                         out.p1.copy())  # fmt: skip

    def telemetry(self) -> dict[str, float]:
        """Last step: ``qp_status`` (code of :class:`QPStatus`), ``qp_iterations``,
        ``qp_skipped``, ``qp_certified`` (the solution carries a KKT certificate,
        :attr:`QPRecord.certified`), ``clamp_used``, ``fallback_used`` (0/1), cumulative
        ``clamp_count``/``fallback_count``, ``du`` (V, applied increment),
        ``u_unconstrained`` (V, the unconstrained law's input), ``slack``; the guard's
        ``bad_samples``, ``sensor_fault``, ``r_limited``; with an observer
        ``measurement_ok``, ``skipped_corrections``, ``y_hat``, ``dx_hat[i]``,
        ``z_hat[<signal>]``."""
        out = self._last
        tele = self.guard.telemetry() | {
            "qp_status": float(int(out.status)),
            "qp_iterations": float(out.iterations),
            "qp_skipped": float(out.skipped),
            "qp_certified": float(out.certified),
            "clamp_used": float(out.clamped),
            "fallback_used": float(out.fallback),
            "clamp_count": float(self.clamp_count),
            "fallback_count": float(self.fallback_count),
            "du": out.du,
            "u_unconstrained": out.u_unconstrained,
            "slack": out.slack,
        }
        if self._obs is not None:
            tele |= {"measurement_ok": float(self._meas_ok)} | self._obs.telemetry()
        return tele

    @property
    def u_prev(self) -> np.ndarray:
        """The input applied at the last step, :math:`u(k-1)`."""
        return np.array(self._u_prev)

    @property
    def x_prev(self) -> np.ndarray | None:
        """The last valid measured state :math:`x_m(k-1)`."""
        return None if self._x_prev is None else np.array(self._x_prev)

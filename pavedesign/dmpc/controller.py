"""The unconstrained receding-horizon Laguerre DMPC (paper Eq. 39, Fig. 4).

Full-state feedback as in the paper's Fig. 4: each sample the controller measures the
plant state :math:`x_m(k)` and the output :math:`y(k)` and applies

.. math::
    u(k) = u(k-1) + \\Delta u(k), \\qquad
    \\Delta u(k) = -K_x\\,(x_m(k) - x_m(k-1)) - K_y\\,(y(k) - r(k)),

with the matrices of :meth:`~pavedesign.dmpc.DMPCDesign.law` (the one definition of the
law), summed term by term by :func:`pavedesign.lti.apply_rows` as the generated C sums
them.

The paper's law is unclamped; ``clamp=True`` clips ``u(k)`` to the valve range and
stores the *applied* value as ``u(k-1)`` (so the increment form has no wind-up).

Output feedback: with ``observer=`` (a :class:`pavedesign.estimation.KalmanDesign` or
``ObserverDesign`` of this design) the controller measures only the observer's signals,
``feedback = "output"``, and ``step(y_meas, r)`` applies the same law to the estimate
:math:`[\\Delta\\hat x_m; \\hat y]` of :class:`pavedesign.estimation.ObserverState`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from ..checks import (
    MeasurementGuard,
    SignalLimits,
    check_valve_limits,
    check_vector,
    first_value,
)
from ..errors import SettingsError
from ..loop import Measurement
from ..lti import apply_rows, law_rows
from .design import DMPCDesign

if TYPE_CHECKING:  # estimation imports dmpc.design: for the annotations only
    from ..estimation import ObserverDesign, ObserverState

__all__ = ["DMPCController"]


class DMPCController:
    """Unconstrained Laguerre DMPC, receding horizon (Eq. 36-39).

    Parameters
    ----------
    design
        A :class:`~pavedesign.dmpc.design.DMPCDesign` with ``dt`` set.
    clamp
        Clip the applied input to ``[u_min, u_max]`` (default ``False``: the paper's pure
        law).
    u_min, u_max
        Clamp limits (default ``design.valve_range``).
    limits
        Plausible range of the measured output and reachable references
        (:meth:`pavedesign.plant.Plant.signal_limits`, one output only): an implausible
        ``y`` is a bad sample (held like NaN), the reference is clipped to the reachable
        range.  ``None``: only non-finite samples are bad.
    observer
        An observer of this design (:func:`pavedesign.estimation.design_kalman` or
        :func:`~pavedesign.estimation.design_observer`): the controller measures only
        ``observer.measured``; ``step(y_meas, r)``.  ``None`` (default): full-state
        feedback, ``step(x_m, y, r)``.  With an observer ``clamp`` defaults to ``True``
        (the observer predicts with the voltage applied).

    Attributes
    ----------
    dt
        Sampling time (s).
    name
        ``"dmpc"`` (``"dmpc_observer"`` with an observer).
    feedback
        ``"state"``: :meth:`step` takes ``(x_m, y, r)``; ``"output"`` with an observer:
        ``step(y_meas, r)``.
    measured
        The observer's signal names (``None`` without one).

    Notes
    -----
    Non-finite input (NaN or inf in ``x_m``, ``y`` or ``r``, or a wrong size): the
    controller holds ``u(k-1)`` (clipped when ``clamp``), keeps the last valid
    ``x_m(k-1)``, never raises, and reports ``input_ok = 0`` in :meth:`telemetry`.
    The next valid sample then uses :math:`x_m(k) - x_m(k_{last})`.

    With an observer: a NaN (or implausible load) measurement skips the correction and
    the law runs on the prediction (counted in ``skipped_corrections``); a non-finite
    reference holds ``u(k-1)``, and the observer still corrects with a valid measurement
    (as :class:`~pavedesign.dmpc.ConstrainedDMPC`'s does) and predicts with a zero
    increment.
    """

    name = "dmpc"
    feedback = "state"

    def __init__(
        self,
        design: DMPCDesign,
        *,
        clamp: bool | None = None,
        u_min: float | None = None,
        u_max: float | None = None,
        limits: SignalLimits | None = None,
        observer: ObserverDesign | None = None,
    ) -> None:
        if not isinstance(design, DMPCDesign):
            raise SettingsError(f"design must be a DMPCDesign from design_dmpc(), got {design!r}")
        if design.dt is None:
            raise SettingsError(
                "design.dt is None; pass dt= to design_dmpc (or use design_for_plant) so the "
                "controller knows its sampling time"
            )
        self.design = design
        self.dt = float(design.dt)
        if observer is not None and getattr(observer, "design", None) is not design:
            raise SettingsError(
                f"observer = {observer!r} was not designed for this design; pass "
                "design_kalman(plant, design) of the same DMPCDesign"
            )
        self.observer = observer
        self.clamp = bool(observer is not None if clamp is None else clamp)
        lo = design.valve_range[0] if u_min is None else u_min
        hi = design.valve_range[1] if u_max is None else u_max
        self.u_min, self.u_max = check_valve_limits(lo, hi)
        # u = C [x_m(k-1); u(k-1)] + D [x_m(k); y; r], term by term as the generated C
        self._u_rows = law_rows(design.law())[0]
        if limits is not None and design.n_y != 1:
            raise SettingsError(
                f"limits describe one measured output; this design has {design.n_y} "
                "outputs (pass limits=None)"
            )
        self.guard = MeasurementGuard(limits, self.dt)
        self.measured: tuple[str, ...] | None = None
        self._obs: ObserverState | None = None
        if observer is not None:
            self.name = "dmpc_observer"
            self.feedback = "output"
            self.measured = tuple(observer.measured)
            self._obs = observer.runtime()
        self.reset()

    # ------------------------------------------------------------------ protocol
    def reset(self, measurement: Measurement | None = None, u0: float | np.ndarray = 0.0) -> None:
        """Start a run: ``x_m(k-1) := measurement.x``, ``u(k-1) := u0``.

        Parameters
        ----------
        measurement
            Measurement at the start of the run; ``None`` means "plant at rest": the
            first step then takes :math:`\\Delta x_m = 0`.  With an observer: its start
            signals (:meth:`~pavedesign.estimation.ObserverDesign.initial_signals`).
        u0
            Input the plant was held at (V).

        Raises
        ------
        SettingsError
            When ``u0`` or ``measurement.x`` has the wrong size or is not finite.
        """
        u = check_vector("u0", u0, self.design.n_u)
        if self.clamp:
            u = np.clip(u, self.u_min, self.u_max)
        self._u_prev: list[float] = u.tolist()
        self._x_prev: list[float] | None = None
        if self._obs is not None and self.observer is not None:
            self._obs.reset(self.observer.initial_signals(measurement))
        elif measurement is not None:
            x = check_vector("measurement.x", measurement.x, self.design.n_x)
            self._x_prev = x.tolist()
        self.guard.reset(None)  # as the C init, which takes no y0
        # telemetry of the last step: du, u_unclamped, clamped, input_ok, y_error, meas_ok
        self._tele = (0.0, float(u[0]), False, True, 0.0, True)

    def step(self, *signals: Any) -> float | np.ndarray:
        """One sample of the receding-horizon law; never raises.

        Parameters
        ----------
        *signals
            Full state: ``(x_m, y, r)``, the measured plant state ``(n,)``, the output
            and the reference (scalars or ``(n_y,)``; ``r`` held over the horizon).
            With an observer: ``(y_meas, r)``, the measured signals (a float for one,
            else in the order of :attr:`measured`; NaN, or for the controlled output a
            value the guard finds implausible, skips the correction) and the reference.

        Returns
        -------
        float or numpy.ndarray
            :math:`u(k)` (a float for one input), inside ``[u_min, u_max]`` when
            ``clamp``.
        """
        n = self.design.n_x
        u_prev, x_prev, meas_ok = self._u_prev, self._x_prev, True
        if self._obs is not None:  # the law on the estimate: x_m(k-1) = 0, x_m(k) = dx_hat
            y_meas, r_meas = signals
            r, z = self._obs.signals(y_meas, r_meas, self.guard)
            meas_ok = self._obs.correct(z)
            x_prev = [0.0] * n
            w = self._measure(self._obs.chi_hat[:n], self._obs.y_hat, r)
        else:
            w = self._measure(*signals)
        if w is None:  # a bad sample: hold u(k-1), keep x_m(k-1)
            return self._apply(u_prev, u_prev, (0.0, u_prev[0], False, False, 0.0, meas_ok))
        v = (w[:n] if x_prev is None else x_prev) + u_prev + w  # no x_m(k-1): dx = 0
        u_raw = apply_rows(self._u_rows, v)
        if not all(map(math.isfinite, u_raw)):  # overflow of finite data; be safe
            return self._apply(u_prev, u_prev, (0.0, u_prev[0], False, False, 0.0, meas_ok))
        if self._obs is None:
            self._x_prev = w[:n]  # the law's state update: x_m(k-1) := x_m(k)
        u = [min(max(ui, self.u_min), self.u_max) for ui in u_raw] if self.clamp else u_raw
        # du: the law's increment; with an observer the applied one (what it predicts with)
        du = (u if self._obs is not None else u_raw)[0] - u_prev[0]
        e = w[n] - w[n + self.design.n_y]  # y - r of the first output
        return self._apply(u, u_prev, (du, u_raw[0], u != u_raw, meas_ok, e, meas_ok))

    def _measure(self, x_m: Any, y: Any, r: Any) -> list[float] | None:
        """The guard: the law's measurement :math:`w = [x_m(k); y; r]` as floats, or
        ``None`` for a bad sample (not finite, implausible, a wrong size).  An observer's
        signals passed the guard in :meth:`~pavedesign.estimation.ObserverState.signals`."""
        n, q = self.design.n_x, self.design.n_y
        try:
            if q == 1:
                y, r = first_value(y), first_value(r)
                if self._obs is None:  # the one plausibility check
                    r, y = self.guard.reference(r), self.guard.measurement(y)
                y, r = [y], [r]
            else:
                y, r = np.ravel(y).tolist(), np.ravel(r).tolist()
            w = np.ravel(x_m).tolist() + y + r
            ok = len(w) == n + 2 * q and all(map(math.isfinite, w))
        except (TypeError, ValueError, IndexError):  # not numbers, or a wrong size
            return None
        return w if ok else None

    def _apply(self, u: list[float], u_prev: list[float], tele: tuple) -> float | np.ndarray:
        """Keep ``u`` (clipped with ``clamp``) as ``u(k-1)``, let the observer predict with
        the applied increment; the input."""
        if self.clamp:
            u = [min(max(ui, self.u_min), self.u_max) for ui in u]
        if self._obs is not None:
            self._obs.predict(np.subtract(u, u_prev))
        self._u_prev = u  # the law's state update: u(k-1) := u(k)
        self._tele = tele
        return u[0] if len(u) == 1 else np.array(u)

    @property
    def estimate(self) -> np.ndarray | None:
        """The observer's last estimate :math:`\\hat\\chi(k|k) = [\\Delta\\hat x_m; \\hat z]`
        (``None`` without an observer)."""
        return None if self._obs is None else self._obs.chi_hat.copy()

    def telemetry(self) -> dict[str, float]:
        """Last step: ``du`` (V), ``u_unclamped`` (V), ``clamped`` (0/1), ``input_ok`` (0/1),
        ``y_error`` (y - r of the first output), and the guard's ``bad_samples``,
        ``sensor_fault``, ``r_limited``.  With an observer also ``measurement_ok``
        (0/1), ``skipped_corrections`` (since the reset), the estimate ``y_hat``,
        ``dx_hat[i]`` and ``z_hat[<signal>]`` (:attr:`estimate`), and ``y_error`` is
        :math:`\\hat y - r`."""
        du, u_raw, clamped, ok, e, meas_ok = self._tele
        tele = {"du": float(du), "u_unclamped": float(u_raw), "clamped": float(clamped),
                "input_ok": float(ok), "y_error": float(e)}  # fmt: skip
        if self._obs is not None:
            tele |= {"measurement_ok": float(meas_ok)} | self._obs.telemetry()
        return tele | self.guard.telemetry()

    @property
    def u_prev(self) -> np.ndarray:
        """The input applied at the last step, :math:`u(k-1)`."""
        return np.array(self._u_prev)

    @property
    def x_prev(self) -> np.ndarray | None:
        """The last valid measured state, :math:`x_m(k-1)` (``None`` before the first)."""
        return None if self._x_prev is None else np.array(self._x_prev)

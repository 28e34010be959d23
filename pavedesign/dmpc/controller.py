"""The unconstrained receding-horizon Laguerre DMPC (paper Eq. 39, Fig. 4).

Full-state feedback as in the paper's Fig. 4: each sample the controller measures the
plant state :math:`x_m(k)` and the output :math:`y(k)` and applies

.. math::
    u(k) = u(k-1) + \\Delta u(k), \\qquad
    \\Delta u(k) = -K_x\\,(x_m(k) - x_m(k-1)) - K_y\\,(y(k) - r(k)),

evaluated from the matrices of :meth:`~pavedesign.dmpc.DMPCDesign.law` (the one
definition of the law) term by term as :func:`pavedesign.lti.apply_rows` and the
generated C do (:func:`pavedesign.lti.compile_rows`: the same sums, compiled once).

The paper's law is unclamped; ``clamp=True`` clips ``u(k)`` to the valve range and
stores the *applied* value as ``u(k-1)`` (so the increment form has no wind-up).

Output feedback (issue 15): with ``observer=`` (a
:class:`pavedesign.estimation.KalmanDesign` or ``ObserverDesign`` of this design) the
controller measures only the observer's signals, ``feedback = "output"``, and
``step(y_meas, r)`` evaluates the law of
:meth:`pavedesign.estimation.ObserverDesign.law` (the estimate replaces the state).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..checks import MeasurementGuard, SignalLimits, check_valve_limits, check_vector
from ..errors import SettingsError
from ..loop import Measurement
from ..lti import compile_rows, law_rows
from .design import DMPCDesign

if TYPE_CHECKING:  # estimation imports dmpc.design: for the annotations only
    from ..estimation import ObserverDesign

__all__ = ["DMPCController"]

_F64 = np.dtype(float)


def _first(value: object) -> float:
    """The first entry of a scalar or array as a float (the one output of a SISO loop)."""
    return float(np.ravel(np.asarray(value, dtype=float))[0])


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
        ``step(y_meas, r)`` (:meth:`step_output`).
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
        # the law of DMPCDesign.law(), evaluated term by term as the generated C code does
        u_rows, z_rows = law_rows(design.law())
        self._u_law, self._z_law = compile_rows(u_rows), compile_rows(z_rows)
        self._n, self._m, self._q = design.n_x, design.n_u, design.n_y
        self._xshape = (self._n,)
        if limits is not None and self._q != 1:
            raise SettingsError(
                f"limits describe one measured output; this design has {self._q} outputs "
                "(pass limits=None)"
            )
        self.guard = MeasurementGuard(limits, self.dt)
        self.measured: tuple[str, ...] | None = None
        if observer is not None:
            self.name = "dmpc_observer"
            self.feedback = "output"
            self.measured = tuple(observer.measured)
            self._ns = len(self.measured)
            # the guard checks the controlled output when it is measured
            self._i_guard = (
                self.measured.index(design.output_name)
                if design.output_name in self.measured
                else None
            )
            self._obs_law = tuple(map(compile_rows, law_rows(observer.law())))
            self._obs_law0 = tuple(map(compile_rows, law_rows(observer.law(correct=False))))
            self._no = int(observer.n_o)
            self._L = np.asarray(observer.L)
            self._Mrow = np.asarray(observer.M)[0]
            self.step = self.step_output  # type: ignore[method-assign, assignment]
        elif self._m == 1 and self._q == 1:
            self.step = self._step_siso  # type: ignore[method-assign, assignment]
        # telemetry of the last step (reset() sets it)
        self._tv: tuple[float | bool, ...] = ()
        self.reset()

    # ------------------------------------------------------------------ protocol
    def reset(self, measurement: Measurement | None = None, u0: float | np.ndarray = 0.0) -> None:
        """Start a run: ``x_m(k-1) := measurement.x``, ``u(k-1) := u0``.

        Parameters
        ----------
        measurement
            Measurement at the start of the run; ``None`` means "plant at rest": the
            first step then takes :math:`\\Delta x_m = 0`.
        u0
            Input the plant was held at (V).

        Raises
        ------
        SettingsError
            When ``u0`` or ``measurement.x`` has the wrong size or is not finite.
        """
        u = check_vector("u0", u0, self._m)
        if self.clamp:
            u = np.clip(u, self.u_min, self.u_max)
        # the run-time state as Python floats: u(k-1), x_m(k-1) (None: no previous state)
        self._up: list[float] = u.tolist()
        self._xp: list[float] | None = None
        if self.observer is not None:
            self._reset_observer(measurement)
            return
        if measurement is not None:
            self._xp = check_vector("measurement.x", measurement.x, self._n).tolist()
        # telemetry of the last step, (du, u_unclamped, clamped, input_ok, y_error)
        self._tv = (0.0, self._up[0], False, True, 0.0)
        self.guard.reset(None)  # as the C init, which takes no y0

    def step(
        self, x_m: np.ndarray, y: float | np.ndarray, r: float | np.ndarray
    ) -> float | np.ndarray:
        """One sample of the receding-horizon law; never raises.

        Parameters
        ----------
        x_m
            Measured plant state ``(n,)``.
        y
            Measured output (scalar or ``(n_y,)``).
        r
            Reference (scalar or ``(n_y,)``), held constant over the horizon.

        Returns
        -------
        float or numpy.ndarray
            :math:`u(k)` (a float for one input).
        """
        try:
            if self._q == 1:  # the one plausibility check (issue 20)
                r = self.guard.reference(_first(r))
                y = self.guard.measurement(_first(y))
            x = np.asarray(x_m, dtype=float).reshape(self._n)
            yv = np.asarray(y, dtype=float).reshape(self._q)
            rv = np.asarray(r, dtype=float).reshape(self._q)
            e = yv - rv
            ok = bool(np.isfinite(x).all() and np.isfinite(e).all())
        except (TypeError, ValueError, IndexError):
            ok = False
        if ok:
            # v = [z; w] = [x_m(k-1); u(k-1); x_m(k); y; r]; no previous state: dx = 0
            xl = x.tolist()
            v = [*(xl if self._xp is None else self._xp), *self._up, *xl, *yv.tolist(),
                 *rv.tolist()]  # fmt: skip
            u_raw = np.array(self._u_law(v))
            du = u_raw - np.array(self._up)
            ok = bool(np.isfinite(u_raw).all())
        if not ok:
            return self._hold()
        u = np.clip(u_raw, self.u_min, self.u_max) if self.clamp else u_raw
        self._tv = (float(du[0]), float(u_raw[0]), bool(np.any(u != u_raw)), True, float(e[0]))
        z = self._z_law(v + u.tolist())  # [x_m(k); u(k)]
        self._xp, self._up = z[: self._n], z[self._n :]
        return float(u[0]) if self._m == 1 else u.copy()

    def _step_siso(self, x_m: np.ndarray, y: float, r: float) -> float:
        """:meth:`step` for one input and one output, on Python floats; never raises.

        The same checks, law and state update as :meth:`step` (bit for bit): the guard,
        the finiteness of :math:`x_m(k)` and :math:`y - r`, the compiled rows of
        :meth:`~pavedesign.dmpc.DMPCDesign.law`, the clamp.
        """
        isfinite = math.isfinite
        try:
            guard = self.guard
            rf = guard.reference(r if isinstance(r, float) else _first(r))
            yf = guard.measurement(y if isinstance(y, float) else _first(y))
            if type(x_m) is np.ndarray and x_m.shape == self._xshape and x_m.dtype is _F64:
                xl = x_m.tolist()
            else:
                xl = np.asarray(x_m, dtype=float).reshape(self._n).tolist()
            e = yf - rf
            ok = isfinite(e) and all(map(isfinite, xl))
        except (TypeError, ValueError, IndexError):
            ok = False
        if not ok:
            return self._hold()  # type: ignore[return-value]
        # v = [z; w] = [x_m(k-1); u(k-1); x_m(k); y; r]; no previous state: dx = 0
        xp, up = self._xp, self._up
        v = (xl if xp is None else xp) + up + xl
        v.append(yf)
        v.append(rf)
        u_raw = self._u_law(v)[0]
        if not isfinite(u_raw):
            return self._hold()  # type: ignore[return-value]
        u = u_raw
        if self.clamp:
            lo, hi = self.u_min, self.u_max
            u = lo if u_raw < lo else (hi if u_raw > hi else u_raw)
        self._tv = (u_raw - up[0], u_raw, u != u_raw, True, e)
        v.append(u)
        z = self._z_law(v)  # [x_m(k); u(k)]
        n = self._n
        self._xp, self._up = z[:n], z[n:]
        return u

    def _hold(self) -> float | np.ndarray:
        """A bad sample: hold ``u(k-1)`` (clipped with ``clamp``), keep ``x_m(k-1)``."""
        u = self._up
        if self.clamp:
            u = [min(max(ui, self.u_min), self.u_max) for ui in u]
        self._up = u
        # y_error is reported as 0.0 (not NaN) on a bad sample; input_ok = 0 flags it.
        self._tv = (0.0, u[0], False, False, 0.0)
        return u[0] if self._m == 1 else np.array(u)

    # ------------------------------------------------------------------ output feedback
    def _reset_observer(self, measurement: object) -> None:
        """Observer reset: :math:`\\bar\\chi = [0; z_0]`, ``u(k-1) = u0``."""
        assert self.observer is not None  # called only with an observer
        z0 = self.observer.initial_signals(measurement)
        z0 = np.where(np.isfinite(z0), z0, 0.0)
        self._zeta = [0.0] * (self._no - self._ns) + z0.tolist() + self._up
        self._skipped = 0
        self._chi_hat = np.array(self._zeta[: self._no])
        # (du, u_unclamped, clamped, input_ok, y_error, measurement_ok) of the last step
        self._tv = (0.0, self._up[0], False, True, 0.0, True)
        self.guard.reset(None)

    def _observer_tele(self) -> dict[str, float]:
        """The observer's part of :meth:`telemetry` (the estimate after the last step)."""
        n = self._no - self._ns
        tele = {"measurement_ok": float(self._tv[5]),
                "skipped_corrections": float(self._skipped),
                "y_hat": float(self._Mrow @ self._chi_hat[n:])}  # fmt: skip
        for i in range(n):
            tele[f"dx_hat[{i}]"] = float(self._chi_hat[i])
        for j, name in enumerate(self.measured or ()):
            tele[f"z_hat[{name}]"] = float(self._chi_hat[n + j])
        return tele

    def step_output(self, y_meas: float | np.ndarray, r: float) -> float:
        """One sample of the observer-based law (output feedback); never raises.

        Parameters
        ----------
        y_meas
            The measured signals: a float for one, else an array in the order of
            :attr:`measured`.  NaN (or, for the controlled output, a value the guard
            finds implausible) skips the observer's correction (prediction only).
        r
            Reference of the controlled output.

        Returns
        -------
        float
            :math:`u(k)`, inside ``[u_min, u_max]`` when ``clamp``.
        """
        ns, no = self._ns, self._no
        try:
            rf = self.guard.reference(r if isinstance(r, float) else _first(r))
            z = np.array(y_meas, dtype=float).reshape(ns)
            if self._i_guard is not None:
                z[self._i_guard] = self.guard.measurement(float(z[self._i_guard]))
        except (TypeError, ValueError, IndexError):
            rf, z = float("nan"), np.full(ns, np.nan)
        zl = z.tolist()
        meas_ok = all(map(math.isfinite, zl))
        ok = meas_ok and math.isfinite(rf)
        u_prev = self._up[0]
        zeta = self._zeta
        if not math.isfinite(rf):
            # hold u(k-1); the observer corrects with a valid measurement, as
            # ConstrainedDMPC's does, and predicts with a zero increment (u_a = u_prev)
            u = min(max(u_prev, self.u_min), self.u_max) if self.clamp else u_prev
            self._correct(z, meas_ok)
            z_law = self._obs_law[1] if meas_ok else self._obs_law0[1]
            self._zeta = z_law(zeta + (zl if meas_ok else [0.0] * ns) + [0.0, u])
            self._up = [u]
            self._tv = (0.0, u, False, False, 0.0, meas_ok)
            return u
        u_law, z_law = self._obs_law if meas_ok else self._obs_law0
        v = zeta + (zl if meas_ok else [0.0] * ns)
        v.append(rf)
        u_raw = u_law(v)[0]
        if not math.isfinite(u_raw):  # cannot happen with finite data; be safe
            u_raw, ok = u_prev, False
        u = min(max(u_raw, self.u_min), self.u_max) if self.clamp else u_raw
        self._correct(z, meas_ok)
        v.append(u)
        self._zeta = z_law(v)
        self._up = [u]
        e = float(self._Mrow @ self._chi_hat[no - ns :]) - rf
        self._tv = (u - u_prev, u_raw, u != u_raw, ok, e, meas_ok)
        return u

    def _correct(self, z: np.ndarray, meas_ok: bool) -> None:
        """The estimate :math:`\\hat\\chi(k|k)`: the prediction corrected with ``z`` when
        every measured signal is valid, else the prediction (the correction counted as
        skipped)."""
        no, ns = self._no, self._ns
        zb = np.array(self._zeta[:no])
        if meas_ok:
            self._chi_hat = zb + self._L @ (z - zb[no - ns :])
        else:
            self._skipped += 1
            self._chi_hat = zb

    @property
    def estimate(self) -> np.ndarray | None:
        """The observer's last estimate :math:`\\hat\\chi(k|k) = [\\Delta\\hat x_m; \\hat z]`
        (``None`` without an observer)."""
        return None if self.observer is None else self._chi_hat.copy()

    def telemetry(self) -> dict[str, float]:
        """Last step: ``du`` (V), ``u_unclamped`` (V), ``clamped`` (0/1), ``input_ok`` (0/1),
        ``y_error`` (y - r of the first output), and the guard's ``bad_samples``,
        ``sensor_fault``, ``r_limited``.  With an observer also ``measurement_ok``
        (0/1), ``skipped_corrections`` (since the reset), the estimate ``y_hat``,
        ``dx_hat[i]`` and ``z_hat[<signal>]`` (:attr:`estimate`), and ``y_error`` is
        :math:`\\hat y - r`."""
        du, u_raw, clamped, ok, e = self._tv[:5]
        tele = {"du": float(du), "u_unclamped": float(u_raw), "clamped": float(clamped),
                "input_ok": float(ok), "y_error": float(e)}  # fmt: skip
        if self.observer is not None:
            tele.update(self._observer_tele())
        return dict(tele, **self.guard.telemetry())

    @property
    def u_prev(self) -> np.ndarray:
        """The input applied at the last step, :math:`u(k-1)`."""
        return np.array(self._up)

    @property
    def x_prev(self) -> np.ndarray | None:
        """The last valid measured state, :math:`x_m(k-1)` (``None`` before the first)."""
        return None if self._xp is None else np.array(self._xp)

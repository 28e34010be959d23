"""The unconstrained receding-horizon Laguerre DMPC (paper Eq. 39, Fig. 4).

Full-state feedback as in the paper's Fig. 4: each sample the controller measures the
plant state :math:`x_m(k)` and the output :math:`y(k)` and applies

.. math::
    u(k) = u(k-1) + \\Delta u(k), \\qquad
    \\Delta u(k) = -K_x\\,(x_m(k) - x_m(k-1)) - K_y\\,(y(k) - r(k)),

evaluated from the matrices of :meth:`~pavedesign.dmpc.DMPCDesign.law` (the one
definition of the law) by :func:`pavedesign.lti.apply_rows`, as the generated C does.

The paper's law is unclamped; ``clamp=True`` clips ``u(k)`` to the valve range and
stores the *applied* value as ``u(k-1)`` (so the increment form has no wind-up).
"""

from __future__ import annotations

import numpy as np

from ..checks import MeasurementGuard, SignalLimits, check_valve_limits, check_vector
from ..errors import SettingsError
from ..loop import Measurement
from ..lti import apply_rows, law_rows
from .design import DMPCDesign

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

    Attributes
    ----------
    dt
        Sampling time (s).
    name
        ``"dmpc"``.
    feedback
        ``"state"``: :meth:`step` takes ``(x_m, y, r)``.

    Notes
    -----
    Non-finite input (NaN or inf in ``x_m``, ``y`` or ``r``, or a wrong size): the
    controller holds ``u(k-1)`` (clipped when ``clamp``), keeps the last valid
    ``x_m(k-1)``, never raises, and reports ``input_ok = 0`` in :meth:`telemetry`.
    The next valid sample then uses :math:`x_m(k) - x_m(k_{last})`.
    """

    name = "dmpc"
    feedback = "state"

    def __init__(
        self,
        design: DMPCDesign,
        *,
        clamp: bool = False,
        u_min: float | None = None,
        u_max: float | None = None,
        limits: SignalLimits | None = None,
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
        self.clamp = bool(clamp)
        lo = design.valve_range[0] if u_min is None else u_min
        hi = design.valve_range[1] if u_max is None else u_max
        self.u_min, self.u_max = check_valve_limits(lo, hi)
        # the law of DMPCDesign.law(), evaluated term by term as the generated C code does
        self._u_rows, self._z_rows = law_rows(design.law())
        self._n, self._m, self._q = design.n_x, design.n_u, design.n_y
        if limits is not None and self._q != 1:
            raise SettingsError(
                f"limits describe one measured output; this design has {self._q} outputs "
                "(pass limits=None)"
            )
        self.guard = MeasurementGuard(limits, self.dt)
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
        self._u_prev = check_vector("u0", u0, self._m)
        if self.clamp:
            self._u_prev = np.clip(self._u_prev, self.u_min, self.u_max)
        self._x_prev = (
            None if measurement is None else check_vector("measurement.x", measurement.x, self._n)
        )
        self._tele = {"du": 0.0, "u_unclamped": float(self._u_prev[0]), "clamped": 0.0,
                      "input_ok": 1.0, "y_error": 0.0}  # fmt: skip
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
                r = self.guard.reference(float(np.ravel(np.asarray(r, dtype=float))[0]))
                y = self.guard.measurement(float(np.ravel(np.asarray(y, dtype=float))[0]))
            x = np.asarray(x_m, dtype=float).reshape(self._n)
            yv = np.asarray(y, dtype=float).reshape(self._q)
            rv = np.asarray(r, dtype=float).reshape(self._q)
            e = yv - rv
            ok = bool(np.isfinite(x).all() and np.isfinite(e).all())
        except (TypeError, ValueError):
            ok = False
        if ok:
            # v = [z; w] = [x_m(k-1); u(k-1); x_m(k); y; r]; no previous state: dx = 0
            xp = x if self._x_prev is None else self._x_prev
            v = [*xp.tolist(), *self._u_prev.tolist(), *x.tolist(), *yv.tolist(), *rv.tolist()]
            u_raw = np.array(apply_rows(self._u_rows, v))
            du = u_raw - self._u_prev
            ok = bool(np.isfinite(u_raw).all())
        if not ok:
            u = np.clip(self._u_prev, self.u_min, self.u_max) if self.clamp else self._u_prev
            self._u_prev = u
            # y_error is reported as 0.0 (not NaN) on a bad sample; input_ok = 0 flags it.
            self._tele = {"du": 0.0, "u_unclamped": float(u[0]), "clamped": 0.0,
                          "input_ok": 0.0, "y_error": 0.0}  # fmt: skip
            return float(u[0]) if self._m == 1 else u.copy()
        u = np.clip(u_raw, self.u_min, self.u_max) if self.clamp else u_raw
        clamped = bool(np.any(u != u_raw))
        self._tele = {
            "du": float(du[0]),
            "u_unclamped": float(u_raw[0]),
            "clamped": float(clamped),
            "input_ok": 1.0,
            "y_error": float(e[0]),
        }
        z = np.array(apply_rows(self._z_rows, v + u.tolist()))  # [x_m(k); u(k)]
        self._x_prev, self._u_prev = z[: self._n], z[self._n :]
        return float(u[0]) if self._m == 1 else u.copy()

    def telemetry(self) -> dict[str, float]:
        """Last step: ``du`` (V), ``u_unclamped`` (V), ``clamped`` (0/1), ``input_ok`` (0/1),
        ``y_error`` (y - r of the first output), and the guard's ``bad_samples``,
        ``sensor_fault``, ``r_limited``."""
        return dict(self._tele, **self.guard.telemetry())

    @property
    def u_prev(self) -> np.ndarray:
        """The input applied at the last step, :math:`u(k-1)`."""
        return self._u_prev.copy()

    @property
    def x_prev(self) -> np.ndarray | None:
        """The last valid measured state, :math:`x_m(k-1)` (``None`` before the first)."""
        return None if self._x_prev is None else self._x_prev.copy()

"""Performance metrics of sampled responses (settling time, overshoot, IAE ...)."""

from __future__ import annotations

import math

import numpy as np

from .errors import SettingsError


def _signals(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or y.shape != t.shape or t.size < 2:
        raise SettingsError(f"t and y must be 1-D of equal length >= 2, got {t.shape}, {y.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
        raise SettingsError("t and y must be finite; a NaN or inf reached the metric")
    return t, y


def settling_time(
    t: np.ndarray,
    y: np.ndarray,
    *,
    band: float = 0.02,
    y_final: float | None = None,
    y_initial: float | None = None,
) -> float:
    """Time after which ``y`` stays within ``band`` of the step size around ``y_final``.

    Parameters
    ----------
    t, y
        Sampled time (s) and response.
    band
        Relative band (0.02 is the 2 % settling time).
    y_final, y_initial
        Final and initial value; default the last and first sample.

    Returns
    -------
    float
        Settling time measured from ``t[0]``; ``math.inf`` if the response is still
        outside the band at the last sample (it did not settle in the window).

    Notes
    -----
    .. math:: t_s = \\min\\{\\tau : |y(t) - y_f| \\le \\beta |y_f - y_0| \\;\\forall t \\ge \\tau\\}
    """
    t, y = _signals(t, y)
    if not 0 < band < 1:
        raise SettingsError(f"band = {band!r} must lie in (0, 1), e.g. 0.02 for 2 %")
    yf = float(y[-1]) if y_final is None else float(y_final)
    y0 = float(y[0]) if y_initial is None else float(y_initial)
    tol = band * abs(yf - y0)
    if tol == 0:
        return 0.0
    outside = np.nonzero(np.abs(y - yf) > tol)[0]
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    if last == y.size - 1:
        return math.inf
    # linear interpolation of the last crossing into the band
    e0, e1 = abs(y[last] - yf) - tol, abs(y[last + 1] - yf) - tol
    frac = e0 / (e0 - e1) if e0 != e1 else 1.0
    return float(t[last] + frac * (t[last + 1] - t[last]) - t[0])


def overshoot_pct(y: np.ndarray, *, y_final: float, y_initial: float) -> float:
    """Peak overshoot beyond ``y_final`` in percent of the step ``y_final - y_initial``."""
    y = np.asarray(y, dtype=float)
    step = y_final - y_initial
    if step == 0:
        return 0.0
    peak = np.max((y - y_final) * np.sign(step))
    return float(max(peak, 0.0) / abs(step) * 100.0)


def iae(t: np.ndarray, e: np.ndarray) -> float:
    """Integral of the absolute error, trapezoidal rule."""
    t, e = _signals(t, e)
    return float(np.trapezoid(np.abs(e), t))


def ise(t: np.ndarray, e: np.ndarray) -> float:
    """Integral of the squared error, trapezoidal rule."""
    t, e = _signals(t, e)
    return float(np.trapezoid(e**2, t))

"""Performance metrics of sampled responses (settling time, overshoot, IAE ...)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import SettingsError

__all__ = [
    "Event",
    "detect_events",
    "iae",
    "ise",
    "overshoot_pct",
    "qp_failures",
    "relief_valve_energy",
    "relief_valve_flow",
    "rise_time",
    "saturated_share",
    "settling_time",
    "steady_state_error",
    "summarize",
    "total_variation",
]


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
    return _band_settling(t, y, yf, tol)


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


# --------------------------------------------------------------------------- step metrics
def rise_time(
    t: np.ndarray,
    y: np.ndarray,
    *,
    y_final: float,
    y_initial: float,
    low: float = 0.1,
    high: float = 0.9,
) -> float:
    """10-90 % rise time: from the first crossing of ``low`` to the first of ``high``.

    .. math::
        t_r = t\\{y \\text{ reaches } y_0 + h(y_f - y_0)\\} - t\\{y \\text{ reaches }
        y_0 + l(y_f - y_0)\\}

    Crossings are interpolated linearly between samples; works for falling steps.

    Returns
    -------
    float
        Rise time (s); ``math.inf`` if ``high`` is never reached; 0 for a zero step.
    """
    t, y = _signals(t, y)
    if not 0 <= low < high <= 1:
        raise SettingsError(f"need 0 <= low < high <= 1, got low = {low!r}, high = {high!r}")
    step = y_final - y_initial
    if step == 0:
        return 0.0
    frac = (y - y_initial) / step

    def first_crossing(level: float) -> float:
        idx = np.nonzero(frac >= level)[0]
        if idx.size == 0:
            return math.inf
        i = idx[0]
        if i == 0:
            return float(t[0])
        f0, f1 = frac[i - 1], frac[i]
        return float(t[i - 1] + (level - f0) / (f1 - f0) * (t[i] - t[i - 1]))

    t_lo, t_hi = first_crossing(low), first_crossing(high)
    return t_hi - t_lo if math.isfinite(t_hi) else math.inf


def steady_state_error(t: np.ndarray, e: np.ndarray, *, window_s: float = 5.0) -> float:
    """Mean error over the last ``window_s`` seconds (signed).

    .. math:: e_{ss} = \\frac{1}{W} \\int_{t_f - W}^{t_f} e(t)\\, dt
    """
    t, e = _signals(t, e)
    if not (math.isfinite(window_s) and window_s > 0):
        raise SettingsError(f"window_s = {window_s!r} must be > 0 s")
    i = t >= t[-1] - window_s
    if np.count_nonzero(i) < 2:
        return float(e[-1])
    return float(np.trapezoid(e[i], t[i]) / (t[i][-1] - t[i][0]))


# --------------------------------------------------------------------------- input metrics
def saturated_share(u: np.ndarray, u_min: float, u_max: float, *, tol: float = 1e-9) -> float:
    """Share (0..1) of samples at which ``u`` sits at or beyond a valve limit."""
    u = np.asarray(u, dtype=float)
    if u.size == 0:
        raise SettingsError("u is empty")
    finite = np.isfinite(u)
    at_limit = ~finite | (u <= u_min + tol) | (u >= u_max - tol)
    return float(np.count_nonzero(at_limit) / u.size)


def total_variation(u: np.ndarray) -> float:
    """Total variation of the input, a measure of its smoothness (V).

    .. math:: TV(u) = \\sum_k |u(k+1) - u(k)|
    """
    u = np.asarray(u, dtype=float)
    if u.size < 2 or not np.all(np.isfinite(u)):
        raise SettingsError("u must hold >= 2 finite samples")
    return float(np.sum(np.abs(np.diff(u))))


# --------------------------------------------------------------------------- energy (Eq. 5)
def relief_valve_flow(x: np.ndarray, k_q: float, k_c1: float) -> np.ndarray:
    """Flow through the proportional relief valve, Eq. 5 (m^3/s).

    .. math:: Q_S = k_q\\, y + k_{c1}\\, p

    ``x`` holds the states ``(x, v_x, y, v_y, p)`` of Eq. 6, shape ``(T, 5)``.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.shape[1] != 5:
        raise SettingsError(f"x must have shape (T, 5) (states of Eq. 6), got {x.shape}")
    return k_q * x[:, 2] + k_c1 * x[:, 4]


def relief_valve_energy(t: np.ndarray, x: np.ndarray, k_q: float, k_c1: float) -> float:
    """Hydraulic energy dissipated through the relief valve (J), with ``Q_S`` of Eq. 5.

    .. math:: E = \\int p\\, Q_S \\, dt = \\int p\\,(k_q y + k_{c1} p)\\, dt
    """
    t = np.asarray(t, dtype=float)
    power = np.asarray(x, dtype=float)[:, 4] * relief_valve_flow(x, k_q, k_c1)
    t, power = _signals(t, power)
    return float(np.trapezoid(power, t))


# --------------------------------------------------------------------------- summary
@dataclass(frozen=True)
class Event:
    """A change of the reference or of a disturbance, and the window that follows it.

    Attributes
    ----------
    t0, t1
        Start (the change) and end of the window (next event or end of run), s.
    r_before, r_after
        Reference before and after.
    kind
        ``"reference"`` (a set-point step) or ``"disturbance"``.
    """

    t0: float
    t1: float
    r_before: float
    r_after: float
    kind: str


def detect_events(
    t: np.ndarray, r: np.ndarray, d: np.ndarray | None = None, *, max_events: int = 10
) -> list[Event]:
    """Steps of ``r`` (and of ``d``) as :class:`Event` windows.

    A signal that changes at more than ``max_events`` samples (a ramp or the haversine
    wheel passes) has no step events: the list is empty.
    """
    t = np.asarray(t, dtype=float)
    r = np.asarray(r, dtype=float)
    dr = np.nonzero(np.abs(np.diff(r)) > 1e-12)[0] + 1
    if d is not None:
        dd = np.nonzero(np.any(np.abs(np.diff(np.asarray(d, float), axis=0)) > 0, axis=1))[0] + 1
    else:
        dd = np.array([], dtype=int)
    idx = np.union1d(dr, dd).astype(int)
    if idx.size == 0 or idx.size > max_events:
        return []
    ends = list(idx[1:]) + [t.size - 1]
    events = []
    for i, j in zip(idx, ends, strict=True):
        kind = "reference" if i in set(dr.tolist()) else "disturbance"
        events.append(Event(float(t[i]), float(t[j]), float(r[i - 1]), float(r[i]), kind))
    return events


def _band_settling(t: np.ndarray, y: np.ndarray, target: float, tol: float) -> float:
    """Time from ``t[0]`` until ``y`` stays within ``target +- tol`` (inf if it never does)."""
    outside = np.nonzero(np.abs(y - target) > tol)[0]
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    if last == y.size - 1:
        return math.inf
    # linear interpolation of the last crossing into the band
    e0, e1 = abs(y[last] - target) - tol, abs(y[last + 1] - target) - tol
    frac = e0 / (e0 - e1) if e0 != e1 else 1.0
    return float(t[last] + frac * (t[last + 1] - t[last]) - t[0])


def summarize(
    result: Any,
    *,
    k_q: float,
    k_c1: float,
    y_model: np.ndarray | None = None,
    static_power: Callable[[np.ndarray], np.ndarray] | None = None,
    band: float = 0.02,
    ss_window_s: float = 5.0,
) -> dict[str, float]:
    """All metrics of one closed-loop run (one row of ``metrics.csv``).

    Parameters
    ----------
    result
        A :class:`pavedesign.simulate.SimResult` (``t, r, y, u, x, d, telemetry``).
    k_q, k_c1
        Valve coefficients of Eq. 5 (for the energy).
    y_model
        Reference-model output to compare with (default ``result.y_model``).
    static_power
        ``static_power(r) -> p Q_S`` (W) at the equilibrium of each load ``r``; gives
        the energy above the ideal, infinitely fast tracking of ``r``.
    band
        Settling band (0.02: 2 %).  For a set-point step it is relative to the step;
        after a disturbance, relative to the set-point.
    ss_window_s
        Window of the steady-state error at the end of the run.

    Returns
    -------
    dict
        ``rise_time_s``, ``settling_time_s`` (worst over the events, from each event;
        ``inf`` if the run did not settle after an event), ``settling_lower_bound_s``
        (the same, with the length of the window for an event that did not settle),
        ``overshoot_pct`` (worst over set-point steps), ``max_deviation`` (largest
        ``|y - r|`` after a disturbance), ``steady_state_error``, ``iae``, ``ise``,
        ``iae_model``, ``ise_model`` (against the reference model, NaN without one),
        ``u_max_V``, ``u_min_V``, ``saturated_pct``, ``u_total_variation_V``,
        ``qp_failures``, ``energy_kJ``, ``energy_excess_kJ``, ``settled`` (1/0).
        Times are NaN for a scenario without step events.

    Notes
    -----
    ``qp_failures`` counts the samples whose telemetry ``qp_ok`` is 0 or whose
    ``qp_status`` is non-zero (see :func:`qp_failures`); 0 for controllers without a QP.
    """
    t = np.asarray(result.t, float)
    y = np.asarray(result.y, float)
    r = np.asarray(result.r, float)
    u = np.asarray(result.u, float)
    lo, hi = getattr(result, "valve_range", (0.0, 24.0))
    events = detect_events(t, r, getattr(result, "d", None))
    rise = []
    settle = []
    over = []
    dev = []
    for ev in events:
        i = (t >= ev.t0) & (t <= ev.t1)
        ti, yi = t[i], y[i]
        if ev.kind == "reference":
            step = ev.r_after - ev.r_before
            rise.append(rise_time(ti, yi, y_final=ev.r_after, y_initial=ev.r_before))
            settle.append(_band_settling(ti, yi, ev.r_after, band * abs(step)))
            over.append(overshoot_pct(yi, y_final=ev.r_after, y_initial=ev.r_before))
        else:
            settle.append(_band_settling(ti, yi, ev.r_after, band * abs(ev.r_after)))
            dev.append(float(np.max(np.abs(yi - ev.r_after))))
    settled = all(math.isfinite(s) for s in settle)
    # a run that did not settle after an event took at least the rest of that window
    bound = [
        (ev.t1 - ev.t0) if not math.isfinite(s) else s for ev, s in zip(events, settle, strict=True)
    ]
    row: dict[str, float] = {
        "rise_time_s": max(rise) if rise else math.nan,
        "settling_time_s": max(settle) if settle else math.nan,
        "settling_lower_bound_s": max(bound) if bound else math.nan,
        "overshoot_pct": max(over) if over else 0.0,
        "max_deviation": max(dev) if dev else 0.0,
        "steady_state_error": steady_state_error(t, r - y, window_s=ss_window_s),
        "iae": iae(t, y - r),
        "ise": ise(t, y - r),
    }
    ym = y_model if y_model is not None else getattr(result, "y_model", None)
    if ym is not None and np.all(np.isfinite(ym)):
        row["iae_model"] = iae(t, y - np.asarray(ym, float))
        row["ise_model"] = ise(t, y - np.asarray(ym, float))
    else:
        row["iae_model"] = math.nan
        row["ise_model"] = math.nan
    finite_u = u[np.isfinite(u)]
    row["u_max_V"] = float(finite_u.max()) if finite_u.size else math.nan
    row["u_min_V"] = float(finite_u.min()) if finite_u.size else math.nan
    row["saturated_pct"] = 100.0 * saturated_share(u, lo, hi)
    u_applied = getattr(result, "u_applied", None)
    u_app = np.asarray(u if u_applied is None else u_applied, float)
    row["u_total_variation_V"] = total_variation(u_app)
    row["qp_failures"] = float(qp_failures(result.telemetry))
    energy = relief_valve_energy(t, result.x, k_q, k_c1)
    row["energy_kJ"] = energy / 1e3
    if static_power is not None:
        ideal = float(np.trapezoid(np.asarray(static_power(r), float), t))
        row["energy_excess_kJ"] = (energy - ideal) / 1e3
    else:
        row["energy_excess_kJ"] = math.nan
    row["settled"] = 1.0 if settled else 0.0
    return row


def qp_failures(telemetry: dict[str, np.ndarray]) -> int:
    """Samples at which a QP-based controller reported a failed solve.

    Reads ``qp_status`` with the codes of :class:`pavedesign.dmpc.qp.QPStatus`
    (0 not run / skipped because no constraint was active, 1 solved, 2 solved
    inaccurately: usable; 3-8 max iterations, infeasible, time limit, non-finite input,
    solver error: failures, the fallback law is applied), or ``qp_ok`` (0 = failure).
    Returns 0 for a controller that reports neither.
    """
    if "qp_status" in telemetry:
        a = np.asarray(telemetry["qp_status"], float)
        a = a[np.isfinite(a)]
        return int(np.count_nonzero(a >= 3))
    if "qp_ok" in telemetry:
        a = np.asarray(telemetry["qp_ok"], float)
        a = a[np.isfinite(a)]
        return int(np.count_nonzero(a == 0))
    return 0

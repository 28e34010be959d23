"""Every metric of a closed-loop run, on one run or on a batch of runs.

One home for the performance figures of the review (:mod:`pavedesign.review`),
``pavedesign reproduce`` (:mod:`pavedesign.report`), its Monte Carlo, the tuning
evaluations (:mod:`pavedesign.tuning.evaluate`) and the benchmarks.

Single runs and batches
    Each metric has a batch form ``*_batch`` working on arrays of shape
    ``(runs, samples)`` along the last axis and returning one value per run, and a
    single-run form (the classic name: :func:`settling_time`, :func:`iae` ...) that
    checks its input and calls the batch form on one row.  The definitions are
    written once, in the batch forms.

Which grid
    Metrics are taken on the **recorded fine grid**, every :data:`RECORD_DT` = 0.01 s,
    not on the controller's samples.  The machine sees the continuous-time load: the
    plant moves between two samples of a 0.1 s controller, and its lightly damped
    modes (19.7 and 41.3 rad/s) are aliased or missed by the samples, so a settling
    time or an overshoot read from the samples is what the controller saw, not what
    the test pavement received.  ``pavedesign reproduce`` records every run on this
    grid (the plant between samples by exact ZOH) and the design review
    (:func:`pavedesign.review.design_checks`) propagates the continuous plant on the
    same grid, so the same design gives the same numbers in both.
    :func:`record_substeps` gives the number of record steps per controller sample.

Constant and periodic references
    Settling time, overshoot, rise time and steady-state error are defined for a
    window of constant reference only (after a set-point step or a disturbance step,
    :func:`detect_events`).  A reference that varies continuously (the haversine
    wheel passes) gets tracking metrics instead: RMS error, peak error and lag
    (:func:`tracking_lag`); the step metrics are then not applicable: NaN in
    :func:`summarize`, ``n/a`` in the CSV files.  An unsettled run has
    ``settling_time_s = inf`` (``inf`` in the CSV files), never a lower bound.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .checks import DEFAULT_VALVE_RANGE, check_fraction
from .errors import SettingsError

__all__ = [
    "ERROR_CAP_STEPS",
    "RECORD_DT",
    "SETTLING_BAND",
    "SETTLING_TAIL_FRACTION",
    "SETTLING_TAIL_MIN_S",
    "U_CAP",
    "Event",
    "detect_events",
    "finite_capped",
    "iae",
    "iae_batch",
    "ise",
    "ise_batch",
    "overshoot_pct",
    "overshoot_pct_batch",
    "peak_error",
    "qp_failures",
    "record_substeps",
    "recovery_time",
    "reference_gap",
    "reference_period",
    "relief_valve_energy",
    "relief_valve_energy_batch",
    "relief_valve_flow",
    "rise_time",
    "rms_error",
    "run_metrics",
    "saturated_share",
    "settling_time",
    "settling_time_batch",
    "steady_state_error",
    "steady_state_error_batch",
    "summarize",
    "total_variation",
    "total_variation_batch",
    "tracking_lag",
    "trapezoid_weights",
]

#: Half-width of the settling band, a share of the step (the 2 % band).
SETTLING_BAND = 0.02
#: Record step (s) of the fine grid on which every metric is taken (module docstring).
RECORD_DT = 0.01
#: A settling time counts only if the record goes on for at least this long after it (s) ...
SETTLING_TAIL_MIN_S = 2.0
#: ... and for at least this share of the window (whichever is longer).
SETTLING_TAIL_FRACTION = 0.1
#: Cap (V) of the command of a diverging run before its metrics are taken.
U_CAP = 1e3
#: Cap of the tracking error of a diverging run, in reference steps.
ERROR_CAP_STEPS = 10.0


def record_substeps(dt: float) -> int:
    """Record steps per controller sample: ``max(1, round(dt / RECORD_DT))``.

    A controller sampled every ``dt`` is recorded every ``dt / record_substeps(dt)``
    (0.01 s for the 0.1 s DMPC and MRAC, every sample for the 0.01 s PID).
    """
    if not (math.isfinite(dt) and dt > 0):
        raise SettingsError(f"dt = {dt!r} must be a positive number of seconds")
    return max(1, int(round(dt / RECORD_DT)))


# --------------------------------------------------------------------------- input checks
def _signals(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or y.shape != t.shape or t.size < 2:
        raise SettingsError(f"t and y must be 1-D of equal length >= 2, got {t.shape}, {y.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
        raise SettingsError("t and y must be finite; a NaN or inf reached the metric")
    return t, y


def _runs(t: np.ndarray, Y: np.ndarray, name: str = "Y") -> tuple[np.ndarray, np.ndarray]:
    """``t`` as ``(T,)`` and ``Y`` as ``(R, T)`` (a 1-D ``Y`` is one run)."""
    t = np.asarray(t, dtype=float)
    Y = np.atleast_2d(np.asarray(Y, dtype=float))
    if t.ndim != 1 or t.size < 2 or Y.ndim != 2 or Y.shape[1] != t.size:
        raise SettingsError(
            f"{name} must have shape (runs, {t.size}) for t of shape {t.shape} "
            f"(t 1-D with >= 2 samples), got {Y.shape}"
        )
    if not np.all(np.isfinite(t)):
        raise SettingsError("t must be finite")
    return t, Y


def _per_run(value: float | np.ndarray | None, default: np.ndarray, name: str) -> np.ndarray:
    if value is None:
        return default
    v = np.broadcast_to(np.asarray(value, dtype=float), default.shape)
    return np.array(v, dtype=float)


def trapezoid_weights(t: np.ndarray) -> np.ndarray:
    """Weights ``w`` of the trapezoidal rule on the grid ``t``: ``int f dt = f @ w``."""
    t = np.asarray(t, dtype=float)
    h = np.diff(t)
    w = np.zeros(t.size)
    w[:-1] += 0.5 * h
    w[1:] += 0.5 * h
    return w


def finite_capped(a: np.ndarray, cap: float | np.ndarray) -> np.ndarray:
    """``a`` clipped to ``[-cap, cap]``, NaN replaced by ``cap`` (a diverged run)."""
    a = np.asarray(a, dtype=float)
    return np.clip(np.where(np.isnan(a), cap, a), -cap, cap)


# --------------------------------------------------------------------------- settling
def settling_time_batch(
    t: np.ndarray,
    Y: np.ndarray,
    *,
    band: float = SETTLING_BAND,
    y_final: float | np.ndarray | None = None,
    y_initial: float | np.ndarray | None = None,
    tol: float | np.ndarray | None = None,
) -> np.ndarray:
    """Settling time of each run: :func:`settling_time` on the rows of ``Y``.

    Parameters
    ----------
    t
        Time ``(T,)`` (s).
    Y
        Responses ``(R, T)`` (or ``(T,)``).  A non-finite sample counts as outside the
        band.
    band, y_final, y_initial
        As :func:`settling_time`; ``y_final``/``y_initial`` scalars or ``(R,)``.
    tol
        Absolute half-width of the band (overrides ``band |y_final - y_initial|``;
        used for the band around the set-point after a disturbance).

    Returns
    -------
    numpy.ndarray
        ``(R,)``: seconds from ``t[0]``, or ``inf`` for a run that did not settle.
    """
    t, Y = _runs(t, Y)
    check_fraction("band", band, what="e.g. 0.02 for 2 %")
    R, T = Y.shape
    yf = _per_run(y_final, Y[:, -1].copy(), "y_final")
    y0 = _per_run(y_initial, Y[:, 0].copy(), "y_initial")
    half = band * np.abs(yf - y0) if tol is None else _per_run(tol, np.zeros(R), "tol")
    with np.errstate(invalid="ignore"):
        dist = np.abs(Y - yf[:, None]) - half[:, None]
        outside = ~(dist <= 0.0)  # NaN counts as outside
    any_out = outside.any(axis=1)
    last = T - 1 - np.argmax(outside[:, ::-1], axis=1)
    ts = np.zeros(R)
    ts[any_out & (last == T - 1)] = math.inf
    rows = np.nonzero(any_out & (last < T - 1))[0]
    if rows.size:
        i = last[rows]
        e0, e1 = dist[rows, i], dist[rows, i + 1]
        # linear interpolation of the last entry into the band
        with np.errstate(invalid="ignore", divide="ignore"):
            frac = np.where(np.isfinite(e0) & (e0 != e1), e0 / (e0 - e1), 1.0)
        ts[rows] = t[i] + frac * (t[i + 1] - t[i]) - t[0]
    window = t[-1] - t[0]
    need = max(SETTLING_TAIL_MIN_S, SETTLING_TAIL_FRACTION * window)
    short = (window - ts) < need - 1e-9 * max(1.0, abs(float(t[-1])))
    ts[short] = math.inf
    ts[half == 0.0] = 0.0  # a zero step is settled from the start
    return ts


def settling_time(
    t: np.ndarray,
    y: np.ndarray,
    *,
    band: float = SETTLING_BAND,
    y_final: float | None = None,
    y_initial: float | None = None,
    t_step: float | None = None,
) -> float:
    """Settling time: first time after which ``y`` stays inside the band to the end.

    The band is ``y_final +- band |y_final - y_initial|``.  The time counts only when the
    record goes on for at least ``max(SETTLING_TAIL_MIN_S, SETTLING_TAIL_FRACTION *
    window)`` (2 s, 10 % of ``t[-1] - t[0]``) after it: a response that enters the band
    just before the record ends has not been seen to settle.

    Parameters
    ----------
    t, y
        Sampled time (s) and response, one constant-reference window (the reference
        step at ``t[0]``).  Take them on the recorded fine grid (:data:`RECORD_DT`).
    band
        Relative band (0.02 is the 2 % settling time).
    y_final, y_initial
        Final and initial value; default the last sample and the first one read.
    t_step
        Time of the reference step (s): only the record from it on is read and the
        time is measured from it.  Default ``t[0]``.

    Returns
    -------
    float
        Settling time measured from ``t_step`` (the last exit from the band interpolated
        linearly between samples); ``math.inf`` if the response is outside the band at
        the end or not seen inside it long enough (never a lower bound); 0 for a zero
        step.

    Notes
    -----
    .. math::
        t_s = \\min\\{\\tau : |y(t) - y_f| \\le \\beta |y_f - y_0| \\;\\forall t \\in
        [\\tau, t_{end}]\\}, \\quad \\text{if } t_{end} - \\tau \\ge \\max(2\\,\\mathrm{s},
        0.1 (t_{end} - t_0)), \\text{ else } \\infty
    """
    t, y = _signals(t, y)
    if t_step is not None:
        keep = t >= t_step
        if not keep.any():
            raise SettingsError(
                f"t_step = {t_step!r} s lies after the record's end {t[-1]:g} s; give the "
                "time of a step inside the record"
            )
        lead = float(t[keep][0]) - float(t_step)
        t, y = t[keep], y[keep]
    else:
        lead = 0.0
    ts = settling_time_batch(t, y, band=band, y_final=y_final, y_initial=y_initial)[0]
    return float(ts) + lead


# --------------------------------------------------------------------------- step metrics
def overshoot_pct_batch(
    Y: np.ndarray, *, y_final: float | np.ndarray, y_initial: float | np.ndarray
) -> np.ndarray:
    """Overshoot of each run (rows of ``Y``), :func:`overshoot_pct`; NaN for a NaN run."""
    Y = np.atleast_2d(np.asarray(Y, dtype=float))
    R = Y.shape[0]
    yf = _per_run(y_final, np.zeros(R), "y_final")
    y0 = _per_run(y_initial, np.zeros(R), "y_initial")
    step = yf - y0
    peak = np.max((Y - yf[:, None]) * np.sign(step)[:, None], axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.maximum(peak, 0.0) / np.abs(step) * 100.0
    return np.where(step == 0.0, 0.0, out)


def overshoot_pct(y: np.ndarray, *, y_final: float, y_initial: float) -> float:
    """Peak overshoot beyond ``y_final`` in percent of the step ``y_final - y_initial``.

    .. math:: OS = 100 \\max(0, \\max_t \\operatorname{sign}(y_f - y_0)(y(t) - y_f)) /
        |y_f - y_0|

    0 for a zero step.  Defined for a constant-reference window (a set-point step).
    """
    y = np.asarray(y, dtype=float)
    return float(overshoot_pct_batch(y, y_final=y_final, y_initial=y_initial)[0])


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


def steady_state_error_batch(t: np.ndarray, E: np.ndarray, *, window_s: float = 5.0) -> np.ndarray:
    """Steady-state error of each run (rows of ``E``), :func:`steady_state_error`."""
    t, E = _runs(t, E, "E")
    if not (math.isfinite(window_s) and window_s > 0):
        raise SettingsError(f"window_s = {window_s!r} must be > 0 s")
    i = t >= t[-1] - window_s
    if np.count_nonzero(i) < 2:
        return E[:, -1].copy()
    ti = t[i]
    return E[:, i] @ trapezoid_weights(ti) / (ti[-1] - ti[0])


def steady_state_error(t: np.ndarray, e: np.ndarray, *, window_s: float = 5.0) -> float:
    """Mean error over the last ``window_s`` seconds (signed), trapezoidal rule.

    .. math:: e_{ss} = \\frac{1}{W} \\int_{t_f - W}^{t_f} e(t)\\, dt

    Defined for a run whose reference is constant over that window.
    """
    t, e = _signals(t, e)
    return float(steady_state_error_batch(t, e, window_s=window_s)[0])


# --------------------------------------------------------------------------- error integrals
def iae_batch(t: np.ndarray, E: np.ndarray) -> np.ndarray:
    """IAE of each run (rows of ``E``), :func:`iae`."""
    t, E = _runs(t, E, "E")
    return np.abs(E) @ trapezoid_weights(t)


def ise_batch(t: np.ndarray, E: np.ndarray) -> np.ndarray:
    """ISE of each run (rows of ``E``), :func:`ise`."""
    t, E = _runs(t, E, "E")
    return (E * E) @ trapezoid_weights(t)


def iae(t: np.ndarray, e: np.ndarray) -> float:
    """Integral of the absolute error, trapezoidal rule.

    .. math:: \\mathrm{IAE} = \\int |e(t)|\\,dt
    """
    t, e = _signals(t, e)
    return float(iae_batch(t, e)[0])


def ise(t: np.ndarray, e: np.ndarray) -> float:
    """Integral of the squared error, trapezoidal rule.

    .. math:: \\mathrm{ISE} = \\int e(t)^2\\,dt
    """
    t, e = _signals(t, e)
    return float(ise_batch(t, e)[0])


# --------------------------------------------------------------------------- tracking metrics
def rms_error(t: np.ndarray, e: np.ndarray) -> float:
    """Root mean square of the error over the run (trapezoidal rule).

    .. math:: e_{rms} = \\sqrt{\\frac{1}{t_f - t_0} \\int_{t_0}^{t_f} e(t)^2 dt}
    """
    t, e = _signals(t, e)
    return math.sqrt(ise(t, e) / (t[-1] - t[0]))


def peak_error(e: np.ndarray) -> float:
    """Largest absolute error of the run, :math:`\\max_t |e(t)|`."""
    e = np.asarray(e, dtype=float)
    if e.size == 0 or not np.all(np.isfinite(e)):
        raise SettingsError("e must hold finite samples")
    return float(np.max(np.abs(e)))


def reference_period(t: np.ndarray, r: np.ndarray) -> float:
    """Period of a periodic reference (s), from its autocorrelation; ``inf`` if none.

    The first local maximum of the (unbiased) autocorrelation of :math:`r - \bar r`
    after it has turned negative, if it exceeds half its value at zero lag (lags up to
    half the record).
    """
    t, r = _signals(t, r)
    x = r - np.mean(r)
    n = x.size
    f = np.fft.rfft(x, 2 * n)
    ac = np.fft.irfft(f * np.conj(f))[: n // 2] / (n - np.arange(n // 2))
    negative = np.nonzero(ac < 0)[0]
    if ac[0] <= 0 or negative.size == 0:
        return math.inf
    k1 = int(negative[0])
    a = ac[k1:]
    peak = (a[1:-1] > a[:-2]) & (a[1:-1] >= a[2:]) & (a[1:-1] > 0.5 * ac[0])
    idx = np.nonzero(peak)[0]
    return float(k1 + idx[0] + 1) * float(t[1] - t[0]) if idx.size else math.inf


def tracking_lag(
    t: np.ndarray, r: np.ndarray, y: np.ndarray, *, max_lag_s: float | None = None
) -> float:
    r"""Lag of the output behind a time-varying reference (s); negative: a lead.

    The delay :math:`\tau` (a whole number of record steps, :math:`|\tau| < \tau_{max}`)
    at which the output correlates best with the delayed reference (independent of the
    amplitude of the response):

    .. math:: \tau^* = \arg\max_{|\tau| < \tau_{max}}
        \int_{t_0 + \tau_{max}}^{t_f - \tau_{max}} (y(t) - \bar y)\,(r(t - \tau) - \bar r)\, dt

    A periodic reference defines the lag only up to its period :math:`P`
    (:func:`reference_period`): :math:`\tau_{max} = P/2`, so the lag is the one of
    smallest magnitude.

    Parameters
    ----------
    t, r, y
        Uniform time grid (s), reference and output.
    max_lag_s
        Bound of the search (default half the period of ``r``, at most a quarter of
        the record).

    Returns
    -------
    float
        The lag (s), resolved to the record step.
    """
    t, r = _signals(t, r)
    _, y = _signals(t, y)
    h = float(t[1] - t[0])
    span = float(t[-1] - t[0])
    if max_lag_s is None:
        max_lag = min(span / 4, reference_period(t, r) / 2)
    else:
        max_lag = float(max_lag_s)
    if not (math.isfinite(max_lag) and 0 < max_lag < span / 2):
        raise SettingsError(f"max_lag_s = {max_lag_s!r} must lie in (0, {span / 2:g}) s")
    K = max(1, int(math.ceil(max_lag / h - 1e-9)))
    n = y.size
    yk = y[K : n - K] - np.mean(y[K : n - K])
    rc = r - np.mean(r)
    lags = np.arange(-K + 1, K)
    corr = [float(np.dot(yk, rc[K - k : n - K - k])) for k in lags]
    return float(lags[int(np.argmax(corr))]) * h


# --------------------------------------------------------------------------- input metrics
def saturated_share(u: np.ndarray, u_min: float, u_max: float, *, tol: float = 1e-9) -> float:
    """Share (0..1) of samples at which ``u`` sits at or beyond a valve limit."""
    u = np.asarray(u, dtype=float)
    if u.size == 0:
        raise SettingsError("u is empty")
    finite = np.isfinite(u)
    at_limit = ~finite | (u <= u_min + tol) | (u >= u_max - tol)
    return float(np.count_nonzero(at_limit) / u.size)


def total_variation_batch(U: np.ndarray) -> np.ndarray:
    """Total variation of each run (rows of ``U``), :func:`total_variation`."""
    U = np.atleast_2d(np.asarray(U, dtype=float))
    return np.sum(np.abs(np.diff(U, axis=-1)), axis=-1)


def total_variation(u: np.ndarray) -> float:
    """Total variation of the input, a measure of its smoothness (V).

    .. math:: TV(u) = \\sum_k |u(k+1) - u(k)|
    """
    u = np.asarray(u, dtype=float)
    if u.ndim != 1 or u.size < 2 or not np.all(np.isfinite(u)):
        raise SettingsError("u must hold >= 2 finite samples (1-D)")
    return float(total_variation_batch(u)[0])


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


def relief_valve_energy_batch(
    t: np.ndarray, X: np.ndarray, k_q: float | np.ndarray, k_c1: float | np.ndarray
) -> np.ndarray:
    """Relief-valve energy (J) of each run, :func:`relief_valve_energy`.

    ``X`` holds the states ``(R, T, 5)`` (or ``(T, 5)``); ``k_q``, ``k_c1`` scalars or
    ``(R,)``.  A diverged run gives a non-finite energy (no check here).
    """
    t = np.asarray(t, dtype=float)
    X = np.asarray(X, dtype=float)
    if X.ndim == 2:
        X = X[None]
    if X.ndim != 3 or X.shape[1:] != (t.size, 5):
        raise SettingsError(
            f"x must have shape (runs, {t.size}, 5) (states of Eq. 6), got {X.shape}"
        )
    kq = np.reshape(np.asarray(k_q, dtype=float), (-1, 1))
    kc = np.reshape(np.asarray(k_c1, dtype=float), (-1, 1))
    p, yv = X[:, :, 4], X[:, :, 2]
    with np.errstate(over="ignore", invalid="ignore"):
        return (p * (kq * yv + kc * p)) @ trapezoid_weights(t)


def relief_valve_energy(t: np.ndarray, x: np.ndarray, k_q: float, k_c1: float) -> float:
    """Hydraulic energy dissipated through the relief valve (J), with ``Q_S`` of Eq. 5.

    .. math:: E = \\int p\\, Q_S \\, dt = \\int p\\,(k_q y + k_{c1} p)\\, dt
    """
    t = np.asarray(t, dtype=float)
    power = np.asarray(x, dtype=float)[:, 4] * relief_valve_flow(x, k_q, k_c1)
    _signals(t, power)
    return float(relief_valve_energy_batch(t, x, k_q, k_c1)[0])


# --------------------------------------------------------------------------- events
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
    """Steps of ``r`` (and of ``d``) as :class:`Event` windows of constant reference.

    A signal that changes at more than ``max_events`` samples (a ramp or the haversine
    wheel passes) has no step events: the list is empty, and the run gets tracking
    metrics instead of step metrics (:func:`summarize`).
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


# --------------------------------------------------------------------------- summary
def summarize(
    result: Any,
    *,
    k_q: float,
    k_c1: float,
    y_model: np.ndarray | None = None,
    static_power: Callable[[np.ndarray], np.ndarray] | None = None,
    band: float = SETTLING_BAND,
    ss_window_s: float = 5.0,
) -> dict[str, float]:
    """All metrics of one closed-loop run (one row of ``metrics.csv``).

    Parameters
    ----------
    result
        A :class:`pavedesign.sim.SimResult` (``t, r, y, u, x, d, telemetry``),
        recorded on the fine grid (:data:`RECORD_DT`).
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
        Step metrics, for a run whose reference is piecewise constant
        (:func:`detect_events` finds its steps): ``settling_time_s`` (worst over the
        events, each from its event, :func:`settling_time`; ``inf`` if the run did not
        settle after an event), ``rise_time_s`` (worst over the set-point steps),
        ``overshoot_pct`` (worst over the set-point steps), ``max_deviation`` (largest
        ``|y - r|`` after a disturbance), ``steady_state_error`` (mean of ``r - y`` over
        the last ``ss_window_s``), ``settled`` (1 when every event settled, else 0).
        Tracking metrics: ``rms_error``, ``peak_error`` (of ``y - r``, every run) and
        ``lag_s`` (:func:`tracking_lag`, a time-varying reference only).  Always:
        ``iae``, ``ise``, ``iae_model``, ``ise_model`` (against the reference model, NaN
        without one), ``u_max_V``, ``u_min_V``, ``saturated_pct``,
        ``u_total_variation_V``, ``qp_failures``, ``energy_kJ``, ``energy_excess_kJ``.
        A metric that does not apply is NaN (``n/a`` in the CSV files): the step
        metrics of a time-varying reference (and ``settled``), ``rise_time_s`` and
        ``overshoot_pct`` without a set-point step, ``max_deviation`` without a
        disturbance, ``lag_s`` for a piecewise constant reference.

    Notes
    -----
    ``qp_failures`` counts the samples whose telemetry ``qp_ok`` is 0 or whose
    ``qp_status`` is non-zero (see :func:`qp_failures`); 0 for controllers without a QP.
    """
    t = np.asarray(result.t, float)
    y = np.asarray(result.y, float)
    r = np.asarray(result.r, float)
    u = np.asarray(result.u, float)
    lo, hi = getattr(result, "valve_range", DEFAULT_VALVE_RANGE)
    events = detect_events(t, r, getattr(result, "d", None))
    piecewise_constant = bool(events) or float(np.ptp(r)) == 0.0
    rise, settle, over, dev = [], [], [], []
    for ev in events:
        i = (t >= ev.t0) & (t <= ev.t1)
        ti, yi = t[i], y[i]
        if ev.kind == "reference":
            rise.append(rise_time(ti, yi, y_final=ev.r_after, y_initial=ev.r_before))
            over.append(overshoot_pct(yi, y_final=ev.r_after, y_initial=ev.r_before))
            half = band * abs(ev.r_after - ev.r_before)
        else:
            dev.append(float(np.max(np.abs(yi - ev.r_after))))
            half = band * abs(ev.r_after)
        settle.append(float(settling_time_batch(ti, yi, y_final=ev.r_after, tol=half)[0]))
    nan = math.nan
    row: dict[str, float] = {
        "rise_time_s": max(rise) if rise else nan,
        "settling_time_s": max(settle) if settle else nan,
        "overshoot_pct": max(over) if over else nan,
        "max_deviation": max(dev) if dev else nan,
        "steady_state_error": (
            steady_state_error(t, r - y, window_s=ss_window_s) if piecewise_constant else nan
        ),
        "settled": (1.0 if all(math.isfinite(s) for s in settle) else 0.0) if settle else nan,
        "iae": iae(t, y - r),
        "ise": ise(t, y - r),
        "rms_error": rms_error(t, y - r),
        "peak_error": peak_error(y - r),
        "lag_s": nan if piecewise_constant else tracking_lag(t, r, y),
    }
    ym = y_model if y_model is not None else getattr(result, "y_model", None)
    if ym is not None and np.all(np.isfinite(ym)):
        row["iae_model"] = iae(t, y - np.asarray(ym, float))
        row["ise_model"] = ise(t, y - np.asarray(ym, float))
    else:
        row["iae_model"] = nan
        row["ise_model"] = nan
    finite_u = u[np.isfinite(u)]
    row["u_max_V"] = float(finite_u.max()) if finite_u.size else nan
    row["u_min_V"] = float(finite_u.min()) if finite_u.size else nan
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
        row["energy_excess_kJ"] = nan
    return row


def qp_failures(telemetry: dict[str, np.ndarray]) -> int:
    """Samples at which a QP-based controller reported a failed solve.

    Reads ``qp_status`` with the codes of :class:`pavedesign.dmpc.QPStatus`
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


# --------------------------------------------------------------------------- tuning batch
def _step_scale(R: np.ndarray) -> np.ndarray:
    """Per run (rows of ``(runs, T)``): the step ``max r - min r``, else ``max |r|``, else 1."""
    step = np.ptp(R, axis=1)
    level = np.max(np.abs(R), axis=1)
    return np.where(step > 0, step, np.where(level > 0, level, 1.0))


def reference_gap(r: np.ndarray, y: np.ndarray) -> float:
    r"""How close the output ever gets to its final reference, worst over the runs.

    .. math:: \max_{runs} \min_t \frac{|y(t) - r(T)|}{|r(T) - r(0)|}

    Parameters
    ----------
    r, y
        Reference and output, ``(R, T)`` (or ``(T,)`` for one run).

    Returns
    -------
    float
        A run without a step counts 0; a run that is nowhere finite counts as never
        reaching (``inf``, capped at :data:`ERROR_CAP_STEPS` steps).
    """
    r2, y2 = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (r, y))
    step = np.abs(r2[:, -1] - r2[:, 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        gap = np.abs(y2 - r2[:, -1:]) / step[:, None]
    closest = np.min(np.where(np.isfinite(gap), gap, np.inf), axis=1)
    return float(np.max(np.where(step > 0, np.minimum(closest, ERROR_CAP_STEPS), 0.0)))


def run_metrics(
    t: np.ndarray,
    r: np.ndarray,
    y: np.ndarray,
    u: np.ndarray,
    *,
    valve_range: tuple[float, float],
    window_s: float,
    y_ref: np.ndarray | None = None,
    x: np.ndarray | None = None,
    k_q: float | np.ndarray | None = None,
    k_c1: float | np.ndarray | None = None,
    saturated: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Per-run metrics of ``R`` runs at once (rows of ``(R, T)`` arrays), all finite.

    The objectives and constraints of the tuning (:mod:`pavedesign.tuning.evaluate`),
    built from the batch metrics above.  A diverging run (an unstable design) has
    non-finite signals: its error is capped at :data:`ERROR_CAP_STEPS` reference steps
    and its command at :data:`U_CAP` before integration, so that it gives finite,
    clearly bad values and never a NaN.

    .. math::
        \\mathrm{IAE}_i = \\int |y_i - r_i|\\,dt,\\quad
        \\mathrm{TV}_i = \\sum_k |u_i(k+1) - u_i(k)|,\\quad
        \\mathrm{tracking}_i = \\max_{t \\ge T - T_w} \\frac{|y_i - y_{ref,i}|}{|\\Delta r_i|}

    Parameters
    ----------
    t
        Time ``(T,)`` (s).
    r, y, u
        Reference, output and command, ``(R, T)`` (or ``(T,)`` for one run).
    valve_range
        ``(u_min, u_max)`` (V).
    window_s
        Final window of the tracking criterion (s).
    y_ref
        What the output should track (default ``r``; the MRAC's ``y_m``).
    x
        States ``(R, T, 5)`` for the relief-valve energy (Eq. 5); ``None``: no energy.
    k_q, k_c1
        Valve coefficients of Eq. 5 (scalars or ``(R,)``), with ``x``.
    saturated
        ``(R, T)`` flags of a saturated valve, for ``saturated_late``.

    Returns
    -------
    dict
        ``iae``, ``ise`` (:func:`iae_batch`, :func:`ise_batch`), ``tv``
        (:func:`total_variation_batch`), ``u_peak``, ``u_low``, ``voltage`` (excess
        beyond the range, fraction of the range), ``tracking``, ``diverged`` (0/1), and
        ``energy`` (kJ, :func:`relief_valve_energy_batch`) with ``x``,
        ``saturated_late`` (share) with ``saturated``; each ``(R,)`` and finite.
    """
    t = np.asarray(t, dtype=float)
    r2, y2, u2 = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (r, y, u))
    if not (r2.shape == y2.shape == u2.shape and r2.shape[-1] == t.size):
        raise SettingsError(
            f"r, y, u must share the shape (R, {t.size}); got {r2.shape}, {y2.shape}, {u2.shape}"
        )
    lo, hi = (float(v) for v in valve_range)
    scale = _step_scale(r2)
    cap = (ERROR_CAP_STEPS * scale)[:, None]
    late = t >= t[-1] - float(window_s)
    ref = r2 if y_ref is None else np.atleast_2d(np.asarray(y_ref, dtype=float))
    with np.errstate(invalid="ignore", over="ignore"):
        finite = np.isfinite(y2).all(axis=1) & np.isfinite(u2).all(axis=1)
        all_finite = bool(finite.all())
        # the caps change only diverged runs; skip their copies when there is none
        e = y2 - r2
        if not all_finite:
            e = np.where(np.isnan(e), cap, e)
        np.clip(e, -cap, cap, out=e)
        in_cap = all_finite and float(np.max(np.abs(u2))) <= U_CAP
        uc = u2 if in_cap else finite_capped(u2, U_CAP)
        dev = np.abs(y2[:, late] - ref[:, late])
        if not all_finite:
            dev = np.where(np.isnan(dev), np.inf, dev)
    out = {
        "iae": iae_batch(t, e),
        "ise": ise_batch(t, e),
        "tv": total_variation_batch(uc),
        "u_peak": np.max(uc, axis=1),
        "u_low": np.min(uc, axis=1),
        "tracking": np.minimum(np.max(dev, axis=1) / scale, ERROR_CAP_STEPS),
    }
    out["voltage"] = np.maximum(out["u_peak"] - hi, lo - out["u_low"]) / (hi - lo)
    out["diverged"] = (~finite).astype(float)
    if saturated is not None:
        sat = np.atleast_2d(np.asarray(saturated, dtype=float)) > 0.5
        out["saturated_late"] = np.mean(sat[:, late], axis=1)
    if x is not None:
        if k_q is None or k_c1 is None:
            raise SettingsError("the energy needs k_q and k_c1 (Eq. 5) with the states x")
        energy = relief_valve_energy_batch(t, x, k_q, k_c1) / 1e3
        out["energy"] = np.where(np.isfinite(energy), np.minimum(energy, 1e12), 1e12)
    return out


def recovery_time(
    t: np.ndarray, y: np.ndarray, y_ref: np.ndarray, *, t_fault: float, band: float
) -> float:
    """Time after a fault until ``y`` stays within ``band`` of ``y_ref``.

    .. math:: T_{rec} = \\sup\\{t \\ge t_f : |y(t) - y_{ref}(t)| > \\text{band}\\} - t_f

    0 when ``y`` never leaves the band after ``t_fault``; ``inf`` when it is still
    outside it at the last record (not recovered within the run).

    Parameters
    ----------
    t, y, y_ref
        Time (s), the faulted signal and the signal it must return to (the fault-free
        run, or the MRAC's reference model), one entry per record.
    t_fault
        Time of the fault (s).
    band
        Half-width of the band (same unit as ``y``), > 0.
    """
    t, y, y_ref = (np.asarray(a, dtype=float).ravel() for a in (t, y, y_ref))
    if not (t.shape == y.shape == y_ref.shape) or not (math.isfinite(band) and band > 0):
        raise SettingsError(
            f"recovery_time needs t, y, y_ref of one shape (got {t.shape}, {y.shape}, "
            f"{y_ref.shape}) and band > 0 (got {band!r})"
        )
    after = t >= t_fault
    out = after & ~(np.abs(y - y_ref) <= band)  # NaN counts as outside
    if not out.any():
        return 0.0
    last = int(np.flatnonzero(out)[-1])
    if last == t.size - 1:
        return math.inf
    return float(t[last + 1] - t_fault)

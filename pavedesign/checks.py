"""Argument checks shared by the designs, the controllers and the tuning search spaces.

Each check returns the validated value (as ``float``, ``int`` or an array) and raises
an error of :mod:`pavedesign.errors` whose message names the field, the value and the
fix.  Design parameters raise :class:`~pavedesign.errors.DesignError`, run-time
settings :class:`~pavedesign.errors.SettingsError` (``error=`` selects it where one
check serves both).  A tuning search space (:mod:`pavedesign.tuning.spaces`) calls the
same checks on the values it may propose, so a space admits exactly the designs the
design functions accept.

This module imports nothing of pavedesign but :mod:`pavedesign.errors`.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from .errors import DesignError, PavedesignError, SettingsError

__all__ = [
    "DEFAULT_FAULT_AFTER",
    "DEFAULT_SENSOR_MARGIN",
    "DEFAULT_VALVE_RANGE",
    "MeasurementGuard",
    "SignalLimits",
    "check_Np",
    "check_choice",
    "check_finite",
    "check_fraction",
    "check_limit_vector",
    "check_covariance",
    "check_laguerre_parameters",
    "check_measured_signals",
    "check_ms_max",
    "check_observer_poles",
    "check_pid_gains",
    "check_positive",
    "check_positive_int",
    "check_r_w",
    "check_reference_model",
    "check_sampling_time",
    "check_scenario_loads",
    "check_scenario_times",
    "check_valve_limits",
    "check_vector",
    "first_value",
]


def _is_real(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def check_positive(
    name: str,
    value: object,
    *,
    allow_zero: bool = False,
    error: type[PavedesignError] = SettingsError,
    what: str = "",
) -> float:
    """``value`` as a float; raise unless a finite number ``> 0`` (``>= 0`` with ``allow_zero``).

    Parameters
    ----------
    name
        Field name for the message.
    value
        The value to check.
    allow_zero
        Accept 0.
    error
        Error class raised (default :class:`~pavedesign.errors.SettingsError`).
    what
        Unit or meaning added to the message (``"s"``, ``"Eq. 18"``).

    Raises
    ------
    PavedesignError
        Of class ``error``, naming ``name`` and ``value``.
    """
    ok = _is_real(value) and math.isfinite(float(value))  # type: ignore[arg-type]
    ok = ok and (float(value) >= 0 if allow_zero else float(value) > 0)  # type: ignore[arg-type]
    if not ok:
        need = "a finite number >= 0" if allow_zero else "a positive finite number"
        raise error(f"{name} = {value!r} must be {need}" + (f" ({what})" if what else ""))
    return float(value)  # type: ignore[arg-type]


def check_positive_int(
    name: str,
    value: object,
    *,
    minimum: int = 1,
    error: type[PavedesignError] = SettingsError,
    what: str = "",
) -> int:
    """``value`` as an int; raise unless an integer ``>= minimum`` (``what``: its meaning)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or int(value) < minimum:
        raise error(
            f"{name} = {value!r} must be an integer >= {minimum}" + (f" ({what})" if what else "")
        )
    return int(value)


def check_fraction(
    name: str,
    value: object,
    *,
    allow_zero: bool = False,
    error: type[PavedesignError] = SettingsError,
    what: str = "",
) -> float:
    """``value`` as a float; raise unless a finite fraction in ``(0, 1)`` (``[0, 1)`` with
    ``allow_zero``) -- a tolerance, a spread or a rate (``what``: its meaning or an example)."""
    v = float(value) if _is_real(value) else math.nan  # type: ignore[arg-type]
    if not (0 <= v < 1 if allow_zero else 0 < v < 1):
        interval = "[0, 1)" if allow_zero else "(0, 1)"
        raise error(
            f"{name} = {value!r} must be a fraction in {interval}" + (f", {what}" if what else "")
        )
    return v


def check_ms_max(value: object, *, error: type[PavedesignError] = DesignError) -> float:
    """The bound on the maximum sensitivity :math:`M_s` (MIGO): a finite number ``> 1``."""
    v = float(value) if _is_real(value) else math.nan  # type: ignore[arg-type]
    if not (math.isfinite(v) and v > 1.0):
        raise error(f"ms_max = {value!r} must be > 1 (1.4 is the MIGO choice)")
    return v


def check_choice(
    name: str,
    value: object,
    choices: Iterable[str],
    *,
    error: type[PavedesignError] = SettingsError,
    what: str = "",
) -> str:
    """``value`` if it is one of the names ``choices``; raise naming the field otherwise.

    Parameters
    ----------
    name
        Field name for the message.
    value
        The value to check.
    choices
        The admissible names (a mapping's keys, a tuple ...).
    error
        Error class raised (default :class:`~pavedesign.errors.SettingsError`).
    what
        Meaning added to the message (``"aggregation over the plants"``).

    Raises
    ------
    PavedesignError
        Of class ``error``: ``"name = 'x'; choose one of ['a', 'b']"``.
    """
    names = list(choices)
    if not isinstance(value, str) or value not in names:
        raise error(f"{name} = {value!r}; choose one of {names}" + (f" ({what})" if what else ""))
    return value


#: The valve range (V) of a design or controller built without a plant: the paper's
#: 0-24 V servo valve (a plant's own range comes from its model file).
DEFAULT_VALVE_RANGE: tuple[float, float] = (0.0, 24.0)


def first_value(value: object) -> float:
    """The first entry of a scalar or array as a float (the one output of a SISO loop)."""
    if isinstance(value, float):
        return float(value)
    return float(np.ravel(np.asarray(value, dtype=float))[0])


def check_valve_limits(
    u_min: object,
    u_max: object,
    *,
    name: str = "",
    error: type[PavedesignError] = SettingsError,
) -> tuple[float, float]:
    """The valve range ``(u_min, u_max)`` as floats: finite volts with ``u_min < u_max``.

    Parameters
    ----------
    u_min, u_max
        Lower and upper voltage (V).
    name
        Field that holds the pair (``"valve_range"``); default: the two fields
        ``u_min`` and ``u_max``.
    error
        Error class raised (default :class:`~pavedesign.errors.SettingsError`).

    Raises
    ------
    PavedesignError
        Of class ``error``: a limit is not a finite number, or ``u_min >= u_max``.
    """
    where = f"{name} = ({u_min!r}, {u_max!r})" if name else f"u_min = {u_min!r}, u_max = {u_max!r}"
    fix = "the valve range needs finite u_min < u_max (e.g. 0 and 24 V)"
    try:
        lo, hi = float(u_min), float(u_max)  # type: ignore[arg-type]
    except (TypeError, ValueError) as e:
        raise error(f"{where} must be numbers (V); {fix}") from e
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise error(f"{where} must be finite (V); {fix}")
    if lo >= hi:
        if name:
            raise error(f"{where}: u_min = {lo!r} V >= u_max = {hi!r} V; {fix}")
        raise error(f"u_min = {lo!r} V >= u_max = {hi!r} V; {fix}")
    return lo, hi


def check_vector(
    name: str,
    value: object,
    n: int,
    *,
    error: type[PavedesignError] = SettingsError,
) -> np.ndarray:
    """A finite float vector of length ``n``; raise naming the field otherwise."""
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as e:
        raise error(f"{name} = {value!r} must be {n} finite numbers") from e
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise error(f"{name} = {value!r} must be {n} finite numbers")
    return arr


def check_finite(name: str, value: object, *, error: type[PavedesignError] = DesignError) -> float:
    """``value`` as a float; raise ``error`` naming ``name`` unless it is finite."""
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as e:
        raise error(f"{name} = {value!r} must be finite") from e
    if not math.isfinite(v):
        raise error(f"{name} = {value!r} must be finite")
    return v


def check_sampling_time(
    dt: object, *, optional: bool = False, error: type[PavedesignError] = DesignError
) -> float | None:
    """The sampling time ``dt`` (s): a positive finite number (or ``None`` when ``optional``).

    Raises
    ------
    PavedesignError
        Of class ``error`` (default :class:`~pavedesign.errors.DesignError`).
    """
    if dt is None and optional:
        return None
    if not (_is_real(dt) and math.isfinite(float(dt)) and float(dt) > 0):  # type: ignore[arg-type]
        tail = " or None" if optional else ""
        raise error(f"dt = {dt!r} must be a positive finite number of seconds{tail}")
    return float(dt)  # type: ignore[arg-type]


def check_limit_vector(name: str, value: object, size: int, default: float) -> np.ndarray:
    """A limit per channel: ``None`` (``default`` everywhere), one number, or ``size`` numbers.

    Raises
    ------
    SettingsError
        For another number of entries or a value that is not finite.
    """
    if value is None:
        return np.full(size, default)
    arr = np.array(value, dtype=float).ravel()
    if arr.size == 1:
        arr = np.full(size, arr[0])
    if arr.size != size:
        raise SettingsError(f"{name} has {arr.size} entries; give one number or {size}")
    if not np.all(np.isfinite(arr)):
        raise SettingsError(f"{name} = {value!r} must be finite (or None for no limit)")
    return arr


# --------------------------------------------------------------------------- DMPC design
def check_laguerre_parameters(a: object, N: object, *, name: str = "") -> tuple[float, int]:
    """Validate a Laguerre pole ``a`` and a number of functions ``N`` (Eq. 26-30).

    Parameters
    ----------
    a
        Pole of the network, ``0 <= a < 1``.
    N
        Number of functions, an integer ``>= 1``.
    name
        Suffix used in error messages (for instance ``"[1]"`` for the second input).

    Returns
    -------
    tuple of (float, int)
        The validated ``(a, N)``.

    Raises
    ------
    DesignError
        When ``a`` is not a finite number in ``[0, 1)`` or ``N`` not an integer ``>= 1``.
    """
    if not _is_real(a) or not math.isfinite(float(a)):  # type: ignore[arg-type]
        raise DesignError(f"a{name} = {a!r} must be a finite real number with 0 <= a < 1")
    a = float(a)  # type: ignore[arg-type]
    if not 0.0 <= a < 1.0:
        raise DesignError(
            f"a{name} = {a!r} is outside 0 <= a < 1; the Laguerre pole must lie inside the "
            "unit circle (a = 1 makes beta = 1 - a^2 = 0), e.g. a = 0.5 as in the paper"
        )
    if isinstance(N, bool) or not isinstance(N, numbers.Integral):
        raise DesignError(f"N{name} = {N!r} must be an integer >= 1 (number of Laguerre functions)")
    if int(N) < 1:
        raise DesignError(f"N{name} = {N!r} must be >= 1 (number of Laguerre functions)")
    return a, int(N)


def check_r_w(value: object, name: str = "r_w") -> float:
    """The weight ``r_w`` of ``R_L = r_w I`` (Eq. 33): a finite number ``> 0``.

    Raises
    ------
    DesignError
        Naming ``name``; ``r_w > 0`` keeps :math:`\\Omega` positive definite.
    """
    if not _is_real(value):
        raise DesignError(f"{name} = {value!r} must be a positive finite number")
    v = float(value)  # type: ignore[arg-type]
    if not (math.isfinite(v) and v > 0.0):
        raise DesignError(
            f"{name} = {value!r} must be > 0 and finite: it is the weight R_L = r_w I of the "
            "Laguerre coefficients and keeps Omega positive definite (e.g. r_w = 1.0)"
        )
    return v


def check_Np(Np: object) -> int:
    """The prediction horizon ``Np`` (samples): an integer ``>= 1``.

    Raises
    ------
    DesignError
        Otherwise.
    """
    if isinstance(Np, bool) or not isinstance(Np, numbers.Integral) or int(Np) < 1:
        raise DesignError(f"Np = {Np!r} must be an integer >= 1 (prediction horizon in samples)")
    return int(Np)


# --------------------------------------------------------------------------- MRAC, PID
def check_reference_model(t_s: object, rho: object) -> tuple[float, float]:
    """Settling time ``t_s`` (s) and damping ``rho`` of the reference model (Eq. 23), both > 0.

    Raises
    ------
    DesignError
        Naming the field that is not a positive finite number.
    """
    for name, v in (("t_s", t_s), ("rho", rho)):
        if not (_is_real(v) and math.isfinite(float(v)) and float(v) > 0):  # type: ignore[arg-type]
            raise DesignError(f"{name} = {v!r} must be a positive finite number (Eq. 23)")
    return float(t_s), float(rho)  # type: ignore[arg-type]


def check_pid_gains(Kp: object, Ki: object, Kd: object, Tf: object) -> None:
    """PID gains: finite, ``Kp, Ki, Kd >= 0`` and the derivative filter ``Tf > 0`` (s).

    Raises
    ------
    SettingsError
        Naming the gain and the reason (negative gains destabilise the loop, since the
        valve voltage raises the load).
    """
    for name, v in (("Kp", Kp), ("Ki", Ki), ("Kd", Kd), ("Tf", Tf)):
        if not (_is_real(v) and math.isfinite(float(v))):  # type: ignore[arg-type]
            raise SettingsError(f"PID gain {name} = {v!r} must be a finite number")
    if float(Ki) < 0 or float(Kd) < 0 or float(Kp) < 0:  # type: ignore[arg-type]
        raise SettingsError(
            f"PID gains must be >= 0 (got Kp = {Kp}, Ki = {Ki}, Kd = {Kd}); "
            "the valve voltage raises the load, so negative gains destabilise the loop"
        )
    if float(Tf) <= 0:  # type: ignore[arg-type]
        raise SettingsError(f"Tf = {Tf!r} s must be > 0 (derivative filter)")


# --------------------------------------------------------------------------- scenarios
def check_scenario_times(**times: object) -> None:
    """Each keyword a time of a scenario (s): a finite number ``>= 0``."""
    for name, value in times.items():
        if not (_is_real(value) and math.isfinite(float(value)) and float(value) >= 0):  # type: ignore[arg-type]
            raise SettingsError(f"{name} = {value!r} must be a finite time >= 0 s")


def check_scenario_loads(**loads: object) -> None:
    """Each keyword a load of a scenario (t): a finite number."""
    for name, value in loads.items():
        if not (_is_real(value) and math.isfinite(float(value))):  # type: ignore[arg-type]
            raise SettingsError(f"{name} = {value!r} must be a finite load (t)")


# --------------------------------------------------------------------------- measurements
#: Consecutive bad samples after which a controller reports ``sensor_fault = 1``.
#: Ten samples: 0.1 s for the PID at 100 Hz, 1 s for the MRAC and the DMPCs at 10 Hz --
#: long enough that one spike or a short dropout is not a fault, short enough that a
#: dead sensor is reported before the held voltage has moved the load much.
DEFAULT_FAULT_AFTER: int = 10

#: Default widening of the load sensor's plausible range beyond the reachable range
#: ``static_load(u_min)..static_load(u_max)``, as a fraction of that span (25 %: about
#: 2 t for the paper's plant, far above noise and transient overshoot, far below a
#: 20 t spike or a 1e308 garbage word).  The model file's ``[sensors.load]`` sets it.
DEFAULT_SENSOR_MARGIN: float = 0.25


@dataclass(frozen=True)
class SignalLimits:
    """Plausible measurement range and reachable references of one loop.

    Attributes
    ----------
    y_min, y_max
        Plausible range of the measured output (t for the load): a sample outside it is
        a bad sample, handled like NaN.
    r_min, r_max
        Range of references the plant can reach at the valve limits
        (``static_load(u_min)..static_load(u_max)``); references are clipped to it.
    rate_max
        Largest plausible ``|dy/dt|`` (t/s) between plausible samples; ``inf``: no rate
        check.
    fault_after
        Consecutive bad samples after which the controller reports a sensor fault.

    Raises
    ------
    SettingsError
        For a range that is empty or not finite, a ``rate_max <= 0`` or ``fault_after < 1``.
    """

    y_min: float
    y_max: float
    r_min: float = -math.inf
    r_max: float = math.inf
    rate_max: float = math.inf
    fault_after: int = DEFAULT_FAULT_AFTER

    def __post_init__(self) -> None:
        lo, hi = self.y_min, self.y_max
        if not (_is_real(lo) and _is_real(hi) and math.isfinite(lo) and math.isfinite(hi)):
            raise SettingsError(
                f"measurement range (y_min, y_max) = ({lo!r}, {hi!r}) must be finite numbers "
                "(t); give the sensor's plausible range ([sensors.load] of the model file)"
            )
        if not float(lo) < float(hi):
            raise SettingsError(
                f"measurement range y_min = {lo!r} >= y_max = {hi!r}; give y_min < y_max"
            )
        for name, v in (("r_min", self.r_min), ("r_max", self.r_max)):
            if not _is_real(v) or math.isnan(float(v)):
                raise SettingsError(f"{name} = {v!r} must be a number (t; +-inf: no limit)")
        if not float(self.r_min) < float(self.r_max):
            raise SettingsError(
                f"reference range r_min = {self.r_min!r} >= r_max = {self.r_max!r}; give "
                "the reachable loads at the valve limits, r_min < r_max"
            )
        if not (_is_real(self.rate_max) and float(self.rate_max) > 0):
            raise SettingsError(
                f"rate_max = {self.rate_max!r} must be > 0 (t/s; math.inf: no rate check)"
            )
        check_positive_int("fault_after", self.fault_after, what="consecutive bad samples")


class MeasurementGuard:
    """The one measurement plausibility check every controller runs.

    Each sample, :meth:`measurement` passes the measured output through unchanged when
    it is plausible and returns NaN otherwise, so the controller takes its NaN path
    (hold the last output, integrate and adapt nothing).  A sample is bad when it is
    not finite, lies outside ``[y_min, y_max]``, or moves from the last plausible sample
    by more than ``rate_max`` times the time since it.  :meth:`reference` clips the
    reference to ``[r_min, r_max]`` (a non-finite reference passes unchanged: the
    controller's own fallback handles it).  Nothing raises.

    Parameters
    ----------
    limits
        The ranges; ``None``: only non-finite samples are bad and references are not
        limited (a controller built without a plant).
    dt
        Sampling time (s), for the rate check.

    Notes
    -----
    Telemetry (:meth:`telemetry`): ``bad_samples`` (bad samples since the reset),
    ``sensor_fault`` (1 while the last ``fault_after`` or more samples were all bad;
    the next plausible sample clears it), ``r_limited`` (1 when the last reference was
    clipped).  The generated C runs the same rule (``pave_<x>_guard`` in each wrapper).
    """

    def __init__(self, limits: SignalLimits | None, dt: float) -> None:
        if limits is not None and not isinstance(limits, SignalLimits):
            raise SettingsError(f"limits = {limits!r} must be a SignalLimits or None")
        self.limits = limits
        self.dt = check_positive("dt", dt)
        lim = limits
        self._y_lo = -math.inf if lim is None else float(lim.y_min)
        self._y_hi = math.inf if lim is None else float(lim.y_max)
        self._r_lo = -math.inf if lim is None else float(lim.r_min)
        self._r_hi = math.inf if lim is None else float(lim.r_max)
        self._rate = math.inf if lim is None else float(lim.rate_max)
        self._k = DEFAULT_FAULT_AFTER if lim is None else int(lim.fault_after)
        self.reset()

    def reference_range(self) -> tuple[float, float]:
        """``(r_min, r_max)`` (``-inf, inf`` without limits)."""
        return self._r_lo, self._r_hi

    def reset(self, y0: float | None = None) -> None:
        """Forget the counters; ``y0`` (if plausible) is the last plausible sample."""
        self.bad_samples = 0
        self.bad_run = 0
        self.r_limited = False
        self._y_last: float | None = None
        if y0 is not None and self.plausible(y0):
            self._y_last = float(y0)

    @property
    def fault_after(self) -> int:
        """Consecutive bad samples after which :attr:`fault` is set."""
        return self._k

    @property
    def fault(self) -> bool:
        """Whether the last ``fault_after`` samples or more were all bad."""
        return self.bad_run >= self._k

    def plausible(self, y: float) -> bool:
        """Whether ``y`` lies in the plausible range (no rate check, nothing counted)."""
        y = float(y)
        return math.isfinite(y) and self._y_lo <= y <= self._y_hi

    def measurement(self, y: float) -> float:
        """``y`` when plausible, NaN otherwise (and the bad sample counted)."""
        y = float(y)
        ok = math.isfinite(y) and self._y_lo <= y <= self._y_hi
        if ok and math.isfinite(self._rate) and self._y_last is not None:
            ok = abs(y - self._y_last) <= self._rate * self.dt * (self.bad_run + 1)
        if not ok:
            self.bad_samples += 1
            self.bad_run += 1
            return math.nan
        self.bad_run = 0
        self._y_last = y
        return y

    def reference(self, r: float) -> float:
        """``r`` clipped to the reachable range (``r_limited`` set when it was clipped)."""
        r = float(r)
        if not math.isfinite(r):
            self.r_limited = False
            return r
        lim = min(max(r, self._r_lo), self._r_hi)
        self.r_limited = lim != r
        return lim

    def telemetry(self) -> dict[str, float]:
        """``bad_samples``, ``sensor_fault`` (0/1), ``r_limited`` (0/1) as floats."""
        return {
            "bad_samples": float(self.bad_samples),
            "sensor_fault": float(self.fault),
            "r_limited": float(self.r_limited),
        }


def check_measured_signals(measured: object, known: Sequence[str]) -> tuple[str, ...]:
    """The measured signals as a tuple of names; raise unless each is a known output.

    Parameters
    ----------
    measured
        One name or a sequence of names (the observer's ``measured``).
    known
        The plant's output names (:meth:`pavedesign.plant.Plant.output_names`).

    Raises
    ------
    DesignError
        For an empty selection, a repeated name or an unknown signal (the message lists
        the known ones).
    """
    raw = (measured,) if isinstance(measured, str) else measured
    names: tuple[str, ...]
    try:
        names = tuple(raw)  # type: ignore[arg-type]
    except TypeError:
        names = ()
    if not names or not all(isinstance(n, str) for n in names):
        raise DesignError(
            f"measured = {measured!r} must name one or more measured signals, e.g. "
            f"('load_t',); choose from {list(known)}"
        )
    unknown = [n for n in names if n not in known]
    if unknown:
        raise DesignError(
            f"measured signal {unknown[0]!r} is not an output of the plant; choose from "
            f"{list(known)}"
        )
    if len(set(names)) != len(names):
        raise DesignError(f"measured = {names!r} names a signal twice; give each once")
    return names


def check_covariance(name: str, value: object, size: int, *, definite: bool) -> np.ndarray:
    """A noise covariance as a symmetric ``(size, size)`` array; raise unless it is
    positive definite (``definite``) or positive semi-definite.

    Raises
    ------
    DesignError
        For a wrong shape, a non-finite entry, an asymmetric matrix or a negative (or,
        with ``definite``, zero) eigenvalue; the message gives the smallest eigenvalue.
    """
    arr = np.array(value, dtype=float)
    if arr.shape != (size, size):
        raise DesignError(f"{name} has shape {arr.shape}; expected ({size}, {size})")
    if not np.all(np.isfinite(arr)):
        raise DesignError(f"{name} contains NaN or inf; every entry must be finite")
    scale = max(float(np.abs(arr).max()), 1e-300)
    if np.abs(arr - arr.T).max() > 1e-12 * scale:
        raise DesignError(f"{name} is not symmetric; give a covariance matrix (W = W^T)")
    arr = (arr + arr.T) / 2.0
    low = float(np.linalg.eigvalsh(arr).min())
    if low <= 0.0 if definite else low < -1e-12 * scale:
        need = "positive definite" if definite else "positive semi-definite"
        raise DesignError(
            f"{name} is not {need} (smallest eigenvalue {low:.6g}); give "
            + (
                "a positive standard deviation for every measured signal"
                if definite
                else "a covariance with no negative eigenvalue, or a positive input variance"
            )
        )
    return arr


def check_observer_poles(poles: object, size: int) -> np.ndarray:
    """Observer poles as a complex array of ``size``; raise unless inside the unit disc.

    Raises
    ------
    DesignError
        For the wrong number, a non-finite value, or a pole with ``|p| >= 1``.
    """
    try:
        p = np.atleast_1d(np.asarray(poles, dtype=complex)).ravel()
    except (TypeError, ValueError):
        p = np.zeros(0, dtype=complex)
    if p.size != size:
        raise DesignError(
            f"poles = {poles!r}: give {size} observer poles (n + n_s for the augmented model)"
        )
    if not np.all(np.isfinite(p)):
        raise DesignError(f"poles = {poles!r} must be finite")
    bad = p[np.abs(p) >= 1.0]
    if bad.size:
        raise DesignError(
            f"observer pole {bad[0]:.6g} lies outside the unit disc (|p| = "
            f"{abs(bad[0]):.6g}); a discrete observer needs |p| < 1, e.g. 0.8"
        )
    if np.any(p.imag != 0):
        real = p.real if np.allclose(np.sort_complex(p), np.sort_complex(p.conj())) else None
        if real is None:
            raise DesignError(f"poles = {poles!r}: complex poles must come in conjugate pairs")
    return p

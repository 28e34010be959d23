"""Search spaces of the tuning studies: frozen dataclasses over Optuna's distributions.

A field holds a :class:`FloatRange`, :class:`IntRange` or :class:`Choice` -- Optuna's
``FloatDistribution``, ``IntDistribution`` and ``CategoricalDistribution``
(:meth:`SearchSpace.distributions`), drawn by ``suggest_*`` (:meth:`SearchSpace.suggest`)
and swept by ``GridSampler`` (:meth:`SearchSpace.grid`) -- or a plain number (**fixed**).
Change a space with :func:`dataclasses.replace` or from ``--space`` text
(:meth:`SearchSpace.with_overrides`, :func:`parse_spec`)::

    space = DMPCSpace().with_overrides({"r_w": "0.01:10:log", "dt": "0.1"})

Optuna checks a specification's form; the space checks every value it may propose with
the design's own checks (:mod:`pavedesign.checks`, e.g. ``0 <= a < 1``, Eq. 26), so a space
that could propose an impossible design raises :class:`~pavedesign.errors.SettingsError`
at once.  The default ranges and why: ``docs/tuning.md``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import partial
from typing import TYPE_CHECKING, Any, ClassVar, TypeVar, Union

import numpy as np

from ..checks import (
    check_laguerre_parameters,
    check_Np,
    check_pid_gains,
    check_positive,
    check_positive_int,
    check_r_w,
    check_reference_model,
    check_sampling_time,
)
from ..defaults import default_parameters
from ..errors import PavedesignError, SettingsError
from ._optuna import optuna  # (Optuna's import warning in Jupyter filtered)

if TYPE_CHECKING:  # typing.TypeIs is Python >= 3.13; only mypy reads this annotation
    from typing_extensions import TypeIs

__all__ = [
    "Choice",
    "ConstrainedDMPCObserverSpace",
    "ConstrainedDMPCSpace",
    "DMPCObserverSpace",
    "DMPCSpace",
    "FloatRange",
    "IntRange",
    "MRACSpace",
    "PIDSpace",
    "ParamSpec",
    "SearchSpace",
    "parse_spec",
]

BaseDistribution = optuna.distributions.BaseDistribution
CategoricalDistribution = optuna.distributions.CategoricalDistribution
FloatDistribution = optuna.distributions.FloatDistribution
IntDistribution = optuna.distributions.IntDistribution
_D = TypeVar("_D", bound=BaseDistribution)


def _optuna(spec: object, make: Callable[[], _D], fix: str) -> _D:
    """Optuna's distribution of ``spec`` (its ``ValueError`` as :class:`SettingsError`).

    Optuna admits a range of one value; a search space wants a plain number for that."""
    try:
        dist = make()
    except (TypeError, ValueError) as e:
        raise SettingsError(f"{spec!r}: {str(e).rstrip('.')}; {fix}") from e
    if dist.single():
        raise SettingsError(f"{spec!r} holds a single value; give a plain number to fix it")
    return dist


def _grid(dist: BaseDistribution, points: int) -> list[Any]:
    """``points`` values of a numeric distribution from ``low`` to ``high`` (geometric when
    ``log``; for integers the admissible ones nearest to them), all choices of a
    categorical one."""
    if isinstance(dist, CategoricalDistribution):
        return list(dist.choices)
    if isinstance(dist, IntDistribution):
        vals = np.arange(dist.low, dist.high + 1, dist.step)
        idx = np.unique(np.round(np.linspace(0, vals.size - 1, points)).astype(int))
        return [int(v) for v in vals[idx]]
    assert isinstance(dist, FloatDistribution)
    make = np.geomspace if dist.log else np.linspace
    return [float(v) for v in np.clip(make(dist.low, dist.high, points), dist.low, dist.high)]


def _suggest(trial: Any, name: str, dist: BaseDistribution) -> Any:
    """``dist`` drawn through the trial's public ``suggest_*`` method."""
    if isinstance(dist, CategoricalDistribution):
        return trial.suggest_categorical(name, dist.choices)
    assert isinstance(dist, FloatDistribution | IntDistribution)
    suggest = trial.suggest_int if isinstance(dist, IntDistribution) else trial.suggest_float
    return suggest(name, dist.low, dist.high, step=dist.step, log=dist.log)


def _text(value: object) -> str:
    """A value as ``--space`` text (floats as ``%g``)."""
    return f"{value:g}" if isinstance(value, float) else str(value)


@dataclass(frozen=True)
class FloatRange:
    """A continuous parameter on ``[low, high]`` (Optuna's ``FloatDistribution``)."""

    low: float
    """Lower bound."""
    high: float
    """Upper bound (``> low``)."""
    log: bool = False
    """Sample uniformly in ``log`` (needs ``low > 0``); grids are then geometric."""

    def __post_init__(self) -> None:
        self.distribution()

    def distribution(self) -> FloatDistribution:
        """``FloatDistribution(low, high, log=log)``."""
        fix = "give low < high, and low > 0 with log=True"
        return _optuna(self, lambda: FloatDistribution(self.low, self.high, log=self.log), fix)

    def __str__(self) -> str:
        return f"{self.low:g}:{self.high:g}" + (":log" if self.log else "")


@dataclass(frozen=True)
class IntRange:
    """An integer parameter ``low, low + step, ..., <= high`` (Optuna's ``IntDistribution``)."""

    low: int
    """Lower bound."""
    high: int
    """Upper bound (``>= low + step``; Optuna lowers it to the last admissible value)."""
    step: int = 1
    """Spacing of the admissible values (``1`` with ``log``)."""
    log: bool = False
    """Sample uniformly in ``log`` (needs ``low >= 1``)."""

    def __post_init__(self) -> None:
        self.distribution()

    def distribution(self) -> IntDistribution:
        """``IntDistribution(low, high, log=log, step=step)``."""
        fix = "give low < high, step >= 1, and low >= 1 and step = 1 with log=True"
        make = partial(IntDistribution, self.low, self.high, log=self.log, step=self.step)
        return _optuna(self, make, fix)

    def __str__(self) -> str:
        step = f":{self.step}" if self.step != 1 else ""
        return f"{self.low}:{self.high}{step}" + (":log" if self.log else "")


@dataclass(frozen=True)
class Choice:
    """One of a few values (Optuna's ``CategoricalDistribution``)."""

    options: tuple[float | int, ...]
    """The values, at least two different ones (give a plain number to fix a parameter)."""

    def __init__(self, *values: float | int) -> None:
        if len(values) == 1 and isinstance(values[0], list | tuple):
            values = tuple(values[0])
        object.__setattr__(self, "options", tuple(values))
        if len(set(values)) < 2:
            raise SettingsError(
                f"Choice{tuple(values)!r} needs at least two different values; "
                "give a plain number to fix the parameter"
            )

    def distribution(self) -> CategoricalDistribution:
        """``CategoricalDistribution(options)``."""
        return CategoricalDistribution(self.options)

    def __str__(self) -> str:
        return ",".join(_text(v) for v in self.options)


#: A parameter specification: a range, a choice, or a fixed number.
ParamSpec = Union[FloatRange, IntRange, Choice, float, int]  # noqa: UP007 (runtime alias)


#: The design's own check of one parameter value (:mod:`pavedesign.checks`): it raises a
#: :class:`~pavedesign.errors.PavedesignError` naming the field for an inadmissible one.
Check = Callable[[object], object]


def _check(name: str, check: Check, value: object) -> None:
    """Raise :class:`SettingsError` naming ``name`` when the design rejects ``value``."""
    try:
        check(value)
    except PavedesignError as e:
        raise SettingsError(
            f"{e}; change the search space so that every value of {name} is admissible"
        ) from e


def _one(check: Callable[..., object], field: str, **others: object) -> Callable[[object], object]:
    """``check`` applied to the value of ``field``, with admissible values for ``others``."""
    return lambda v: check(**{**others, field: v})


def _is_fixed(spec: object) -> TypeIs[float | int]:
    return not isinstance(spec, FloatRange | IntRange | Choice)


def parse_spec(text: str, *, integer: bool, name: str = "parameter") -> ParamSpec:
    """Parse a ``--space`` specification.

    Parameters
    ----------
    text
        ``low:high`` / ``low:high:log`` (range), ``low:high:step`` (integer range),
        ``v1,v2,...`` (choice) or ``v`` (fixed value).
    integer
        Whether the parameter is an integer.
    name
        Parameter name for error messages.

    Returns
    -------
    FloatRange, IntRange, Choice, float or int

    Raises
    ------
    SettingsError
        For text that is none of these forms, or a range Optuna rejects.
    """
    s = str(text).strip()
    conv = int if integer else float
    parts = [p.strip() for p in s.split(":")]
    log = len(parts) == 3 and parts[2].lower() == "log"
    try:
        if len(parts) == 2 or log:
            rng = IntRange if integer else FloatRange
            return rng(conv(parts[0]), conv(parts[1]), log=log)  # type: ignore[arg-type]
        if len(parts) == 3 and integer:
            return IntRange(int(parts[0]), int(parts[1]), step=int(parts[2]))
        if len(parts) == 1 and "," in s:
            return Choice(*(conv(p.strip()) for p in s.split(",") if p.strip()))
        if len(parts) == 1:
            return conv(s)
        raise ValueError(s)
    except SettingsError as e:
        raise SettingsError(f"{name} = {text!r}: {e}") from e
    except ValueError as e:
        steps = f", {name}=low:high:step" if integer else ""
        raise SettingsError(
            f"cannot read {name} = {text!r}; write {name}=low:high, {name}=low:high:log"
            f"{steps}, {name}=v1,v2,... or {name}=value"
        ) from e


@dataclass(frozen=True)
class SearchSpace:
    """Common behaviour of the search-space dataclasses (see the module docstring).

    Subclasses are frozen dataclasses whose fields are :data:`ParamSpec`; they set the
    class variables ``checks`` (the design's :data:`Check` of each field) and ``integers``
    (the integer fields).  The base is a field-less frozen dataclass itself, so that
    ``dataclasses.fields`` and ``dataclasses.replace`` apply to ``self`` here.
    """

    checks: ClassVar[Mapping[str, Check]] = {}
    integers: ClassVar[frozenset[str]] = frozenset()

    def __post_init__(self) -> None:
        for name, spec in self.parameters().items():
            if not _is_fixed(spec):
                if name in self.integers and isinstance(spec, FloatRange):
                    raise SettingsError(f"{name} = {spec!r} is an integer; use IntRange")
                for v in _grid(spec.distribution(), 2):  # a range's two ends, every choice
                    _check(name, self.checks[name], v)
                continue
            if name in self.integers and isinstance(spec, float) and spec.is_integer():
                object.__setattr__(self, name, spec := int(spec))
            _check(name, self.checks[name], spec)

    def parameters(self) -> dict[str, ParamSpec]:
        """Every field and its specification."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def fixed(self) -> dict[str, float | int]:
        """The fields held at a fixed value."""
        return {k: v for k, v in self.parameters().items() if _is_fixed(v)}

    def distributions(self) -> dict[str, BaseDistribution]:
        """Optuna's distribution of every searched field (what each trial records)."""
        return {k: v.distribution() for k, v in self.parameters().items() if not _is_fixed(v)}

    def describe(self) -> dict[str, str]:
        """Each field as ``--space`` text (stored with the study)."""
        return {k: _text(v) for k, v in self.parameters().items()}

    def check_point(self, point: Mapping[str, object]) -> dict[str, float | int]:
        """``point`` (a value for every field), validated with the design's own checks.

        Raises
        ------
        SettingsError
            For a missing or unknown field, or a value the design rejects.
        """
        names = list(self.parameters())
        if sorted(point) != sorted(names):
            raise SettingsError(
                f"point {dict(point)!r} of {type(self).__name__} must give exactly {names}"
            )
        for name in names:
            _check(name, self.checks[name], point[name])
        return dict(point)  # type: ignore[arg-type]

    def suggest(self, trial: Any) -> dict[str, float | int]:
        """Every searched field drawn from its distribution by the trial's
        ``suggest_float`` / ``suggest_int`` / ``suggest_categorical``, with the fixed ones:
        the parameters of the design (checked by :meth:`check_point`)."""
        drawn = {k: _suggest(trial, k, d) for k, d in self.distributions().items()}
        return self.check_point({k: drawn.get(k, v) for k, v in self.parameters().items()})

    def grid(self, points: int = 3) -> dict[str, list[float | int]]:
        """Grid for Optuna's ``GridSampler``: ``points`` values per range, all choices.

        Raises
        ------
        SettingsError
            When ``points < 2`` or no field is searched.
        """
        points = check_positive_int("grid points", points, minimum=2)
        grid = {k: _grid(d, points) for k, d in self.distributions().items()}
        if not grid:
            raise SettingsError("every parameter of the search space is fixed; nothing to sweep")
        return grid

    def grid_size(self, points: int = 3) -> int:
        """Number of points of :meth:`grid`."""
        return math.prod(len(v) for v in self.grid(points).values())

    def with_overrides(self, overrides: Mapping[str, str | ParamSpec]) -> SearchSpace:
        """A copy with some fields replaced; text values are read by :func:`parse_spec`.

        Raises
        ------
        SettingsError
            For an unknown field name or an unreadable / inadmissible specification.
        """
        changes: dict[str, Any] = {}
        for name, value in overrides.items():
            if name not in self.checks:
                raise SettingsError(
                    f"unknown parameter {name!r} for {type(self).__name__}; "
                    f"choose from {list(self.parameters())}"
                )
            if isinstance(value, str):
                value = parse_spec(value, integer=name in self.integers, name=name)
            changes[name] = value
        return dataclasses.replace(self, **changes)


# --------------------------------------------------------------------------- spaces
#: The defaults of :mod:`pavedesign.defaults` that the spaces hold fixed.
_DEFAULT = {name: default_parameters(name) for name in ("dmpc_constrained", "mrac", "pid")}
_DMPC_CHECKS: dict[str, Check] = {
    "a": _one(check_laguerre_parameters, "a", N=1),
    "N": _one(check_laguerre_parameters, "N", a=0.0),
    "Np": check_Np,
    "r_w": check_r_w,
    "dt": check_sampling_time,
}
#: design_kalman's check of the process-noise variance (finite, > 0).
_PROCESS_NOISE = partial(check_positive, "process_noise", what="variance q of design_kalman, V^2")
#: Default range of the observer's noise ratio: the process-noise variance ``q`` (V^2) of
#: :func:`pavedesign.estimation.design_kalman` against the fixed default transducer noise.
_PROCESS_NOISE_RANGE = FloatRange(1e-6, 1e-2, log=True)


@dataclass(frozen=True)
class DMPCSpace(SearchSpace):
    """Search space of the Laguerre DMPC (paper Eq. 28-39, Table II: a = 0.5, N = 5, Np = 120),
    wide enough to hold designs beyond the valve's 0-24 V range and sluggish ones."""

    checks: ClassVar[Mapping[str, Check]] = _DMPC_CHECKS
    integers: ClassVar[frozenset[str]] = frozenset({"N", "Np"})

    a: ParamSpec = FloatRange(0.0, 0.9)
    """Laguerre pole ``a`` (Eq. 26-30); ``a = 0`` is the classical DMPC."""
    N: ParamSpec = IntRange(1, 8)
    """Number of Laguerre functions ``N`` (Table II's "N_C = 5")."""
    Np: ParamSpec = IntRange(20, 200, step=10)
    """Prediction horizon ``Np`` in samples (Table II: 120)."""
    r_w: ParamSpec = FloatRange(1e-3, 10.0, log=True)
    """Weight of the Laguerre coefficients, ``R_L = r_w I`` (V^-2 t^2 in the units used)."""
    dt: ParamSpec = Choice(0.01, 0.02, 0.05, 0.1, 0.2)
    """Sampling time (s); a choice so that the discrete plant models are cached."""


@dataclass(frozen=True)
class ConstrainedDMPCSpace(DMPCSpace):
    """Search space of the constrained DMPC: the DMPC's and the constraint window."""

    checks: ClassVar[Mapping[str, Check]] = {
        **_DMPC_CHECKS,
        "window": partial(check_positive_int, "window", what="constraint window N_w, samples"),
    }
    integers: ClassVar[frozenset[str]] = frozenset({"N", "Np", "window"})

    window: ParamSpec = _DEFAULT["dmpc_constrained"]["window"]
    """Constraint window ``N_w`` (samples) of :class:`~pavedesign.dmpc.ConstrainedDMPC`."""


@dataclass(frozen=True)
class DMPCObserverSpace(DMPCSpace):
    """Search space of the load-only output-feedback DMPC (``tune dmpc --observer``): the
    DMPC's and the Kalman filter's process-noise variance ``q``
    (:func:`pavedesign.estimation.design_kalman`, :math:`W = q B_o B_o^T`).

    With the measurement noise fixed at the default transducer's, ``q`` is the filter's
    noise ratio: a larger ``q`` gives a faster, more noise-sensitive estimate
    (``docs/tuning.md``, "Output feedback").
    """

    checks: ClassVar[Mapping[str, Check]] = {**_DMPC_CHECKS, "process_noise": _PROCESS_NOISE}

    process_noise: ParamSpec = _PROCESS_NOISE_RANGE
    """Process-noise variance ``q`` (V^2) of the Kalman filter (log-uniform by default)."""


@dataclass(frozen=True)
class ConstrainedDMPCObserverSpace(ConstrainedDMPCSpace):
    """Search space of the constrained output-feedback DMPC
    (``tune dmpc_constrained --observer``): :class:`ConstrainedDMPCSpace`'s and the Kalman
    filter's process-noise variance ``q`` (as :class:`DMPCObserverSpace`)."""

    checks: ClassVar[Mapping[str, Check]] = {
        **ConstrainedDMPCSpace.checks,
        "process_noise": _PROCESS_NOISE,
    }

    process_noise: ParamSpec = _PROCESS_NOISE_RANGE
    """Process-noise variance ``q`` (V^2) of the Kalman filter (log-uniform by default)."""


def _rate(name: str, what: str) -> Check:
    """The MRAC's check of an adaptation rate (>= 0)."""
    return partial(check_positive, name, allow_zero=True, what=what)


def _gain(name: str) -> Check:
    """:class:`~pavedesign.pid.PIDGains`' check of one gain, the others admissible."""
    return _one(check_pid_gains, name, Kp=0.0, Ki=0.0, Kd=0.0, Tf=1.0)


@dataclass(frozen=True)
class MRACSpace(SearchSpace):
    """Search space of the Lyapunov MRAC (Eq. 9-23; Table II: t_s = 20 s, rho = 1); the rates
    span the stable region of ``docs/mrac.md`` and beyond (at dt = 0.1 s the loop loses
    stability near gamma_1 = 1)."""

    checks: ClassVar[Mapping[str, Check]] = {
        "gamma_1": _rate("gamma_1", "adaptation rate of Eq. 18"),
        "gamma_2": _rate("gamma_2", "adaptation rate of Eq. 19"),
        "t_s": _one(check_reference_model, "t_s", rho=1.0),
        "rho": _one(check_reference_model, "rho", t_s=1.0),
        "gamma_0": _rate("gamma_0", "rate of the adaptive bias"),
        "dt": partial(check_positive, "dt", what="sampling time, s"),
    }

    gamma_1: ParamSpec = FloatRange(1e-3, 2.0, log=True)
    """Adaptation rate ``gamma_1`` of Eq. 18 (V/(t^2 s))."""
    gamma_2: ParamSpec = FloatRange(1e-4, 1.0, log=True)
    """Adaptation rate ``gamma_2`` of Eq. 19 (V/(t^2 s))."""
    t_s: ParamSpec = FloatRange(5.0, 30.0)
    """Settling time of the reference model, Eq. 23 (s)."""
    rho: ParamSpec = FloatRange(0.6, 1.5)
    """Damping ratio of the reference model, Eq. 23."""
    gamma_0: ParamSpec = _DEFAULT["mrac"]["gamma_0"]
    """Rate of the adaptive bias ``theta_0`` (V/(t s)); fixed by default."""
    dt: ParamSpec = _DEFAULT["mrac"]["dt"]
    """Sampling time (s); fixed by default."""


@dataclass(frozen=True)
class PIDSpace(SearchSpace):
    """Search space of the PID baseline (:class:`~pavedesign.pid.PID`) around the MIGO
    tuning (``K_p = 0, K_i = 0.63, K_d = 0.0044`` at dt = 0.01 s), where ``M_s <= 1.4`` holds."""

    checks: ClassVar[Mapping[str, Check]] = {
        **{k: _gain(k) for k in ("Kp", "Ki", "Kd", "Tf")},
        "dt": MRACSpace.checks["dt"],
    }

    Kp: ParamSpec = FloatRange(0.0, 0.05)
    """Proportional gain (V/t)."""
    Ki: ParamSpec = FloatRange(0.01, 1.0, log=True)
    """Integral gain (V/(t s))."""
    Kd: ParamSpec = FloatRange(0.0, 0.01)
    """Derivative gain on the measurement (V s/t)."""
    Tf: ParamSpec = _DEFAULT["pid"]["Tf"]
    """Derivative filter time constant (s); fixed by default."""
    dt: ParamSpec = _DEFAULT["pid"]["dt"]
    """Sampling time (s); fixed by default (a 100 Hz PLC loop)."""

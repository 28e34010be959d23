"""Model files (TOML) -> validated, SI-valued parameters.

A model file holds every physical parameter of the plant with the value used, its
unit, a description and the value and unit exactly as the paper prints them, plus
the valve's input range, the load range, the machine's physical ranges (``[ranges]``,
checked by :func:`pavedesign.audit.operating_points`) and a ``[corrections]`` section that
gives the reason for every deviation from the print.  ``[meta] structure`` names the
plant's equations (:data:`pavedesign.equations.STRUCTURES`): ``"table_i"`` (the default,
``models/apt_load_system.toml``) or ``"physical"`` (``models/apt_physical.toml``).

Validation raises :class:`~pavedesign.errors.ModelFileError` (or its subclass
:class:`~pavedesign.errors.UnitDimensionError`) naming the file, the field, the value
and the fix.  Nothing is accepted silently.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any

import pint

from .checks import DEFAULT_SENSOR_MARGIN
from .errors import ModelFileError, UnitDimensionError
from .units import ureg

__all__ = [
    "Correction",
    "LIMIT_RULES",
    "ModelSpec",
    "PARAMETER_RULES",
    "PHYSICAL_PARAMETER_RULES",
    "RANGE_RULES",
    "STRUCTURE_RULES",
    "ParameterRule",
    "SensorSpec",
    "available_models",
    "model_directories",
    "read_model_file",
    "resolve_model_path",
]


@dataclass(frozen=True)
class ParameterRule:
    """What a parameter must be: its SI unit and its sign."""

    si_unit: str
    kind: str
    positive: bool = True
    integer: bool = False


#: Expected dimension (as an SI unit) and sign of every parameter of Eq. 6.
PARAMETER_RULES: dict[str, ParameterRule] = {
    "M": ParameterRule("kg", "mass"),
    "m": ParameterRule("kg", "mass"),
    "K_Q": ParameterRule("m^2/s", "flow constant"),
    "K_l": ParameterRule("m^3/(s*Pa)", "leakage coefficient", positive=False),
    "V_b": ParameterRule("m^3", "volume"),
    "beta_e": ParameterRule("Pa", "bulk modulus"),
    "k_e": ParameterRule("N/m", "stiffness"),
    "A_2": ParameterRule("m^2", "area"),
    "B_c": ParameterRule("N*s/m", "damping coefficient", positive=False),
    "k_q": ParameterRule("m^2/s", "flow constant"),
    "k_c1": ParameterRule("m^3/(s*Pa)", "discharge coefficient", positive=False),
    "A": ParameterRule("m^2", "area"),
    "B_s": ParameterRule("N*s/m", "damping coefficient", positive=False),
    "k_s": ParameterRule("N/m", "stiffness"),
    "k_v": ParameterRule("Pa/V", "valve gain"),
    "Q_B": ParameterRule("m^3/s", "pump flow", positive=False),
    "n_cylinders": ParameterRule("dimensionless", "count", integer=True),
}

#: Parameters of the physical nonlinear plant (:data:`pavedesign.equations.PHYSICAL_EQUATIONS`).
PHYSICAL_PARAMETER_RULES: dict[str, ParameterRule] = {
    **{k: PARAMETER_RULES[k] for k in ("M", "m", "V_b", "beta_e", "A_2", "B_c", "A", "B_s")},
    **{k: PARAMETER_RULES[k] for k in ("k_s", "k_v", "Q_B", "n_cylinders", "K_l")},
    "C_d": ParameterRule("dimensionless", "discharge coefficient"),
    "w": ParameterRule("m", "orifice width"),
    "rho": ParameterRule("kg/m^3", "density"),
    "p_cr": ParameterRule("Pa", "laminar transition pressure"),
    "y_max": ParameterRule("m", "spool travel"),
    "x_max": ParameterRule("m", "stroke"),
    "x_c": ParameterRule("m", "contact position"),
    "k_c": ParameterRule("N/m", "stiffness"),
    "c_c": ParameterRule("N*s/m", "damping coefficient", positive=False),
    "k_stop_x": ParameterRule("N/m", "stiffness"),
    "c_stop_x": ParameterRule("N*s/m", "damping coefficient", positive=False),
    "k_stop_y": ParameterRule("N/m", "stiffness"),
    "c_stop_y": ParameterRule("N*s/m", "damping coefficient", positive=False),
    "eps_x": ParameterRule("m", "regularisation width"),
    "eps_y": ParameterRule("m", "regularisation width"),
    "eps_f": ParameterRule("N", "regularisation width"),
}

#: Parameter rules of each plant structure (the keys of ``pavedesign.equations.STRUCTURES``).
STRUCTURE_RULES: dict[str, dict[str, ParameterRule]] = {
    "table_i": PARAMETER_RULES,
    "physical": PHYSICAL_PARAMETER_RULES,
}

#: The limits a model file declares, with the SI unit of each.
LIMIT_RULES: dict[str, str] = {"valve_voltage": "V", "load": "N"}


@dataclass(frozen=True)
class RangeRule:
    """A physical range a model file may declare: the quantity's SI unit and whether it
    may be negative (a pump, relief or leakage flow may not)."""

    si_unit: str
    description: str
    signed: bool = False


#: The quantities of ``[ranges]``: every state, and every flow term of Eq. 4-5.
RANGE_RULES: dict[str, RangeRule] = {
    "piston_stroke": RangeRule("m", "piston displacement x", signed=True),
    "piston_velocity": RangeRule("m/s", "piston velocity v_x", signed=True),
    "spool_travel": RangeRule("m", "spool displacement y", signed=True),
    "spool_velocity": RangeRule("m/s", "spool velocity v_y", signed=True),
    "pressure": RangeRule("Pa", "system pressure p", signed=True),
    "pump_flow": RangeRule("m^3/s", "pump flow Q_B"),
    "relief_flow": RangeRule("m^3/s", "relief valve flow Q_S"),
    "leakage_flow": RangeRule("m^3/s", "leakage flow K_l p"),
    "piston_flow": RangeRule("m^3/s", "the cylinder's flow term", signed=True),
}

_TOP_KEYS = (
    "meta", "parameters", "limits", "ranges", "plausible", "sensors", "corrections", "notes"
)  # fmt: skip
_RANGE_KEYS = ("description", "min", "max", "unit", "per")
_PLAUSIBLE_KEYS = ("description", "min", "max", "unit")
_SENSOR_KEYS = ("description", "margin", "min", "max", "unit", "rate_max", "rate_unit")
_PARAM_KEYS = ("description", "value", "unit", "printed_value", "printed_unit", "source")
_LIMIT_KEYS = ("description", "min", "max", "unit", "printed")
_CORRECTION_KEYS = ("printed", "used", "reason")
_META_KEYS = ("name", "title", "source", "structure")


@dataclass(frozen=True)
class Correction:
    """A documented deviation from the printed paper."""

    name: str
    printed: str
    used: str
    reason: str


@dataclass(frozen=True)
class SensorSpec:
    """The load sensor's plausible range (``[sensors.load]`` of a model file).

    Attributes
    ----------
    margin
        Widening of the reachable load range (``static_load`` at the valve limits) as a
        fraction of its span, or ``None`` when ``range`` is given.
    range
        Explicit plausible range ``(min, max)`` in newton, or ``None`` (use ``margin``).
    rate_max
        Largest plausible ``|dF/dt|`` in N/s, or ``None`` (no rate check).
    """

    margin: float | None = DEFAULT_SENSOR_MARGIN
    range: tuple[float, float] | None = None
    rate_max: float | None = None


@dataclass(frozen=True)
class ModelSpec:
    """Validated content of a model file, all values in SI.

    Attributes
    ----------
    name, path
        Model name and the file it was read from.
    as_printed
        ``True`` when the printed values and units were used instead of the
        corrected ones.
    params
        Parameter name -> SI magnitude (the values the equations use).
    units
        Parameter name -> the unit the values were given in (corrected or printed).
    printed
        Parameter name -> ``(value, unit)`` exactly as printed.
    descriptions
        Parameter name -> description.
    valve_range
        ``(v_min, v_max)`` in volt.
    load_range
        ``(F_min, F_max)`` of the total load in newton.
    corrections
        Name -> :class:`Correction`.
    structure
        The plant's equations, a key of :data:`pavedesign.equations.STRUCTURES`.
    ranges
        Quantity of :data:`RANGE_RULES` -> ``(min, max)`` in SI, from ``[ranges]``.
    plausible
        Parameter or limit name -> its plausible ``(min, max)`` in SI, from
        ``[plausible]`` (every value of the file lies within it, unless ``as_printed``).
    sensor_load
        The load sensor's plausible range, :class:`SensorSpec` (default: the reachable
        range widened by :data:`~pavedesign.checks.DEFAULT_SENSOR_MARGIN`).
    notes
        Free-text notes of the file.
    """

    name: str
    path: Path
    as_printed: bool
    params: MappingProxyType
    units: MappingProxyType
    printed: MappingProxyType
    descriptions: MappingProxyType
    valve_range: tuple[float, float]
    load_range: tuple[float, float]
    corrections: MappingProxyType
    notes: MappingProxyType = field(default_factory=lambda: MappingProxyType({}))
    sensor_load: SensorSpec = field(default_factory=SensorSpec)
    structure: str = "table_i"
    ranges: MappingProxyType = field(default_factory=lambda: MappingProxyType({}))
    plausible: MappingProxyType = field(default_factory=lambda: MappingProxyType({}))


def model_directories() -> list[Path]:
    """Folders searched for model files by name: the installed copy, then the source tree."""
    dirs = []
    try:
        dirs.append(Path(str(resources.files("pavedesign") / "models")))
    except (ModuleNotFoundError, TypeError):  # pragma: no cover - odd import setups
        pass
    dirs.append(Path(__file__).resolve().parent.parent / "models")
    return [d for d in dirs if d.is_dir()]


def available_models() -> list[str]:
    """Names of the model files shipped with pavedesign."""
    names = {p.stem for d in model_directories() for p in d.glob("*.toml")}
    return sorted(names)


def resolve_model_path(name_or_path: str | Path) -> Path:
    """Turn a model name (``"apt_load_system"``) or a file path into an existing path."""
    text = str(name_or_path)
    candidate = Path(text)
    if candidate.suffix == ".toml" or candidate.parent != Path(".") or candidate.exists():
        if not candidate.is_file():
            raise ModelFileError(candidate, None, "no such model file; check the path")
        return candidate
    for d in model_directories():
        path = d / f"{text}.toml"
        if path.is_file():
            return path
    raise ModelFileError(
        text,
        None,
        f"unknown model name {text!r}; available models: {available_models()} "
        "(or pass the path of a .toml file)",
    )


def read_model_file(name_or_path: str | Path, *, as_printed: bool = False) -> ModelSpec:
    """Read and validate a model file.

    Parameters
    ----------
    name_or_path
        A shipped model's name or the path of a TOML file.
    as_printed
        Use ``printed_value``/``printed_unit`` (converted to SI) instead of the
        corrected ``value``/``unit``.  The dimension check is then skipped, since
        the print is known to be inconsistent; :func:`pavedesign.audit.audit_equations`
        reports it, and so is the plausibility check (the print's K_l is absurd).

    Returns
    -------
    ModelSpec

    Raises
    ------
    ModelFileError
        For a missing file, bad TOML, a missing or unknown field, a non-numeric,
        NaN or infinite value, a non-positive mass/area/stiffness/bulk modulus, a value
        or limit outside its plausible range (``[plausible]``) or an empty range.
    UnitDimensionError
        For a unit of the wrong dimension.
    """
    path = resolve_model_path(name_or_path)
    data = _read_toml(path)
    _check_keys(path, "", data, _TOP_KEYS, required=("parameters", "limits"))
    meta = _read_meta(path, data)
    structure = str(meta.get("structure", "table_i"))
    params, units, printed, descriptions = _read_parameters(path, data, as_printed, structure)
    ranges = _read_limits(path, data)
    plausible = _read_plausible(path, data, STRUCTURE_RULES[structure])
    if not as_printed:
        _check_plausible(path, plausible, params, units, ranges, data)
    physical = _read_ranges(path, data.get("ranges", {}), params)
    corrections = _read_corrections(path, data)
    notes = _read_notes(path, data)
    sensor_load = _sensor_load(path, data.get("sensors", {}))
    return ModelSpec(
        name=str(meta.get("name", path.stem)),
        path=path,
        as_printed=as_printed,
        params=MappingProxyType(params),
        units=MappingProxyType(units),
        printed=MappingProxyType(printed),
        descriptions=MappingProxyType(descriptions),
        valve_range=ranges["valve_voltage"],
        load_range=ranges["load"],
        corrections=MappingProxyType(corrections),
        notes=MappingProxyType(dict(notes)),
        sensor_load=sensor_load,
        structure=structure,
        ranges=MappingProxyType(physical),
        plausible=MappingProxyType(plausible),
    )


# --------------------------------------------------------------------------- tables


def _read_toml(path: Path) -> dict[str, Any]:
    """Parse the file; a syntax or read error names the file."""
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as e:
        raise ModelFileError(path, None, f"not valid TOML ({e}); fix the syntax") from e
    except UnicodeDecodeError as e:
        raise ModelFileError(
            path, None, f"is not UTF-8 text ({e.reason} at byte {e.start}); save it as UTF-8"
        ) from e
    except OSError as e:
        raise ModelFileError(path, None, f"cannot be read ({e})") from e


def _read_meta(path: Path, data: dict[str, Any]) -> dict[str, Any]:
    """The optional ``[meta]`` table (name, title, source)."""
    meta = data.get("meta", {})
    _check_table(path, "meta", meta)
    _check_keys(path, "meta", meta, _META_KEYS)
    structure = meta.get("structure", "table_i")
    if structure not in STRUCTURE_RULES:
        raise ModelFileError(
            path, "meta.structure", f"unknown structure {structure!r}; use one of "
            f"{list(STRUCTURE_RULES)}"
        )  # fmt: skip
    return meta


def _read_parameters(
    path: Path, data: dict[str, Any], as_printed: bool, structure: str = "table_i"
) -> tuple[dict[str, float], dict[str, str], dict[str, tuple[float, str]], dict[str, str]]:
    """The ``[parameters]`` table: SI values, units, printed values and descriptions.

    The paper's model (``"table_i"``) needs the printed value and unit of every
    parameter; another structure may omit them (its printed pair is then the one used).
    """
    rules = STRUCTURE_RULES[structure]
    required = _PARAM_KEYS[:5] if structure == "table_i" else _PARAM_KEYS[:3]
    params_tbl = data["parameters"]
    _check_table(path, "parameters", params_tbl)
    _check_keys(path, "parameters", params_tbl, tuple(rules), required=rules)
    params, units, printed, descriptions = {}, {}, {}, {}
    for name, rule in rules.items():
        entry = params_tbl[name]
        where = f"parameters.{name}"
        _check_table(path, where, entry)
        _check_keys(path, where, entry, _PARAM_KEYS, required=required)
        descriptions[name] = _string(path, f"{where}.description", entry["description"])
        p_value = _number(
            path, f"{where}.printed_value", entry.get("printed_value", entry["value"])
        )
        p_unit = _string(path, f"{where}.printed_unit", entry.get("printed_unit", entry["unit"]))
        p_quantity = _quantity(path, f"{where}.printed_unit", p_value, p_unit)
        printed[name] = (p_value, p_unit)
        if as_printed:
            value, unit = p_value, p_unit
            si = float(p_quantity.to_base_units().magnitude)
        else:
            value = _number(path, f"{where}.value", entry["value"])
            unit = _string(path, f"{where}.unit", entry["unit"])
            si = _to_si(path, f"{where}.unit", _quantity(path, f"{where}.unit", value, unit), rule)
        _check_sign(path, f"{where}.value", name, value, rule)
        params[name] = si
        units[name] = unit
    return params, units, printed, descriptions


def _read_limits(path: Path, data: dict[str, Any]) -> dict[str, tuple[float, float]]:
    """The ``[limits]`` table: each range in SI, non-empty."""
    limits_tbl = data["limits"]
    _check_table(path, "limits", limits_tbl)
    _check_keys(path, "limits", limits_tbl, tuple(LIMIT_RULES), required=LIMIT_RULES)
    ranges = {}
    for name, si_unit in LIMIT_RULES.items():
        where = f"limits.{name}"
        entry = limits_tbl[name]
        _check_table(path, where, entry)
        _check_keys(path, where, entry, _LIMIT_KEYS, required=("min", "max", "unit"))
        lo = _number(path, f"{where}.min", entry["min"])
        hi = _number(path, f"{where}.max", entry["max"])
        unit = _string(path, f"{where}.unit", entry["unit"])
        q_lo = _quantity(path, f"{where}.unit", lo, unit)
        q_hi = _quantity(path, f"{where}.unit", hi, unit)
        rule = ParameterRule(si_unit, name, positive=False)
        lo_si = _to_si(path, f"{where}.unit", q_lo, rule)
        hi_si = _to_si(path, f"{where}.unit", q_hi, rule)
        if not lo_si < hi_si:
            raise ModelFileError(
                path,
                where,
                f"empty range: min = {lo!r} is not below max = {hi!r} {unit}; give min < max",
            )
        ranges[name] = (lo_si, hi_si)
    return ranges


def _read_ranges(
    path: Path, table: Any, params: dict[str, float]
) -> dict[str, tuple[float, float]]:
    """The optional ``[ranges]`` table: each quantity's physical range in SI.

    ``per`` names a parameter (``"Q_B"``) the bounds are multiples of; the unit is then
    that of the multiple (``"dimensionless"``).
    """
    _check_table(path, "ranges", table)
    _check_keys(path, "ranges", table, tuple(RANGE_RULES))
    out = {}
    for name, entry in table.items():
        rule, where = RANGE_RULES[name], f"ranges.{name}"
        _check_table(path, where, entry)
        _check_keys(path, where, entry, _RANGE_KEYS, required=("min", "max", "unit"))
        lo, hi = (_number(path, f"{where}.{k}", entry[k]) for k in ("min", "max"))
        unit = _string(path, f"{where}.unit", entry["unit"])
        scale, target = 1.0, rule.si_unit
        if "per" in entry:
            ref = _string(path, f"{where}.per", entry["per"])
            if ref not in params:
                raise ModelFileError(
                    path, f"{where}.per", f"per = {ref!r} is not a parameter of this model; "
                    f"name one of {sorted(params)} (e.g. 'Q_B')"
                )  # fmt: skip
            scale = params[ref]
            target = str((ureg.Quantity(1.0, rule.si_unit) / _si_unit_of(ref)).units)
        kind = ParameterRule(target, rule.description, positive=False)
        lo_si, hi_si = (
            scale * _to_si(path, f"{where}.unit", _quantity(path, f"{where}.unit", b, unit), kind)
            for b in (lo, hi)
        )
        if not lo_si <= hi_si:
            raise ModelFileError(
                path, where, f"min = {lo!r} is above max = {hi!r} {unit}; give min <= max"
            )
        if not rule.signed and lo_si < 0:
            raise ModelFileError(
                path, f"{where}.min", f"min = {lo!r} {unit}: a {rule.description} cannot be "
                "negative (it flows one way only); give min >= 0"
            )  # fmt: skip
        out[name] = (lo_si, hi_si)
    return out


def _read_plausible(
    path: Path, data: dict[str, Any], rules: dict[str, ParameterRule]
) -> dict[str, tuple[float, float]]:
    """The ``[plausible]`` table: every parameter's and limit's plausible range in SI."""
    table = data.get("plausible", {})
    _check_table(path, "plausible", table)
    units = {**{k: r.si_unit for k, r in rules.items()}, **LIMIT_RULES}
    _check_keys(path, "plausible", table, tuple(units), required=units)
    out = {}
    for name, si_unit in units.items():
        where, entry = f"plausible.{name}", table[name]
        _check_table(path, where, entry)
        _check_keys(path, where, entry, _PLAUSIBLE_KEYS, required=_PLAUSIBLE_KEYS)
        _string(path, f"{where}.description", entry["description"])  # the reason
        unit = _string(path, f"{where}.unit", entry["unit"])
        kind = ParameterRule(si_unit, f"plausible range of {name}", positive=False)
        lo, hi = (
            _to_si(path, f"{where}.unit", _quantity(path, f"{where}.unit", _number(
                path, f"{where}.{k}", entry[k]), unit), kind)
            for k in ("min", "max")
        )  # fmt: skip
        if not lo < hi:
            raise ModelFileError(
                path, where, f"empty range: min = {entry['min']!r} is not below max = "
                f"{entry['max']!r} {unit}; give min < max"
            )  # fmt: skip
        out[name] = (lo, hi)
    return out


def _check_plausible(
    path: Path,
    plausible: dict[str, tuple[float, float]],
    params: dict[str, float],
    units: dict[str, str],
    limits: dict[str, tuple[float, float]],
    data: dict[str, Any],
) -> None:
    """Every parameter value and both ends of every limit within its plausible range."""
    values = {f"parameters.{k}.value": (k, v, data["parameters"][k]["value"], units[k])
              for k, v in params.items()}  # fmt: skip
    for k, (lo, hi) in limits.items():
        entry = data["limits"][k]
        values[f"limits.{k}.min"] = (k, lo, entry["min"], entry["unit"])
        values[f"limits.{k}.max"] = (k, hi, entry["max"], entry["unit"])
    for where, (name, si, given, unit) in values.items():
        lo, hi = plausible[name]
        if not lo <= si <= hi:
            entry = data["plausible"][name]
            raise ModelFileError(
                path, where, f"{name} = {given!r} {unit} is outside its plausible range "
                f"{entry['min']!r} to {entry['max']!r} {entry['unit']} ({entry['description']}); "
                f"check the value and its unit (an exponent?), or widen [plausible.{name}] "
                "with a reason"
            )  # fmt: skip


def _si_unit_of(name: str) -> pint.Unit:
    """The SI unit of a parameter of any structure."""
    rule = next(r[name] for r in STRUCTURE_RULES.values() if name in r)
    return ureg.Unit(rule.si_unit)


def _read_corrections(path: Path, data: dict[str, Any]) -> dict[str, Correction]:
    """The optional ``[corrections]`` table: each printed value, the one used and why."""
    corrections = {}
    corr_tbl = data.get("corrections", {})
    _check_table(path, "corrections", corr_tbl)
    for name, entry in corr_tbl.items():
        where = f"corrections.{name}"
        _check_table(path, where, entry)
        _check_keys(path, where, entry, _CORRECTION_KEYS, required=_CORRECTION_KEYS)
        corrections[name] = Correction(
            name,
            _string(path, f"{where}.printed", entry["printed"]),
            _string(path, f"{where}.used", entry["used"]),
            _string(path, f"{where}.reason", entry["reason"]),
        )
    return corrections


def _read_notes(path: Path, data: dict[str, Any]) -> dict[str, str]:
    """The optional ``[notes]`` table of strings."""
    notes = data.get("notes", {})
    _check_table(path, "notes", notes)
    for key, text in notes.items():
        _string(path, f"notes.{key}", text)
    return notes


def _sensor_load(path: Path, sensors: Any) -> SensorSpec:
    """Validate ``[sensors]`` (only ``load`` is known): a margin or an explicit range."""
    _check_table(path, "sensors", sensors)
    _check_keys(path, "sensors", sensors, ("load",))
    entry = sensors.get("load", {})
    where = "sensors.load"
    _check_table(path, where, entry)
    _check_keys(path, where, entry, _SENSOR_KEYS)
    explicit = [k for k in ("min", "max", "unit") if k in entry]
    if explicit and "margin" in entry:
        raise ModelFileError(
            path, f"{where}.margin", "give either margin or min/max/unit, not both"
        )
    rng: tuple[float, float] | None = None
    margin: float | None = DEFAULT_SENSOR_MARGIN
    if explicit:
        missing = [k for k in ("min", "max", "unit") if k not in entry]
        if missing:
            raise ModelFileError(
                path, f"{where}.{missing[0]}", "missing; an explicit range needs min, max, unit"
            )
        unit = _string(path, f"{where}.unit", entry["unit"])
        rule = ParameterRule("N", "load sensor range", positive=False)
        lo, hi = (
            _to_si(path, f"{where}.unit", _quantity(path, f"{where}.unit", _number(
                path, f"{where}.{k}", entry[k]), unit), rule)
            for k in ("min", "max")
        )  # fmt: skip
        if not lo < hi:
            raise ModelFileError(
                path, where, f"empty range: min = {entry['min']!r} is not below max = "
                f"{entry['max']!r} {unit}; give min < max"
            )  # fmt: skip
        rng, margin = (lo, hi), None
    elif "margin" in entry:
        margin = _number(path, f"{where}.margin", entry["margin"])
        if margin < 0:
            raise ModelFileError(
                path, f"{where}.margin", f"margin = {margin!r} must be >= 0 (a fraction of "
                "the reachable load span, e.g. 0.25)"
            )  # fmt: skip
    rate = None
    if "rate_max" in entry or "rate_unit" in entry:
        if "rate_max" not in entry or "rate_unit" not in entry:
            raise ModelFileError(
                path, f"{where}.rate_max", "give rate_max and rate_unit together "
                "(e.g. rate_max = 50, rate_unit = \"force_metric_ton/s\")"
            )  # fmt: skip
        value = _number(path, f"{where}.rate_max", entry["rate_max"])
        unit = _string(path, f"{where}.rate_unit", entry["rate_unit"])
        rule = ParameterRule("N/s", "load sensor rate", positive=True)
        rate = _to_si(path, f"{where}.rate_unit", _quantity(path, f"{where}.rate_unit",
                      value, unit), rule)  # fmt: skip
        if not rate > 0:
            raise ModelFileError(path, f"{where}.rate_max", f"rate_max = {value!r} must be > 0")
    return SensorSpec(margin, rng, rate)


# --------------------------------------------------------------------------- helpers


def _check_table(path: Path, where: str, value: Any) -> None:
    if not isinstance(value, dict):
        raise ModelFileError(path, where, f"expected a table, got {type(value).__name__} {value!r}")


def _check_keys(
    path: Path,
    where: str,
    table: dict,
    allowed: tuple[str, ...],
    required: Any = (),
) -> None:
    prefix = f"{where}." if where else ""
    for key in table:
        if key not in allowed:
            close = difflib.get_close_matches(key, allowed, n=1)
            hint = f"did you mean {close[0]!r}?" if close else f"allowed keys: {list(allowed)}"
            raise ModelFileError(path, f"{prefix}{key}", f"unknown key {key!r}; {hint}")
    for key in required:
        if key not in table:
            raise ModelFileError(path, f"{prefix}{key}", "missing; add this field")


def _number(path: Path, where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ModelFileError(
            path,
            where,
            f"expected a number, got {type(value).__name__} {value!r}; "
            "write a plain number such as 1.5e-3 (no quotes, units go in 'unit')",
        )
    if not math.isfinite(value):
        raise ModelFileError(path, where, f"value {value!r} is not finite; give a finite number")
    return float(value)


def _string(path: Path, where: str, value: Any) -> str:
    if not isinstance(value, str) or not value.strip():
        raise ModelFileError(path, where, f"expected a non-empty string, got {value!r}")
    return value


def _quantity(path: Path, where: str, value: float, unit: str) -> pint.Quantity:
    try:
        return ureg.Quantity(value, unit)
    except (pint.errors.UndefinedUnitError, pint.errors.DefinitionSyntaxError, Exception) as e:
        raise ModelFileError(
            path, where, f"cannot parse unit {unit!r} ({e}); use a unit such as 'm^3/(s*Pa)'"
        ) from e


def _to_si(path: Path, where: str, quantity: pint.Quantity, rule: ParameterRule) -> float:
    target = ureg.Unit(rule.si_unit)
    if quantity.dimensionality != target.dimensionality:
        raise UnitDimensionError(
            path,
            where,
            f"unit {str(quantity.units)!r} has dimension {quantity.dimensionality}, "
            f"but a {rule.kind} needs {target.dimensionality} (for example {rule.si_unit!r})",
        )
    return float(quantity.to(target).magnitude)


def _check_sign(path: Path, where: str, name: str, value: float, rule: ParameterRule) -> None:
    if rule.positive and not value > 0:
        raise ModelFileError(
            path, where, f"{name} = {value!r} but a {rule.kind} must be positive; give a value > 0"
        )
    if not rule.positive and value < 0:
        raise ModelFileError(
            path,
            where,
            f"{name} = {value!r} but a {rule.kind} cannot be negative; give a value >= 0",
        )
    if rule.integer and value != int(value):
        raise ModelFileError(
            path, where, f"{name} = {value!r} must be a whole number (a {rule.kind})"
        )

"""`pavedesign audit`: dimensional audit of Eq. 6 and static load map, as printed and corrected.

The audit reads the model file twice, once with the units and values as the paper
prints them and once with the corrected ones, checks every term of the state
equations with pint (:func:`audit_equations`) and computes the static map valve
voltage -> total load for both, so a reader sees why the corrections of the model
file are needed.

:func:`audit_equations` evaluates every term of :data:`pavedesign.equations.EQUATIONS`
on pint quantities (the registry :data:`pavedesign.units.ureg`) carrying the units of
a model file, and compares the term's dimension with the dimension of the left-hand
side, d(state)/dt.  With the units as printed in the paper it flags the ``K_Q x``,
``K_l p`` and ``k_c1 p`` terms of the pressure equation; with the corrected units
every term is consistent.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from .equations import (
    DISTURBANCE_UNITS,
    INPUT_UNITS,
    RANGE_OF_STATE,
    STATE_NAMES,
    STATE_UNITS,
    STRUCTURES,
)
from .modelfile import RANGE_RULES, Correction, ModelSpec
from .openloop import static_load_map
from .plant import Plant, load_model
from .scenarios import paper_scenarios
from .units import ureg

__all__ = [
    "AUDIT_LOADS_T",
    "OperatingPoint",
    "OperatingPointAudit",
    "RangeCheck",
    "format_operating_points",
    "operating_points",
    "operating_points_markdown",
    "LEAKAGE_VALUES",
    "AuditReport",
    "LeakageRow",
    "ModelCheck",
    "leakage_sensitivity",
    "literal_eq45_pressure_term",
    "model_checks",
    "mrac_rate_units",
    "TermAudit",
    "audit_equations",
    "audit_json",
    "format_audit",
    "run_audit",
]


@dataclass(frozen=True)
class TermAudit:
    """Dimensional verdict on one term of Eq. 6.

    Attributes
    ----------
    equation, term, source
        Which line of Eq. 6, the term as printed, and its origin.
    expected, found
        Dimensions (pint dimensionality strings) of d(state)/dt and of the term.
    consistent
        ``expected == found``.
    """

    equation: str
    term: str
    source: str
    expected: str
    found: str
    consistent: bool


def _unit_namespace(spec: ModelSpec) -> SimpleNamespace:
    ns = {name: ureg.Quantity(1.0, unit) for name, unit in spec.units.items()}
    for table in (STATE_UNITS, INPUT_UNITS, DISTURBANCE_UNITS):
        ns.update({name: ureg.Quantity(1.0, unit) for name, unit in table.items()})
    return SimpleNamespace(**ns)


def audit_equations(spec: ModelSpec) -> list[TermAudit]:
    """Check every term of the state equations (Eq. 6) for dimensional consistency.

    Parameters
    ----------
    spec
        A model read with :func:`pavedesign.modelfile.read_model_file`; its
        ``units`` (corrected or as printed) are the ones audited.

    Returns
    -------
    list of TermAudit
        One entry per term, in the order of Eq. 6.

    Notes
    -----
    For the state :math:`s` with unit :math:`[s]`, each term :math:`\\tau` of

    .. math:: \\dot s = \\sum_i \\tau_i

    must have the dimension :math:`[s]/[t]`.
    """
    ns = _unit_namespace(spec)
    out = []
    for eq in STRUCTURES[spec.structure].equations:
        expected = (ureg.Quantity(1.0, STATE_UNITS[eq.state]) / ureg.second).dimensionality
        for term in eq.terms:
            found = term.expr(ns)
            found_dim = getattr(found, "dimensionality", ureg.Quantity(found).dimensionality)
            out.append(
                TermAudit(
                    equation=eq.label,
                    term=term.label,
                    source=term.source,
                    expected=str(expected),
                    found=str(found_dim),
                    consistent=found_dim == expected,
                )
            )
    return out


@dataclass(frozen=True)
class AuditReport:
    """Result of :func:`run_audit`.

    Attributes
    ----------
    model
        Model name.
    printed, corrected
        Term audits with the printed and with the corrected units.
    voltages
        Valve voltages of the static map (V).
    load_printed_t, load_corrected_t
        Total load (tonne-force) at each voltage for both variants.
    corrections
        The model file's documented corrections.
    """

    model: str
    printed: tuple[TermAudit, ...]
    corrected: tuple[TermAudit, ...]
    voltages: np.ndarray
    load_printed_t: np.ndarray
    load_corrected_t: np.ndarray
    corrections: tuple[Correction, ...]
    checks: tuple[ModelCheck, ...] = ()
    leakage: tuple[LeakageRow, ...] = ()
    operating: OperatingPointAudit | None = None

    @property
    def printed_inconsistent(self) -> list[str]:
        """Labels of the terms that fail the audit with the printed units."""
        return [a.term for a in self.printed if not a.consistent]

    @property
    def corrected_consistent(self) -> bool:
        """Whether every term is consistent with the corrected units."""
        return all(a.consistent for a in self.corrected)


def run_audit(name_or_path: str | Path = "apt_load_system") -> AuditReport:
    """Run the dimensional audit of Eq. 6 and the static load map for both variants.

    Parameters
    ----------
    name_or_path
        Model name or path of a model file.

    Returns
    -------
    AuditReport
    """
    printed = load_model(name_or_path, as_printed=True)
    corrected = load_model(name_or_path)
    v, load_c = static_load_map(corrected)
    _, load_p = static_load_map(printed, v)
    paper = corrected.spec.structure == "table_i"  # the named checks are of Eq. 4-6
    return AuditReport(
        corrected.spec.name,
        tuple(audit_equations(printed.spec)),
        tuple(audit_equations(corrected.spec)),
        v,
        load_p,
        load_c,
        tuple(corrected.spec.corrections.values()),
        model_checks(corrected) if paper else (),
        leakage_sensitivity(corrected) if paper else (),
        operating_points(corrected),
    )


def format_audit(report: AuditReport) -> str:
    """Render an :class:`AuditReport` as plain-text tables."""
    lines = [f"Dimensional audit of Eq. 6 for model '{report.model}'", ""]
    for title, rows in (("as printed", report.printed), ("corrected", report.corrected)):
        lines.append(f"Units {title}:")
        head = f"  {'equation':<26} {'term':<22} {'expected':<32} {'found':<32} verdict"
        lines.append(head)
        lines.append("  " + "-" * (len(head) - 2))
        for a in rows:
            verdict = "ok" if a.consistent else "INCONSISTENT"
            lines.append(
                f"  {a.equation:<26} {a.term:<22} {a.expected:<32} {a.found:<32} {verdict}"
            )
        lines.append("")
    lines.append("Static load map at nominal pump flow (total load of both cylinders):")
    lines.append(f"  {'valve V':>8} {'printed t':>12} {'corrected t':>12}")
    for v, lp, lc in zip(
        report.voltages, report.load_printed_t, report.load_corrected_t, strict=True
    ):
        lines.append(f"  {v:8.1f} {lp:12.4g} {lc:12.4f}")
    lines.append("")
    lines.append("Corrections applied (see the model file):")
    for c in report.corrections:
        lines.append(f"  - {c.name}: printed {c.printed!r} -> used {c.used!r}")
    lines.append("")
    if report.leakage:
        lines.append("Leakage sensitivity (K_l cannot be identified from the paper):")
        lines.append(f"  {'K_l m^3/(s Pa)':>15} {'load at max V, t':>17} {'pressure pole 1/s':>18}")
        for row in report.leakage:
            lines.append(f"  {row.K_l:15.3g} {row.load_max_t:17.4f} {row.pressure_pole:18.1f}")
        lines.append("")
    if report.checks:
        lines.append("Named checks of the paper's equations:")
        for chk in report.checks:
            lines.append(f"  [{'DEFECT' if chk.defect else 'ok'}] {chk.name}: {chk.detail}")
        lines.append("")
    if report.operating is not None:
        lines.append(format_operating_points(report.operating))
        lines.append("")
    bad = ", ".join(report.printed_inconsistent) or "none"
    lines.append(f"As printed, inconsistent terms: {bad}.")
    verdict = "every term consistent" if report.corrected_consistent else "INCONSISTENT TERMS"
    lines.append(f"Corrected: {verdict}.")
    if report.operating is not None:
        n = len(report.operating.findings)
        lines.append(
            "Operating points: every value within its physical range." if not n else
            f"Operating points: {n} values outside their physical ranges (findings above)."
        )  # fmt: skip
    return "\n".join(lines)


def audit_json(report: AuditReport) -> str:
    """The audit as JSON (terms of both variants and the load map)."""
    return json.dumps(
        {
            "model": report.model,
            "printed": [asdict(a) for a in report.printed],
            "corrected": [asdict(a) for a in report.corrected],
            "checks": [asdict(c) for c in report.checks],
            "leakage": [asdict(r) for r in report.leakage],
            "load_map": {
                "voltage_V": report.voltages.tolist(),
                "printed_t": report.load_printed_t.tolist(),
                "corrected_t": report.load_corrected_t.tolist(),
            },
            "operating_points": None if report.operating is None else [
                {**{k: v for k, v in asdict(pt).items() if k != "checks"},
                 "checks": [asdict(c) for c in pt.checks]}
                for pt in report.operating.points
            ],
            "findings": [] if report.operating is None else list(report.operating.findings),
        },
        indent=2,
    )  # fmt: skip


# --------------------------------------------------------------------------- named checks
#: K_l values (m^3/(s Pa)) of the leakage sensitivity: none, the value used, and two
#: orders of magnitude either side up to about k_c1.
LEAKAGE_VALUES: tuple[float, ...] = (0.0, 8.3e-13, 8.3e-11, 8.3e-9)


@dataclass(frozen=True)
class LeakageRow:
    """The model with one value of K_l: the load at the valve's maximum and the
    pressure pole.

    Attributes
    ----------
    K_l
        Leakage constant (m^3/(s Pa)).
    load_max_t
        Total static load at the valve's maximum voltage (t).
    pressure_pole
        The fastest real eigenvalue of Eq. 6 (1/s).
    """

    K_l: float
    load_max_t: float
    pressure_pole: float


def _with_params(plant: Plant, **params: float) -> Plant:
    import dataclasses
    from types import MappingProxyType

    return Plant(
        dataclasses.replace(plant.spec, params=MappingProxyType({**plant.spec.params, **params}))
    )


def _pressure_pole(plant: Plant) -> float:
    ev = np.linalg.eigvals(plant.linearize().A)
    return float(ev[np.abs(ev.imag) < 1e-9].real.min())


def leakage_sensitivity(
    plant: Plant, values: tuple[float, ...] = LEAKAGE_VALUES
) -> tuple[LeakageRow, ...]:
    """The load at the valve's maximum and the pressure pole for each K_l (Eq. 6).

    Parameters
    ----------
    plant
        The corrected model; only K_l changes.
    values
        K_l values (m^3/(s Pa)).

    Returns
    -------
    tuple of LeakageRow
    """
    hi = float(plant.valve_range[1])
    rows = []
    for k in values:
        p = _with_params(plant, K_l=float(k))
        rows.append(LeakageRow(float(k), float(p.static_load(hi)), _pressure_pole(p)))
    return tuple(rows)


@dataclass(frozen=True)
class ModelCheck:
    """A named check of the paper's model equations on the model's numbers.

    Attributes
    ----------
    name
        Identifier (a contract of ``pavedesign audit``).
    defect
        ``True`` when the paper's text has the defect.
    detail
        What was computed.
    """

    name: str
    defect: bool
    detail: str


def literal_eq45_pressure_term(plant: Plant) -> ModelCheck:
    """``eq4_5.literal_sign``: Eq. 4-5 read literally against Eq. 6's pressure term.

    Eq. 4 with Q_S of Eq. 5 entering as printed puts :math:`+\\beta_e k_{c1}/V_b` on p,
    while Eq. 6 prints :math:`-\\beta_e (K_l + k_{c1})/V_b`:

    .. math:: a_{pp}^{\\text{lit}} = \\frac{\\beta_e (k_{c1} - K_l)}{V_b},
        \\qquad a_{pp}^{\\text{Eq. 6}} = -\\frac{\\beta_e (K_l + k_{c1})}{V_b}

    The literal version has an eigenvalue near :math:`+\\beta_e k_{c1}/V_b`: unstable.
    """
    P = plant.params
    lin = plant.linearize()
    i = plant.state_names.index("p")
    A = np.array(lin.A, float)
    A_lit = A.copy()
    A_lit[i, i] = P["beta_e"] * (P["k_c1"] - P["K_l"]) / P["V_b"]
    lam = float(np.max(np.linalg.eigvals(A_lit).real))
    return ModelCheck(
        "eq4_5.literal_sign",
        lam > 0,
        f"Eq. 4-5 literally: d(p)/dt has +beta_e k_c1/V_b on p, Eq. 6 prints "
        f"-beta_e (K_l + k_c1)/V_b = {A[i, i]:.0f} 1/s; the literal model's largest "
        f"eigenvalue is {lam:+.0f} 1/s ({'unstable' if lam > 0 else 'stable'}); "
        "pavedesign uses Eq. 6",
    )


def model_checks(plant: Plant) -> tuple[ModelCheck, ...]:
    """Every named model check (:func:`literal_eq45_pressure_term`)."""
    return (literal_eq45_pressure_term(plant),)


def mrac_rate_units() -> dict[str, str]:
    """Units of the MRAC's adaptation rates, derived with :data:`pavedesign.units.ureg`.

    From the laws :math:`\\dot\\theta_i = \\mp\\gamma_i \\varphi_i e` (Eq. 18-19 and the
    bias): ``[gamma_i] = [theta_i] / (s [phi_i] [e])`` with ``theta_1, theta_2`` in V/t,
    ``theta_0`` in V, the regressors ``r - y_0, y - y_0`` and the error ``e`` in t
    (tonne-force) and ``1`` for the bias.

    Returns
    -------
    dict
        ``gamma_1``, ``gamma_2``, ``gamma_0`` -> the unit as text, e.g. ``"V/(t^3 s)"``.
    """
    V, t, s = ureg.volt, ureg.force_metric_ton, ureg.second
    laws = {"gamma_1": (V / t, t), "gamma_2": (V / t, t), "gamma_0": (V, 1)}
    symbols = {"volt": "V", "force_metric_ton": "t", "second": "s"}
    out = {}
    for name, (theta, phi) in laws.items():
        rate = (1 * theta / (s * phi * t)).to_reduced_units()
        order = list(symbols)  # V, then t, then s
        items = sorted(rate.unit_items(), key=lambda kv: order.index(kv[0]))
        part = [f"{symbols[k]}^{-p:g}" if -p != 1 else symbols[k] for k, p in items if p < 0]
        top = " ".join(symbols[k] if p == 1 else f"{symbols[k]}^{p:g}" for k, p in items if p > 0)
        out[name] = f"{top or '1'}/({' '.join(part)})" if len(part) > 1 else f"{top}/{part[0]}"
    return out


# --------------------------------------------------------------------------- operating points
#: Loads (t) the operating-point audit checks besides the scenarios' set-points: the
#: machine's working range (Section II.A: 0.5 to 8 t).
AUDIT_LOADS_T: tuple[float, ...] = (1.0, 2.0, 3.0, 5.0, 6.0, 7.0)

#: Relative slack of a range check: a bound met to rounding is met.
RANGE_TOLERANCE = 1e-9


@dataclass(frozen=True)
class RangeCheck:
    """One steady-state value against its physical range (``[ranges]`` of the model file).

    Attributes
    ----------
    quantity
        A key of :data:`pavedesign.modelfile.RANGE_RULES` (``"pressure"``, ``"relief_flow"``).
    value, lo, hi
        The value and its range in SI (``lo``/``hi`` NaN when the file gives no range).
    unit
        SI unit of the three.
    verdict
        ``"ok"``, ``"above"``, ``"below"`` or ``"no range"``.
    """

    quantity: str
    value: float
    lo: float
    hi: float
    unit: str
    verdict: str


@dataclass(frozen=True)
class OperatingPoint:
    """The steady state at one operating point and every value's check.

    Attributes
    ----------
    label
        ``"0.5 t"``, ``"0 V"`` ...
    voltage, load_t
        The valve voltage (V) and the total load (t) of the steady state.
    state
        The steady state, in the order of :data:`pavedesign.equations.STATE_NAMES`.
    checks
        One :class:`RangeCheck` per state and per flow term of Eq. 4-5.
    """

    label: str
    voltage: float
    load_t: float
    state: tuple[float, ...]
    checks: tuple[RangeCheck, ...]


@dataclass(frozen=True)
class OperatingPointAudit:
    """Result of :func:`operating_points`: the steady states of a model against the
    machine's physical ranges.

    Attributes
    ----------
    model
        Model name.
    pump_flow
        The nominal pump flow Q_B (m^3/s), the reference of the valve's flows.
    points
        One :class:`OperatingPoint` per set-point and valve limit, by rising voltage.
    """

    model: str
    pump_flow: float
    points: tuple[OperatingPoint, ...]

    @property
    def findings(self) -> tuple[str, ...]:
        """One sentence per value outside its range: where, what, and by how much."""
        out = []
        for pt in self.points:
            for c in pt.checks:
                if c.verdict in ("above", "below"):
                    bound = c.hi if c.verdict == "above" else c.lo
                    out.append(
                        f"{c.quantity} = {_fmt(c, c.value, self.pump_flow)} at {pt.label}"
                        f"{'' if pt.label.endswith(' V') else f' ({pt.voltage:.3g} V)'} is "
                        f"{c.verdict} its range "
                        f"({c.verdict[0] == 'a' and 'max' or 'min'} "
                        f"{_fmt(c, bound, self.pump_flow)})"
                    )
        return tuple(out)

    @property
    def summary(self) -> tuple[str, ...]:
        """One sentence per quantity that leaves its range: at how many points, and the
        value farthest outside it (the report's list; :attr:`findings` has every one)."""
        out = []
        for q in dict.fromkeys(c.quantity for pt in self.points for c in pt.checks):
            bad = [(pt, c) for pt in self.points for c in pt.checks
                   if c.quantity == q and c.verdict in ("above", "below")]  # fmt: skip
            if not bad:
                continue
            pt, c = max(bad, key=lambda b: _excess(b[1]))
            bound = c.hi if c.verdict == "above" else c.lo
            out.append(
                f"{q} leaves its range at {len(bad)} of {len(self.points)} points; farthest: "
                f"{_fmt(c, c.value, self.pump_flow)} at {pt.label}, {c.verdict} "
                f"{'max' if c.verdict == 'above' else 'min'} {_fmt(c, bound, self.pump_flow)}"
            )
        return tuple(out)

    @property
    def passed(self) -> bool:
        """``True`` when every value with a range is inside it."""
        return not self.findings


def _excess(c: RangeCheck) -> float:
    """How far a value lies outside its range, in units of the range's width."""
    width = max(c.hi - c.lo, abs(c.hi), abs(c.lo), 1e-300)
    return (c.value - c.hi if c.verdict == "above" else c.lo - c.value) / width


def _fmt(c: RangeCheck, value: float, q_b: float) -> str:
    """A value in its unit; a flow also as a multiple of the pump's flow."""
    text = f"{value:.3g} {c.unit}"
    return f"{text} ({value / q_b:.3g} x Q_B)" if c.unit == "m^3/s" and q_b > 0 else text


def _check(quantity: str, value: float, ranges: dict) -> RangeCheck:
    unit = RANGE_RULES[quantity].si_unit
    if quantity not in ranges:
        return RangeCheck(quantity, value, float("nan"), float("nan"), unit, "no range")
    lo, hi = ranges[quantity]
    tol = RANGE_TOLERANCE * max(abs(lo), abs(hi))
    verdict = "above" if value > hi + tol else "below" if value < lo - tol else "ok"
    return RangeCheck(quantity, float(value), float(lo), float(hi), unit, verdict)


def _set_points() -> list[float]:
    """The distinct set-points (t) of the paper's scenarios: the values each reference
    takes over its run (sampled every 10 ms)."""
    refs = [s.reference(np.arange(0.0, s.duration_s, 0.01)) for s in paper_scenarios().values()]
    return sorted({round(float(r), 9) for rr in refs for r in np.unique(rr)})


def operating_points(
    plant: Plant, loads_t: tuple[float, ...] | list[float] = AUDIT_LOADS_T
) -> OperatingPointAudit:
    """Steady states of the plant at the scenarios' set-points, ``loads_t`` and the valve's
    limits, every state and flow term of Eq. 4-5 checked against ``[ranges]``.

    Parameters
    ----------
    plant
        Any plant (:func:`pavedesign.plant.load_model`); its steady states solve its own
        equations (:meth:`~pavedesign.plant.Plant.steady_state`,
        :meth:`~pavedesign.plant.Plant.voltage_for_load`).
    loads_t
        Total loads (t) checked besides the set-points of
        :func:`pavedesign.scenarios.paper_scenarios` (0.5 and 4 t).

    Returns
    -------
    OperatingPointAudit
        Its ``findings`` name every value outside its range.

    Notes
    -----
    At each point :math:`f(x^*, v, d_0) = 0` with the nominal pump flow; the flow terms
    are the structure's (:attr:`pavedesign.equations.Structure.flows`): pump,
    relief valve, leakage and the cylinders' term.
    """
    lo, hi = plant.valve_range
    loads = sorted(set(_set_points()) | {float(x) for x in loads_t})
    voltages = [(f"{x:g} t", plant.voltage_for_load(x)) for x in loads]
    voltages += [(f"{v:g} V", float(v)) for v in (lo, hi)]
    ranges = dict(plant.spec.ranges)
    points = []
    for label, v in sorted(voltages, key=lambda lv: lv[1]):
        x = plant.steady_state(v)
        checks = [_check(RANGE_OF_STATE[n], float(xi), ranges) for n, xi in zip(
            STATE_NAMES, x, strict=True)]  # fmt: skip
        checks += [_check(k, q, ranges) for k, q in plant.flow_terms(x, v).items()]
        points.append(OperatingPoint(label, float(v), float(plant.output("load_t", x)),
                                     tuple(float(xi) for xi in x), tuple(checks)))  # fmt: skip
    return OperatingPointAudit(plant.spec.name, float(plant.params["Q_B"]), tuple(points))


_COLUMNS: tuple[tuple[str, str, float], ...] = (
    ("piston_stroke", "x m", 1.0),
    ("spool_travel", "y mm", 1e3),
    ("pressure", "p MPa", 1e-6),
    ("pump_flow", "Q_B L/s", 1e3),
    ("relief_flow", "Q_S L/s", 1e3),
    ("leakage_flow", "K_l p L/s", 1e3),
    ("piston_flow", "piston L/s", 1e3),
)


def _rows(audit: OperatingPointAudit) -> list[list[str]]:
    """The table's cells: point, voltage, load, then each value (``!`` marks a finding)."""
    rows = []
    for pt in audit.points:
        by = {c.quantity: c for c in pt.checks}
        cells = [pt.label, f"{pt.voltage:.3f}", f"{pt.load_t:.3f}"]
        for q, _, k in _COLUMNS:
            c = by[q]
            cells.append(f"{c.value * k:.4g}" + ("" if c.verdict in ("ok", "no range") else " !"))
        bad = [c for c in pt.checks if c.verdict in ("above", "below")]
        cells.append("ok" if not bad else f"{len(bad)} out of range")
        rows.append(cells)
    return rows


def format_operating_points(audit: OperatingPointAudit) -> str:
    """The operating-point audit as a plain-text table with its findings."""
    head = ["point", "v V", "load t"] + [h for _, h, _ in _COLUMNS] + ["verdict"]
    rows = [head] + _rows(audit)
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    lines = [f"Operating points of '{audit.model}' against the machine's physical ranges "
             "(steady states of the model's own equations; ! = outside its range):"]  # fmt: skip
    lines += ["  " + "  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    lines += ["Findings:"] + [f"  - {f}" for f in audit.findings] if audit.findings else [
        "Findings: none; every state and flow term is within its range."]  # fmt: skip
    return "\n".join(lines)


def operating_points_markdown(audit: OperatingPointAudit) -> str:
    """The operating-point audit as a Markdown table and a list of findings (the report)."""
    head = ["point", "v (V)", "load (t)"] + [h for _, h, _ in _COLUMNS] + ["verdict"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in _rows(audit)]
    lines.append("")
    if audit.findings:
        lines += [f"- {f}" for f in audit.summary]
    else:
        lines.append("Every state and flow term is within its physical range.")
    return "\n".join(lines)

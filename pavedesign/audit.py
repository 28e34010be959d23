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
    EQUATIONS,
    INPUT_UNITS,
    STATE_UNITS,
)
from .modelfile import Correction, ModelSpec
from .openloop import static_load_map
from .plant import Plant, load_model
from .units import ureg

__all__ = [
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
    for eq in EQUATIONS:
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
    return AuditReport(
        corrected.spec.name,
        tuple(audit_equations(printed.spec)),
        tuple(audit_equations(corrected.spec)),
        v,
        load_p,
        load_c,
        tuple(corrected.spec.corrections.values()),
        model_checks(corrected),
        leakage_sensitivity(corrected),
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
    bad = ", ".join(report.printed_inconsistent) or "none"
    lines.append(f"As printed, inconsistent terms: {bad}.")
    verdict = "every term consistent" if report.corrected_consistent else "INCONSISTENT TERMS"
    lines.append(f"Corrected: {verdict}.")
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
        },
        indent=2,
    )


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
        unit = (1 * theta / (s * phi * t)).to_reduced_units().units
        order = list(symbols)  # V, then t, then s
        items = sorted(dict(unit._units).items(), key=lambda kv: order.index(kv[0]))
        part = [f"{symbols[k]}^{-p:g}" if -p != 1 else symbols[k] for k, p in items if p < 0]
        top = " ".join(symbols[k] if p == 1 else f"{symbols[k]}^{p:g}" for k, p in items if p > 0)
        out[name] = f"{top or '1'}/({' '.join(part)})" if len(part) > 1 else f"{top}/{part[0]}"
    return out

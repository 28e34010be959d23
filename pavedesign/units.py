"""Units: the pint registry and the dimensional audit of the state equations (Eq. 6).

The audit evaluates every term of :data:`pavedesign.equations.EQUATIONS` on pint
quantities carrying the units of a model file, and compares the term's dimension
with the dimension of the left-hand side, d(state)/dt.  With the units as printed
in the paper it flags the ``K_Q x``, ``K_l p`` and ``k_c1 p`` terms of the pressure
equation; with the corrected units every term is consistent.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace
from typing import TYPE_CHECKING

import pint

from .equations import (
    DISTURBANCE_UNITS,
    EQUATIONS,
    INPUT_UNITS,
    STATE_UNITS,
)

if TYPE_CHECKING:  # pragma: no cover
    from .modelfile import ModelSpec

#: The one unit registry of pavedesign.  Loads in 't' are tonne-force.
ureg: pint.UnitRegistry = pint.UnitRegistry()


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

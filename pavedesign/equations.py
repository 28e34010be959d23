"""The plant's state equations (paper Eq. 1-6) written once, as tables of terms.

Each term is a small function of a namespace.  Given CasADi symbols it builds the
symbolic right-hand side (:mod:`pavedesign.plant`); given pint quantities it yields
the term's physical dimension (:mod:`pavedesign.audit`).  The dimensional audit
therefore checks exactly the expressions the simulator integrates.

States, in this order: ``x`` (cylinder displacement), ``v_x``, ``y`` (spool
displacement), ``v_y``, ``p`` (system pressure).  Input: valve voltage ``v``.
Disturbances: pump flow ``Q_B`` (the affine term of Eq. 6) and ``F_d``, an external
force on the piston (the pavement/tyre reaction), which the paper does not model and
which drives the disturbance scenario of its Fig. 9.

Signs follow Eq. 6 as printed, except the voltage term of the spool equation, whose
sign is read from Eq. 2 (see ``[corrections.spool_input_sign]`` in the model file).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = [
    "DISTURBANCE_NAMES",
    "DISTURBANCE_UNITS",
    "EQUATIONS",
    "INPUT_NAMES",
    "INPUT_UNITS",
    "OUTPUTS",
    "OutputDefinition",
    "STANDARD_GRAVITY",
    "STATE_NAMES",
    "STATE_UNITS",
    "StateEquation",
    "Term",
]


STATE_NAMES: tuple[str, ...] = ("x", "v_x", "y", "v_y", "p")
STATE_UNITS: dict[str, str] = {"x": "m", "v_x": "m/s", "y": "m", "v_y": "m/s", "p": "Pa"}
INPUT_NAMES: tuple[str, ...] = ("v",)
INPUT_UNITS: dict[str, str] = {"v": "V"}
DISTURBANCE_NAMES: tuple[str, ...] = ("Q_B", "F_d")
DISTURBANCE_UNITS: dict[str, str] = {"Q_B": "m^3/s", "F_d": "N"}

#: Standard gravity used to express loads in tonne-force (1 t = 9806.65 N).
STANDARD_GRAVITY = 9.80665


@dataclass(frozen=True)
class Term:
    """One additive term of a state equation.

    Attributes
    ----------
    label
        The term as the paper writes it, e.g. ``"-(k_e/M) x"``.
    expr
        ``expr(ns)`` returns the term from a namespace holding parameters, states,
        input and disturbances by name (CasADi symbols, floats or pint quantities).
    source
        Where the term comes from (``"Eq. 6"``) or ``"extension"`` for terms added
        by pavedesign.
    """

    label: str
    expr: Callable[[Any], Any]
    source: str = "Eq. 6"


@dataclass(frozen=True)
class StateEquation:
    """``d(state)/dt = sum(terms)``, one line of Eq. 6."""

    state: str
    label: str
    terms: tuple[Term, ...]


EQUATIONS: tuple[StateEquation, ...] = (
    StateEquation("x", "Eq. 6.1 dx/dt", (Term("v_x", lambda s: s.v_x),)),
    StateEquation(
        "v_x",
        "Eq. 6.2 dv_x/dt (Eq. 1)",
        (
            Term("-(k_e/M) x", lambda s: -s.k_e / s.M * s.x),
            Term("-(B_c/M) v_x", lambda s: -s.B_c / s.M * s.v_x),
            Term("(A_2/M) p", lambda s: s.A_2 / s.M * s.p),
            Term("-F_d/M", lambda s: -s.F_d / s.M, source="extension"),
        ),
    ),
    StateEquation("y", "Eq. 6.3 dy/dt", (Term("v_y", lambda s: s.v_y),)),
    StateEquation(
        "v_y",
        "Eq. 6.4 dv_y/dt (Eq. 2-3)",
        (
            Term("-(k_s/m) y", lambda s: -s.k_s / s.m * s.y),
            Term("-(B_s/m) v_y", lambda s: -s.B_s / s.m * s.v_y),
            Term("-(A/m) p", lambda s: -s.A / s.m * s.p),
            Term("+(A k_v/m) v", lambda s: s.A * s.k_v / s.m * s.v),
        ),
    ),
    StateEquation(
        "p",
        "Eq. 6.5 dp/dt (Eq. 4-5)",
        (
            Term("(beta_e K_Q/V_b) x", lambda s: s.beta_e * s.K_Q / s.V_b * s.x),
            Term("(beta_e k_q/V_b) y", lambda s: s.beta_e * s.k_q / s.V_b * s.y),
            Term("-(beta_e K_l/V_b) p", lambda s: -s.beta_e * s.K_l / s.V_b * s.p),
            Term("-(beta_e k_c1/V_b) p", lambda s: -s.beta_e * s.k_c1 / s.V_b * s.p),
            Term("-(beta_e/V_b) Q_B", lambda s: -s.beta_e / s.V_b * s.Q_B),
        ),
    ),
)


@dataclass(frozen=True)
class OutputDefinition:
    """A measured or derived output of the plant."""

    name: str
    unit: str
    description: str
    expr: Callable[[Any], Any]


OUTPUTS: dict[str, OutputDefinition] = {
    o.name: o
    for o in (
        OutputDefinition("pressure", "Pa", "system pressure p", lambda s: s.p),
        OutputDefinition(
            "force", "N", "force of one cylinder, A_2 p (Section II.A)", lambda s: s.A_2 * s.p
        ),
        OutputDefinition(
            "load_kN",
            "kN",
            "total load of all cylinders, n A_2 p",
            lambda s: s.n_cylinders * s.A_2 * s.p / 1000.0,
        ),
        OutputDefinition(
            "load_t",
            "tf",
            "total load of all cylinders in tonne-force, n A_2 p / (1000 g)",
            lambda s: s.n_cylinders * s.A_2 * s.p / (1000.0 * STANDARD_GRAVITY),
        ),
        OutputDefinition(
            "piston_stroke", "m", "displacement x of the rod-piston (state x)", lambda s: s.x
        ),
        OutputDefinition(
            "spool_position", "m", "displacement y of the valve spool (state y)", lambda s: s.y
        ),
    )
}

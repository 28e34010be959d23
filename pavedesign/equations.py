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

Two structures share the states, input, disturbances and outputs (:data:`STRUCTURES`):
``"table_i"``, the paper's linear Eq. 6 (:data:`EQUATIONS`), and ``"physical"``, a
nonlinear plant with the same Eq. 1-3 and a physical Eq. 4-6
(:data:`PHYSICAL_EQUATIONS`, ``models/apt_physical.toml``).  A model file names its
structure in ``[meta] structure``.  Each structure also names the flow terms of its
pressure equation (:data:`TABLE_I_FLOWS`, :data:`PHYSICAL_FLOWS`), which
:func:`pavedesign.audit.operating_points` checks against the model file's ``[ranges]``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = [
    "PHYSICAL_EQUATIONS",
    "RANGE_OF_STATE",
    "PHYSICAL_FLOWS",
    "STRUCTURES",
    "Structure",
    "TABLE_I_FLOWS",
    "contact_force",
    "smooth_pos",
    "smooth_step",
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
#: The quantity of a model file's ``[ranges]`` that bounds each state.
RANGE_OF_STATE: dict[str, str] = {
    "x": "piston_stroke",
    "v_x": "piston_velocity",
    "y": "spool_travel",
    "v_y": "spool_velocity",
    "p": "pressure",
}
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


#: The flow terms of Eq. 4-5 in the paper's linear model (m^3/s): Eq. 5's relief flow
#: ``Q_S = k_q y + k_c1 p`` and Eq. 4's ``K_Q x`` in place of the cylinder's volume change.
TABLE_I_FLOWS: dict[str, OutputDefinition] = {
    o.name: o
    for o in (
        OutputDefinition("pump_flow", "m^3/s", "pump flow Q_B", lambda s: s.Q_B),
        OutputDefinition(
            "relief_flow", "m^3/s", "relief flow Q_S = k_q y + k_c1 p (Eq. 5)",
            lambda s: s.k_q * s.y + s.k_c1 * s.p,
        ),
        OutputDefinition("leakage_flow", "m^3/s", "leakage K_l p", lambda s: s.K_l * s.p),
        OutputDefinition(
            "piston_flow", "m^3/s", "the cylinder term K_Q x of Eq. 4", lambda s: s.K_Q * s.x
        ),
    )
}  # fmt: skip


# --------------------------------------------------------------------------- physical plant
def smooth_pos(z: Any, eps: Any) -> Any:
    r"""Smooth :math:`\max(z, 0)`: :math:`(z + \sqrt{z^2 + \varepsilon^2})/2`.

    Its error is largest at :math:`z = 0` (:math:`\varepsilon/2`) and falls as
    :math:`\varepsilon^2/(4|z|)` away from it.  Written with ``**`` so that CasADi
    symbols, floats and pint quantities all work.
    """
    return 0.5 * (z + (z * z + eps * eps) ** 0.5)


def smooth_step(z: Any, eps: Any) -> Any:
    r"""Smooth unit step :math:`(1 + z/\sqrt{z^2 + \varepsilon^2})/2` (0.5 at ``z = 0``)."""
    return 0.5 * (1.0 + z / (z * z + eps * eps) ** 0.5)


def contact_force(depth: Any, rate: Any, k: Any, c: Any, eps: Any, eps_f: Any) -> Any:
    r"""Push-only spring-damper contact (a stop, or the wheel on the pavement).

    .. math:: F = \operatorname{pos}_{\varepsilon_F}\big(k\,\operatorname{pos}_
        \varepsilon(\delta) + c\,\dot\delta\,\operatorname{step}_\varepsilon(\delta)
        \big)

    with the penetration :math:`\delta` (``depth``, > 0 in contact) and its rate: a
    Kelvin-Voigt contact that never pulls, smoothed by :func:`smooth_pos` and
    :func:`smooth_step` (widths ``eps`` in m and ``eps_f`` in N).
    """
    return smooth_pos(k * smooth_pos(depth, eps) + c * rate * smooth_step(depth, eps), eps_f)


def _relief_flow(s: Any) -> Any:
    r"""Orifice flow of the relief valve, :math:`C_d w y \sqrt{2p/\rho}` for ``y > 0``.

    The square root is regularised as in Simscape's orifice blocks,
    :math:`p/(p^2 + p_{cr}^2)^{1/4}` (laminar below :math:`p_{cr}`), and the opening
    :math:`y` as :func:`smooth_pos` of width ``eps_y``.
    """
    root = s.p / (s.p * s.p + s.p_cr * s.p_cr) ** 0.25
    return s.C_d * s.w * smooth_pos(s.y, s.eps_y) * (2.0 / s.rho) ** 0.5 * root


def _wheel_force(s: Any) -> Any:
    """The pavement's push on one cylinder: the wheel's contact (shared by the cylinders)."""
    return contact_force(
        s.x - s.x_c, s.v_x, s.k_c / s.n_cylinders, s.c_c / s.n_cylinders, s.eps_x, s.eps_f
    )


def _stroke_stops(s: Any) -> Any:
    """End stops of the stroke ``0 <= x <= x_max`` (positive pushes towards ``x = 0``)."""
    top = contact_force(s.x - s.x_max, s.v_x, s.k_stop_x, s.c_stop_x, s.eps_x, s.eps_f)
    bottom = contact_force(-s.x, -s.v_x, s.k_stop_x, s.c_stop_x, s.eps_x, s.eps_f)
    return top - bottom


def _spool_stops(s: Any) -> Any:
    """The spool's seat ``y = 0`` and its end stop ``y = y_max`` (positive closes)."""
    top = contact_force(s.y - s.y_max, s.v_y, s.k_stop_y, s.c_stop_y, s.eps_y, s.eps_f)
    seat = contact_force(-s.y, -s.v_y, s.k_stop_y, s.c_stop_y, s.eps_y, s.eps_f)
    return top - seat


PHYSICAL_EQUATIONS: tuple[StateEquation, ...] = (
    StateEquation("x", "dx/dt", (Term("v_x", lambda s: s.v_x, "Eq. 1"),)),
    StateEquation(
        "v_x",
        "dv_x/dt (Eq. 1, the wheel as the load)",
        (
            Term("(A_2/M) p", lambda s: s.A_2 / s.M * s.p, "Eq. 1"),
            Term("-(B_c/M) v_x", lambda s: -s.B_c / s.M * s.v_x, "Eq. 1"),
            Term("-F_wheel/M", lambda s: -_wheel_force(s) / s.M, "physical"),
            Term("-F_stops/M", lambda s: -_stroke_stops(s) / s.M, "physical"),
            Term("-F_d/M", lambda s: -s.F_d / s.M, "extension"),
        ),
    ),
    StateEquation("y", "dy/dt", (Term("v_y", lambda s: s.v_y, "Eq. 2"),)),
    StateEquation(
        "v_y",
        "dv_y/dt (Eq. 2-3, opening with p - p_0)",
        (
            Term("(A/m) p", lambda s: s.A / s.m * s.p, "Eq. 2"),
            Term("-(A k_v/m) v", lambda s: -s.A * s.k_v / s.m * s.v, "Eq. 3"),
            Term("-(k_s/m) y", lambda s: -s.k_s / s.m * s.y, "Eq. 2"),
            Term("-(B_s/m) v_y", lambda s: -s.B_s / s.m * s.v_y, "Eq. 2"),
            Term("-F_seat/m", lambda s: -_spool_stops(s) / s.m, "physical"),
        ),
    ),
    StateEquation(
        "p",
        "dp/dt (Eq. 4-5, physical)",
        (
            Term("(beta_e/V_b) Q_B", lambda s: s.beta_e / s.V_b * s.Q_B, "physical"),
            Term("-(beta_e/V_b) Q_S", lambda s: -s.beta_e / s.V_b * _relief_flow(s), "physical"),
            Term("-(beta_e K_l/V_b) p", lambda s: -s.beta_e * s.K_l / s.V_b * s.p, "Eq. 4"),
            Term(
                "-(beta_e n A_2/V_b) v_x",
                lambda s: -s.beta_e * s.n_cylinders * s.A_2 / s.V_b * s.v_x,
                "physical",
            ),
        ),
    ),
)

#: The flow terms of the physical chamber equation (m^3/s).
PHYSICAL_FLOWS: dict[str, OutputDefinition] = {
    o.name: o
    for o in (
        OutputDefinition("pump_flow", "m^3/s", "pump flow Q_B", lambda s: s.Q_B),
        OutputDefinition(
            "relief_flow", "m^3/s", "orifice flow Q_S = C_d w y sqrt(2 p/rho)", _relief_flow
        ),
        OutputDefinition("leakage_flow", "m^3/s", "leakage K_l p", lambda s: s.K_l * s.p),
        OutputDefinition(
            "piston_flow", "m^3/s", "volume change n A_2 dx/dt of the cylinders",
            lambda s: s.n_cylinders * s.A_2 * s.v_x,
        ),
    )
}  # fmt: skip


@dataclass(frozen=True)
class Structure:
    """One set of state equations over the common states, inputs and outputs.

    Attributes
    ----------
    name
        The key of :data:`STRUCTURES` a model file's ``[meta] structure`` names.
    equations
        The state equations, in the order of :data:`STATE_NAMES`.
    flows
        The flow terms of the pressure equation, by name (m^3/s).
    """

    name: str
    equations: tuple[StateEquation, ...]
    flows: dict[str, OutputDefinition]


#: Every plant structure by name: the paper's Eq. 6 and the physical nonlinear plant.
STRUCTURES: dict[str, Structure] = {
    "table_i": Structure("table_i", EQUATIONS, TABLE_I_FLOWS),
    "physical": Structure("physical", PHYSICAL_EQUATIONS, PHYSICAL_FLOWS),
}

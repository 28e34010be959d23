"""The generated ZOH plant step ``pave_plant_*`` (the C client's simulation model).

:func:`plant_functions` writes the exact zero-order-hold model of the linear
plant as CasADi Functions; :func:`generate_plant` turns them into
``pave_plant.h`` / ``pave_plant.c`` (+ ``pave_plant_casadi.c``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ..checks import MeasurementGuard
from ..errors import DesignError
from ..lti import StateSpace
from ..version import __version__
from .source import (
    CasadiSource,
    c_array,
    c_double,
    float_literals,
    generate_casadi,
    guard_values,
    real_values,
    render,
)

__all__ = [
    "GeneratedModule",
    "OUTPUT_FUNCTION",
    "STEP_FUNCTION",
    "generate_plant",
    "plant_functions",
    "write_controller_module",
    "write_module",
]


STEP_FUNCTION = "pave_plant_casadi_step"
OUTPUT_FUNCTION = "pave_plant_casadi_output"


@dataclass(frozen=True)
class GeneratedModule:
    """One generated C module.

    Attributes
    ----------
    name
        Symbol prefix and file stem (``"pave_plant"``, ``"pave_dmpc"`` ...).
    header
        The API header (``pave_plant.h``).
    source
        The wrapper to compile (``pave_plant.c``); it ``#include``s ``casadi_source``.
    casadi_source
        The CasADi-generated file (not compiled on its own).
    extra
        Further files the wrapper ``#include``s (the observer-based constrained DMPC
        includes the constrained DMPC's module ``pave_cdmpc``); not compiled on their own.
    """

    name: str
    header: Path
    source: Path
    casadi_source: Path
    extra: tuple[Path, ...] = ()

    @property
    def files(self) -> tuple[Path, ...]:
        """Every file of the module."""
        return (self.header, self.source, self.casadi_source, *self.extra)


def write_module(
    out: Path,
    name: str,
    cas: CasadiSource,
    header_values: Mapping[str, object],
    source_values: Mapping[str, object],
    real: str = "double",
    *,
    source_template: str | None = None,
) -> GeneratedModule:
    """Write ``name.h`` and ``name.c`` from their templates next to ``cas``.

    The templates are ``name.h.tmpl`` and ``name.c.tmpl`` (``source_template`` names
    another one for ``name.c``).  Both templates get ``VERSION`` and the C type's
    :func:`real_values` (``REAL``, ``MATH_HEADER``); the wrapper ``name.c`` also gets
    ``CASADI_INCLUDE``, the ``#include`` of the CasADi-generated file with the
    ``casadi_real`` guard for ``real`` (the type ``cas`` was generated for).
    """
    types = real_values(real)
    literals = float_literals if real == "float" else str  # a float file has float constants
    header = out / f"{name}.h"
    header.write_text(
        literals(render(f"{name}.h.tmpl", VERSION=__version__, **types, **header_values)),
        encoding="utf-8",
    )
    source = out / f"{name}.c"
    include = render("casadi_include.c.tmpl", CASADI_FILE=cas.path.name, CASADI_REAL=real)
    source.write_text(
        literals(
            render(
                source_template or f"{name}.c.tmpl",
                VERSION=__version__,
                CASADI_INCLUDE=include,
                **types,
                **source_values,
            )
        ),
        encoding="utf-8",
    )
    return GeneratedModule(name, header, source, cas.path)


def write_controller_module(
    out: Path,
    name: str,
    cas: CasadiSource,
    guard: MeasurementGuard,
    step_function: str,
    header_values: Mapping[str, object],
    source_values: Mapping[str, object],
    real: str = "double",
) -> GeneratedModule:
    """:func:`write_module` for a controller whose step is the CasADi Function
    ``step_function`` of ``cas``: adds its measurement guard (``GUARD_H``, ``GUARD_C`` of
    :func:`~pavedesign.codegen.source.guard_values`), ``STEP_FUNCTION`` and the step's
    work sizes (``STEP_*``) to the templates' values."""
    g = guard_values(name, guard, real)
    return write_module(
        out,
        name,
        cas,
        {**header_values, "GUARD_H": g["GUARD_H"]},
        {
            "GUARD_C": g["GUARD_C"],
            **source_values,
            "STEP_FUNCTION": step_function,
            **cas.entries[step_function].sizes("STEP"),
        },
        real=real,
    )


def _check_discrete_siso(sys: StateSpace) -> float:
    """The sampling time of a discrete SISO model without feedthrough; raises otherwise."""
    if sys.dt is None:
        raise DesignError(
            "the plant model is continuous (dt = None); pass sys.discretize(dt), the "
            "ZOH model at the controller's sampling time"
        )
    if sys.n_inputs != 1 or sys.n_outputs != 1:
        raise DesignError(
            f"the plant has {sys.n_inputs} inputs and {sys.n_outputs} outputs; the "
            "generated code is for the valve voltage in and one output (linearize(output=...))"
        )
    if np.any(sys.D != 0):
        raise DesignError(f"D = {sys.D.tolist()} must be zero (the load does not feed through)")
    return float(sys.dt)


def plant_functions(sys: StateSpace) -> tuple[ca.Function, ca.Function]:
    """The ZOH plant as CasADi Functions ``step(x, u, d) -> x_next`` and ``output(x) -> y``.

    Parameters
    ----------
    sys
        Discrete model (``StateSpace.discretize``) with one input and one output.

    Returns
    -------
    tuple of casadi.Function
        ``pave_plant_casadi_step`` and ``pave_plant_casadi_output``.

    Notes
    -----
    The exact discretisation of Eq. 6 (the plant is affine, so the absolute state
    is used):

    .. math::
        x(k+1) = A_d x(k) + B_d u(k) + E_d d(k), \\qquad y(k) = C x(k)

    Raises
    ------
    DesignError
        When the model is continuous, not single-input single-output, or has D != 0.
    """
    _check_discrete_siso(sys)
    n, nd = sys.n_states, sys.E.shape[1]
    x = ca.SX.sym("x", n)
    u = ca.SX.sym("u")
    d = ca.SX.sym("d", nd)
    x_next = ca.mtimes(ca.DM(sys.A), x) + ca.DM(sys.B) * u + ca.mtimes(ca.DM(sys.E), d)
    y = ca.mtimes(ca.DM(sys.C), x)
    step = ca.Function(STEP_FUNCTION, [x, u, d], [x_next], ["x", "u", "d"], ["x_next"])
    output = ca.Function(OUTPUT_FUNCTION, [x], [y], ["x"], ["y"])
    return step, output


def generate_plant(
    sys: StateSpace,
    out_dir: str | Path,
    *,
    d_nominal: np.ndarray,
    model: str = "apt_load_system",
    real: str = "double",
) -> GeneratedModule:
    """Write ``pave_plant.h``, ``pave_plant.c`` and ``pave_plant_casadi.c`` into ``out_dir``.

    Parameters
    ----------
    sys
        Discrete plant model (see :func:`plant_functions`).
    out_dir
        Directory to write (created if missing).
    d_nominal
        Nominal disturbance ``[Q_B, F_d]`` (``Plant.nominal_disturbance``), baked
        in as ``pave_plant_d_nominal``.
    model
        Model name, for the header comment.
    real
        The C type of every real number (``"double"`` or ``"float"``): CasADi's
        ``casadi_real``, the wrappers, the header and the baked-in constants.

    Returns
    -------
    GeneratedModule
    """
    out = Path(out_dir)
    dt = _check_discrete_siso(sys)
    step, output = plant_functions(sys)
    d_nominal = np.asarray(d_nominal, dtype=float).reshape(-1)
    if d_nominal.shape != (sys.E.shape[1],):
        raise DesignError(
            f"d_nominal has shape {d_nominal.shape}; expected ({sys.E.shape[1]},) = (Q_B, F_d)"
        )
    cas = generate_casadi([step, output], out, "pave_plant_casadi", real=real)
    common = {
        "MODEL": model,
        "OUTPUT": sys.output_names[0] if sys.output_names else "y",
        "OUTPUT_UNIT": sys.output_units[0] if sys.output_units else "-",
        "DT": f"{dt:g}",
        "DT_C": c_double(dt, real),
        "NX": sys.n_states,
        "ND": sys.E.shape[1],
    }
    return write_module(
        out,
        "pave_plant",
        cas,
        common,
        {
            "D_NOMINAL": c_array(d_nominal, real),
            "STEP_FUNCTION": STEP_FUNCTION,
            "OUTPUT_FUNCTION": OUTPUT_FUNCTION,
            **cas.entries[STEP_FUNCTION].sizes("STEP"),
            **cas.entries[OUTPUT_FUNCTION].sizes("OUTPUT"),
        },
        real=real,
    )

"""Writing C sources: CasADi's code generator and the hand-written wrapper templates.

The hand-written C (headers, wrappers, ``example_main.c``, the bench harness) lives
in ``pavedesign/codegen/templates/`` as package data, read with
:mod:`importlib.resources` and filled with :class:`string.Template` (``${name}``
placeholders; C itself never uses ``$``).  A missing value raises, so no template
is ever written half-filled.

:func:`generate_casadi` writes one CasADi Function as C and records the sizes of
its work arrays (``sz_arg``, ``sz_res``, ``sz_iw``, ``sz_w``) so that the wrapper
can declare them as fixed-size arrays on the stack: the generated code never
allocates.
"""

from __future__ import annotations

import importlib.resources
import math
import string
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca

from ..errors import CodegenError

__all__ = [
    "CASADI_OPTIONS",
    "CasadiEntry",
    "CasadiSource",
    "c_array",
    "c_double",
    "generate_casadi",
    "read_template",
    "render",
    "valve_values",
]


CASADI_OPTIONS: dict[str, Any] = {  # CasADi option values: bool and str here
    "with_header": False,  # the wrapper's header is the API; CasADi's stays internal
    "with_export": False,  # no CASADI_SYMBOL_EXPORT decorations
    "verbose": False,
    "casadi_real": "double",
}
"""Options of :class:`casadi.CodeGenerator` used for every generated file."""


def read_template(name: str) -> str:
    """The text of the template ``name`` shipped in ``pavedesign/codegen/templates``."""
    res = importlib.resources.files("pavedesign.codegen").joinpath("templates", name)
    try:
        return res.read_text(encoding="utf-8")
    except FileNotFoundError as e:
        raise CodegenError(
            f"template {name!r} is missing from pavedesign/codegen/templates; reinstall pavedesign"
        ) from e


def render(name: str, **values: object) -> str:
    """Fill the template ``name`` with ``values``.

    Raises
    ------
    CodegenError
        When the template names a placeholder that is not given.
    """
    try:
        return string.Template(read_template(name)).substitute(
            {k: str(v) for k, v in values.items()}
        )
    except KeyError as e:
        raise CodegenError(f"template {name!r} needs a value for {e.args[0]!r}") from e


def c_double(value: float) -> str:
    """A C double literal that parses back to exactly ``value`` (17 significant digits).

    Raises
    ------
    CodegenError
        When ``value`` is NaN or infinite: no such gain may be baked into C.
    """
    v = float(value)
    if not math.isfinite(v):
        raise CodegenError(f"cannot bake the non-finite value {v!r} into C; check the design")
    return f"{v:.17e}"


def c_array(values: Iterable[float]) -> str:
    """A C initializer ``{a, b, ...}`` of exact double literals."""
    return "{" + ", ".join(c_double(v) for v in values) + "}"


def valve_values(u_min: float, u_max: float) -> dict[str, str]:
    """Template values of the valve range: ``U_MIN``/``U_MAX`` as exact C doubles
    (:func:`c_double`) and ``U_MIN_TXT``/``U_MAX_TXT`` as short text for comments."""
    return {
        "U_MIN": c_double(u_min),
        "U_MAX": c_double(u_max),
        "U_MIN_TXT": f"{u_min:g}",
        "U_MAX_TXT": f"{u_max:g}",
    }


@dataclass(frozen=True)
class CasadiEntry:
    """One entry point of a generated file and the work arrays it needs.

    Attributes
    ----------
    function
        The C name of the entry point ``int f(const double **arg, double **res,
        casadi_int *iw, double *w, int mem)`` (the CasADi Function's name).
    sz_arg, sz_res, sz_iw, sz_w
        Sizes of the work arrays from ``Function.sz_arg()`` ... ``sz_w()`` (at least
        1 each, so the wrapper's fixed-size arrays are legal C99).
    """

    function: str
    sz_arg: int
    sz_res: int
    sz_iw: int
    sz_w: int

    def sizes(self, tag: str) -> dict[str, int]:
        """Template values ``{tag}_SZ_ARG``, ``{tag}_SZ_RES``, ``{tag}_SZ_IW``, ``{tag}_SZ_W``."""
        return {
            f"{tag}_SZ_ARG": self.sz_arg,
            f"{tag}_SZ_RES": self.sz_res,
            f"{tag}_SZ_IW": self.sz_iw,
            f"{tag}_SZ_W": self.sz_w,
        }


@dataclass(frozen=True)
class CasadiSource:
    """CasADi Functions written as one C file.

    Attributes
    ----------
    path
        The generated ``.c`` file.  It is not compiled on its own: the hand-written
        wrapper ``#include``s it (see ``docs/codegen.md``).
    entries
        Function name -> :class:`CasadiEntry`.
    """

    path: Path
    entries: dict[str, CasadiEntry]


def generate_casadi(
    functions: Sequence[ca.Function], out_dir: str | Path, stem: str
) -> CasadiSource:
    """Write ``functions`` as ``out_dir/stem.c`` with CasADi's code generator.

    Parameters
    ----------
    functions
        The CasADi Functions; their names become C entry points, so they carry the
        module prefix (``pave_dmpc_casadi_step``) to avoid clashes when several
        generated modules are linked together.
    out_dir
        Directory to write into (created if missing).
    stem
        File name without ``.c``.

    Returns
    -------
    CasadiSource

    Raises
    ------
    CodegenError
        When CasADi cannot generate a function (the CasADi message is included).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    try:
        gen = ca.CodeGenerator(f"{stem}.c", dict(CASADI_OPTIONS))
        for f in functions:
            gen.add(f)
        gen.generate(str(out_dir) + "/")
    except RuntimeError as e:
        names = ", ".join(f.name() for f in functions)
        raise CodegenError(f"CasADi could not generate C for {names}: {e}") from e
    entries = {
        f.name(): CasadiEntry(
            f.name(),
            max(1, int(f.sz_arg())),
            max(1, int(f.sz_res())),
            max(1, int(f.sz_iw())),
            max(1, int(f.sz_w())),
        )
        for f in functions
    }
    return CasadiSource(out_dir / f"{stem}.c", entries)

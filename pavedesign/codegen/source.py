"""Writing C sources: CasADi's code generator and the hand-written wrapper templates.

The hand-written C (headers, wrappers, ``example_main.c``) lives
in ``pavedesign/codegen/templates/`` as package data, read with
:mod:`importlib.resources` and filled with :class:`string.Template` (``${name}``
placeholders; C itself never uses ``$``).  A missing value raises, so no template
is ever written half-filled.

:func:`generate_casadi` writes one CasADi Function as C and records the sizes of
its work arrays (``sz_arg``, ``sz_res``, ``sz_iw``, ``sz_w``) so that the wrapper
can declare them as fixed-size arrays (on the stack, or in the caller's state struct
as the constrained DMPC does): the generated code never allocates.  ``real="float"``
generates single-precision C (:func:`real_values`, :func:`float_literals`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca

from ..errors import CodegenError
from ..templates import fill_template, read_package_template

__all__ = [
    "CASADI_OPTIONS",
    "CasadiEntry",
    "CasadiSource",
    "FLT_MAX",
    "REALS",
    "c_array",
    "c_double",
    "check_real",
    "float_literals",
    "generate_casadi",
    "guard_values",
    "read_template",
    "real_values",
    "render",
    "sx_finite",
    "valve_values",
]


CASADI_OPTIONS: dict[str, Any] = {  # CasADi option values: bool and str here
    "with_header": False,  # the wrapper's header is the API; CasADi's stays internal
    "with_export": False,  # no CASADI_SYMBOL_EXPORT decorations
    "verbose": False,
    "casadi_real": "double",
}
"""Options of :class:`casadi.CodeGenerator` used for every generated file."""


REALS: tuple[str, ...] = ("double", "float")
"""The C types the code can be generated for (``pavedesign codegen --real``)."""

FLT_MAX = 3.4028234663852886e38
"""The largest finite C ``float``."""


def check_real(real: str) -> str:
    """``real`` if it is one of :data:`REALS`, else a :class:`CodegenError`."""
    if real not in REALS:
        raise CodegenError(
            f"real = {real!r} is not a C type the code can be generated for; choose one of "
            f"{list(REALS)} (--real)"
        )
    return real


def real_values(real: str) -> dict[str, str]:
    """Template values of the C type: ``REAL`` (``double``/``float``) and ``MATH_INCLUDE``
    (``<tgmath.h>`` for ``float``, so that ``fabs``, ``sqrt``, ``fmin``, ``fmax`` of a
    float are the single-precision functions, with complex.h's macro ``I`` undefined as
    C99 7.3.1 allows; ``<math.h>`` for ``double``)."""
    check_real(real)
    if real == "float":
        include = (
            "#include <tgmath.h> /* type-generic: fabs, sqrt, fmin, fmax of a float in float */\n"
            "#undef I /* complex.h's imaginary unit (none here; a PID state field is I) */"
        )
    else:
        include = "#include <math.h>"
    return {"REAL": real, "MATH_INCLUDE": include}


_C_TOKENS = re.compile(
    r'(/\*.*?\*/|//[^\n]*|"(?:\\.|[^"\\\n])*"|\'(?:\\.|[^\'\\\n])*\')'  # comments, strings
    r"|(?<![\w.])((?:\d+\.\d*|\.\d+)(?:[eE][-+]?\d+)?|\d+[eE][-+]?\d+)(?![\w.])",  # a double
    re.DOTALL,
)


def float_literals(code: str) -> str:
    """``code`` with every unsuffixed floating constant (``1.``, ``0.5``, ``1e-12``) made a
    ``float`` constant (``1.f``): comments and string literals are left alone.

    CasADi's generator with ``casadi_real = float`` still writes its runtime's constants
    (qrqp's tolerances, ``x - 1.``) as doubles, so the arithmetic around them is done in
    double: software-emulated calls on a single-precision FPU.  Every constant of the
    generated code is a tolerance or a small integer, exact or near enough in float.
    """
    return _C_TOKENS.sub(lambda m: m.group(1) or m.group(2) + "f", code)


def sx_finite(v: ca.SX) -> ca.SX:
    """``1`` where ``v`` is finite, ``0`` for NaN and +-inf (``|v| < inf`` is false for
    both): ``math.isfinite`` in a CasADi expression."""
    return ca.fabs(v) < ca.inf


def read_template(name: str) -> str:
    """The text of the template ``name`` shipped in ``pavedesign/codegen/templates``."""
    return read_package_template("pavedesign.codegen", name, CodegenError)


def render(name: str, **values: object) -> str:
    """Fill the template ``name`` with ``values``.

    Raises
    ------
    CodegenError
        When the template names a placeholder that is not given.
    """
    return fill_template(read_template(name), values, name, CodegenError)


def c_double(value: float, real: str = "double") -> str:
    """A C literal of type ``real`` for ``value``: for ``double`` one that parses back to
    exactly ``value`` (17 significant digits); for ``float`` the same digits with the
    ``f`` suffix (the compiler rounds them to the nearest float).

    Raises
    ------
    CodegenError
        When ``value`` is NaN or infinite (no such gain may be baked into C), or beyond
        the range of ``float`` for ``real="float"``.
    """
    v = float(value)
    if not math.isfinite(v):
        raise CodegenError(f"cannot bake the non-finite value {v!r} into C; check the design")
    if check_real(real) == "float":
        if abs(v) > FLT_MAX:
            raise CodegenError(
                f"the value {v!r} exceeds the float range ({FLT_MAX:.7g}); generate with "
                "real='double'"
            )
        return f"{v:.17e}f"
    return f"{v:.17e}"


def c_array(values: Iterable[float], real: str = "double") -> str:
    """A C initializer ``{a, b, ...}`` of :func:`c_double` literals of type ``real``."""
    return "{" + ", ".join(c_double(v, real) for v in values) + "}"


def valve_values(u_min: float, u_max: float, real: str = "double") -> dict[str, str]:
    """Template values of the valve range: ``U_MIN``/``U_MAX`` as exact C literals of
    type ``real`` (:func:`c_double`) and ``U_MIN_TXT``/``U_MAX_TXT`` as short text."""
    return {
        "U_MIN": c_double(u_min, real),
        "U_MAX": c_double(u_max, real),
        "U_MIN_TXT": f"{u_min:g}",
        "U_MAX_TXT": f"{u_max:g}",
    }


def _c_limit(value: float, real: str = "double") -> str:
    """A C ``real`` for a limit: exact, or ``HUGE_VAL`` / ``INFINITY`` (with its sign) for
    no limit (``INFINITY`` is a float: no promotion in single-precision code)."""
    v = float(value)
    if math.isinf(v):
        huge = "INFINITY" if real == "float" else "HUGE_VAL"
        return f"({huge})" if v > 0 else f"(-{huge})"
    return c_double(v, real)


def guard_values(prefix: str, guard: Any, real: str = "double") -> dict[str, str]:
    """Template values ``GUARD_H`` (macros and the ``<prefix>_guard`` struct:
    ``templates/guard.h.tmpl``) and ``GUARD_C`` (its static functions: ``guard.c.tmpl``) of
    a controller's :class:`~pavedesign.checks.MeasurementGuard`: the same range, rate and
    ``K`` baked in as exact C literals.

    Parameters
    ----------
    prefix
        Symbol prefix (``"pave_pid"``).
    guard
        The controller's ``guard``.
    real
        The generated C type (``double`` or ``float``).
    """
    lim = guard.limits
    y_lo, y_hi = (-math.inf, math.inf) if lim is None else (lim.y_min, lim.y_max)
    r_lo, r_hi = guard.reference_range()
    rate = math.inf if lim is None else float(lim.rate_max)
    k = guard.fault_after
    vals = {
        "p": prefix,
        "P": prefix.upper(),
        "REAL": real,
        "HUGE": "INFINITY" if real == "float" else "HUGE_VAL",
        "Y_MIN": _c_limit(y_lo, real),
        "Y_MAX": _c_limit(y_hi, real),
        "R_MIN": _c_limit(r_lo, real),
        "R_MAX": _c_limit(r_hi, real),
        "RATE_DT": _c_limit(rate * guard.dt, real),
        "FAULT_AFTER": str(int(k)),
    }
    return {"GUARD_H": render("guard.h.tmpl", **vals), "GUARD_C": render("guard.c.tmpl", **vals)}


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
    functions: Sequence[ca.Function],
    out_dir: str | Path,
    stem: str,
    *,
    options: Mapping[str, Any] | None = None,
    real: str = "double",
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
    options
        CasADi code-generator options added to :data:`CASADI_OPTIONS` (for instance
        ``{"avoid_stack": True}``: the scalars of SX functions live in the work array
        ``w`` instead of the C stack).
    real
        CasADi's ``casadi_real``: ``"double"`` or ``"float"`` (:data:`REALS`).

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
        gen = ca.CodeGenerator(
            f"{stem}.c", {**CASADI_OPTIONS, **(options or {}), "casadi_real": check_real(real)}
        )
        for f in functions:
            gen.add(f)
        gen.generate(str(out_dir) + "/")
    except RuntimeError as e:
        names = ", ".join(f.name() for f in functions)
        raise CodegenError(f"CasADi could not generate C for {names}: {e}") from e
    path = out_dir / f"{stem}.c"
    if real == "float":
        path.write_text(float_literals(path.read_text(encoding="utf-8")), encoding="utf-8")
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
    return CasadiSource(path, entries)

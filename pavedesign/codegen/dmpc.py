"""C code for the unconstrained Laguerre DMPC: ``pave_dmpc.h`` / ``pave_dmpc.c``.

The whole step of :class:`pavedesign.dmpc.DMPCController` with ``clamp=True`` --
the gain law with its internal :math:`x_m(k-1)`, :math:`u(k-1)`, the valve clamp
and the bad-measurement fallback -- is one CasADi Function
(:func:`dmpc_step_function`), generated as C and wrapped by the hand-written API of
``templates/pave_dmpc.h.tmpl``.  The gains are baked in as constants.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np

from ..checks import MeasurementGuard
from ..dmpc import DMPCController, DMPCDesign
from ..errors import CodegenError
from ..lti import apply_rows, law_rows
from .binding import ControllerBinding
from .plant import GeneratedModule, write_controller_module
from .source import c_double, generate_casadi, sx_finite, valve_values

STEP_FUNCTION = "pave_dmpc_casadi_step"


def _all(flags: ca.SX) -> ca.SX:
    out = flags[0]
    for i in range(1, flags.numel()):
        out = ca.logic_and(out, flags[i])
    return out


def _resolve(
    controller: DMPCController | DMPCDesign,
) -> tuple[DMPCDesign, float, float, float]:
    """``(design, u_min, u_max, dt)`` of a clamped controller or a design; raises if unfit."""
    if isinstance(controller, DMPCController):
        if not controller.clamp:
            raise CodegenError(
                "the controller has clamp=False; generated code always clamps the valve "
                "voltage: build it with DMPCController(design, clamp=True)"
            )
        design, lo, hi = controller.design, controller.u_min, controller.u_max
    elif isinstance(controller, DMPCDesign):
        design = controller
        lo, hi = design.valve_range
    else:
        raise CodegenError(
            f"expected a DMPCDesign or DMPCController, got {type(controller).__name__}"
        )
    if design.n_u != 1 or design.n_y != 1:
        raise CodegenError(
            f"the design has {design.n_u} inputs and {design.n_y} outputs; the generated "
            "C API is for one valve voltage and one load"
        )
    if design.dt is None:
        raise CodegenError("the design has dt = None; design it with dt= (design_for_plant)")
    return design, float(lo), float(hi), float(design.dt)


def dmpc_step_function(controller: DMPCController | DMPCDesign) -> ca.Function:
    """The DMPC step as a CasADi Function, equal to ``DMPCController(clamp=True).step``.

    Parameters
    ----------
    controller
        A design (clamped to its ``valve_range``) or a controller with ``clamp=True``
        (clamped to its ``u_min``, ``u_max``).

    Returns
    -------
    casadi.Function
        ``pave_dmpc_casadi_step(xm_prev[n], u_prev, xm[n], y, r) ->
        (u, xm_prev_next[n], u_prev_next)``.

    Notes
    -----
    Eq. 39 from the matrices of :meth:`~pavedesign.dmpc.DMPCDesign.law`, term by term
    (:func:`pavedesign.lti.apply_rows`, as the Python step), with the valve clamp
    (anti-windup: the applied voltage is stored as :math:`u(k-1)`):

    .. math::
        \\Delta u(k) = -K_x (x_m(k) - x_m(k-1)) - K_y (y(k) - r(k)), \\qquad
        u(k) = \\mathrm{clip}(u(k-1) + \\Delta u(k), u_{min}, u_{max}).

    When :math:`x_m(k)`, :math:`y - r` or the unclamped :math:`u` is not finite the
    step returns :math:`\\mathrm{clip}(u(k-1))` and keeps :math:`x_m(k-1)`; a
    non-finite :math:`x_m(k-1)` means "no previous state" (the Python
    ``x_prev = None``) and gives :math:`x_m(k) - x_m(k-1) = 0`.  Finiteness is tested
    as :math:`|v| < \\infty` (false for NaN and inf); the branches are selected,
    never blended, so a NaN in the unused branch does not leak.
    """
    design, lo, hi, _ = _resolve(controller)
    n = design.n_x
    xp = ca.SX.sym("xm_prev", n)
    up = ca.SX.sym("u_prev")
    x = ca.SX.sym("xm", n)
    y = ca.SX.sym("y")
    r = ca.SX.sym("r")
    u_rows, z_rows = law_rows(design.law())

    e = y - r
    ok_meas = ca.logic_and(_all(sx_finite(x)), sx_finite(e))
    known = _all(sx_finite(xp))
    # v = [z; w] = [x_m(k-1); u(k-1); x_m(k); y; r], x_m(k-1) := x_m(k) when unknown; the
    # law of DMPCDesign.law() term by term, as DMPCController.step (same rounding)
    v = [ca.if_else(known, xp[i], x[i]) for i in range(n)] + [up]
    v += [x[i] for i in range(n)] + [y, r]
    u_raw = apply_rows(u_rows, v)[0]
    ok = ca.logic_and(ok_meas, sx_finite(u_raw))

    def clamp(v: ca.SX) -> ca.SX:
        return ca.fmin(ca.fmax(v, lo), hi)

    u = ca.if_else(ok, clamp(u_raw), clamp(up))
    xp_next = ca.if_else(ok, ca.vertcat(*apply_rows(z_rows, [*v, u])[:n]), xp)
    return ca.Function(
        STEP_FUNCTION,
        [xp, up, x, y, r],
        [u, xp_next, u],
        ["xm_prev", "u_prev", "xm", "y", "r"],
        ["u", "xm_prev_next", "u_prev_next"],
    )


def generate_dmpc(
    controller: DMPCController | DMPCDesign,
    out_dir: str | Path,
    *,
    model: str = "apt_load_system",
    real: str = "double",
) -> GeneratedModule:
    """Write ``pave_dmpc.h``, ``pave_dmpc.c`` and ``pave_dmpc_casadi.c`` into ``out_dir``.

    Parameters
    ----------
    controller
        The design or clamped controller to generate (see :func:`dmpc_step_function`).
    out_dir
        Directory to write (created if missing).
    model
        Model name, for the header comment.
    real
        The C type of every real number (``"double"`` or ``"float"``): CasADi's
        ``casadi_real``, the wrappers, the header and the baked-in constants.

    Returns
    -------
    GeneratedModule

    Raises
    ------
    CodegenError
        For an unclamped controller, a design that is not SISO or has no ``dt``.
    """
    design, lo, hi, dt = _resolve(controller)
    out = Path(out_dir)
    cas = generate_casadi([dmpc_step_function(controller)], out, "pave_dmpc_casadi", real=real)
    Kx = np.asarray(design.Kx, dtype=float)[0]
    Ky = float(np.asarray(design.Ky, dtype=float)[0, 0])
    header = {
        "MODEL": model,
        "OUTPUT": design.output_name,
        "OUTPUT_UNIT": "t" if design.output_name == "load_t" else design.output_name,
        "DT": f"{dt:g}",
        "DT_C": c_double(dt, real),
        "A": f"{design.a:g}",
        "N": design.N,
        "NP": design.Np,
        "R_W": f"{design.r_w:g}",
        "RHO": f"{design.spectral_radius:.6f}",
        "KX": "[" + ", ".join(f"{v:.17g}" for v in Kx) + "]",
        "KY": f"{Ky:.17g}",
        "NX": design.n_x,
        **valve_values(lo, hi, real),
    }
    # a bare design has no limits: only non-finite samples are bad
    guard = (
        controller.guard if isinstance(controller, DMPCController) else MeasurementGuard(None, dt)
    )
    nan_vector = "{" + ", ".join(["NAN"] * design.n_x) + "}"
    return write_controller_module(
        out, "pave_dmpc", cas, guard, STEP_FUNCTION, header, {"NAN_VECTOR": nan_vector}, real
    )


API_TEXT = """\
```c
#define PAVE_DMPC_NX 5
typedef struct { double xm_prev[PAVE_DMPC_NX]; double u_prev; pave_dmpc_guard guard; }
    pave_dmpc_state;
void pave_dmpc_init(pave_dmpc_state *s, const double xm0[PAVE_DMPC_NX], double u0);
double pave_dmpc_step(pave_dmpc_state *s, const double xm[PAVE_DMPC_NX], double y, double r);
```

Call `pave_dmpc_init` once with the measured state and the voltage the plant is held
at, then `pave_dmpc_step` every `PAVE_DMPC_DT` s with the measured state `xm` (SI),
the measured load `y` and the reference `r` (t)."""


def dmpc_binding(module: GeneratedModule) -> ControllerBinding:
    """How ``pave_dmpc`` is called from C."""
    return ControllerBinding(
        module,
        "dmpc",
        "unconstrained Laguerre DMPC (pave_dmpc)",
        "pave_dmpc_state",
        "state",
        API_TEXT,
    )


__all__ = ["STEP_FUNCTION", "dmpc_binding", "dmpc_step_function", "generate_dmpc"]

"""C code for the output-feedback DMPC: ``pave_dmpc_obs.h`` / ``pave_dmpc_obs.c``.

The controller measures only the observer's signals (the load, by default) and runs the
DMPC on the estimate of a steady-state observer, with the conventions of
:mod:`pavedesign.estimation` (filter form, state :math:`[\\Delta x_m; z]`, a NaN skips
the correction, prediction with the applied increment):

- the unconstrained variant (:class:`pavedesign.dmpc.DMPCController` with
  ``observer=``) is one CasADi Function (:func:`obs_step_function`) evaluating the
  law of :meth:`pavedesign.estimation.ObserverDesign.law` term by term, as the Python
  step does (:func:`pavedesign.lti.apply_rows`), wrapped by
  ``templates/pave_dmpc_obs.c.tmpl``;
- the constrained variant (:class:`pavedesign.dmpc.ConstrainedDMPC` with
  ``observer=``) composes the observer with the generated constrained step: it writes
  ``pave_cdmpc`` (:func:`pavedesign.codegen.cdmpc.generate_cdmpc`) and a wrapper
  (``templates/pave_dmpc_obs_qp.c.tmpl``) that ``#include``s it and calls
  ``pave_cdmpc_solve`` (the constrained step without its own plausibility guard) on the
  estimate, as :meth:`ConstrainedDMPC.step` runs its QP on the observer's estimate.

Both share the header template ``pave_dmpc_obs.h.tmpl`` and the API::

    #define PAVE_DMPC_OBS_NY 1
    void pave_dmpc_obs_init(pave_dmpc_obs_state *s, const double y0[PAVE_DMPC_OBS_NY],
                            double u0);
    double pave_dmpc_obs_step(pave_dmpc_obs_state *s, const double y[PAVE_DMPC_OBS_NY],
                              double r);
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ..dmpc import DMPCController
from ..dmpc.constrained import ConstrainedDMPC
from ..errors import CodegenError
from ..lti import apply_rows, law_rows
from .binding import ControllerBinding
from .plant import GeneratedModule, write_module
from .source import (
    c_array,
    c_double,
    generate_casadi,
    guard_values,
    sx_finite,
    valve_values,
)

__all__ = [
    "STEP_FUNCTION",
    "dmpc_obs_binding",
    "generate_dmpc_obs",
    "is_observer_controller",
    "obs_step_function",
]

STEP_FUNCTION = "pave_dmpc_obs_casadi_step"


def is_observer_controller(controller: object) -> bool:
    """Whether ``controller`` is a DMPC with an observer (output feedback)."""
    return (
        isinstance(controller, DMPCController | ConstrainedDMPC)
        and getattr(controller, "observer", None) is not None
    )


def _check(controller: Any) -> Any:
    """The observer of a generatable controller; raises a :class:`CodegenError` if unfit."""
    if not is_observer_controller(controller):
        raise CodegenError(
            f"expected a DMPCController or ConstrainedDMPC with observer=, got "
            f"{type(controller).__name__} without one"
        )
    design = controller.design
    if design.n_u != 1 or design.n_y != 1:
        raise CodegenError(
            f"the design has {design.n_u} inputs and {design.n_y} outputs; the generated "
            "C API is for one valve voltage and one load"
        )
    if isinstance(controller, DMPCController) and not controller.clamp:
        raise CodegenError(
            "the controller has clamp=False; generated code always clamps the valve voltage: "
            "build it with DMPCController(design, observer=..., clamp=True)"
        )
    return controller.observer


def obs_step_function(controller: DMPCController) -> ca.Function:
    """The observer-based DMPC step as a CasADi Function, equal to
    ``DMPCController(design, observer=...).step`` after its guard.

    Parameters
    ----------
    controller
        A clamped single-input :class:`~pavedesign.dmpc.DMPCController` with an
        observer.

    Returns
    -------
    casadi.Function
        ``pave_dmpc_obs_casadi_step(chi_bar[n_o], u_prev, z[n_s], r) -> (u,
        chi_bar_next[n_o], chi_hat[n_o], measurement_ok, corrected)``.

    Notes
    -----
    Eq. 39 on the estimate in measurement form (:func:`pavedesign.estimation.observer_law`,
    state :math:`[\\bar\\chi; u(k-1)]`, input :math:`[z; r; u_a]`), evaluated term by
    term as the Python step (:func:`pavedesign.lti.apply_rows`):

    .. math::
        u = \\mathrm{clip}(-K_o F \\bar\\chi + u(k-1) - K_o L z + K_y r), \\quad
        \\bar\\chi^+ = A_o F \\bar\\chi - B_o u(k-1) + A_o L z + B_o u,

    with :math:`F = I - L C_o`; a non-finite :math:`z` takes the rows of ``L = 0``
    (prediction only); a non-finite :math:`r` holds :math:`\\mathrm{clip}(u(k-1))` and
    predicts with a zero increment, after the correction when :math:`z` is valid.
    ``corrected`` is 0 when the correction was skipped (a non-finite :math:`z`).  The
    branches are selected, never blended.
    """
    obs = _check(controller)
    if not isinstance(controller, DMPCController):
        raise CodegenError("obs_step_function is for the unconstrained DMPCController")
    no, ns = int(obs.n_o), int(obs.n_s)
    lo, hi = float(controller.u_min), float(controller.u_max)
    u_rows, z_rows = law_rows(obs.law())
    u_rows0, z_rows0 = law_rows(obs.law(correct=False))
    L = np.asarray(obs.L, dtype=float)
    n = no - ns

    chi = ca.SX.sym("chi_bar", no)
    up = ca.SX.sym("u_prev")
    z = ca.SX.sym("z", ns)
    r = ca.SX.sym("r")
    meas_ok = sx_finite(z[0])
    for j in range(1, ns):
        meas_ok = ca.logic_and(meas_ok, sx_finite(z[j]))
    r_ok = sx_finite(r)

    def clamp(v: ca.SX) -> ca.SX:
        return ca.fmin(ca.fmax(v, lo), hi)

    zeta = [chi[i] for i in range(no)] + [up]
    # measured: the corrected law on v = [chi_bar; u_prev; z; r]
    v1 = zeta + [z[j] for j in range(ns)] + [r]
    u1_raw = apply_rows(u_rows, v1)[0]
    # missing measurement: the prediction-only law on v = [chi_bar; u_prev; 0; r]
    v0 = zeta + [ca.SX(0.0)] * ns + [r]
    u0_raw = apply_rows(u_rows0, v0)[0]
    u_raw = ca.if_else(meas_ok, u1_raw, u0_raw)
    u_raw = ca.if_else(sx_finite(u_raw), u_raw, up)  # cannot happen with finite data
    u_run = clamp(u_raw)
    next1 = apply_rows(z_rows, [*v1, u_run])[:no]
    next0 = apply_rows(z_rows0, [*v0, u_run])[:no]
    # a non-finite reference: hold clip(u_prev), correct with a valid z, predict with
    # u_a = that voltage (as the Python step and the constrained controller)
    u_hold = clamp(up)
    vh1 = zeta + [z[j] for j in range(ns)] + [ca.SX(0.0), u_hold]
    vh0 = zeta + [ca.SX(0.0)] * ns + [ca.SX(0.0), u_hold]
    nexth1 = apply_rows(z_rows, vh1)[:no]
    nexth0 = apply_rows(z_rows0, vh0)[:no]
    nexth = [ca.if_else(meas_ok, nexth1[i], nexth0[i]) for i in range(no)]
    u = ca.if_else(r_ok, u_run, u_hold)
    chi_next = [
        ca.if_else(r_ok, ca.if_else(meas_ok, next1[i], next0[i]), nexth[i]) for i in range(no)
    ]
    # the estimate chi(k|k) (telemetry): chi_bar + L (z - chi_bar[n:]), as the Python step
    corr = []
    for i in range(no):
        acc = float(L[i, 0]) * (z[0] - chi[n])
        for j in range(1, ns):
            acc = acc + float(L[i, j]) * (z[j] - chi[n + j])
        corr.append(chi[i] + acc)
    corrected = meas_ok
    chi_hat = [ca.if_else(corrected, corr[i], chi[i]) for i in range(no)]
    return ca.Function(
        STEP_FUNCTION,
        [chi, up, z, r],
        [u, ca.vertcat(*chi_next), ca.vertcat(*chi_hat), meas_ok, corrected],
        ["chi_bar", "u_prev", "z", "r"],
        ["u", "chi_bar_next", "chi_hat", "measurement_ok", "corrected"],
    )


def _matrix(M: np.ndarray, real: str) -> str:
    return "{" + ",\n  ".join(c_array(row, real) for row in np.atleast_2d(M)) + "}"


def generate_dmpc_obs(
    controller: DMPCController | ConstrainedDMPC,
    out_dir: str | Path,
    *,
    model: str = "apt_load_system",
    real: str = "double",
) -> GeneratedModule:
    """Write ``pave_dmpc_obs.h``, ``pave_dmpc_obs.c`` (and its CasADi or ``pave_cdmpc`` files).

    Parameters
    ----------
    controller
        A clamped :class:`~pavedesign.dmpc.DMPCController` or a
        :class:`~pavedesign.dmpc.ConstrainedDMPC` (the settings
        :func:`pavedesign.codegen.cdmpc.generate_cdmpc` supports), with an observer.
    out_dir
        Directory to write (created if missing).
    model
        Model name, for the header comment.
    real
        The C type of every real number (``"double"`` or ``"float"``).

    Returns
    -------
    GeneratedModule
        For the constrained variant, ``extra`` holds the ``pave_cdmpc`` files the
        wrapper ``#include``s (compile ``pave_dmpc_obs.c`` alone).

    Raises
    ------
    CodegenError
        For a controller without an observer, an unclamped or MIMO one, or constrained
        settings the constrained generator refuses.
    """
    obs = _check(controller)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    header, source = _common_values(controller, obs, model, real)
    L = np.asarray(obs.L, dtype=float)
    if isinstance(controller, ConstrainedDMPC):
        from .cdmpc import generate_cdmpc

        qp = generate_cdmpc(controller, out, model=model, real=real)
        header.update(
            LAW_TITLE="the constrained DMPC (pave_cdmpc)",
            FLAG=" --constrained",
            PYTHON_TXT="pavedesign.dmpc.ConstrainedDMPC(design, observer=...) with the\n"
            " *   QP's optimum",
            LAW_TXT="pave_cdmpc_solve(&s->qp, dxm_hat, M z_hat, r): the constrained\n"
            " *             step on x_e = [dxm_hat; M z_hat - r] (its QP, fallback, clamp)",
            BAD_R_TXT="a non-finite reference holds u(k-1)\n"
            " * (status NON_FINITE_INPUT in s.qp) and the observer predicts with a zero "
            "increment.",
            QP_INCLUDE='#include "pave_cdmpc.h"\n',
            QP_MEMBER="\n  pave_cdmpc_state qp;               /* the constrained step's state "
            "(xm_prev unused) */",
        )
        source.update(
            A_O=_matrix(np.asarray(obs.A), real),
            B_O=c_array(np.asarray(obs.B)[:, 0], real),
            L_O=_matrix(L, real),
            M_O=c_array(np.asarray(obs.M)[0], real),
        )
        module = write_module(
            out,
            "pave_dmpc_obs",
            _NoCasadi(qp.casadi_source),  # type: ignore[arg-type]
            header,
            source,
            real,
            source_template="pave_dmpc_obs_qp.c.tmpl",
        )
        return GeneratedModule(
            module.name, module.header, module.source, qp.casadi_source, (qp.header, qp.source)
        )
    cas = generate_casadi([obs_step_function(controller)], out, "pave_dmpc_obs_casadi", real=real)
    header.update(
        LAW_TITLE="the unconstrained DMPC (Eq. 39)",
        FLAG="",
        PYTHON_TXT="pavedesign.dmpc.DMPCController(design, observer=..., clamp=True)",
        LAW_TXT="clip(u_prev - Kx dxm_hat - Ky (M z_hat - r))",
        BAD_R_TXT="a non-finite reference holds u(k-1)\n"
        " * (also counted in s.skipped) and the observer predicts with a zero increment.",
        QP_INCLUDE="",
        QP_MEMBER="",
    )
    source.update(STEP_FUNCTION=STEP_FUNCTION, **cas.entries[STEP_FUNCTION].sizes("STEP"))
    return write_module(out, "pave_dmpc_obs", cas, header, source, real)


def _common_values(
    controller: DMPCController | ConstrainedDMPC, obs: Any, model: str, real: str
) -> tuple[dict[str, object], dict[str, object]]:
    """Template values of ``pave_dmpc_obs`` shared by both variants (:func:`generate_dmpc_obs`):
    the design and observer in the header comment, the sizes, the valve and the guard."""
    design = controller.design
    n, ns, no = design.n_x, int(obs.n_s), int(obs.n_o)
    dt = float(controller.dt)
    if isinstance(controller, ConstrainedDMPC):
        lo, hi = float(controller.u_min[0]), float(controller.u_max[0])
    else:
        lo, hi = float(controller.u_min), float(controller.u_max)
    guard = guard_values("pave_dmpc_obs", controller.guard, real)
    measured = tuple(obs.measured)
    i_guard = measured.index(design.output_name) if design.output_name in measured else None
    guard_call = (
        "/* the controlled output is not measured: no plausibility check */"
        if i_guard is None
        else f"z[{i_guard}] = pave_dmpc_obs_guard_measurement(&s->guard, z[{i_guard}]);"
    )
    L = np.asarray(obs.L, dtype=float)
    units = dict(zip(measured, obs.units, strict=True))
    header: dict[str, object] = {
        "MODEL": model,
        "OUTPUT": design.output_name,
        "OUTPUT_UNIT": "t" if design.output_name == "load_t" else design.output_name,
        "DT": f"{dt:g}",
        "DT_C": c_double(dt, real),
        "A": f"{design.a:g}",
        "N": design.N,
        "NP": design.Np,
        "R_W": f"{design.r_w:g}",
        "METHOD": obs.method,
        "OBS_RHO": f"{obs.spectral_radius:.6f}",
        "CL_RHO": f"{float(np.max(np.abs(obs.closed_loop_eigenvalues))):.6f}",
        "MEASURED_TXT": ", ".join(f"{m} ({units[m]})" for m in measured),
        "L_TXT": "["
        + ", ".join(f"{v:.17g}" for v in L.ravel())
        + "]"
        + (f" ({no} x {ns}, row-major)" if ns > 1 else ""),
        "NX": n,
        "NY": ns,
        "NO": no,
        "GUARD_H": guard["GUARD_H"],
        **valve_values(lo, hi, real),
    }
    source: dict[str, object] = {"GUARD_C": guard["GUARD_C"], "GUARD_CALL": guard_call}
    return header, source


class _NoCasadi:
    """A stand-in for :class:`~pavedesign.codegen.source.CasadiSource` of a wrapper that
    includes no CasADi file of its own (its ``CASADI_INCLUDE`` is a comment)."""

    def __init__(self, path: Path) -> None:
        self.path = path


API_TEXT = """\
```c
#define PAVE_DMPC_OBS_NY 1   /* the measured signals: the load (t) */
typedef struct {
  double chi_bar[PAVE_DMPC_OBS_NO]; double chi_hat[PAVE_DMPC_OBS_NO]; double u_prev;
  int skipped; int measurement_ok; pave_dmpc_obs_guard guard;
  /* constrained: */ pave_cdmpc_state qp;
} pave_dmpc_obs_state;
void pave_dmpc_obs_init(pave_dmpc_obs_state *s, const double y0[PAVE_DMPC_OBS_NY], double u0);
double pave_dmpc_obs_step(pave_dmpc_obs_state *s, const double y[PAVE_DMPC_OBS_NY], double r);
```

Call `pave_dmpc_obs_init` once with the measured signals and the voltage the plant is
held at, then `pave_dmpc_obs_step` every `PAVE_DMPC_OBS_DT` s with the measured signals
`y` (the load in t) and the reference `r` (t).  Nothing but the load is measured."""


def dmpc_obs_binding(module: GeneratedModule, real: str = "double") -> ControllerBinding:
    """How ``pave_dmpc_obs`` is called from C."""
    constrained = bool(module.extra)
    return ControllerBinding(
        module,
        "dmpc_obs_constrained" if constrained else "dmpc_obs",
        "output-feedback "
        + ("constrained " if constrained else "")
        + "Laguerre DMPC with a steady-state observer (pave_dmpc_obs)",
        "pave_dmpc_obs_state",
        "signals",
        API_TEXT,
        real,
    )

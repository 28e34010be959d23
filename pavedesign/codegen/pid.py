"""C code for the PID baseline: ``pave_pid.h`` / ``pave_pid.c``.

The step of :class:`pavedesign.pid.PID` -- filtered derivative on the measurement,
back-calculation anti-windup, valve clamp and the hold on a non-finite input -- is
one CasADi Function (:func:`pid_step_function`) generated as C; the gains are baked
in as constants.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca

from ..errors import CodegenError
from ..lti import apply_rows, law_rows
from ..pid import PID
from .binding import ControllerBinding
from .plant import GeneratedModule, write_controller_module
from .source import c_double, generate_casadi, valve_values

STEP_FUNCTION = "pave_pid_casadi_step"


def pid_step_function(pid: PID) -> ca.Function:
    """The PID step as a CasADi Function, equal to :meth:`pavedesign.pid.PID.step`.

    Parameters
    ----------
    pid
        The controller whose gains, limits, ``Tt`` and ``b`` are baked in.

    Returns
    -------
    casadi.Function
        ``pave_pid_casadi_step(I, D, y_prev, u_prev, y, r) -> (u, I_next, D_next,
        y_prev_next)``.

    Notes
    -----
    The matrices of :meth:`pavedesign.pid.PID.law`, evaluated term by term
    (:func:`pavedesign.lti.apply_rows`) as the Python step does, so that the rounding is
    the same; with :math:`h` the sampling time and :math:`e = r - y` they implement

    .. math::
        P = K_p (b r - y), \\quad D^+ = \\frac{T_f D - K_d (y - y^-)}{T_f + h}, \\quad
        v = P + I + D^+,

        u = \\min(\\max(v, u_{min}), u_{max}), \\quad
        I^+ = I + \\left(K_i h\\, e + \\frac{h}{T_t}(u - v)\\right).

    A non-finite ``y`` or ``r``, or inputs so large that ``r - y``, ``v`` or :math:`I^+`
    overflow (tested as :math:`|s| < \\infty`), return ``u_prev`` and leave the state
    unchanged, as the Python step does.
    """
    if not isinstance(pid, PID):
        raise CodegenError(f"expected a pavedesign.pid.PID, got {type(pid).__name__}")
    Ik, D, yp, up, y, r = (ca.SX.sym(n) for n in ("I", "D", "y_prev", "u_prev", "y", "r"))
    u_rows, z_rows = law_rows(pid.law())
    # the law of PID.law() term by term, as PID.step (same rounding)
    w = [Ik, D, yp, y, r]
    v = apply_rows(u_rows, w)[0]
    u = ca.fmin(ca.fmax(v, pid.u_min), pid.u_max)
    I_new, D_new, _ = apply_rows(z_rows, [*w, u])
    # a bad sample: non-finite y or r, or finite inputs so large that r - y, v or I overflow
    finite = [ca.fabs(s) < ca.inf for s in (y, r, r - y, v, I_new)]
    ok = ca.logic_and(ca.logic_and(finite[0], finite[1]), ca.logic_and(finite[2], finite[3]))
    ok = ca.logic_and(ok, finite[4])
    return ca.Function(
        STEP_FUNCTION,
        [Ik, D, yp, up, y, r],
        [
            ca.if_else(ok, u, up),
            ca.if_else(ok, I_new, Ik),
            ca.if_else(ok, D_new, D),
            ca.if_else(ok, y, yp),
        ],
        ["I", "D", "y_prev", "u_prev", "y", "r"],
        ["u", "I_next", "D_next", "y_prev_next"],
    )


def generate_pid(
    pid: PID, out_dir: str | Path, *, model: str = "apt_load_system", real: str = "double"
) -> GeneratedModule:
    """Write ``pave_pid.h``, ``pave_pid.c`` and ``pave_pid_casadi.c`` into ``out_dir``.

    Parameters
    ----------
    pid
        The controller to generate.
    out_dir
        Directory to write (created if missing).
    model
        Model name of the closed loop, for the header comment.

    Returns
    -------
    GeneratedModule
    """
    out = Path(out_dir)
    cas = generate_casadi([pid_step_function(pid)], out, "pave_pid_casadi", real=real)
    g = pid.gains
    values = {
        "MODEL": model,
        "KP": f"{g.Kp:.17g}",
        "KI": f"{g.Ki:.17g}",
        "KD": f"{g.Kd:.17g}",
        "TF": f"{g.Tf:.17g}",
        "TT": f"{pid.Tt:.17g}",
        "B": f"{pid.b:.17g}",
        "DT": f"{pid.dt:g}",
        "DT_C": c_double(pid.dt, real),
        **valve_values(pid.u_min, pid.u_max, real),
    }
    source = {"KP_B1": c_double(g.Kp * (pid.b - 1.0), real)}
    return write_controller_module(
        out, "pave_pid", cas, pid.guard, STEP_FUNCTION, values, source, real
    )


API_TEXT = """\
```c
typedef struct { double I; double D; double y_prev; double u; pave_pid_guard guard; }
    pave_pid_state;
void pave_pid_init(pave_pid_state *s, double y0, double u0);
double pave_pid_step(pave_pid_state *s, double y, double r);
```

Call `pave_pid_init` once with the measured load and the voltage the plant is held
at, then `pave_pid_step` every `PAVE_PID_DT` s with the measured load `y` and the
reference `r` (t)."""


def pid_binding(module: GeneratedModule) -> ControllerBinding:
    """How ``pave_pid`` is called from C."""
    return ControllerBinding(
        module, "pid", "PID baseline (pave_pid)", "pave_pid_state", "output", API_TEXT
    )


__all__ = ["STEP_FUNCTION", "generate_pid", "pid_binding", "pid_step_function"]

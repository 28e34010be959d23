"""C code for the constrained Laguerre DMPC: ``pave_cdmpc.h`` / ``pave_cdmpc.c``.

The step solves the QP of :class:`~pavedesign.dmpc.ConstrainedDMPC` in stages:

1. a dense dual active-set method written in the C wrapper (``pave_cdmpc_dense_qp`` in
   ``templates/pave_cdmpc.c.tmpl``: Goldfarb-Idnani in the form of DAQP, on the baked-in
   Gram matrix of the unit rows, warm-started from the previous active set, accepted only
   with a KKT certificate; values from :func:`dense_qp_values`);
2. CasADi's active-set solver qrqp (``casadi.conic(..., "qrqp")``), generated as C with
   the rest of the step: plain C99, reentrant and allocation-free, exact at its optimum;
3. Hildreth's dual coordinate ascent (Wang 2009, Section 2.4; :func:`hildreth_function`)
   for the multipliers, and qrqp started from them, for the QPs on which qrqp cycles;
4. the Python controller's documented solver-failure fallback (the unconstrained law,
   rate-limited, clamped), with status ``PAVE_CDMPC_SOLVER_ERROR``.

The QP is given to the solvers in the equivalent form with ``H = I`` (``z = R eta``,
``Omega = R^T R``) and unit-norm rows.  The step is four CasADi Functions: ``pre``
(measurement checks, the QP data ``q, l, u`` built from the controller's public ``design``,
``A``, ``P``, limits and window, the skip test and the unconstrained and fallback
candidates), ``qp`` (qrqp and ``u = u(k-1) + L(0)^T eta``), ``ip`` (Hildreth) and
``polish`` (qrqp from its multipliers); the hand-written wrapper runs the dense active set
and chooses between them as the Python step does.  Why these solvers, and what they were
measured against: ``docs/codegen.md``.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ..dmpc.constrained import INPUT_LIMIT, ConstrainedDMPC
from ..errors import CodegenError
from .binding import ControllerBinding
from .plant import GeneratedModule, write_module
from .source import (
    CasadiEntry,
    c_array,
    c_double,
    check_real,
    generate_casadi,
    guard_values,
    sx_finite,
    valve_values,
)
from .stack import measure_stack

PRE_FUNCTION = "pave_cdmpc_casadi_fn_pre"
QP_FUNCTION = "pave_cdmpc_casadi_fn_qp"
IP_FUNCTION = "pave_cdmpc_casadi_fn_ip"
POLISH_FUNCTION = "pave_cdmpc_casadi_fn_polish"

QRQP_OPTIONS: dict[str, Any] = {  # CasADi option values: bool, int, float, str
    "print_iter": False,
    "print_header": False,
    "print_info": False,
    "error_on_fail": False,
    "max_iter": 50,
}
"""qrqp options: silent, and an iteration limit that bounds the worst-case step time
(a successful solve takes 2-8 iterations on this problem; a cycling one never ends)."""

RECOVERY_SWEEPS = 300
"""Sweeps of Hildreth's dual coordinate ascent in the recovery stage (enough for qrqp
started from its multipliers to solve the QPs on which cold qrqp fails:
``docs/codegen.md``)."""

POLISH_OPTIONS: dict[str, Any] = {**QRQP_OPTIONS, "min_lam": 1e-6}
"""qrqp started from Hildreth's multipliers: those below 1e-6 count as inactive."""


def _sizes(ctrl: ConstrainedDMPC) -> tuple[int, int]:
    """``(nz, nc)``: QP variables and constraint rows of the controller."""
    A = np.asarray(ctrl.A)
    return int(A.shape[1]), int(A.shape[0])


def _check(ctrl: ConstrainedDMPC) -> None:
    if not isinstance(ctrl, ConstrainedDMPC):
        raise CodegenError(f"expected a ConstrainedDMPC, got {type(ctrl).__name__}")
    design = ctrl.design
    if design.n_u != 1 or design.n_y != 1:
        raise CodegenError(
            f"the controller has {design.n_u} inputs and {design.n_y} outputs; the generated "
            "C API is for one valve voltage and one load"
        )
    nz, nc = _sizes(ctrl)
    w = int(ctrl.window)
    if nz > design.N_total:  # the slack variable of the soft output limits
        raise CodegenError(
            "soft output limits (y_min/y_max) are not generated; generate the controller "
            "without y_min/y_max (input window and rate limits are supported)"
        )
    has_du = bool(np.isfinite(ctrl.du_min[0]) or np.isfinite(ctrl.du_max[0]))
    if nz != design.N_total or nc != (2 * w if has_du else w):
        raise CodegenError(
            f"unexpected QP layout of the ConstrainedDMPC: {nz} variables, {nc} rows for "
            f"window {w} (rate limits: {has_du}); pavedesign.codegen.cdmpc needs updating"
        )
    if not ctrl.skip_inactive:
        raise CodegenError(
            "skip_inactive=False is not generated: the C step returns the unconstrained "
            "optimum when it is feasible (it is the QP's optimum); use skip_inactive=True"
        )


def qp_transform(ctrl: ConstrainedDMPC) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The form of the QP given to qrqp: ``(R_inv, A3, row_norms)``.

    With :math:`P = R^T R` (Cholesky), :math:`z = R\\eta`, the QP
    :math:`\\min \\tfrac12\\eta^T P\\eta + q^T\\eta,\\ l \\le A\\eta \\le u` is
    :math:`\\min \\tfrac12 z^T z + (R^{-T}q)^T z,\\ l/s \\le A_3 z \\le u/s` with
    :math:`A_3 = \\mathrm{diag}(s)^{-1} A R^{-1}` and :math:`s` the row norms of
    :math:`A R^{-1}`: the same optimum, better conditioned for the active set.
    """
    P = np.asarray(ctrl.P, dtype=float)
    R = np.linalg.cholesky(P).T
    R_inv = np.linalg.inv(R)
    A2 = np.asarray(ctrl.A, dtype=float) @ R_inv
    s = np.linalg.norm(A2, axis=1)
    if np.any(s == 0):
        raise CodegenError("the constrained DMPC has an all-zero constraint row")
    return R_inv, A2 / s[:, None], s


RUNTIME_PARTS: tuple[str, ...] = ("A3", "G", "w_u", "s", "R_inv", "A_eta", "Psi", "K_eta", "K")
"""The parts of the run-time data vector ``d`` (:func:`runtime_data`), in its order: the
QP of :func:`qp_transform` (``A3``, its Gram matrix ``G``, ``w_u`` with
:math:`u = u(k-1) + w_u^T z`, the row norms ``s``, ``R_inv``), the constraint rows
``A_eta`` of :attr:`ConstrainedDMPC.A` and the design's ``Psi``, ``K_eta``, ``K``."""


def runtime_layout(nz: int, nc: int, ne: int) -> dict[str, tuple[int, int, int]]:
    """``part -> (offset, rows, cols)`` of the run-time data vector, each part row-major.

    Parameters
    ----------
    nz, nc, ne
        QP variables (``N_total``), constraint rows and the augmented state size
        :math:`n_e = n + 1`.
    """
    shapes = {
        "A3": (nc, nz), "G": (nc, nc), "w_u": (nz, 1), "s": (nc, 1), "R_inv": (nz, nz),
        "A_eta": (nc, nz), "Psi": (nz, ne), "K_eta": (nz, ne), "K": (ne, 1),
    }  # fmt: skip
    out, o = {}, 0
    for name in RUNTIME_PARTS:
        r, c = shapes[name]
        out[name] = (o, r, c)
        o += r * c
    return out


def runtime_data_size(nz: int, nc: int, ne: int) -> int:
    """Length of the run-time data vector of :func:`runtime_layout`."""
    o, r, c = runtime_layout(nz, nc, ne)[RUNTIME_PARTS[-1]]
    return o + r * c


def runtime_data(ctrl: ConstrainedDMPC) -> np.ndarray:
    """The run-time data vector ``d`` of a controller (:func:`runtime_layout`).

    What the run-time build (``generate_cdmpc(..., runtime=True)``) reads at every step
    instead of baked-in constants: the same numbers the baked build writes as literals
    (:func:`qp_transform`, :func:`dense_qp_values`, the design's gains), so that one
    build serves every design of the same shape.

    Returns
    -------
    numpy.ndarray
        The parts of :data:`RUNTIME_PARTS` for the QP of Wang (2009), Section 3.6 (see
        :func:`cdmpc_functions`), each row-major, concatenated.

    Raises
    ------
    CodegenError
        For a controller the generated C does not cover (see :func:`cdmpc_functions`).
    """
    _check(ctrl)
    design = ctrl.design
    nz, nc = _sizes(ctrl)
    R_inv, A3, s = qp_transform(ctrl)
    L0 = np.asarray(design.L0_matrix, dtype=float)[:, 0]
    parts = {
        "A3": A3,
        "G": A3 @ A3.T,
        "w_u": R_inv[: design.N_total, :].T @ L0,
        "s": s,
        "R_inv": R_inv,
        "A_eta": np.asarray(ctrl.A, dtype=float)[:, : design.N_total],
        "Psi": np.asarray(design.Psi, dtype=float),
        "K_eta": np.asarray(design.K_eta, dtype=float),
        "K": np.asarray(design.K, dtype=float)[0],
    }
    d = np.concatenate([np.ascontiguousarray(parts[k], dtype=float).ravel() for k in RUNTIME_PARTS])
    if d.size != runtime_data_size(nz, nc, design.n_e):
        raise CodegenError(
            f"run-time data of {d.size} numbers; pavedesign.codegen.cdmpc needs updating"
        )
    return d


def _runtime_part(d: Any, layout: dict[str, tuple[int, int, int]], name: str) -> Any:
    """Part ``name`` of the symbolic data vector ``d`` as a (rows, cols) matrix."""
    o, r, c = layout[name]
    return ca.reshape(d[o : o + r * c], c, r).T  # row-major storage, column-major reshape


def hildreth_function(
    A3: np.ndarray, sweeps: int = RECOVERY_SWEEPS, *, runtime_size: int | None = None
) -> ca.Function:
    r"""Hildreth's dual coordinate ascent for ``min 1/2 z'z + g'z, lb <= A3 z <= ub``.

    The recovery stage's active-set finder (Wang 2009, Section 2.4, the QP method of
    the DMPC textbook the paper follows), as a CasADi Function whose sweeps are a
    loop in the generated C (``Function.fold``).

    Parameters
    ----------
    A3
        The constraint rows of :func:`qp_transform` (baked in; with ``runtime`` only
        their shape is used).
    sweeps
        Sweeps of the coordinate ascent.
    runtime_size
        ``None``: ``A3`` and its Gram matrix are baked in.  Otherwise the length of the
        run-time data vector ``d`` of :func:`runtime_data`, a last input from which they
        are read.

    Returns
    -------
    casadi.Function
        ``pave_cdmpc_casadi_fn_ip(g, lb, ub) -> (z, lam_a)`` (``(g, lb, ub, d)`` with
        ``runtime_size``) with CasADi's sign convention for ``lam_a`` (positive: upper bound
        active).

    Notes
    -----
    With the one-sided rows :math:`M = [A_3; -A_3]`, :math:`\gamma = [u_b; -l_b]`,
    the dual is :math:`\min_{\lambda \ge 0} \tfrac12\lambda^T M M^T\lambda +
    \lambda^T(\gamma + M g)`; each sweep updates every multiplier in turn,

    .. math::
        \lambda_i \leftarrow \max\left(0, -\frac{k_i + \sum_{j \ne i} h_{ij}
        \lambda_j}{h_{ii}}\right),

    and :math:`z = -g - M^T\lambda`.
    """
    nc, nz = A3.shape
    lam = ca.SX.sym("lam", 2 * nc)
    K = ca.SX.sym("K", 2 * nc)
    runtime = runtime_size is not None
    Gs = ca.SX.sym("G", nc * nc) if runtime else None
    pairs: list[list[tuple[int, Any]]]
    diag: list[Any]
    if Gs is not None:
        G_sym = Gs

        # Hd = M M^T = [[G, -G], [-G, G]] with the run-time G (row-major in the state)
        def hd(i: int, j: int) -> Any:
            v = G_sym[(i % nc) * nc + (j % nc)]
            return v if (i < nc) == (j < nc) else -v

        pairs = [[(j, hd(i, j)) for j in range(2 * nc) if j != i] for i in range(2 * nc)]
        diag = [hd(i, i) for i in range(2 * nc)]
    else:
        M = np.vstack([A3, -A3])
        Hd = M @ M.T
        pairs = [
            [(j, float(Hd[i, j])) for j in range(2 * nc) if j != i and Hd[i, j] != 0.0]
            for i in range(2 * nc)
        ]
        diag = [float(Hd[i, i]) for i in range(2 * nc)]
    cur = [lam[i] for i in range(2 * nc)]
    for i in range(2 * nc):
        acc = K[i]
        for j, h in pairs[i]:
            acc = acc + h * cur[j]
        cur[i] = ca.fmax(0.0, -acc / diag[i])
    # One accumulated state [lam; K] (K, and a run-time G, pass through), so the loop
    # stores nothing per sweep.
    state = ca.vertcat(lam, K) if Gs is None else ca.vertcat(lam, K, Gs)
    out = ca.vertcat(*cur, K) if Gs is None else ca.vertcat(*cur, K, Gs)
    sweep = ca.Function("pave_cdmpc_casadi_sweep", [state], [out])
    loop = sweep.fold(int(sweeps))
    gm = ca.MX.sym("g", nz)
    lbm = ca.MX.sym("lb", nc)
    ubm = ca.MX.sym("ub", nc)
    if runtime:
        dm = ca.MX.sym("d", int(runtime_size))  # type: ignore[arg-type]
        A3m = _runtime_part(dm, runtime_layout(nz, nc, 0), "A3")
        o, r, c = runtime_layout(nz, nc, 0)["G"]
        Gv = dm[o : o + r * c]
        Ag = ca.mtimes(A3m, gm)
        Kv = ca.vertcat(ubm, -lbm) + ca.vertcat(Ag, -Ag)
        lam_all = loop(ca.vertcat(ca.DM.zeros(2 * nc), Kv, Gv))[: 2 * nc]
        lam_a = lam_all[:nc] - lam_all[nc:]
        z = -gm - ca.mtimes(A3m.T, lam_a)
        return ca.Function(
            IP_FUNCTION, [gm, lbm, ubm, dm], [z, lam_a], ["g", "lb", "ub", "d"], ["z", "lam_a"]
        )
    Kv = ca.vertcat(ubm, -lbm) + ca.mtimes(ca.DM(M), gm)
    lam_all = loop(ca.vertcat(ca.DM.zeros(2 * nc), Kv))[: 2 * nc]
    z = -gm - ca.mtimes(ca.DM(M.T), lam_all)
    lam_a = lam_all[:nc] - lam_all[nc:]
    return ca.Function(IP_FUNCTION, [gm, lbm, ubm], [z, lam_a], ["g", "lb", "ub"], ["z", "lam_a"])


def cdmpc_functions(
    ctrl: ConstrainedDMPC, input_limit: float = INPUT_LIMIT, *, runtime: bool = False
) -> tuple[ca.Function, ca.Function, ca.Function, ca.Function]:
    """The constrained DMPC step as CasADi Functions ``pre``, ``qp``, ``ip``, ``polish``.

    Parameters
    ----------
    ctrl
        A single-input :class:`~pavedesign.dmpc.ConstrainedDMPC` with
        ``skip_inactive=True`` and no output limits (any window, rate limits, either
        fallback).
    input_limit
        Largest accepted magnitude of a measurement (:func:`c_limits`; the Python rule
        :data:`~pavedesign.dmpc.constrained.INPUT_LIMIT` for ``double``).
    runtime
        Read the design's matrices (:func:`runtime_layout`) from a last input ``d`` of
        every Function instead of baking them in: one build then serves every design of
        the same shape (state size, ``N``, window, rate limits, fallback, valve range;
        :mod:`pavedesign.sim.compiled`).

    Returns
    -------
    tuple of casadi.Function
        ``pave_cdmpc_casadi_fn_pre(xm_prev, u_prev, xm, y, r) -> (ok, feasible, u_unc,
        u_fb, g, lb, ub, xm_prev_next)``; ``..._fn_qp(g, lb, ub, u_prev, lam0) -> (u,
        lam_a)`` (qrqp, warm-started from the multipliers ``lam0`` of the previous
        step, or cold with ``lam0 = 0``); ``..._fn_ip(g, lb, ub) -> (z, lam_a)`` (Hildreth, see
        :func:`hildreth_function`) and ``..._fn_polish(g, lb, ub, u_prev, z0, lam0) ->
        (u, lam_a)`` (qrqp started from those multipliers).  A solver failure is a nonzero
        return of the generated C.

    Notes
    -----
    Wang (2009), Section 3.6, in the form of :class:`ConstrainedDMPC` (one stacked
    linear map of :math:`p = [x_e; u(k-1); r; 1]`, :math:`x_e = [\\Delta x_m; y - r]`):

    .. math::
        \\min_\\eta\\ \\tfrac12\\eta^T\\Omega\\eta + \\eta^T\\Psi x_e \\quad
        \\text{s.t.}\\quad u_{min} \\le u(k-1) + \\textstyle\\sum_{j=0}^{i} L(j)^T\\eta
        \\le u_{max},\\ i < N_w,

    :math:`u(k) = u(k-1) + L(0)^T\\eta^*`.  The unconstrained optimum
    :math:`\\eta^* = -\\Omega^{-1}\\Psi x_e` is returned without a QP when it satisfies
    every constraint (then it is the QP's optimum).
    """
    _check(ctrl)
    design = ctrl.design
    nz, nc = _sizes(ctrl)
    layout = runtime_layout(nz, nc, design.n_e)
    n_d = runtime_data_size(nz, nc, design.n_e)
    values = dict(zip(RUNTIME_PARTS, np.split(runtime_data(ctrl), np.cumsum(
        [layout[k][1] * layout[k][2] for k in RUNTIME_PARTS])[:-1]), strict=True))  # fmt: skip
    d_sx = ca.SX.sym("d", n_d)
    d_mx = ca.MX.sym("d", n_d)

    def part(name: str, d: Any = d_sx) -> Any:
        """A matrix of the design: a symbol of ``d`` (run time) or a constant."""
        if runtime:
            return _runtime_part(d, layout, name)
        _, r, c = layout[name]
        return ca.DM(values[name].reshape(r, c))

    extra_sx, extra_mx = ([d_sx], [d_mx]) if runtime else ([], [])
    extra_names = ["d"] if runtime else []
    pre = _pre_function(ctrl, part, input_limit, extra_sx, extra_names)
    A = part("A3", d_mx) if runtime else ca.DM(values["A3"].reshape(nc, nz))
    w_u = part("w_u", d_mx) if runtime else ca.DM(values["w_u"])
    qp, pol = _qrqp_functions(nz, nc, A, w_u, runtime, extra_mx, extra_names)
    ip = hildreth_function(values["A3"].reshape(nc, nz), runtime_size=n_d if runtime else None)
    return pre, qp, ip, pol


def _pre_function(
    ctrl: ConstrainedDMPC,
    part: Callable[[str], Any],
    input_limit: float,
    extra_sx: list[Any],
    extra_names: list[str],
) -> ca.Function:
    """The ``pre`` Function of :func:`cdmpc_functions`: the measurement checks, the
    unconstrained optimum and its feasibility test, and the transformed QP data (the
    design's matrices from ``part``: constants, or symbols of the run-time data)."""
    design = ctrl.design
    n = design.n_x
    nz, nc = _sizes(ctrl)
    w = int(ctrl.window)
    lo, hi = float(ctrl.u_min[0]), float(ctrl.u_max[0])
    du_lo, du_hi = float(ctrl.du_min[0]), float(ctrl.du_max[0])
    Psi, K_eta, K = part("Psi"), part("K_eta"), part("K")
    A_eta, R_inv, s = part("A_eta"), part("R_inv"), part("s")
    xp = ca.SX.sym("xm_prev", n)
    up = ca.SX.sym("u_prev")
    x = ca.SX.sym("xm", n)
    y = ca.SX.sym("y")
    r = ca.SX.sym("r")

    def plausible(v: ca.SX) -> ca.SX:  # the rule of ConstrainedDMPC.step (False for NaN)
        return ca.fabs(v) <= input_limit

    ok = plausible(y - r)
    ok = ca.logic_and(ok, plausible(r))
    for i in range(n):
        ok = ca.logic_and(ok, plausible(x[i]))
    known = sx_finite(xp[0])
    for i in range(1, n):
        known = ca.logic_and(known, sx_finite(xp[i]))
    dx = ca.if_else(known, x - xp, ca.SX.zeros(n))
    x_e = ca.vertcat(dx, y - r)
    # The QP data of ConstrainedDMPC (input window, then the optional rate window):
    #   q = Psi x_e,  u_min - u_prev <= sum_{j<=i} L(j)' eta <= u_max - u_prev,
    #   du_min <= L(i)' eta <= du_max;  eta* = -K_eta x_e,  du* = -K x_e.
    q = ca.mtimes(Psi, x_e)
    eta_star = -ca.mtimes(K_eta, x_e)
    du_star = -ca.dot(K, x_e)
    lb_rows = [lo - up] * w + [ca.SX(du_lo)] * (nc - w)
    ub_rows = [hi - up] * w + [ca.SX(du_hi)] * (nc - w)
    c_star = ca.mtimes(A_eta, eta_star)
    margins = ca.vertcat(*[c_star[i] - lb_rows[i] for i in range(nc)],
                         *[ub_rows[i] - c_star[i] for i in range(nc)])  # fmt: skip
    # every margin >= 0 (an AND of comparisons: libm's fmin is a call per margin; a NaN
    # margin is infeasible, as in the Python step's argmin test)
    feasible = margins[0] >= 0.0
    for i in range(1, 2 * nc):
        feasible = ca.logic_and(feasible, margins[i] >= 0.0)
    u_unc = up + du_star
    if ctrl.fallback == "hold":
        u_fb = up
    else:
        u_fb = up + ca.fmin(ca.fmax(du_star, du_lo), du_hi)
    g = ca.mtimes(R_inv.T, q)
    # Absent rate bounds are +-inf (the Python QP stores OSQP's 1e30): the solvers get inf.
    lb_s = ca.vertcat(*[lb_rows[i] / s[i] for i in range(nc)])
    ub_s = ca.vertcat(*[ub_rows[i] / s[i] for i in range(nc)])
    pre = ca.Function(
        PRE_FUNCTION,
        [xp, up, x, y, r, *extra_sx],
        [ok, feasible, u_unc, u_fb, g, lb_s, ub_s, ca.if_else(ok, x, xp)],
        ["xm_prev", "u_prev", "xm", "y", "r", *extra_names],
        ["ok", "feasible", "u_unc", "u_fb", "g", "lb", "ub", "xm_prev_next"],
    )

    return pre


def _qrqp_functions(
    nz: int,
    nc: int,
    A: Any,
    w_u: Any,
    runtime: bool,
    extra_mx: list[Any],
    extra_names: list[str],
) -> tuple[ca.Function, ca.Function]:
    """The ``qp`` and ``polish`` Functions of :func:`cdmpc_functions`: qrqp on the
    transformed QP (unit Hessian, constraint matrix ``A``), warm-started from the
    multipliers ``lam0``, its optimum mapped back to :math:`u = u(k-1) + w_u^T z`."""
    H = ca.DM.eye(nz)
    sp = {"h": H.sparsity(), "a": ca.Sparsity.dense(nc, nz) if runtime else A.sparsity()}
    qrqp = ca.conic("pave_cdmpc_casadi_qrqp", "qrqp", sp, QRQP_OPTIONS)
    polish = ca.conic("pave_cdmpc_casadi_polish", "qrqp", sp, POLISH_OPTIONS)
    gm = ca.MX.sym("g", nz)
    lbm = ca.MX.sym("lb", nc)
    ubm = ca.MX.sym("ub", nc)
    upm = ca.MX.sym("u_prev")
    z0 = ca.MX.sym("z0", nz)
    lam0 = ca.MX.sym("lam0", nc)
    # u = u_prev + L(0)' eta = u_prev + w' z
    sol = qrqp(h=H, g=gm, a=A, lba=lbm, uba=ubm, lam_a0=lam0)
    qp = ca.Function(
        QP_FUNCTION,
        [gm, lbm, ubm, upm, lam0, *extra_mx],
        [upm + ca.dot(w_u, sol["x"]), sol["lam_a"]],
        ["g", "lb", "ub", "u_prev", "lam0", *extra_names],
        ["u", "lam_a"],
    )
    sol = polish(h=H, g=gm, a=A, lba=lbm, uba=ubm, x0=z0, lam_a0=lam0)
    pol = ca.Function(
        POLISH_FUNCTION,
        [gm, lbm, ubm, upm, z0, lam0, *extra_mx],
        [upm + ca.dot(w_u, sol["x"]), sol["lam_a"]],
        ["g", "lb", "ub", "u_prev", "z0", "lam0", *extra_names],
        ["u", "lam_a"],
    )
    return qp, pol


QP_DATA_LIMIT = 1e120
"""Largest magnitude of the QP data ``g``, ``lb``, ``ub`` the C step hands to a solver
(``PAVE_CDMPC_QP_DATA_LIMIT``; absent bounds are exactly +-inf): beyond it, or NaN, the
sample is bad (hold, ``PAVE_CDMPC_NON_FINITE_INPUT``) before any solver runs.  With the
measurement within :data:`~pavedesign.dmpc.constrained.INPUT_LIMIT` and the state as
``pave_cdmpc_step`` leaves it, the data stay below :func:`qp_data_bound`, which
:func:`generate_cdmpc` requires to be 1e6 times below this limit: the check then only
catches a state struct corrupted by its caller (a huge ``xm_prev``, a NaN ``u_prev``),
and the C and Python steps agree on which samples are bad.  Products of two data values
(about 1e240 at most) stay far below the double range."""


def c_limits(real: str = "double") -> tuple[float, float]:
    """``(input_limit, qp_data_limit)`` of the C step for the C type ``real``.

    ``double``: :data:`~pavedesign.dmpc.constrained.INPUT_LIMIT` (the Python rule) and
    :data:`QP_DATA_LIMIT`.  ``float`` (largest finite 3.4e38): :data:`FLOAT_INPUT_LIMIT`
    and :data:`FLOAT_QP_DATA_LIMIT`, so that products of two data values stay finite.
    """
    if check_real(real) == "float":
        return FLOAT_INPUT_LIMIT, FLOAT_QP_DATA_LIMIT
    return INPUT_LIMIT, QP_DATA_LIMIT


FLOAT_INPUT_LIMIT = 1e10
"""Largest accepted ``|xm_i|``, ``|y - r|``, ``|r|`` of the single-precision C step: the
states reach about 1e7 (pressure in Pa), 1000 times below; beyond it (and below the
Python rule's 1e100) a sample is bad in the float C only."""

FLOAT_QP_DATA_LIMIT = 1e18
"""Largest QP datum of the single-precision C step (products of two stay below 1e36,
inside the float range)."""


def qp_data_bound(ctrl: ConstrainedDMPC, input_limit: float = INPUT_LIMIT) -> float:
    r"""Bound on ``|g|``, ``|lb|``, ``|ub|`` (finite ones) of the C step's QP for any sample
    the step accepts.

    With :math:`|x_m|, |x_m(k-1)|, |y - r| \le` :data:`INPUT_LIMIT` (so
    :math:`|\Delta x_m| \le 2\,` ``INPUT_LIMIT``) and :math:`u(k-1)` in the valve range:
    :math:`g = R^{-T}\Psi x_e` and the bounds of :func:`qp_transform` divided by the row
    norms.
    """
    design = ctrl.design
    n = design.n_x
    R_inv, _, s = qp_transform(ctrl)
    Nt = design.N_total
    Mg = np.abs(R_inv[:Nt, :Nt].T @ np.asarray(design.Psi, dtype=float))
    g_bound = input_limit * float(np.max(2.0 * Mg[:, :n].sum(axis=1) + Mg[:, n:].sum(axis=1)))
    lims = [ctrl.u_min[0], ctrl.u_max[0], ctrl.du_min[0], ctrl.du_max[0]]
    span = 2.0 * max(abs(float(v)) for v in lims if np.isfinite(v))
    return max(g_bound, span / float(np.min(s)))


DENSE_MAX_ITER = 40
"""Iteration limit of the dense dual active set (each iteration adds or drops one row; a
step that reaches the limit goes on to qrqp)."""

DENSE_TOL = 1e-10
"""Primal tolerance of the dense dual active set and of its KKT certificate (rows of
unit norm, so a distance in ``z``)."""

DENSE_PIVOT = 1e-12
"""Smallest squared Cholesky pivot of ``N^T N`` accepted by the dense active set: below
it the active rows count as dependent and the step goes on to qrqp."""


FLOAT_DENSE_TOL = 1e-4
""":data:`DENSE_TOL` of the single-precision C step: float's epsilon is 1.2e-7 and the
data reach about 100 (``|lb|, |ub|`` up to 24 V over the smallest row norm), so a
certificate at 1e-10 could never be given."""

FLOAT_DENSE_PIVOT = 1e-6
""":data:`DENSE_PIVOT` of the single-precision C step (the squared pivot of ``N^T N``
computed in float)."""


def dense_qp_values(ctrl: ConstrainedDMPC, real: str = "double") -> dict[str, str | int]:
    """Template values of the C step's dense dual active set (``pave_cdmpc_dense_qp``).

    The QP of :func:`qp_transform` baked in: ``A3`` (unit rows), its Gram matrix
    :math:`G = A_3 A_3^T` and :math:`w` with :math:`u = u(k-1) + w^T z`
    (:math:`w = R^{-T} L(0)`), and the solver's limits.
    """
    design = ctrl.design
    R_inv, A3, _ = qp_transform(ctrl)
    L0 = np.asarray(design.L0_matrix, dtype=float)[:, 0]
    w_u = R_inv[: design.N_total, :].T @ L0

    def matrix(M: np.ndarray) -> str:
        return "{" + ",\n  ".join(c_array(row, real) for row in M) + "}"

    return {
        "A3": matrix(A3),
        "GRAM": matrix(A3 @ A3.T),
        "W_U": c_array(w_u, real),
        "AS_MAX_ITER": DENSE_MAX_ITER,
        "AS_TOL": c_double(DENSE_TOL if real == "double" else FLOAT_DENSE_TOL, real),
        "AS_PIVOT": c_double(DENSE_PIVOT if real == "double" else FLOAT_DENSE_PIVOT, real),
    }


def generate_cdmpc(
    ctrl: ConstrainedDMPC,
    out_dir: str | Path,
    *,
    model: str = "apt_load_system",
    real: str = "double",
    runtime: bool = False,
) -> GeneratedModule:
    """Write ``pave_cdmpc.h``, ``pave_cdmpc.c`` and ``pave_cdmpc_casadi.c`` into ``out_dir``.

    Parameters
    ----------
    ctrl
        The controller to generate (see :func:`cdmpc_functions`).
    out_dir
        Directory to write (created if missing).
    model
        Model name, for the header comment.
    real
        The C type of every real number (``"double"`` or ``"float"``): CasADi's
        ``casadi_real``, the wrappers, the header and the baked-in constants.
    runtime
        ``False`` (``pavedesign codegen``): the design's matrices are baked in.
        ``True``: they are read from the data vector of :func:`runtime_data`, to which
        the caller points ``pave_cdmpc_state.data`` after ``pave_cdmpc_init``; the
        state also records ``u_unc`` (the unconstrained law's input, telemetry).  Only
        the shape (``N``, window, rate limits, fallback, valve range, guard) is baked
        in; the caller checks each design's :func:`qp_data_bound`
        (:mod:`pavedesign.sim.compiled`).

    Returns
    -------
    GeneratedModule
    """
    input_limit, data_limit = c_limits(real)
    functions = cdmpc_functions(ctrl, input_limit, runtime=runtime)
    data_bound = qp_data_bound(ctrl, input_limit)
    if not runtime and not data_bound <= 1e-6 * data_limit:
        raise CodegenError(
            f"the QP data of this controller reach {data_bound:.3g} for measurements within "
            f"the input limit {input_limit:g}, not 1e6 times below the QP data limit "
            f"{data_limit:g} ({real}); the design's gains are implausibly large (check r_w, "
            "a, N)"
        )
    out = Path(out_dir)
    # avoid_stack: the SX scalars of the generated functions (Hildreth's sweep over 2 NC
    # multipliers above all: 7.7 kB of x86 stack with rate limits) go to the work array w,
    # which is in the caller's state: the step's stack stays below 8 kB.  The run-time
    # build is for simulation on a desktop: its scalars stay C locals, which the compiler
    # keeps in registers.
    cas = generate_casadi(
        functions, out, "pave_cdmpc_casadi", options={"avoid_stack": not runtime}, real=real
    )
    entries = list(cas.entries.values())
    work = CasadiEntry(
        "work",
        max(e.sz_arg for e in entries),
        max(e.sz_res for e in entries),
        max(e.sz_iw for e in entries),
        max(e.sz_w for e in entries),
    )
    header = _header_values(ctrl, model, real, runtime, input_limit, work)
    design = ctrl.design
    nz, nc = _sizes(ctrl)
    guard = guard_values("pave_cdmpc", ctrl.guard, real)
    header["GUARD_H"] = guard["GUARD_H"]
    source_values = {
            "GUARD_C": guard["GUARD_C"],
            "NZ": nz,
            "NC": nc,
            "QP_DATA_LIMIT": c_double(data_limit, real),
            "NAN_VECTOR": "{" + ", ".join(["NAN"] * design.n_x) + "}",
            "PRE_FUNCTION": PRE_FUNCTION,
            "QP_FUNCTION": QP_FUNCTION,
            "IP_FUNCTION": IP_FUNCTION,
            "POLISH_FUNCTION": POLISH_FUNCTION,
            **work.sizes("WORK"),
            **_qp_matrix_values(ctrl, real, runtime),
    }  # fmt: skip
    module = write_module(out, "pave_cdmpc", cas, header, source_values, real)
    if runtime:
        header["STACK_TXT"] = "not measured (run-time build for simulation)"
    else:
        header["STACK_TXT"] = stack_text(module.source, STEP_FUNCTION)
    return write_module(out, "pave_cdmpc", cas, header, source_values, real)


def _header_values(
    ctrl: ConstrainedDMPC,
    model: str,
    real: str,
    runtime: bool,
    input_limit: float,
    work: CasadiEntry,
) -> dict[str, str | int]:
    """The template values of ``pave_cdmpc.h`` (:func:`generate_cdmpc`): what is baked in,
    the limits, the sizes and the work array (the stack line is filled in afterwards)."""
    design = ctrl.design
    limits = []
    if np.isfinite(ctrl.du_min[0]) or np.isfinite(ctrl.du_max[0]):
        limits.append(f"rate limits [{ctrl.du_min[0]:g}, {ctrl.du_max[0]:g}] V/sample")
    work_kb = ((4 if real == "float" else 8) * work.sz_w + 8 * work.sz_iw) / 1024
    nz, nc = _sizes(ctrl)
    if runtime:
        design_txt = (
            f"Shape baked in: N = {design.N} ({design.N_total} coefficients), "
            f"{design.n_x} states;\n * the design's matrices are run-time data "
            "(pave_cdmpc_state.data, pavedesign.codegen.cdmpc.runtime_data)"
        )
    else:
        design_txt = (
            f"Design baked in: model {model}, dt = {ctrl.dt:g} s, a = {design.a:g}, "
            f"N = {design.N},\n * Np = {design.Np}, r_w = {design.r_w:g}"
        )
    header = {
        "DESIGN_TXT": design_txt,
        # float(design.dt), checked by ConstrainedDMPC; a run-time build has none
        "DT_C": "0.0 /* not baked in: run-time design */" if runtime else c_double(ctrl.dt, real),
        "STATE_RUNTIME": RUNTIME_STATE if runtime else "",
        "WINDOW": ctrl.window,
        "EXTRA_LIMITS": ", ".join(limits) if limits else "no rate or output limits",
        "FALLBACK": ctrl.fallback,
        "FALLBACK_TXT": ", rate-limited, clamped" if ctrl.fallback == "unconstrained" else
        "; here: hold u_prev",
        "NZ": nz,
        "NC": nc,
        "NX": design.n_x,
        "INPUT_LIMIT": c_double(input_limit, real),
        "SWEEPS": RECOVERY_SWEEPS,
        "WORK_KB": f"{work_kb:.1f}",
        "WORK_SZ_W": work.sz_w,
        "WORK_SZ_IW": work.sz_iw,
        "STACK_TXT": "not measured",
        **valve_values(ctrl.u_min[0], ctrl.u_max[0], real),
    }  # fmt: skip
    return header


RUNTIME_STATE = """\
  const double *data;             /* run-time QP data (pavedesign.codegen.cdmpc.runtime_data),
                                     set by the caller after pave_cdmpc_init */
  double u_unc;                   /* the unconstrained law's input of the last step, V
                                     (u_prev on a bad sample; telemetry) */
"""


def _qp_matrix_values(ctrl: ConstrainedDMPC, real: str, runtime: bool) -> dict[str, str | int]:
    """Template values of the QP's matrices in ``pave_cdmpc.c``: baked-in constant arrays
    (:func:`dense_qp_values`), or macros that read the run-time data vector ``d``."""
    dense = dense_qp_values(ctrl, real)
    if not runtime:
        qp = (
            f"static const {real} pave_cdmpc_A3[PAVE_CDMPC_NC][PAVE_CDMPC_NZ] = {dense['A3']};\n"
            f"static const {real} pave_cdmpc_G[PAVE_CDMPC_NC][PAVE_CDMPC_NC] = {dense['GRAM']};\n"
            f"static const {real} pave_cdmpc_w[PAVE_CDMPC_NZ] = {dense['W_U']};\n"
            "#define PAVE_CDMPC_A3(i, j) pave_cdmpc_A3[i][j]\n"
            "#define PAVE_CDMPC_G(i, j) pave_cdmpc_G[i][j]\n"
            "#define PAVE_CDMPC_W(i) pave_cdmpc_w[i]\n"
            "#define PAVE_CDMPC_DATA_ARG(i) /* the QP data are baked in */"
        )
        extra = {"DATA_POINTER": "0", "RECORD_U_UNC": "/* (u_unc: not recorded) */"}
    else:
        if real != "double":
            raise CodegenError("the run-time build is for simulation in double precision only")
        nz, nc = _sizes(ctrl)
        lay = runtime_layout(nz, nc, ctrl.design.n_e)
        qp = (
            "/* run-time data d (pavedesign.codegen.cdmpc.runtime_layout, row-major parts) */\n"
            f"#define PAVE_CDMPC_A3(i, j) d[{lay['A3'][0]} + (i) * PAVE_CDMPC_NZ + (j)]\n"
            f"#define PAVE_CDMPC_G(i, j) d[{lay['G'][0]} + (i) * PAVE_CDMPC_NC + (j)]\n"
            f"#define PAVE_CDMPC_W(i) d[{lay['w_u'][0]} + (i)]\n"
            "#define PAVE_CDMPC_DATA_ARG(i) arg[i] = d;"
        )
        extra = {
            "DATA_POINTER": "s->data",
            "RECORD_U_UNC": "s->u_unc = (!pre_fail && ok != 0.0) ? u_unc : s->u_prev;",
        }
    return {
        "QP_MATRICES": qp,
        **{k: v for k, v in dense.items() if k not in ("A3", "GRAM", "W_U")},
        **extra,
    }


STEP_FUNCTION = "pave_cdmpc_step"
"""The C entry point whose worst-case stack the header states."""


def stack_text(source: Path, entry: str) -> str:
    """The header's sentence on the stack of ``entry``.

    Measured by :func:`~pavedesign.codegen.stack.measure_stack` with the host's GCC at
    generation, or why it could not be measured (no GCC >= 10 found).
    """
    try:
        use = measure_stack(source, entry)
    except CodegenError as e:
        first = str(e).splitlines()[0]
        return f"not measured at generation ({first})"
    return (
        f"{use.bytes} bytes, measured at generation with {use.compiler}\n"
        f" * (-fstack-usage -fcallgraph-info=su, frames summed along {' -> '.join(use.path)};\n"
        " * another target: pavedesign.codegen.stack.measure_stack with its compiler)"
    )


API_TEXT = """\
```c
#define PAVE_CDMPC_NX 5
typedef struct {
  double xm_prev[PAVE_CDMPC_NX]; double u_prev; int status; int skipped; int stage;
  double lam_prev[PAVE_CDMPC_NC]; pave_cdmpc_guard guard;
  pave_cdmpc_work work;  /* the solvers' work arrays: per instance, not on the stack */
} pave_cdmpc_state;
void pave_cdmpc_init(pave_cdmpc_state *s, const double xm0[PAVE_CDMPC_NX], double u0);
double pave_cdmpc_step(pave_cdmpc_state *s, const double xm[PAVE_CDMPC_NX], double y, double r);
```

Same use as `pave_dmpc`; after each step `s.status` holds the QP status
(`PAVE_CDMPC_SOLVED`, `PAVE_CDMPC_NON_FINITE_INPUT`, `PAVE_CDMPC_SOLVER_ERROR`) and
`s.stage` the path taken (0 no QP, 1 dense active set, 2 qrqp, 3 Hildreth + qrqp,
4 fallback)."""


def cdmpc_binding(module: GeneratedModule) -> ControllerBinding:
    """How ``pave_cdmpc`` is called from C."""
    return ControllerBinding(
        module,
        "cdmpc",
        "constrained Laguerre DMPC (pave_cdmpc, QP: dense dual active set, qrqp recovery)",
        "pave_cdmpc_state",
        "state",
        API_TEXT,
    )


__all__ = [
    "DENSE_MAX_ITER",
    "DENSE_PIVOT",
    "DENSE_TOL",
    "FLOAT_DENSE_PIVOT",
    "FLOAT_DENSE_TOL",
    "FLOAT_INPUT_LIMIT",
    "FLOAT_QP_DATA_LIMIT",
    "RECOVERY_SWEEPS",
    "IP_FUNCTION",
    "STEP_FUNCTION",
    "POLISH_FUNCTION",
    "POLISH_OPTIONS",
    "PRE_FUNCTION",
    "QP_DATA_LIMIT",
    "QP_FUNCTION",
    "QRQP_OPTIONS",
    "RUNTIME_PARTS",
    "cdmpc_binding",
    "cdmpc_functions",
    "dense_qp_values",
    "generate_cdmpc",
    "hildreth_function",
    "c_limits",
    "qp_data_bound",
    "qp_transform",
    "runtime_data",
    "runtime_data_size",
    "runtime_layout",
    "stack_text",
]

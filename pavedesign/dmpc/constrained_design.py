"""The constrained DMPC's design: its settings and the QP built from them (pure numpy).

:class:`ConstrainedSettings` holds what the constrained law adds to a
:class:`~pavedesign.dmpc.design.DMPCDesign` (limits, windows, the soft output limit, the
skip rule, the fallback); :func:`design_constrained` turns both into the frozen
:class:`~pavedesign.dmpc.qp_problem.ConstrainedQP` of Wang (2009), Section 3.6.  No
solver is imported here.

The paper's controller (Eq. 39) is unconstrained, but the valve accepts only its range.
Following Wang (2009), Section 3.6, each sample solves

.. math::
    \\min_{\\eta, s}\\ \\tfrac12\\eta^T\\Omega\\eta + \\eta^T\\Psi x(k)
    + \\rho\\, s + \\tfrac12 w_s s^2

subject to, for :math:`i = 0 \\dots N_w - 1` (the constraint window),

.. math::
    u_{min} \\le u(k-1) + \\sum_{j=0}^{i} L(j)^T\\eta \\le u_{max}, \\qquad
    \\Delta u_{min} \\le L(i)^T\\eta \\le \\Delta u_{max} \\ \\text{(optional)},

and, optionally, the output (load) limit as a *soft* constraint for
:math:`m = 1 \\dots N_y`,

.. math::
    y_{min} - s \\le r(k) + h_m x(k) + g_m \\eta \\le y_{max} + s, \\qquad s \\ge 0,

with :math:`x(k) = [x_m(k) - x_m(k-1);\\ y(k) - r(k)]` and :math:`g_m, h_m` of
:meth:`~pavedesign.dmpc.design.DMPCDesign.prediction_matrices`.  The linear penalty
:math:`\\rho s` is exact: when the hard problem is feasible and :math:`\\rho` exceeds
the sum of its output multipliers, the optimum has :math:`s = 0`.  The applied input is
:math:`u(k) = u(k-1) + L(0)^T\\eta^*`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..checks import (
    DEFAULT_VALVE_RANGE,
    check_choice,
    check_limit_vector,
    check_positive,
    check_positive_int,
    check_valve_limits,
)
from ..errors import SettingsError
from .design import DMPCDesign
from .qp_problem import OSQP_INFTY, ConstrainedQP

__all__ = ["FALLBACKS", "ConstrainedSettings", "check_design", "design_constrained"]

FALLBACKS = ("unconstrained", "hold")
"""The admissible :attr:`ConstrainedSettings.fallback` values."""

Limit = float | tuple[float, ...]


def _limit(name: str, value: object, default: float | None) -> Limit | None:
    """One limit as a float or a tuple of floats (``None`` stays ``None`` if allowed)."""
    if value is None:
        if default is None:
            raise SettingsError(f"{name} = None; give a number (V) or one per input")
        return None
    try:
        arr = np.array(value, dtype=float).ravel()
    except (TypeError, ValueError) as e:
        raise SettingsError(f"{name} = {value!r} must be a number or one number per input") from e
    arr = check_limit_vector(name, arr, max(arr.size, 1), math.nan)
    if arr.size == 1 and isinstance(value, int | float | np.number):
        return float(arr[0])
    return tuple(float(v) for v in arr)


def _pairs(lo: Limit | None, hi: Limit | None) -> list[tuple[float, float]]:
    """Elementwise pairs of two limits (``None``: infinite), or raise for unequal sizes."""
    a = np.atleast_1d(np.asarray(-math.inf if lo is None else lo, dtype=float))
    b = np.atleast_1d(np.asarray(math.inf if hi is None else hi, dtype=float))
    try:
        a, b = np.broadcast_arrays(a, b)
    except ValueError as e:
        raise SettingsError(f"limits {lo!r} and {hi!r} have different numbers of entries") from e
    return list(zip(a.tolist(), b.tolist(), strict=True))


@dataclass(frozen=True)
class ConstrainedSettings:
    """What the constrained DMPC adds to a design: limits, windows, skip rule, fallback.

    Limits are a number (every input or output) or one number per channel; ``None`` is
    no limit.  Checked at construction (:class:`~pavedesign.errors.SettingsError` naming
    the field); the number of channels is checked by :func:`design_constrained`.

    Attributes
    ----------
    u_min, u_max
        Valve range (V), ``u_min < u_max``; ``None`` (default): the design's
        ``valve_range``.
    window
        Constraint window :math:`N_w` (samples, >= 1; default 10 = 1 s at 0.1 s): the
        input (and rate) limits hold on :math:`u(k), \\dots, u(k+N_w-1)`.  The first row
        is the applied input itself; the later rows keep the predicted trajectory
        admissible while the Laguerre increments decay (a = 0.5: below 1 % after about
        10 samples).  Longer windows add rows that are nearly parallel (the Laguerre
        input at neighbouring samples): ``backend="daqp"`` still solves them to the
        optimum, the OSQP default becomes slow and only approximate
        (``benchmarks/bench_window.py``, ``docs/dmpc.md``).
    du_min, du_max
        Limits on :math:`\\Delta u` per sample (V), ``du_min <= 0 <= du_max`` so that
        holding the input is always admissible; ``None``: no rate limit.
    y_min, y_max
        Output (load) limits, soft, on :math:`y(k+m)`, :math:`m = 1 \\dots N_y`;
        ``None``: none.
    y_window
        :math:`N_y` (samples, >= 1; ``None``: ``window``).
    output_penalty
        Exact-penalty weight :math:`\\rho` of the slack (> 0; default 1e4, well above the
        multipliers of this plant's output rows, which are of order 1-100).
    slack_weight
        Quadratic weight :math:`w_s` of the slack (> 0, default 1; keeps ``P`` positive
        definite for dual active-set solvers such as DAQP).
    skip_inactive
        When the unconstrained optimum :math:`\\eta^* = -\\Omega^{-1}\\Psi x(k)` meets every
        constraint it is the QP's optimum: apply it without calling the solver (status
        ``SOLVED``, ``qp_skipped = 1``).  ``False``: always call the solver.
    fallback
        What a failed solve applies (any status but ``SOLVED`` / ``SOLVED_INACCURATE``):
        ``"unconstrained"`` (default) the unconstrained law with the rate limits, clamped
        to the valve range; ``"hold"`` the previous input.
    """

    u_min: Limit | None = None
    u_max: Limit | None = None
    window: int = 10
    du_min: Limit | None = None
    du_max: Limit | None = None
    y_min: Limit | None = None
    y_max: Limit | None = None
    y_window: int | None = None
    output_penalty: float = 1e4
    slack_weight: float = 1.0
    skip_inactive: bool = True
    fallback: str = "unconstrained"

    def __post_init__(self) -> None:
        put = object.__setattr__
        for name in ("u_min", "u_max", "du_min", "du_max", "y_min", "y_max"):
            put(self, name, _limit(name, getattr(self, name), math.nan))
        if self.u_min is not None and self.u_max is not None:
            for lo, hi in _pairs(self.u_min, self.u_max):
                check_valve_limits(lo, hi)
        for lo, hi in _pairs(self.du_min, self.du_max):
            if lo > 0 or hi < 0:
                raise SettingsError(
                    f"du_min = {self.du_min!r}, du_max = {self.du_max!r}: need du_min <= 0 <= "
                    "du_max so that holding the input is always admissible"
                )
        for lo, hi in _pairs(self.y_min, self.y_max):
            if lo >= hi:
                raise SettingsError(f"y_min = {self.y_min!r} must be < y_max = {self.y_max!r}")
        put(self, "window", check_positive_int("window", self.window, what="samples"))
        if self.y_window is not None:
            put(self, "y_window", check_positive_int("y_window", self.y_window, what="samples"))
        for name in ("output_penalty", "slack_weight"):
            put(self, name, check_positive(name, getattr(self, name)))
        check_choice("fallback", self.fallback, FALLBACKS)
        put(self, "skip_inactive", bool(self.skip_inactive))

    @property
    def has_rate_limits(self) -> bool:
        """Whether the rate rows are part of the QP (``du_min`` or ``du_max`` given)."""
        return self.du_min is not None or self.du_max is not None

    @property
    def soft_output(self) -> bool:
        """Whether the soft output rows and the slack are part of the QP."""
        return self.y_min is not None or self.y_max is not None

    def input_limits(
        self, n_u: int, valve_range: tuple[float, float] = DEFAULT_VALVE_RANGE
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(u_min, u_max, du_min, du_max)`` with ``n_u`` entries each (read-only; absent
        rate limits are -+inf, an absent valve limit is that of ``valve_range``).

        Raises
        ------
        SettingsError
            For a limit with another number of entries than ``n_u``, or a valve range
            with ``u_min >= u_max``.
        """
        lo, hi = valve_range
        defaults = {"u_min": lo, "u_max": hi, "du_min": -math.inf, "du_max": math.inf}
        out = [check_limit_vector(k, getattr(self, k), n_u, v) for k, v in defaults.items()]
        for u_lo, u_hi in zip(out[0], out[1], strict=True):
            check_valve_limits(u_lo, u_hi)
        for arr in out:
            arr.setflags(write=False)
        return out[0], out[1], out[2], out[3]

    def output_limits(self, n_y: int) -> tuple[np.ndarray, np.ndarray]:
        """``(y_min, y_max)`` with ``n_y`` entries each (absent: -+inf)."""
        return (
            check_limit_vector("y_min", self.y_min, n_y, -math.inf),
            check_limit_vector("y_max", self.y_max, n_y, math.inf),
        )

    @property
    def output_window(self) -> int:
        """:math:`N_y`: ``y_window``, or ``window`` when it is ``None``."""
        return self.window if self.y_window is None else self.y_window


def check_design(design: object) -> DMPCDesign:
    """``design`` if it is a DMPCDesign with ``dt`` and positive input weights; else raise."""
    if not isinstance(design, DMPCDesign):
        raise SettingsError(f"design must be a DMPCDesign from design_dmpc(), got {design!r}")
    if design.dt is None:
        raise SettingsError("design.dt is None; pass dt= to design_dmpc or use design_for_plant")
    for i, rw in enumerate(design.r_w_i):
        check_positive(f"design r_w[{i}]", rw, what="Omega must be positive definite")
    return design


class _Rows:
    """Collects the constraint blocks ``(A, l, u)`` and their parameter maps."""

    def __init__(self, nz: int, Nt: int, np1: int, soft: bool) -> None:
        self.nz, self.Nt, self.np1, self.soft = nz, Nt, np1, soft
        self.A: list[np.ndarray] = []
        self.L: list[np.ndarray] = []
        self.U: list[np.ndarray] = []

    def add(
        self,
        A_eta: np.ndarray,
        slack: float,
        l_const: np.ndarray,
        u_const: np.ndarray,
        Lp: np.ndarray | None = None,
        Up: np.ndarray | None = None,
    ) -> None:
        """Rows ``l_const + Lp p <= A_eta eta + slack s <= u_const + Up p``."""
        r = A_eta.shape[0]
        Ab = np.zeros((r, self.nz))
        Ab[:, : self.Nt] = A_eta
        if self.soft:
            Ab[:, self.Nt] = slack
        self.A.append(Ab)
        for maps, const, par in ((self.L, l_const, Lp), (self.U, u_const, Up)):
            M = np.zeros((r, self.np1))
            if par is not None:
                M[:, : self.np1 - 1] = par
            M[:, -1] = np.clip(const, -OSQP_INFTY, OSQP_INFTY)
            maps.append(M)


def design_constrained(design: DMPCDesign, settings: ConstrainedSettings) -> ConstrainedQP:
    """The QP of the constrained Laguerre DMPC (Wang 2009, Section 3.6) as data.

    Variables :math:`z = [\\eta; s]` (the slack only with output limits), parameters
    :math:`p_1 = [x_e(k); u(k-1); r(k); 1]`.  Rows of ``A``: the input window
    (:math:`u_{min} - u(k-1) \\le \\sum_{j \\le i} L(j)^T\\eta \\le u_{max} - u(k-1)`), the
    rate window (optional), the soft output rows
    (:math:`h_m x(k) + g_m\\eta \\mp s` against :math:`y_{max}`, :math:`y_{min}` minus
    :math:`r(k)`) and :math:`s \\ge 0`.  ``P = blockdiag(Omega, w_s)``,
    ``q = [Psi x_e; rho]``.

    Parameters
    ----------
    design
        A :class:`~pavedesign.dmpc.design.DMPCDesign` with ``dt``.
    settings
        :class:`ConstrainedSettings`.

    Returns
    -------
    ConstrainedQP

    Raises
    ------
    SettingsError
        For a design without ``dt``, a non-positive input weight, or a limit with another
        number of entries than the design has inputs (outputs).
    """
    check_design(design)
    if not isinstance(settings, ConstrainedSettings):
        raise SettingsError(f"settings = {settings!r} must be a ConstrainedSettings")
    s = settings
    m, q, ne, Nt = design.n_u, design.n_y, design.n_e, design.N_total
    soft = s.soft_output
    nz = Nt + (1 if soft else 0)
    np_ = ne + m + q  # p = [x_e; u_prev; r], p1 = [p; 1]
    w, Ny = s.window, s.output_window
    rows = _Rows(nz, Nt, np_ + 1, soft)
    Lm = design.laguerre_matrices(w)  # (w, m, Nt)
    u_lo, u_hi, du_lo, du_hi = s.input_limits(m, design.valve_range)
    P_u = np.zeros((w * m, np_))  # input window: bounds minus u(k-1)
    P_u[:, ne : ne + m] = -np.tile(np.eye(m), (w, 1))
    Ccum = np.cumsum(Lm, axis=0).reshape(w * m, Nt)
    rows.add(Ccum, 0.0, np.tile(u_lo, w), np.tile(u_hi, w), P_u, P_u)
    if s.has_rate_limits:
        rows.add(Lm.reshape(w * m, Nt), 0.0, np.tile(du_lo, w), np.tile(du_hi, w))
    if soft:
        G, H = design.prediction_matrices(Ny)
        Gf, Hf = G.reshape(-1, Nt), H.reshape(-1, ne)
        P_y = np.zeros((Gf.shape[0], np_))  # output rows: bounds minus r(k) + h_m x(k)
        P_y[:, :ne] = -Hf
        P_y[:, ne + m :] = -np.tile(np.eye(q), (Ny, 1))
        inf = np.full(Gf.shape[0], OSQP_INFTY)
        y_lo, y_hi = s.output_limits(q)
        if s.y_max is not None:
            rows.add(Gf, -1.0, -inf, np.tile(y_hi, Ny), None, P_y)
        if s.y_min is not None:
            rows.add(Gf, 1.0, np.tile(y_lo, Ny), inf, P_y, None)
        rows.add(np.zeros((1, Nt)), 1.0, np.zeros(1), np.full(1, OSQP_INFTY))
    return _assemble(design, s, rows, nz)


def _assemble(design: DMPCDesign, s: ConstrainedSettings, rows: _Rows, nz: int) -> ConstrainedQP:
    """The :class:`ConstrainedQP` of the collected rows, ``P``, ``q`` and the free maps."""
    m, ne, Nt, np1 = design.n_u, design.n_e, design.N_total, rows.np1
    P = np.zeros((nz, nz))
    P[:Nt, :Nt] = design.Omega
    q_map = np.zeros((nz, np1))
    q_map[:Nt, :ne] = design.Psi
    z_free = np.zeros((nz, np1))
    z_free[:Nt, :ne] = -np.asarray(design.K_eta)
    du_free = np.zeros((m, np1))
    du_free[:, :ne] = -np.asarray(design.K)
    du_of_z = np.zeros((m, nz))
    du_of_z[:, :Nt] = np.asarray(design.L0_matrix).T
    if nz > Nt:
        P[Nt, Nt] = s.slack_weight
        q_map[Nt, -1] = s.output_penalty
    return ConstrainedQP(
        P=P,
        A=np.vstack(rows.A),
        q_map=q_map,
        l_map=np.vstack(rows.L),
        u_map=np.vstack(rows.U),
        z_free_map=z_free,
        du_free_map=du_free,
        du_of_z=du_of_z,
        n_eta=Nt,
    )

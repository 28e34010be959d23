"""Symbolic audit of the paper's MRAC derivation (Section II.B, Eq. 7-21), with sympy.

Each case builds the plant, the reference model, the control law, the error
equation, the Lyapunov function and the adaptation laws as sympy objects, derives
``dV/dt`` along the error equation by the chain rule and returns the residual
``dV/dt - (claimed dV/dt)``.  Nothing is pasted: the error equation, the ideal
parameters (the values that make plant and model match) and the Lyapunov
derivative are all computed from the equations.

Cases (names are a contract of ``pavedesign verify``):

``mrac1.consistent``
    First-order plant ``dy/dt = -a y + b u``, model ``dy_m/dt = -a_m y_m + b_m r``,
    ``u = theta_1 r - theta_2 y`` and the laws Eq. 18-19: ``dV/dt = -a_m e^2`` holds.
``mrac1.paper_sign``
    The same with the sign printed in Eq. 9, ``u = theta_1 r + theta_2 y``, and the
    printed laws Eq. 18-19: a residual ``2 (b theta_2 + a_m - a) y e`` remains.
``mrac2.paper``
    The second-order derivation of Eq. 11-17 (plant Eq. 8, model Eq. 7, error
    equation Eq. 13, Lyapunov function Eq. 14, laws Eq. 18-19): the derivative
    contains ``-e d^2e/dt^2``, which the paper drops on the way to Eq. 17.
``mrac_ss.lyapunov``
    State-space Lyapunov MRAC of the second-order plant in companion form with
    ``A_m^T P + P A_m = -Q`` and ``dK_x/dt = -Gamma_x x e^T P B sgn(b)``,
    ``dK_r/dt = -gamma_r r e^T P B sgn(b)``: ``dV/dt = -e^T Q e`` holds.

The residuals use the plain symbols ``e, edot, eddot, y, r, theta_1, theta_2`` and the
parameter symbols ``a, b, a_m, b_m, a_0, a_1, a_0m, a_1m, b_m, gamma`` (no
assumptions, so ``sympy.Symbol("e")`` compares equal), except ``b`` in the
state-space case, which is real so that ``sgn(b) |b| = b``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache

import sympy as sp

__all__ = [
    "PAPER_DEFECTS",
    "AuditResult",
    "audit_json",
    "eq17_symbol",
    "first_order_mrac",
    "ideal_parameters_trivial",
    "format_audit",
    "paper_second_order_mrac",
    "run_audit",
    "state_space_mrac",
]

t = sp.Symbol("t")
#: Display symbols of the residuals.
e, edot, eddot = sp.symbols("e edot eddot")
y, r = sp.symbols("y r")
theta_1, theta_2 = sp.symbols("theta_1 theta_2")


@dataclass(frozen=True)
class AuditResult:
    """One checked step of a Lyapunov derivation.

    Attributes
    ----------
    name
        Identifier (``"mrac1.consistent"`` ...).
    holds
        ``True`` when the residual simplifies to exactly zero.
    residual
        ``dV/dt - claim`` along the error equation, simplified and factored.
    derivative
        The derived ``dV/dt``.
    claim
        What the derivation claims ``dV/dt`` equals.
    description
        One sentence: which equations were combined.
    steps
        Intermediate results of the derivation as ``(label, expression)`` pairs (the
        error equation, the ideal parameters, ``V`` ...), for notebooks and tests.
    """

    name: str
    holds: bool
    residual: sp.Expr
    derivative: sp.Expr
    claim: sp.Expr
    description: str
    steps: tuple[tuple[str, sp.Basic], ...] = ()

    def latex(self) -> str:
        r"""LaTeX of ``\dot V - (\text{claim}) = \text{residual}``."""
        return (
            rf"\dot V - \left({sp.latex(self.claim)}\right) = {sp.latex(self.residual)}"
            rf"\quad(\text{{{'holds' if self.holds else 'does not hold'}}})"
        )

    def _repr_latex_(self) -> str:
        return f"$\\text{{{self.name}}}:\\ {self.latex()}$"

    def as_dict(self) -> dict[str, object]:
        """``{"name", "holds", "residual"}`` with the residual as a sympy string."""
        return {"name": self.name, "holds": self.holds, "residual": str(self.residual)}


def _result(
    name: str,
    dV: sp.Expr,
    claim: sp.Expr,
    description: str,
    steps: tuple[tuple[str, sp.Basic], ...] = (),
) -> AuditResult:
    residual = sp.factor(sp.simplify(sp.expand(dV - claim)))
    return AuditResult(name, residual == 0, residual, sp.expand(dV), claim, description, steps)


def _ideal(coeffs: list[sp.Expr], unknowns: list[sp.Symbol]) -> dict[sp.Symbol, sp.Expr]:
    """Solve the matching conditions ``coeff = 0`` for the ideal controller parameters."""
    sol = sp.solve(coeffs, unknowns, dict=True)
    if len(sol) != 1:  # pragma: no cover - the cases below have one solution
        raise RuntimeError(f"matching conditions {coeffs} have {len(sol)} solutions")
    return sol[0]


def first_order_mrac(sign: str = "consistent", rates: str = "gamma") -> AuditResult:
    r"""Lyapunov MRAC of a first-order plant with the laws Eq. 18-19.

    Parameters
    ----------
    sign
        ``"consistent"``: :math:`u = \theta_1 r - \theta_2 y` (classical MRAC);
        ``"paper"``: :math:`u = \theta_1 r + \theta_2 y` as printed in Eq. 9;
        ``"paper_plus"``: Eq. 9's "+" kept and Eq. 19 flipped,
        :math:`\dot\theta_2 = -\gamma y e` (the other fix that closes the proof).
    rates
        ``"gamma"``: the rates :math:`\gamma` of Eq. 18-19; ``"gamma_over_b"``: the
        rates :math:`\gamma/b` that Eq. 20-21 write, with the same V.

    Returns
    -------
    AuditResult
        ``mrac1.consistent`` (holds) or ``mrac1.paper_sign`` (residual
        :math:`2 (b\theta_2 + a_m - a) y e`).

    Notes
    -----
    Plant, model, error and Lyapunov function (ideal parameters
    :math:`\theta^*` solved from the matching conditions of the error equation):

    .. math::
        \dot y = -a y + b u,\quad \dot y_m = -a_m y_m + b_m r,\quad e = y - y_m,

        V = \tfrac12\left(e^2 + \tfrac{b}{\gamma}(\theta_1-\theta_1^*)^2
            + \tfrac{b}{\gamma}(\theta_2-\theta_2^*)^2\right),\quad
        \dot\theta_1 = -\gamma r e,\ \dot\theta_2 = \gamma y e,

    and the claim :math:`\dot V = -a_m e^2`.
    """
    if sign not in ("consistent", "paper", "paper_plus"):
        raise ValueError(f"sign = {sign!r}; use 'consistent', 'paper' or 'paper_plus'")
    if rates not in ("gamma", "gamma_over_b"):
        raise ValueError(f"rates = {rates!r}; use 'gamma' or 'gamma_over_b'")
    a, b, a_m, b_m, gamma = sp.symbols("a b a_m b_m gamma")
    ef, th1, th2 = (sp.Function(n)(t) for n in ("e", "theta_1", "theta_2"))
    y_m = y - ef
    s = -1 if sign == "consistent" else 1
    u = th1 * r + s * th2 * y  # Eq. 9 (printed sign: s = +1)
    ydot = -a * y + b * u  # plant
    ymdot = -a_m * y_m + b_m * r  # reference model
    e_dot = sp.expand(ydot - ymdot)  # error equation, d/dt of Eq. 10
    # Matching: de/dt = -a_m e when the coefficients of y and r vanish.
    rest = sp.expand(e_dot + a_m * ef)
    p1, p2 = sp.symbols("p1 p2")
    ideal = _ideal(
        [rest.coeff(y).subs({th1: p1, th2: p2}), rest.coeff(r).subs({th1: p1, th2: p2})], [p1, p2]
    )
    V = sp.Rational(1, 2) * (
        ef**2 + b / gamma * (th1 - ideal[p1]) ** 2 + b / gamma * (th2 - ideal[p2]) ** 2
    )
    g = gamma if rates == "gamma" else gamma / b  # Eq. 18-19, or Eq. 20-21's gamma/b
    s2 = -1 if sign == "paper_plus" else 1
    laws = {th1.diff(t): -g * r * ef, th2.diff(t): s2 * g * y * ef}
    dV = V.diff(t).subs(laws).subs(ef.diff(t), e_dot)
    dV = dV.subs({ef: e, th1: theta_1, th2: theta_2})
    claim = -a_m * e**2
    name = {
        "consistent": "mrac1.consistent",
        "paper": "mrac1.paper_sign",
        "paper_plus": "mrac1.eq9_plus.consistent",
    }[sign]
    if rates == "gamma_over_b":
        name = "mrac1.eq20_gamma_over_b"
    law = "u = theta_1 r - theta_2 y" if sign == "consistent" else "u = theta_1 r + theta_2 y"
    if sign == "paper_plus":
        law += ", dtheta_2/dt = -gamma y e"
    show = {ef: e, th1: theta_1, th2: theta_2}
    steps = (
        ("de/dt", e_dot.subs(show)),
        ("theta_1*", ideal[p1]),
        ("theta_2*", ideal[p2]),
        ("V", V.subs(show)),
    )
    return _result(
        name,
        dV,
        claim,
        f"first-order plant, {law}, laws "
        f"{'Eq. 18-19' if rates == 'gamma' else 'Eq. 20-21 (gamma/b)'}; claim dV/dt = -a_m e^2",
        steps,
    )


def paper_second_order_mrac() -> AuditResult:
    r"""The paper's second-order derivation, Eq. 7-8 and 11-17, with the laws Eq. 18-19.

    Returns
    -------
    AuditResult
        ``mrac2.paper``: the residual is :math:`-e\,\ddot e`.

    Notes
    -----
    With the paper's matching assumption :math:`a_1 = a_{1m}, a_0 = a_{0m}, b = b_m`
    and :math:`u = \theta_1 r - \theta_2 y` (the sign Eq. 12 actually uses), the
    difference of Eq. 8 and Eq. 7 solved for :math:`\dot e` gives Eq. 13,

    .. math::
        \dot e = -\frac{1}{a_{1m}}\ddot e - \frac{a_{0m}}{a_{1m}} e
        + \frac{b_m\theta_1 - b_m}{a_{1m}} r - \frac{b_m\theta_2}{a_{1m}} y,

    and with Eq. 14, :math:`V = \tfrac12\left(a_{1m}e^2 + (b_m\theta_1-b_m)^2/(b_m\gamma)
    + (b_m\theta_2)^2/(b_m\gamma)\right)`, the derivative is
    :math:`\dot V = -a_{0m}e^2 - e\ddot e`, not the claimed :math:`-a_{0m}e^2` of Eq. 17.
    """
    a_0, a_1, b, a_0m, a_1m, b_m, gamma = sp.symbols("a_0 a_1 b a_0m a_1m b_m gamma")
    yf, ef, th1, th2 = (sp.Function(n)(t) for n in ("y", "e", "theta_1", "theta_2"))
    y_m = yf - ef
    u = th1 * r - th2 * yf
    plant = yf.diff(t, 2) + a_1 * yf.diff(t) + a_0 * yf - b * u  # Eq. 8, = 0
    model = y_m.diff(t, 2) + a_1m * y_m.diff(t) + a_0m * y_m - b_m * r  # Eq. 7, = 0
    matching = {a_1: a_1m, a_0: a_0m, b: b_m}  # the paper's assumption before Eq. 13
    error_eq = sp.expand((plant - model).subs(matching))  # = 0
    (e_dot,) = sp.solve(error_eq, ef.diff(t))  # Eq. 13
    rest = sp.expand(e_dot + ef.diff(t, 2) / a_1m + a_0m / a_1m * ef)
    p1, p2 = sp.symbols("p1 p2")
    ideal = _ideal(
        [rest.coeff(r).subs({th1: p1, th2: p2}), rest.coeff(yf).subs({th1: p1, th2: p2})],
        [p1, p2],
    )
    V = sp.Rational(1, 2) * (  # Eq. 14
        a_1m * ef**2
        + (b_m * th1 - b_m * ideal[p1]) ** 2 / (b_m * gamma)
        + (b_m * th2 - b_m * ideal[p2]) ** 2 / (b_m * gamma)
    )
    laws = {th1.diff(t): -gamma * r * ef, th2.diff(t): gamma * yf * ef}  # Eq. 18-19
    dV = V.diff(t).subs(laws).subs(ef.diff(t), e_dot)
    dV = dV.subs(ef.diff(t, 2), eddot).subs({ef: e, yf: y, th1: theta_1, th2: theta_2})
    claim = -a_0m * e**2  # Eq. 17 with the parameters matched
    show = {ef.diff(t, 2): eddot}
    show2 = {ef: e, yf: y, th1: theta_1, th2: theta_2}
    steps = (
        ("de/dt (Eq. 13)", e_dot.subs(show).subs(show2)),
        ("theta_1*", ideal[p1]),
        ("theta_2*", ideal[p2]),
        ("V (Eq. 14)", V.subs(show2)),
    )
    return _result(
        "mrac2.paper",
        dV,
        claim,
        "second-order plant Eq. 8, model Eq. 7, error Eq. 13, V Eq. 14, laws Eq. 18-19; "
        "claim Eq. 17 dV/dt = -a_m e^2",
        steps,
    )


def ideal_parameters_trivial() -> AuditResult:
    r"""``mrac2.ideal_trivial``: the matching assumption makes the ideal parameters trivial.

    With :math:`a_1 = a_{1m}, a_0 = a_{0m}, b = b_m` (before Eq. 13) the ideal
    parameters of :func:`paper_second_order_mrac` are :math:`\theta_1^* = 1,
    \theta_2^* = 0`: the plant already is the model, there is nothing to adapt.  The
    residual is :math:`(\theta_1^* - 1)^2 + \theta_2^{*2}`; it is zero (the defect is
    there).
    """
    steps = dict(paper_second_order_mrac().steps)
    th1s, th2s = steps["theta_1*"], steps["theta_2*"]
    expr = sp.expand((th1s - 1) ** 2 + th2s**2)
    return _result(
        "mrac2.ideal_trivial",
        expr,
        sp.Integer(0),
        f"matching assumption a_1 = a_1m, a_0 = a_0m, b = b_m: theta_1* = {th1s}, "
        f"theta_2* = {th2s}; claim (theta_1* - 1)^2 + theta_2*^2 = 0",
        (("theta_1*", th1s), ("theta_2*", th2s)),
    )


def eq17_symbol() -> AuditResult:
    r"""``mrac2.eq17_a_m``: Eq. 17 writes :math:`a_m` where the second-order model has
    :math:`a_{0m}`.

    Eq. 7 defines :math:`a_{1m}, a_{0m}, b_m`; no :math:`a_m`.  The derivative of
    :func:`paper_second_order_mrac` without the dropped :math:`-e\ddot e` is
    :math:`-a_{0m} e^2`; against Eq. 17's :math:`-a_m e^2` the residual is
    :math:`(a_m - a_{0m}) e^2`, zero only when :math:`a_m` is read as :math:`a_{0m}`.
    """
    a_0m, a_m = sp.symbols("a_0m a_m")
    derived = paper_second_order_mrac().derivative + e * eddot  # drop the -e e'' term
    return _result(
        "mrac2.eq17_a_m",
        sp.expand(derived),
        -a_m * e**2,
        "Eq. 17 as printed, dV/dt = -a_m e^2, against the derived -a_0m e^2 (Eq. 7 has "
        "a_1m, a_0m, b_m and no a_m)",
        (("derived without -e eddot", sp.expand(derived)), ("a_0m", a_0m)),
    )


def state_space_mrac() -> AuditResult:
    r"""State-space Lyapunov MRAC of the second-order plant Eq. 8 (finding 3).

    Returns
    -------
    AuditResult
        ``mrac_ss.lyapunov``: the residual is exactly zero.

    Notes
    -----
    With :math:`x = (y, \dot y)`, Eq. 8 and Eq. 7 in companion form,
    :math:`\dot x = A x + B_0 b u`, :math:`\dot x_m = A_m x_m + B_m r`,
    :math:`u = K_x^T x + K_r r`, :math:`e = x - x_m`, ideal gains from
    :math:`A + B_0 b K_x^{*T} = A_m`, :math:`B_0 b K_r^* = B_m`, :math:`P` solved
    symbolically from :math:`A_m^T P + P A_m = -Q` with :math:`Q = \mathrm{diag}(q_1, q_2)`,
    a symmetric :math:`\Gamma_x` and

    .. math::
        V = e^T P e + |b|\left(\Delta K_x^T \Gamma_x^{-1}\Delta K_x
            + \Delta K_r^2/\gamma_r\right),\quad
        \dot K_x = -\Gamma_x x\, e^T P B_0\,\mathrm{sgn}(b),\quad
        \dot K_r = -\gamma_r r\, e^T P B_0\,\mathrm{sgn}(b),

    the derivative is :math:`\dot V = -e^T Q e`.
    """
    a_0, a_1, a_0m, a_1m, b_m = sp.symbols("a_0 a_1 a_0m a_1m b_m")
    b = sp.Symbol("b", real=True, nonzero=True)
    q1, q2, gamma_r = sp.symbols("q_1 q_2 gamma_r")
    g11, g12, g22 = sp.symbols("Gamma_11 Gamma_12 Gamma_22")
    x1, x2, uu = sp.symbols("x_1 x_2 u")
    # Companion form of Eq. 8 and Eq. 7: solve each for the second derivative.
    yy = sp.Function("y")(t)
    (ydd,) = sp.solve(yy.diff(t, 2) + a_1 * yy.diff(t) + a_0 * yy - b * uu, yy.diff(t, 2))
    (ymdd,) = sp.solve(yy.diff(t, 2) + a_1m * yy.diff(t) + a_0m * yy - b_m * r, yy.diff(t, 2))
    state = {yy.diff(t): x2, yy: x1}
    A = sp.Matrix([[0, 1], [ydd.diff(yy).subs(state), ydd.diff(yy.diff(t)).subs(state)]])
    B0 = sp.Matrix([0, 1])
    bb = ydd.diff(uu)  # = b
    Am = sp.Matrix([[0, 1], [ymdd.diff(yy), ymdd.diff(yy.diff(t))]])
    Bm = sp.Matrix([0, ymdd.diff(r)])
    x = sp.Matrix([x1, x2])
    ef = sp.Matrix([sp.Function("e_1")(t), sp.Function("e_2")(t)])
    Kx = sp.Matrix([sp.Function("K_x1")(t), sp.Function("K_x2")(t)])
    Kr = sp.Function("K_r")(t)
    # Ideal gains from the matching conditions.
    k1, k2, kr = sp.symbols("k1 k2 kr")
    ideal = _ideal(
        list(A + B0 * bb * sp.Matrix([[k1, k2]]) - Am) + list(B0 * bb * kr - Bm), [k1, k2, kr]
    )
    dKx = Kx - sp.Matrix([ideal[k1], ideal[k2]])
    dKr = Kr - ideal[kr]
    # Lyapunov equation A_m^T P + P A_m = -Q for a symmetric P.
    p11, p12, p22 = sp.symbols("p11 p12 p22")
    P = sp.Matrix([[p11, p12], [p12, p22]])
    Q = sp.diag(q1, q2)
    P = P.subs(_ideal(list(Am.T * P + P * Am + Q), [p11, p12, p22]))
    Gx = sp.Matrix([[g11, g12], [g12, g22]])
    u = (Kx.T * x)[0] + Kr * r
    xm = x - ef
    e_dot = A * x + B0 * bb * u - (Am * xm + Bm * r)
    V = (ef.T * P * ef)[0] + sp.Abs(b) * ((dKx.T * Gx.inv() * dKx)[0] + dKr**2 / gamma_r)
    ePB = (ef.T * P * B0)[0]
    laws = {
        Kx[0].diff(t): (-Gx * x * ePB * sp.sign(b))[0],
        Kx[1].diff(t): (-Gx * x * ePB * sp.sign(b))[1],
        Kr.diff(t): -gamma_r * r * ePB * sp.sign(b),
    }
    dV = V.diff(t).subs(laws).subs({ef[0].diff(t): e_dot[0], ef[1].diff(t): e_dot[1]})
    e1, e2 = sp.symbols("e_1 e_2")
    dV = dV.subs({ef[0]: e1, ef[1]: e2})
    ev = sp.Matrix([e1, e2])
    claim = -(ev.T * Q * ev)[0]
    steps = (
        ("A", A),
        ("A_m", Am),
        ("K_x*", sp.Matrix([ideal[k1], ideal[k2]])),
        ("K_r*", ideal[kr]),
        ("P", sp.simplify(P)),
    )
    return _result(
        "mrac_ss.lyapunov",
        dV,
        claim,
        "companion form of Eq. 8/7, A_m^T P + P A_m = -Q, dK_x/dt = -Gamma_x x e^T P B sgn(b), "
        "dK_r/dt = -gamma_r r e^T P B sgn(b); claim dV/dt = -e^T Q e",
        steps,
    )


@lru_cache(maxsize=1)
def run_audit() -> tuple[AuditResult, ...]:
    """All cases: ``mrac1.consistent``, ``mrac1.paper_sign``, ``mrac2.paper``, ``mrac_ss.lyapunov``.

    The results are immutable and cached: the derivation runs once per process.

    Returns
    -------
    tuple of AuditResult
    """
    return (
        first_order_mrac("consistent"),
        first_order_mrac("paper"),
        first_order_mrac("paper_plus"),
        first_order_mrac("consistent", rates="gamma_over_b"),
        paper_second_order_mrac(),
        ideal_parameters_trivial(),
        eq17_symbol(),
        state_space_mrac(),
    )


#: The paper's defects that the cases show, by case name: what is wrong and what
#: pavedesign does (the report's defects section).
PAPER_DEFECTS: dict[str, str] = {
    "mrac1.paper_sign": (
        "Eq. 9 prints u = theta_1 r + theta_2 y; with the laws Eq. 18-19 the Lyapunov "
        "derivative keeps a sign-indefinite term."
    ),
    "mrac1.eq9_plus.consistent": (
        "The sign fix of Eq. 9 is not unique: keeping Eq. 9's '+' and flipping Eq. 19 to "
        "dtheta_2/dt = -gamma y e also closes the proof (it is theta_2 -> -theta_2).  "
        "pavedesign takes u = theta_1 r - theta_2 y with Eq. 19 as printed, because "
        "Eq. 12-13 of the paper already use the '-' sign: one printed sign changes, not two."
    ),
    "mrac1.eq20_gamma_over_b": (
        "Eq. 20-21 write the rates as gamma/b where Eq. 18-19 use gamma; with the V of "
        "the derivation the cross terms cancel only for gamma, so Table II's 'gamma/b' "
        "are read as the rates of Eq. 18-19."
    ),
    "mrac2.paper": ("The second-order derivation drops -e d^2e/dt^2 on the way to Eq. 17."),
    "mrac2.ideal_trivial": (
        "The matching assumption a_1 = a_1m, a_0 = a_0m, b = b_m makes the ideal "
        "parameters trivial (theta_1* = 1, theta_2* = 0): the plant already is the model."
    ),
    "mrac2.eq17_a_m": "Eq. 17 writes a_m where the second-order model (Eq. 7) has a_0m.",
}


def format_audit(results: tuple[AuditResult, ...]) -> str:
    """A plain-text table: name, holds, residual ``dV/dt - claim``."""
    w = max(len(res.name) for res in results)
    lines = [f"{'case':<{w}}  holds  residual dV/dt - claim", "-" * (w + 40)]
    for res in results:
        lines.append(f"{res.name:<{w}}  {'yes' if res.holds else 'NO ':<5}  {res.residual}")
    lines.append("")
    lines.extend(f"{res.name}: {res.description}" for res in results)
    return "\n".join(lines)


def audit_json(results: tuple[AuditResult, ...]) -> str:
    """JSON list of ``{"name", "holds", "residual"}`` objects."""
    return json.dumps([res.as_dict() for res in results], indent=2)
